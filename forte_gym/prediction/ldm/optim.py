"""Optimizer side of training: the learning-rate schedule and the optimizer state as tensors."""
from __future__ import annotations

import math
from typing import Any

import torch

LR_SCHEDULES = ("cosine", "constant")


def lr_at(step: int, frac: float, base: float, warmup: int, final_ratio: float = 0.1, schedule: str = "cosine") -> float:
    """Linear warm-up over ``warmup`` steps, then cosine decay over the elapsed fraction of the
    budget (``schedule="cosine"``), or the warm-up then ``base`` held (``"constant"``: SCOPE's
    published recipe, no warm-up there)."""
    if schedule not in LR_SCHEDULES:
        raise ValueError(f"schedule must be one of {LR_SCHEDULES}, got {schedule!r}")
    w = min(1.0, (step + 1) / max(1, warmup))
    if schedule == "constant":
        return base * w
    c = final_ratio + (1 - final_ratio) * 0.5 * (1 + math.cos(math.pi * min(1.0, max(0.0, frac))))
    return base * w * c


def flatten_optimizer(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """An optimizer's state as tensors (``opt.<param>.<key>``) plus JSON-able metadata."""
    sd = opt.state_dict()
    tensors, scalars = {}, {}
    for idx, st in sd["state"].items():
        for k, v in st.items():
            if torch.is_tensor(v):
                tensors[f"opt.{idx}.{k}"] = v
            else:
                scalars[f"{idx}.{k}"] = v
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def unflatten_optimizer(opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
    """Inverse of :func:`flatten_optimizer`: load the flattened state into ``opt``."""
    state: dict[int, dict[str, Any]] = {}
    for name, v in tensors.items():
        if name.startswith("opt."):
            _, idx, k = name.split(".", 2)
            state.setdefault(int(idx), {})[k] = v
    for name, v in meta.get("scalars", {}).items():
        idx, k = name.split(".", 1)
        state.setdefault(int(idx), {})[k] = v
    opt.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
