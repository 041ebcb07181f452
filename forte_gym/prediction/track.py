"""Constant-velocity object tracks on aligned OGMs (cv-track): a no-learning motion forecast.

cv-flow (:mod:`forte_gym.prediction.simple`) reads a velocity per cell by nearest-cell matching
over a few steps, which is noisy on LiDAR arcs. cv-track reads it per *object* instead:

1. the dynamic cells of each aligned past OGM o_{t-j} are its occupied cells outside the static
   map's binary mask m_t;
2. they are grouped into blobs (8-connected after a one-cell dilation, so the gaps inside one
   pedestrian's arc close);
3. every blob of o_t is followed back through the past frames by nearest centroid inside a gate
   (wide for the first step, around the constant-velocity prediction afterwards);
4. a least-squares line through the track's centroids (at least ``min_track`` of them) gives its
   velocity in cells per step, capped at ``max_speed``;
5. layer k holds the static cells of o_t and every blob shifted by k times its velocity.

All OGMs are in the one prediction frame F^_{t+1}, so walls stay still and only what moves in
the world moves in the forecast. Deterministic. Blobs first seen at t (no track) stay put.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.mapping.static_map import static_params
from forte_gym.prediction.simple import ForteInputsPredictor
from forte_gym.spec import CONTROL_DT

__all__ = ["TrackParams", "dynamic_blobs", "blob_velocity", "track_forecast", "ConstantVelocityTrackPredictor"]

_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class TrackParams:
    """Tracking settings in grid cells and control steps (see the module docstring)."""

    max_speed_cells: float = 1.8  # cap on a blob's speed, cells per step (1.8 m/s at 0.1 m, 0.1 s)
    gate_cells: float = 2.5  # association gate around the constant-velocity prediction
    fit_frames: int = 6  # frames of the track the velocity is fitted over (t and 5 before)
    min_track: int = 3  # fewer associated frames than this: the blob stays put

    def __post_init__(self) -> None:
        if not (self.max_speed_cells > 0 and self.gate_cells > 0):
            raise ValueError("max_speed_cells and gate_cells must be > 0")
        if self.fit_frames < 2 or self.min_track < 2:
            raise ValueError("fit_frames and min_track must be >= 2")


def dynamic_blobs(ogm: np.ndarray, static: np.ndarray) -> list[np.ndarray]:
    """Occupied cells of ``ogm`` outside ``static`` (both (H, W) bool), grouped into blobs:
    a list of (n_i, 2) int arrays of (row, col)."""
    dyn = ogm & ~static
    if not dyn.any():
        return []
    lab, n = ndimage.label(ndimage.binary_dilation(dyn, _EIGHT), structure=_EIGHT)
    lab = np.where(dyn, lab, 0)
    cells = np.argwhere(lab)
    order = np.argsort(lab[cells[:, 0], cells[:, 1]], kind="stable")
    cells = cells[order]
    counts = np.bincount(lab[cells[:, 0], cells[:, 1]], minlength=n + 1)[1:]
    return [c for c in np.split(cells, np.cumsum(counts)[:-1]) if len(c)]


def blob_velocity(centroids: list[np.ndarray], start: np.ndarray, params: TrackParams) -> np.ndarray:
    """Velocity (2,) in cells per step of the blob whose centroid in the last frame is ``start``.

    ``centroids[j]`` is the (m_j, 2) centroid array of frame j (oldest first; the last is t).
    Zero when the track holds fewer than ``params.min_track`` frames.
    """
    last = len(centroids) - 1
    times, pos = [float(last)], [np.asarray(start, dtype=np.float64)]
    v = None
    for j in range(last - 1, max(-1, last - params.fit_frames), -1):
        cand = centroids[j]
        if len(cand) == 0:
            break
        gap = times[-1] - j
        if v is None:  # first step back: anything a walker can cover
            expect, gate = pos[-1], params.gate_cells + params.max_speed_cells * gap
        else:
            expect, gate = pos[-1] - v * gap, params.gate_cells
        d = np.hypot(cand[:, 0] - expect[0], cand[:, 1] - expect[1])
        i = int(np.argmin(d))
        if d[i] > gate:
            break
        times.append(float(j))
        pos.append(cand[i])
        t = np.asarray(times)
        p = np.asarray(pos)
        tc = t - t.mean()
        v = (tc[:, None] * (p - p.mean(0))).sum(0) / (tc * tc).sum()  # least-squares slope
    if v is None or len(times) < params.min_track:
        return np.zeros(2)
    speed = float(np.hypot(v[0], v[1]))
    return v * (params.max_speed_cells / speed) if speed > params.max_speed_cells else v


def track_forecast(past_ogm: np.ndarray, static: np.ndarray, tau: int = 10,
                   params: TrackParams = TrackParams()) -> np.ndarray:
    """Aligned past OGMs (T, H, W), oldest first, and the static mask (H, W) -> (tau, H, W)
    float32 forecast of layers t+1..t+tau (module docstring)."""
    past = np.asarray(past_ogm) >= 0.5
    st = np.asarray(static) >= 0.5
    h, w = st.shape
    out = np.broadcast_to(past[-1] & st, (tau, h, w)).copy()
    blobs = [dynamic_blobs(o, st) for o in past[-params.fit_frames:]]  # the frames a track can reach
    centroids = [np.array([b.mean(0) for b in bs]).reshape(-1, 2) for bs in blobs]
    ks = np.arange(1, tau + 1, dtype=np.float64)
    for cells, c0 in zip(blobs[-1], centroids[-1]):
        v = blob_velocity(centroids, c0, params)
        moved = np.rint(cells[None, :, :] + ks[:, None, None] * v[None, None, :]).astype(np.int64)
        layer = np.broadcast_to(np.arange(tau)[:, None], moved.shape[:2])
        ok = (moved[..., 0] >= 0) & (moved[..., 0] < h) & (moved[..., 1] >= 0) & (moved[..., 1] < w)
        out[layer[ok], moved[..., 0][ok], moved[..., 1][ok]] = True
    return out.astype(np.float32)


class ConstantVelocityTrackPredictor(ForteInputsPredictor):
    """cv-track: blobs of non-static occupancy tracked over the aligned past and moved on at
    their fitted constant velocity (module docstring); a no-learning baseline, deterministic.

    ``max_speed`` is in m/s; the other settings are :class:`TrackParams`'. ``static_threshold``:
    the static map's binary threshold (None: 0.5; ``RECEDING_THRESHOLD`` keeps walkers that walk
    away from the sensor out of the static mask, :mod:`forte_gym.mapping.static_map`).
    """

    name = "cv-track"

    def __init__(self, tau: int = 10, grid: GridSpec = DEFAULT_GRID, max_speed: float = 1.8,
                 gate_cells: float = 2.5, fit_frames: int = 6, min_track: int = 3,
                 static_threshold: float | None = None) -> None:
        self.tau, self.grid, self.max_speed = int(tau), grid, float(max_speed)
        self.static_map = static_params(static_threshold)
        self._kw = dict(gate_cells=gate_cells, fit_frames=fit_frames, min_track=min_track)

    def params(self, dt: float = CONTROL_DT) -> TrackParams:
        return TrackParams(max_speed_cells=self.max_speed * dt / self.grid.resolution, **self._kw)

    def forecast_from_inputs(self, past_ogm: np.ndarray, static_binary: np.ndarray, dt: float = CONTROL_DT) -> np.ndarray:
        """Aligned (T, H, W) past OGMs + (H, W) static mask -> (tau, H, W) float32 forecast."""
        return track_forecast(past_ogm, static_binary, self.tau, self.params(dt))
