"""Occupancy continued past a forecast horizon by per-cell constant-velocity extrapolation.

A pure grid operation shared by the cv-flow predictor (:mod:`forte_gym.prediction.simple`)
and the DWA local planner's rollouts past the forecast (:mod:`forte_gym.planning.dwa`).
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

__all__ = ["extrapolate_layers"]


def extrapolate_layers(early: np.ndarray, last: np.ndarray, lag: int, n_more: int,
                       max_shift_cells: float) -> np.ndarray:
    """Occupancy past the forecast horizon by per-cell constant-velocity extrapolation.

    Each occupied cell of ``last`` (layer tau) is matched to the nearest occupied cell of
    ``early`` (layer tau - lag); its displacement over ``lag`` layers, when at most
    ``max_shift_cells``, is continued for ``m = 1 .. n_more`` more layers (no match: it
    stays). No objects are detected or tracked: this only continues the forecast's own
    cell-wise motion, so that a rollout longer than the forecast sees where a crossing
    occupancy is heading instead of where it last was. Returns (n_more, H, W) bool.
    """
    last = np.asarray(last, dtype=bool)
    out = np.zeros((n_more,) + last.shape, dtype=bool)
    cells = np.argwhere(last)
    if len(cells) == 0:
        return out
    early = np.asarray(early, dtype=bool)
    if early.any():
        _, idx = ndimage.distance_transform_edt(~early, return_indices=True)
        src = np.stack([idx[0][cells[:, 0], cells[:, 1]], idx[1][cells[:, 0], cells[:, 1]]], axis=1)
        disp = (cells - src).astype(np.float64)
        disp[np.hypot(disp[:, 0], disp[:, 1]) > max_shift_cells] = 0.0
    else:
        disp = np.zeros(cells.shape)
    h, w = last.shape
    for m in range(1, n_more + 1):
        c = np.rint(cells + disp * (m / lag)).astype(np.int64)
        ok = (c[:, 0] >= 0) & (c[:, 0] < h) & (c[:, 1] >= 0) & (c[:, 1] < w)
        out[m - 1, c[ok, 0], c[ok, 1]] = True
    return out
