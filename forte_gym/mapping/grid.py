"""The occupancy-grid convention shared by every part (OGM-Turtlebot2 / SOGMP, docs/design.md).

64 x 64 cells of 0.1 m covering x in [0, 6.4) ahead of the robot and y in [-3.2, 3.2) in
the robot frame; cell ``[i, j]`` with ``i = floor(x / 0.1)`` (row, forward) and
``j = floor((y + 3.2) / 0.1)`` (column, leftward). The robot sits at row 0, column 32.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GridSpec:
    """Geometry of the robot-centric occupancy grid."""

    size: int = 64  # cells per side
    resolution: float = 0.1  # m per cell
    x_min: float = 0.0  # m, forward extent starts at the robot
    y_min: float = -3.2  # m, rightmost lateral extent

    @property
    def x_max(self) -> float:
        return self.x_min + self.size * self.resolution

    @property
    def y_max(self) -> float:
        return self.y_min + self.size * self.resolution

    @property
    def robot_cell(self) -> tuple[int, int]:
        """(row, col) of the robot's own position (x=0, y=0)."""
        return self.point_to_cell(np.zeros((1, 2)))[0]

    def point_to_cell(self, pts: np.ndarray) -> np.ndarray:
        """Robot-frame points (..., 2) in m -> integer cells (..., 2) as (i, j); may be out of range."""
        pts = np.asarray(pts, dtype=np.float64)
        i = np.floor((pts[..., 0] - self.x_min) / self.resolution).astype(np.int64)
        j = np.floor((pts[..., 1] - self.y_min) / self.resolution).astype(np.int64)
        return np.stack([i, j], axis=-1)

    def cell_to_point(self, cells: np.ndarray) -> np.ndarray:
        """Integer or fractional cells (..., 2) -> robot-frame cell-centre points (..., 2) in m."""
        cells = np.asarray(cells, dtype=np.float64)
        x = self.x_min + (cells[..., 0] + 0.5) * self.resolution
        y = self.y_min + (cells[..., 1] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def in_bounds(self, cells: np.ndarray) -> np.ndarray:
        cells = np.asarray(cells)
        return (cells[..., 0] >= 0) & (cells[..., 0] < self.size) & (cells[..., 1] >= 0) & (
            cells[..., 1] < self.size
        )

    def cell_centers(self) -> np.ndarray:
        """(size, size, 2) robot-frame centres of all cells."""
        ii, jj = np.meshgrid(np.arange(self.size), np.arange(self.size), indexing="ij")
        return self.cell_to_point(np.stack([ii, jj], axis=-1))


DEFAULT_GRID = GridSpec()

LOCAL_GRID = GridSpec(size=64, resolution=0.1, x_min=-3.2, y_min=-3.2)
"""The robot-centred local costmap window of the local planners: x, y in [-3.2, 3.2) m."""

WIDE_GRID = GridSpec(size=96, resolution=0.1, x_min=-3.2, y_min=-4.8)
"""A forecast grid that covers what the 270 deg LiDAR sees beside and behind the robot as well:
x in [-3.2, 6.4), y in [-4.8, 4.8) m (96 x 96 cells of 0.1 m). The forward grid
(:data:`DEFAULT_GRID`) is its sub-block rows 32..95, columns 16..79 (:func:`sub_grid_slices`)."""


def sub_grid_slices(outer: GridSpec, inner: GridSpec) -> tuple[slice, slice]:
    """(rows, cols) slices of ``outer`` that are exactly ``inner``'s cells (same resolution,
    ``inner`` on ``outer``'s cell lattice and inside it); anything else is a ``ValueError``."""
    if not np.isclose(outer.resolution, inner.resolution):
        raise ValueError(f"grids differ in resolution: {outer.resolution} vs {inner.resolution}")
    di = (inner.x_min - outer.x_min) / outer.resolution
    dj = (inner.y_min - outer.y_min) / outer.resolution
    i0, j0 = int(round(di)), int(round(dj))
    if not (np.isclose(di, i0) and np.isclose(dj, j0)):
        raise ValueError("the inner grid is not on the outer grid's cell lattice")
    if i0 < 0 or j0 < 0 or i0 + inner.size > outer.size or j0 + inner.size > outer.size:
        raise ValueError("the inner grid is not inside the outer grid")
    return slice(i0, i0 + inner.size), slice(j0, j0 + inner.size)
