"""The window-batch format shared by the dataset and the training loop.

A window source has ``len(ds)`` and ``get_batch(indices) -> dict`` of float tensors with at
least ``past_ogm`` (B, tau, H, W), ``static_map`` (B, H, W) and ``future_ogm`` (B, tau, H, W)
(binary OGMs, static-map probabilities). :class:`forte_gym.data.dataset.OGMWindowDataset`
is one; :class:`TensorWindows` wraps in-memory tensors.
"""
from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import torch

KEYS = ("past_ogm", "static_map", "future_ogm")


class WindowSource(Protocol):
    """What the training loop reads: a length and batches of windows by index."""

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


class ConcatWindows:
    """Several window sources as one (e.g. datasets collected in different crowd settings):
    index i runs over ``sources[0]``, then ``sources[1]``, ...; a batch keeps the order of its
    indices. Every source must serve the same grid and horizon."""

    def __init__(self, sources: list[Any]) -> None:
        if not sources:
            raise ValueError("ConcatWindows needs at least one source")
        grids = {getattr(s, "grid", None) for s in sources}
        if len(grids) > 1:
            raise ValueError(f"the sources serve different grids: {sorted(map(str, grids))}")
        self.sources = list(sources)
        self.grid = grids.pop()
        self.offsets = np.cumsum([0] + [len(s) for s in self.sources])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def get_batch(self, indices: Any) -> dict[str, torch.Tensor]:
        idx = np.asarray(indices, dtype=np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= len(self)):
            raise IndexError(f"window index out of range [0, {len(self)})")
        which = np.searchsorted(self.offsets, idx, side="right") - 1
        parts, where = [], []
        for k in np.unique(which):
            sel = np.flatnonzero(which == k)
            parts.append(get_batch(self.sources[k], idx[sel] - self.offsets[k]))
            where.append(sel)
        order = np.argsort(np.concatenate(where)) if where else np.zeros(0, np.int64)
        return {key: torch.cat([p[key] for p in parts])[torch.as_tensor(order)] if parts else torch.zeros(0)
                for key in KEYS}
