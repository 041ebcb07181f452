"""Spatiotemporal risk of a guidance path (Sec. V-C, Eqs. 2-3 of the FORTE paper).

A path pi_i = (p^0, ..., p^N) (robot frame, m; p^0 the robot) is mapped into space-time:
d^j is the cumulative distance from p^0 to p^j, v_bar = max(v_t, v_bar_min), a^j = d^j / v_bar
and k^j = min(tau, max(1, floor(a^j / dt + 1/2))) indexes the forecast layer
o~_{t+k} (layer ``k`` is ``forecast[k - 1]``).

* Arrival-time cost (Eq. 2): J_arr = sum_{j=1}^{N} o~_{k^j}(p^j).
* Directivity cost (Eq. 3): with r_j(k) = o~_k(p^j), the occupancy peaks P_j are the local
  maxima of r_j over k = 1..tau that exceed ``peak_threshold``; an edge joins m in P_j and
  m' in P_{j+1} when 1 <= |m' - m| <= B, with signed speed
  v_e = ||p^{j+1} - p^j|| / ((m' - m) dt) and occupancy rho_e = (r_j(m) + r_{j+1}(m')) / 2;
  J_dir = sum_e rho_e * (-tanh v_e). Occupancy moving toward the robot along the path
  (peaks earlier farther away, m' < m) gives v_e < 0 and a positive cost.
* Total: J_risk = w_arr J_arr + w_dir J_dir.

A local maximum is taken as r(k) > r(k-1) and r(k) >= r(k+1) (r(0) = r(tau+1) = -inf), so a
plateau counts once, at its start; a constant (static) occupancy thus yields a single peak at
k = 1 at every point and no edges. Points outside the grid read occupancy 0, the grid
transform's convention for cells outside the forecast.
"""
from __future__ import annotations

import numpy as np

from forte_gym.mapping.grid import GridSpec

__all__ = [
    "cumulative_distance",
    "arrival_index",
    "occupancy_profile",
    "arrival_time_cost",
    "occupancy_peaks",
    "directivity_cost",
    "spatiotemporal_risk",
]


def cumulative_distance(path: np.ndarray) -> np.ndarray:
    """d^j (m): cumulative polyline length from p^0 to p^j, shape (N+1,)."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(path) == 0:
        return np.zeros(0)
    seg = np.hypot(*np.diff(path, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


def arrival_index(d: np.ndarray, v_t: float, v_bar_min: float, dt: float, tau: int) -> np.ndarray:
    """k^j = min(tau, max(1, floor(d^j / max(v_t, v_bar_min) / dt + 1/2))), int array like ``d``."""
    v_bar = max(float(v_t), float(v_bar_min))
    a = np.asarray(d, dtype=np.float64) / v_bar
    return np.clip(np.floor(a / dt + 0.5), 1, tau).astype(np.int64)


def occupancy_profile(forecast: np.ndarray, path: np.ndarray, grid: GridSpec) -> np.ndarray:
    """r_j(k) = o~_k(p^j) for all points and layers: shape (N+1, tau); 0 outside the grid."""
    forecast = np.asarray(forecast)
    cells = grid.point_to_cell(np.asarray(path, dtype=np.float64).reshape(-1, 2))
    inb = grid.in_bounds(cells)
    ci = np.clip(cells, 0, grid.size - 1)
    r = forecast[:, ci[:, 0], ci[:, 1]].T.astype(np.float64)
    r[~inb] = 0.0
    return r


def arrival_time_cost(r: np.ndarray, k: np.ndarray) -> float:
    """Eq. 2: J_arr = sum_{j>=1} r_j(k^j), from the profile ``r`` (N+1, tau) and indices ``k``."""
    r = np.asarray(r)
    if len(r) <= 1:
        return 0.0
    j = np.arange(1, len(r))
    return float(r[j, np.asarray(k)[1:] - 1].sum())


def occupancy_peaks(r: np.ndarray, peak_threshold: float) -> np.ndarray:
    """(N+1, tau) bool: local maxima of r_j(k) over k that exceed ``peak_threshold``."""
    r = np.asarray(r, dtype=np.float64)
    pad = np.pad(r, ((0, 0), (1, 1)), constant_values=-np.inf)
    mid = pad[:, 1:-1]
    return (mid > pad[:, :-2]) & (mid >= pad[:, 2:]) & (mid > peak_threshold)


def directivity_cost(path: np.ndarray, r: np.ndarray, peak_threshold: float, B: int, dt: float) -> float:
    """Eq. 3: J_dir = sum over peak edges of rho_e * (-tanh v_e)."""
    r = np.asarray(r, dtype=np.float64)
    if len(r) <= 1:
        return 0.0
    peaks = occupancy_peaks(r, peak_threshold)
    step = np.hypot(*np.diff(np.asarray(path, dtype=np.float64).reshape(-1, 2), axis=0).T)  # (N,)
    p0, p1 = peaks[:-1], peaks[1:]
    r0, r1 = r[:-1], r[1:]
    tau = r.shape[1]
    total = 0.0
    for lag in range(1, int(B) + 1):
        if lag >= tau:
            break
        for sgn in (1, -1):  # m' - m = sgn * lag
            if sgn > 0:
                e = p0[:, :-lag] & p1[:, lag:]
                rho = 0.5 * (r0[:, :-lag] + r1[:, lag:])
            else:
                e = p0[:, lag:] & p1[:, :-lag]
                rho = 0.5 * (r0[:, lag:] + r1[:, :-lag])
            if not e.any():
                continue
            v_e = step / (sgn * lag * dt)  # (N,)
            total += float((rho * e).sum(axis=1) @ (-np.tanh(v_e)))
    return total


def spatiotemporal_risk(
    path: np.ndarray,
    forecast: np.ndarray,
    v_t: float,
    grid: GridSpec,
    *,
    v_bar_min: float,
    dt: float,
    tau: int,
    peak_threshold: float,
    B: int,
    w_arr: float,
    w_dir: float,
) -> tuple[float, float, float, np.ndarray]:
    """J_risk = w_arr J_arr + w_dir J_dir for one path: ``(J_risk, J_arr, J_dir, k)``."""
    r = occupancy_profile(forecast, path, grid)
    k = arrival_index(cumulative_distance(path), v_t, v_bar_min, dt, tau)
    j_arr = arrival_time_cost(r, k)
    j_dir = directivity_cost(path, r, peak_threshold, B, dt)
    return w_arr * j_arr + w_dir * j_dir, j_arr, j_dir, k
