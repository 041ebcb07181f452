"""Where each forecast puts a walker K steps ahead, against where it truly goes (stop 41).

    python docs/results/static_map/walker_forecast.py ENV SEEDS [K] [THRESHOLD]

The robot drives ENV (invisible crowd) with the data-collection controller, 400 steps at most;
every third step ldm-occ (its N_s = 8 samples and their fraction, as FORTE's DWA reads them),
cv-track and the oracle forecast from the same history, with the static map's binary threshold
THRESHOLD (default 0.5) for the first two.
Per walker in the forward grid at t and t+K (true states), isolated (no other walker within
1.2 m of it at t+K): the forecast's probability mass in a box along its true displacement d
(from its position at t to t + 2 d, +-0.4 m across), its centroid s along d (s/|d| = 1: on
time, < 1: lags), the share of that box's mass within 0.35 m of the true position, and the
share of the samples with a cell at 0.5 or more within 0.35 m of it ("showing it there").
"Oncoming": moving toward the robot; "receding": any other heading.
"""
import sys

import gymnasium as gym
import numpy as np
import torch

import forte_gym  # noqa: F401
from forte_gym.geometry import inverse_transform_points
from forte_gym.mapping.grid import DEFAULT_GRID as G
from forte_gym.mapping.history import HistoryBuffer
from forte_gym.mapping.transform import transform_grids
from forte_gym.prediction.base import consumed_kwargs, make_predictor
from forte_gym.rollout import rollout
from forte_gym.sim.controllers import GoalSeekingController

torch.set_num_threads(1)
env_id, seeds = sys.argv[1], [int(s) for s in sys.argv[2].split(",")]
K = int(sys.argv[3]) if len(sys.argv) > 3 else 10
thr = float(sys.argv[4]) if len(sys.argv) > 4 else None
names = ["ldm-occ", "cv-track"]
preds = {n: make_predictor(n, static_threshold=thr, **consumed_kwargs(n, tau=10, grid=G, aggregate="fraction",
                                                                   with_base=False, keep_samples=True)) for n in names}
centres = G.cell_centers()  # (64, 64, 2) robot frame
res = {(n, kind): [] for n in names + ["oracle"] for kind in ("oncoming", "receding")}
gen = torch.Generator().manual_seed(0)


def inside(p):
    return (p[:, 0] > 0.3) & (p[:, 0] < 6.1) & (np.abs(p[:, 1]) < 2.9)


for seed in seeds:
    env = gym.make(env_id)
    orc = make_predictor("oracle", tau=10, grid=G)
    orc.attach_env(env)
    hl = max(int(getattr(p, "history_length", None) or 10) for p in preds.values())
    hb, step = HistoryBuffer(hl, 0.1), [0]

    def score(obs, env, hb=hb, step=step, hl=hl, orc=orc):
        hb.push(obs["scan"], obs["pose"], obs["velocity"])
        step[0] += 1
        if step[0] - 1 < hl or (step[0] - 1) % 3:
            return
        u = env.unwrapped
        pose = np.asarray(obs["pose"], np.float64)
        now = u.crowd.states()
        fut = u.privileged_future_humans(K)[K - 1]
        p0, pk = inverse_transform_points(pose, now[:, :2]), inverse_transform_points(pose, fut[:, :2])
        ok = inside(p0) & inside(pk)
        gaps = np.linalg.norm(pk[:, None] - pk[None], axis=-1) + 10 * np.eye(len(pk))
        ok &= gaps.min(1) > 1.2
        if not ok.any():
            return
        h = hb.as_history()
        probs, samp = {}, {}
        for n, pr in preds.items():
            fc = pr.forecast(h, n_samples=8, generator=gen)
            fr = np.asarray(fc.frames)[:10]
            probs[n] = transform_grids(fc.probs[:10], fr, pose, G)[K - 1]
            ss = fc.samples if fc.samples is not None else fc.probs[None]
            samp[n] = np.stack([transform_grids(x[:10], fr, pose, G)[K - 1] for x in ss])
        fo = orc.forecast(h, n_samples=1)
        probs["oracle"] = transform_grids(fo.probs[:10], np.asarray(fo.frames)[:10], pose, G)[K - 1]
        samp["oracle"] = probs["oracle"][None]
        for i in np.flatnonzero(ok):
            d = pk[i] - p0[i]
            L = np.linalg.norm(d)
            if L < 0.4:
                continue
            e = d / L
            rel = centres - p0[i]
            s = rel @ e
            q = rel @ np.array([-e[1], e[0]])
            box = (s > -0.3) & (s < 2 * L + 0.3) & (np.abs(q) < 0.4)
            near = np.linalg.norm(centres - pk[i], axis=-1) < 0.35
            toward = -(p0[i] @ e) / max(np.linalg.norm(p0[i]), 1e-6) > 0.3  # moving toward the robot
            kind = "oncoming" if toward else "receding"
            for n in names + ["oracle"]:
                m = probs[n][box]
                shown = float(np.mean([(x[near] >= 0.5).any() for x in samp[n]]))
                if m.sum() < 1e-6:
                    res[(n, kind)].append((np.nan, 0.0, 0.0, L, shown))
                    continue
                res[(n, kind)].append(((m * s[box]).sum() / m.sum() / L, m.sum(), probs[n][box & near].sum() / m.sum(), L, shown))

    rollout(env, GoalSeekingController(), seed, max_steps=400, before_step=score, record=False)
    env.close()

print(env_id, "seeds", seeds, "k =", K, "static threshold", thr or 0.5)
for (n, kind), v in res.items():
    a = np.array(v)
    if not len(a):
        continue
    r = a[:, 0]
    if np.isnan(r).all():
        print(f"{n:9s} {kind:9s} n {len(a):4d}: no forecast mass in any box")
        continue
    print(f"{n:9s} {kind:9s} n {len(a):4d} |d| {a[:, 3].mean():.2f} m  centroid s/|d| median {np.nanmedian(r):.2f} "
          f"mean {np.nanmean(r):.2f}  box mass {a[:, 1].mean():.1f} cells  share near truth {a[:, 2].mean():.2f}  samples showing it there {a[:, 4].mean():.2f}  empty {np.isnan(r).mean():.2f}")
