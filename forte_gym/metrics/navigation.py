"""Navigation metrics of one episode and of a set of episodes (paper Sec. VI-C, Table I).

Per episode, from the robot's true positions and the pedestrians' states sampled once per
control step (after each env step, as ``info["robot_pose"]`` / ``info["privileged_humans"]``):

* **path length** (m): the length of the polyline through the robot's positions.
* **distances** (m) are surface to surface, like the env's ``info["min_dist_pedestrian"]``:
  centre distance minus the robot's radius minus the pedestrian's (or the pillar's) radius;
  for a wall segment, the distance from the robot's centre to the segment minus its radius.
* **personal space**: a pedestrian's personal space is everything within
  ``PERSONAL_SPACE_RADIUS`` = 0.5 m of the pedestrian's surface; the robot *intrudes* while
  its surface is inside it, i.e. while the surface-to-surface distance to some pedestrian is
  below 0.5 m (strictly). Time inside = dt x the number of samples inside; an *intrusion* is
  one entry (a sample inside whose predecessor was outside; an episode starting inside
  counts one).

Over a set of episodes: the Wilson score interval of a success rate, and the per-stage
compute-time statistics of a policy's control cycles.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from forte_gym.sim.world import closest_points_on_segments

PERSONAL_SPACE_RADIUS = 0.5  # m, surface-to-surface distance below which the robot intrudes
Z_95 = 1.959963984540054  # standard normal quantile of 0.975

__all__ = ["PERSONAL_SPACE_RADIUS", "path_length", "pedestrian_distances", "static_distances",
           "time_inside", "count_entries", "wilson_interval", "stage_time_stats"]


def path_length(xy: np.ndarray) -> float:
    """Length (m) of the polyline through the points ``xy`` (T, 2) in m; 0 for T < 2."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())


def pedestrian_distances(xy: np.ndarray, humans: np.ndarray, robot_radius: float) -> np.ndarray:
    """Surface-to-surface distance (m) from the robot to its nearest pedestrian per sample.

    ``xy`` (T, 2) robot centres in m; ``humans`` (T, N, 5) pedestrian states
    (x, y, vx, vy, radius) in m, m/s, m; ``robot_radius`` in m. Returns (T,); inf where N = 0.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    humans = np.asarray(humans, dtype=np.float64).reshape(len(xy), -1, 5)
    if humans.shape[1] == 0:
        return np.full(len(xy), np.inf)
    centre = np.linalg.norm(humans[:, :, :2] - xy[:, None, :], axis=-1)
    return (centre - humans[:, :, 4]).min(axis=1) - robot_radius


def static_distances(xy: np.ndarray, segments: np.ndarray, circles: np.ndarray, robot_radius: float) -> np.ndarray:
    """Surface-to-surface distance (m) from the robot to the nearest static obstacle per sample.

    ``xy`` (T, 2) robot centres; ``segments`` (S, 4) walls (x0, y0, x1, y1); ``circles``
    (P, 3) pillars (x, y, radius); all in m. Returns (T,); inf where there is no obstacle.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    circles = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    d = np.full(len(xy), np.inf)
    if len(segments):
        d = np.minimum(d, closest_points_on_segments(xy, segments)[1].min(axis=1))
    if len(circles):
        centre = np.linalg.norm(xy[:, None, :] - circles[None, :, :2], axis=-1)
        d = np.minimum(d, (centre - circles[None, :, 2]).min(axis=1))
    return d - robot_radius


def time_inside(distances: np.ndarray, dt: float, radius: float = PERSONAL_SPACE_RADIUS) -> float:
    """Time (s) spent with ``distances`` (T,) in m below ``radius`` (m): dt (s) x samples inside."""
    return float(dt * np.count_nonzero(np.asarray(distances) < radius))


def count_entries(distances: np.ndarray, radius: float = PERSONAL_SPACE_RADIUS) -> int:
    """Number of entries into ``distances < radius`` (m): outside-to-inside transitions, plus
    one when the first sample is already inside."""
    inside = np.asarray(distances) < radius
    if inside.size == 0:
        return 0
    return int(inside[0]) + int(np.count_nonzero(inside[1:] & ~inside[:-1]))


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval (fractions in [0, 1]) of a success rate ``successes / n``.

    centre = (p + z^2 / 2n) / (1 + z^2 / n), half-width = z / (1 + z^2 / n) *
    sqrt(p (1 - p) / n + z^2 / 4n^2); ``z`` = 1.96 gives the 95 % interval. n = 0 gives (0, 1).
    """
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def stage_time_stats(timings: Sequence[Mapping[str, float]], stages: Sequence[str]) -> dict[str, dict[str, float]]:
    """Per stage: ``median``, ``mean`` and ``p95`` (ms) of the per-cycle wall times ``timings``
    (dicts of seconds, e.g. ``FortePolicy.timings``). A stage no cycle records is left out."""
    out: dict[str, dict[str, float]] = {}
    for s in stages:
        ms = 1e3 * np.array([t[s] for t in timings if s in t], dtype=np.float64)
        if ms.size:
            out[s] = {"median": float(np.median(ms)), "mean": float(ms.mean()), "p95": float(np.percentile(ms, 95))}
    return out
