"""``forte-gym fit-residual-gain``: per-step residual gains g_k of an LDM on validation windows.

Scores every candidate gain at every forecast step (``forte_gym.prediction.ldm.gain``) on
windows of a collected dataset's ``val`` split and writes a JSON that
``LDMPredictor(residual_gain=<file>)`` (``--overrides '{"predictor_kwargs": {"residual_gain":
"<file>"}}'`` in ``eval-nav``, ``--predictor-kwargs`` in ``forecast-closed-loop``) reads::

    forte-gym collect --out data/ogm_pv_val --seed 100 --crowd-model pedsim --robot-interaction visible \\
        --frames 200,11000,200
    forte-gym fit-residual-gain --data data/ogm_pv_val --predictor ldm-occ --out runs/gain/ldm_occ.json
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", required=True, help="dataset root (its val split is scored)")
    p.add_argument("--split", default="val", help="the split whose windows are scored")
    p.add_argument("--predictor", default="ldm-occ", help="a registered LDM predictor (its weights are fitted)")
    p.add_argument("--weights", default=None, help="LDM weights instead of the predictor's shipped ones")
    p.add_argument("--windows", type=int, default=512, help="validation windows, drawn at random (--seed)")
    p.add_argument("--candidates", default="0,0.25,0.5,0.75,1", help="comma-separated candidate gains")
    p.add_argument("--aggregate", default="fraction",
                   help="how the samples are pooled before the IoU (default: the fraction of samples at or above "
                        "0.5, what FORTE (DWA)'s chance constraint counts; mean, max, q<percent>)")
    p.add_argument("--threshold", type=float, default=0.5, help="occupancy threshold of the IoU")
    p.add_argument("--n-samples", type=int, default=8, help="N_s")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--torch-threads", type=int, default=0, help="torch CPU threads (0 = torch's default)")
    p.add_argument("--out", required=True, help="JSON file to write")


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from forte_gym.data import OGMWindowDataset
    from forte_gym.prediction.base import make_predictor
    from forte_gym.prediction.ldm.gain import fit_residual_gain

    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)
    kwargs = {"weights": args.weights} if args.weights else {}
    pred = make_predictor(args.predictor, **kwargs)
    ds = OGMWindowDataset(args.data, split=args.split, tau=pred.tau, progress=False)
    rng = np.random.default_rng(args.seed)
    idx = np.sort(rng.choice(len(ds), min(args.windows, len(ds)), replace=False))
    cands = tuple(float(c) for c in args.candidates.split(",") if c.strip())
    t0 = time.perf_counter()
    fit = fit_residual_gain(pred.model, ds, idx, cands, n_samples=args.n_samples, num_steps=pred.num_steps,
                            seed=args.seed, threshold=args.threshold, aggregate=args.aggregate)
    wall = time.perf_counter() - t0
    out = fit.to_json()
    out.update({
        "predictor": args.predictor, "weights": str(pred.weights), "data": os.path.abspath(args.data),
        "split": args.split, "seed": args.seed, "n_samples": args.n_samples, "wall_s": round(wall, 1),
        "machine": f"{platform.machine()} {os.cpu_count()} CPUs, torch threads {torch.get_num_threads()}",
    })
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)
    print(f"fit-residual-gain: {args.predictor}, {fit.windows} {args.split} windows of {args.data}, "
          f"aggregate {args.aggregate}, IoU at {args.threshold:g}, {wall:.0f} s")
    print("k     " + " ".join(f"{k + 1:>6d}" for k in range(fit.iou.shape[1])))
    for c, row in zip(fit.candidates, fit.iou):
        print(f"g={c:<4g}" + " ".join(f"{v:6.3f}" for v in row))
    print("gain  " + " ".join(f"{g:6.2f}" for g in fit.gains))
    print(f"wrote {args.out}")
    return 0
