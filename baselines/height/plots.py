"""The learning-curve figure of a ``train-height`` run, made from its ``eval_log.csv``."""
from __future__ import annotations

import csv
from pathlib import Path


def read_eval_log(path: str | Path) -> dict[str, list[float]]:
    """Columns of an ``eval_log.csv`` as float lists."""
    rows = list(csv.DictReader(Path(path).open()))
    return {k: [float(r[k]) for r in rows] for k in (rows[0] if rows else {})}


def plot_learning_curve(eval_log: str | Path, out_png: str | Path, title: str = "HEIGHT-style PPO") -> Path:
    """Held-out success rate (%) and mean HEIGHT return vs env steps, the untrained policy
    (step 0) marked; saved as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = read_eval_log(eval_log)
    steps = [s / 1e3 for s in log["timesteps"]]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.4))
    ax1.plot(steps, [100 * s for s in log["success_rate"]], "o-", color="tab:green")
    ax1.axhline(100 * log["success_rate"][0], ls="--", color="grey", lw=1, label="untrained")
    ax1.set(xlabel="env steps (k)", ylabel="held-out success rate (%)", ylim=(-2, 102))
    ax1.legend(loc="upper left", fontsize=8)
    ax2.plot(steps, log["mean_return"], "o-", color="tab:blue")
    ax2.axhline(log["mean_return"][0], ls="--", color="grey", lw=1, label="untrained")
    ax2.set(xlabel="env steps (k)", ylabel="held-out mean return (HEIGHT reward)")
    ax2.legend(loc="upper left", fontsize=8)
    fig.suptitle(f"{title}: {len(steps)} evaluations on held-out seeds", fontsize=10)
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=120)
    plt.close(fig)
    return out_png
