"""Per-episode statuses of the privileged planner, beside its closed-loop outcome.

Runs each (scenario, protocol seed) episode as ``eval-nav`` does (``gym.make``, a fresh
``make_policy("privileged")``, ``attach_env``, ``forte_gym.rollout.rollout``) and writes one CSV
row per episode: the plan's status, reason, stage, planned time to goal, expansions, plan time
and verification, and the replay's outcome and time to goal in the env.

    python docs/privileged/plan_statuses.py --envs ForteScenario1-v0,ForteScenario2-v0 \\
        --episodes 10 --first-episode 40 --out runs/privileged/statuses_40.csv
"""
from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
import time
from pathlib import Path

FIELDS = ["env", "seed", "status", "reason", "stage", "planned_ttg", "expansions", "plan_time_s", "verified",
          "certified", "outcome", "time_to_goal", "steps", "min_dist_pedestrian"]
SIX = ",".join(f"ForteScenario{i}-v0" for i in range(1, 7))


def main(argv: list[str] | None = None) -> int:
    import gymnasium as gym

    import forte_gym  # noqa: F401  (registers the envs)
    from forte_gym.commands.nav.protocol import protocol_seeds
    from forte_gym.rollout import rollout
    from policies import make_policy

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", default=SIX)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--first-episode", type=int, default=0)
    ap.add_argument("--overrides", default="{}", help="PrivilegedConfig fields as JSON")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    options = json.loads(args.overrides)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = []
    with out.open("w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS)
        w.writeheader()
        for env_id in args.envs.split(","):
            for seed in protocol_seeds(env_id, args.episodes, args.first_episode):
                env = gym.make(env_id)
                policy = make_policy("privileged", **options)
                policy.attach_env(env)
                t0 = time.perf_counter()
                ro = rollout(env, policy, seed)
                p = policy.last_plan
                row = {"env": env_id, "seed": seed, "status": p.status, "reason": p.reason, "stage": p.stage,
                       "planned_ttg": p.planned_ttg, "expansions": p.expansions,
                       "plan_time_s": round(p.plan_time_s, 3), "verified": p.verified, "certified": p.certified,
                       "outcome": ro.outcome, "time_to_goal": round(float(ro.info["sim_time"]), 3)
                       if ro.outcome == "success" else "", "steps": ro.steps,
                       "min_dist_pedestrian": round(ro.min_dist, 4)}
                env.close()
                rows.append(row)
                w.writerow(row)
                fh.flush()
                print(f"{env_id} seed {seed}: {p.status} ({p.stage}, {p.plan_time_s:.1f} s plan) -> {ro.outcome} "
                      f"ttg {row['time_to_goal']} [{time.perf_counter() - t0:.1f} s]", flush=True)
    by_env: dict[str, list[dict]] = {}
    for r in rows:
        by_env.setdefault(r["env"], []).append(r)
    print("\n| scenario | episodes | solvable / unsolvable / unknown | SR % | mean TTG s | median plan s |")
    print("|---|---:|---:|---:|---:|---:|")
    for env_id, rs in by_env.items():
        st = [sum(r["status"] == s for r in rs) for s in ("solvable", "unsolvable", "unknown")]
        ok = [r["time_to_goal"] for r in rs if r["outcome"] == "success"]
        print(f"| {env_id} | {len(rs)} | {st[0]} / {st[1]} / {st[2]} | {100 * len(ok) / len(rs):.0f} | "
              f"{statistics.mean(ok) if ok else float('nan'):.1f} | "
              f"{statistics.median(r['plan_time_s'] for r in rs):.2f} |")
    ok = sum(r["outcome"] == "success" for r in rows)
    print(f"\nall: {ok}/{len(rows)} success; median plan time "
          f"{statistics.median(r['plan_time_s'] for r in rows):.2f} s, max {max(r['plan_time_s'] for r in rows):.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
