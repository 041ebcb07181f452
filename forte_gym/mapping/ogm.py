"""Scan -> binary occupancy grid (the OGM-Turtlebot2 / SOGMP convention, docs/design.md).

A scan is a vector of ``n_beams`` ranges in m at beam angles ``SensorSpec.angles`` in the
robot frame (x forward, y left); without ``angles`` the default LiDAR's ``linspace(-135 deg,
+135 deg, n_beams)`` is assumed. A beam whose range is not finite, not
positive or at least ``max_range`` (the no-return value, 20 m) has no endpoint. The binary
OGM marks with 1 every cell of the 64 x 64 grid (``forte_gym.mapping.grid``) that holds at
least one endpoint. Everything is batched over leading (time) dimensions and vectorized.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.spec import DEFAULT_SENSOR, SensorSpec

MAX_RANGE = DEFAULT_SENSOR.max_range  # m, the default LiDAR's no-return value (docs/design.md)


@lru_cache(maxsize=8)
def _default_angles(n_beams: int) -> np.ndarray:
    return SensorSpec(n_beams=n_beams, fov_deg=DEFAULT_SENSOR.fov_deg).angles


def default_angles(n_beams: int = 1080) -> np.ndarray:
    """Beam angles in rad (robot frame) of the default LiDAR's field of view (270 deg) with
    ``n_beams`` beams. Callers that know their sensor pass ``SensorSpec.angles`` instead."""
    return _default_angles(int(n_beams))


@lru_cache(maxsize=8)
def _cos_sin(n_beams: int) -> tuple[np.ndarray, np.ndarray]:
    a = _default_angles(n_beams)
    return np.cos(a), np.sin(a)


def valid_beams(scans: np.ndarray, max_range: float = MAX_RANGE) -> np.ndarray:
    """Boolean mask (..., n) of beams that have an endpoint (finite, > 0, < max_range)."""
    scans = np.asarray(scans)
    with np.errstate(invalid="ignore"):
        return np.isfinite(scans) & (scans > 0.0) & (scans < max_range)


def scan_to_points(
    scans: np.ndarray, angles: np.ndarray | None = None, max_range: float = MAX_RANGE
) -> np.ndarray:
    """Beam endpoints in the robot frame.

    scans: (..., n) ranges in m (typically (T, n)). Returns (..., n, 2) float64 points in m;
    beams without an endpoint (no return, NaN/inf, non-positive) are NaN, so they drop out
    of every later step (rasterization, alignment) without changing array shapes.
    """
    scans = np.asarray(scans, dtype=np.float64)
    n = scans.shape[-1]
    if angles is None:
        c, s = _cos_sin(n)
    else:
        angles = np.asarray(angles, dtype=np.float64)
        if angles.shape[-1] != n:
            raise ValueError(f"{angles.shape[-1]} angles for {n} beams")
        c, s = np.cos(angles), np.sin(angles)
    r = np.where(valid_beams(scans, max_range), scans, np.nan)
    return np.stack([r * c, r * s], axis=-1)


def points_to_ogm(points: np.ndarray, grid: GridSpec = DEFAULT_GRID) -> np.ndarray:
    """Rasterize points (..., N, 2) in m (NaN = no point) into binary grids (..., H, W) float32."""
    points = np.asarray(points)
    lead = points.shape[:-2]
    m = int(np.prod(lead)) if lead else 1
    pts = points.reshape(m, -1, 2)
    inv = 1.0 / grid.resolution
    with np.errstate(invalid="ignore"):
        fi = (pts[..., 0] - grid.x_min) * inv
        fj = (pts[..., 1] - grid.y_min) * inv
        ok = (fi >= 0) & (fi < grid.size) & (fj >= 0) & (fj < grid.size)  # NaN -> False
    b = np.broadcast_to(np.arange(m)[:, None], ok.shape)[ok]
    flat = (b * grid.size + fi[ok].astype(np.int64)) * grid.size + fj[ok].astype(np.int64)
    out = np.zeros(m * grid.size * grid.size, dtype=np.float32)
    out[flat] = 1.0
    return out.reshape(*lead, grid.size, grid.size)


def scans_to_ogm(
    scans: np.ndarray,
    grid: GridSpec = DEFAULT_GRID,
    angles: np.ndarray | None = None,
    max_range: float = MAX_RANGE,
) -> np.ndarray:
    """Binary OGMs of scans in their own robot frames: (T, n) ranges -> (T, H, W) float32 in {0, 1}.

    A single scan (n,) gives (H, W).
    """
    return points_to_ogm(scan_to_points(scans, angles, max_range), grid)
