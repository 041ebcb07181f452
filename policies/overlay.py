"""Drawing a FORTE cycle into the env's rendered frame (plotting kept out of the planners)."""
from __future__ import annotations

from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from forte_gym.geometry import transform_points
from forte_gym.mapping.grid import GridSpec

__all__ = ["draw_record", "legend_strip"]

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


def _font(size: int) -> ImageFont.ImageFont:
    try:
        return ImageFont.load_default(size=size)  # Pillow >= 10.1: a scalable font
    except TypeError:  # pragma: no cover - older Pillow
        return ImageFont.load_default()


def legend_strip(width: int, tau: int = 10, dt: float = 0.1, font_size: int = 15) -> np.ndarray:
    """A (H, ``width``, 3) uint8 legend of the scene's and :func:`draw_record`'s colours, to
    stack under a rendered frame: the scene (walls, pedestrians, robot, its start, goal, LiDAR
    endpoints) and one FORTE cycle (current OGM, the forecast grid's outline, the forecast from
    t+dt to t+tau*dt, goal line and local goals, candidate paths by topology class, the chosen
    guidance path, the local plan)."""
    from forte_gym.sim.render import COLORS

    font = _font(font_size)
    sw = font_size + 4  # swatch size, px
    scene = [("wall / pillar", "line", COLORS["wall"]), ("pedestrian", "disk", COLORS["pedestrian"]),
             ("robot", "disk", COLORS["robot"]), ("robot start", "disk", COLORS["start"]),
             ("goal", "cross", COLORS["goal"]),
             ("LiDAR endpoints", "dots", COLORS["scan"])]
    cycle = [("current OGM", "square", (60, 60, 60)), ("forecast grid", "line", (120, 120, 120)),
             (f"forecast t+{dt:g} s .. t+{tau * dt:g} s", "ramp", None),
             ("goal line", "line", (240, 210, 0)), ("local goals", "dot", (255, 140, 0)),
             ("candidate paths (colour: topology class)", "classes", None),
             ("chosen guidance path", "thick", (0, 180, 0)), ("local plan", "line", (30, 90, 255))]
    probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    rows: list[list[tuple[str, str, Any]]] = []
    for group in (scene, cycle):  # greedy line breaks at the strip's width
        line: list[tuple[str, str, Any]] = []
        x = 8
        for item in group:
            w = sw + 6 + int(probe.textlength(item[0], font=font)) + 18
            if line and x + w > width:
                rows.append(line)
                line, x = [], 8
            line.append(item)
            x += w
        rows.append(line)
    row_h = sw + 8
    img = Image.new("RGB", (width, row_h * len(rows) + 6), (255, 255, 255))
    d = ImageDraw.Draw(img)
    for r, line in enumerate(rows):
        x, y = 8, 4 + r * row_h
        for label, kind, color in line:
            _swatch(d, kind, color, x, y, sw)
            d.text((x + sw + 6, y + sw / 2), label, fill=(30, 30, 30), font=font, anchor="lm")
            x += sw + 6 + int(d.textlength(label, font=font)) + 18
    return np.asarray(img)


def _swatch(d: ImageDraw.ImageDraw, kind: str, color, x: float, y: float, s: float) -> None:
    cx, cy = x + s / 2, y + s / 2
    if kind == "disk":
        d.ellipse([x + 1, y + 1, x + s - 1, y + s - 1], fill=color, outline=(30, 30, 30))
    elif kind == "square":
        d.rectangle([x + 3, y + 3, x + s - 3, y + s - 3], fill=color)
    elif kind == "dot":
        d.ellipse([cx - 3, cy - 3, cx + 3, cy + 3], fill=color)
    elif kind == "dots":
        for dx in (-5, 0, 5):
            d.rectangle([cx + dx - 1, cy - 1, cx + dx + 1, cy + 1], fill=color)
    elif kind == "cross":
        d.line([x + 3, y + 3, x + s - 3, y + s - 3], fill=color, width=3)
        d.line([x + 3, y + s - 3, x + s - 3, y + 3], fill=color, width=3)
    elif kind == "ramp":  # near (yellow) to far (red) future, as draw_record colours the layers
        for i in range(int(s)):
            a = i / max(s - 1, 1)
            d.line([x + i, y + 3, x + i, y + s - 3], fill=(255, int(220 * (1 - a)), 0))
    elif kind == "classes":
        for i, c in enumerate(CLASS_COLORS[:3]):
            d.line([x, y + 4 + i * (s - 8) / 2, x + s, y + 4 + i * (s - 8) / 2], fill=c, width=2)
    else:  # "line" / "thick"
        d.line([x, cy, x + s, cy], fill=color, width=4 if kind == "thick" else 2)
