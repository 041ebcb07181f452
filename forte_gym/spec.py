"""The robot, its LiDAR and the control period: one home for each (ground floor, like geometry.py).

Every part that needs a robot limit, a beam angle or the control period reads it from here:
the env builds its robot, LiDAR and spaces from a :class:`RobotSpec` and a
:class:`SensorSpec` (``ForteEnvConfig.robot`` / ``.lidar``) and exposes them
(``env.unwrapped.robot_spec``, ``.sensor_spec``, ``.dt``); the FORTE policy takes them once,
from the env it is attached to or given, and derives every planner's limits and the OGM
construction from them (docs/design.md). Defaults: a TurtleBot2-like disk and the
OGM-Turtlebot2 LiDAR (1080 beams over 270 deg, 20 m no-return range).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property
from typing import Any, TypeVar

import numpy as np

from forte_gym.config import ConfigError, from_kwargs

CONTROL_DT = 0.1  # s, control period of one env step (and the forecast step Delta t)

T = TypeVar("T")


def check_number(owner: str, name: str, value: Any, *, positive: bool = False, nonnegative: bool = False,
                 integer: bool = False, minimum: float | None = None) -> float | int:
    """``value`` as a float (or int), or a ``ConfigError`` naming ``owner.name``.

    Rejects bools, non-numbers, NaN/inf, non-integers where ``integer`` (2.5 is not a count,
    2.0 is), and values outside the stated sign / minimum.
    """
    where = f"{owner}.{name}" if owner else name
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{where} must be a number, got {value!r}")
    if not math.isfinite(float(value)):
        raise ConfigError(f"{where} must be finite, got {value!r}")
    if integer:
        if float(value) != int(value):
            raise ConfigError(f"{where} must be an integer (a count), got {value!r}")
        value = int(value)
    else:
        value = float(value)
    if positive and not value > 0:
        raise ConfigError(f"{where} must be > 0, got {value!r}")
    if nonnegative and not value >= 0:
        raise ConfigError(f"{where} must be >= 0, got {value!r}")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{where} must be >= {minimum}, got {value!r}")
    return value


def coerce_spec(cls: type[T], value: Any, owner: str) -> T:
    """A spec given as an instance or as a dict of its fields (strict keys), else ``ConfigError``."""
    if isinstance(value, cls):
        return value
    if isinstance(value, dict):
        return from_kwargs(cls, **value)
    raise ConfigError(f"{owner} must be a {cls.__name__} or a dict of its fields "
                      f"{[f.name for f in fields(cls)]}, got {type(value).__name__}")


@dataclass(frozen=True)
class RobotSpec:
    """TurtleBot2-like differential-drive disk with a velocity smoother (units on every field)."""

    radius: float = 0.18  # m
    v_min: float = -0.2  # m/s (reverse)
    v_max: float = 0.5  # m/s
    omega_max: float = 1.5  # rad/s, symmetric bound |omega| <= omega_max
    acc_v: float = 1.0  # m/s^2, linear acceleration limit of the velocity smoother
    acc_omega: float = 3.0  # rad/s^2, angular acceleration limit of the velocity smoother

    def __post_init__(self) -> None:
        for f in fields(self):
            pos = f.name in ("radius", "omega_max", "acc_v", "acc_omega")
            object.__setattr__(self, f.name, check_number("RobotSpec", f.name, getattr(self, f.name), positive=pos))
        if not (self.v_min <= 0.0 < self.v_max):
            raise ConfigError(f"RobotSpec needs v_min <= 0 < v_max, got v_min={self.v_min}, v_max={self.v_max}")

    @property
    def a_max(self) -> float:
        """Linear acceleration limit (m/s^2), alias of ``acc_v``."""
        return self.acc_v

    @property
    def alpha_max(self) -> float:
        """Angular acceleration limit (rad/s^2), alias of ``acc_omega``."""
        return self.acc_omega


@dataclass(frozen=True)
class SensorSpec:
    """Planar LiDAR at the robot centre: ``n_beams`` beams at ``linspace(-fov/2, +fov/2)`` in the
    robot frame (x forward, y left); no return reports ``max_range``."""

    n_beams: int = 1080
    fov_deg: float = 270.0  # deg
    max_range: float = 20.0  # m, the no-return value
    noise_std: float = 0.01  # m, Gaussian range noise (0 disables)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_beams", check_number("SensorSpec", "n_beams", self.n_beams, integer=True,
                                                         minimum=2))
        object.__setattr__(self, "fov_deg", check_number("SensorSpec", "fov_deg", self.fov_deg, positive=True))
        if self.fov_deg > 360.0:
            raise ConfigError(f"SensorSpec.fov_deg must be in (0, 360], got {self.fov_deg}")
        object.__setattr__(self, "max_range", check_number("SensorSpec", "max_range", self.max_range,
                                                           positive=True))
        object.__setattr__(self, "noise_std", check_number("SensorSpec", "noise_std", self.noise_std,
                                                           nonnegative=True))

    @cached_property
    def angles(self) -> np.ndarray:
        """(n_beams,) read-only beam angles in rad, robot frame."""
        half = np.deg2rad(self.fov_deg) / 2.0
        a = np.linspace(-half, half, self.n_beams)
        a.setflags(write=False)
        return a


DEFAULT_ROBOT = RobotSpec()
DEFAULT_SENSOR = SensorSpec()
