"""python docs/results/timing/bf16_forecast.py: the shipped ldm-occ forecast in float32 and in bfloat16
(LDMPredictor(dtype="bfloat16")), interleaved call by call in one process, 2 torch threads.

Inputs: 10 histories from a ForteCorridor-v0 drive (seed 0, FORTE with cv-track driving); 3 rounds,
the first untimed; N_s = 8, per-cell max. Prints both medians, the largest per-cell difference of
the two forecasts and their agreement at 0.5 (IoU of the cells either marks).
"""
import os
import platform
import time

import gymnasium as gym
import numpy as np
import torch

import envs  # noqa: F401  (registers the envs)
from forte_gym.prediction.ldm.predictor import LDMPredictor
from policies import make_policy

torch.set_num_threads(2)
W = "forte_gym/assets/ldm_ogm_occ.safetensors"
predictors = {"float32": LDMPredictor(weights=W, threads=2, aggregate="max"),
              "bfloat16": LDMPredictor(weights=W, threads=2, aggregate="max", dtype="bfloat16")}
env = gym.make("ForteCorridor-v0")
driver = make_policy("forte-dwa", predictor="cv-track").attach_env(env)
obs, _ = env.reset(seed=0)
driver.reset()
histories = []
for t in range(60):
    act, _ = driver.predict(obs)
    obs, *_ = env.step(act)
    if t >= 10 and t % 5 == 0:
        histories.append(driver._states[0].history.as_history())
times = {k: [] for k in predictors}
diff, iou = [], []
for rnd in range(3):
    for h in histories:
        out = {}
        for name, pred in predictors.items():
            t0 = time.perf_counter()
            out[name] = pred.forecast(h, n_samples=8, generator=torch.Generator().manual_seed(rnd)).probs
            if rnd:
                times[name].append(time.perf_counter() - t0)
        a, b = out["float32"] >= 0.5, out["bfloat16"] >= 0.5
        diff.append(float(np.abs(out["float32"] - out["bfloat16"]).max()))
        iou.append((a & b).sum() / max((a | b).sum(), 1))
for name, ts in times.items():
    print(f"{name:9s} median {1e3 * np.median(ts):.1f} ms, p90 {1e3 * np.percentile(ts, 90):.1f} ms ({len(ts)} calls)")
print(f"largest per-cell difference: median {np.median(diff):.3f}, max {max(diff):.3f}; IoU at 0.5: min {min(iou):.3f}")
print(platform.processor() or platform.machine(), "torch threads 2, load", os.getloadavg())
