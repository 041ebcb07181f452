"""Fixed-length history of the last tau scans, poses and velocities (oldest first)."""
from __future__ import annotations

import numpy as np

from forte_gym.prediction.base import History


class HistoryBuffer:
    """Ring buffer of the last ``tau`` observations.

    ``push(scan, pose, velocity)`` appends one control step (scan (n,) ranges in m, pose (3,)
    world/odometry, velocity (2,) measured (v, omega)); ``reset()`` empties it (call at every
    episode start). ``as_history()`` returns a :class:`History` of exactly ``tau`` entries:
    while fewer than ``tau`` have been pushed, the missing oldest entries are filled by
    repeating the first (oldest) pushed entry, i.e. the robot appears to have been standing
    there seeing that scan -- the usual warm-start for a sliding window at episode start.
    """

    def __init__(self, tau: int = 10, dt: float = 0.1) -> None:
        if tau < 1:
            raise ValueError("tau must be >= 1")
        self.tau = int(tau)
        self.dt = float(dt)
        self.reset()

    def reset(self) -> None:
        self._scans: list[np.ndarray] = []
        self._poses: list[np.ndarray] = []
        self._vels: list[np.ndarray] = []

    def push(self, scan: np.ndarray, pose: np.ndarray, velocity: np.ndarray) -> None:
        scan = np.asarray(scan, dtype=np.float32).reshape(-1)
        if self._scans and scan.shape != self._scans[0].shape:
            raise ValueError(f"scan has {scan.size} beams, the buffer holds {self._scans[0].size}")
        self._scans.append(scan.copy())
        self._poses.append(np.asarray(pose, dtype=np.float64).reshape(3).copy())
        self._vels.append(np.asarray(velocity, dtype=np.float64).reshape(2).copy())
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
        )
