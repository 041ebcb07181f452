"""The learning-curve figure of a ``train-height`` run, made from its ``eval_log.csv`` (held-out
evaluations) and, where present, SB3's ``progress.csv`` (the training rollouts)."""
from __future__ import annotations

import csv
import math
from pathlib import Path

ROLLOUT_KEYS = ("time/total_timesteps", "rollout/success_rate", "rollout/ep_rew_mean")


def read_eval_log(path: str | Path) -> dict[str, list[float]]:
    """Columns of an ``eval_log.csv`` as float lists."""
    rows = list(csv.DictReader(Path(path).open()))
    return {k: [float(r[k]) for r in rows] for k in (rows[0] if rows else {})}


def read_rollout_log(run: str | Path) -> dict[str, list[float]]:
    """The training rollouts' curve of a run folder: env steps, success rate and mean return of
    SB3's last-100-episode window, one row per PPO update, from ``progress.csv`` and the
    ``progress_until_<steps>.csv`` files a resumed run keeps (rows without episodes yet are
    skipped; sorted by steps, a step count logged twice keeps its later row)."""
    run = Path(run)
    files = sorted(run.glob("progress_until_*.csv"), key=lambda p: int(p.stem.rsplit("_", 1)[1]))
    by_step: dict[float, tuple[float, float]] = {}
    for f in [*files, run / "progress.csv"]:
        if not f.is_file():
            continue
        for r in csv.DictReader(f.open()):
            vals = [r.get(k, "") for k in ROLLOUT_KEYS]
            if all(v not in ("", None) for v in vals):
                step, succ, ret = (float(v) for v in vals)
                if not (math.isnan(succ) or math.isnan(ret)):
                    by_step[step] = (succ, ret)
    steps = sorted(by_step)
    return {"timesteps": steps, "success_rate": [by_step[s][0] for s in steps],
            "mean_return": [by_step[s][1] for s in steps]}


def plot_learning_curve(eval_log: str | Path, out_png: str | Path, title: str = "HEIGHT-style PPO",
                        rollouts: dict[str, list[float]] | None = None) -> Path:
    """Held-out success rate (%) and mean HEIGHT return vs env steps, the untrained policy
    (step 0) marked; with ``rollouts`` (:func:`read_rollout_log`) the training episodes'
    100-episode running curve is drawn behind them. Saved as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = read_eval_log(eval_log)
    steps = [s / 1e3 for s in log["timesteps"]]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.4))
    if rollouts and rollouts["timesteps"]:
        r_steps = [s / 1e3 for s in rollouts["timesteps"]]
        ax1.plot(r_steps, [100 * s for s in rollouts["success_rate"]], color="tab:green", alpha=0.35, lw=1,
                 label="training episodes (last 100)")
        ax2.plot(r_steps, rollouts["mean_return"], color="tab:blue", alpha=0.35, lw=1,
                 label="training episodes (last 100)")
    ax1.plot(steps, [100 * s for s in log["success_rate"]], "o-", color="tab:green", label="held-out, deterministic")
    ax1.axhline(100 * log["success_rate"][0], ls="--", color="grey", lw=1, label="untrained")
    ax1.set(xlabel="env steps (k)", ylabel="success rate (%)", ylim=(-2, 102))
    ax1.legend(loc="upper left", fontsize=7)
    ax2.plot(steps, log["mean_return"], "o-", color="tab:blue", label="held-out, deterministic")
    ax2.axhline(log["mean_return"][0], ls="--", color="grey", lw=1, label="untrained")
    ax2.set(xlabel="env steps (k)", ylabel="mean return (HEIGHT reward)")
    ax2.legend(loc="upper left", fontsize=7)
    fig.suptitle(f"{title}: {len(steps)} evaluations on held-out seeds", fontsize=10)
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=120)
    plt.close(fig)
    return out_png


def write_rollout_log(run: str | Path, out_csv: str | Path) -> Path:
    """The training rollouts' curve of a run folder (:func:`read_rollout_log`) as a small CSV
    (``timesteps,success_rate,mean_return``), the part of SB3's logs worth keeping."""
    log = read_rollout_log(run)
    out_csv = Path(out_csv)
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    with out_csv.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(("timesteps", "success_rate", "mean_return"))
        for row in zip(log["timesteps"], log["success_rate"], log["mean_return"]):
            w.writerow((int(row[0]), round(row[1], 4), round(row[2], 3)))
    return out_csv


def keep_run_records(run: str | Path, dest: str | Path) -> Path:
    """Copy what a training run folder's figures need into ``dest`` (committed; the run folder
    is not): its ``eval_log.csv`` and ``config.json``, and the rollout curve as ``rollouts.csv``
    (:func:`write_rollout_log`)."""
    import shutil

    run, dest = Path(run), Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    for f in ("eval_log.csv", "config.json"):
        shutil.copy(run / f, dest / f)
    write_rollout_log(run, dest / "rollouts.csv")
    return dest


def plot_run_comparison(runs: dict[str, tuple[str | Path, str | Path | None]], out_png: str | Path,
                        title: str = "HEIGHT-style PPO: training configurations") -> Path:
    """Several runs side by side: held-out mean return and success rate (markers, from each
    ``eval_log.csv``) and the training episodes' success rate (lines, from a rollout CSV of
    :func:`write_rollout_log`, if given). ``runs`` maps a label to (eval log, rollout CSV or None)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.4))
    for i, (label, (eval_log, rollout_csv)) in enumerate(runs.items()):
        color = f"C{i}"
        log = read_eval_log(eval_log)
        steps = [s / 1e3 for s in log["timesteps"]]
        axes[0].plot(steps, log["mean_return"], "o-", color=color, label=label)
        axes[1].plot(steps, [100 * s for s in log["success_rate"]], "o-", color=color, label=label)
        if rollout_csv is not None and Path(rollout_csv).is_file():
            r = read_eval_log(rollout_csv)
            axes[2].plot([s / 1e3 for s in r["timesteps"]], [100 * s for s in r["success_rate"]], color=color,
                         lw=1, label=label)
    axes[0].set(xlabel="env steps (k)", ylabel="held-out mean return")
    axes[1].set(xlabel="env steps (k)", ylabel="held-out success rate (%)", ylim=(-2, 52))
    axes[2].set(xlabel="env steps (k)", ylabel="training episodes' success (%, last 100)", ylim=(-1, 26))
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.2, 1, 1))
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=120)
    plt.close(fig)
    return out_png
