"""The MPPI known-answer scene of tests/test_planning_mppi.py as a picture: a walker crosses
0.8 m ahead at 1 m/s while the robot drives at 0.5 m/s; one MPPI cycle, its best sampled
rollouts, the chosen sequence (states coloured by time) and the walker's forecast discs at the
same instants, and the chosen speed profile.

    python docs/results/mppi/crossing_figure.py --out docs/results/mppi/crossing.png
"""
from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from forte_gym.mapping.grid import WIDE_GRID
    from forte_gym.planning.mppi import MPPIParams, MPPIPlanner

    tau, r_w = 20, 0.25
    p = MPPIParams(tau=tau)
    t = 0.1 * np.arange(1, tau + 1)
    walker = np.column_stack([np.full_like(t, 0.8), 1.2 - t])
    c = WIDE_GRID.cell_centers()
    f = (np.hypot(c[None, ..., 0] - walker[:, None, None, 0], c[None, ..., 1] - walker[:, None, None, 1]) < r_w)
    path = np.column_stack([np.linspace(0, 3, 31), np.zeros(31)])
    res = MPPIPlanner(p, seed=3).plan(np.zeros((64, 64)), f.astype(float), path, 0.5, 0.0,
                                      local_map=np.zeros((64, 64)), forecast_grid=WIDE_GRID, goal=np.array([6.0, 0.0]))
    fig, ax = plt.subplots(1, 2, figsize=(10, 4), gridspec_kw={"width_ratios": [1.3, 1]})
    cmap = plt.get_cmap("viridis")
    for s in res.samples:
        ax[0].plot(s[:, 0], s[:, 1], color="0.75", lw=0.8)
    tt = 0.1 * np.arange(1, p.n_steps + 1)
    wx = np.column_stack([np.full_like(tt, 0.8), 1.2 - tt])
    for k in range(0, p.n_steps, 3):
        col = cmap(k / (p.n_steps - 1))
        ax[0].add_patch(plt.Circle(wx[k], r_w, fc="none", ec=col, lw=1.0, ls="--"))
        ax[0].add_patch(plt.Circle(res.trajectory[k + 1, :2], 0.18, fc=col, ec="none", alpha=0.5))
    ax[0].plot(path[:, 0], path[:, 1], color="g", lw=2, label="guidance path")
    ax[0].plot(res.trajectory[:, 0], res.trajectory[:, 1], color="b", lw=2, label="chosen sequence")
    ax[0].set_aspect("equal")
    ax[0].set_xlim(-0.3, 2.0)
    ax[0].set_ylim(-1.6, 1.4)
    ax[0].set_xlabel("x m (robot frame)")
    ax[0].set_ylabel("y m")
    ax[0].legend(fontsize=8, loc="lower right")
    ax[0].set_title("walker (dashed, 1 m/s) and robot (filled) every 0.3 s,\ncolour = time; grey: best samples")
    ax[1].step(np.arange(p.n_steps) * p.model_dt, res.controls[:, 0], where="post", label="v m/s")
    ax[1].step(np.arange(p.n_steps) * p.model_dt, res.controls[:, 1], where="post", label="omega rad/s")
    ax[1].set_xlabel("t s")
    ax[1].set_title(f"chosen sequence: first command v = {res.v:.2f} m/s (from 0.5)")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}: status {res.status}, cost {res.cost:.2f}")


if __name__ == "__main__":
    main()
