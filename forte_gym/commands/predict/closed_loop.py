"""The closed-loop mode of ``forte-gym predict-bench`` (``--closed-loop``): forecast quality along
simulated drives, against the oracle.

The dataset mode (``--data``) scores whole grids, where walls dominate. This mode asks what a
planner needs: does the forecast show *where occupancy will be that is not there now*? A robot
drives with the data-collection controller (``forte_gym.sim.controllers.GoalSeekingController``)
through the given envs; every ``--every`` steps each predictor forecasts from the same history
and the privileged oracle gives the true future occupancy; both are brought into the current
robot frame (``transform_grids``) and thresholded (a cell is occupied at or above the
threshold). Per layer k it reports

* ``IoU``: intersection over union of all occupied cells;
* ``new recall``: the fraction of truly occupied cells at t+k that are not occupied now (o_t,
  dilated by one cell) which the forecast marks, i.e. predicted *motion*;
* ``new precision``: the fraction of forecast cells outside o_t that are truly occupied.

copy-last has new recall 0 by construction; the oracle has 1 everywhere. The counts are the
dataset mode's (``forte_gym.metrics.prediction.occupancy_counts`` and ``motion_counts`` with
``dilation=1``), summed over every forecast of the drives.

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
import json
import os
import platform
from pathlib import Path
from typing import Any

import numpy as np

TAU = 10  # the layers scored (every predictor must forecast at least these)
KS = (0, 4, 9)  # the layers printed: k = 1, 5, 10


class ClosedLoop:
    """The predictors of one closed-loop run and the sums of their scores over every forecast:
    ``counts[(name, threshold)]`` (7, tau) = occupancy counts (intersection, union) then the
    motion counts (``forte_gym.metrics.prediction``); ``rel[name]`` the reliability statistics."""

    def __init__(self, args: argparse.Namespace) -> None:
        import torch

        from forte_gym.mapping.grid import DEFAULT_GRID, sub_grid_slices
        from forte_gym.metrics.calibration import Calibrator, ReliabilityStats
        from forte_gym.prediction.base import consumed_kwargs, make_predictor
        from policies.forte import FORECAST_GRIDS, FORTE_SAMPLE_AGGREGATE

        self.args = args
        self.names = [p.strip() for p in args.methods.split(",") if p.strip()]
        self.ths = [float(t) for t in args.motion_thresholds.split(",") if t.strip()]
        self.grid = g = FORECAST_GRIDS[args.grid]
        if g != DEFAULT_GRID and args.figure:
            raise SystemExit("--figure draws the forward grid; leave out --grid wide")
        self.fwd = sub_grid_slices(g, DEFAULT_GRID)
        self.aggregate = args.aggregate or FORTE_SAMPLE_AGGREGATE
        pk = json.loads(args.predictor_kwargs)
        # each predictor gets what its registry entry consumes (as the FORTE policy hands it)
        self.preds = {n: make_predictor(n, **{**consumed_kwargs(n, tau=TAU, grid=g, aggregate=self.aggregate),
                                              **pk.get(n, {})}) for n in self.names}
        short = [n for n, pr in self.preds.items() if pr.tau < TAU]
        if short:
            raise SystemExit(f"predictor(s) {short} forecast fewer than {TAU} layers")
        self.history_length = max([TAU] + [int(getattr(pr, "history_length", None) or TAU)
                                           for pr in self.preds.values()])
        self.calibration_files = json.loads(args.calibration)
        self.calibrators = {n: Calibrator.load(f) for n, f in self.calibration_files.items()}
        unknown = sorted(set(self.calibrators) - set(self.names))
        if unknown:
            raise SystemExit(f"--calibration names {unknown}, not among --methods {self.names}")
        self.counts = {(n, t): np.zeros((7, TAU)) for n in self.names for t in self.ths}
        self.rel = {n: ReliabilityStats(TAU) for n in self.names}
        self.gen = torch.Generator().manual_seed(int(args.seed))
        self.n_fc = 0
        self.best: dict[str, Any] = {"new": -1}  # the forecast drawn by --figure

    def drive(self, env_id: str, seed: int) -> None:
        """One episode of the goal-seeking controller in ``env_id``, scored every ``--every`` steps."""
        import gymnasium as gym

        from forte_gym.mapping.history import HistoryBuffer
        from forte_gym.prediction.base import make_predictor
        from forte_gym.rollout import rollout
        from forte_gym.sim.controllers import GoalSeekingController

        env = gym.make(env_id)
        oracle = make_predictor("oracle", tau=TAU, grid=self.grid)
        oracle.attach_env(env)
        for pr in self.preds.values():  # an "oracle" among the predictors is scored too (all 1)
            if hasattr(pr, "attach_env"):
                pr.attach_env(env)
        hb, step = HistoryBuffer(self.history_length, 0.1), 0

        def before(obs, env) -> None:
            nonlocal step
            hb.push(obs["scan"], obs["pose"], obs["velocity"])
            step += 1
            if step - 1 >= self.history_length and not (step - 1) % self.args.every:
                self.score(obs, hb.as_history(), oracle, f"{env_id} seed {seed} step {step - 1}")

        rollout(env, GoalSeekingController(), seed, max_steps=self.args.steps, before_step=before, record=False)
        env.close()

    def score(self, obs: Any, h: Any, oracle: Any, where: str) -> None:
        """Every predictor's forecast from history ``h`` against the oracle's, in the robot frame now."""
        from forte_gym.mapping.ogm import scans_to_ogm
        from forte_gym.mapping.transform import transform_grids
        from forte_gym.metrics.prediction import away_from, motion_counts, occupancy_counts

        pose, g = np.asarray(obs["pose"], dtype=np.float64), self.grid
        fo = oracle.forecast(h, n_samples=1)
        truth = transform_grids(fo.probs, fo.frames, pose, g) >= 0.5
        o_t = scans_to_ogm(obs["scan"][None], g)[0]
        away = away_from(o_t, 1, inclusive=True)
        self.n_fc += 1
        probs_here = {}
        for n, pr in self.preds.items():
            fc = pr.forecast(h, n_samples=self.args.n_samples, generator=self.gen)
            probs = fc.probs[:TAU] if n not in self.calibrators else self.calibrators[n](fc.probs[:TAU])
            prob = transform_grids(probs, np.asarray(fc.frames)[:TAU], pose, g)
            probs_here[n] = prob
            self.rel[n].update(prob, truth)
            for t in self.ths:
                self.counts[(n, t)] += np.concatenate([occupancy_counts(prob, truth, t, inclusive=True),
                                                       motion_counts(prob, truth, o_t, t, inclusive=True)])
        new = truth & away[None]
        rows, cols = self.fwd
        near = int(new[4, rows, cols][:20, 12:52].sum())  # moved-into cells within 2 m ahead, not far walls coming into view
        if self.args.figure and near > self.best["new"]:
            self.best = {"new": near, "truth": truth, "now": ~away, "probs": probs_here, "where": where}

    def table(self) -> dict[str, Any]:
        """Per ``name@threshold``: IoU, new recall and new precision per layer (lists of tau)."""
        from forte_gym.metrics.prediction import motion_scores

        out = {}
        for n in self.names:
            for t in self.ths:
                c = self.counts[(n, t)]
                m = motion_scores(c[2:])
                out[f"{n}@{t:g}"] = {"iou": (c[0] / np.maximum(c[1], 1)).tolist(), "new_recall": m["new_recall"].tolist(),
                                     "new_precision": m["new_precision"].tolist()}
        return out


def _print_scores(loop: ClosedLoop, table: dict[str, Any]) -> None:
    def fmt(x):
        return " / ".join(f"{x[k]:.3f}" for k in KS)

    print(f"{'predictor':10s} {'thr':>4s}  {'IoU k=1/5/10':22s} {'new recall k=1/5/10':24s} {'new precision k=1/5/10':24s}")
    for n in loop.names:
        for t in loop.ths:
            r = table[f"{n}@{t:g}"]
            print(f"{n:10s} {t:4.2f}  {fmt(r['iou']):22s} {fmt(r['new_recall']):24s} {fmt(r['new_precision']):24s}")
    print(f"{'predictor':10s} {'Brier':>8s} {'Brier k=1/5/10':24s} {'ECE':>7s}  (every cell; base rate "
          f"{loop.rel[loop.names[0]].base_rate():.4f})")
    for n in loop.names:
        r = loop.rel[n]
        bk = " / ".join(f"{r.brier(k):.4f}" for k in KS)
        label = n + (" (cal.)" if n in loop.calibrators else "")
        print(f"{label:10s} {r.brier():8.5f} {bk:24s} {r.ece():7.4f}")
        table.setdefault("calibration", {})[n] = {**r.to_dict(), "calibrator": loop.calibration_files.get(n)}


def _fit_calibration(loop: ClosedLoop, folder: str, seeds: str) -> None:
    """A temperature and an isotonic calibrator per predictor, fitted on these drives, into ``folder``."""
    import dataclasses

    from forte_gym.metrics.calibration import from_stats

    a = loop.args
    for n in loop.names:
        for method in ("temperature", "isotonic"):
            cal = from_stats(loop.rel[n], method)
            cal = dataclasses.replace(cal, info={**cal.info, "predictor": n, "aggregate": loop.aggregate, "envs": a.envs,
                                                 "seeds": seeds, "forecasts": loop.n_fc, "n_samples": a.n_samples})
            path = cal.save(Path(folder) / f"{n}_{method}.json")
            extra = f" T = {cal.temperature:.3f}" if method == "temperature" else ""
            print(f"wrote {path}{extra}")


def run_closed_loop(args: argparse.Namespace) -> int:
    """The closed-loop mode (module docstring) with its resolved options ``args``."""
    from forte_gym.threads import set_torch_threads

    set_torch_threads(args.threads)
    loop = ClosedLoop(args)
    for env_id in [e.strip() for e in args.envs.split(",") if e.strip()]:
        for seed in range(args.first_seed, args.first_seed + args.episodes):
            loop.drive(env_id, seed)
    seeds = f"{args.first_seed}-{args.first_seed + args.episodes - 1}"
    print(f"forte-gym predict-bench --closed-loop: {loop.n_fc} forecasts, envs {args.envs}, seeds {seeds}, "
          f"N_s={args.n_samples}, aggregate {loop.aggregate}, {args.grid} grid, torch threads {args.threads}, "
          f"{platform.machine()} {os.cpu_count()} CPUs")
    table = loop.table()
    _print_scores(loop, table)
    if args.reliability:
        plot_reliability(args.reliability, loop.rel, f"{args.envs}, seeds {seeds}, {loop.n_fc} forecasts, aggregate "
                         f"{loop.aggregate}", {n: n + (" (calibrated)" if n in loop.calibrators else "") for n in loop.names})
        print(f"wrote {args.reliability}")
    if args.fit_calibration:
        _fit_calibration(loop, args.fit_calibration, seeds)
    if args.figure and loop.best["new"] >= 0:
        plot_forecasts(args.figure, loop.best, loop.names)
        print(f"wrote {args.figure} ({loop.best['where']})")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"forecasts": loop.n_fc, "envs": args.envs, "seeds": args.episodes,
                                              "n_samples": args.n_samples, "results": table}, indent=1))
    return 0


def plot_reliability(path: str, rel: dict, where: str, labels: dict[str, str]) -> None:
    """Observed occupancy frequency against forecast probability (every cell and layer), one
    curve per predictor, with the cells per bin below (log scale)."""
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
