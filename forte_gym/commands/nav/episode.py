"""One benchmark episode: build the env and the policy, roll out, and make its CSV row.

Each episode builds a fresh env (``gym.make``) and a fresh policy and resets the env with
the protocol seed, so a row depends only on (method, options, env, seed, env config) and
not on which process ran it or what ran before: local, multi-process and Ray runs give the
same rows, and a resumed run the same rows as an uninterrupted one. Only the wall-clock
columns (``TIMING_FIELDS``) differ between runs.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forte_gym.metrics.navigation import (
    PERSONAL_SPACE_RADIUS,
    count_entries,
    path_length,
    pedestrian_distances,
    stage_time_stats,
    static_distances,
    time_inside,
)
from forte_gym.rollout import Rollout, rollout
from policies.registry import MethodSpec

STAGE_KEYS = ("prediction", "transform", "guidance", "local_planner", "total")
# the columns of the first eval-nav (the README's tables were made with them); *_ms = median
BASE_FIELDS = ["method", "env", "seed", "outcome", "success", "time_to_goal", "sim_time", "steps",
               "min_dist_pedestrian", "wall_s"] + [f"{s}_ms" for s in STAGE_KEYS]
# safety and path columns (m, s, counts; see forte_gym.metrics.navigation)
SAFETY_FIELDS = ["collision_type", "path_length", "final_goal_dist", "min_dist_static",
                 "personal_space_time", "personal_space_intrusions"]
STAT_FIELDS = [f"{s}_{stat}_ms" for stat in ("mean", "p95") for s in STAGE_KEYS]
CSV_FIELDS = BASE_FIELDS + SAFETY_FIELDS + STAT_FIELDS
TIMING_FIELDS = ("wall_s", *(f for f in CSV_FIELDS if f.endswith("_ms")))  # differ run to run

__all__ = ["STAGE_KEYS", "CSV_FIELDS", "TIMING_FIELDS", "EpisodeTask", "EpisodeResult", "run_episode", "episode_row"]


@dataclass(frozen=True)
class EpisodeTask:
    """Everything one episode depends on (picklable: it travels to workers and Ray tasks).

    ``options`` are ``method.make``'s keyword options; ``max_steps`` caps the env steps (None:
    the env's time limit); ``torch_threads`` is the worker's torch thread count;
    ``personal_space_radius`` in m (surface to surface).
    """

    method: MethodSpec
    options: dict[str, Any]
    env_id: str
    seed: int
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    max_steps: int | None = None
    torch_threads: int = 1
    personal_space_radius: float = PERSONAL_SPACE_RADIUS

    @property
    def key(self) -> tuple[str, str, int]:
        return self.method.name, self.env_id, self.seed


@dataclass
class EpisodeResult:
    """A finished episode: its CSV ``row`` and its ``trajectory`` (method, env, seed, outcome
    and the robot's positions ``xy`` in m, for the plots)."""

    row: dict[str, Any]
    trajectory: dict[str, Any]


def make_env(task: EpisodeTask):
    """The task's env, ``gym.make(env_id, **env_kwargs)`` with ``max_episode_steps`` if capped."""
    import gymnasium as gym

    import forte_gym  # noqa: F401  (registers the envs)

    kw = dict(task.env_kwargs)
    if task.max_steps is not None:
        kw["max_episode_steps"] = task.max_steps
    return gym.make(task.env_id, **kw)


def _round_or_blank(x: float, digits: int) -> float | str:
    return round(float(x), digits) if math.isfinite(x) else ""


def episode_row(task: EpisodeTask, ro: Rollout, env: Any, timings: list[dict[str, float]] | None,
                wall_s: float) -> dict[str, Any]:
    """The CSV row of a finished rollout (columns ``CSV_FIELDS``; units in the column names'
    docs: m, s, ms). ``timings``: the policy's per-cycle stage times (None: blank columns)."""
    u = env.unwrapped
    outcome = ro.info["outcome"]
    success = outcome == "success"
    sim_time = float(ro.info["sim_time"])
    radius = float(u.robot_spec.radius)
    d_ped = pedestrian_distances(ro.xy[1:], ro.humans, radius)
    d_static = static_distances(ro.xy[1:], u.static_segments, u.static_circles, radius)
    row: dict[str, Any] = {
        "method": task.method.name, "env": task.env_id, "seed": task.seed, "outcome": outcome,
        "success": int(success), "time_to_goal": round(sim_time, 3) if success else "",
        "sim_time": round(sim_time, 3), "steps": ro.steps,
        "min_dist_pedestrian": _round_or_blank(ro.min_dist, 4), "wall_s": round(wall_s, 2),
        "collision_type": outcome.removeprefix("collision_") if outcome.startswith("collision_") else "",
        "path_length": round(path_length(ro.xy), 3),
        "final_goal_dist": round(float(ro.info["distance_to_goal"]), 3),
        "min_dist_static": _round_or_blank(float(d_static.min()), 4),
        "personal_space_time": round(time_inside(d_ped, float(u.dt), task.personal_space_radius), 3),
        "personal_space_intrusions": count_entries(d_ped, task.personal_space_radius),
    }
    stats = stage_time_stats(timings or [], STAGE_KEYS)
    for s in STAGE_KEYS:
        st = stats.get(s, {})
        for col, stat in ((f"{s}_ms", "median"), (f"{s}_mean_ms", "mean"), (f"{s}_p95_ms", "p95")):
            row[col] = round(st[stat], 3) if stat in st else ""
    return row


def run_episode(task: EpisodeTask, on_frame: Callable[[Any], None] | None = None) -> EpisodeResult:
    """Build env and policy, roll out one episode, return its row and trajectory.

    With ``on_frame`` (see :func:`forte_gym.rollout.rollout`), the env renders with the policy's
    ``draw_overlay`` as its overlay, when the policy has one (for clips).
    """
    from forte_gym.threads import set_torch_threads

    set_torch_threads(task.torch_threads)  # torch's pool and the predictors' per-forecast thread use
    env = make_env(task)
    policy = task.method.make(**task.options)
    if hasattr(policy, "attach_env"):
        policy.attach_env(env)
    if on_frame is not None and hasattr(policy, "draw_overlay"):
        env.unwrapped.set_render_overlay(policy.draw_overlay)
    t0 = time.perf_counter()
    ro = rollout(env, policy, task.seed, on_frame=on_frame)
    wall_s = time.perf_counter() - t0
    env.close()
    row = episode_row(task, ro, env, getattr(policy, "timings", None), wall_s)
    traj = {"method": task.method.name, "env": task.env_id, "seed": task.seed, "outcome": row["outcome"],
            "xy": np.round(ro.xy, 3).tolist()}
    return EpisodeResult(row, traj)
