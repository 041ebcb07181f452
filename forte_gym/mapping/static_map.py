"""Bayesian static map m_t from the tau aligned scans (paper Sec. IV-B; Thrun 2003).

Every cell of the grid in the prediction frame starts at the prior log-odds and receives,
scan by scan, the log-odds increment of the inverse sensor model:

* occupied (``logit(p_occ)``) if it holds an endpoint of that scan;
* free (``logit(p_free)``) if some beam of that scan traverses it, i.e. ray casting: a beam
  whose angle lies within the cell's angular extent as seen from the sensor and whose range
  reaches beyond the cell centre; the occupied update wins when a cell gets both
  (as in OctoMap). No-return beams count as free along their whole length
  (``no_return_is_free``), since nothing was hit within the maximum range;
* nothing otherwise (outside the field of view or behind the first hit).

The log-odds are clamped to ``[l_min, l_max]`` after every scan so that cells stay
responsive. Persistent structure accumulates occupied evidence, moving pedestrians are
overwritten by free evidence once beams pass through where they were.

Vectorization: the beams traversing a cell form a contiguous angular interval, so "some
beam reaches beyond r" is a range-maximum query over that interval, answered in O(1) per
(cell, scan) with a sparse table of the scan -- no per-beam Python loop and no per-sample
ray marching.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forte_gym.geometry import se2_relative, transform_points
from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.mapping.ogm import MAX_RANGE, default_angles, points_to_ogm, scan_to_points


@dataclass(frozen=True)
class StaticMapParams:
    """Inverse sensor model of the Bayesian static map (probabilities are per scan)."""

    p_occ: float = 0.7  # probability, occupied update for an endpoint cell
    p_free: float = 0.35  # probability, free update for a traversed cell
    p_prior: float = 0.5  # probability, prior of every cell
    p_min: float = 0.12  # probability, clamp of the log-odds from below
    p_max: float = 0.97  # probability, clamp of the log-odds from above
    threshold: float = 0.5  # probability above which the binary map is 1
    no_return_is_free: bool = True  # a no-return beam frees the cells along it

    def __post_init__(self) -> None:
        for name in ("p_occ", "p_free", "p_prior", "p_min", "p_max", "threshold"):
            v = getattr(self, name)
            if not 0.0 < v < 1.0:
                raise ValueError(f"StaticMapParams.{name} must be in (0, 1), got {v}")
        if not self.p_free < 0.5 < self.p_occ:
            raise ValueError("need p_free < 0.5 < p_occ")
        if not self.p_min < self.p_prior < self.p_max:
            raise ValueError("need p_min < p_prior < p_max")


DEFAULT_STATIC_MAP = StaticMapParams()

RECEDING_THRESHOLD = 0.85
"""A binary threshold that takes three consecutive hits without a free update (log-odds
3 logit(0.7) = 2.54 > logit(0.85) = 1.73 > 2 logit(0.7)), where the default 0.5 takes one.
The cells a walker moves into when it walks away from the sensor lie in its own shadow, so no
beam frees them before it arrives: at 0.5 its first hit makes them static, and the walker with
them (``static_params``; measured in ``docs/prediction.md``, "Walkers that walk away")."""


def static_params(threshold: float | None = None) -> StaticMapParams:
    """The static map's parameters with the binary ``threshold`` (None: the default's, 0.5)."""
    return DEFAULT_STATIC_MAP if threshold is None else StaticMapParams(threshold=float(threshold))


def _logit(p: float) -> float:
    return float(np.log(p / (1.0 - p)))


class _GridPolar:
    """Cached cell centres of a grid (flattened (H*W, 2))."""

    _cache: dict[GridSpec, np.ndarray] = {}

    @classmethod
    def centres(cls, grid: GridSpec) -> np.ndarray:
        if grid not in cls._cache:
            cls._cache[grid] = grid.cell_centers().reshape(-1, 2).astype(np.float32)
        return cls._cache[grid]


def _sparse_table_max(values: np.ndarray) -> np.ndarray:
    """(L, T, n) table with table[l, t, i] = max(values[t, i : i + 2**l]) (-inf past the end)."""
    t, n = values.shape
    levels = int(np.floor(np.log2(max(n, 1)))) + 1
    table = np.full((levels, t, n), -np.inf, dtype=values.dtype)
    table[0] = values
    for lv in range(1, levels):
        h = 1 << (lv - 1)
        table[lv, :, : n - h] = np.maximum(table[lv - 1, :, : n - h], table[lv - 1, :, h:])
    return table


_CHUNK = 2  # scans per vectorized block in traversed_cells


def traversed_cells(
    scans: np.ndarray,
    rel_poses: np.ndarray,
    grid: GridSpec = DEFAULT_GRID,
    angles: np.ndarray | None = None,
    max_range: float = MAX_RANGE,
    no_return_is_free: bool = True,
) -> np.ndarray:
    """(T, H, W) bool: cells of the target grid that some beam of scan t passes through.

    scans: (T, n) ranges in m; rel_poses: (T, 3) sensor poses expressed in the target frame.
    Beam angles must be uniformly spaced (the default ones are). A beam traverses a cell when
    its angle lies within the angular extent of the cell's circumscribed circle and its
    range reaches beyond the cell centre. Computed in float32 (errors << one cell).
    """
    scans = np.asarray(scans)
    t, n = scans.shape
    rel_poses = np.asarray(rel_poses, dtype=np.float64).reshape(t, 3)
    if t > _CHUNK:
        # chunks keep every temporary below ~64 KB; big temporaries cost page faults (mmap)
        return np.concatenate([
            traversed_cells(scans[k : k + _CHUNK], rel_poses[k : k + _CHUNK], grid, angles, max_range, no_return_is_free)
            for k in range(0, t, _CHUNK)
        ])
    ang = default_angles(n) if angles is None else np.asarray(angles, dtype=np.float64)
    a0, da = float(ang[0]), float((ang[-1] - ang[0]) / max(n - 1, 1))
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(scans) & (scans > 0)
        reach = np.where(ok, scans, max_range).astype(np.float32)
        if no_return_is_free:
            reach[reach >= max_range] = np.float32(1e6)
        else:
            reach[reach >= max_range] = 0.0
    table = _sparse_table_max(reach).reshape(-1)
    log2_lut = _log2_lut(n)

    rel = np.asarray(rel_poses, dtype=np.float64).reshape(t, 3)
    cen = _GridPolar.centres(grid)  # (C, 2) float32
    c = np.cos(rel[:, 2:3]).astype(np.float32)
    s = np.sin(rel[:, 2:3]).astype(np.float32)
    dx = cen[None, :, 0] - rel[:, 0:1].astype(np.float32)
    dy = cen[None, :, 1] - rel[:, 1:2].astype(np.float32)
    lx = c * dx + s * dy  # cell centre in the sensor frame
    ly = c * dy - s * dx
    r = np.sqrt(lx * lx + ly * ly)
    th = np.arctan2(ly, lx)
    half = np.arcsin(np.minimum(np.float32(1.0), np.float32(grid.resolution * np.sqrt(0.5)) / np.maximum(r, 1e-6)))
    th -= np.float32(a0)
    th *= np.float32(1.0 / da)
    half *= np.float32(1.0 / da)
    lo = np.ceil(th - half)
    hi = np.floor(th + half)
    seen = (hi >= 0) & (lo <= n - 1) & (hi >= lo)
    lo_c = np.clip(lo, 0, n - 1).astype(np.int32)
    hi_c = np.clip(hi, 0, n - 1).astype(np.int32)
    length = np.maximum(hi_c - lo_c + 1, 1)
    lv = np.take(log2_lut, length)
    base = lv * np.int32(t * n) + (np.arange(t, dtype=np.int32) * np.int32(n))[:, None]
    mx = np.maximum(np.take(table, base + lo_c), np.take(table, base + hi_c - np.left_shift(1, lv) + 1))
    return (seen & (mx > r)).reshape(t, grid.size, grid.size)


def _log2_lut(n: int) -> np.ndarray:
    """floor(log2(k)) for k = 0..n (k = 0 mapped to 0), int32."""
    lut = np.zeros(n + 1, dtype=np.int32)
    lut[1:] = np.floor(np.log2(np.arange(1, n + 1))).astype(np.int32)
    return lut


def static_map_from_updates(
    occupied: np.ndarray, free: np.ndarray, params: StaticMapParams = DEFAULT_STATIC_MAP
) -> tuple[np.ndarray, np.ndarray]:
    """Sequential clamped log-odds fusion of per-scan (T, H, W) occupied/free masks.

    Returns (probs (H, W) float32, binary (H, W) float32).
    """
    l_occ, l_free = _logit(params.p_occ), _logit(params.p_free)
    l0, lmin, lmax = _logit(params.p_prior), _logit(params.p_min), _logit(params.p_max)
    occ = np.asarray(occupied, dtype=bool)
    inc = np.where(occ, l_occ, np.where(np.asarray(free, dtype=bool), l_free, 0.0))
    logodds = np.full(inc.shape[1:], l0)
    for k in range(inc.shape[0]):
        logodds = np.clip(logodds + inc[k], lmin, lmax)
    probs = (1.0 / (1.0 + np.exp(-logodds))).astype(np.float32)
    return probs, (probs > params.threshold).astype(np.float32)


def static_map_from_aligned(
    scans: np.ndarray,
    rel_poses: np.ndarray,
    hits: np.ndarray,
    params: StaticMapParams = DEFAULT_STATIC_MAP,
    grid: GridSpec = DEFAULT_GRID,
    angles: np.ndarray | None = None,
    max_range: float = MAX_RANGE,
) -> tuple[np.ndarray, np.ndarray]:
    """Static map from scans (T, n), sensor poses in the target frame (T, 3) and the aligned
    endpoint grids ``hits`` (T, H, W) (what ``align_scans`` returns); shares work with the pipeline.
    ``angles`` / ``max_range``: the sensor's beam angles (rad) and no-return range (m)."""
    free = traversed_cells(scans, rel_poses, grid, angles, max_range, params.no_return_is_free)
    return static_map_from_updates(hits > 0.5, free, params)


def bayesian_static_map(
    scans: np.ndarray,
    poses: np.ndarray,
    frame_pose: np.ndarray,
    params: StaticMapParams = DEFAULT_STATIC_MAP,
    grid: GridSpec = DEFAULT_GRID,
    angles: np.ndarray | None = None,
    max_range: float = MAX_RANGE,
) -> tuple[np.ndarray, np.ndarray]:
    """Bayesian static map in ``frame_pose`` from scans (T, n) taken at world poses (T, 3).

    Returns (probs (H, W) float32 in [p_min, p_max], binary (H, W) float32 = probs > threshold).
    """
    scans = np.asarray(scans, dtype=np.float64).reshape(-1, np.shape(scans)[-1])
    rel = se2_relative(np.asarray(frame_pose, dtype=np.float64), np.asarray(poses).reshape(-1, 3))
    pts = transform_points(rel, scan_to_points(scans, angles, max_range))
    return static_map_from_aligned(scans, rel, points_to_ogm(pts, grid), params, grid, angles, max_range)
