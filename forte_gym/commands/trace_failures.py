"""``forte-gym trace-failures``: why did FORTE fail? Each episode is rerun and its failure named
(``forte_gym.commands.trace.episode``, with the rules of ``forte_gym.metrics.failures``): a
pedestrian collision is ``seen`` (the forecast showed the walker at the collision spot at least
0.3 s ahead), ``late``, ``missed`` (a false negative) or ``off-grid``; a timeout is ``phantom``
when the robot stood at least 3 s before forecast cells that the truth left free; every episode
reports its phantom-blocked and standing seconds.

Example (the failures of one predictor beside another's, on the same episodes)::

    forte-gym trace-failures --method forte-mppi --predictor ldm --episodes 3 --first-episode 40 --out runs/trace_ldm.csv
    forte-gym trace-failures --method forte-mppi --predictor ldm --only-failed runs/eval_nav/ldm/episodes.csv --out ...

The episodes one forecast loses and another wins (failed with the LDM, solved with cv-track, same
seeds), in the paper's crowd setting::

    forte-gym trace-failures --method forte-dwa --predictor ldm --only-failed runs/eval_nav/paper20_ldm/episodes.csv \
        --solved-in runs/eval_nav/paper20_cv/episodes.csv \
        --env-kwargs '{"crowd_model": "pedsim", "robot_interaction": "visible"}' --out runs/trace_paper_ldm.csv

Conflict coverage (``--compare``): along the same drives, which forecast showed the walkers the
robot came within 0.3 m of, at each lead k; the planners' forecast beside cv-track and the
oracle on the same history, and the per-cell max of the planners' with each compared one::

    forte-gym trace-failures --method forte-dwa --predictor ldm --envs ForteScenario4-v0 --episodes 20 \
        --compare cv-track,oracle --coverage-out runs/coverage_s4.csv
"""
from __future__ import annotations

import argparse
import collections
import csv
import json
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    from forte_gym.commands.nav.protocol import PAPER_SCENARIOS

    p.add_argument("--method", default="forte-dwa", help="a FORTE method (make_policy name)")
    p.add_argument("--predictor", default=None, help="its predictor (default: the method's)")
    p.add_argument("--overrides", default="{}", help="JSON dict of ForteConfig overrides")
    p.add_argument("--envs", default=None,
                   help=f"comma-separated env ids (default: {','.join(PAPER_SCENARIOS)}; with --only-failed: "
                        f"only its episodes of these envs, default all of them)")
    p.add_argument("--episodes", type=int, default=2, help="episodes per env from the protocol list")
    p.add_argument("--first-episode", type=int, default=0, help="position of the first in the protocol list")
    p.add_argument("--only-failed", default=None,
                   help="an eval-nav episodes.csv: trace only the episodes of --method (or --only-failed-method) that failed there")
    p.add_argument("--only-failed-method", default=None, help="the method column to read in --only-failed")
    p.add_argument("--solved-in", default=None,
                   help="with --only-failed: keep only the episodes that succeeded in this eval-nav episodes.csv "
                        "(e.g. the same method with another forecast)")
    p.add_argument("--solved-in-method", default=None, help="the method column to read in --solved-in")
    p.add_argument("--env-kwargs", default="{}",
                   help="JSON dict of env config overrides, as eval-nav's (e.g. the crowd setting)")
    p.add_argument("--threshold", type=float, default=0.5, help="occupancy threshold of the forecast")
    p.add_argument("--compare", default="",
                   help="comma-separated predictors whose conflict coverage is measured beside the planners' "
                        "forecast on the same drives (e.g. cv-track,oracle)")
    p.add_argument("--conflict-margin", type=float, default=0.3,
                   help="m: a walker this close to the robot's footprint (where the robot was) is a close pass")
    p.add_argument("--coverage-out", default=None, help="with --compare: one row per close pass to this CSV")
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--out", default=None, help="write one row per episode to this CSV")


def run(args: argparse.Namespace) -> int:
    from forte_gym.commands.nav.protocol import PAPER_SCENARIOS, check_envs
    from forte_gym.threads import set_torch_threads

    set_torch_threads(args.torch_threads)
    envs = [e.strip() for e in (args.envs or ",".join(PAPER_SCENARIOS)).split(",") if e.strip()]
    check_envs(envs)
    tasks = episodes_to_trace(args, envs)
    compare = [c.strip() for c in args.compare.split(",") if c.strip()]
    if args.coverage_out and not compare:
        raise SystemExit("--coverage-out needs --compare")
    traces = trace_all(args, tasks, compare)
    counts = collections.Counter(t.failure or "success" for t in traces)
    print(f"forte-gym trace-failures: {args.method}, predictor {args.predictor or 'default'}, {len(traces)} episodes: "
          + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    print(f"phantom-blocked s per episode: {sum(t.phantom_blocked_s for t in traces) / max(len(traces), 1):.2f}")
    if compare:
        report_coverage(args, traces, compare)
    if args.out:
        _write_csv(args.out, list(traces[0].row()), [t.row() for t in traces])
    return 0


def episodes_to_trace(args: argparse.Namespace, envs: list[str]) -> list[tuple[str, int]]:
    """(env, seed) of every episode to trace: the protocol's (``--episodes``, ``--first-episode``
    per env) or, with ``--only-failed``, the failures read there (less those not solved in
    ``--solved-in``, and only those of ``--envs`` when given)."""
    from forte_gym.commands.nav.protocol import protocol_seeds

    if args.solved_in and not args.only_failed:
        raise SystemExit("--solved-in needs --only-failed")
    if not args.only_failed:
        return [(e, s) for e in envs for s in protocol_seeds(e, args.episodes, args.first_episode)]
    tasks = episodes_with(args.only_failed, args.only_failed_method or args.method, success=False)
    if args.solved_in:
        solved = set(episodes_with(args.solved_in, args.solved_in_method or args.method, success=True))
        tasks = [t for t in tasks if t in solved]
    if args.envs:
        tasks = [t for t in tasks if t[0] in envs]
    if not tasks:
        raise SystemExit(f"no episodes to trace: none failed in {args.only_failed}"
                         + (f" and succeeded in {args.solved_in}" if args.solved_in else "")
                         + (f" among {args.envs}" if args.envs else ""))
    return tasks


def trace_all(args: argparse.Namespace, tasks: list[tuple[str, int]], compare: list[str]) -> list:
    """Trace every task with a fresh env and policy (``forte_gym.commands.trace.episode``); one
    line per episode is printed as it ends."""
    import gymnasium as gym

    import forte_gym  # noqa: F401  (registers the envs)
    from forte_gym.commands.trace.episode import trace_episode
    from forte_gym.prediction.base import consumed_kwargs, make_predictor
    from policies import make_policy
    from policies.forte import FORECAST_GRIDS

    options = json.loads(args.overrides)
    env_kwargs = json.loads(args.env_kwargs)
    if not isinstance(env_kwargs, dict):
        raise SystemExit(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r}")
    if args.predictor:
        options["predictor"] = args.predictor
    traces = []
    for env_id, seed in tasks:
        env = gym.make(env_id, **env_kwargs)
        policy = make_policy(args.method, **options)
        cfg = policy.config
        if policy.predictor_name in compare:
            raise SystemExit(f"--compare {policy.predictor_name}: that is the planners' own forecast, measured already")
        # each compared predictor as the FORTE policy would build it (its consumed settings)
        side = {c: make_predictor(c, **consumed_kwargs(c, tau=cfg.tau, grid=FORECAST_GRIDS[cfg.forecast_grid],
                                                       aggregate=cfg.sample_aggregate))
                for c in compare}
        tr = trace_episode(policy, env, seed, threshold=args.threshold, compare=side,
                           conflict_margin=args.conflict_margin)
        env.close()
        traces.append(tr)
        print(" ".join(f"{k}={v}" for k, v in tr.row().items()), flush=True)
    return traces


def report_coverage(args: argparse.Namespace, traces: list, compare: list[str]) -> None:
    """Print the conflict coverage of every forecast (and of the planners' per-cell max with
    each non-privileged compared one); with ``--coverage-out`` one CSV row per close pass."""
    from forte_gym.metrics.failures import coverage_summary
    from forte_gym.prediction.base import predictor_entry

    conflicts = [c for t in traces for c in t.conflicts]
    own = conflicts[0].p if conflicts else {}
    driver = next((n for n in own if n not in compare), None)
    unions = {f"max({driver}, {c})": (driver, c) for c in compare if driver and not predictor_entry(c).privileged}
    summary = coverage_summary(conflicts, args.threshold, unions)
    print(f"conflict coverage (p >= {args.threshold} over the walker's footprint; close passes within "
          f"{args.conflict_margin} m of the robot, {len(conflicts)} in {len(traces)} episodes):")
    print("| forecast | all k | k = 1-5 | k = 6-10 |\n|---|---:|---:|---:|")
    for name, row in summary.items():
        print(f"| {name} | {row['all']:.3f} | {row['k<=5']:.3f} | {row['k>5']:.3f} |")
    if args.coverage_out:
        header = ["env", "seed", "outcome", "t", "k", "walker", "steps_to_end", *own]
        rows = [[t.env_id, t.seed, t.outcome, c.t, c.k, c.walker, c.steps_to_end, *(round(c.p[n], 4) for n in own)]
                for t in traces for c in t.conflicts]
        _write_csv(args.coverage_out, header, rows)


def _write_csv(path: str, header: list[str], rows: list) -> None:
    """``rows`` (dicts keyed by ``header``, or lists in its order) to the CSV ``path``."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        if rows and isinstance(rows[0], dict):
            w = csv.DictWriter(f, fieldnames=header)
            w.writeheader()
            w.writerows(rows)
        else:
            w = csv.writer(f)
            w.writerow(header)
            w.writerows(rows)


def episodes_with(csv_path: str, method: str, success: bool) -> list[tuple[str, int]]:
    """(env, seed) of ``method``'s episodes in an eval-nav ``episodes.csv`` that succeeded
    (``success=True``) or failed, in the file's order."""
    with open(csv_path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["method"] == method]
    if not rows:
        raise SystemExit(f"no episodes of {method!r} in {csv_path}")
    want = "1" if success else "0"
    return [(r["env"], int(r["seed"])) for r in rows if r["success"] == want]
