"""Footprint collision checks of robot-frame points against o_t and the forecast layers.

The robot is a disc of radius ``radius``; a point collides with a grid when an occupied cell
centre lies closer than ``radius + resolution / 2`` (the rule of
:func:`forte_gym.planning.grid_search.inflate_obstacles`). Points outside the grid are
unobserved and count as free, because the grid covers only x >= 0 and a turning rollout may
briefly leave it.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from forte_gym.mapping.grid import GridSpec

__all__ = ["disk_footprint", "inflate_layers", "lookup"]


def disk_footprint(radius: float, resolution: float) -> np.ndarray:
    """Boolean structuring element of the cells within ``radius + resolution/2`` (strict)."""
    r = int(np.ceil((radius + 0.5 * resolution) / resolution))
    di, dj = np.mgrid[-r : r + 1, -r : r + 1]
    return np.hypot(di, dj) * resolution < radius + 0.5 * resolution


def inflate_layers(occupied: np.ndarray, radius: float, resolution: float) -> np.ndarray:
    """Inflate each (..., H, W) boolean layer by the disc footprint."""
    occupied = np.asarray(occupied, dtype=bool)
    fp = disk_footprint(radius, resolution)
    if occupied.ndim == 3:
        fp = fp[None]
    return ndimage.binary_dilation(occupied, structure=fp)


def lookup(layer: np.ndarray, pts: np.ndarray, grid: GridSpec, outside: float | bool = False) -> np.ndarray:
    """Values of ``layer`` (H, W) at robot-frame points (..., 2); ``outside`` beyond the grid."""
    cells = grid.point_to_cell(pts)
    inb = grid.in_bounds(cells)
    ci = np.clip(cells, 0, grid.size - 1)
    val = np.asarray(layer)[ci[..., 0], ci[..., 1]]
    return np.where(inb, val, outside)
