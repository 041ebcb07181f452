"""HEIGHT's reward (CrowdNav_HEIGHT ``crowd_sim_var_human.py: calc_reward``, turtlebot values
of ``crowd_nav/configs/config.py``), as named terms over a Forte env's step.

Per step, exactly one of the main terms (in this order of precedence):

- ``timeout``: 0 when the episode is truncated;
- ``collision``: -20 on a collision (pedestrian or static);
- ``success``: +20 at the goal;
- ``discomfort``: ``(d_min - 0.25) * 10 * dt`` when the surface distance ``d_min`` (m) to the
  nearest pedestrian is below 0.25 m (dt = 0.1 s: at most -0.25 per step);
- ``potential``: ``2 * (d_prev - d_goal)``, the decrease of the distance to the goal (m) since
  the last potential step, clipped to +-2 * dt * v_max; the potential is only updated on the
  steps that pay it (as HEIGHT's ``calc_potential_reward``);

plus, every step, ``spin`` = ``-0.05 * omega^2`` (clipped at ``0.05 * omega_max^2``),
``back`` = ``-0.1 * |v|`` when reversing (v < 0), and ``time`` = -0.025. ``v, omega`` are the
reached velocity after the step. One difference: HEIGHT evaluates the reward on the state
before its action is applied; here it is the state the step reached (the usual MDP reward).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from forte_gym.spec import CONTROL_DT, RobotSpec

COLLISIONS = ("collision_pedestrian", "collision_static")


@dataclass(frozen=True)
class HeightRewardParams:
    """HEIGHT's reward weights (CrowdNav_HEIGHT config, turtlebot kinematics)."""

    success: float = 20.0  # per success
    collision: float = -20.0  # per collision
    discomfort_dist: float = 0.25  # m, surface-to-surface
    discomfort_factor: float = 10.0  # per m of intrusion per s
    potential_factor: float = 2.0  # per m of goal-distance decrease
    spin_factor: float = 0.05  # per (rad/s)^2 per step
    back_factor: float = 0.1  # per m/s of reverse speed per step
    time: float = -0.025  # per step


def potential_term(prev_dist: float, dist: float, p: HeightRewardParams, robot: RobotSpec,
                   dt: float = CONTROL_DT) -> float:
    """``potential_factor * (prev_dist - dist)``, clipped to +-potential_factor * dt * v_max."""
    bound = p.potential_factor * dt * robot.v_max
    return float(np.clip(p.potential_factor * (prev_dist - dist), -bound, bound))


def discomfort_term(min_dist: float, p: HeightRewardParams, dt: float = CONTROL_DT) -> float:
    """``(min_dist - discomfort_dist) * discomfort_factor * dt`` (<= 0) inside the discomfort
    distance, else 0."""
    if not min_dist < p.discomfort_dist:
        return 0.0
    return (min_dist - p.discomfort_dist) * p.discomfort_factor * dt


def spin_term(omega: float, p: HeightRewardParams, robot: RobotSpec) -> float:
    """``-spin_factor * omega^2``, no worse than ``-spin_factor * omega_max^2``."""
    return -p.spin_factor * min(omega * omega, robot.omega_max ** 2)


def back_term(v: float, p: HeightRewardParams, robot: RobotSpec) -> float:
    """``-back_factor * |v|`` when reversing (v < 0), else 0."""
    return -p.back_factor * min(abs(v), max(abs(robot.v_min), robot.v_max)) if v < 0 else 0.0


def height_reward_terms(outcome: str | None, truncated: bool, dist: float, prev_dist: float,
                        min_dist: float, v: float, omega: float, p: HeightRewardParams,
                        robot: RobotSpec, dt: float = CONTROL_DT) -> dict[str, float]:
    """HEIGHT's named terms of one step (see the module docstring); zero terms are present.

    ``dist`` and ``prev_dist`` (m) are the goal distance now and at the last potential update,
    ``min_dist`` (m) the surface distance to the nearest pedestrian, ``v, omega`` the reached
    velocity (m/s, rad/s)."""
    terms = dict.fromkeys(("timeout", "collision", "success", "discomfort", "potential"), 0.0)
    if outcome in COLLISIONS:
        terms["collision"] = p.collision
    elif outcome == "success":
        terms["success"] = p.success
    elif truncated:
        terms["timeout"] = 0.0
    elif min_dist < p.discomfort_dist:
        terms["discomfort"] = discomfort_term(min_dist, p, dt)
    else:
        terms["potential"] = potential_term(prev_dist, dist, p, robot, dt)
    terms["spin"] = spin_term(omega, p, robot)
    terms["back"] = back_term(v, p, robot)
    terms["time"] = p.time
    return terms


def pays_potential(outcome: str | None, truncated: bool, min_dist: float, p: HeightRewardParams) -> bool:
    """Whether this step was a potential step (so the potential moves to the current distance)."""
    return outcome is None and not truncated and not min_dist < p.discomfort_dist


class HeightReward(gym.Wrapper):
    """Replace a Forte env's reward with HEIGHT's (:func:`height_reward_terms`).

    ``info["height_reward_terms"]`` holds the named terms of the step; the env's own terms stay
    in ``info["reward_terms"]``. Reads ``info["outcome"]``, ``info["distance_to_goal"]``,
    ``info["min_dist_pedestrian"]`` and ``obs["velocity"]``.
    """

    def __init__(self, env: gym.Env, params: HeightRewardParams = HeightRewardParams()) -> None:
        super().__init__(env)
        self.params = params
        self._potential_dist = math.nan

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._potential_dist = float(info["distance_to_goal"])
        return obs, info

    def step(self, action: Any):
        obs, _, terminated, truncated, info = self.env.step(action)
        u = self.env.unwrapped
        dist, min_dist = float(info["distance_to_goal"]), float(info["min_dist_pedestrian"])
        v, omega = (float(x) for x in np.asarray(obs["velocity"]).reshape(2))
        outcome = info.get("outcome")
        terms = height_reward_terms(outcome, truncated, dist, self._potential_dist, min_dist, v, omega,
                                    self.params, u.robot_spec, u.dt)
        if pays_potential(outcome, truncated, min_dist, self.params):
            self._potential_dist = dist
        info["height_reward_terms"] = terms
        return obs, float(sum(terms.values())), terminated, truncated, info
