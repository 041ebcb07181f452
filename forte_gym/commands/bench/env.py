"""``forte-gym bench env``: env steps per second for every registered id (random actions,
no rendering, one process; median over repeats)."""
from __future__ import annotations

import argparse
import os
import platform
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", type=int, default=2000, help="env steps per repeat")
    parser.add_argument("--repeats", type=int, default=5, help="repeats per id (median reported)")
    parser.add_argument("--ids", nargs="*", default=None, help="env ids (default: all registered)")
    parser.add_argument("--seed", type=int, default=0)


def bench_one(env_id: str, steps: int, repeats: int, seed: int = 0) -> tuple[list[float], list[float]]:
    """Steps/s of ``repeats`` runs of ``steps`` random-action steps (resets included), by
    wall-clock time and by this process's CPU time (the latter is robust to a shared machine)."""
    import gymnasium as gym
    import numpy as np

    env = gym.make(env_id)
    env.action_space.seed(seed)
    actions = np.stack([env.action_space.sample() for _ in range(steps)])
    rates, cpu_rates = [], []
    env.reset(seed=seed)
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        rates.append(steps / (time.perf_counter() - t0))
        cpu_rates.append(steps / max(time.process_time() - c0, 1e-9))
    env.close()
    return rates, cpu_rates


def run(args: argparse.Namespace) -> int:
    import statistics

    import numpy as np

    import forte_gym  # noqa: F401
    from forte_gym.registration import ENV_IDS

    threads = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs, "
          f"{platform.system()} {platform.release()}, Python {platform.python_version()}, numpy {np.__version__}")
    print(f"threads: {threads}; load average at start: {load}")
    print(f"{args.steps} random-action steps x {args.repeats} repeats, no rendering, one process\n")
    print(f"{'env id':<26} {'median steps/s':>14} {'min':>8} {'max':>8} {'per CPU-s (median)':>19}")
    for env_id in args.ids or ENV_IDS:
        r, c = bench_one(env_id, args.steps, args.repeats, args.seed)
        print(f"{env_id:<26} {statistics.median(r):>14.0f} {min(r):>8.0f} {max(r):>8.0f} "
              f"{statistics.median(c):>19.0f}", flush=True)
    if load is not None:
        print(f"\nload average at end: {os.getloadavg()}")
    return 0
