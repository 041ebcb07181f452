"""One episode loop for every caller: the benchmark, the demo, ``bench soak`` and the timing
commands, ``predict-bench --closed-loop``, data collection and the HEIGHT agent's held-out
evaluation.

``rollout(env, policy, seed)`` runs one episode from ``env.reset(seed=seed)`` to termination,
truncation or ``max_steps`` and returns a :class:`Rollout`. ``policy`` is either an SB3-style
predictor (``predict(observation, state=None, episode_start=None, deterministic=True)``, as
every registered method has; it is called on a batch of one with ``episode_start`` set on the
first step, as SB3's ``evaluate_policy`` does) or a plain function ``observation -> action``.

Hooks, all optional:

* ``before_step(obs, env)``: called with every observation before the action is chosen (the
  env not yet stepped: what a recorder or a predictor under test sees at that instant);
* ``on_frame(env)``: called after the reset and after every step (a clip recorder);
* ``on_step(obs, action, reward, info)``: called after every step with its result.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Rollout", "rollout", "as_actor"]


@dataclass
class Rollout:
    """The record of one episode.

    ``xy`` (T+1, 2): true robot positions in m from the reset on (``info["robot_pose"]``;
    empty for an env without it); ``humans`` (T, N, 5): pedestrian states after each step
    (``info["privileged_humans"]``); ``info``: the last step's info, with ``info["outcome"]``
    always set (``"timeout"`` when only a step cap or a wrapper truncated it); ``steps``;
    ``min_dist``: the smallest ``info["min_dist_pedestrian"]`` (m) over the steps;
    ``total_reward``: the undiscounted return; ``ended``: the env terminated or truncated the
    episode (False when ``max_steps`` stopped it first)."""

    xy: np.ndarray
    humans: np.ndarray
    info: dict[str, Any]
    steps: int
    min_dist: float
    total_reward: float = 0.0
    ended: bool = True
    outcome: str = field(init=False)

    def __post_init__(self) -> None:
        self.outcome = str(self.info.get("outcome"))


def _batch(obs: Any) -> Any:
    if isinstance(obs, dict):
        return {k: np.asarray(v)[None] for k, v in obs.items()}
    return np.asarray(obs)[None]


def as_actor(policy: Any, deterministic: bool = True) -> Callable[[Any, bool], Any]:
    """``act(obs, episode_start) -> action`` for an SB3-style predictor (batch of one) or a
    plain ``obs -> action`` function."""
    if hasattr(policy, "predict"):
        def act(obs: Any, start: bool) -> Any:
            action, _ = policy.predict(_batch(obs), episode_start=np.array([start]), deterministic=deterministic)
            return np.asarray(action)[0]

        return act
    return lambda obs, start: policy(obs)


def rollout(env: Any, policy: Any, seed: int | None = None, *, max_steps: int | None = None,
            before_step: Callable[[Any, Any], None] | None = None,
            on_frame: Callable[[Any], None] | None = None,
            on_step: Callable[[Any, Any, float, dict[str, Any]], None] | None = None,
            record: bool = True, deterministic: bool = True) -> Rollout:
    """Run ``policy`` on ``env`` for one episode (see the module docstring). ``max_steps`` caps
    the steps (None: until the env ends the episode); ``record=False`` keeps no positions or
    pedestrian states (a memory soak)."""
    act = as_actor(policy, deterministic)
    obs, info = env.reset(seed=seed)
    xy = [info["robot_pose"][:2]] if record and "robot_pose" in info else []
    humans: list[np.ndarray] = []
    start, steps, min_dist, total, ended = True, 0, math.inf, 0.0, False
    if on_frame is not None:
        on_frame(env)
    while max_steps is None or steps < max_steps:
        if before_step is not None:
            before_step(obs, env)
        action = act(obs, start)
        start = False
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        total += float(reward)
        if record:
            if "robot_pose" in info:
                xy.append(info["robot_pose"][:2])
            if "privileged_humans" in info:
                humans.append(info["privileged_humans"])
        min_dist = min(min_dist, float(info.get("min_dist_pedestrian", math.inf)))
        if on_frame is not None:
            on_frame(env)
        if on_step is not None:
            on_step(obs, action, float(reward), info)
        if terminated or truncated:
            if not info.get("outcome"):
                info["outcome"] = "timeout" if truncated else "unknown"
            ended = True
            break
    else:  # max_steps stopped it first
        info = {**info, "outcome": info.get("outcome") or "timeout"}
    return Rollout(np.asarray(xy, dtype=np.float64).reshape(-1, 2), np.asarray(humans, dtype=np.float64), info,
                   steps, min_dist, total, ended)
