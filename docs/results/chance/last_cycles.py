"""python docs/results/chance/last_cycles.py ENV SEED [PREDICTOR]: the last cycles before an episode ends.

Reruns FORTE (DWA), the default unless PREDICTOR is given, on ENV with SEED (invisible crowd, as
eval-nav runs it) and prints its last 25 control cycles: DWA's status, the command, the fraction
of the forecast samples the chosen rollout meets (p_best), the least fraction among the
admissible rollouts and how many were admissible; then one SUMMARY line over the last 2 s
(20 cycles): the share in static_only, the mean speed command and p_best's mean and maximum.
"""
import sys

import gymnasium as gym
import numpy as np
import torch

import envs  # noqa: F401  (registers the envs)
from policies import make_policy

torch.set_num_threads(1)
env_id, seed = sys.argv[1], int(sys.argv[2])
options = {} if len(sys.argv) < 4 else {"predictor": sys.argv[3]}
env = gym.make(env_id)
policy = make_policy("forte-dwa", **options).attach_env(env)
obs, _ = env.reset(seed=seed)
policy.reset()
rows = []
while True:
    action, _ = policy.predict(obs)
    r = policy._states[0].last.local  # the DWAResult of this cycle
    p = r.cost_terms.get("collision_prob")
    p_best = float(p[r.best_index]) if p is not None and r.best_index >= 0 else np.nan
    p_min = float(p[r.admissible].min()) if p is not None and r.admissible.any() else np.nan
    rows.append((r.status, float(action[0]), float(action[1]), p_best, p_min, int(r.admissible.sum())))
    obs, _, term, trunc, info = env.step(action)
    if term or trunc:
        break
print(env_id, seed, info.get("outcome"), f"{len(rows)} cycles")
for i, row in enumerate(rows[-25:], start=max(len(rows) - 25, 0)):
    status, v, w, p_best, p_min, n_adm = row
    print(f"{i} {status:12s} v {v:.2f} w {w:+.2f} p_best {p_best:.3f} p_min_admissible {p_min:.3f} admissible {n_adm}")
last = rows[-20:]
share = np.mean([r[0] == "static_only" for r in last])
v_mean = np.mean([r[1] for r in last])
print("SUMMARY", env_id, seed, info.get("outcome"), len(rows),
      f"last 2 s: static_only {share:.2f}, mean v {v_mean:.2f}, "
      f"p_best mean {np.nanmean([r[3] for r in last]):.3f} max {np.nanmax([r[3] for r in last]):.3f}")
