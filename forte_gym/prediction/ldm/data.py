"""Training-side window helpers: mirror augmentation and tiny synthetic windows.

The training loop only needs ``len(ds)`` and ``get_batch(indices) -> dict`` of tensors with
``past_ogm`` (B, tau, 64, 64), ``static_map`` (B, 64, 64) and ``future_ogm`` (B, tau, 64, 64)
(:class:`forte_gym.data.windows.WindowSource`); ``forte_gym.data.OGMWindowDataset`` provides
both, and :class:`~forte_gym.data.windows.TensorWindows` wraps tensors (tests, the synthetic
smoke data below, or a user's own arrays). Those shared pieces live in ``forte_gym.data``;
this module only uses them, so the data package never imports the predictor.
"""
from __future__ import annotations

import torch

from forte_gym.data.windows import KEYS, TensorWindows, WindowSource, get_batch

__all__ = ["KEYS", "TensorWindows", "WindowSource", "get_batch", "mirror_batch", "synthetic_windows"]


def mirror_batch(batch: dict[str, torch.Tensor], mask: torch.Tensor) -> dict[str, torch.Tensor]:
    """Left-right mirror (y -> -y, i.e. column j -> W-1-j) of the windows where ``mask`` is true.

    A mirrored window is a valid window of the mirrored world, so this is a label-preserving
    augmentation for every key in KEYS.
    """
    out = {}
    for k, v in batch.items():
        m = mask.view(-1, *([1] * (v.ndim - 1)))
        out[k] = torch.where(m, v.flip(-1), v)
    return out


def synthetic_windows(n: int, tau: int = 10, size: int = 64, seed: int = 0, n_blobs: int = 3) -> TensorWindows:
    """Tiny synthetic OGM windows for tests and smoke runs: a static wall plus moving 2x2 blobs.

    Each blob moves at a constant integer-cell velocity; frames 0..tau-1 are the past,
    tau..2 tau-1 the future; the static map is the wall with probability 0.9.
    """
    g = torch.Generator().manual_seed(seed)
    frames = torch.zeros(n, 2 * tau, size, size)
    static = torch.zeros(n, size, size)
    for i in range(n):
        row = int(torch.randint(size // 2, size - 2, (1,), generator=g))
        frames[i, :, row, :] = 1.0
        static[i, row, :] = 0.9
        for _ in range(n_blobs):
            p = torch.randint(4, size - 4, (2,), generator=g).float()
            v = torch.randint(-1, 2, (2,), generator=g).float()
            for k in range(2 * tau):
                r, c = (p + v * k).round().long().clamp(0, size - 2).tolist()
                frames[i, k, r : r + 2, c : c + 2] = 1.0
    return TensorWindows(frames[:, :tau], static, frames[:, tau:])
