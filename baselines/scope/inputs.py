"""SCOPE's inputs from a :class:`History`: the past scans aligned to each constant-velocity frame
F^_{t+k} (``forte_gym.mapping.pipeline.prepare_scope_inputs``) and, for SCOPE++, the binary
Bayesian static map in each of those frames.

SCOPE++'s static map (TempleRAIL ``LocalMap.update`` / ``to_prob_occ_map``): log-odds from a
0.5 prior, +logit(0.7) on endpoint cells, +logit(0.3) on cells the beams traverse, summed
over the 10 scans without clamping, then the maximum-likelihood map p >= 0.8. Beams without
a return free nothing (the published Bresenham lines run only to endpoints in the grid).
``forte_gym.mapping.static_map`` computes exactly that with :data:`SCOPE_STATIC_MAP` (clamps
far beyond what 10 updates reach).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forte_gym.geometry import se2_relative
from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.mapping.history import History
from forte_gym.mapping.pipeline import prepare_scope_inputs
from forte_gym.mapping.static_map import StaticMapParams, static_map_from_aligned

SCOPE_STATIC_MAP = StaticMapParams(p_occ=0.7, p_free=0.3, p_prior=0.5, p_min=1e-6, p_max=1.0 - 1e-6,
                                   threshold=0.8, no_return_is_free=False)


@dataclass
class ScopeInputs:
    """aligned (tau, T_past, H, W) float32 binary past OGMs, ``aligned[k]`` in F^_{t+k+1};
    frames (tau, 3) world poses of those frames; static (tau, H, W) float32 binary SCOPE++
    static maps in the same frames (None unless asked for)."""

    aligned: np.ndarray
    frames: np.ndarray
    static: np.ndarray | None = None


def scope_static_maps(scans: np.ndarray, poses: np.ndarray, frames: np.ndarray, aligned: np.ndarray,
                      sensor_angles: np.ndarray, max_range: float, grid: GridSpec = DEFAULT_GRID) -> np.ndarray:
    """Binary SCOPE++ static map in each frame: scans (T, n) in m taken at poses (T, 3), frames
    (K, 3), their aligned endpoint grids (K, T, H, W) -> (K, H, W) float32."""
    scans = np.asarray(scans, dtype=np.float64)
    out = [static_map_from_aligned(scans, se2_relative(np.asarray(f, np.float64), np.asarray(poses, np.float64)),
                                   a, SCOPE_STATIC_MAP, grid, sensor_angles, max_range)[1]
           for f, a in zip(frames, aligned)]
    return np.stack(out).astype(np.float32)


def prepare_inputs(history: History, tau: int, with_static: bool, grid: GridSpec = DEFAULT_GRID) -> ScopeInputs:
    """The rollout's inputs for ``history`` (``with_static``: SCOPE++'s static maps too)."""
    aligned, frames = prepare_scope_inputs(history, tau, grid)
    static = None
    if with_static:
        static = scope_static_maps(history.scans, history.poses, frames, aligned, history.sensor.angles,
                                   history.sensor.max_range, grid)
    return ScopeInputs(aligned=aligned.astype(np.float32), frames=np.asarray(frames, np.float64), static=static)
