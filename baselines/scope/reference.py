"""TempleRAIL's published SCOPE-family checkpoints -> our safetensors + JSON (``forte-gym import-scope``).

A reference checkpoint (``scope/model/*.pth``, ``scope_nav/src/model/so_scope_model.pth``,
SOGMP's ``model/model.pth``) is a pickle of ``{"model": state_dict, "optimizer": ..., "epoch": ...}``
saved by its ``train.py``; it is read with ``torch.load(..., weights_only=True)`` (tensors and
plain containers only, no code is unpickled). Its parameter names follow the reference modules
(``model.py``: ``scope`` / ``scope_plus_plus`` / ``so_scope``, ``RVAEP`` in SOGMP++):

=====================================================  ==========================================
reference                                              ours (:mod:`baselines.scope.model`)
=====================================================  ==========================================
``_convlstm.conv``                                     ``convlstm.conv``
``_encoder._encoder._conv_1.{0,1}``                    ``encoder.body.{0,1}`` (conv 4x4/2, BN)
``_encoder._encoder._conv_2.{0,1}``                    ``encoder.body.{3,4}`` (conv 4x4/2, BN)
``_encoder._encoder._residual_stack._layers.i._block``  ``encoder.body.5.i.block``
``_encoder._encoder_z_mu`` / ``_encoder_z_log_sd``     ``encoder.mu`` / ``encoder.log_sigma``
``_decoder_z_mu``                                      ``decoder.body.0`` (transposed conv 1x1)
``_decoder._residual_stack._layers.i._block``          ``decoder.body.1.i.block``
``_decoder._conv_trans_2.{1,2}``                       ``decoder.body.{3,4}`` (transposed conv, BN)
``_decoder._conv_trans_1.{0,1,3}``                     ``decoder.body.{6,7,9}`` (transposed conv, BN, conv)
``_pred_conv.0`` (SO-SCOPE)                            ``head``
=====================================================  ==========================================

SO-SCOPE's reference module also builds a VAE encoder (``_encoder.*``) that its forward pass
never uses; those tensors are dropped. The reference's ``Residual`` block starts with an
in-place ReLU, so its skip adds relu(x) (our :class:`~baselines.scope.model.Residual` does the
same), and the mapped network gives the reference network's outputs.
"""
from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from forte_gym.prediction.ldm.checkpoint import state_dict_mismatch

from .checkpoint import DEFAULT_WEIGHTS, ScopeWeightsError, save_network
from .model import METHODS, ScopeConfig, build_network

# (reference prefix, our prefix); "{i}" stands for a residual layer index
_SCOPE_PREFIXES: tuple[tuple[str, str], ...] = (
    ("_convlstm.conv.", "convlstm.conv."),
    ("_encoder._encoder._conv_1.0.", "encoder.body.0."),
    ("_encoder._encoder._conv_1.1.", "encoder.body.1."),
    ("_encoder._encoder._conv_2.0.", "encoder.body.3."),
    ("_encoder._encoder._conv_2.1.", "encoder.body.4."),
    ("_encoder._encoder._residual_stack._layers.{i}._block.", "encoder.body.5.{i}.block."),
    ("_encoder._encoder_z_mu.", "encoder.mu."),
    ("_encoder._encoder_z_log_sd.", "encoder.log_sigma."),
    ("_decoder_z_mu.", "decoder.body.0."),
    ("_decoder._residual_stack._layers.{i}._block.", "decoder.body.1.{i}.block."),
    ("_decoder._conv_trans_2.1.", "decoder.body.3."),
    ("_decoder._conv_trans_2.2.", "decoder.body.4."),
    ("_decoder._conv_trans_1.0.", "decoder.body.6."),
    ("_decoder._conv_trans_1.1.", "decoder.body.7."),
    ("_decoder._conv_trans_1.3.", "decoder.body.9."),
)
_SO_SCOPE_PREFIXES: tuple[tuple[str, str], ...] = (
    ("_convlstm.conv.", "convlstm.conv."),
    ("_pred_conv.0.", "head."),
)
_SO_SCOPE_UNUSED = "_encoder."  # the VAE encoder SO-SCOPE's reference module builds but never runs


def _rules(method: str, reverse: bool) -> list[tuple[re.Pattern[str], str]]:
    """Regex rules (anchored source prefix, target prefix with \\g<i>) for one direction."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    table = _SO_SCOPE_PREFIXES if method == "so-scope" else _SCOPE_PREFIXES
    out = []
    for ref, ours in table:
        src, dst = (ours, ref) if reverse else (ref, ours)
        pattern = re.escape(src).replace(re.escape("{i}"), r"(?P<i>\d+)")
        out.append((re.compile("^" + pattern), dst.replace("{i}", r"\g<i>")))
    return out


def _rename(name: str, rules: list[tuple[re.Pattern[str], str]]) -> str | None:
    for pat, dst in rules:
        m = pat.match(name)
        if m:
            return m.expand(dst) + name[m.end():]
    return None


def reference_to_ours(state: Mapping[str, torch.Tensor], method: str) -> tuple[dict[str, torch.Tensor], list[str]]:
    """A reference-named state dict -> (our state dict, the dropped reference names).

    Only SO-SCOPE's unused ``_encoder.*`` is dropped; any other name the table does not cover
    is a :class:`ScopeWeightsError` (a checkpoint of another network or method)."""
    rules = _rules(method, reverse=False)
    out: dict[str, torch.Tensor] = {}
    dropped, unknown = [], []
    for name, value in state.items():
        new = _rename(name, rules)
        if new is not None:
            out[new] = value
        elif method == "so-scope" and name.startswith(_SO_SCOPE_UNUSED):
            dropped.append(name)
        else:
            unknown.append(name)
    if unknown:
        raise ScopeWeightsError(f"{len(unknown)} parameter names of the checkpoint are not those of the reference "
                                f"{method} network (e.g. {unknown[:3]}); is it a {method} checkpoint?")
    return out, dropped


def ours_to_reference(state: Mapping[str, torch.Tensor], method: str) -> dict[str, torch.Tensor]:
    """Our state dict -> the reference's names (the inverse of :func:`reference_to_ours`,
    without SO-SCOPE's unused encoder)."""
    rules = _rules(method, reverse=True)
    out = {}
    for name, value in state.items():
        new = _rename(name, rules)
        if new is None:
            raise ValueError(f"{name!r} has no reference name")
        out[new] = value
    return out


def read_reference_checkpoint(path: str | Path) -> dict[str, torch.Tensor]:
    """The state dict of a reference checkpoint: ``torch.load(weights_only=True)``; the
    ``"model"`` entry of the saved dict (or the dict itself when it holds tensors only),
    without a DataParallel ``module.`` prefix."""
    path = Path(path)
    if not path.is_file():
        raise ScopeWeightsError(f"no reference checkpoint at {path}")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises pickle/zip/runtime errors here
        raise ScopeWeightsError(f"cannot read {path} with torch.load(weights_only=True): {exc}") from exc
    if isinstance(obj, Mapping) and isinstance(obj.get("model"), Mapping):
        obj = obj["model"]
    if not isinstance(obj, Mapping) or not obj or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise ScopeWeightsError(f"{path} holds no state dict (expected {{'model': state_dict, ...}} as the "
                                "reference train.py saves, or a state dict)")
    return {(k[len("module."):] if k.startswith("module.") else k): v for k, v in obj.items()}


def import_reference_checkpoint(path: str | Path, method: str, out_dir: str | Path,
                                meta: dict[str, Any] | None = None) -> Path:
    """Convert the reference checkpoint ``path`` of ``method`` into ``out_dir/<asset name>.safetensors``
    + ``.json`` (the format of ``baselines/assets``); returns the weights path."""
    ref = read_reference_checkpoint(path)
    state, dropped = reference_to_ours(ref, method)
    net = build_network(ScopeConfig(method=method))
    expected = net.state_dict()
    mismatch = state_dict_mismatch(expected, state)
    if mismatch:
        raise ScopeWeightsError(f"{path} does not fit the published {method} network: {mismatch}")
    net.load_state_dict({k: v.to(expected[k].dtype) for k, v in state.items()}, strict=True)
    for k, v in net.state_dict().items():
        if v.is_floating_point() and not torch.isfinite(v).all():
            raise ScopeWeightsError(f"{path}: parameter {k} holds non-finite values")
    info = {"method": method, "imported_from": str(path), "source": "TempleRAIL reference checkpoint",
            "dropped": sorted({n.split(".")[0] for n in dropped}), "dropped_tensors": len(dropped), **(meta or {})}
    return save_network(net.eval(), Path(out_dir) / DEFAULT_WEIGHTS[method].name, info)
