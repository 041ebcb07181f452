"""J_arr and J_dir of the two lanes' representative paths on every cycle where TSR re-decides,
in the directivity probes (docs/planning_ceiling.md, "Directivity"). Oracle forecast, 2 s
horizon, 3 s DWA rollouts, guidance paths 5 m ahead; seeds 0-9.

    python docs/results/directivity_probe/decision_costs.py ForteDirectivityProbeFast-v0
"""
from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np

import forte_gym  # noqa: F401  (registers the envs)
from forte_gym.geometry import transform_points
from policies import make_policy


def lane_costs(env_id: str, seeds: range = range(10), cycles: int = 200) -> np.ndarray:
    """(n, 4): J_arr oncoming, J_arr receding, J_dir oncoming, J_dir receding per decision cycle."""
    out = []
    for seed in seeds:
        env = gym.make(env_id)
        obs, _ = env.reset(seed=seed)
        receding_side = float(np.sign(env.unwrapped.crowd.pos[1, 1]))  # odd pedestrians recede
        policy = make_policy("forte-dwa", predictor="oracle", tau=20, dwa={"n_steps": 30}, tsr={"d_g": 5.0})
        policy.attach_env(env)
        for _ in range(cycles):
            action, _ = policy.predict(obs)
            obs, *_ = env.step(action)
            rec = policy.last_records[0]
            if rec.guidance.status == "reuse":
                continue
            lanes = {}
            for c in rec.guidance.representatives:
                xy = transform_points(rec.pose, c.path)
                beside = (xy[:, 0] > 3.2) & (xy[:, 0] < 8.0)
                if beside.any():
                    side = "rec" if np.sign(np.median(xy[beside, 1])) == receding_side else "onc"
                    lanes.setdefault(side, (c.J_arr, c.J_dir))
            if len(lanes) == 2:
                out.append((lanes["onc"][0], lanes["rec"][0], lanes["onc"][1], lanes["rec"][1]))
        env.close()
    return np.asarray(out, dtype=np.float64).reshape(-1, 4)


def main(env_id: str) -> None:
    a = lane_costs(env_id)
    print(f"{env_id}: {len(a)} decision cycles with both lanes")
    print(f"  J_arr oncoming > receding: {np.mean(a[:, 0] > a[:, 1]):.2f}, equal: {np.mean(a[:, 0] == a[:, 1]):.2f}")
    print(f"  J_dir non-zero: oncoming {np.mean(a[:, 2] != 0):.2f}, receding {np.mean(a[:, 3] != 0):.2f}; "
          f"J_dir oncoming > receding: {np.mean(a[:, 2] > a[:, 3]):.2f}")
    print(f"  median J_arr oncoming / receding {np.median(a[:, 0]):.2f} / {np.median(a[:, 1]):.2f}; "
          f"mean J_dir {a[:, 2].mean():.3f} / {a[:, 3].mean():.3f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "ForteDirectivityProbeFast-v0")
