"""How far the privileged oracle's forecast lies from what then happens, per crowd setting.

Along plain-DWA drives (``policies.make_policy("dwa-plain")``), at every step t the env's
``privileged_future_humans(k_max)`` (what ``OraclePredictor`` casts its scans from) is
compared with the pedestrians' true states at t+1 ... t+k_max: the position error (m) of
every pedestrian at k = 1, 5, 10, its mean and 95th percentile, and the share of errors
above 1 cm ("differs"). "near" keeps the pedestrians within 4 m of the robot at time t.

``--variants`` also scores, on the same drives, two other forecasts of a reacting crowd:
``hold`` (the robot held at its pose at time t, at rest: the oracle's former approximation)
and ``ignore`` (the crowd rolled forward as if it did not see the robot).

Usage (from the repository root; about 4 minutes on one core)::

    python docs/crowd/oracle_error.py
    python docs/crowd/oracle_error.py --envs ForteScenario2-v0 --seeds 0,1 --max-steps 200
"""
from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import forte_gym  # noqa: F401  (registers the envs)

SETTINGS = {
    "social_force/invisible": {"crowd_model": "social_force", "robot_interaction": "invisible"},
    "social_force/visible": {"crowd_model": "social_force", "robot_interaction": "visible"},
    "pedsim/invisible": {"crowd_model": "pedsim", "robot_interaction": "invisible"},
    "pedsim/visible": {"crowd_model": "pedsim", "robot_interaction": "visible"},  # the paper's setting
    "pedsim/partial": {"crowd_model": "pedsim", "robot_interaction": "partial"},  # p = 0.2
}
KS = (1, 5, 10)
VARIANTS = ("oracle", "hold", "ignore")
NEAR = 4.0  # m, robot centre to pedestrian centre at time t


def variant_forecast(u, k: int, variant: str) -> np.ndarray:
    """(k, N, 2) future positions: the env's oracle, or the hold / ignore alternatives."""
    if variant == "oracle":
        return u.privileged_future_humans(k)[:, :, :2]
    clone = u.crowd.clone()
    robot = None
    if variant == "hold" and clone.sees_robot.any():
        robot = np.array([u.robot_pose[0], u.robot_pose[1], u.robot_spec.radius, 0.0, 0.0])
    out = []
    for _ in range(k):
        clone.step(u.dt, robot, u.config.physics_substeps)
        out.append(clone.pos.copy())
    return np.array(out)


def drive(env_id: str, seed: int, env_kwargs: dict, max_steps: int, variants=("oracle",), k_max: int = 10):
    """Per variant: errors (per k, an array over (t, pedestrian)); near masks (per k); outcome."""
    from policies import make_policy

    env = gym.make(env_id, **env_kwargs)
    policy = make_policy("dwa-plain")
    policy.attach_env(env)
    obs, info = env.reset(seed=seed)
    u = env.unwrapped
    forecasts, near, real = {v: [] for v in variants}, [], [info["privileged_humans"]]
    start = True
    for _ in range(max_steps):
        for v in variants:
            forecasts[v].append(variant_forecast(u, k_max, v))
        near.append(np.hypot(*(info["privileged_humans"][:, :2] - u.robot_pose[:2]).T) <= NEAR)
        action, _ = policy.predict({k: v[None] for k, v in obs.items()}, episode_start=np.array([start]),
                                   deterministic=True)
        start = False
        obs, _, term, trunc, info = env.step(action[0])
        real.append(info["privileged_humans"])
        if term or trunc:
            break
    env.close()
    real_xy = np.array(real)[:, :, :2]
    errs = {v: {k: [] for k in KS} for v in variants}
    nears = {k: [] for k in KS}
    for t in range(len(near)):
        for k in KS:
            if t + k < len(real_xy):
                nears[k].append(near[t])
                for v in variants:
                    errs[v][k].append(np.hypot(*(forecasts[v][t][k - 1] - real_xy[t + k]).T))
    cat = lambda xs, dtype=float: np.concatenate(xs) if xs else np.zeros(0, dtype)  # noqa: E731
    return ({v: {k: cat(e[k]) for k in KS} for v, e in errs.items()}, {k: cat(x, bool) for k, x in nears.items()},
            info["outcome"])


def summarize(e: np.ndarray) -> dict[str, float]:
    if len(e) == 0:
        return {"mean": float("nan"), "p95": float("nan"), "differs": float("nan"), "n": 0}
    return {"mean": float(e.mean()), "p95": float(np.percentile(e, 95)), "differs": float((e > 0.01).mean()),
            "n": int(len(e))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", default="ForteCrowdedCorridor-v0,ForteScenario2-v0,ForteScenario5-v0")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--max-steps", type=int, default=250)
    ap.add_argument("--settings", default=",".join(SETTINGS), help="comma-separated names of SETTINGS")
    ap.add_argument("--variants", action="store_true", help="also score the hold and ignore forecasts")
    ap.add_argument("--json", default="", help="also write the figures to this file")
    args = ap.parse_args()
    envs = [e for e in args.envs.split(",") if e]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    out = {}
    variants = VARIANTS if args.variants else ("oracle",)
    print(f"{'setting':24s} {'forecast':8s} {'k':>3s} {'mean all':>9s} {'p95 all':>8s} {'>1cm all':>9s} "
          f"{'mean near':>10s} {'p95 near':>9s} {'>1cm near':>10s}  outcomes")
    for name in args.settings.split(","):
        t0 = time.perf_counter()
        errs = {v: {k: [] for k in KS} for v in variants}
        nears = {k: [] for k in KS}
        outcomes = []
        for env_id in envs:
            for seed in seeds:
                e, n, outcome = drive(env_id, seed, SETTINGS[name], args.max_steps, variants)
                outcomes.append(outcome)
                for k in KS:
                    nears[k].append(n[k])
                    for v in variants:
                        errs[v][k].append(e[v][k])
        out[name] = {"outcomes": outcomes}
        for v in variants:
            out[name][v] = {}
            for k in KS:
                e, n = np.concatenate(errs[v][k]), np.concatenate(nears[k])
                a, b = summarize(e), summarize(e[n])
                out[name][v][k] = {"all": a, "near": b}
                first = v == variants[0] and k == 1
                print(f"{name:24s} {v:8s} {k:3d} {a['mean']:9.4f} {a['p95']:8.4f} {a['differs']:9.3f} "
                      f"{b['mean']:10.4f} {b['p95']:9.4f} {b['differs']:10.3f}"
                      + (f"  {','.join(str(o) for o in outcomes)} ({time.perf_counter() - t0:.0f} s)" if first else ""))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"envs": envs, "seeds": seeds, "max_steps": args.max_steps, "near_m": NEAR, "errors_m": out},
                      f, indent=1)


if __name__ == "__main__":
    main()
