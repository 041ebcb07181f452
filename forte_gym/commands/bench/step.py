"""``forte-gym bench step``: the FORTE control step's wall time per stage, median and p95.

:func:`measure_step` builds ``--policy`` (``make_policy``), attaches it to ``--env-id`` and runs
``predict`` + ``step`` for ``--warmup`` untimed and then ``--steps`` timed control steps
(episodes restart with seed + 1); the command prints, per stage of the policy's timings
(prediction, transform, guidance, local planner, total), the median and the 95th percentile in
ms, with the CPU, the torch thread count and the load average they were measured under.
"""
from __future__ import annotations

import argparse
import os


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", default="forte-dwa", help="a FORTE method of the registry (forte-gym eval-nav --list)")
    parser.add_argument("--predictor", default="default", help="default | ldm | copy-last | cv-track | oracle | ...")
    parser.add_argument("--env-id", default="ForteCorridor-v0", help="registered env id")
    parser.add_argument("--steps", type=int, default=100, help="timed control steps")
    parser.add_argument("--warmup", type=int, default=5, help="untimed control steps first")
    parser.add_argument("--torch-threads", type=int, default=1,
                        help="torch threads (forte_gym.threads.set_torch_threads; eval-nav's default: 1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--overrides", default="{}",
                        help='JSON dict of ForteConfig overrides, e.g. \'{"forecast_grid": "wide", "tau": 20}\'')


def measure_step(policy: str = "forte-dwa", predictor: str = "default", env_id: str = "ForteCorridor-v0",
                 steps: int = 100, warmup: int = 5, seed: int = 0,
                 overrides: dict | None = None) -> dict[str, dict[str, float]]:
    """Per FORTE stage (and ``total``): ``median``, ``mean`` and ``p95`` wall time in ms over
    ``steps`` control steps of ``policy`` (with the ForteConfig ``overrides``) on ``env_id``
    after ``warmup`` untimed ones (``forte_gym.metrics.navigation.stage_time_stats``); episodes
    restart with seed + 1."""
    import gymnasium as gym

    import forte_gym  # noqa: F401  (registers the envs)
    from forte_gym.metrics.navigation import stage_time_stats
    from forte_gym.rollout import rollout
    from policies import make_policy
    from policies.forte import STAGES

    env = gym.make(env_id)
    overrides = dict(overrides or {})
    if predictor != "default":
        overrides["predictor"] = predictor
    pol = make_policy(policy, **overrides)
    pol.attach_env(env)
    done = 0

    def count(*_: object) -> None:
        nonlocal done
        done += 1
        if done == warmup:
            pol.clear_timings()

    while done < warmup + steps:  # episodes restart with seed + 1 until enough steps are timed
        rollout(env, pol, seed, max_steps=warmup + steps - done, on_step=count, record=False)
        seed += 1
    env.close()
    return stage_time_stats(pol.timings, STAGES)


def run(args: argparse.Namespace) -> int:
    from forte_gym.commands.machine import machine_info
    from forte_gym.threads import set_torch_threads

    set_torch_threads(args.torch_threads)
    load0 = os.getloadavg()[0]
    import json

    overrides = json.loads(args.overrides)
    stats = measure_step(args.policy, args.predictor, args.env_id, args.steps, args.warmup, args.seed, overrides)
    m = machine_info()
    print(f"forte-gym bench step: {args.policy} (predictor {args.predictor}, overrides {overrides}) on {args.env_id}, "
          f"{args.steps} control steps after {args.warmup} untimed")
    print(f"machine: {m['cpu']}, {m['cores']} logical CPUs; torch {m['torch']}, {m['torch_threads']} thread(s), "
          f"GOMP_SPINCOUNT={os.environ.get('GOMP_SPINCOUNT', 'unset')}; load average {load0:.2f} -> {m['load_avg'][0]:.2f}")
    print("| stage | median ms | p95 ms |\n|---|---:|---:|")
    for stage, s in stats.items():
        print(f"| {stage} | {s['median']:.1f} | {s['p95']:.1f} |")
    return 0
