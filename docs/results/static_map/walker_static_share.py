"""How much of each walker the Bayesian static map calls static, by the way it walks (stop 41).

    python docs/results/static_map/walker_static_share.py ENV SEEDS [THRESHOLD]

The robot drives ENV (invisible crowd) with the data-collection controller for seeds SEEDS
(comma-separated), 400 steps at most. Every third step, for each walker inside the forward grid
(true states): the share of its occupied cells in o_t (within its radius + 0.15 m) that the
static map m_t of the last 10 scans marks static at THRESHOLD (default 0.5, the pipeline's).
Walkers are "oncoming" (moving toward the robot), "receding" (any other heading) or "slow"
(under 0.3 m/s).
"""
import sys

import gymnasium as gym
import numpy as np

import forte_gym  # noqa: F401
from forte_gym.geometry import inverse_transform_points, rotate_vectors
from forte_gym.mapping.grid import DEFAULT_GRID as G
from forte_gym.mapping.history import HistoryBuffer
from forte_gym.mapping.pipeline import prepare_forte_inputs
from forte_gym.mapping.static_map import static_params
from forte_gym.rollout import rollout
from forte_gym.sim.controllers import GoalSeekingController

env_id, seeds = sys.argv[1], [int(s) for s in sys.argv[2].split(",")]
params = static_params(float(sys.argv[3]) if len(sys.argv) > 3 else None)
centres = G.cell_centers()
res = {"oncoming": [], "receding": [], "slow": []}


for seed in seeds:
    env = gym.make(env_id)
    hb, step = HistoryBuffer(10, 0.1), [0]

    def score(obs, env, hb=hb, step=step):
        hb.push(obs["scan"], obs["pose"], obs["velocity"])
        step[0] += 1
        if step[0] - 1 < 10 or (step[0] - 1) % 3:
            return
        pose = np.asarray(obs["pose"], np.float64)
        st = env.unwrapped.crowd.states()
        inp = prepare_forte_inputs(hb.as_history(), params=params)
        now, static = inp.past_ogm[-1] >= 0.5, inp.static_binary >= 0.5
        p0 = inverse_transform_points(pose, st[:, :2])
        v = rotate_vectors(-pose[2], st[:, 2:4])
        for i in range(len(st)):
            if not (0.3 < p0[i, 0] < 6.1 and abs(p0[i, 1]) < 2.9):
                continue
            disc = np.linalg.norm(centres - p0[i], axis=-1) < st[i, 4] + 0.15
            occ = now & disc
            if occ.sum() < 2:
                continue
            speed = np.linalg.norm(v[i])
            toward = -(p0[i] @ v[i]) / max(np.linalg.norm(p0[i]) * speed, 1e-6)
            kind = "slow" if speed < 0.3 else ("oncoming" if toward > 0.3 else "receding")
            res[kind].append((static[occ].mean(), speed))

    rollout(env, GoalSeekingController(), seed, max_steps=400, before_step=score, record=False)
    env.close()
for kind, v in res.items():
    a = np.array(v)
    if len(a):
        print(f"{env_id} threshold {params.threshold} {kind:9s} n {len(a):4d} speed {a[:, 1].mean():.2f} m/s  share of its cells static: mean {a[:, 0].mean():.2f}, "
              f"walker-views with >half static {np.mean(a[:, 0] > 0.5):.2f}")
