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
    """An OGM predictor. ``name`` is the key used by the benchmark and the policies.

    ``tau`` is the number of future layers every forecast holds (its horizon, in control
    periods). A predictor that reads a fixed number of past scans (a trained model) declares it
    as ``history_length``; without the attribute it reads whatever history it is given (the
    policy then keeps ``tau`` scans).
    """

    name: str
    tau: int

    def forecast(
        self, history: History, n_samples: int = 8, generator: torch.Generator | None = None
    ) -> Forecast:
        ...


# What a predictor factory may take from the policy that runs it (PredictorEntry.consumes):
#   "tau"       -- the planners' horizon, as ``tau=`` (predictors that forecast any horizon)
#   "grid"      -- the forecast grid, as ``grid=`` (predictors that build their grids from the scans)
#   "aggregate" -- how N_s samples become the forecast, as ``aggregate=`` (sampling predictors)
#   "keep_samples" -- also return the N_s samples (``Forecast.samples``), as ``keep_samples=``:
#                  the policy asks for them when one of its planners declares it reads them
#                  (``reads``, forte_gym.planning.forecast.FORECAST_SAMPLES: DWA's chance_alpha)
CONSUMABLE = ("tau", "grid", "aggregate", "keep_samples")
ENTRY_POINT_GROUP = "forte_gym.predictors"


@dataclass(frozen=True)
class PredictorEntry:
    """One registered predictor.

    factory: ``"module:attr"`` (imported on first use, so ``import forte_gym`` stays light) or a
        callable; ``factory(**kwargs)`` returns a :class:`Predictor`
    consumes: the policy settings it takes (``CONSUMABLE``); the policy passes exactly these
    description: one line for listings
    privileged: it reads the simulator's true state (the oracle), never a sensor-only method
    """

    factory: str | Any
    consumes: tuple[str, ...] = ()
    description: str = ""
    privileged: bool = False

    def __post_init__(self) -> None:
        unknown = sorted(set(self.consumes) - set(CONSUMABLE))
        if unknown:
            raise ValueError(f"PredictorEntry.consumes: unknown {unknown}; valid: {list(CONSUMABLE)}")

    def load(self) -> Any:
        """The factory callable."""
        if not isinstance(self.factory, str):
            return self.factory
        import importlib

        module, attr = self.factory.split(":")
        return getattr(importlib.import_module(module), attr)


_SCAN_GRID = ("tau", "grid")
_SAMPLING_LDM = ("aggregate", "grid", "keep_samples")  # the LDM family (sampling, any grid)
PREDICTOR_REGISTRY: dict[str, PredictorEntry] = {
    "copy-last": PredictorEntry("forte_gym.prediction.simple:CopyLastPredictor", _SCAN_GRID,
                                "the current OGM held over the horizon"),
    "oracle": PredictorEntry("forte_gym.prediction.simple:OraclePredictor", _SCAN_GRID,
                             "the privileged true future (the simulator rolled forward)", privileged=True),
    "cv-true": PredictorEntry("forte_gym.prediction.diagnostics:make_cv_true", _SCAN_GRID,
                              "every pedestrian's true current state at constant velocity, cast as scans "
                              "(perfect tracking; a diagnostic)", privileged=True),
    "cv-true-memory": PredictorEntry("forte_gym.prediction.diagnostics:make_cv_true_memory", _SCAN_GRID,
                                     "the same for the pedestrians a beam hit within the last memory_s (3 s)",
                                     privileged=True),
    "cv-true-scan": PredictorEntry("forte_gym.prediction.diagnostics:make_cv_true_scan", _SCAN_GRID,
                                   "the same for the pedestrians the current scan hits", privileged=True),
    "cv-flow": PredictorEntry("forte_gym.prediction.simple:ConstantVelocityFlowPredictor", _SCAN_GRID,
                              "cell-wise constant-velocity flow of the dynamic cells"),
    "cv-track": PredictorEntry("forte_gym.prediction.track:ConstantVelocityTrackPredictor", _SCAN_GRID,
                               "blob tracking with constant-velocity extrapolation"),
    "kf-track": PredictorEntry("forte_gym.prediction.kalman:KalmanTrackPredictor", _SCAN_GRID,
                               "Kalman people tracks from the scans, kept through occlusion (3 s), "
                               "extrapolated with a widening footprint"),
    "ldm": PredictorEntry("forte_gym.prediction.ldm.predictor:make_ldm_predictor", _SAMPLING_LDM,
                          "FORTE's latent diffusion model (shipped weights)"),
    "ldm-1step": PredictorEntry("forte_gym.prediction.ldm.predictor:make_ldm_1step_predictor", _SAMPLING_LDM,
                                "the LDM with its 2 DDIM steps distilled into one (shipped weights)"),
    "ldm-occ": PredictorEntry("forte_gym.prediction.ldm.predictor:make_ldm_occ_predictor", _SAMPLING_LDM,
                              "the LDM fine-tuned with the decoded-x0 occupancy term on the paper's crowd setting (shipped weights)"),
    "vdt": PredictorEntry("forte_gym.prediction.ldm.predictor:make_vdt_predictor", ("aggregate", "keep_samples"),
                          "the LDM with VDT's transformer denoiser (shipped weights)"),
}
_ENTRY_POINTS_LOADED = False


def register_predictor(name: str, factory: str | Any, consumes: tuple[str, ...] = (), description: str = "",
                       privileged: bool = False) -> PredictorEntry:
    """Add a predictor by name (``factory``: ``"module:attr"`` or a callable); a taken name
    raises ``ValueError``. Installed packages register theirs through the ``forte_gym.predictors``
    entry-point group (each entry point loads a mapping name -> PredictorEntry or dict of its
    fields, e.g. the SCOPE family in ``baselines``)."""
    _load_entry_points()
    return _add(name, PredictorEntry(factory, tuple(consumes), description, privileged))


def _add(name: str, entry: PredictorEntry) -> PredictorEntry:
    if name in PREDICTOR_REGISTRY:
        raise ValueError(f"predictor {name!r} is registered twice")
    PREDICTOR_REGISTRY[name] = entry
    return entry


def _load_entry_points() -> None:
    global _ENTRY_POINTS_LOADED
    if _ENTRY_POINTS_LOADED:
        return
    _ENTRY_POINTS_LOADED = True
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        table = ep.load()
        for name, spec in (table() if callable(table) else table).items():
            _add(name, spec if isinstance(spec, PredictorEntry) else PredictorEntry(**spec))


def available_predictors() -> dict[str, PredictorEntry]:
    """Every registered predictor by name (built-ins and entry points; a copy)."""
    _load_entry_points()
    return dict(PREDICTOR_REGISTRY)


def predictor_entry(name: str) -> PredictorEntry:
    """The entry of predictor ``name``; ``KeyError`` listing the registered names otherwise."""
    predictors = available_predictors()
    if name not in predictors:
        raise KeyError(f"unknown predictor {name!r}; registered: {sorted(predictors)}")
    return predictors[name]


def make_predictor(name: str, **kwargs: Any) -> Predictor:
    """Build a registered predictor by name with its factory's keyword arguments."""
    return predictor_entry(name).load()(**kwargs)


def consumed_kwargs(name: str, **settings: Any) -> dict[str, Any]:
    """Of the policy ``settings`` (keys of ``CONSUMABLE``), the ones predictor ``name`` takes."""
    consumes = predictor_entry(name).consumes
    return {k: v for k, v in settings.items() if k in consumes}
