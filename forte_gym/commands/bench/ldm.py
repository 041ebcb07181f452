"""``forte-gym bench ldm``: the LDM forecast's latency (N_s samples) in several thread layouts,
side by side in one process, on forecast inputs taken from a drive.

The inputs are real: plain DWA drives ``--env-id`` and every ``--every``-th cycle's history
becomes the FORTE inputs (``prepare_forte_inputs``: aligned past OGMs, static map). Each
layout then forecasts every input in turn, the layouts interleaved call by call so that all
see the same machine load, and the command prints the median and p90 per layout, the ratio
to the first, the CPU model and the load average. Layouts: ``N`` is N torch threads splitting
every op (intra-op); ``Np`` is N groups of samples in parallel, each op on one thread
(``LDMPredictor(sample_parallel=True)``). Example (the 10 Hz budget: N_s = 8 within 80 ms
with 2 threads)::

    forte-gym bench ldm --layouts 1,2,2p --calls 40
    forte-gym bench ldm --layouts 2 --compile --calls 40   # eager vs torch.compile'd, 2 threads
"""
from __future__ import annotations

import argparse
import time


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--layouts", default="1,2,2p", help="comma-separated: N (intra-op threads) or Np (sample groups)")
    p.add_argument("--calls", type=int, default=40, help="timed forecasts per layout")
    p.add_argument("--warmup", type=int, default=3, help="untimed forecasts per layout first")
    p.add_argument("--samples", type=int, default=8, help="N_s")
    p.add_argument("--grid", choices=("forward", "wide"), default="forward", help="the forecast grid")
    p.add_argument("--weights", default=None,
                   help="LDM weights, or several comma-separated (e.g. the shipped two-step and the one-step "
                        "weights), each timed in every layout, all interleaved (default: the shipped ones)")
    p.add_argument("--env-id", default="ForteCorridor-v0", help="the env the inputs are driven in")
    p.add_argument("--every", type=int, default=5, help="take the inputs of every n-th cycle of the drive")
    p.add_argument("--inputs", type=int, default=8, help="distinct forecast inputs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--compile", action="store_true",
                   help="also time each intra-op layout with the networks torch.compile'd (LDMPredictor(compile=True)), "
                        "interleaved with the eager rows; the compile time (first call) is printed apart")


def parse_layout(text: str) -> tuple[int, bool]:
    """"2" -> (2, False): two intra-op threads; "2p" -> (2, True): two parallel sample groups."""
    t = text.strip().lower()
    parallel = t.endswith("p")
    try:
        n = int(t[:-1] if parallel else t)
    except ValueError:
        n = 0
    if n < 1:
        raise SystemExit(f"bench ldm: a layout is N or Np with N >= 1, got {text!r}")
    return n, parallel


def drive_inputs(env_id: str, n_inputs: int, every: int, seed: int, grid,
                 timings: list[float] | None = None) -> list[tuple]:
    """(past_ogm, static_prob) of ``n_inputs`` cycles of a plain-DWA drive in ``env_id``; the
    ms each ``prepare_forte_inputs`` took are appended to ``timings``."""
    import gymnasium as gym

    import forte_gym  # noqa: F401  (registers the envs)
    from forte_gym.mapping.history import HistoryBuffer
    from forte_gym.mapping.pipeline import prepare_forte_inputs
    from forte_gym.rollout import rollout
    from policies import make_policy

    env = gym.make(env_id)
    pol = make_policy("dwa-plain")
    pol.attach_env(env)
    out: list[tuple] = []
    hist = HistoryBuffer(10, float(pol.dt), pol.sensor)
    step = {"i": 0}

    def before(obs, env) -> None:
        hist.push(obs["scan"], obs["pose"], obs["velocity"])
        step["i"] += 1
        if step["i"] >= 10 and step["i"] % every == 0 and len(out) < n_inputs:
            t0 = time.perf_counter()
            inp = prepare_forte_inputs(hist.as_history(), grid)
            if timings is not None:
                timings.append(1e3 * (time.perf_counter() - t0))
            out.append((inp.past_ogm, inp.static_prob))

    s = seed
    while len(out) < n_inputs:  # episodes restart with seed + 1 until enough inputs are taken
        hist.reset()
        step["i"] = 0
        rollout(env, pol, s, before_step=before, max_steps=10 + every * n_inputs, record=False)
        s += 1
    env.close()
    return out


def run(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from forte_gym.commands.machine import machine_info
    from forte_gym.prediction.ldm.predictor import LDMPredictor
    from policies.forte import FORECAST_GRIDS

    layouts = [parse_layout(t) for t in args.layouts.split(",") if t.strip()]
    grid = FORECAST_GRIDS[args.grid]
    prep: list[float] = []
    inputs = drive_inputs(args.env_id, args.inputs, args.every, args.seed, grid, prep)
    weights = [w.strip() for w in args.weights.split(",") if w.strip()] if args.weights else [None]
    modes = (False, True) if args.compile else (False,)
    rows = [(w, n, par, c) for w in weights for n, par in layouts for c in modes if not (c and par)]
    preds = [LDMPredictor(weights=w, aggregate="max", threads=n, sample_parallel=par, grid=grid, compile=c)
             for w, n, par, c in rows]
    times: list[list[float]] = [[] for _ in rows]
    first_call: dict[int, float] = {}
    warmup = max(1, args.warmup) if args.compile else args.warmup  # the compiling call is never timed
    for i in range(warmup + args.calls):
        past, static = inputs[i % len(inputs)]
        for j, p in enumerate(preds):
            g = torch.Generator().manual_seed(args.seed + i)
            t0 = time.perf_counter()
            p.forecast_from_inputs(past, static, args.samples, g)
            dt = 1e3 * (time.perf_counter() - t0)
            if i == 0:
                first_call[j] = dt
            if i >= warmup:
                times[j].append(dt)
    m = machine_info()
    print(f"bench ldm: {m['cpu']}, {m['cores']} logical CPUs, torch {m['torch']}, "
          f"load average {m['load_avg'][0]:.2f} at the end; N_s = {args.samples}, {args.grid} grid, {args.calls} calls per layout, "
          f"inputs from {args.env_id}")
    print("| weights (DDIM steps) | layout | median ms | p90 ms | median vs first |")
    print("|---|---|---:|---:|---:|")
    first = float(np.median(times[0]))
    for (w, n, par, c), p, t in zip(rows, preds, times):
        name = f"{n} sample groups x 1 thread" if par else f"{n} intra-op thread{'s' if n > 1 else ''}"
        name += ", compiled" if c else ""
        med = float(np.median(t))
        steps = p.model.cfg.diffusion.sample_steps
        print(f"| {w or 'shipped'} ({steps}) | {name} | {med:.1f} | {np.percentile(t, 90):.1f} | {med / first:.2f} |")
    for j, (_w, n, _, c) in enumerate(rows):
        if c:
            print(f"(compiled, {n} thread{'s' if n > 1 else ''}: the first call, which compiles, took "
                  f"{first_call[j] / 1e3:.1f} s)")
    print(f"(the inputs, prepare_forte_inputs, {len(prep)} calls while driving: median {np.median(prep):.1f} ms; "
          "FORTE's prediction stage is the inputs plus the forecast)")
    return 0
