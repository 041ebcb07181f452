"""Drawing a FORTE cycle into the env's rendered frame (plotting kept out of the planners)."""
from __future__ import annotations

from typing import Any

import numpy as np
from PIL import Image, ImageDraw

from forte_gym.geometry import transform_points
from forte_gym.mapping.grid import GridSpec

__all__ = ["draw_record"]

CLASS_COLORS = [(230, 120, 20), (150, 60, 200), (20, 160, 160), (200, 40, 120), (120, 120, 20), (60, 90, 220)]


def _cells_world(mask: np.ndarray, pose: np.ndarray, grid: GridSpec) -> np.ndarray:
    cells = np.argwhere(mask)
    if len(cells) == 0:
        return np.zeros((0, 2))
    return transform_points(pose, grid.cell_to_point(cells))


def _poly(d: ImageDraw.ImageDraw, world_to_px, pts_world: np.ndarray, color, width: int) -> None:
    if len(pts_world) < 2:
        return
    px = np.asarray(world_to_px(pts_world), dtype=np.float64)
    d.line([tuple(p) for p in px], fill=color, width=width)


def _squares(d: ImageDraw.ImageDraw, world_to_px, pts_world: np.ndarray, color, half: float) -> None:
    if len(pts_world) == 0:
        return
    for c, r in np.asarray(world_to_px(pts_world), dtype=np.float64):
        d.rectangle([c - half, r - half, c + half, r + half], fill=color)


def draw_record(frame: np.ndarray, world_to_px, rec: Any, grid: GridSpec) -> None:
    """Draw one :class:`policies.forte.StepRecord` into ``frame`` (H, W, 3) uint8, in place."""
    img = Image.fromarray(frame)
    d = ImageDraw.Draw(img, "RGBA")
    pose = np.asarray(rec.pose, dtype=np.float64)
    # pixel half-size of a cell
    p0, p1 = np.asarray(world_to_px(np.array([[0.0, 0.0], [grid.resolution, 0.0]])), dtype=np.float64)
    half = max(0.5, 0.5 * float(np.hypot(*(p1 - p0))))
    if rec.forecast is not None:
        tau = len(rec.forecast)
        for k in range(tau - 1, -1, -1):  # far future first, near future on top
            a = k / max(tau - 1, 1)
            color = (255, int(220 * (1 - a)), 0, 90)
            _squares(d, world_to_px, _cells_world(rec.forecast[k] >= 0.5, pose, grid), color, half)
    _squares(d, world_to_px, _cells_world(np.asarray(rec.o_t) >= 0.5, pose, grid), (60, 60, 60, 200), half)
    # grid outline
    corners = np.array([[grid.x_min, grid.y_min], [grid.x_max, grid.y_min], [grid.x_max, grid.y_max],
                        [grid.x_min, grid.y_max], [grid.x_min, grid.y_min]])
    _poly(d, world_to_px, transform_points(pose, corners), (120, 120, 120, 160), 1)
    g = rec.guidance
    if g is not None and hasattr(g, "candidates"):
        if g.goal_line is not None:
            _poly(d, world_to_px, transform_points(pose, g.goal_line.points), (240, 210, 0, 200), 2)
        for c in g.candidates:
            color = CLASS_COLORS[max(c.topology_class, 0) % len(CLASS_COLORS)]
            _poly(d, world_to_px, transform_points(pose, c.path), (*color, 230 if c.is_representative else 90),
                  2 if c.is_representative else 1)
        if len(g.local_goals):
            for cc, rr in np.asarray(world_to_px(transform_points(pose, g.local_goals))):
                d.ellipse([cc - 2, rr - 2, cc + 2, rr + 2], fill=(255, 140, 0, 255))
    _poly(d, world_to_px, transform_points(pose, rec.path), (0, 180, 0, 255), 3)
    loc = rec.local
    traj = getattr(loc, "best_trajectory", None)
    if traj is None and getattr(loc, "poses", None) is not None:
        traj = loc.poses
    if traj is not None:
        _poly(d, world_to_px, transform_points(pose, np.asarray(traj)[:, :2]), (30, 90, 255, 255), 2)
    frame[...] = np.asarray(img)
