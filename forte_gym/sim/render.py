"""Top-down rendering of a scene into an RGB uint8 array (PIL; headless)."""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
from PIL import Image, ImageDraw

from forte_gym.sim.world import StaticWorld

Overlay = Callable[[np.ndarray, Callable[[np.ndarray], np.ndarray]], None]

COLORS = {
    "background": (248, 248, 245),
    "wall": (40, 40, 40),
    "pillar": (90, 90, 90),
    "pedestrian": (60, 110, 200),
    "pedestrian_edge": (20, 50, 130),
    "robot": (240, 150, 30),
    "robot_edge": (120, 60, 0),
    "goal": (210, 30, 30),
    "start": (240, 200, 0),
    "scan": (220, 40, 120),
    "route": (150, 185, 235),
}


class TopDownRenderer:
    """Draws walls, pillars, pedestrians with heading, the robot, its goal and LiDAR endpoints.

    Args:
        world: the static world (its ``bounds`` set the picture extent).
        px_per_m: scale in pixels per metre.
        margin: border in pixels.
    """

    def __init__(self, world: StaticWorld, px_per_m: float = 40.0, margin: int = 10) -> None:
        self.world = world
        self.scale = float(px_per_m)
        self.margin = margin
        x0, y0, x1, y1 = world.bounds
        self.origin = (x0, y1)
        # even sizes (multiples of 16) keep video encoders happy
        w = int(np.ceil(((x1 - x0) * self.scale + 2 * margin) / 16.0) * 16)
        h = int(np.ceil(((y1 - y0) * self.scale + 2 * margin) / 16.0) * 16)
        self.size = (w, h)
        self._background = self._draw_static()

    def world_to_px(self, pts: np.ndarray) -> np.ndarray:
        """World points (N, 2) in m -> float pixel coordinates (N, 2) as (col, row)."""
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        col = (pts[:, 0] - self.origin[0]) * self.scale + self.margin
        row = (self.origin[1] - pts[:, 1]) * self.scale + self.margin
        return np.stack([col, row], axis=-1)

    def _draw_static(self) -> Image.Image:
        img = Image.new("RGB", self.size, COLORS["background"])
        d = ImageDraw.Draw(img)
        for x0, y0, x1, y1 in self.world.segments:
            p = self.world_to_px(np.array([[x0, y0], [x1, y1]]))
            d.line([tuple(p[0]), tuple(p[1])], fill=COLORS["wall"], width=3)
        for x, y, r in self.world.circles:
            self._disk(d, (x, y), r, COLORS["pillar"], COLORS["wall"])
        return img

    def _disk(self, d: ImageDraw.ImageDraw, c, r: float, fill, outline) -> None:
        (cx, cy), = self.world_to_px(np.array([c]))
        rp = r * self.scale
        d.ellipse([cx - rp, cy - rp, cx + rp, cy + rp], fill=fill, outline=outline, width=2)

    def render(
        self,
        robot_pose: np.ndarray,
        robot_radius: float,
        goal: np.ndarray,
        humans: np.ndarray,
        headings: np.ndarray,
        scan_points: np.ndarray | None = None,
        start: np.ndarray | None = None,
        routes: list[np.ndarray] | None = None,
        overlay: Overlay | None = None,
    ) -> np.ndarray:
        """One frame (H, W, 3) uint8. ``humans`` (N, 5) world states, ``headings`` (N,) rad."""
        img = self._background.copy()
        d = ImageDraw.Draw(img)
        for route in routes or ():
            p = self.world_to_px(route)
            if len(p) > 1:
                d.line([tuple(q) for q in p], fill=COLORS["route"], width=2)
                _arrow_head(d, p[-2], p[-1], COLORS["route"], 9)
        if start is not None:
            self._disk(d, start[:2], 0.2, COLORS["start"], (150, 120, 0))
        (gx, gy), = self.world_to_px(np.asarray(goal)[None, :2])
        s = 0.25 * self.scale
        d.line([gx - s, gy - s, gx + s, gy + s], fill=COLORS["goal"], width=4)
        d.line([gx - s, gy + s, gx + s, gy - s], fill=COLORS["goal"], width=4)
        for (x, y, _vx, _vy, r), th in zip(humans, headings):
            self._disk(d, (x, y), r, COLORS["pedestrian"], COLORS["pedestrian_edge"])
            c = self.world_to_px(np.array([[x, y]]))[0]
            tip = self.world_to_px(np.array([[x + (r + 0.25) * np.cos(th), y + (r + 0.25) * np.sin(th)]]))[0]
            d.line([tuple(c), tuple(tip)], fill=COLORS["pedestrian_edge"], width=3)
            _arrow_head(d, c, tip, COLORS["pedestrian_edge"], 7)
        x, y, th = robot_pose
        self._disk(d, (x, y), robot_radius, COLORS["robot"], COLORS["robot_edge"])
        c = self.world_to_px(np.array([[x, y]]))[0]
        tip = self.world_to_px(np.array([[x + robot_radius * np.cos(th), y + robot_radius * np.sin(th)]]))[0]
        d.line([tuple(c), tuple(tip)], fill=COLORS["robot_edge"], width=3)
        frame = np.asarray(img).copy()
        if scan_points is not None and len(scan_points):
            p = np.round(self.world_to_px(scan_points)).astype(np.int64)
            h, w = frame.shape[:2]
            for dc, dr in ((0, 0), (1, 0), (0, 1), (1, 1)):  # 2x2 px dots
                q = p + (dc, dr)
                ok = (q[:, 0] >= 0) & (q[:, 0] < w) & (q[:, 1] >= 0) & (q[:, 1] < h)
                frame[q[ok, 1], q[ok, 0]] = COLORS["scan"]
        if overlay is not None:
            overlay(frame, self.world_to_px)
        return frame


def _arrow_head(d: ImageDraw.ImageDraw, a: np.ndarray, b: np.ndarray, color, size: float) -> None:
    v = np.asarray(b, dtype=np.float64) - np.asarray(a, dtype=np.float64)
    n = np.linalg.norm(v)
    if n < 1e-6:
        return
    v /= n
    perp = np.array([-v[1], v[0]])
    tip = np.asarray(b, dtype=np.float64)
    p1 = tip - size * v + 0.5 * size * perp
    p2 = tip - size * v - 0.5 * size * perp
    d.polygon([tuple(tip), tuple(p1), tuple(p2)], fill=color)
