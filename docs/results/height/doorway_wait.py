"""Does the HEIGHT-style agent wait at the doorway (Scenario 6), as the paper's HEIGHT does?

Per episode (protocol seeds of ``ForteScenario6-v0``, deterministic actions): the outcome,
the time the robot's centre crosses the wall plane (x = wall_x), the time it stands still
(speed below ``STILL`` m/s) and drives slower than ``SLOW`` m/s on the near side before that
(counted from 0.3 s after the start, so the first acceleration does not count), how far short
of the wall it stands, and when the last pedestrian of the stream crosses the wall plane. A robot "waits" when it stands
still at least ``WAIT_MIN_S`` s before the door. Compared with plain DWA on the same seeds.

    python docs/results/height/doorway_wait.py --seeds 20 [--weights runs/<run>/best_model.zip]
"""
from __future__ import annotations

import argparse
import math

import gymnasium as gym
import numpy as np

import forte_gym  # noqa: F401  (registers the envs)
from envs.scenarios import Scenario6
from forte_gym.rollout import rollout

ENV_ID = "ForteScenario6-v0"
STILL = 0.05  # m/s
SLOW = 0.15  # m/s
WAIT_MIN_S = 1.0  # s


def last_pedestrian_through(humans: np.ndarray, wall_x: float, dt: float) -> float:
    """The time (s) the last pedestrian crossed the wall plane from the far side (nan if none did)."""
    far = humans[:, :, 0] > wall_x  # (T, N)
    crossed = far[:-1] & ~far[1:]
    steps = [np.flatnonzero(crossed[:, i]) for i in range(humans.shape[1])]
    return max(((s[0] + 1) * dt for s in steps if len(s)), default=math.nan)


def doorway_record(xy: np.ndarray, humans: np.ndarray, dt: float, wall_x: float = Scenario6.wall_x) -> dict:
    """Door crossing time, still time before it and where the robot stood, from one rollout's
    (T+1, 2) robot positions and (T, N, 5) pedestrian states."""
    t = np.arange(len(xy)) * dt
    through = np.flatnonzero(xy[:, 0] > wall_x)
    i_door = int(through[0]) if len(through) else len(xy) - 1
    speed = np.linalg.norm(np.diff(xy, axis=0), axis=1) / dt  # (T,) over step k -> k+1
    before = (np.arange(len(speed)) < i_door) & (t[1:] > 0.3)
    still = before & (speed < STILL)
    return {"t_door": float(t[i_door]) if len(through) else math.nan, "still_s": float(still.sum() * dt),
            "slow_s": float((before & (speed < SLOW)).sum() * dt),
            "still_short_of_wall_m": float(np.median(wall_x - xy[1:][still, 0])) if still.any() else math.nan,
            "t_last_ped": last_pedestrian_through(humans, wall_x, dt)}


def run(method: str, seeds: range, weights: str | None) -> list[dict]:
    from policies import get_method

    opts = {"weights": weights} if (weights and method == "height") else {}
    rows = []
    for seed in seeds:
        env = gym.make(ENV_ID)
        policy = get_method(method).make(**opts)
        if hasattr(policy, "attach_env"):
            policy.attach_env(env)
        ro = rollout(env, policy, seed)
        rows.append({"method": method, "seed": seed, "outcome": ro.info["outcome"],
                     **doorway_record(ro.xy, ro.humans, env.unwrapped.dt)})
        env.close()
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--methods", default="height,dwa-plain")
    ap.add_argument("--weights", default=None, help="HEIGHT agent zip (default: the shipped one)")
    args = ap.parse_args()
    print(f"| method | seed | outcome | door crossed at s | still before door s | below {SLOW} m/s before door s | "
          "stood short of wall m | last pedestrian through s |")
    print("|---|---:|---|---:|---:|---:|---:|---:|")
    summary = []
    for m in args.methods.split(","):
        rows = run(m, range(args.seeds), args.weights)
        for r in rows:
            print(f"| {m} | {r['seed']} | {r['outcome']} | {r['t_door']:.1f} | {r['still_s']:.1f} | "
                  f"{r['slow_s']:.1f} | {r['still_short_of_wall_m']:.2f} | {r['t_last_ped']:.1f} |")
        waited = [r for r in rows if r["still_s"] >= WAIT_MIN_S]
        succ = [r for r in rows if r["outcome"] == "success"]
        after = [r for r in rows if r["t_door"] > r["t_last_ped"]]
        summary.append(f"{m}: success {len(succ)}/{len(rows)}; waited >= {WAIT_MIN_S:.0f} s before the door in "
                       f"{len(waited)}/{len(rows)} (median still {np.median([r['still_s'] for r in rows]):.1f} s, "
                       f"median below {SLOW} m/s {np.median([r['slow_s'] for r in rows]):.1f} s); "
                       f"crossed after the last pedestrian in {len(after)}/{len(rows)}; successes among those "
                       f"that waited {sum(r['outcome'] == 'success' for r in waited)}/{len(waited)}")
    print()
    print("\n".join(summary))


if __name__ == "__main__":
    main()
