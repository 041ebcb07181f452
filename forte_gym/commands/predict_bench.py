"""``forte-gym predict-bench``: the prediction benchmark, on a dataset or along simulated drives.

Two modes score named predictors (``forte_gym.prediction.base.make_predictor``) with the same
motion metrics (change IoU, new-cell recall and precision away from o_t:
``forte_gym.metrics.prediction.motion_counts``):

* the **dataset mode** (``--data DIR``, :mod:`forte_gym.commands.predict.dataset`): the paper's
  Fig. 4 on a dataset split, IoU / SSIM / NMI per future step and the latency per forecast,
  written into a run folder (``--out``: ``results.json``, ``results.md``, ``fig4.png``);
* the **closed-loop mode** (``--closed-loop``, :mod:`forte_gym.commands.predict.closed_loop`):
  a goal-seeking robot drives through ``--envs`` and every ``--every`` steps each predictor is
  scored against the privileged oracle in the robot frame, with the Brier score and the
  calibration error of its probabilities; optional reliability diagram, calibrator fit and
  figure (``--out``: a JSON file).

The options of one mode are refused in the other. Examples::

    forte-gym predict-bench --data data/ogm --methods copy-last,cv-track,ldm,oracle --latency-calls 100
    forte-gym predict-bench --closed-loop --methods ldm,cv-track,copy-last --envs ForteScenario1-v0 --episodes 4
"""
from __future__ import annotations

import argparse
import os
from typing import Any

# per mode, the options only it takes -> their defaults (the other mode refuses them)
DATASET_OPTIONS: dict[str, Any] = {"data": None, "split": "test", "threshold": 0.5, "latency_calls": 100,
                                   "workers": min(2, os.cpu_count() or 1), "max_windows": 0, "nmi_bins": 100}
CLOSED_LOOP_OPTIONS: dict[str, Any] = {
    "envs": "ForteScenario1-v0,ForteScenario2-v0,ForteScenario5-v0", "episodes": 2, "first_seed": 0, "steps": 120,
    "every": 2, "grid": "forward", "aggregate": None, "reliability": None, "fit_calibration": None,
    "calibration": "{}", "figure": None}
# options both modes take whose default differs: (dataset, closed loop)
MODE_DEFAULTS: dict[str, tuple[Any, Any]] = {"methods": ("copy-last,oracle", "ldm,copy-last"), "threads": (0, 2)}


def add_arguments(p: argparse.ArgumentParser) -> None:
    S = argparse.SUPPRESS  # mode options stay unset unless given (resolve_mode fills in the defaults)
    p.add_argument("--closed-loop", action="store_true",
                   help="score along simulated drives against the oracle instead of on a dataset (--data)")
    p.add_argument("--methods", default=None, help="comma-separated registered predictor names (default: "
                   f"{MODE_DEFAULTS['methods'][0]}; closed loop: {MODE_DEFAULTS['methods'][1]})")
    p.add_argument("--n-samples", type=int, default=8, help="stochastic samples N_s per forecast")
    p.add_argument("--motion-thresholds", default="0.5,0.2",
                   help="comma-separated forecast thresholds of the motion metrics (change IoU, new recall/precision; "
                        "in the closed loop also of its IoU)")
    p.add_argument("--predictor-kwargs", default="{}", help='JSON {"method": {kwargs}} passed to make_predictor, '
                   'e.g. \'{"ldm": {"weights": "runs/ldm/ldm_ogm.safetensors"}}\'')
    p.add_argument("--threads", type=int, default=None,
                   help="torch threads (default: torch's own on a dataset, 2 in the closed loop)")
    p.add_argument("--seed", type=int, default=0, help="seed of the forecasts' torch.Generator (per window on a dataset)")
    p.add_argument("--out", default=None, help="dataset: the run folder (default: runs/predict_bench/NNN, numbered); "
                   "closed loop: also write every k's figures to this JSON file")
    d = p.add_argument_group("dataset mode (--data)")
    d.add_argument("--data", default=S, help="dataset root (OGM-Turtlebot2 layout)")
    d.add_argument("--split", default=S, help=f"dataset split (default: {DATASET_OPTIONS['split']})")
    d.add_argument("--threshold", type=float, default=S, help="IoU occupancy threshold on the forecast (default: 0.5)")
    d.add_argument("--latency-calls", type=int, default=S,
                   help="timed forecast calls per method (default and at least for the table: 100)")
    d.add_argument("--workers", type=int, default=S, help="processes computing forecasts + metrics (latency is timed "
                   f"first, alone; default: {DATASET_OPTIONS['workers']})")
    d.add_argument("--max-windows", type=int, default=S, help="evaluate an evenly spaced subset of windows (default: 0 = all)")
    d.add_argument("--nmi-bins", type=int, default=S, help="NMI histogram bins (default: 100)")
    c = p.add_argument_group("closed-loop mode (--closed-loop)")
    c.add_argument("--envs", default=S, help=f"comma-separated env ids (default: {CLOSED_LOOP_OPTIONS['envs']})")
    c.add_argument("--episodes", type=int, default=S, help="episodes per env: seeds K..K+N-1, K = --first-seed (default: 2)")
    c.add_argument("--first-seed", type=int, default=S, help="first seed of each env (default: 0)")
    c.add_argument("--steps", type=int, default=S, help="max env steps per episode (default: 120)")
    c.add_argument("--every", type=int, default=S, help="forecast every this many steps (default: 2)")
    c.add_argument("--grid", choices=("forward", "wide"), default=S,
                   help="the forecast grid (ForteConfig.forecast_grid): the paper's forward grid (default), or the wide "
                        "grid that also covers the sides and rear (every predictor must take it)")
    c.add_argument("--aggregate", default=S,
                   help="how a sampling predictor's N_s samples become its forecast (mean, max, fraction, q<percent>); "
                        "default: what FORTE's planners read (policies.forte.FORTE_SAMPLE_AGGREGATE)")
    c.add_argument("--reliability", default=S, help="draw the reliability diagram of every predictor to this PNG")
    c.add_argument("--fit-calibration", default=S,
                   help="fit temperature and isotonic calibrators per predictor on these drives into this folder")
    c.add_argument("--calibration", default=S,
                   help='JSON {"predictor": "calibrator.json"}: score that predictor through the calibrator')
    c.add_argument("--figure", default=S,
                   help="draw the forecast with the most newly occupied cells within 2 m ahead at k=5 "
                        "(rows: truth and each predictor; columns k = 1, 5, 10) to this PNG")


def resolve_mode(args: argparse.Namespace) -> argparse.Namespace:
    """``args`` with the chosen mode's defaults filled in; ``SystemExit`` naming any option of
    the other mode that was given (or a dataset run without ``--data``)."""
    mode, other = (CLOSED_LOOP_OPTIONS, DATASET_OPTIONS) if args.closed_loop else (DATASET_OPTIONS, CLOSED_LOOP_OPTIONS)
    given = sorted(k for k in other if hasattr(args, k))
    if given:
        flags = ", ".join("--" + k.replace("_", "-") for k in given)
        where = "the dataset mode (--data)" if args.closed_loop else "the closed-loop mode (--closed-loop)"
        raise SystemExit(f"predict-bench: {flags} belong(s) to {where}")
    if not args.closed_loop and not hasattr(args, "data"):
        raise SystemExit("predict-bench: give --data DIR (a dataset) or --closed-loop (simulated drives)")
    for k, v in mode.items():
        if not hasattr(args, k):
            setattr(args, k, v)
    for k, defaults in MODE_DEFAULTS.items():
        if getattr(args, k) is None:
            setattr(args, k, defaults[int(args.closed_loop)])
    return args


def run(args: argparse.Namespace) -> int:
    args = resolve_mode(args)
    if args.closed_loop:
        from forte_gym.commands.predict.closed_loop import run_closed_loop

        return run_closed_loop(args)
    from forte_gym.commands.predict.dataset import run_dataset

    return run_dataset(args)
