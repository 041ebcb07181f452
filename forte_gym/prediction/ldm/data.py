"""Batches of (past_ogm, static_map, future_ogm) for training, from any window dataset.

The training loop only needs ``len(ds)`` and ``get_batch(indices) -> dict`` of tensors with
``past_ogm`` (B, tau, 64, 64), ``static_map`` (B, 64, 64) and ``future_ogm`` (B, tau, 64, 64);
``forte_gym.data.OGMWindowDataset`` provides both, and :class:`TensorWindows` wraps tensors
(tests, the synthetic smoke data below, or a user's own arrays).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

KEYS = ("past_ogm", "static_map", "future_ogm")


class WindowSource(Protocol):
    def __len__(self) -> int: ...

    def get_batch(self, indices: Any) -> dict[str, torch.Tensor]: ...


class TensorWindows:
    """In-memory windows: past (N, tau, H, W), static (N, H, W), future (N, tau, H, W)."""

    def __init__(self, past_ogm: torch.Tensor, static_map: torch.Tensor, future_ogm: torch.Tensor) -> None:
        if not (len(past_ogm) == len(static_map) == len(future_ogm)):
            raise ValueError("past_ogm, static_map and future_ogm differ in length")
        self.past_ogm, self.static_map, self.future_ogm = past_ogm.float(), static_map.float(), future_ogm.float()

    def __len__(self) -> int:
        return len(self.past_ogm)

    def get_batch(self, indices: Any) -> dict[str, torch.Tensor]:
        idx = torch.as_tensor(np.asarray(indices, dtype=np.int64))
        return {"past_ogm": self.past_ogm[idx], "static_map": self.static_map[idx], "future_ogm": self.future_ogm[idx]}


def get_batch(ds: Any, indices: np.ndarray) -> dict[str, torch.Tensor]:
    """``ds.get_batch`` when present, else collate ``ds[i]`` items (keys in KEYS only)."""
    if hasattr(ds, "get_batch"):
        b = ds.get_batch(indices)
    else:
        items = [ds[int(i)] for i in indices]
        b = {k: torch.stack([torch.as_tensor(it[k]) for it in items]) for k in KEYS}
    return {k: b[k].float() for k in KEYS}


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


def open_dataset(root: str | Path, split: str, stride: int = 1) -> Any:
    """The collected/real dataset split as an ``OGMWindowDataset`` (mode "forte")."""
    from forte_gym.data.dataset import OGMWindowDataset

    return OGMWindowDataset(root, split, mode="forte", stride=stride, progress=True)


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


def lr_at(step: int, frac: float, base: float, warmup: int, final_ratio: float = 0.1) -> float:
    """Linear warm-up over ``warmup`` steps, then cosine decay over the elapsed fraction of the budget."""
    w = min(1.0, (step + 1) / max(1, warmup))
    c = final_ratio + (1 - final_ratio) * 0.5 * (1 + math.cos(math.pi * min(1.0, max(0.0, frac))))
    return base * w * c
