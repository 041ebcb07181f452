"""The Predictor interface every OGM predictor implements (docs/design.md, "Predictors").

``forecast(history, n_samples, generator) -> Forecast``. ``history`` holds the last tau scans,
poses and velocities (oldest first); ``Forecast.probs`` holds tau future occupancy
probability grids and ``Forecast.frames`` the world pose of the frame each step is expressed
in (FORTE: all steps in the one-step-ahead frame F^_{t+1}; SCOPE: step k in its own
predicted frame F^_{t+k}). The shared grid transform (``forte_gym.mapping``) then brings every
step into the current robot frame.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch

from forte_gym.mapping.history import History  # noqa: F401  (re-exported: the predictor input type)


@dataclass
class Forecast:
    """A probability forecast of tau future OGMs.

    probs: (tau, H, W) float32 in [0, 1], one per-cell aggregate of the ``n_samples`` samples:
        the predictor's choice (LDM and VDT: their ``aggregate``, "mean" unless given; the FORTE
        policy passes ``ForteConfig.sample_aggregate``, by default the per-cell max; the SCOPE
        family: the mean)
    frames: (tau, 3) world poses of the frame each step is expressed in
    samples: optional (n_samples, tau, H, W) individual samples
    info: free-form diagnostics (e.g. per-stage timings)
    """

    probs: np.ndarray
    frames: np.ndarray
    n_samples: int = 1
    samples: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Predictor(Protocol):
    """An OGM predictor. ``name`` is the key used by the benchmark and the policies."""

    name: str

    def forecast(
        self, history: History, n_samples: int = 8, generator: torch.Generator | None = None
    ) -> Forecast:
        ...


PREDICTOR_REGISTRY: dict[str, str] = {
    # name -> "module:factory"; factories take **kwargs and return a Predictor.
    "copy-last": "forte_gym.prediction.simple:CopyLastPredictor",
    "oracle": "forte_gym.prediction.simple:OraclePredictor",
    "cv-flow": "forte_gym.prediction.simple:ConstantVelocityFlowPredictor",
    "cv-track": "forte_gym.prediction.track:ConstantVelocityTrackPredictor",
    "ldm": "forte_gym.prediction.ldm.predictor:make_ldm_predictor",
    "vdt": "forte_gym.prediction.ldm.predictor:make_vdt_predictor",  # the LDM with VDT's transformer denoiser
    # the SCOPE family (baselines/scope); named by string, so forte_gym never imports baselines
    "scope": "baselines.scope.predictor:make_scope_predictor",
    "scope++": "baselines.scope.predictor:make_scope_plus_plus_predictor",
    "so-scope": "baselines.scope.predictor:make_so_scope_predictor",
}


def make_predictor(name: str, **kwargs: Any) -> Predictor:
    """Build a registered predictor by name (lazy import, so ``import forte_gym`` stays light)."""
    import importlib

    if name not in PREDICTOR_REGISTRY:
        raise KeyError(f"unknown predictor {name!r}; registered: {sorted(PREDICTOR_REGISTRY)}")
    module, attr = PREDICTOR_REGISTRY[name].split(":")
    return getattr(importlib.import_module(module), attr)(**kwargs)
