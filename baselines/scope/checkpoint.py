"""SCOPE-family weights: safetensors plus a JSON config beside them (never unpickled), through
the LDM's helpers (``forte_gym.prediction.ldm.checkpoint``: atomic writes, finiteness checks).

``save_network(net, path, meta)`` writes ``path`` (.safetensors, float32) and
``path.with_suffix('.json')`` = ``{"config": ScopeConfig, "meta": {...}}``; ``load_network``
rebuilds the network from the JSON and loads the tensors strictly. Anything missing, corrupt,
non-finite or mismatched raises :class:`ScopeWeightsError` naming the file.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from forte_gym.prediction.ldm.checkpoint import (
    LDMWeightsError,
    config_path_for,
    load_tensors,
    read_json_config,
    save_tensors,
    state_dict_mismatch,
    write_json,
)

from .model import ScopeConfig, ScopeNet, SOScopeNet, build_network, scope_config_from_dict

ASSETS_DIR = Path(__file__).resolve().parents[1] / "assets"
DEFAULT_WEIGHTS = {
    "scope": ASSETS_DIR / "scope.safetensors",
    "scope++": ASSETS_DIR / "scope_plus_plus.safetensors",
    "so-scope": ASSETS_DIR / "so_scope.safetensors",
}


class ScopeWeightsError(RuntimeError):
    """A weights/config file of a SCOPE-family predictor is missing, corrupt or does not fit."""


def train_hint(method: str) -> str:
    """How to make weights for ``method``."""
    teacher = " --teacher runs/scope/scope.safetensors" if method == "so-scope" else ""
    return (f"train weights with `forte-gym train-scope --method {method} --data data/ogm --out runs/{method}{teacher}` "
            f"and pass the resulting .safetensors as `weights=` (or copy it and its .json to {ASSETS_DIR})")


def save_network(net: ScopeNet | SOScopeNet, path: str | Path, meta: dict[str, Any] | None = None) -> Path:
    """Write ``path`` (.safetensors, float32) and its JSON config; returns ``path``."""
    path = Path(path)
    state = {k: v.float() if v.is_floating_point() else v for k, v in net.state_dict().items()}
    save_tensors(state, path, metadata={"format": "pt", "model": f"baselines.scope.{net.cfg.method}"})
    write_json({"config": net.cfg.to_dict(), "meta": meta or {}}, config_path_for(path))
    return path


def read_config(path: str | Path, method: str = "scope") -> tuple[ScopeConfig, dict[str, Any]]:
    return read_json_config(path, scope_config_from_dict, ScopeWeightsError, "SCOPE", train_hint(method))


def load_network(path: str | Path, method: str = "scope") -> tuple[ScopeNet | SOScopeNet, dict[str, Any]]:
    """Rebuild the network from ``path``'s JSON and load its tensors strictly (eval mode).
    ``method`` is the expected method (the config must say the same)."""
    path = Path(path)
    hint = train_hint(method)
    try:
        tensors = load_tensors(path, f"{method} weights", hint)
    except LDMWeightsError as exc:
        raise ScopeWeightsError(str(exc)) from exc
    cfg, meta = read_config(path, method)
    if cfg.method != method:
        raise ScopeWeightsError(f"{path} holds {cfg.method!r} weights (its {config_path_for(path)}), not {method!r}")
    net = build_network(cfg)
    expected = net.state_dict()
    mismatch = state_dict_mismatch(expected, tensors)
    if mismatch:
        raise ScopeWeightsError(f"{method} weights {path} do not match {config_path_for(path)}: {mismatch}; {hint}")
    net.load_state_dict({k: v.to(expected[k].dtype) for k, v in tensors.items()}, strict=True)
    return net.eval(), meta


def to_device(net: torch.nn.Module, device: str, dtype: str) -> torch.nn.Module:
    """``net`` on ``device`` in ``dtype`` ("float32" or "bfloat16"), eval mode."""
    if dtype not in ("float32", "bfloat16"):
        raise ValueError(f"dtype must be 'float32' or 'bfloat16', got {dtype!r}")
    return net.to(device=device, dtype=getattr(torch, dtype)).eval()
