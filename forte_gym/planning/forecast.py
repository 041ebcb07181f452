"""The forecast as the planners read it: one (tau, H, W) probability sequence."""
from __future__ import annotations

import numpy as np

__all__ = ["mean_forecast"]


def mean_forecast(forecast: np.ndarray) -> np.ndarray:
    """(tau, H, W) float64 forecast probabilities; an (N_s, tau, H, W) stack of samples is
    averaged over N_s. (The FORTE policy already passes the mean, ``transform_grids`` of
    ``Forecast.probs``; the 4-D case serves direct callers.)"""
    f = np.asarray(forecast, dtype=np.float64)
    return f.mean(axis=0) if f.ndim == 4 else f
