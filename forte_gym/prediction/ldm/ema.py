"""Exponential moving average of a module's weights (the exported weights are the EMA's)."""
from __future__ import annotations

import copy

import torch
from torch import nn


class EMA:
    """Exponential moving average of a module's floating-point parameters and buffers."""

    def __init__(self, module: nn.Module, decay: float) -> None:
        self.decay = decay
        self.module = copy.deepcopy(module).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def update(self, module: nn.Module, step: int) -> None:
        d = min(self.decay, (1 + step) / (10 + step))  # short warm-up of the decay
        frozen = {n for n, p in module.named_parameters() if not p.requires_grad}
        for (name, e), p in zip(self.module.state_dict().items(), module.state_dict().values()):
            if e.is_floating_point() and name not in frozen:  # frozen weights are copied, never rounded
                e.mul_(d).add_(p.detach(), alpha=1 - d)
            else:
                e.copy_(p)

