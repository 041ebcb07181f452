"""Temporal shift module (Lin et al., TSM 2019; used for latent video diffusion by An et al.,
Latent-Shift 2023): exchange a fraction of the feature channels between adjacent future steps.

For features laid out as (B * T, C, H, W) with the T future steps of one sample contiguous:
the first ``fold`` channels of step k receive step k-1's (shifted forward in time, step 0
gets zeros), the next ``fold`` channels receive step k+1's (shifted backward, the last step
gets zeros), the remaining channels stay in place. It has no parameters and costs one copy.
"""
from __future__ import annotations

import torch
from torch import nn


def shift_fold(channels: int, fraction: float) -> int:
    """Number of channels shifted in each direction (at least 1 when fraction > 0)."""
    if fraction <= 0:
        return 0
    fold = max(1, int(channels * fraction))
    if 2 * fold > channels:
        raise ValueError(f"shift fraction {fraction} too large for {channels} channels")
    return fold


def temporal_shift(x: torch.Tensor, n_steps: int, fold: int) -> torch.Tensor:
    """Shift channels [0, fold) forward and [fold, 2*fold) backward along time.

    x: (B * n_steps, C, H, W). Returns a new tensor of the same shape; ends are zero-filled.
    """
    if fold == 0:
        return x
    bt, c, h, w = x.shape
    if bt % n_steps:
        raise ValueError(f"leading dim {bt} is not a multiple of n_steps={n_steps}")
    x5 = x.view(bt // n_steps, n_steps, c, h, w)
    out = torch.empty_like(x5)
    # forward in time: step k gets step k-1 (step 0 gets zeros)
    out[:, 1:, :fold] = x5[:, :-1, :fold]
    out[:, :1, :fold] = 0
    # backward in time: step k gets step k+1 (last step gets zeros)
    out[:, :-1, fold : 2 * fold] = x5[:, 1:, fold : 2 * fold]
    out[:, -1:, fold : 2 * fold] = 0
    out[:, :, 2 * fold :] = x5[:, :, 2 * fold :]
    return out.view(bt, c, h, w)


class TemporalShift(nn.Module):
    """Module wrapper of :func:`temporal_shift` for a fixed number of steps and fraction."""

    def __init__(self, channels: int, n_steps: int, fraction: float = 0.125) -> None:
        super().__init__()
        self.n_steps = n_steps
        self.fold = shift_fold(channels, fraction)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return temporal_shift(x, self.n_steps, self.fold)

    def extra_repr(self) -> str:
        return f"n_steps={self.n_steps}, fold={self.fold}"
