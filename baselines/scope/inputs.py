"""SCOPE's inputs from a :class:`History`: the past scans aligned to each constant-velocity frame
F^_{t+k} (``forte_gym.mapping.pipeline.prepare_scope_inputs``; the frames move along a straight
line on the current heading, as TempleRAIL's ``origin_pose_prediction``) and, for SCOPE++, the
binary Bayesian static map in each of those frames.

SCOPE++'s static map follows TempleRAIL's ``LocalMap.update`` / ``to_prob_occ_map`` and
``bresenham_torch.bresenhamline`` (SOGMP++ ``scripts/``), scan by scan in the target frame:

1. the endpoint cells: every beam endpoint that falls inside the 64 x 64 grid
   (floor((x - 0) / 0.1), floor((y + 3.2) / 0.1), float32 as published); no-return beams
   (20 m) fall outside and take no part;
2. a Bresenham line from each distinct endpoint cell e toward the robot's cell r (the
   sensor pose of that scan in the target frame): the cells round(e + k (r - e) / max|r - e|),
   k = 1 .. L, where L is the LONGEST line's Chebyshev length in that scan, so every shorter
   line runs on past the robot cell, and the endpoint cell itself (k = 0) is not on its own line;
3. every line cell inside the grid is marked free, overwriting an endpoint mark there
   (free wins); the remaining endpoint cells are occupied;
4. log-odds from a 0.5 prior: +logit(0.7) per occupied mark, +logit(0.3) per free mark,
   summed over the 10 scans without clamping; the map is 1 where p >= 0.8 (net two or
   more occupied marks).

:func:`reference_free_cells` is step 2-3 for one scan, :func:`scope_static_map` the whole map.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forte_gym.geometry import se2_relative
from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.mapping.history import History
from forte_gym.mapping.pipeline import prepare_scope_inputs
from forte_gym.mapping.static_map import StaticMapParams

SCOPE_STATIC_MAP = StaticMapParams(p_occ=0.7, p_free=0.3, p_prior=0.5, p_min=1e-6, p_max=1.0 - 1e-6,
                                   threshold=0.8, no_return_is_free=False)
"""The published inverse sensor model (P_occ, P_free, P_prior, TRESHOLD_P_OCC); the clamps lie
far beyond what 10 updates reach, as the published map does not clamp."""


def endpoint_cells(scan: np.ndarray, rel_pose: np.ndarray, angles: np.ndarray, max_range: float,
                   grid: GridSpec = DEFAULT_GRID) -> np.ndarray:
    """Distinct grid cells (E, 2) int64 (row-major order) of one scan's beam endpoints, the scan
    (n,) taken at ``rel_pose`` (3,) in the target frame; float32 as the published ``discretize``.
    Beams that are not finite or at least ``max_range`` (no return) have no endpoint."""
    d = np.asarray(scan, np.float32)
    x0, y0, th = (np.float32(v) for v in np.asarray(rel_pose, np.float64))
    a = np.asarray(angles, np.float32) + th
    ok = np.isfinite(d) & (d < max_range)
    x = x0 + d[ok] * np.cos(a[ok])
    y = y0 + d[ok] * np.sin(a[ok])
    res = np.float32(grid.resolution)
    i = np.floor((x - np.float32(grid.x_min)) / res).astype(np.int64)
    j = np.floor((y - np.float32(grid.y_min)) / res).astype(np.int64)
    inside = (i >= 0) & (i < grid.size) & (j >= 0) & (j < grid.size)
    flat = np.unique(i[inside] * grid.size + j[inside])
    return np.stack([flat // grid.size, flat % grid.size], -1)


def robot_cell(rel_pose: np.ndarray, grid: GridSpec = DEFAULT_GRID) -> np.ndarray:
    """The cell (2,) int64 of a sensor pose in the target frame (may lie outside the grid)."""
    x0, y0 = (np.float32(v) for v in np.asarray(rel_pose, np.float64)[:2])
    res = np.float32(grid.resolution)
    return np.array([np.floor((x0 - np.float32(grid.x_min)) / res), np.floor((y0 - np.float32(grid.y_min)) / res)],
                    dtype=np.int64)


def reference_free_cells(ends: np.ndarray, robot: np.ndarray, grid: GridSpec = DEFAULT_GRID) -> np.ndarray:
    """(H, W) bool: the grid cells on the published Bresenham lines of one scan (module docstring,
    step 2): from each endpoint cell ``ends`` (E, 2) toward ``robot`` (2,), k = 1 .. the longest
    line's Chebyshev length, rounded half to even in float32 as ``torch.round``."""
    free = np.zeros((grid.size, grid.size), dtype=bool)
    ends = np.asarray(ends, np.int64).reshape(-1, 2)
    if len(ends) == 0:
        return free
    slope = np.asarray(robot, np.int64)[None] - ends  # (E, 2)
    scale = np.abs(slope).max(1)
    n_steps = int(scale.max())
    if n_steps == 0:
        return free
    nslope = slope.astype(np.float32) / np.maximum(scale, 1).astype(np.float32)[:, None]
    steps = np.arange(1, n_steps + 1, dtype=np.float32)
    pts = np.round(ends.astype(np.float32)[:, None] + nslope[:, None] * steps[None, :, None]).astype(np.int64)
    pts = pts.reshape(-1, 2)
    ok = (pts[:, 0] >= 0) & (pts[:, 0] < grid.size) & (pts[:, 1] >= 0) & (pts[:, 1] < grid.size)
    free[pts[ok, 0], pts[ok, 1]] = True
    return free


def scope_static_map(scans: np.ndarray, rel_poses: np.ndarray, angles: np.ndarray, max_range: float,
                     grid: GridSpec = DEFAULT_GRID, params: StaticMapParams = SCOPE_STATIC_MAP) -> np.ndarray:
    """SCOPE++'s binary static map (H, W) float32 from scans (T, n) taken at sensor poses
    ``rel_poses`` (T, 3) expressed in the target frame (module docstring)."""
    l_occ = np.log(params.p_occ / (1 - params.p_occ))
    l_free = np.log(params.p_free / (1 - params.p_free))
    n_occ = np.zeros((grid.size, grid.size), np.int32)
    n_free = np.zeros((grid.size, grid.size), np.int32)
    for scan, pose in zip(np.asarray(scans), np.asarray(rel_poses, np.float64).reshape(-1, 3)):
        ends = endpoint_cells(scan, pose, angles, max_range, grid)
        free = reference_free_cells(ends, robot_cell(pose, grid), grid)
        occ = np.zeros_like(free)
        occ[ends[:, 0], ends[:, 1]] = True
        n_occ += occ & ~free
        n_free += free
    l_prior = np.log(params.p_prior / (1 - params.p_prior))  # one prior per scan map, summed (0 at 0.5)
    logodds = len(np.asarray(scans)) * l_prior + l_occ * n_occ + l_free * n_free
    prob = 1.0 - 1.0 / (1.0 + np.exp(logodds))
    return (prob >= params.threshold).astype(np.float32)


@dataclass
class ScopeInputs:
    """aligned (tau, T_past, H, W) float32 binary past OGMs, ``aligned[k]`` in F^_{t+k+1};
    frames (tau, 3) world poses of those frames; static (tau, H, W) float32 binary SCOPE++
    static maps in the same frames (None unless asked for)."""

    aligned: np.ndarray
    frames: np.ndarray
    static: np.ndarray | None = None


def scope_static_maps(scans: np.ndarray, poses: np.ndarray, frames: np.ndarray, sensor_angles: np.ndarray,
                      max_range: float, grid: GridSpec = DEFAULT_GRID) -> np.ndarray:
    """Binary SCOPE++ static map in each frame: scans (T, n) in m taken at world poses (T, 3),
    frames (K, 3) world poses -> (K, H, W) float32 (:func:`scope_static_map` per frame)."""
    poses = np.asarray(poses, np.float64)
    out = [scope_static_map(scans, se2_relative(np.asarray(f, np.float64), poses), sensor_angles, max_range, grid)
           for f in np.asarray(frames, np.float64).reshape(-1, 3)]
    return np.stack(out).astype(np.float32)


def prepare_inputs(history: History, tau: int, with_static: bool, grid: GridSpec = DEFAULT_GRID) -> ScopeInputs:
    """The rollout's inputs for ``history`` (``with_static``: SCOPE++'s static maps too)."""
    aligned, frames = prepare_scope_inputs(history, tau, grid)
    static = None
    if with_static:
        static = scope_static_maps(history.scans, history.poses, frames, history.sensor.angles,
                                   history.sensor.max_range, grid)
    return ScopeInputs(aligned=aligned.astype(np.float32), frames=np.asarray(frames, np.float64), static=static)
