"""The N_s forecast samples read as hypotheses: the collision probability of a trajectory.

The planners' forecast (``Forecast.probs``) is one per-cell aggregate of the N_s samples
(by default their per-cell max). Aggregating cell by cell loses which cells belong to the
same future: a rollout that slips between two walkers, each drawn in a different sample, is
blocked by the max although no single sample puts a walker on it, and a rollout that meets a
walker in one sample of eight is blocked as firmly as one that meets it in all eight. Read
as N_s equally likely futures instead, each sample either collides with a trajectory or does
not, and

    P(collision | trajectory) ~= (1 / N_s) * #{ j : trajectory meets sample j }

(the Monte-Carlo estimate of a chance constraint, as in scenario-based / sample-based
chance-constrained MPC; Blackmore et al. 2010, Calafiore and Campi 2006). A planner can then
accept a trajectory whose collision probability is at most alpha and rank the rest by it.

"Meets" is the forecast check the planners already use, per sample: trajectory pose k lies
within ``r_f`` (robot radius + margin + half a cell) of an occupied cell (probability >=
threshold) of the sample's time-matched layer k. It is computed for all samples at once on
bit-packed layers: bit j of cell (k, r, c) says that sample j occupies a cell within r_f of
(r, c) at layer k (the per-sample footprint dilation is an OR of the packed layers shifted
over the disc's offsets), so a trajectory's hit set is the OR of the bits it reads.
"""
from __future__ import annotations

import numpy as np

from forte_gym.mapping.grid import GridSpec

__all__ = ["MAX_HYPOTHESES", "disc_offsets", "pack_layers", "dilate_packed", "inflated_hypotheses",
           "hypothesis_hits"]

MAX_HYPOTHESES = 64  # bits of the widest packed dtype


def _packed_dtype(n: int) -> np.dtype:
    for dt in (np.uint8, np.uint16, np.uint32, np.uint64):
        if n <= 8 * np.dtype(dt).itemsize:
            return np.dtype(dt)
    raise ValueError(f"at most {MAX_HYPOTHESES} hypotheses, got {n}")


def disc_offsets(radius: float, resolution: float) -> np.ndarray:
    """Cell offsets (M, 2) whose centres lie closer than ``radius`` (m) to the centre cell's:
    cell c is within ``radius`` of an occupied cell o exactly when c - o is one of them (the
    ``clearance < r_f`` test of the planners' forecast checks)."""
    k = int(np.ceil(radius / resolution))
    dy, dx = np.mgrid[-k : k + 1, -k : k + 1]
    inside = np.hypot(dy, dx) * resolution < radius
    return np.stack([dy[inside], dx[inside]], axis=1)


def pack_layers(occupied: np.ndarray) -> np.ndarray:
    """(N, L, H, W) bool -> (L, H, W) unsigned ints, bit j set where hypothesis j is occupied."""
    occ = np.asarray(occupied, dtype=bool)
    dt = _packed_dtype(occ.shape[0])
    out = np.zeros(occ.shape[1:], dtype=dt)
    for j in range(occ.shape[0]):
        out |= occ[j].astype(dt) << dt.type(j)
    return out


def dilate_packed(bits: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(L, H, W) packed layers OR-dilated over ``offsets`` (M, 2) cells, per layer: the result's
    bit j at (r, c) is set when bit j is set at some (r, c) - offset. Off the grid is empty."""
    L, H, W = bits.shape
    k = int(np.abs(offsets).max()) if len(offsets) else 0
    out = np.zeros((L, H + 2 * k, W + 2 * k), dtype=bits.dtype)
    for dy, dx in offsets:
        out[:, k + dy : k + dy + H, k + dx : k + dx + W] |= bits
    return out[:, k : k + H, k : k + W]


def inflated_hypotheses(occupied: np.ndarray, radius: float, resolution: float) -> np.ndarray:
    """(N, L, H, W) bool hypotheses -> (L, H, W) packed footprints: bit j of (k, r, c) set when
    hypothesis j occupies, at layer k, a cell closer than ``radius`` (m) to cell (r, c)."""
    return dilate_packed(pack_layers(occupied), disc_offsets(radius, resolution))


def hypothesis_hits(pts: np.ndarray, layer: np.ndarray, packed: np.ndarray, n_hypotheses: int,
                    grid: GridSpec) -> np.ndarray:
    """Which hypotheses each trajectory meets: (S, N) bool.

    pts: (S, n, 2) trajectory positions (m, the grid's frame); pose k is checked against packed
    layer ``layer[k]``; poses off the grid meet nothing. ``packed``: :func:`inflated_hypotheses`.
    """
    n = len(layer)
    cells = grid.point_to_cell(np.asarray(pts)[:, :n])
    inb = grid.in_bounds(cells)
    ci = np.clip(cells, 0, grid.size - 1)
    read = np.where(inb, packed[np.asarray(layer)[None, :], ci[..., 0], ci[..., 1]], 0).astype(packed.dtype)
    union = np.bitwise_or.reduce(read, axis=1)  # (S,); 0 (no hypothesis) for an empty trajectory
    j = np.arange(n_hypotheses, dtype=packed.dtype)
    return ((union[:, None] >> j[None, :]) & packed.dtype.type(1)).astype(bool)
