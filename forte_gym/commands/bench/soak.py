"""``forte-gym bench soak``: many episodes in one process, reporting resident memory (not in CI).

Makes one env per id (every registered id by default, cycled), then runs ``--episodes``
episodes (reset with seed 0, 1, 2, ...; random actions from a seeded action space, or the
goal-seeking controller), each up to ``--max-steps`` steps, and prints every ``--every``
episodes the resident set size (RSS, MB), its change since the first report at or after
``--warmup`` episodes (caches and allocator pools fill during the warm-up) and the number of
live Python objects. A leak grows without bound; allocator noise and
caches that fill once level off. The bar: after warm-up RSS stays within
``--tolerance-mb`` (1 MB); the command exits 1 when it does not. ``--tracemalloc`` adds the
five source lines whose Python allocations grew most since warm-up.

Example (the full soak, about 10 minutes on 2 cores)::

    forte-gym bench soak --episodes 5000 --every 500
"""
from __future__ import annotations

import argparse
import gc
import os
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--episodes", type=int, default=5000, help="episodes in total")
    parser.add_argument("--every", type=int, default=500, help="report memory every so many episodes")
    parser.add_argument("--max-steps", type=int, default=100, help="steps per episode at most")
    parser.add_argument("--ids", nargs="*", default=None, help="env ids (default: all registered, cycled)")
    parser.add_argument("--actions", choices=("random", "goal-seeking"), default="random")
    parser.add_argument("--warmup", type=int, default=500, help="episodes before the reference report")
    parser.add_argument("--tolerance-mb", type=float, default=1.0, help="allowed RSS growth after warm-up")
    parser.add_argument("--tracemalloc", action="store_true", help="report the top Python allocation growth")


def resident_mb() -> float:
    """Resident set size of this process in MB (10^6 bytes), from /proc/self/statm (Linux)."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def run_episode(env, actor, seed: int, max_steps: int) -> int:
    """One episode from ``reset(seed=seed)`` (``forte_gym.rollout``, nothing recorded); returns
    the number of steps taken."""
    from forte_gym.rollout import rollout

    return rollout(env, actor, seed, max_steps=max_steps, record=False).steps


def _actor(env, kind: str, seed: int):
    """Action function obs -> action: seeded random samples or the goal-seeking controller."""
    if kind == "random":
        env.action_space.seed(seed)
        return lambda obs: env.action_space.sample()
    from forte_gym.sim.controllers import GoalSeekingController

    ctrl = GoalSeekingController()
    return lambda obs: ctrl.predict(obs, deterministic=True)[0]


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import forte_gym  # noqa: F401  (registers the envs)
    from forte_gym.registration import ENV_IDS

    if args.tracemalloc:
        import tracemalloc

        tracemalloc.start()
    ids = args.ids or list(ENV_IDS)
    envs = [gym.make(i) for i in ids]
    actors = [_actor(e, args.actions, k) for k, e in enumerate(envs)]
    print(f"soak: {args.episodes} episodes over {len(ids)} id(s), {args.actions} actions, <= {args.max_steps} "
          f"steps each; load average {os.getloadavg()[0]:.2f}")
    print(f"{'episodes':>8} {'steps':>9} {'RSS MB':>8} {'since warm-up':>14} {'objects':>9} {'s':>7}")
    t0, steps, base, snap = time.perf_counter(), 0, None, None
    for ep in range(1, args.episodes + 1):
        k = (ep - 1) % len(envs)
        steps += run_episode(envs[k], actors[k], ep - 1, args.max_steps)
        if ep % args.every and ep != args.episodes:
            continue
        gc.collect()
        rss = resident_mb()
        if base is None and ep >= min(args.warmup, args.episodes):
            base = rss
            snap = tracemalloc.take_snapshot() if args.tracemalloc else None
        since = "warm-up" if base is None else f"{rss - base:+.2f}"
        print(f"{ep:>8} {steps:>9} {rss:>8.2f} {since:>14} {len(gc.get_objects()):>9} "
              f"{time.perf_counter() - t0:>7.0f}", flush=True)
    for e in envs:
        e.close()
    growth = resident_mb() - base
    if snap is not None:
        for stat in tracemalloc.take_snapshot().compare_to(snap, "lineno")[:5]:
            print(f"  {stat}")
    ok = growth <= args.tolerance_mb
    print(f"RSS growth after warm-up: {growth:+.2f} MB ({'within' if ok else 'over'} {args.tolerance_mb} MB); "
          f"load average {os.getloadavg()[0]:.2f}")
    return 0 if ok else 1
