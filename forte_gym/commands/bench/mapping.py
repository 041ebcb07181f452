"""``forte-gym bench mapping``: speed of the occupancy pipeline against its bars.

Bars (2-core machine): OGM + FORTE alignment + static map for a 10-scan history <= 2 ms;
grid transform of 10 x 64 x 64 <= 1 ms; the loader serves >= 5000 windows/s. Medians over
repeated calls; the machine, thread counts and load average are printed with them.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", default=None, help="dataset root for the loader test (default: a synthetic one in a temp dir)")
    p.add_argument("--split", default="train")
    p.add_argument("--repeats", type=int, default=300, help="timed calls per pipeline figure")
    p.add_argument("--loader-windows", type=int, default=5000, help="windows served per loader figure")
    p.add_argument("--threads", type=int, default=1, help="torch threads for the loader and transform figures")
    p.add_argument("--synthetic-frames", type=int, default=3000, help="size of the synthetic loader dataset")


def _median_ms(fn, repeats: int) -> tuple[float, float]:
    for _ in range(5):
        fn()
    ts = np.empty(repeats)
    for k in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts[k] = time.perf_counter() - t0
    return float(np.median(ts) * 1e3), float(np.percentile(ts, 90) * 1e3)


def _synthetic_dataset(root: str, frames: int) -> None:
    from forte_gym.data.layout import DatasetWriter
    from forte_gym.data.synthetic import synthetic_episode

    rng = np.random.default_rng(0)
    w = DatasetWriter(root, overwrite=True)
    for _ in range(max(1, frames // 300)):
        w.add_episode("train", *synthetic_episode(rng, min(300, max(frames, 20))), scenario="synthetic")
    w.close()


def _loader_rates(args: argparse.Namespace) -> None:
    """Print the windows/s the dataset serves (random access, per item, through DataLoader and
    per batch) on ``--data`` or a synthetic dataset in a temp dir."""
    import torch
    from torch.utils.data import DataLoader

    from forte_gym.data.dataset import OGMWindowDataset, collate_windows

    with tempfile.TemporaryDirectory() as tmp:
        root = args.data
        if root is None:
            root = os.path.join(tmp, "synthetic")
            _synthetic_dataset(root, args.synthetic_frames)
        ds = OGMWindowDataset(root, args.split, progress=False)
        n = min(args.loader_windows, len(ds) * 20)
        rng = np.random.default_rng(0)
        idx = rng.integers(0, len(ds), n)
        ds[0]
        t0 = time.perf_counter()
        for i in idx:
            ds[int(i)]
        item_rate = n / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        served = 0
        while served < n:
            for b in DataLoader(ds, batch_size=64, shuffle=True, generator=torch.Generator().manual_seed(0)):
                served += len(b["frame"])
                if served >= n:
                    break
        loader_rate = served / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        served = 0
        while served < n:
            for b in DataLoader(ds, batch_size=64, shuffle=True, collate_fn=collate_windows,
                                generator=torch.Generator().manual_seed(0)):
                served += len(b["frame"])
                if served >= n:
                    break
        fast_rate = served / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        for k in range(0, n, 64):
            ds.get_batch(idx[k : k + 64])
        batch_rate = n / (time.perf_counter() - t0)
        src = "synthetic" if args.data is None else args.data
        print(f"loader ({src}, {len(ds)} windows, random access, {n} windows each):")
        print(f"  Dataset.__getitem__            {item_rate:9.0f} windows/s  >= 5000{'  PASS' if item_rate >= 5000 else '  MISS'}")
        print(f"  DataLoader(batch 64, workers 0, collate_windows) {fast_rate:8.0f} windows/s  >= 5000{'  PASS' if fast_rate >= 5000 else '  MISS'}")
        print(f"  DataLoader(batch 64, workers 0, default collate) {loader_rate:8.0f} windows/s")
        print(f"  Dataset.get_batch(64)          {batch_rate:9.0f} windows/s")


def run(args: argparse.Namespace) -> int:
    from forte_gym.commands.machine import machine_info
    from forte_gym.data.synthetic import synthetic_episode
    from forte_gym.mapping import prepare_forte_inputs, prepare_scope_inputs, transform_grids
    from forte_gym.mapping.alignment import forte_prediction_frame
    from forte_gym.mapping.history import History
    from forte_gym.mapping.static_map import bayesian_static_map
    from forte_gym.threads import set_torch_threads

    set_torch_threads(args.threads)
    m = machine_info()
    print(f"machine: {m['cpu']}, {m['cores']} cores; torch {m['torch']} threads {m['torch_threads']}; "
          f"numpy single-threaded; load avg {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    scans, poses, vels = synthetic_episode(np.random.default_rng(1), 10)
    h = History(scans, poses, vels)
    frame = forte_prediction_frame(poses, vels)
    rows = []
    med, p90 = _median_ms(lambda: prepare_forte_inputs(h), args.repeats)
    rows.append(("OGM + FORTE alignment + static map (10 scans)", med, p90, "<= 2 ms", med <= 2.0))
    med, p90 = _median_ms(lambda: bayesian_static_map(scans, poses, frame), args.repeats)
    rows.append(("  bayesian_static_map alone (incl. its own alignment)", med, p90, "", None))
    med, p90 = _median_ms(lambda: prepare_scope_inputs(h), args.repeats)
    rows.append(("SCOPE-style alignment (10 frames x 10 scans)", med, p90, "", None))
    probs = np.random.default_rng(2).random((10, 64, 64), dtype=np.float32)
    src = np.column_stack([np.linspace(0, 0.5, 10), np.linspace(0, 0.1, 10), np.linspace(0, 0.3, 10)])
    med, p90 = _median_ms(lambda: transform_grids(probs, src, np.array([0.12, -0.05, 0.1])), args.repeats * 2)
    rows.append(("grid transform 10 x 64 x 64 (per-step frames)", med, p90, "<= 1 ms", med <= 1.0))
    for name, mm, pp, bar, ok in rows:
        flag = "" if ok is None else ("  PASS" if ok else "  MISS")
        print(f"{name:<50s} median {mm:7.3f} ms  p90 {pp:7.3f} ms  {bar}{flag}")

    _loader_rates(args)
    print(f"load avg after: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0
