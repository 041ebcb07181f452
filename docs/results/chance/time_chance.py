"""python docs/results/chance/time_chance.py [THREADS]: the per-stage cost of DWA's chance constraint.

Two FORTE (DWA) policies with ldm-occ, without and with dwa.chance_alpha = 0.25, are fed the same
observations (the env is driven by the first) in one process, so their stage medians are side by
side under the same load: ForteScenario3-v0, the paper's crowd setting, seed 1, up to 120 cycles,
the first 5 left out.
"""
import os
import platform
import sys

import gymnasium as gym
import torch

from policies import make_policy

torch.set_num_threads(int(sys.argv[1]) if len(sys.argv) > 1 else 2)
env = gym.make("ForteScenario3-v0", crowd_model="pedsim", robot_interaction="visible")
plain = make_policy("forte-dwa", predictor="ldm-occ", dwa={"chance_alpha": None}).attach_env(env)
chance = make_policy("forte-dwa", predictor="ldm-occ", dwa={"chance_alpha": 0.25}).attach_env(env)
obs, _ = env.reset(seed=1)
plain.reset()
chance.reset()
for _ in range(120):
    act, _ = plain.predict(obs)
    chance.predict(obs)
    obs, _, term, trunc, _ = env.step(act)
    if term or trunc:
        break
SKIP = 5
for name, p in (("aggregate only", plain), ("chance_alpha=0.25", chance)):
    s = p.timing_summary(p.timings[SKIP:])
    print(f"{name:18s} " + "  ".join(f"{k} {v:.1f}" for k, v in s.items()), f"(cycles {len(p.timings) - SKIP})")
print(platform.processor() or platform.machine(), "torch threads", torch.get_num_threads(), "load", os.getloadavg())
