"""The dataset mode of ``forte-gym predict-bench`` (``--data DIR``): the paper's Fig. 4.

Evaluates named predictors (``forte_gym.prediction.base.make_predictor``) on a dataset
split and writes, into the run folder: ``results.json``, ``results.md`` (per-step IoU, SSIM,
NMI per method, and latency), ``fig4.png`` (the three per-step curves and a latency bar
chart) and ``config.json`` (the resolved arguments).

Latency is timed first, in the main process with nothing else of ours running, over
``--latency-calls`` evenly spaced windows after one untimed warm-up call; then forecasts and
metrics run over the windows in ``--workers`` processes (torch threads 1 each).
Per-window metrics are saved as ``per_window_<method>.npz``.

Ground truth for a window is built from the future scans and the TRUE future poses in the
frame(s) the forecast says it is expressed in (``Forecast.frames``): F^_{t+1} for FORTE-style
predictors (then the cached ``future_ogm`` is used), F^_{t+k} for SCOPE-style ones. On a
dataset there is no simulator to ask, so the method ``oracle`` *is* the ground truth (IoU 1,
the upper bound); its latency is not measured.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np


def _run_folder(out: str | None) -> Path:
    if out:
        path = Path(out)
        path.mkdir(parents=True, exist_ok=True)
        return path
    base = Path("runs/predict_bench")
    base.mkdir(parents=True, exist_ok=True)
    nums = [int(p.name) for p in base.iterdir() if p.name.isdigit()]
    path = base / f"{(max(nums) + 1) if nums else 1:03d}"
    path.mkdir()
    return path


def ground_truth(ds: Any, i: int, frames: np.ndarray) -> np.ndarray:
    """Future OGMs of window i in the forecast's frames (tau, 3); cached when all are F^_{t+1}."""
    from forte_gym.geometry import se2_relative, transform_points
    from forte_gym.mapping.ogm import points_to_ogm, scan_to_points

    f1 = np.asarray(ds.frames[i], dtype=np.float64)
    frames = np.asarray(frames, dtype=np.float64).reshape(-1, 3)
    if np.allclose(frames, f1[None], atol=1e-6):
        return ds[i]["future_ogm"].numpy()
    scans, poses = ds.future(i)
    rel = se2_relative(frames, poses)
    return points_to_ogm(transform_points(rel, scan_to_points(scans)), ds.grid)


def last_ogm(ds: Any, i: int, frames: np.ndarray) -> np.ndarray:
    """o_t (the last past scan) in each of the forecast's frames (tau, H, W): what a forecast
    that predicts no motion would show; cached when all frames are F^_{t+1}."""
    from forte_gym.geometry import se2_relative, transform_points
    from forte_gym.mapping.ogm import points_to_ogm, scan_to_points

    f1 = np.asarray(ds.frames[i], dtype=np.float64)
    frames = np.asarray(frames, dtype=np.float64).reshape(-1, 3)
    if np.allclose(frames, f1[None], atol=1e-6):
        last = ds[i]["past_ogm"].numpy()[-1]
        return np.repeat(last[None], len(frames), axis=0)
    h = ds.history(i)
    pts = scan_to_points(np.asarray(h.scans[-1])[None])[0]
    rel = se2_relative(frames, np.repeat(np.asarray(h.poses[-1], dtype=np.float64)[None], len(frames), 0))
    return points_to_ogm(transform_points(rel, np.repeat(pts[None], len(frames), 0)), ds.grid)


_WORKER: dict[str, Any] = {}


def _predictor(name: str, kwargs: dict[str, Any]) -> Any:
    """One predictor per process (built lazily; the dataset oracle needs none)."""
    from forte_gym.prediction.base import make_predictor

    if name == "oracle":
        return None
    if _WORKER.get("name") != name:
        _WORKER.update(name=name, pred=make_predictor(name, **kwargs))
    return _WORKER["pred"]


def _forecast(pred: Any, ds: Any, i: int, n_samples: int, seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    import torch

    g = torch.Generator().manual_seed(seed + i)
    h = ds.history(i)
    t0 = time.perf_counter()
    fc = pred.forecast(h, n_samples=n_samples, generator=g)
    return np.asarray(fc.probs, dtype=np.float32), np.asarray(fc.frames), time.perf_counter() - t0


def _metrics_chunk(job: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Worker: (n, 3, tau) IoU/SSIM/NMI of one method on a chunk of windows, and the summed
    motion counts (n_thresholds, 5, tau) (``forte_gym.metrics.prediction.motion_counts``)."""
    from forte_gym.metrics.prediction import METRICS, motion_counts, per_step_metrics

    ds, name, kwargs, windows, n_samples, seed, threshold, bins, threads, motion_ths = job
    if threads > 0:
        from forte_gym.threads import set_torch_threads

        set_torch_threads(threads)
    pred = _predictor(name, kwargs)
    out = np.empty((len(windows), len(METRICS), ds.tau))
    counts = np.zeros((len(motion_ths), 5, ds.tau))
    for r, i in enumerate(windows):
        i = int(i)
        if pred is None:  # on a dataset the oracle is the ground truth itself
            probs = gt = ds[i]["future_ogm"].numpy()
            frames = np.repeat(np.asarray(ds.frames[i], dtype=np.float64)[None], ds.tau, 0)
        else:
            probs, frames, _ = _forecast(pred, ds, i, n_samples, seed)
            gt = ground_truth(ds, i, frames)
        m = per_step_metrics(probs, gt, threshold, bins)
        out[r] = [m[k] for k in METRICS]
        last = last_ogm(ds, i, frames)
        for j, t in enumerate(motion_ths):
            counts[j] += motion_counts(probs, gt, last, t)
    return out, counts


def evaluate(ds: Any, methods: list[str], windows: np.ndarray, args: argparse.Namespace,
             out_dir: Path | None = None) -> dict[str, Any]:
    """Latency first (main process, nothing else running), then metrics over ``windows``
    in ``args.workers`` processes; per-window results are gathered in window order."""
    from tqdm import tqdm

    from forte_gym.metrics.prediction import METRICS, motion_scores

    pk = json.loads(args.predictor_kwargs)
    motion_ths = tuple(float(t) for t in str(getattr(args, "motion_thresholds", "0.5,0.2")).split(",") if t.strip())
    results: dict[str, Any] = {}
    workers = max(1, int(args.workers))
    chunks = [windows[k : k + 64] for k in range(0, len(windows), 64)]
    pool = None
    if workers > 1 and len(chunks) > 1:
        import multiprocessing as mp

        pool = mp.get_context("spawn").Pool(workers)
    try:
        for name in methods:
            pred = _predictor(name, pk.get(name, {}))
            lat: list[float] = []
            if pred is not None and args.latency_calls > 0:
                lat_windows = windows[np.linspace(0, len(windows) - 1, args.latency_calls).round().astype(int)]
                _forecast(pred, ds, int(lat_windows[0]), args.n_samples, args.seed)  # warm-up, not timed
                for i in tqdm(lat_windows, desc=f"{name} latency", unit="call", leave=False):
                    lat.append(_forecast(pred, ds, int(i), args.n_samples, args.seed)[2])
            jobs = [(ds, name, pk.get(name, {}), c, args.n_samples, args.seed, args.threshold, args.nmi_bins,
                     args.threads if pool is None else 1, motion_ths) for c in chunks]
            it = pool.imap(_metrics_chunk, jobs) if pool is not None else map(_metrics_chunk, jobs)
            parts = list(tqdm(it, total=len(jobs), desc=f"{name} metrics", unit="chunk", leave=False))
            per = np.concatenate([p[0] for p in parts])
            counts = np.sum([p[1] for p in parts], axis=0)
            res: dict[str, Any] = {}
            for k, m in enumerate(METRICS):
                v = per[:, k]
                res[m] = dict(mean=v.mean(0).tolist(), std=v.std(0).tolist(), overall=float(v.mean()))
            res["motion"] = {f"{t:g}": {k: [None if np.isnan(x) else float(x) for x in v]
                                         for k, v in motion_scores(counts[j]).items()} for j, t in enumerate(motion_ths)}
            res["n_windows"] = int(len(per))
            if lat:
                ms = np.asarray(lat) * 1e3
                res["latency_ms"] = dict(median=float(np.median(ms)), p90=float(np.percentile(ms, 90)),
                                         mean=float(ms.mean()), calls=len(ms))
            else:
                res["latency_ms"] = None
            res["note"] = ("dataset oracle = the ground truth itself (upper bound); latency not measured"
                           if pred is None else "")
            results[name] = res
            if out_dir is not None:
                np.savez_compressed(out_dir / f"per_window_{name}.npz", windows=windows,
                                    **{m: per[:, k] for k, m in enumerate(METRICS)})
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return results


def write_markdown(path: Path, results: dict[str, Any], cfg: dict[str, Any], machine: dict[str, Any]) -> None:
    tau = len(next(iter(results.values()))["iou"]["mean"])
    head = "| method | " + " | ".join(f"k={k}" for k in range(1, tau + 1)) + " | mean |"
    sep = "|---" * (tau + 2) + "|"
    lines = [f"# Prediction benchmark: {cfg['data']} ({cfg['split']}, {next(iter(results.values()))['n_windows']} windows)", "",
             f"IoU threshold {cfg['threshold']} on the forecast (ground truth > 0.5); SSIM and NMI "
             f"(scikit-image, data_range 1, NMI bins {cfg['nmi_bins']}) on probability maps; "
             f"N_s = {cfg['n_samples']}; torch threads {machine['torch_threads']}; {machine['cpu']} "
             f"({machine['cores']} cores, load {machine['load_avg'][0]:.2f}).", ""]
    for m, title in (("iou", "IoU"), ("ssim", "SSIM"), ("nmi", "NMI")):
        lines += [f"## {title} per future step", "", head, sep]
        for name, r in results.items():
            lines.append(f"| {name} | " + " | ".join(f"{v:.4f}" for v in r[m]["mean"]) + f" | {r[m]['overall']:.4f} |")
        lines.append("")
    motion = next(iter(results.values())).get("motion", {})
    for t in motion:
        # "away from o_t": farther than one cell from every cell occupied at t (metrics.prediction.motion_counts)
        for m, title in (("change_iou", "Change IoU (IoU over the cells away from o_t)"),
                         ("new_recall", "New-cell recall (cells occupied at t+k away from o_t that the forecast marks)"),
                         ("new_precision", "New-cell precision (forecast cells away from o_t that are occupied at t+k)")):
            lines += [f"## {title}, forecast threshold {t}", "", head, sep]
            for name, r in results.items():
                v = r["motion"][t][m]
                vals = [np.nan if x is None else x for x in v]
                lines.append(f"| {name} | " + " | ".join("-" if np.isnan(x) else f"{x:.4f}" for x in vals)
                             + f" | {np.nanmean(vals) if not np.all(np.isnan(vals)) else float('nan'):.4f} |")
            lines.append("")
    lines += ["## Inference latency per forecast", "", "| method | median (ms) | p90 (ms) | calls | note |", "|---|---|---|---|---|"]
    for name, r in results.items():
        la = r["latency_ms"]
        if la:
            lines.append(f"| {name} | {la['median']:.3f} | {la['p90']:.3f} | {la['calls']} | {r['note']} |")
        else:
            lines.append(f"| {name} | - | - | 0 | {r['note']} |")
    path.write_text("\n".join(lines) + "\n")


def plot_fig4(path: Path, results: dict[str, Any], cfg: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    motion = next(iter(results.values())).get("motion", {})
    mt = next(iter(motion), None)
    fig, axes = plt.subplots(1, 5 if mt else 4, figsize=(20 if mt else 16, 3.6))
    for ax, (m, title) in zip(axes[:3], (("iou", "(a) IoU"), ("ssim", "(b) SSIM"), ("nmi", "(c) NMI"))):
        for name, r in results.items():
            y = np.asarray(r[m]["mean"])
            ax.plot(np.arange(1, len(y) + 1), y, marker="o", ms=3, label=name)
        ax.set_title(title)
        ax.set_xlabel("future step k (x 0.1 s)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    if mt:
        ax = axes[4]
        for name, r in results.items():
            y = np.array([np.nan if v is None else v for v in r["motion"][mt]["change_iou"]], dtype=float)
            ax.plot(np.arange(1, len(y) + 1), y, marker="o", ms=3, label=name)
        ax.set_title(f"(e) change IoU (threshold {mt})")
        ax.set_xlabel("future step k (x 0.1 s)")
        ax.grid(alpha=0.3)
    names = [n for n, r in results.items() if r["latency_ms"]]
    ax = axes[3]
    if names:
        med = [results[n]["latency_ms"]["median"] for n in names]
        p90 = [results[n]["latency_ms"]["p90"] for n in names]
        ax.bar(names, med, yerr=[np.zeros(len(med)), np.subtract(p90, med)], capsize=4)
        if max(p90) / max(min(med), 1e-9) > 50:
            ax.set_yscale("log")
    ax.set_title("(d) inference time per forecast")
    ax.set_ylabel(f"ms (median, bar to p90; N_s={cfg['n_samples']})", fontsize=8)
    ax.tick_params(axis="x", rotation=20)
    fig.suptitle(f"{cfg['split']} split of {cfg['data']} (IoU threshold {cfg['threshold']})", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_dataset(args: argparse.Namespace) -> int:
    """The dataset mode (module docstring) with its resolved options ``args``."""
    from forte_gym.commands.machine import machine_info
    from forte_gym.data.dataset import OGMWindowDataset

    if args.threads > 0:
        from forte_gym.threads import set_torch_threads

        set_torch_threads(args.threads)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if args.latency_calls < 100:
        print(f"warning: --latency-calls {args.latency_calls} < 100; the latency table will say so")
    ds = OGMWindowDataset(args.data, args.split)
    n = len(ds)
    if n == 0:
        raise SystemExit(f"{args.data}/{args.split} has no complete windows")
    windows = np.arange(n)
    if args.max_windows and args.max_windows < n:
        windows = np.unique(np.linspace(0, n - 1, args.max_windows).round().astype(np.int64))
    out = _run_folder(args.out)
    cfg = {k: v for k, v in vars(args).items() if k not in ("func", "closed_loop")}
    machine = machine_info()
    results = evaluate(ds, methods, windows, args, out)
    payload = dict(config=cfg, machine=machine, dataset=ds.info, windows=int(len(windows)), results=results)
    (out / "config.json").write_text(json.dumps(cfg, indent=2))
    (out / "results.json").write_text(json.dumps(payload, indent=2))
    write_markdown(out / "results.md", results, cfg, machine)
    plot_fig4(out / "fig4.png", results, cfg)
    print((out / "results.md").read_text())
    print(f"wrote {out}/results.json, results.md, fig4.png")
    return 0
