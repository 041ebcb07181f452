"""The static world: walls, corridor sides, door frames (segments) and pillars (circles).

Every static element exists twice: as numpy arrays (for the vectorized LiDAR and the
social-force wall term) and as pymunk static shapes (for the robot's collision test).
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import pymunk

# collision types and filter categories shared by the world, the crowd and the robot
COLLISION_STATIC = 1
COLLISION_PEDESTRIAN = 2
CAT_STATIC = 0b001
CAT_PEDESTRIAN = 0b010
CAT_ROBOT = 0b100


def rectangle_segments(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float, float, float]]:
    """The 4 sides of an axis-aligned rectangle [x0, x1] x [y0, y1] (m) as segments."""
    return [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]


class StaticWorld:
    """Static geometry of a scene.

    Args:
        segments: iterable of (x0, y0, x1, y1) wall segments in m (zero thickness).
        circles: iterable of (x, y, radius) pillars in m.
        bounds: (x_min, y_min, x_max, y_max) drawing extent in m.
    """

    def __init__(
        self,
        segments: Iterable[Sequence[float]],
        circles: Iterable[Sequence[float]] = (),
        bounds: Sequence[float] | None = None,
    ) -> None:
        self.segments = np.asarray(list(segments), dtype=np.float64).reshape(-1, 4)
        self.circles = np.asarray(list(circles), dtype=np.float64).reshape(-1, 3)
        if bounds is None:
            pts = np.concatenate([self.segments[:, :2], self.segments[:, 2:], self.circles[:, :2]])
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            bounds = (lo[0], lo[1], hi[0], hi[1])
        self.bounds = tuple(float(b) for b in bounds)

    def add_to_space(self, space: pymunk.Space) -> list[pymunk.Shape]:
        """Add the static shapes to ``space`` (they collide with the robot only)."""
        shapes: list[pymunk.Shape] = []
        filt = pymunk.ShapeFilter(categories=CAT_STATIC, mask=pymunk.ShapeFilter.ALL_MASKS())
        for x0, y0, x1, y1 in self.segments:
            shapes.append(pymunk.Segment(space.static_body, (x0, y0), (x1, y1), 0.0))
        for x, y, r in self.circles:
            shapes.append(pymunk.Circle(space.static_body, float(r), (float(x), float(y))))
        for s in shapes:
            s.collision_type = COLLISION_STATIC
            s.filter = filt
        space.add(*shapes)
        return shapes

    def distance(self, pts: np.ndarray) -> np.ndarray:
        """Distance (m) from points (N, 2) to the nearest static surface; inf if there is none."""
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        out = np.full(len(pts), np.inf)
        if len(self.segments):
            _, d = closest_points_on_segments(pts, self.segments)
            out = np.minimum(out, d.min(axis=1))
        if len(self.circles):
            d = np.linalg.norm(pts[:, None, :] - self.circles[None, :, :2], axis=-1) - self.circles[None, :, 2]
            out = np.minimum(out, d.min(axis=1))
        return out


def closest_points_on_segments(pts: np.ndarray, segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest points (N, S, 2) on segments (S, 4) to points (N, 2), and their distances (N, S)."""
    a = segments[None, :, :2]
    e = segments[None, :, 2:] - segments[None, :, :2]
    ee = np.maximum((e * e).sum(-1), 1e-12)
    u = np.clip(((pts[:, None, :] - a) * e).sum(-1) / ee, 0.0, 1.0)
    q = a + u[..., None] * e
    d = np.linalg.norm(pts[:, None, :] - q, axis=-1)
    return q, d
