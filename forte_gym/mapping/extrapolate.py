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

    ``early`` and ``last`` may also be stacks (N, H, W) of N forecasts (the samples of one
    forecast): each is continued on its own, as N separate calls would, in one pass over
    their cells; then the result is (N, n_more, H, W).
    """
    last = np.asarray(last, dtype=bool)
    early = np.asarray(early, dtype=bool)
    if last.ndim == 2:
        return extrapolate_layers(early[None], last[None], lag, n_more, max_shift_cells)[0]
    n, h, w = last.shape
    out = np.zeros((n, n_more, h, w), dtype=bool)
    cells = np.argwhere(last)  # (M, 3): stack index, row, col
    if len(cells) == 0:
        return out
    disp = np.zeros((len(cells), 2))
    for j in np.unique(cells[:, 0]):
        if not early[j].any():
            continue
        sel = cells[:, 0] == j
        _, idx = ndimage.distance_transform_edt(~early[j], return_indices=True)
        cj = cells[sel, 1:]
        d = (cj - np.stack([idx[0][cj[:, 0], cj[:, 1]], idx[1][cj[:, 0], cj[:, 1]]], axis=1)).astype(np.float64)
        d[np.hypot(d[:, 0], d[:, 1]) > max_shift_cells] = 0.0
        disp[sel] = d
    m = np.arange(1, n_more + 1)[:, None, None]
    c = np.rint(cells[None, :, 1:] + disp[None] * (m / lag)).astype(np.int64)  # (n_more, M, 2)
    ok = (c[..., 0] >= 0) & (c[..., 0] < h) & (c[..., 1] >= 0) & (c[..., 1] < w)
    layer = np.broadcast_to(m[:, :, 0] - 1, ok.shape)
    stack = np.broadcast_to(cells[None, :, 0], ok.shape)
    out[stack[ok], layer[ok], c[..., 0][ok], c[..., 1][ok]] = True
    return out
