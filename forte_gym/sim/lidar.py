"""Vectorized 2D LiDAR: ray casting against segments and circles in numpy (no per-beam loop)."""
from __future__ import annotations

import numpy as np

from forte_gym.spec import DEFAULT_SENSOR, SensorSpec


def beam_angles(n_beams: int = 1080, fov_deg: float = 270.0) -> np.ndarray:
    """Beam angles (rad) in the robot frame: ``linspace(-fov/2, +fov/2, n_beams)`` (``SensorSpec.angles``)."""
    return SensorSpec(n_beams=n_beams, fov_deg=fov_deg).angles


class Lidar:
    """A planar LiDAR at the robot centre.

    ``cast(pose, segments, circles)`` returns noise-free ranges (m, no return = max range) and,
    per beam, the index of the circle it hit (``-1`` for a segment or no return). The ray
    algebra runs in float32 over (obstacles, beams) arrays: the ranges are reported as float32
    anyway, and it is about 3x faster than float64 for the 1080-beam scans.
    """

    def __init__(self, spec: SensorSpec = DEFAULT_SENSOR) -> None:
        self.config = spec
        self.angles = spec.angles
        self._cos = np.cos(self.angles).astype(np.float32)
        self._sin = np.sin(self.angles).astype(np.float32)
        self.max_range = float(self.config.max_range)
        self._beams = np.arange(self.config.n_beams)

    def directions(self, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """World-frame unit beam directions (dx, dy), each (n_beams,) float32, for heading ``yaw``."""
        cy, sy = np.float32(np.cos(yaw)), np.float32(np.sin(yaw))
        return cy * self._cos - sy * self._sin, sy * self._cos + cy * self._sin

    def cast(
        self, pose: np.ndarray, segments: np.ndarray, circles: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Cast all beams from world pose (x, y, yaw).

        Args:
            pose: (3,) world pose of the sensor.
            segments: (S, 4) segments (x0, y0, x1, y1) in m.
            circles: (C, 3) circles (x, y, radius) in m.
        Returns:
            ranges (n_beams,) float32 in [0, max_range], hit_circle (n_beams,) int64 in [-1, C).
        """
        ox, oy, yaw = float(pose[0]), float(pose[1]), float(pose[2])
        dx, dy = self.directions(yaw)
        ranges = np.full(self.angles.shape, self.max_range, dtype=np.float32)
        hit = np.full(self.angles.shape, -1, dtype=np.int64)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if len(segments):
                np.minimum(ranges, _ray_segments(ox, oy, dx, dy, segments).min(axis=0), out=ranges)
            if len(circles):
                t = _ray_circles(ox, oy, dx, dy, circles)
                j = t.argmin(axis=0)
                tc = t[j, self._beams]
                closer = tc < ranges
                ranges = np.where(closer, tc, ranges)
                hit = np.where(closer, j, -1)
        return ranges, hit


def _ray_segments(ox: float, oy: float, dx: np.ndarray, dy: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Distances (S, B) along rays o + t d to segments a + u e, inf where they miss.

    With w = a - o: t = (w x e) / (d x e) and u = (w x d) / (d x e); a hit needs t > 0 and
    0 <= u <= 1 (nan, from parallel rays, fails every comparison).
    """
    f = np.float32
    ax, ay = (seg[:, 0] - ox).astype(f)[:, None], (seg[:, 1] - oy).astype(f)[:, None]
    ex, ey = (seg[:, 2] - seg[:, 0]).astype(f)[:, None], (seg[:, 3] - seg[:, 1]).astype(f)[:, None]
    inv = 1.0 / (ey * dx - ex * dy)
    t = (ax * ey - ay * ex) * inv
    u = (ax * dy - ay * dx) * inv
    return np.where((t > 0) & (u >= 0) & (u <= 1), t, np.float32(np.inf))


def _ray_circles(ox: float, oy: float, dx: np.ndarray, dy: np.ndarray, circ: np.ndarray) -> np.ndarray:
    """Distances (C, B) along rays to the first crossing of circles, inf where they miss."""
    f = np.float32
    wx, wy = (circ[:, 0] - ox).astype(f)[:, None], (circ[:, 1] - oy).astype(f)[:, None]
    c2 = wx * wx + wy * wy - (circ[:, 2] * circ[:, 2]).astype(f)[:, None]
    proj = wx * dx + wy * dy
    t = proj - np.sqrt(proj * proj - c2)  # nan where the ray misses the circle
    return np.where(t > 0, t, np.float32(np.inf))
