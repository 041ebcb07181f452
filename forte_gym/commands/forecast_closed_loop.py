"""``forte-gym forecast-closed-loop``: forecast quality along simulated drives, against the oracle.

The offline prediction benchmark (``predict-bench``) scores whole grids, where walls dominate.
This command asks what a planner needs: does the forecast show *where occupancy will be that
is not there now*? A robot drives with the data-collection controller
(``forte_gym.sim.controllers.GoalSeekingController``) through the given envs; every
``--every`` steps each predictor forecasts from the same history and the privileged oracle gives
the true future occupancy; both are brought into the current robot frame
(``transform_grids``) and thresholded. Per layer k it reports

* ``IoU``: intersection over union of all occupied cells;
* ``new recall``: the fraction of truly occupied cells at t+k that are not occupied now (o_t,
  dilated by one cell) which the forecast marks, i.e. predicted *motion*;
* ``new precision``: the fraction of forecast cells outside o_t that are truly occupied.

copy-last has new recall 0 by construction; the oracle has 1 everywhere. (The same definitions as
``forte_gym.metrics.prediction.motion_counts`` with ``dilation=1``, which ``predict-bench`` reports.)

Calibration, without a threshold (``forte_gym.metrics.calibration``): the Brier score and the
expected calibration error of each predictor's probabilities over every cell and layer, and
``--reliability PNG`` draws the reliability diagram (observed frequency against forecast
probability). ``--fit-calibration DIR`` fits a temperature and an isotonic calibrator per
predictor on these drives (``DIR/<predictor>_<method>.json``); ``--calibration '{"ldm":
"DIR/ldm_isotonic.json"}'`` scores a predictor through one, on other seeds (``--first-seed``),
as ``ForteConfig.forecast_calibration`` would hand it to the planners.
"""
from __future__ import annotations

import argparse
import os
import platform

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--predictors", default="ldm,copy-last", help="comma-separated predictor names")
    parser.add_argument("--envs", default="ForteScenario1-v0,ForteScenario2-v0,ForteScenario5-v0")
    parser.add_argument("--seeds", type=int, default=2, help="episodes per env (seeds K..K+N-1, K = --first-seed)")
    parser.add_argument("--first-seed", type=int, default=0, help="first seed of each env")
    parser.add_argument("--steps", type=int, default=120, help="max env steps per episode")
    parser.add_argument("--every", type=int, default=2, help="forecast every this many steps")
    parser.add_argument("--thresholds", default="0.5,0.2", help="comma-separated occupancy thresholds")
    parser.add_argument("--n-samples", type=int, default=8, help="N_s")
    parser.add_argument("--grid", choices=("forward", "wide"), default="forward",
                        help="the forecast grid (ForteConfig.forecast_grid): the paper's forward grid, or the wide "
                             "grid that also covers the sides and rear (every predictor must take it)")
    parser.add_argument("--aggregate", default=None,
                        help="how a sampling predictor's N_s samples become its forecast (mean, max, fraction, q<percent>); "
                             "default: what FORTE's planners read (policies.forte.FORTE_SAMPLE_AGGREGATE)")
    parser.add_argument("--torch-threads", type=int, default=2)
    parser.add_argument("--predictor-kwargs", default="{}", help='JSON {"name": {kwargs}} passed to make_predictor, '
                        'e.g. \'{"ldm": {"weights": "runs/ldm/ldm_ogm.safetensors"}}\'')
    parser.add_argument("--out", default=None, help="also write every k's figures to this JSON file")
    parser.add_argument("--reliability", default=None, help="draw the reliability diagram of every predictor to this PNG")
    parser.add_argument("--fit-calibration", default=None,
                        help="fit temperature and isotonic calibrators per predictor on these drives into this folder")
    parser.add_argument("--calibration", default="{}",
                        help='JSON {"predictor": "calibrator.json"}: score that predictor through the calibrator')
    parser.add_argument("--figure", default=None,
                        help="also draw the forecast with the most newly occupied cells within 2 m ahead at k=5 "
                             "(rows: truth and each predictor; columns k = 1, 5, 10) to this PNG")


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym
    import torch
    from scipy import ndimage

    import forte_gym  # noqa: F401  (registers the envs)
    from forte_gym.mapping.grid import DEFAULT_GRID, sub_grid_slices
    from forte_gym.mapping.history import HistoryBuffer
    from forte_gym.mapping.ogm import scans_to_ogm
    from forte_gym.mapping.transform import transform_grids
    from forte_gym.metrics.calibration import Calibrator, ReliabilityStats
    from forte_gym.prediction.base import consumed_kwargs, make_predictor
    from forte_gym.rollout import rollout
    from forte_gym.sim.controllers import GoalSeekingController
    from forte_gym.threads import set_torch_threads
    from policies.forte import FORECAST_GRIDS, FORTE_SAMPLE_AGGREGATE, FORTE_SAMPLE_BASE

    set_torch_threads(args.torch_threads)
    names = [p.strip() for p in args.predictors.split(",") if p.strip()]
    ths = [float(t) for t in args.thresholds.split(",")]
    import json

    pk = json.loads(args.predictor_kwargs)
    tau = 10
    g = FORECAST_GRIDS[args.grid]
    if g != DEFAULT_GRID and args.figure:
        raise SystemExit("--figure draws the forward grid; leave out --grid wide")
    fwd_rows, fwd_cols = sub_grid_slices(g, DEFAULT_GRID)
    aggregate = args.aggregate or FORTE_SAMPLE_AGGREGATE
    # each predictor gets what its registry entry consumes (as the FORTE policy hands it)
    preds = {n: make_predictor(n, **{**consumed_kwargs(n, tau=tau, grid=g, aggregate=aggregate, with_base=FORTE_SAMPLE_BASE), **pk.get(n, {})})
             for n in names}
    short = [n for n, pr in preds.items() if pr.tau < tau]
    if short:
        raise SystemExit(f"predictor(s) {short} forecast fewer than {tau} layers")
    history_length = max([tau] + [int(getattr(pr, "history_length", None) or tau) for pr in preds.values()])
    acc = {(n, t): np.zeros((4, tau)) for n in names for t in ths}  # inter, union, new_hit, new_pred
    rel = {n: ReliabilityStats(tau) for n in names}
    calibration_files = json.loads(args.calibration)
    calibrators = {n: Calibrator.load(f) for n, f in calibration_files.items()}
    unknown = sorted(set(calibrators) - set(names))
    if unknown:
        raise SystemExit(f"--calibration names {unknown}, not among --predictors {names}")
    new_true = np.zeros(tau)
    gen = torch.Generator().manual_seed(0)
    n_fc = 0
    best: dict = {"new": -1}  # the forecast drawn by --figure
    for env_id in [e.strip() for e in args.envs.split(",") if e.strip()]:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            env = gym.make(env_id)
            oracle = make_predictor("oracle", tau=tau, grid=g)
            oracle.attach_env(env)
            for pr in preds.values():  # an "oracle" among the predictors is scored too (all 1)
                if hasattr(pr, "attach_env"):
                    pr.attach_env(env)
            hb, step = HistoryBuffer(history_length, 0.1), 0

            def score(obs, env, env_id=env_id, seed=seed, hb=hb, oracle=oracle) -> None:  # before each step
                nonlocal n_fc, best, new_true, step
                hb.push(obs["scan"], obs["pose"], obs["velocity"])
                step += 1
                if step - 1 < history_length or (step - 1) % args.every:
                    return
                h, pose = hb.as_history(), np.asarray(obs["pose"], dtype=np.float64)
                fo = oracle.forecast(h, n_samples=1)
                truth = transform_grids(fo.probs, fo.frames, pose, g) >= 0.5
                now = ndimage.binary_dilation(scans_to_ogm(obs["scan"][None], g)[0] >= 0.5)
                new = truth & ~now[None]
                new_true += new.sum((1, 2))
                n_fc += 1
                probs_here = {}
                for n, pr in preds.items():
                    fc = pr.forecast(h, n_samples=args.n_samples, generator=gen)
                    probs = fc.probs[:tau] if n not in calibrators else calibrators[n](fc.probs[:tau])
                    prob = transform_grids(probs, np.asarray(fc.frames)[:tau], pose, g)
                    probs_here[n] = prob
                    rel[n].update(prob, truth)
                    for t in ths:
                        p = prob >= t
                        a = acc[(n, t)]
                        a[0] += (p & truth).sum((1, 2))
                        a[1] += (p | truth).sum((1, 2))
                        a[2] += (p & new).sum((1, 2))
                        a[3] += (p & ~now[None]).sum((1, 2))
                near = int(new[4, fwd_rows, fwd_cols][:20, 12:52].sum())  # moved-into cells within 2 m ahead, not far walls coming into view
                if args.figure and near > best["new"]:
                    best = {"new": near, "truth": truth, "now": now, "probs": probs_here,
                            "where": f"{env_id} seed {seed} step {step - 1}"}

            rollout(env, GoalSeekingController(), seed, max_steps=args.steps, before_step=score, record=False)
            env.close()
    seeds = f"{args.first_seed}-{args.first_seed + args.seeds - 1}"
    print(f"forte-gym forecast-closed-loop: {n_fc} forecasts, envs {args.envs}, seeds {seeds}, "
          f"N_s={args.n_samples}, aggregate {aggregate}, {args.grid} grid, torch threads {args.torch_threads}, {platform.machine()} {os.cpu_count()} CPUs")
    ks = [0, 4, 9]
    table = {}
    print(f"{'predictor':10s} {'thr':>4s}  {'IoU k=1/5/10':22s} {'new recall k=1/5/10':24s} {'new precision k=1/5/10':24s}")
    for n in names:
        for t in ths:
            a = acc[(n, t)]
            iou = a[0] / np.maximum(a[1], 1)
            with np.errstate(invalid="ignore", divide="ignore"):
                rec = a[2] / new_true  # nan where nothing new appeared
                prec = a[2] / a[3]  # nan where nothing was forecast outside o_t

            table[f"{n}@{t:g}"] = {"iou": iou.tolist(), "new_recall": rec.tolist(), "new_precision": prec.tolist()}

            def fmt(x):
                return " / ".join(f"{x[k]:.3f}" for k in ks)

            print(f"{n:10s} {t:4.2f}  {fmt(iou):22s} {fmt(rec):24s} {fmt(prec):24s}")
    print(f"{'predictor':10s} {'Brier':>8s} {'Brier k=1/5/10':24s} {'ECE':>7s}  (every cell; base rate "
          f"{rel[names[0]].base_rate():.4f})")
    for n in names:
        r = rel[n]
        bk = " / ".join(f"{r.brier(k):.4f}" for k in ks)
        label = n + (" (cal.)" if n in calibrators else "")
        print(f"{label:10s} {r.brier():8.5f} {bk:24s} {r.ece():7.4f}")
        table.setdefault("calibration", {})[n] = {**r.to_dict(), "calibrator": calibration_files.get(n)}
    if args.reliability:
        plot_reliability(args.reliability, rel, f"{args.envs}, seeds {seeds}, {n_fc} forecasts, aggregate {aggregate}",
                         {n: n + (" (calibrated)" if n in calibrators else "") for n in names})
        print(f"wrote {args.reliability}")
    if args.fit_calibration:
        import dataclasses
        from pathlib import Path

        from forte_gym.metrics.calibration import from_stats

        for n in names:
            for method in ("temperature", "isotonic"):
                cal = from_stats(rel[n], method)
                cal = dataclasses.replace(cal, info={**cal.info, "predictor": n, "aggregate": aggregate, "envs": args.envs,
                                                     "seeds": seeds, "forecasts": n_fc, "n_samples": args.n_samples})
                path = cal.save(Path(args.fit_calibration) / f"{n}_{method}.json")
                extra = f" T = {cal.temperature:.3f}" if method == "temperature" else ""
                print(f"wrote {path}{extra}")
    if args.figure and best["new"] >= 0:
        plot_forecasts(args.figure, best, names)
        print(f"wrote {args.figure} ({best['where']})")
    if args.out:
        from pathlib import Path

        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"forecasts": n_fc, "envs": args.envs, "seeds": args.seeds,
                                              "n_samples": args.n_samples, "results": table}, indent=1))
    return 0


def plot_reliability(path: str, rel: dict, where: str, labels: dict[str, str]) -> None:
    """Observed occupancy frequency against forecast probability (every cell and layer), one
    curve per predictor, with the cells per bin below (log scale)."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, axc) = plt.subplots(2, 1, figsize=(4.6, 5.6), sharex=True, gridspec_kw={"height_ratios": [3, 1.2]})
    ax.plot([0, 1], [0, 1], color="grey", lw=0.8, ls="--", label="calibrated")
    for n, r in rel.items():
        mp, fr, c = r.curve(merge=max(1, r.n_bins // 10))  # 10 bins of 0.1
        keep = c >= 50  # bins with too few cells say nothing
        line, = ax.plot(mp[keep], fr[keep], marker="o", ms=3, lw=1.2,
                        label=f"{labels.get(n, n)}: Brier {r.brier():.4f}, ECE {r.ece():.4f}")
        axc.semilogy(mp, c, color=line.get_color(), lw=1)
    ax.set_ylabel("observed frequency")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(where.replace(", seeds", "\nseeds"), fontsize=7)
    axc.set_xlabel("forecast probability")
    axc.set_ylabel("cells")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_forecasts(path: str, best: dict, names: list[str], ks: tuple[int, ...] = (1, 5, 10)) -> None:
    """Rows: the true future and each predictor; columns: k. o_t in grey, the occupancy at t+k
    (truth) or its forecast probability (predictors) in colour; robot at the bottom centre,
    x (forward) up."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [("truth (oracle)", best["truth"].astype(float))] + [(n, best["probs"][n]) for n in names if n != "oracle"]
    fig, axes = plt.subplots(len(rows), len(ks), figsize=(2.3 * len(ks), 2.3 * len(rows)), squeeze=False)
    now = best["now"].astype(float)[:, ::-1]  # columns j grow with y (left): flip so left is left
    for r, (label, grids) in enumerate(rows):
        for c, k in enumerate(ks):
            ax = axes[r, c]
            ax.imshow(now, origin="lower", cmap="Greys", vmin=0, vmax=2.5)
            ax.imshow(np.ma.masked_less(grids[k - 1][:, ::-1], 0.05), origin="lower", cmap="viridis", vmin=0, vmax=1, alpha=0.9)
            ax.plot(31.5, 0, marker="^", color="red", ms=7)
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"k = {k} ({0.1 * k:.1f} s)", fontsize=9)
            if c == 0:
                ax.set_ylabel(label, fontsize=9)
    fig.suptitle(f"forecasts in the robot frame, {best['where']} (grey: o_t)", fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
