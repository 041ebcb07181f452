"""The topology-driven spatiotemporal risk-aware (TSR) guidance planner (Sec. V).

One cycle, given o_t (inflated by the robot radius), the forecast o~_{t+1:t+tau} in the
current robot frame, the robot's speed v_t, the goal (robot frame; pi_ref is the straight
line robot -> goal) and the previous guidance path (already expressed in the current robot
frame by the caller):

1. local goal sampling on the goal line (:func:`local_goals`, :mod:`.goal_line`);
2. the previous path pi_prev pruned and extended to the nearest local goal, pi_prev*
   (:func:`prune_previous_path`, :func:`extend_previous_path`), and its J_risk;
3. candidate guidance paths: one Dijkstra from the robot gives the shortest grid path to
   every local goal (:func:`candidate_paths`); approximate topology classes by ray casting
   (:func:`topology_classes`, :mod:`.topology`), one representative per class
   (``TSRPlanner._representatives``);
4. spatiotemporal risk J_risk = w_arr J_arr + w_dir J_dir of each representative
   (arrival-time and directivity costs, :mod:`.risk`);
5. path selection with hysteresis (:func:`select_guidance_path`).

Options beyond the paper's text (defaults keep the literal reading; the FORTE variants set
them, see ``policies.forte.FORTE_TSR``): ``risk_inflation`` (J_risk read on the forecast
max-filtered over a disc, :func:`dilate_forecast`), ``shortcut_paths`` (string-pulled grid
paths, :func:`shortcut_cells`) and ``representative="min_risk"`` (the paper keeps "one
representative per class" without saying which; this scores a class by its least risky
member instead of its shortest one).

Defined results for the corner cases (``TSRResult.status``):

* ``"reuse"`` / ``"same_class"`` / ``"argmin"``: the paper's three selection outcomes;
* ``"fallback"``: no local goal is reachable (the goal line has no free segment, or every
  segment is cut off); the path leads to the reachable cell closest to the goal line centre;
* ``"no_path"``: nothing is reachable from the robot's cell; the path is the robot's
  position alone, and the local planner is expected to run its recovery behaviour.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix

from forte_gym.config import from_kwargs
from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.planning.forecast import planner_forecast
from forte_gym.planning.goal_line import (
    GoalLine,
    build_goal_line,
    lookahead_distance,
    sample_local_goals,
)
from forte_gym.planning.grid_search import (
    astar,
    build_search_graph,
    dijkstra_from,
    extract_path,
    inflate_obstacles,
)
from forte_gym.planning.risk import spatiotemporal_risk
from forte_gym.planning.topology import (
    cast_rays,
    group_by_topology,
    path_masks,
    sample_occupied_cells,
    separation_matrix,
)
from forte_gym.spec import CONTROL_DT, DEFAULT_ROBOT

__all__ = [
    "TSRParams",
    "Candidate",
    "TSRResult",
    "TSRPlanner",
    "select_guidance_path",
    "prune_previous_path",
    "as_forecast",
    "dilate_forecast",
    "shortcut_cells",
    "SearchSpace",
    "PreviousPath",
    "TopologyClasses",
    "risk_forecast",
    "search_space",
    "local_goals",
    "extend_previous_path",
    "candidate_paths",
    "topology_classes",
    "least_risky_members",
    "class_of_previous_path",
]


@dataclass(frozen=True)
class TSRParams:
    """Parameters of the TSR planner (names follow Sec. V of the paper)."""

    tau: int = 10  # forecast horizon (layers)
    dt: float = CONTROL_DT  # s, forecast step Delta t
    v_max: float = DEFAULT_ROBOT.v_max  # m/s, robot's maximum translational speed (d_g rule)
    d_g: float | None = None  # m, goal-line lookahead; None -> v_max * tau * dt (paper)
    goal_line_half_width: float = 1.5  # m, lateral extent of the goal line on each side of pi_ref
    goal_line_step: float = 0.05  # m, spacing of the goal line samples
    min_segment_length: float = 0.1  # m, free segments shorter than this are dropped
    n_local_goals: int = 12  # local goals over all segments (proportional to length)
    min_goals_per_segment: int = 1  # so that a narrow gap still yields a candidate
    max_goal_bearing: float = 1.3962634  # rad (80 deg); goals beyond it are clamped to it
    finish_at_goal: bool = True  # goal within d_g: continue the chosen path along the line to it
    robot_radius: float = DEFAULT_ROBOT.radius  # m, inflation of o_t for feasibility
    occupancy_threshold: float = 0.5  # o_t cells >= this are occupied
    path_clearance_weight: float = 1.0  # -, Nav2-style extra edge cost near obstacles (0: pure length)
    path_clearance_range: float = 0.4  # m, clearance below which that extra cost applies
    n_occupied_samples: int = 64  # |O_s|, occupied cells sampled for the topology check
    v_bar_min: float = 0.2  # m/s, floor of the arrival-time speed v_bar = max(v_t, v_bar_min)
    peak_threshold: float = 0.3  # occupancy a peak must exceed
    B: int = 3  # temporal window (layers) of directivity edges
    w_arr: float = 1.0  # weight of J_arr
    w_dir: float = 1.0  # weight of J_dir
    eta: float = 1.0  # risk threshold of the hysteresis
    risk_inflation: float = 0.0  # m, forecast grey-dilated by a disc of this radius before J_risk
    shortcut_paths: bool = False  # string-pull each grid path (line of sight on inflated o_t)
    representative: str = "shortest"  # class representative: "shortest" member or "min_risk" member
    always_generate_candidates: bool = False  # also build candidates when pi_prev* is reused (drawing)
    seed: int = 0  # seed of the O_s sampler (one Generator per planner)
    grid: GridSpec = DEFAULT_GRID

    def __post_init__(self) -> None:
        pos = ("dt", "v_max", "goal_line_half_width", "goal_line_step", "v_bar_min", "robot_radius")
        for name in pos:
            if not getattr(self, name) > 0:
                raise ValueError(f"TSRParams.{name} must be > 0, got {getattr(self, name)}")
        if self.tau < 1 or self.B < 1 or self.n_local_goals < 1 or self.n_occupied_samples < 0:
            raise ValueError("TSRParams: tau, B, n_local_goals must be >= 1, n_occupied_samples >= 0")
        if self.representative not in ("shortest", "min_risk"):
            raise ValueError(f"TSRParams.representative must be 'shortest' or 'min_risk', got {self.representative!r}")
        if self.d_g is not None and not self.d_g > 0:
            raise ValueError(f"TSRParams.d_g must be > 0 or None, got {self.d_g}")

    @classmethod
    def from_kwargs(cls, **kwargs) -> TSRParams:
        """Strict construction: a misspelt key raises :class:`forte_gym.config.ConfigError`."""
        return from_kwargs(cls, **kwargs)

    @property
    def lookahead(self) -> float:
        """d_g in metres."""
        return self.d_g if self.d_g is not None else lookahead_distance(self.v_max, self.tau, self.dt)


@dataclass
class Candidate:
    """One grid path to a local goal."""

    goal_index: int  # index into TSRResult.local_goals
    cells: np.ndarray  # (n, 2) int grid cells, robot cell first
    path: np.ndarray  # (n, 2) robot-frame points (m), p^0 = (0, 0)
    length: float  # m, geometric length
    topology_class: int  # approximate topology class
    is_representative: bool
    J_arr: float = np.nan  # only evaluated for representatives
    J_dir: float = np.nan
    J_risk: float = np.nan
    arrival_index: np.ndarray | None = None  # k^j per point


@dataclass
class TSRResult:
    """Everything one TSR cycle computed (robot frame, metres)."""

    path: np.ndarray  # (n, 2) chosen guidance path pi*, p^0 = (0, 0)
    status: str  # reuse | same_class | argmin | fallback | no_path
    J_risk: float  # risk of pi* (nan for fallback / no_path)
    goal_line: GoalLine | None
    local_goals: np.ndarray  # (G, 2) m
    candidates: list[Candidate]  # every path found (representatives carry costs)
    chosen: int  # index into candidates, -1 when pi_prev* was reused or no candidate
    chosen_class: int  # topology class of pi*, -1 if unknown
    prev_extended: np.ndarray | None  # pi_prev* (pruned + extended previous path) or None
    prev_J_risk: float  # J_risk(pi_prev*), nan if none
    prev_class: int  # class of pi_prev among the candidates, -1 if none / not computed
    blocked: np.ndarray  # (H, W) bool inflated o_t
    sampled_occupied: np.ndarray  # (K, 2) int cells O_s used by the topology check
    timings: dict[str, float] = field(default_factory=dict)  # s per stage

    @property
    def representatives(self) -> list[Candidate]:
        return [c for c in self.candidates if c.is_representative]


def select_guidance_path(
    risks: np.ndarray, prev_risk: float | None, prev_class_rep: int | None, eta: float
) -> tuple[int, str]:
    """The paper's selection rule; returns ``(index, mode)``.

    ``risks`` are J_risk of the representatives, ``prev_risk`` J_risk(pi_prev*) (None if no
    previous path), ``prev_class_rep`` the index of the representative pi_h in pi_prev's
    class (None if none). Modes: ``"reuse"`` (index -1) when J_risk(pi_prev*) <= eta; else
    ``"same_class"`` when J_risk(pi_h) <= eta; else ``"argmin"`` (index -1 if no candidates).
    """
    if prev_risk is not None and np.isfinite(prev_risk) and prev_risk <= eta:
        return -1, "reuse"
    risks = np.asarray(risks, dtype=np.float64)
    if prev_class_rep is not None and 0 <= prev_class_rep < len(risks) and risks[prev_class_rep] <= eta:
        return int(prev_class_rep), "same_class"
    if len(risks) == 0:
        return -1, "argmin"
    return int(np.argmin(risks)), "argmin"


def prune_previous_path(prev_path: np.ndarray, line: GoalLine) -> np.ndarray | None:
    """Drop the part of pi_prev already passed and the part beyond the current goal line.

    Keeps the points from the one closest to the robot onward, up to the last point whose
    projection on pi_ref does not pass the goal line, and puts the robot (0, 0) first.
    Returns None when nothing is left.
    """
    prev = np.asarray(prev_path, dtype=np.float64).reshape(-1, 2)
    if len(prev) < 2:
        return None
    i0 = int(np.argmin(np.hypot(prev[:, 0], prev[:, 1])))
    rest = prev[i0:]
    # the closest point is typically the previous cycle's p^0, now just *behind* the robot
    # (x < 0, off the grid, which covers x >= 0 only): drop such leading points, so that the
    # pruned path starts at the robot and stays on the grid (otherwise pi_prev* is never
    # evaluated and the hysteresis never acts)
    behind = rest[:, 0] < 0.0
    if behind.any() and not behind.all():
        rest = rest[int(np.argmin(behind)):]
    along = rest @ line.direction
    beyond = np.flatnonzero(along > float(line.center @ line.direction) + 1e-9)
    if len(beyond):
        rest = rest[: beyond[0]]
    if len(rest) == 0:
        return None
    if np.hypot(*rest[0]) > 1e-9:
        rest = np.vstack([[0.0, 0.0], rest])
    return rest


def as_forecast(forecast: np.ndarray, tau: int) -> np.ndarray:
    """The first ``tau`` layers of a (>= tau, H, W) forecast (float64 probabilities)."""
    f = planner_forecast(forecast)
    if f.shape[0] < tau:
        raise ValueError(f"forecast must have at least tau={tau} layers, got shape {np.shape(forecast)}")
    return f[:tau]


def dilate_forecast(forecast: np.ndarray, radius: float, resolution: float) -> np.ndarray:
    """Grey dilation (max filter) of each forecast layer by the disc footprint of ``radius``.

    J_risk reads o~_k at single path points; a LiDAR-style forecast marks only the thin arc
    of each pedestrian's visible surface, which a 0.1 m path mostly slips between. Reading
    the maximum over the robot's footprint (plus a margin) makes the risk of a path the
    occupancy the robot would *touch* there, as Nav2's footprint costs do.
    """
    from forte_gym.planning.collision import disk_footprint

    fp = disk_footprint(radius, resolution)
    from scipy import ndimage

    return ndimage.grey_dilation(np.asarray(forecast, dtype=np.float64), footprint=fp[None])


def shortcut_cells(cells: np.ndarray, free: np.ndarray, step: float = 0.5) -> np.ndarray:
    """String-pull an 8-connected grid path: greedy line-of-sight shortcuts on ``free``.

    The 8-connected metric has many equally short paths and Dijkstra returns one that runs
    straight first and turns diagonally late; the any-angle shortest path (what a robot would
    follow) heads for the goal from the start. From each kept cell the farthest later cell in
    free line of sight (segment sampled every ``step`` cells) is kept, and the result is
    re-rasterised at half-cell spacing, so consecutive cells stay 8-neighbours. Returns
    (n, 2) int cells, first and last cells unchanged.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(cells) <= 2:
        return cells
    size = free.shape[0]
    keep = [0]
    i = 0
    n = len(cells)
    while i < n - 1:
        js = np.arange(i + 1, n)
        d = cells[js] - cells[i]
        m = int(np.ceil(np.abs(d).max() / step)) + 1
        t = np.linspace(0.0, 1.0, m)
        pts = cells[i][None, None, :] + t[None, :, None] * d[:, None, :]  # (J, m, 2)
        ij = np.clip(np.rint(pts).astype(np.int64), 0, size - 1)
        vis = free[ij[..., 0], ij[..., 1]].all(axis=1)
        vis[0] = True  # the next cell is always reachable
        j = int(js[np.flatnonzero(vis).max()])
        keep.append(j)
        i = j
    out = [cells[keep[0]]]
    for a, b in zip(keep[:-1], keep[1:]):
        d = cells[b] - cells[a]
        m = max(int(np.ceil(np.abs(d).max() * 2)), 1)
        seg = np.rint(cells[a][None] + np.linspace(0.0, 1.0, m + 1)[1:, None] * d[None]).astype(np.int64)
        out.extend(seg)
    out = np.asarray(out)
    dup = np.concatenate([[False], (np.diff(out, axis=0) == 0).all(axis=1)])
    return out[~dup]


def _cells_to_path(cells: np.ndarray, grid: GridSpec) -> np.ndarray:
    pts = grid.cell_to_point(cells)
    pts[0] = 0.0  # p^0 is the robot itself
    return pts


def _path_length(path: np.ndarray) -> float:
    return float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0


def _flat(cells: np.ndarray, size: int) -> np.ndarray:
    """Flat node index (row * size + col) of (..., 2) int cells in the search graph."""
    return cells[..., 0] * size + cells[..., 1]


@dataclass(frozen=True)
class SearchSpace:
    """o_t as the path search sees it (robot frame grid)."""

    occupied: np.ndarray  # (H, W) bool, o_t >= occupancy_threshold
    blocked: np.ndarray  # (H, W) bool, occupied inflated by the robot radius; robot cell free
    graph: csr_matrix  # 8-connected search graph over the free cells (edge costs in m)
    start: int  # flat index of the robot's cell
    grid: GridSpec

    @property
    def free(self) -> np.ndarray:
        return ~self.blocked


@dataclass(frozen=True)
class PreviousPath:
    """pi_prev in the current cycle: pi_prev* (pruned + extended) and its J_risk."""

    path: np.ndarray | None  # (n, 2) m pi_prev*, None when it could not be built
    cells: np.ndarray | None  # (n, 2) int cells of pi_prev* (else of pruned pi_prev) for the class lookup
    J_risk: float  # J_risk(pi_prev*), nan without pi_prev*


NO_PREVIOUS_PATH = PreviousPath(None, None, np.nan)


@dataclass(frozen=True)
class TopologyClasses:
    """Approximate topology classes of the candidate paths (and of pi_prev, if known)."""

    labels: np.ndarray  # (n,) int class of each candidate
    shortest: list[int]  # per class, its shortest candidate (class c: shortest[c])
    order: np.ndarray  # (n,) candidate indices by increasing length (stable)
    separated: np.ndarray  # (n [+1], n [+1]) bool; the last row / column is pi_prev when given
    sampled: np.ndarray  # (K, 2) int occupied cells O_s the rays were cast from


def risk_forecast(forecast: np.ndarray, p: TSRParams) -> np.ndarray:
    """The forecast J_risk reads: (tau, H, W) probabilities, dilated by ``risk_inflation`` (m)."""
    fc = as_forecast(forecast, p.tau)
    if p.risk_inflation > 0:
        fc = dilate_forecast(fc, p.risk_inflation, p.grid.resolution)
    return fc


def search_space(o_t: np.ndarray, p: TSRParams) -> SearchSpace:
    """Threshold o_t, inflate it by the robot radius and build the search graph on the rest."""
    g = p.grid
    occupied = np.asarray(o_t) >= p.occupancy_threshold
    blocked, clearance = inflate_obstacles(occupied, p.robot_radius, g.resolution)
    si, sj = g.robot_cell
    blocked[si, sj] = False  # the robot's own cell is where every path starts
    graph = build_search_graph(~blocked, g.resolution, clearance, p.path_clearance_weight, p.path_clearance_range)
    return SearchSpace(occupied, blocked, graph, int(si * g.size + sj), g)


def local_goals(goal: np.ndarray, free: np.ndarray, p: TSRParams) -> tuple[GoalLine, np.ndarray, np.ndarray]:
    """Local goal sampling (Sec. V-A): the goal line at d_g along pi_ref, split into free
    segments, and local goals on them; returns ``(line, goals (G, 2) m, goal cells (G, 2))``."""
    line = build_goal_line(
        goal, free, p.grid, p.lookahead, p.goal_line_half_width, p.goal_line_step,
        p.max_goal_bearing, p.min_segment_length,
    )
    goals, goal_cells, _ = sample_local_goals(line, p.n_local_goals, p.goal_line_step, p.min_goals_per_segment)
    return line, goals, goal_cells


def extend_previous_path(
    pruned: np.ndarray, goals: np.ndarray, goal_cells: np.ndarray, space: SearchSpace
) -> tuple[np.ndarray, np.ndarray] | None:
    """pi_prev* (Sec. V-D): the pruned pi_prev (m, robot first) extended by A* from its end
    to the nearest current local goal. Returns ``(points (n, 2) m, cells (n, 2))``, or None
    when pruned pi_prev leaves the grid or the free space, or the goal is unreachable."""
    g = space.grid
    pc = g.point_to_cell(pruned)
    pc[0] = g.robot_cell
    ci = np.clip(pc, 0, g.size - 1)
    if not (bool(np.all(g.in_bounds(pc))) and bool(np.all(space.free[ci[:, 0], ci[:, 1]]))):
        return None
    gi = int(np.argmin(np.hypot(*(goals - pruned[-1]).T)))
    ext = astar(space.graph, int(_flat(pc[-1], g.size)), int(_flat(goal_cells[gi], g.size)), g.size, g.resolution)
    if ext is None:
        return None
    return np.vstack([pruned, g.cell_to_point(ext[1:])]), np.vstack([pc, ext[1:]])


def candidate_paths(space: SearchSpace, goal_cells: np.ndarray, shortcut: bool) -> list[Candidate]:
    """Candidate guidance paths (Sec. V-B): one Dijkstra from the robot gives the shortest
    grid path to every reachable local goal (optionally string-pulled, :func:`shortcut_cells`).
    Classes and representatives are not assigned yet."""
    g = space.grid
    dist, pred = dijkstra_from(space.graph, space.start)
    candidates = []
    for gidx, fg in enumerate(_flat(goal_cells, g.size)):
        if not np.isfinite(dist[fg]):
            continue
        cells = extract_path(pred, space.start, int(fg), g.size)
        if cells is None:
            continue
        if shortcut:
            cells = shortcut_cells(cells, space.free)
        path = _cells_to_path(cells, g)
        candidates.append(Candidate(gidx, cells, path, _path_length(path), -1, False))
    return candidates


def topology_classes(
    candidates: list[Candidate], prev_cells: np.ndarray | None, space: SearchSpace, line: GoalLine,
    n_samples: int, rng: np.random.Generator,
) -> TopologyClasses:
    """Approximate topology classes (Sec. V-B): rays cast both ways along the goal line from
    ``n_samples`` sampled occupied cells; two paths whose rays from some cell first hit
    different paths are separated; candidates are grouped greedily, shortest first. pi_prev's
    cells (if given) take part in the ray casting so that its class can be looked up."""
    paths = [c.cells for c in candidates] + ([] if prev_cells is None else [prev_cells])
    order = np.argsort([c.length for c in candidates], kind="stable")
    size = space.grid.size
    sampled = sample_occupied_cells(space.occupied, n_samples, rng)
    separated = separation_matrix(*cast_rays(path_masks(paths, size), sampled, line.normal, size))
    n = len(candidates)
    labels, shortest = group_by_topology(separated[:n, :n], order)
    return TopologyClasses(labels, shortest, order, separated, sampled)


def least_risky_members(classes: TopologyClasses, risks: np.ndarray) -> list[int]:
    """Per class, the member of least J_risk (ties: the shortest): ``representative="min_risk"``."""
    n = len(classes.labels)
    rank = np.empty(n, dtype=np.int64)
    rank[classes.order] = np.arange(n)
    return [min(np.flatnonzero(classes.labels == c).tolist(), key=lambda i: (risks[i], rank[i]))
            for c in range(len(classes.shortest))]


def class_of_previous_path(classes: TopologyClasses, representatives: list[int]) -> int:
    """Class of pi_prev: the first class whose representative no sampled cell separates from
    it (-1 if none, or pi_prev did not take part in the topology check)."""
    n = len(classes.labels)
    if classes.separated.shape[0] == n:
        return -1
    for cls, r in enumerate(representatives):
        if not classes.separated[n, r]:
            return cls
    return -1


class TSRPlanner:
    """TSR guidance planner. ``plan`` runs one cycle; the planner holds only its RNG.

    The caller keeps pi* between cycles and passes it back (in the new robot frame) as
    ``prev_path``.
    """

    def __init__(self, params: TSRParams | None = None) -> None:
        self.params = params or TSRParams()
        self.rng = np.random.default_rng(self.params.seed)

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.params.seed)

    def _risk(self, path: np.ndarray, forecast: np.ndarray, v_t: float):
        """Arrival-time and directivity costs of one path (Sec. V-C): ``(J_risk, J_arr, J_dir, k)``."""
        p = self.params
        return spatiotemporal_risk(
            path, forecast, v_t, p.grid, v_bar_min=p.v_bar_min, dt=p.dt, tau=p.tau,
            peak_threshold=p.peak_threshold, B=p.B, w_arr=p.w_arr, w_dir=p.w_dir,
        )

    def plan(
        self,
        o_t: np.ndarray,
        forecast: np.ndarray,
        v_t: float,
        goal_robot_frame: np.ndarray,
        prev_path: np.ndarray | None = None,
    ) -> TSRResult:
        """One TSR cycle. ``o_t`` (H, W) occupancy in [0, 1]; ``forecast`` (tau, H, W)
        probabilities in the current robot frame; ``v_t`` m/s;
        ``goal_robot_frame`` (2,) m; ``prev_path`` (n, 2) m in the current robot frame or None.
        """
        p = self.params
        clock = _StageClock()
        fc = risk_forecast(forecast, p)
        space = search_space(o_t, p)
        line, goals, goal_cells = local_goals(goal_robot_frame, space.free, p)
        clock.lap("goal_line")
        prev = self._previous_path(prev_path, line, goals, goal_cells, space, fc, v_t)
        clock.lap("prev")
        candidates: list[Candidate] = []
        sampled = np.zeros((0, 2), dtype=np.int64)
        prev_class = -1
        if not (prev.path is not None and prev.J_risk <= p.eta) or p.always_generate_candidates:
            candidates = candidate_paths(space, goal_cells, p.shortcut_paths)
            clock.lap("search")
            if candidates:
                classes = topology_classes(candidates, prev.cells, space, line, p.n_occupied_samples, self.rng)
                sampled = classes.sampled
                reps = self._representatives(candidates, classes, fc, v_t)
                prev_class = class_of_previous_path(classes, reps)
                clock.lap("topology")
                self._evaluate_risk([candidates[r] for r in reps], fc, v_t)
                clock.lap("risk")
        path, risk, status, chosen, chosen_class = self._select(candidates, prev, prev_class, space, line)
        if p.finish_at_goal and status != "no_path":
            path = self._finish_at_goal(path, goal_robot_frame, line, p)
        return TSRResult(
            path=path, status=status, J_risk=risk, goal_line=line, local_goals=goals,
            candidates=candidates, chosen=chosen, chosen_class=chosen_class, prev_extended=prev.path,
            prev_J_risk=float(prev.J_risk), prev_class=prev_class, blocked=space.blocked,
            sampled_occupied=sampled, timings=clock.total(),
        )

    def _previous_path(
        self, prev_path: np.ndarray | None, line: GoalLine, goals: np.ndarray, goal_cells: np.ndarray,
        space: SearchSpace, forecast: np.ndarray, v_t: float,
    ) -> PreviousPath:
        """pi_prev -> pi_prev* and J_risk(pi_prev*) (Sec. V-D); without pi_prev* the pruned
        pi_prev's cells are kept for the class lookup."""
        pruned = None if prev_path is None else prune_previous_path(prev_path, line)
        if pruned is None:
            return NO_PREVIOUS_PATH
        extended = extend_previous_path(pruned, goals, goal_cells, space) if len(goals) else None
        if extended is None:
            g = space.grid
            return PreviousPath(None, np.clip(g.point_to_cell(pruned), 0, g.size - 1), np.nan)
        path, cells = extended
        return PreviousPath(path, cells, self._risk(path, forecast, v_t)[0])

    def _evaluate_risk(self, candidates: list[Candidate], forecast: np.ndarray, v_t: float) -> None:
        """Arrival-time and directivity costs (Sec. V-C) of the candidates not scored yet."""
        for c in candidates:
            if c.arrival_index is None:
                c.J_risk, c.J_arr, c.J_dir, c.arrival_index = self._risk(c.path, forecast, v_t)

    def _representatives(
        self, candidates: list[Candidate], classes: TopologyClasses, forecast: np.ndarray, v_t: float
    ) -> list[int]:
        """One representative per class (Sec. V-B), by class; marks ``is_representative`` and
        assigns ``topology_class``. ``"shortest"``: the class's shortest member; ``"min_risk"``:
        every member is scored and the least risky one represents the class."""
        for c, lab in zip(candidates, classes.labels):
            c.topology_class = int(lab)
        if self.params.representative == "min_risk":
            self._evaluate_risk(candidates, forecast, v_t)
            reps = least_risky_members(classes, np.array([c.J_risk for c in candidates]))
        else:
            reps = list(classes.shortest)
        for r in reps:
            candidates[r].is_representative = True
        return reps

    def _select(
        self, candidates: list[Candidate], prev: PreviousPath, prev_class: int, space: SearchSpace,
        line: GoalLine,
    ) -> tuple[np.ndarray, float, str, int, int]:
        """Path selection with hysteresis (Sec. V-D), :func:`select_guidance_path`; with no
        candidate, :meth:`_fallback`. Returns ``(path, J_risk, status, chosen, chosen_class)``."""
        # one representative per class, in class order, so that position k is class k and
        # prev_class (pi_prev's class in this cycle) indexes its own class's representative pi_h
        reps_idx = sorted((i for i, c in enumerate(candidates) if c.is_representative),
                          key=lambda i: candidates[i].topology_class)
        risks = np.array([candidates[i].J_risk for i in reps_idx])
        rep_of_prev = prev_class if prev_class >= 0 else None
        prev_risk = prev.J_risk if prev.path is not None else None
        k, mode = select_guidance_path(risks, prev_risk, rep_of_prev, self.params.eta)
        if mode == "reuse":
            return prev.path, float(prev.J_risk), mode, -1, prev_class
        if k >= 0:
            c = candidates[reps_idx[k]]
            return c.path, float(c.J_risk), mode, reps_idx[k], c.topology_class
        path, risk, status = self._fallback(space.graph, space.start, line, space.grid)
        return path, risk, status, -1, -1

    @staticmethod
    def _finish_at_goal(path: np.ndarray, goal: np.ndarray, line: GoalLine, p: TSRParams) -> np.ndarray:
        """Final approach: when the goal line passes through the goal (|goal| <= d_g, bearing
        not clamped), a path ending at a local goal on the same free segment as the goal is
        continued along the line to the goal itself; otherwise a laterally offset local goal
        would be the end of every path and the robot would pass the goal outside its
        tolerance."""
        goal = np.asarray(goal, dtype=np.float64)[:2]
        if line.bearing_clamped or len(path) < 2 or float(np.hypot(*goal)) > p.lookahead + 1e-9:
            return path
        s_end = float(np.dot(path[-1] - line.center, line.normal))
        i_end = int(np.argmin(np.abs(line.offsets - s_end)))
        i_goal = int(np.argmin(np.abs(line.offsets)))
        lo, hi = sorted((i_end, i_goal))
        if not line.free[lo : hi + 1].all() or float(np.hypot(*(path[-1] - line.center))) < 0.5 * p.goal_line_step:
            return path
        return np.vstack([path, line.center[None]])

    @staticmethod
    def _fallback(graph, start: int, line: GoalLine, g: GridSpec) -> tuple[np.ndarray, float, str]:
        """No reachable local goal: the path to the reachable cell closest to the goal line
        centre (``"fallback"``), or the robot alone when nothing is reachable (``"no_path"``)."""
        dist, pred = dijkstra_from(graph, start)  # predecessors are needed either way
        reach = np.flatnonzero(np.isfinite(dist))
        reach = reach[reach != start]
        if len(reach) == 0:
            return np.zeros((1, 2)), np.nan, "no_path"
        pts = g.cell_to_point(np.stack([reach // g.size, reach % g.size], axis=1))
        target = int(reach[np.argmin(np.hypot(*(pts - line.center).T))])
        cells = extract_path(pred, start, target, g.size)
        return _cells_to_path(cells, g), np.nan, "fallback"


class _StageClock:
    """Wall time (s) per pipeline stage, each lap since the previous one, plus the total."""

    def __init__(self) -> None:
        self.t0 = self.last = time.perf_counter()
        self.times: dict[str, float] = {}

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.times[stage] = now - self.last
        self.last = now

    def total(self) -> dict[str, float]:
        self.times["total"] = time.perf_counter() - self.t0
        return self.times
