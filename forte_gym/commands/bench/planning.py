"""``forte-gym bench planning``: per-cycle wall time of TSR, A* reference, DWA, TEB-like, MPPI and the lattice.

The scene is synthetic but shaped like the env's: a 3 m wide corridor ahead of the robot
with a few pedestrian blobs (0.25 m radius) walking toward and away from the robot and
across; o_t is the binary grid at time t and the forecast the blobs' true positions over
the next tau steps (an oracle forecast, so every cycle exercises the time-indexed checks).
The robot stays at the grid origin while the crowd moves, so every cycle is a new scene.

Two settings per planner: the module defaults (``TSRParams()``, ``DWAParams()``) and the
FORTE configuration the policy runs (``policies.forte.FORTE_TSR`` / ``FORTE_DWA``: 2 s DWA
rollouts with forecast extrapolation, and the robot-centred local costmap); the bars apply
to the latter. MPPI (``forte_gym.planning.mppi``, the ``forte-mppi`` local planner) runs
beside DWA on the same FORTE scene in the same loop, so their medians are comparable (same
machine, same load): its bar is twice the FORTE DWA's median. So does the space-time lattice
search (``forte_gym.planning.lattice``, the ``forte-lattice`` local planner), with the same bar.
"""
from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Any

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cycles", type=int, default=200, help="planning cycles per planner (>= 100)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--warmup", type=int, default=10, help="untimed cycles first")


def corridor_scene(rng: np.random.Generator, n_peds: int = 4, n_cycles: int = 200, tau: int = 10,
                   dt: float = 0.1) -> list[tuple[np.ndarray, np.ndarray]]:
    """(o_t, forecast) per cycle for a corridor with ``n_peds`` moving pedestrian blobs."""
    from forte_gym.mapping.grid import DEFAULT_GRID as g

    centers = g.cell_centers()
    walls = (np.abs(centers[..., 1]) > 1.5) & (np.abs(centers[..., 1]) < 1.7)
    pos = np.column_stack([rng.uniform(1.0, 6.0, n_peds), rng.uniform(-1.2, 1.2, n_peds)])
    vel = np.column_stack([rng.choice([-1.0, 1.0], n_peds) * rng.uniform(0.5, 1.2, n_peds),
                           rng.uniform(-0.3, 0.3, n_peds)])

    def raster(p: np.ndarray) -> np.ndarray:
        d = np.hypot(centers[None, ..., 0] - p[:, None, None, 0], centers[None, ..., 1] - p[:, None, None, 1])
        return walls | (d < 0.25).any(axis=0)

    out = []
    for _ in range(n_cycles):
        o = raster(pos).astype(np.float64)
        fc = np.stack([raster(pos + vel * (k + 1) * dt) for k in range(tau)]).astype(np.float64)
        out.append((o, fc))
        pos = pos + vel * dt
        wrap = (pos[:, 0] < 0.3) | (pos[:, 0] > 6.3)
        pos[wrap, 0] = np.where(vel[wrap, 0] < 0, 6.2, 0.4)
        flip = np.abs(pos[:, 1]) > 1.2
        vel[flip, 1] *= -1
    return out


def _stats(ts: list[float]) -> str:
    a = np.asarray(ts) * 1e3
    return f"median {np.median(a):6.2f} ms  p90 {np.percentile(a, 90):6.2f} ms  max {a.max():6.2f} ms  (n={len(a)})"


def _planners(seed: int) -> dict[str, Any]:
    """Every planner timed, by role: the module defaults, the FORTE configuration, MPPI and the lattice."""
    from forte_gym.planning import (
        AStarReferencePlanner,
        DWAParams,
        DWAPlanner,
        TEBPlanner,
        TSRParams,
        TSRPlanner,
    )
    from forte_gym.planning.lattice import LatticeParams, LatticePlanner
    from forte_gym.planning.mppi import MPPIParams, MPPIPlanner
    from policies.forte import FORTE_DWA, FORTE_TSR

    return {"tsr": TSRPlanner(), "ref": AStarReferencePlanner(), "dwa": DWAPlanner(), "teb": TEBPlanner(),
            "tsr_f": TSRPlanner(TSRParams.from_kwargs(**FORTE_TSR)), "dwa_f": DWAPlanner(DWAParams.from_kwargs(**FORTE_DWA)),
            "mppi": MPPIPlanner(MPPIParams(), seed=seed), "lattice": LatticePlanner(LatticeParams())}


def _time_cycles(scenes: list[tuple[np.ndarray, np.ndarray]], pl: dict[str, Any], warmup: int) -> dict[str, Any]:
    """Plan every scene with every planner in turn (same loop, same load); after ``warmup``
    cycles record the wall times per planner (s), TSR's selection modes, TEB's function
    evaluations and the MPPI and lattice statuses."""
    from forte_gym.planning.dwa import LOCAL_GRID

    goal = np.array([8.0, 0.0])
    # the local costmap of the same scene: the corridor walls on the robot-centred grid
    lc = LOCAL_GRID.cell_centers()
    local_map = ((np.abs(lc[..., 1]) > 1.5) & (np.abs(lc[..., 1]) < 1.7)).astype(np.float64)
    times: dict[str, list[float]] = {k: [] for k in ("tsr", "tsr_no_prev", "astar_ref", "dwa", "teb",
                                                     "tsr_forte", "dwa_forte", "mppi", "lattice")}
    out: dict[str, Any] = {"times": times, "modes": {}, "teb_nfev": [], "mppi_modes": {}, "lattice_modes": {}}
    prev, prev_f, v = None, None, 0.3
    for c, (o, fc) in enumerate(scenes):
        t = time.perf_counter()
        r = pl["tsr"].plan(o, fc, v, goal, prev)
        t1 = time.perf_counter()
        pl["tsr"].plan(o, fc, v, goal, None)
        t2 = time.perf_counter()
        pl["ref"].plan(o, fc, v, goal)
        t3 = time.perf_counter()
        pl["dwa"].plan(o, fc, r.path, v, 0.0)
        t4 = time.perf_counter()
        e = pl["teb"].plan(o, fc, r.path, v, 0.0, delta_pose=np.zeros(3))
        t5 = time.perf_counter()
        rf = pl["tsr_f"].plan(o, fc, v, goal, prev_f)
        t6 = time.perf_counter()
        pl["dwa_f"].plan(o, fc, rf.path, v, 0.0, local_map=local_map)
        t7 = time.perf_counter()
        m = pl["mppi"].plan(o, fc, rf.path, v, 0.0, local_map=local_map, goal=goal)
        t8 = time.perf_counter()
        la = pl["lattice"].plan(o, fc, rf.path, v, 0.0, local_map=local_map, goal=goal)
        t9 = time.perf_counter()
        prev, prev_f = r.path, rf.path
        if c >= warmup:
            for k, dt_ in zip(times, (t1 - t, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t7 - t6, t8 - t7,
                                      t9 - t8)):
                times[k].append(dt_)
            for key, status in (("modes", r.status), ("mppi_modes", m.status), ("lattice_modes", la.status)):
                out[key][status] = out[key].get(status, 0) + 1
            out["teb_nfev"].append(e.nfev)
    return out


def run(args: argparse.Namespace) -> int:
    from forte_gym.planning.lattice import commands

    n = max(args.cycles, 100)
    scenes = corridor_scene(np.random.default_rng(args.seed), n_cycles=n + args.warmup)
    pl = _planners(args.seed)
    res = _time_cycles(scenes, pl, args.warmup)
    times = res["times"]
    load = os.getloadavg()
    print(f"forte-gym bench planning: {n} cycles, synthetic corridor with 4 moving pedestrians, seed {args.seed}")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}; "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    bars = {"tsr": 5.0, "tsr_no_prev": 5.0, "dwa": 10.0, "teb": 30.0, "tsr_forte": 5.0, "dwa_forte": 10.0,
            "mppi": 2.0 * 1e3 * float(np.median(times["dwa_forte"])),
            "lattice": 2.0 * 1e3 * float(np.median(times["dwa_forte"]))}
    labels = {"tsr": "TSR (with hysteresis)", "tsr_no_prev": "TSR (no previous path)",
              "astar_ref": "A* reference (w/o TSR)", "dwa": "DWA (module defaults)", "teb": "TEB-like",
              "tsr_forte": "TSR (FORTE_TSR)", "dwa_forte": "DWA (FORTE_DWA + local map)",
              "mppi": "MPPI (MPPIParams + local map)", "lattice": "ST-lattice (LatticeParams + map)"}
    for k, ts in times.items():
        bar = bars.get(k)
        verdict = "" if bar is None else (f"  bar {bar:.1f} ms: " + ("PASS" if np.median(ts) * 1e3 <= bar else "FAIL"))
        print(f"  {labels[k]:28s} {_stats(ts)}{verdict}")
    print(f"  TSR selection modes: {res['modes']}; TEB function evaluations median {np.median(res['teb_nfev']):.0f}")
    p = pl["mppi"].params
    print(f"  MPPI: {p.iterations} iterations x ({p.batch_size} sampled + structured) sequences of {p.n_steps} steps "
          f"({p.horizon:.1f} s); bar = 2 x DWA (FORTE_DWA)'s median; statuses {res['mppi_modes']}")
    q = pl["lattice"].params
    print(f"  ST-lattice: beam {q.beam_width} x {len(commands(q))} primitives of {q.segment_steps} steps, "
          f"{q.n_steps // q.segment_steps} layers ({q.n_steps * q.model_dt:.1f} s); bar = 2 x DWA (FORTE_DWA)'s "
          f"median; statuses {res['lattice_modes']}")
    return 0
