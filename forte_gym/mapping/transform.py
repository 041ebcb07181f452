"""Grid transform between frames (paper Sec. IV-C).

Occupancy probabilities -> logits, bilinear resampling under the relative SE(2) transform
between the frame a grid is expressed in (``src``) and the frame wanted (``dst``), then back
to probabilities; destination cells whose centre falls outside the source grid's area (no
valid overlap) are set to probability 0. Batched over K grids, each with its own source
frame (SCOPE: step k in F^_{t+k}; FORTE: all steps in F^_{t+1}).

Threads: the resampling runs on ``forte_gym.threads.TRANSFORM_THREADS`` (1) torch thread
whatever ``torch.get_num_threads()`` says: it takes about 1 ms on one thread, and a second
one only adds an OpenMP fork/join that costs up to 0.2 s when the other core is busy.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from forte_gym.geometry import se2_relative
from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.threads import TRANSFORM_THREADS, torch_threads

EPS = 1e-6  # probability clip before the logit (logits in about +-13.8)
_LOGIT_LO = float(np.log(EPS / (1 - EPS)) * 0.999)  # a logit this low was a certain 0


def _snap(x: np.ndarray, step: float, tol: float) -> np.ndarray:
    """Round entries within ``tol`` of a multiple of ``step`` onto it (keeps exact shifts exact)."""
    r = np.round(x / step) * step
    return np.where(np.abs(x - r) < tol, r, x)


def _affine_coefficients(src_frames: np.ndarray, dst_frame: np.ndarray, grid: GridSpec):
    """Coefficients (K,) of the affine map dst cell -> fractional src cell coordinates.

    With a = i + 1/2, b = j + 1/2 for destination cell (i, j): u = U0 + c a - s b (row) and
    v = V0 + s a + c b (column), where (c, s) is the rotation of dst in src. Computed in
    float64 and snapped, so that the identity and whole-cell shifts stay exact.
    """
    rel = se2_relative(src_frames, np.asarray(dst_frame, dtype=np.float64)[None])  # dst in src, (K, 3)
    res = grid.resolution
    c = _snap(np.cos(rel[:, 2]), 1.0, 1e-9)
    s = _snap(np.sin(rel[:, 2]), 1.0, 1e-9)
    u0 = (rel[:, 0] - grid.x_min + c * grid.x_min - s * grid.y_min) / res - 0.5
    v0 = (rel[:, 1] - grid.y_min + s * grid.x_min + c * grid.y_min) / res - 0.5
    return c, s, _snap(u0, 0.5, 1e-6), _snap(v0, 0.5, 1e-6)


def transform_grids(
    probs: np.ndarray,
    src_frames: np.ndarray,
    dst_frame: np.ndarray,
    grid: GridSpec = DEFAULT_GRID,
) -> np.ndarray:
    """Resample probability grids (K, H, W) from their frames into ``dst_frame``.

    src_frames: (K, 3) world poses, or (3,) shared by all K grids; dst_frame: (3,) world pose.
    Returns (K, H, W) float32 probabilities; outside the valid overlap 0. Bilinear weights
    act on logits (``torch.nn.functional.grid_sample``, border-clamped within the source
    grid's area). Probabilities are clipped to [EPS, 1 - EPS] before the logit and snapped
    back to exactly 0 / 1 after. A single (H, W) grid gives an (H, W) result; a stack
    (N, K, H, W) of N sequences that share the K frames (a predictor's samples) gives
    (N, K, H, W), each sequence resampled as a (K, H, W) one is (the N ride as channels of one
    resampling, so the sample coordinates are computed once per frame).
    """
    with torch_threads(TRANSFORM_THREADS):
        return _transform_grids(probs, src_frames, dst_frame, grid)


def _transform_grids(probs: np.ndarray, src_frames: np.ndarray, dst_frame: np.ndarray, grid: GridSpec) -> np.ndarray:
    """:func:`transform_grids` on the current torch threads."""
    probs = np.asarray(probs, dtype=np.float32)
    squeeze = probs.ndim == 2
    if squeeze:
        probs = probs[None]
    stacked = probs.ndim == 4  # (N, K, H, W): the N as channels of each of the K resamplings
    if stacked:
        probs = probs.transpose(1, 0, 2, 3)
    k, h, w = probs.shape[0], probs.shape[-2], probs.shape[-1]
    if h != grid.size or w != grid.size:
        raise ValueError(f"grids are {h}x{w}, the GridSpec says {grid.size}x{grid.size}")
    src = np.asarray(src_frames, dtype=np.float64)
    shared = src.ndim == 1
    src = src.reshape(-1, 3)
    if not shared and len(src) != k:
        raise ValueError(f"{len(src)} source frames for {k} grids")
    c, s, u0, v0 = (torch.from_numpy(x.astype(np.float32))[:, None, None] for x in _affine_coefficients(src, dst_frame, grid))
    a = (torch.arange(h, dtype=torch.float32) + 0.5)[None, :, None]
    b = (torch.arange(w, dtype=torch.float32) + 0.5)[None, None, :]
    u = u0 + c * a - s * b  # (1 or K, H, W) fractional source rows
    v = v0 + s * a + c * b  # fractional source columns
    inside = (u >= -0.5) & (u < h - 0.5) & (v >= -0.5) & (v < w - 0.5)
    # grid_sample, align_corners=False: normalized -1 / +1 are the outer edges of the grid
    g = torch.stack([(v + 0.5) * (2.0 / w) - 1.0, (u + 0.5) * (2.0 / h) - 1.0], dim=-1)
    if shared:
        g = g.expand(k, h, w, 2)
    logit = torch.logit(torch.from_numpy(np.ascontiguousarray(probs)), eps=EPS)
    logit = logit if stacked else logit[:, None]
    lg = F.grid_sample(logit, g, mode="bilinear", padding_mode="border", align_corners=False)
    out = torch.sigmoid(lg)
    # undo the EPS clip so that certain cells (0 or 1) stay exactly certain
    out = torch.where(lg <= _LOGIT_LO, 0.0, torch.where(lg >= -_LOGIT_LO, 1.0, out))
    out = torch.where(inside[:, None], out, 0.0).numpy()  # (K, N or 1, H, W)
    if stacked:
        return np.ascontiguousarray(out.transpose(1, 0, 2, 3))
    out = out[:, 0]
    return out[0] if squeeze else out
