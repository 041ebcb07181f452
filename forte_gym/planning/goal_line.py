"""Local goal sampling on the goal line (Sec. V-A of the FORTE paper).

The goal line sits at the lookahead distance ``d_g = v_max * tau * dt`` along the reference
path pi_ref (here the straight line robot -> goal) and extends laterally across it. Its free
portions are split into segments, and local goals are sampled uniformly on each segment,
their number proportional to the segment length.

Frames and grid: everything is in the robot frame (x forward, y left), metres; the grid only
covers ``x >= 0``. A goal whose bearing exceeds ``max_goal_bearing`` (beside or behind the
robot) has its reference direction clamped to that bearing, so the line is always placed
where the grid can see; the local planner then turns the robot toward it. Line samples that
fall outside the grid count as not free.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from forte_gym.mapping.grid import GridSpec

__all__ = [
    "GoalLine",
    "lookahead_distance",
    "reference_direction",
    "build_goal_line",
    "split_free_segments",
    "apportion_goals",
    "sample_local_goals",
]


def lookahead_distance(v_max: float, tau: int, dt: float) -> float:
    """The paper's d_g = v_max * tau * dt (m): the farthest the robot can go in the horizon."""
    return float(v_max) * int(tau) * float(dt)


def reference_direction(goal: np.ndarray, max_goal_bearing: float) -> tuple[np.ndarray, float, bool]:
    """Unit direction of pi_ref (robot -> goal), its bearing (rad) and whether it was clamped.

    A goal at the robot (|goal| < 1 mm) gives the forward direction.
    """
    goal = np.asarray(goal, dtype=np.float64)[:2]
    if float(np.hypot(*goal)) < 1e-3:
        return np.array([1.0, 0.0]), 0.0, False
    bearing = math.atan2(goal[1], goal[0])
    clamped = abs(bearing) > max_goal_bearing
    b = float(np.clip(bearing, -max_goal_bearing, max_goal_bearing))
    return np.array([math.cos(b), math.sin(b)]), b, clamped


@dataclass(frozen=True)
class GoalLine:
    """The goal line of one planning cycle (robot frame, metres)."""

    center: np.ndarray  # (2,) where the line crosses pi_ref
    direction: np.ndarray  # (2,) unit direction of pi_ref
    normal: np.ndarray  # (2,) unit lateral direction (direction rotated +90 deg), the line's axis
    offsets: np.ndarray  # (P,) lateral coordinate s (m) of each sample along the line
    points: np.ndarray  # (P, 2) sample points center + s * normal
    cells: np.ndarray  # (P, 2) int grid cells of the samples (may be out of range)
    free: np.ndarray  # (P,) bool: in the grid and free on the inflated o_t
    segments: tuple[tuple[int, int], ...]  # free runs as [first, last] sample indices
    bearing_clamped: bool  # True when the goal lay beyond max_goal_bearing

    def segment_lengths(self, step: float) -> np.ndarray:
        """Length (m) of each free segment: samples in the run times the sample step."""
        return np.array([(b - a + 1) * step for a, b in self.segments], dtype=np.float64)


def split_free_segments(free: np.ndarray, min_samples: int = 1) -> tuple[tuple[int, int], ...]:
    """Maximal runs of True in ``free`` as (first, last) indices, keeping runs >= min_samples."""
    f = np.concatenate([[False], np.asarray(free, dtype=bool), [False]]).astype(np.int8)
    d = np.diff(f)
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return tuple((int(a), int(b)) for a, b in zip(starts, ends) if b - a + 1 >= min_samples)


def build_goal_line(
    goal: np.ndarray,
    free_grid: np.ndarray,
    grid: GridSpec,
    d_g: float,
    half_width: float,
    step: float,
    max_goal_bearing: float,
    min_segment_length: float = 0.0,
) -> GoalLine:
    """Place the goal line for ``goal`` (robot frame, m) and split it into free segments.

    The line crosses pi_ref at ``min(d_g, |goal|)`` (it never overshoots the goal) and spans
    ``[-half_width, half_width]`` laterally, sampled every ``step`` m; ``free_grid`` is the
    inflated o_t's free mask. Segments shorter than ``min_segment_length`` (m) are dropped.
    """
    u, _, clamped = reference_direction(goal, max_goal_bearing)
    dist = float(np.hypot(*np.asarray(goal, dtype=np.float64)[:2]))
    along = min(d_g, dist) if dist >= 1e-3 else d_g
    center = u * along
    normal = np.array([-u[1], u[0]])
    n = int(round(half_width / step))
    offsets = np.arange(-n, n + 1, dtype=np.float64) * step
    points = center[None, :] + offsets[:, None] * normal[None, :]
    cells = grid.point_to_cell(points)
    inb = grid.in_bounds(cells)
    free = np.zeros(len(points), dtype=bool)
    ci = np.clip(cells, 0, grid.size - 1)
    free[inb] = np.asarray(free_grid, dtype=bool)[ci[inb, 0], ci[inb, 1]]
    min_samples = max(1, int(math.ceil(min_segment_length / step - 1e-9)))
    return GoalLine(
        center=center,
        direction=u,
        normal=normal,
        offsets=offsets,
        points=points,
        cells=cells,
        free=free,
        segments=split_free_segments(free, min_samples),
        bearing_clamped=clamped,
    )


def apportion_goals(lengths: np.ndarray, n_goals: int, min_per_segment: int = 0) -> np.ndarray:
    """Number of goals per segment, proportional to length (largest-remainder rounding).

    The counts sum to ``n_goals`` unless ``min_per_segment`` raises short segments, which
    then adds goals rather than taking them from longer segments.
    """
    lengths = np.asarray(lengths, dtype=np.float64)
    if lengths.size == 0 or n_goals <= 0:
        return np.zeros(lengths.size, dtype=np.int64)
    quota = n_goals * lengths / lengths.sum()
    counts = np.floor(quota).astype(np.int64)
    short = n_goals - int(counts.sum())
    if short > 0:
        order = np.argsort(-(quota - counts), kind="stable")
        counts[order[:short]] += 1
    return np.maximum(counts, min_per_segment)


def sample_local_goals(
    line: GoalLine, n_goals: int, step: float, min_per_segment: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample local goals uniformly on each free segment, proportional to its length.

    Returns ``(points (G, 2) m, cells (G, 2) int, segment_id (G,))``. Goal ``k`` of ``n`` on a
    segment of samples ``[a, b]`` sits at sample ``a + floor((k + 1/2) * (b - a + 1) / n)``,
    i.e. at the centre of the k-th of n equal parts, snapped to a free line sample (so every
    goal is in free space). A segment never gets more goals than it has samples.
    """
    lengths = line.segment_lengths(step)
    counts = apportion_goals(lengths, n_goals, min_per_segment)
    idx, seg = [], []
    for s, ((a, b), c) in enumerate(zip(line.segments, counts)):
        m = b - a + 1
        c = int(min(c, m))
        if c <= 0:
            continue
        idx.append(a + np.floor((np.arange(c) + 0.5) * m / c).astype(np.int64))
        seg.append(np.full(c, s, dtype=np.int64))
    if not idx:
        return np.zeros((0, 2)), np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.int64)
    ii = np.concatenate(idx)
    return line.points[ii], line.cells[ii], np.concatenate(seg)
