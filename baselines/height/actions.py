"""HEIGHT's action space: 9 discrete velocity increments, integrated into a (v, omega) command.

HEIGHT (CrowdNav_HEIGHT ``crowd_sim_tb2.py``, ``action_convert``) picks one of 9 changes of the
commanded velocity each step, ``dv in {+0.05, 0, -0.05}`` m/s x ``domega in {+0.1, 0, -0.1}``
rad/s, and clips the integrated command to the robot's limits. Index ``3 * i + j`` is
``(DV[i], DOMEGA[j])`` as in HEIGHT's table (0: (+0.05, +0.1), 4: (0, 0), 8: (-0.05, -0.1)).

The alternative, the env's continuous ``(v, omega)`` box rescaled to [-1, 1], is
:func:`continuous_actions` (``gymnasium.wrappers.RescaleAction``).
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import RescaleAction

from forte_gym.spec import RobotSpec

DV = (0.05, 0.0, -0.05)  # m/s per step
DOMEGA = (0.1, 0.0, -0.1)  # rad/s per step
INCREMENTS = np.array([(dv, dw) for dv in DV for dw in DOMEGA], dtype=np.float64)  # (9, 2)
ACTION_MODES = ("increments", "continuous")


def integrate_increment(command: np.ndarray, index: np.ndarray | int, robot: RobotSpec) -> np.ndarray:
    """The new commanded (..., 2) (v m/s, omega rad/s): ``command + INCREMENTS[index]`` clipped
    to [v_min, v_max] x [-omega_max, omega_max]."""
    new = np.asarray(command, dtype=np.float64) + INCREMENTS[np.asarray(index, dtype=np.int64)]
    lo = np.array([robot.v_min, -robot.omega_max])
    hi = np.array([robot.v_max, robot.omega_max])
    return np.clip(new, lo, hi)


class HeightIncrementActions(gym.ActionWrapper):
    """``Discrete(9)`` velocity increments over a Forte env's (v, omega) box.

    The wrapper keeps the commanded velocity (``self.command``, (2,) m/s and rad/s), sets it to
    zero on ``reset`` and sends the integrated, clipped command each step. The robot's limits
    come from ``env.unwrapped.robot_spec``.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.robot: RobotSpec = env.unwrapped.robot_spec
        self.action_space = spaces.Discrete(len(INCREMENTS))
        self.command = np.zeros(2)

    def reset(self, **kwargs: Any):
        self.command = np.zeros(2)
        return self.env.reset(**kwargs)

    def action(self, action: Any) -> np.ndarray:
        self.command = integrate_increment(self.command, int(np.asarray(action).reshape(())), self.robot)
        return self.command.astype(np.float32)


def continuous_actions(env: gym.Env) -> gym.Env:
    """The env's (v, omega) box rescaled to [-1, 1]^2 (for a Gaussian PPO policy)."""
    one = np.ones(2, np.float32)
    return RescaleAction(env, -one, one)
