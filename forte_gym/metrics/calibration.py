"""Calibration of occupancy forecasts: can a planner threshold these probabilities?

A forecast cell that says p should be occupied a fraction p of the time. This module measures
that and corrects it:

* :class:`ReliabilityStats` accumulates, over many forecasts, the predicted probability and the
  truth of every cell in fine probability bins (per layer k), and gives the **Brier score**
  (mean squared error of p against the 0/1 truth), the **expected calibration error** (ECE:
  the bin-count-weighted mean |observed frequency - mean p|) and the **reliability curve**
  (observed frequency against mean p per bin), which ``predict-bench --closed-loop --reliability``
  draws.
* :func:`fit_temperature` (one scalar T on the logit: p' = sigmoid(logit(p) / T), by maximum
  likelihood) and :func:`fit_isotonic` (a monotone map, pool-adjacent-violators through
  ``scipy.optimize.isotonic_regression``) fit a :class:`Calibrator` from (p, truth) pairs or
  from the bins of a :class:`ReliabilityStats` (``from_stats``): temperature or isotonic
  scaling on validation windows or drives.

A calibrator is a JSON file (``Calibrator.save`` / ``load``); the FORTE policy applies one to
the forecast the planners read (``ForteConfig.forecast_calibration``). Fit it on windows or
drives that are not the ones it is then scored on.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ReliabilityStats", "Calibrator", "fit_temperature", "fit_isotonic", "from_stats", "brier_score",
           "CALIBRATION_METHODS"]

CALIBRATION_METHODS = ("temperature", "isotonic")
_EPS = 1e-6


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(np.asarray(p, dtype=np.float64), _EPS, 1 - _EPS)
    return np.log(p) - np.log1p(-p)


def brier_score(probs: np.ndarray, truth: np.ndarray) -> float:
    """Mean of (p - y)^2 over every cell: 0 is perfect, 0.25 a coin flip at p = 0.5."""
    p, y = np.asarray(probs, dtype=np.float64), np.asarray(truth, dtype=np.float64)
    return float(np.mean((p - y) ** 2))


@dataclass
class ReliabilityStats:
    """Per-layer bins of predicted probability: cell count, sum of p, sum of p^2, sum of p over
    the occupied cells and occupied count. ``update(probs (tau, H, W), truth (tau, H, W) bool)`` adds one forecast."""

    n_layers: int
    n_bins: int = 50
    count: np.ndarray = field(init=False)
    sum_p: np.ndarray = field(init=False)
    sum_p2: np.ndarray = field(init=False)
    sum_py: np.ndarray = field(init=False)
    pos: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        shape = (int(self.n_layers), int(self.n_bins))
        self.count, self.sum_p, self.sum_p2, self.sum_py, self.pos = (np.zeros(shape) for _ in range(5))

    def update(self, probs: np.ndarray, truth: np.ndarray) -> None:
        p = np.clip(np.asarray(probs, dtype=np.float64), 0.0, 1.0).reshape(self.n_layers, -1)
        y = np.asarray(truth, dtype=bool).reshape(self.n_layers, -1)
        b = np.minimum((p * self.n_bins).astype(np.int64), self.n_bins - 1)
        for k in range(self.n_layers):
            self.count[k] += np.bincount(b[k], minlength=self.n_bins)
            self.sum_p[k] += np.bincount(b[k], weights=p[k], minlength=self.n_bins)
            self.sum_p2[k] += np.bincount(b[k], weights=p[k] ** 2, minlength=self.n_bins)
            self.sum_py[k] += np.bincount(b[k], weights=p[k] * y[k], minlength=self.n_bins)
            self.pos[k] += np.bincount(b[k], weights=y[k], minlength=self.n_bins)

    def _sel(self, layers: Any) -> slice | list[int]:
        return slice(None) if layers is None else list(np.atleast_1d(layers))

    def brier(self, layers: Any = None) -> float:
        """Brier score over the chosen layers (all by default), exact: the mean over cells of
        (p - y)^2 = p^2 - 2 p y + y."""
        s = self._sel(layers)
        total = self.sum_p2[s].sum() - 2 * self.sum_py[s].sum() + self.pos[s].sum()
        return float(total / max(self.count[s].sum(), 1))

    def curve(self, layers: Any = None, merge: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mean p, observed frequency, cells) per non-empty bin over the chosen layers, with
        every ``merge`` adjacent bins pooled (e.g. 5: 50 bins drawn as 10)."""
        s = self._sel(layers)
        c, sp, po = self.count[s].sum(0), self.sum_p[s].sum(0), self.pos[s].sum(0)
        if merge > 1:
            c, sp, po = (np.add.reduceat(a, np.arange(0, len(a), merge)) for a in (c, sp, po))
        keep = c > 0
        return sp[keep] / c[keep], po[keep] / c[keep], c[keep]

    def ece(self, layers: Any = None) -> float:
        mp, fr, c = self.curve(layers)
        return float(np.sum(c * np.abs(fr - mp)) / max(c.sum(), 1))

    def base_rate(self, layers: Any = None) -> float:
        s = self._sel(layers)
        return float(self.pos[s].sum() / max(self.count[s].sum(), 1))

    def pairs(self, layer: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Weighted (p, y, weight) pairs standing for the binned cells (bin mean p; one pair
        for the occupied and one for the free cells of a bin), for the fitting functions."""
        mp, fr, c = self.curve(layer)
        pos = fr * c
        p = np.concatenate([mp, mp])
        y = np.concatenate([np.ones_like(mp), np.zeros_like(mp)])
        w = np.concatenate([pos, c - pos])
        keep = w > 0
        return p[keep], y[keep], w[keep]

    def to_dict(self) -> dict[str, Any]:
        return {"n_layers": self.n_layers, "n_bins": self.n_bins, "brier": self.brier(), "ece": self.ece(),
                "base_rate": self.base_rate(),
                "brier_per_layer": [self.brier(k) for k in range(self.n_layers)],
                "curve": [list(map(float, a)) for a in self.curve()]}


@dataclass(frozen=True)
class Calibrator:
    """A monotone map of occupancy probabilities. ``method`` "temperature": p' = sigmoid(logit(p)
    / T) with ``temperature`` T (T > 1 softens an over-confident forecast); "isotonic": linear
    interpolation through the knots (``xs``, ``ys``), flat beyond them."""

    method: str
    temperature: float = 1.0
    xs: tuple[float, ...] = ()
    ys: tuple[float, ...] = ()
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if self.method not in CALIBRATION_METHODS:
            raise ValueError(f"method must be one of {CALIBRATION_METHODS}, got {self.method!r}")
        if self.method == "temperature" and not self.temperature > 0:
            raise ValueError(f"temperature must be > 0, got {self.temperature!r}")
        if self.method == "isotonic" and (len(self.xs) < 1 or len(self.xs) != len(self.ys)):
            raise ValueError("an isotonic calibrator needs knots xs and ys of the same non-zero length")

    def __call__(self, probs: np.ndarray) -> np.ndarray:
        p = np.asarray(probs)
        if self.method == "temperature":
            out = 1.0 / (1.0 + np.exp(-_logit(p) / self.temperature))
        else:
            out = np.interp(p.astype(np.float64), self.xs, self.ys)
        return out.astype(p.dtype if np.issubdtype(p.dtype, np.floating) else np.float32)

    def to_dict(self) -> dict[str, Any]:
        return {"method": self.method, "temperature": self.temperature, "xs": list(self.xs), "ys": list(self.ys),
                "info": self.info}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Calibrator:
        return cls(d["method"], float(d.get("temperature", 1.0)), tuple(map(float, d.get("xs", ()))),
                   tuple(map(float, d.get("ys", ()))), dict(d.get("info", {})))

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=1))
        return path

    @classmethod
    def load(cls, path: str | Path) -> Calibrator:
        return cls.from_dict(json.loads(Path(path).read_text()))


def _weights(y: np.ndarray, weights: np.ndarray | None) -> np.ndarray:
    return np.ones_like(y, dtype=np.float64) if weights is None else np.asarray(weights, dtype=np.float64).ravel()


def fit_temperature(probs: np.ndarray, truth: np.ndarray, weights: np.ndarray | None = None,
                    bounds: tuple[float, float] = (0.05, 20.0)) -> Calibrator:
    """The T that maximises the (weighted) Bernoulli likelihood of ``truth`` under
    sigmoid(logit(p) / T); 1-D bounded search on log T (``scipy.optimize.minimize_scalar``)."""
    from scipy.optimize import minimize_scalar

    z, y = _logit(probs).ravel(), np.asarray(truth, dtype=np.float64).ravel()
    w = _weights(y, weights)

    def nll(log_t: float) -> float:
        s = z / np.exp(log_t)
        # -[y log sigmoid(s) + (1 - y) log(1 - sigmoid(s))] = softplus(s) - y s
        return float(np.sum(w * (np.logaddexp(0.0, s) - y * s)) / w.sum())

    res = minimize_scalar(nll, bounds=(np.log(bounds[0]), np.log(bounds[1])), method="bounded",
                          options={"xatol": 1e-5})
    return Calibrator("temperature", temperature=float(np.exp(res.x)), info={"nll": float(res.fun), "cells": float(w.sum())})


def fit_isotonic(probs: np.ndarray, truth: np.ndarray, weights: np.ndarray | None = None, n_knots: int = 50) -> Calibrator:
    """The non-decreasing map p -> frequency that fits the (weighted) truth in least squares
    (pool adjacent violators, ``scipy.optimize.isotonic_regression``), on ``n_knots`` equal-width
    bins of p (their weighted mean p and frequency), anchored at p = 0 and 1 by the end bins."""
    from scipy.optimize import isotonic_regression

    p, y = np.asarray(probs, dtype=np.float64).ravel(), np.asarray(truth, dtype=np.float64).ravel()
    w = _weights(y, weights)
    b = np.minimum((np.clip(p, 0, 1) * n_knots).astype(np.int64), n_knots - 1)
    c = np.bincount(b, weights=w, minlength=n_knots)
    keep = c > 0
    mp = np.bincount(b, weights=w * p, minlength=n_knots)[keep] / c[keep]
    fr = np.bincount(b, weights=w * y, minlength=n_knots)[keep] / c[keep]
    ys = isotonic_regression(fr, weights=c[keep], increasing=True).x
    return Calibrator("isotonic", xs=tuple(map(float, mp)), ys=tuple(map(float, ys)), info={"cells": float(w.sum())})


def from_stats(stats: ReliabilityStats, method: str = "isotonic", layer: int | None = None) -> Calibrator:
    """Fit ``method`` on the binned cells of ``stats`` (all layers, or one)."""
    p, y, w = stats.pairs(layer)
    if method == "temperature":
        return fit_temperature(p, y, w)
    if method == "isotonic":
        return fit_isotonic(p, y, w, n_knots=stats.n_bins)
    raise ValueError(f"method must be one of {CALIBRATION_METHODS}, got {method!r}")
