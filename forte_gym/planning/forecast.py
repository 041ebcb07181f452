"""The forecast as the planners read it: one (tau, H, W) probability sequence.

Stochastic samples are aggregated once, at the ``Forecast`` boundary (``Forecast.probs`` is the
predictor's per-cell aggregate of them, in FORTE by default their per-cell max, see
``policies.forte.FORTE_SAMPLE_AGGREGATE``; then ``transform_grids`` brings it into the robot
frame); planners never aggregate samples on their own. A local planner that reads the samples
as hypotheses (DWA's ``chance_alpha``) gets them beside the aggregate, in
``PlanContext.local_forecast_samples``, and checks a trajectory against each
(:mod:`forte_gym.planning.hypotheses`); it still reads this one aggregate for everything else.
"""
from __future__ import annotations

import numpy as np

__all__ = ["planner_forecast"]


def planner_forecast(forecast: np.ndarray) -> np.ndarray:
    """``forecast`` as (tau, H, W) float64 probabilities; anything else is a ``ValueError``
    (an (N_s, tau, H, W) stack must be aggregated first: ``Forecast.probs`` is that aggregate)."""
    f = np.asarray(forecast, dtype=np.float64)
    if f.ndim != 3:
        raise ValueError(f"planners read one (tau, H, W) forecast, got shape {f.shape}; average samples at the "
                         f"Forecast boundary (Forecast.probs is their mean)")
    return f
