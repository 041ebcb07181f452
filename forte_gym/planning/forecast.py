"""The forecast as the local planners read it: one (tau, H, W) probability sequence, read
through one :class:`ForecastReading`.

Stochastic samples are aggregated once, at the ``Forecast`` boundary (``Forecast.probs`` is the
predictor's per-cell aggregate of them, in FORTE by default their per-cell max, see
``policies.forte.FORTE_SAMPLE_AGGREGATE``; then ``transform_grids`` brings it into the robot
frame); planners never aggregate samples on their own. A local planner that reads the samples
as hypotheses (DWA's ``chance_alpha``) declares it (``reads``, :data:`FORECAST_SAMPLES`) and
gets them beside the aggregate, in ``PlanContext.local_forecast_samples``, and checks a
trajectory against each (:mod:`forte_gym.planning.hypotheses`); it still reads this one
aggregate for everything else.

Every local planner's parameters hold one :class:`ForecastReading` (``forecast``): which cells
are occupied, how far the robot keeps off them, and what a trajectory step past the forecast's
last layer meets. Each planner keeps its own default instance (``DWA_FORECAST``, ...); a
planner namespace overrides it key by key (``planners={"dwa": {"forecast": {"margin": 0.1}}}``).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from forte_gym.config import ConfigError
from forte_gym.mapping.extrapolate import extrapolate_layers

__all__ = ["ForecastReading", "BEYOND_HORIZON", "FORECAST_SAMPLES", "as_reading", "planner_forecast",
           "read_layers"]

# what a step past the forecast's last layer meets: "ignore" nothing (the step is not checked),
# "hold" the last layer, "extrapolate" layers continued by the last layers' cell-wise motion
BEYOND_HORIZON = ("ignore", "hold", "extrapolate")
# the ``reads`` token of a local planner that checks the forecast's individual samples
FORECAST_SAMPLES = "forecast_samples"


@dataclass(frozen=True)
class ForecastReading:
    """How a local planner reads the forecast (one section shared by every local planner)."""

    beyond_horizon: str = "hold"  # steps past the last layer: one of BEYOND_HORIZON
    # "extrapolate" (with more than this many layers; else the last layer is held): the per-cell
    # motion between layers L - extrapolate_lag and L continued (extrapolate_layers)
    extrapolate_lag: int = 5
    extrapolate_max_shift: float = 0.9  # m, a cell moving more than this over the lag is static
    occupied_threshold: float = 0.5  # forecast cells >= this are occupied
    margin: float = 0.0  # m, clearance kept from occupied forecast cells beyond the robot radius

    def __post_init__(self) -> None:
        if self.beyond_horizon not in BEYOND_HORIZON:
            raise ValueError(f"ForecastReading: beyond_horizon must be one of {BEYOND_HORIZON}, "
                             f"got {self.beyond_horizon!r}")
        if isinstance(self.extrapolate_lag, bool) or not isinstance(self.extrapolate_lag, int) \
                or self.extrapolate_lag < 1:
            raise ValueError(f"ForecastReading: extrapolate_lag must be an int >= 1, got {self.extrapolate_lag!r}")

    def check(self, owner: str, modes: tuple[str, ...]) -> None:
        """``ValueError`` unless ``beyond_horizon`` is one of the ``modes`` planner ``owner`` implements."""
        if self.beyond_horizon not in modes:
            raise ValueError(f"{owner}: forecast.beyond_horizon must be one of {modes}, got {self.beyond_horizon!r}")


def as_reading(value: Any, default: ForecastReading) -> ForecastReading:
    """``value`` as a :class:`ForecastReading`: itself, or a dict of overrides of ``default``
    (strict keys: an unknown one is a ``ConfigError`` naming the valid ones)."""
    if isinstance(value, ForecastReading):
        return value
    if not isinstance(value, dict):
        raise ConfigError(f"forecast must be a ForecastReading or a dict of its fields, got {value!r}")
    names = {f.name for f in dataclasses.fields(ForecastReading)}
    unknown = sorted(set(value) - names)
    if unknown:
        raise ConfigError(f"forecast: unknown key(s) {unknown}; valid: {sorted(names)}")
    return dataclasses.replace(default, **value)


def planner_forecast(forecast: np.ndarray) -> np.ndarray:
    """``forecast`` as (tau, H, W) float64 probabilities; anything else is a ``ValueError``
    (an (N_s, tau, H, W) stack must be aggregated first: ``Forecast.probs`` is that aggregate)."""
    f = np.asarray(forecast, dtype=np.float64)
    if f.ndim != 3:
        raise ValueError(f"planners read one (tau, H, W) forecast, got shape {f.shape}; average samples at the "
                         f"Forecast boundary (Forecast.probs is their mean)")
    return f


def read_layers(occupied: np.ndarray, want: np.ndarray, reading: ForecastReading,
                resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """The occupied layers a trajectory's steps meet: step i wants layer ``want[i]`` (0-based,
    non-decreasing) of the L layers of ``occupied`` (..., L, H, W) bool.

    Returns ``(layers (..., L', H, W) bool, layer (n,) int)``, step i meeting ``layers[...,
    layer[i]]``. Steps wanting a layer past the horizon are dropped (``"ignore"``: n counts the
    others), meet the last layer (``"hold"``), or meet layers continued by
    :func:`extrapolate_layers` (``"extrapolate"``, when L > ``extrapolate_lag``; else held)."""
    want = np.asarray(want, dtype=np.int64)
    L = occupied.shape[-3]
    if reading.beyond_horizon == "ignore":
        want = want[want < L]
    n_more = int(want.max()) + 1 - L if len(want) else 0
    if n_more > 0 and reading.beyond_horizon == "extrapolate" and L > reading.extrapolate_lag:
        lag = reading.extrapolate_lag
        more = extrapolate_layers(occupied[..., L - 1 - lag, :, :], occupied[..., L - 1, :, :], lag, n_more,
                                  reading.extrapolate_max_shift / resolution)
        occupied = np.concatenate([occupied, more], axis=-3)
    return occupied, np.minimum(want, occupied.shape[-3] - 1)
