"""From a :class:`History` to predictor inputs (paper Sec. IV-A/B).

FORTE: one prediction frame F^_{t+1}; the tau past scans aligned to it (the aligned OGMs
o-bar) and the Bayesian static map m_t in the same frame. SCOPE-style: the past scans
aligned separately to every estimated future frame F^_{t+k}.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forte_gym.geometry import se2_relative, transform_points
from forte_gym.mapping.alignment import (
    align_scans_multi,
    forte_prediction_frame,
    scope_prediction_frames,
)
from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.mapping.history import History
from forte_gym.mapping.ogm import points_to_ogm, scan_to_points
from forte_gym.mapping.static_map import (
    DEFAULT_STATIC_MAP,
    StaticMapParams,
    static_map_from_aligned,
)


@dataclass
class ForteInputs:
    """FORTE predictor inputs, all in the prediction frame F^_{t+1}.

    past_ogm: (tau, H, W) float32 binary, past scans aligned to ``frame`` (oldest first)
    static_prob: (H, W) float32 Bayesian static-map probabilities m_t
    static_binary: (H, W) float32 {0, 1}, static_prob > params.threshold
    frame: (3,) world/odometry pose of F^_{t+1}
    """

    past_ogm: np.ndarray
    static_prob: np.ndarray
    static_binary: np.ndarray
    frame: np.ndarray


def prepare_forte_inputs(
    history: History,
    grid: GridSpec = DEFAULT_GRID,
    params: StaticMapParams = DEFAULT_STATIC_MAP,
) -> ForteInputs:
    """Aligned past OGMs and static map for ``history`` (scan endpoints computed once), with the
    beam angles and no-return range of ``history.sensor``."""
    scans = np.asarray(history.scans, dtype=np.float64)
    angles, max_range = history.sensor.angles, history.sensor.max_range
    frame = forte_prediction_frame(history.poses, history.velocities, history.dt)
    rel = se2_relative(frame, np.asarray(history.poses, dtype=np.float64))
    pts = transform_points(rel, scan_to_points(scans, angles, max_range))
    past = points_to_ogm(pts, grid)
    prob, binary = static_map_from_aligned(scans, rel, past, params, grid, angles, max_range)
    return ForteInputs(past_ogm=past, static_prob=prob, static_binary=binary, frame=frame)


def prepare_scope_inputs(
    history: History,
    tau_future: int = 10,
    grid: GridSpec = DEFAULT_GRID,
) -> tuple[np.ndarray, np.ndarray]:
    """SCOPE-style inputs: (aligned (tau_future, tau_past, H, W) float32, frames (tau_future, 3)).

    ``aligned[k]`` holds the past scans expressed in F^_{t+k+1}; ``frames[k]`` is its world pose.
    """
    frames = scope_prediction_frames(history.poses, history.velocities, tau_future, history.dt)
    aligned = align_scans_multi(history.scans, history.poses, frames, grid, history.sensor.angles,
                                history.sensor.max_range)
    return aligned, frames
