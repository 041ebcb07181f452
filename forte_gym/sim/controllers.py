"""A simple built-in controller (an SB3 ``PolicyPredictor``) for demos and data collection."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from forte_gym.spec import DEFAULT_ROBOT, DEFAULT_SENSOR, RobotSpec, SensorSpec


@dataclass(frozen=True)
class GoalSeekingParams:
    """Gains and distances of the goal-seeking controller."""

    robot: RobotSpec = DEFAULT_ROBOT  # speed limits (v_max, omega_max)
    sensor: SensorSpec = DEFAULT_SENSOR  # beam angles of the scan
    k_heading: float = 1.5  # rad/s per rad of heading error
    sector_half_angle_deg: float = 30.0  # deg, frontal sector watched for obstacles
    stop_distance: float = 0.55  # m (range from the robot centre): stop and turn away
    slow_distance: float = 1.5  # m: scale the speed down linearly below this range


class GoalSeekingController:
    """Heads to the goal; brakes and turns away when the frontal LiDAR sector is close.

    ``predict(observation, state=None, episode_start=None, deterministic=True)`` follows
    stable-baselines3's ``PolicyPredictor``: ``observation`` is the env's Dict observation,
    single or batched (leading axis). Actions are in physical units (v m/s, omega rad/s), so
    use it on the unwrapped action space (no ``RescaleAction``).
    """

    def __init__(self, params: GoalSeekingParams | None = None, **kwargs: Any) -> None:
        from forte_gym.config import from_kwargs, strict_replace

        self.params = strict_replace(params, **kwargs) if params else from_kwargs(GoalSeekingParams, **kwargs)

    def _act(self, scan: np.ndarray, goal: np.ndarray) -> np.ndarray:
        p = self.params
        angles = p.sensor.angles
        if scan.shape[-1] != len(angles):
            raise ValueError(f"scan has {scan.shape[-1]} beams, GoalSeekingParams.sensor {len(angles)}")
        w_max = p.robot.omega_max
        heading_err = np.arctan2(goal[:, 1], goal[:, 0])
        omega = np.clip(p.k_heading * heading_err, -w_max, w_max)
        v = p.robot.v_max * np.clip(np.cos(heading_err), 0.0, 1.0)
        front = np.abs(angles) <= np.deg2rad(p.sector_half_angle_deg)
        d_front = scan[:, front].min(axis=1)
        left = scan[:, (angles > 0) & (angles <= np.pi / 2)].mean(axis=1)
        right = scan[:, (angles < 0) & (angles >= -np.pi / 2)].mean(axis=1)
        scale = np.clip((d_front - p.stop_distance) / (p.slow_distance - p.stop_distance), 0.0, 1.0)
        v = v * scale
        blocked = d_front <= p.stop_distance
        turn_away = np.where(left >= right, w_max, -w_max)
        omega = np.where(blocked, turn_away, omega)
        return np.stack([v, omega], axis=-1).astype(np.float32)

    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        scan = np.asarray(observation["scan"], dtype=np.float64)
        goal = np.asarray(observation["goal"], dtype=np.float64)
        single = scan.ndim == 1
        act = self._act(scan.reshape(-1, scan.shape[-1]), goal.reshape(-1, 2))
        return (act[0] if single else act), state
