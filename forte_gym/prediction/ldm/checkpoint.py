"""Weights as safetensors plus a JSON config beside them; never unpickled.

``save_model(model, path)`` writes ``path`` (``.safetensors``) and ``path.with_suffix('.json')``
holding ``{"config": LDMConfig, "meta": {...}}``. ``load_model(path)`` rebuilds the model from
the JSON and loads the tensors strictly; anything missing, truncated, corrupt, non-finite
(a NaN or inf in any floating-point tensor) or mismatched raises :class:`LDMWeightsError`
naming the file (and the tensor) and how to train new weights.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from .config import LDMConfig, ldm_config_from_dict
from .model import LatentDiffusionOGM

ASSETS_DIR = Path(__file__).resolve().parents[2] / "assets"
DEFAULT_WEIGHTS = ASSETS_DIR / "ldm_ogm.safetensors"

TRAIN_HINT = (
    "train weights with `forte-gym collect --out data/ogm` then "
    "`forte-gym train-ldm --data data/ogm --out runs/ldm`, and pass the resulting "
    "runs/ldm/ldm_ogm.safetensors as `weights=` (or copy it and its .json to "
    f"{ASSETS_DIR})"
)


class LDMWeightsError(RuntimeError):
    """A weights/config file of the LDM predictor is missing, corrupt or does not fit the model."""


def config_path_for(weights: str | Path) -> Path:
    return Path(weights).with_suffix(".json")


def save_tensors(tensors: dict[str, torch.Tensor], path: str | Path, metadata: dict[str, str] | None = None) -> None:
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(tmp), metadata=metadata)
    tmp.replace(path)  # atomic: a crash never leaves a half-written checkpoint


def load_tensors(path: str | Path, what: str = "LDM weights", hint: str = TRAIN_HINT) -> dict[str, torch.Tensor]:
    """Read a safetensors file, turning every failure into an LDMWeightsError naming the file,
    with ``hint`` (how to make new weights)."""
    from safetensors.torch import load_file

    path = Path(path)
    if not path.is_file():
        raise LDMWeightsError(f"{what} file not found: {path}; {hint}")
    try:
        tensors = load_file(str(path))
    except Exception as exc:  # safetensors raises SafetensorError / OSError / ValueError
        raise LDMWeightsError(
            f"{what} file {path} is corrupt or truncated ({type(exc).__name__}: {exc}); {hint}"
        ) from exc
    check_finite(tensors, path, what, hint)
    return tensors


def check_finite(tensors: dict[str, torch.Tensor], path: str | Path, what: str = "LDM weights",
                 hint: str = TRAIN_HINT) -> None:
    """Raise :class:`LDMWeightsError` naming ``path`` and the first floating-point tensor that
    holds a NaN or inf (a structurally valid file can still hold a diverged network)."""
    for name, t in tensors.items():
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            n_bad = int((~torch.isfinite(t)).sum())
            raise LDMWeightsError(
                f"{what} file {path}: tensor {name!r} holds {n_bad} non-finite value(s) (NaN or inf) "
                f"of {t.numel()}; {hint}"
            )


def write_json(data: dict[str, Any], path: str | Path) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n")
    tmp.replace(path)


def read_json_config(weights: str | Path, parse: Any, error: type[Exception], what: str, hint: str) -> tuple[Any, dict[str, Any]]:
    """``(parse(json["config"]), json["meta"])`` of the JSON beside ``weights``; a missing or
    invalid file raises ``error`` naming it (``what``: the model's name, ``hint``: how to train one)."""
    cpath = config_path_for(weights)
    if not cpath.is_file():
        raise error(f"{what} config file not found: {cpath} (expected next to {weights}); {hint}")
    try:
        data = json.loads(cpath.read_text())
        cfg = parse(data["config"])
    except Exception as exc:
        raise error(f"{what} config file {cpath} is invalid ({type(exc).__name__}: {exc}); {hint}") from exc
    return cfg, dict(data.get("meta", {}))


def read_config(weights: str | Path) -> tuple[LDMConfig, dict[str, Any]]:
    return read_json_config(weights, ldm_config_from_dict, LDMWeightsError, "LDM", TRAIN_HINT)


def save_model(model: LatentDiffusionOGM, path: str | Path, meta: dict[str, Any] | None = None) -> Path:
    """Write ``path`` (.safetensors, float32) and its JSON config; returns the weights path."""
    path = Path(path)
    state = {k: v.float() if v.is_floating_point() else v for k, v in model.state_dict().items()}
    save_tensors(state, path, metadata={"format": "pt", "model": "forte_gym.ldm"})
    write_json({"config": model.cfg.to_dict(), "meta": meta or {}}, config_path_for(path))
    return path


def state_dict_mismatch(expected: dict[str, torch.Tensor], tensors: dict[str, torch.Tensor]) -> str | None:
    """None when ``tensors`` has exactly the keys and shapes of ``expected``, else a description
    (the first missing, unexpected and wrong-shape keys)."""
    missing = sorted(set(expected) - set(tensors))
    unexpected = sorted(set(tensors) - set(expected))
    bad_shape = sorted(k for k in set(expected) & set(tensors) if expected[k].shape != tensors[k].shape)
    if not (missing or unexpected or bad_shape):
        return None
    return f"missing {missing[:5]}, unexpected {unexpected[:5]}, wrong shape {bad_shape[:5]}"


def load_model(path: str | Path | None = None, device: str | torch.device = "cpu") -> tuple[LatentDiffusionOGM, dict[str, Any]]:
    """Rebuild the model from ``path``'s JSON config and load its tensors strictly (eval mode)."""
    path = Path(path) if path is not None else DEFAULT_WEIGHTS
    cfg, meta = read_config(path)
    tensors = load_tensors(path)
    model = LatentDiffusionOGM(cfg)
    expected = model.state_dict()
    mismatch = state_dict_mismatch(expected, tensors)
    if mismatch:
        raise LDMWeightsError(f"LDM weights {path} do not match its config {config_path_for(path)}: {mismatch}; {TRAIN_HINT}")
    model.load_state_dict(tensors, strict=True)
    return model.to(device).eval(), meta
