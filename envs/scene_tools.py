"""Small helpers shared by the scenario definitions (sampling starts, building walls)."""
from __future__ import annotations

import numpy as np

from forte_gym.sim.world import rectangle_segments

__all__ = ["rectangle_segments", "sample_free_point", "corridor_walls"]


def sample_free_point(
    rng: np.random.Generator,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    radius: float,
    taken: list[tuple[float, float, float]],
    clearance: float = 0.15,
    tries: int = 50,
) -> tuple[float, float]:
    """A uniform point in the box whose disk (``radius``) keeps ``clearance`` m from ``taken``
    disks (x, y, r); rejection sampling from ``rng`` (the last draw if every try fails)."""
    x = y = 0.0
    for _ in range(tries):
        x, y = float(rng.uniform(*x_range)), float(rng.uniform(*y_range))
        if all((x - tx) ** 2 + (y - ty) ** 2 >= (radius + tr + clearance) ** 2 for tx, ty, tr in taken):
            break
    taken.append((x, y, radius))
    return x, y


def corridor_walls(x0: float, x1: float, width: float) -> list[tuple[float, float, float, float]]:
    """A closed straight corridor along x from x0 to x1 (m), centred on y = 0."""
    return rectangle_segments(x0, -width / 2.0, x1, width / 2.0)
