"""Fixed-length history of the last tau scans, poses and velocities (oldest first)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forte_gym.spec import CONTROL_DT, DEFAULT_SENSOR, SensorSpec


@dataclass
class History:
    """The last tau observations, oldest first.

    scans: (tau, n_beams) float32 ranges in m, beams at ``sensor.angles``
    poses: (tau, 3) float64 odometry poses (x, y, yaw) in the world/odometry frame
    velocities: (tau, 2) float64 measured (v, omega) in m/s, rad/s
    dt: control period in s
    sensor: the LiDAR that took the scans (beam angles, no-return range)
    steps: optional (tau,) int64 control-step index of each entry since the episode began
        (``HistoryBuffer`` fills it; warm-start copies repeat the first entry's), so a stateful
        predictor (a tracker) can tell which entries it has not read yet
    """

    scans: np.ndarray
    poses: np.ndarray
    velocities: np.ndarray
    dt: float = CONTROL_DT
    sensor: SensorSpec = DEFAULT_SENSOR
    steps: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not (len(self.scans) == len(self.poses) == len(self.velocities)):
            raise ValueError(
                f"History lengths differ: scans {len(self.scans)}, poses {len(self.poses)}, "
                f"velocities {len(self.velocities)}"
            )
        if self.steps is not None and len(self.steps) != len(self.scans):
            raise ValueError(f"History steps has {len(self.steps)} entries, scans {len(self.scans)}")
        if np.shape(self.scans)[-1] != self.sensor.n_beams:
            raise ValueError(f"History scans have {np.shape(self.scans)[-1]} beams, the sensor "
                             f"{self.sensor.n_beams}")

    @property
    def tau(self) -> int:
        return len(self.scans)


class HistoryBuffer:
    """Ring buffer of the last ``tau`` observations.

    ``push(scan, pose, velocity)`` appends one control step (scan (n,) ranges in m, pose (3,)
    world/odometry, velocity (2,) measured (v, omega)); ``reset()`` empties it (call at every
    episode start). ``as_history()`` returns a :class:`History` of exactly ``tau`` entries:
    while fewer than ``tau`` have been pushed, the missing oldest entries are filled by
    repeating the first (oldest) pushed entry, i.e. the robot appears to have been standing
    there seeing that scan -- the usual warm-start for a sliding window at episode start.
    """

    def __init__(self, tau: int = 10, dt: float = CONTROL_DT, sensor: SensorSpec = DEFAULT_SENSOR) -> None:
        if tau < 1:
            raise ValueError("tau must be >= 1")
        self.tau = int(tau)
        self.dt = float(dt)
        self.sensor = sensor
        self.reset()

    def reset(self) -> None:
        self._scans: list[np.ndarray] = []
        self._poses: list[np.ndarray] = []
        self._vels: list[np.ndarray] = []
        self._pushed = 0  # observations pushed since the reset (the next one's step index)

    def push(self, scan: np.ndarray, pose: np.ndarray, velocity: np.ndarray) -> None:
        scan = np.asarray(scan, dtype=np.float32).reshape(-1)
        if scan.size != self.sensor.n_beams:
            raise ValueError(f"scan has {scan.size} beams, the sensor {self.sensor.n_beams}")
        self._scans.append(scan.copy())
        self._poses.append(np.asarray(pose, dtype=np.float64).reshape(3).copy())
        self._vels.append(np.asarray(velocity, dtype=np.float64).reshape(2).copy())
        self._pushed += 1
        if len(self._scans) > self.tau:
            del self._scans[0], self._poses[0], self._vels[0]

    def push_obs(self, obs: dict[str, np.ndarray]) -> None:
        """Push a Forte env observation (keys ``scan``, ``pose``, ``velocity``)."""
        self.push(obs["scan"], obs["pose"], obs["velocity"])

    def __len__(self) -> int:
        return len(self._scans)

    @property
    def full(self) -> bool:
        return len(self._scans) == self.tau

    @property
    def empty(self) -> bool:
        return not self._scans

    def as_history(self) -> History:
        if not self._scans:
            raise RuntimeError("HistoryBuffer is empty: push at least one observation first")
        pad = self.tau - len(self._scans)
        idx = [0] * pad + list(range(len(self._scans)))
        return History(
            scans=np.stack([self._scans[i] for i in idx]),
            poses=np.stack([self._poses[i] for i in idx]),
            velocities=np.stack([self._vels[i] for i in idx]),
            dt=self.dt,
            sensor=self.sensor,
            steps=self._pushed - len(self._scans) + np.asarray(idx, dtype=np.int64),
        )
