"""Resumable training state as safetensors + JSON (model, EMA, optimizer, RNGs, progress);
nothing is pickled, so a paused run resumes bit for bit."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from .checkpoint import load_tensors, save_tensors, write_json
from .ema import EMA
from .optim import flatten_optimizer, unflatten_optimizer


def save_train_state(
    path: Path, model: nn.Module, ema: EMA, opt: torch.optim.Optimizer, gen: torch.Generator,
    np_rng: np.random.Generator, info: dict[str, Any], cfg: Any,
) -> None:
    """Full resumable state: ``path`` (.safetensors) + ``path.json``. Nothing is pickled.
    ``cfg``: the model config (anything with ``to_dict()``: ``LDMConfig``, ``ScopeConfig``)."""
    tensors = {f"model.{k}": v for k, v in model.state_dict().items()}
    tensors.update({f"ema.{k}": v for k, v in ema.module.state_dict().items()})
    opt_t, opt_meta = flatten_optimizer(opt)
    tensors.update(opt_t)
    tensors["rng.torch"] = gen.get_state()
    save_tensors(tensors, path)
    write_json({"config": cfg.to_dict(), "info": info, "optimizer": opt_meta,
                "np_rng": np_rng.bit_generator.state}, path.with_suffix(".json"))


def load_train_state(
    path: Path, model: nn.Module, ema: EMA, opt: torch.optim.Optimizer, gen: torch.Generator,
    np_rng: np.random.Generator,
) -> dict[str, Any]:
    """Restore what :func:`save_train_state` wrote into the given objects; returns its ``info``."""
    tensors = load_tensors(path, "training state")
    meta = json.loads(path.with_suffix(".json").read_text())
    model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
    ema.module.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("ema.")})
    unflatten_optimizer(opt, tensors, meta["optimizer"])
    gen.set_state(tensors["rng.torch"])
    np_rng.bit_generator.state = meta["np_rng"]
    return meta["info"]

