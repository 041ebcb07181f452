"""``forte-gym bench-step``: the FORTE control step's median wall time from a plain Python
script and from the CLI, side by side in one run.

A researcher who calls ``make_policy`` from a script gets the library's own defaults; the CLI
(``forte_gym/cli.py``) additionally sets ``GOMP_SPINCOUNT`` before torch is imported. This
command runs the same measurement (:func:`measure_step`: ``make_policy``, attach to the env,
``predict`` + ``step`` for ``--steps`` control steps, median of the policy's per-stage timings)
in fresh processes of both kinds, alternating them ``--repeats`` times so that both see the
same machine load, and prints one row per process and the ratio of the medians. ``--busy K``
keeps K extra processes spinning on the CPU meanwhile (a busy shared machine).
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import statistics
import subprocess
import sys
import time

SPIN_ENV = "GOMP_SPINCOUNT"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", default="forte-dwa", help="a FORTE method of the registry (forte-gym eval-nav --list)")
    parser.add_argument("--predictor", default="default", help="default | ldm | copy-last | cv-flow | oracle")
    parser.add_argument("--env-id", default="ForteCorridor-v0", help="registered env id")
    parser.add_argument("--steps", type=int, default=100, help="timed control steps per process")
    parser.add_argument("--warmup", type=int, default=5, help="untimed control steps first")
    parser.add_argument("--repeats", type=int, default=2, help="processes of each kind (alternating)")
    parser.add_argument("--busy", type=int, default=0, help="extra CPU-spinning processes during the run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)


def measure_step(policy: str = "forte-dwa", predictor: str = "default", env_id: str = "ForteCorridor-v0",
                 steps: int = 100, warmup: int = 5, seed: int = 0) -> dict[str, float]:
    """Median wall time in ms per FORTE stage (and ``total``) over ``steps`` control steps of
    ``policy`` on ``env_id`` after ``warmup`` untimed ones; episodes restart with seed + 1."""
    import gymnasium as gym

    import forte_gym  # noqa: F401  (registers the envs)
    from forte_gym.rollout import rollout
    from policies import make_policy

    env = gym.make(env_id)
    overrides = {} if predictor == "default" else {"predictor": predictor}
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
    return pol.timing_summary()


def _child_command(kind: str, args: argparse.Namespace) -> tuple[list[str], dict[str, str]]:
    """argv and environment of one measuring process: ``cli`` through ``forte_gym.cli`` (which
    sets its spin setting), ``script`` as a plain script (no CLI module, no spin setting)."""
    opts = dict(policy=args.policy, predictor=args.predictor, env_id=args.env_id, steps=args.steps,
                warmup=args.warmup, seed=args.seed)
    env = dict(os.environ)
    env.pop(SPIN_ENV, None)  # this process went through cli.py; the script must not inherit it
    if kind == "cli":
        argv = [sys.executable, "-m", "forte_gym.cli", "bench-step", "--child",
                *[f"--{k.replace('_', '-')}={v}" for k, v in opts.items()]]
    else:
        argv = [sys.executable, "-c", "import json; from forte_gym.commands.bench_step import measure_step; "
                f"print(json.dumps(measure_step(**{opts!r})))"]
    return argv, env


def _spin(stop_at: float) -> None:
    while time.time() < stop_at:
        pass


def run(args: argparse.Namespace) -> int:
    if args.child:
        print(json.dumps(measure_step(args.policy, args.predictor, args.env_id, args.steps, args.warmup, args.seed)))
        return 0
    load0 = os.getloadavg()
    busy = [mp.get_context("spawn").Process(target=_spin, args=(time.time() + 3600,), daemon=True)
            for _ in range(args.busy)]
    for p in busy:
        p.start()
    rows: dict[str, list[dict[str, float]]] = {"script": [], "cli": []}
    try:
        for _ in range(args.repeats):
            for kind in ("script", "cli"):
                argv, env = _child_command(kind, args)
                out = subprocess.run(argv, env=env, capture_output=True, text=True, check=True).stdout
                rows[kind].append(json.loads(out.strip().splitlines()[-1]))
                t = rows[kind][-1]
                print(f"{kind:<7} " + "  ".join(f"{k} {v:6.1f}" for k, v in t.items()) + "  (median ms)", flush=True)
    finally:
        for p in busy:
            p.terminate()
    med = {k: statistics.median(r["total"] for r in v) for k, v in rows.items()}
    print(f"\n{args.policy} (predictor {args.predictor}) on {args.env_id}, {args.steps} steps x {args.repeats} "
          f"processes each, {os.cpu_count()} CPUs, {args.busy} busy process(es), load average "
          f"{load0[0]:.2f} -> {os.getloadavg()[0]:.2f}")
    print(f"FORTE step median: plain script {med['script']:.1f} ms, CLI {med['cli']:.1f} ms, "
          f"ratio {med['script'] / med['cli']:.2f}")
    return 0
