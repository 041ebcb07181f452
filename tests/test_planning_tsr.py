"""TSR planner: goal line, topology, risk costs (Eqs. 2-3), hysteresis, corner cases."""
from __future__ import annotations

import math

import numpy as np
import pytest

from forte_gym.config import ConfigError
from forte_gym.mapping.grid import DEFAULT_GRID as G
from forte_gym.planning.astar import AStarReferencePlanner, project_goal_to_grid
from forte_gym.planning.goal_line import apportion_goals, build_goal_line, sample_local_goals
from forte_gym.planning.grid_search import astar, build_search_graph, dijkstra_from, extract_path
from forte_gym.planning.risk import (
    arrival_index,
    arrival_time_cost,
    cumulative_distance,
    directivity_cost,
    occupancy_profile,
)
from forte_gym.planning.topology import cast_rays, group_by_topology, path_masks, separation_matrix
from forte_gym.planning.tsr import TSRParams, TSRPlanner, select_guidance_path

TAU = 10


def block(grid: np.ndarray, x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    """Mark the cells whose centres lie in [x0, x1] x [y0, y1] (m) occupied."""
    c = G.cell_centers()
    grid[(c[..., 0] >= x0) & (c[..., 0] <= x1) & (c[..., 1] >= y0) & (c[..., 1] <= y1)] = 1
    return grid


# ---------------------------------------------------------------- goal line
def test_goal_line_split_by_obstacle_proportional_goals():
    free = np.ones((64, 64), dtype=bool)
    c = G.cell_centers()
    # obstacle across the line (x = 1.0 m) covering y in [-0.5, 0.1]: left part 1.4 m, right 1.0 m
    free[(np.abs(c[..., 0] - 1.0) < 0.2) & (c[..., 1] > -0.5) & (c[..., 1] < 0.1)] = False
    line = build_goal_line(np.array([5.0, 0.0]), free, G, d_g=1.0, half_width=1.5, step=0.05,
                           max_goal_bearing=1.4)
    assert np.allclose(line.center, [1.0, 0.0])
    assert len(line.segments) == 2
    lengths = line.segment_lengths(0.05)
    pts, cells, seg = sample_local_goals(line, n_goals=12, step=0.05, min_per_segment=1)
    # every goal is on a free cell
    assert free[cells[:, 0], cells[:, 1]].all()
    counts = np.bincount(seg, minlength=2)
    assert counts.sum() == 12
    expected = 12 * lengths / lengths.sum()
    assert np.all(np.abs(counts - expected) < 1.0)
    assert counts[0] != counts[1]  # unequal segments, unequal shares
    # goals are spread over each segment (uniform), not bunched at one end
    for s, (a, b) in enumerate(line.segments):
        off = np.sort(pts[seg == s] @ line.normal)
        lo, hi = line.offsets[a], line.offsets[b]
        assert off[0] - lo < (hi - lo) / counts[s] and hi - off[-1] < (hi - lo) / counts[s]


def test_apportion_largest_remainder():
    assert apportion_goals(np.array([1.0, 1.0, 2.0]), 8).tolist() == [2, 2, 4]
    assert apportion_goals(np.array([0.1, 3.0]), 6, min_per_segment=1).tolist() == [1, 6]
    assert apportion_goals(np.array([0.1, 3.0]), 6, min_per_segment=0).tolist() == [0, 6]


def test_goal_behind_is_clamped_and_line_stays_on_grid():
    free = np.ones((64, 64), dtype=bool)
    line = build_goal_line(np.array([-3.0, 0.5]), free, G, d_g=1.0, half_width=1.5, step=0.05,
                           max_goal_bearing=math.radians(80))
    assert line.bearing_clamped
    assert math.isclose(math.atan2(line.direction[1], line.direction[0]), math.radians(80), rel_tol=1e-6)
    assert line.free.any() and line.center[0] > 0


# ---------------------------------------------------------------- topology
def _straight(y: float, x1: float = 2.5) -> np.ndarray:
    xs = np.arange(0.05, x1, 0.1)
    return G.point_to_cell(np.column_stack([xs, np.full_like(xs, y)]))


def test_topology_one_obstacle_two_classes_same_side_one():
    occ = block(np.zeros((64, 64)), 1.0, 1.3, -0.3, 0.3).astype(bool)
    left, left2, right = _straight(0.7), _straight(1.1), _straight(-0.7)
    normal = np.array([0.0, 1.0])  # goal line axis for a goal straight ahead
    cells = np.argwhere(occ)
    tp, tm = cast_rays(path_masks([left, right, left2], 64), cells, normal, 64)
    sep = separation_matrix(tp, tm)
    assert sep[0, 1] and sep[1, 2] and not sep[0, 2]
    labels, reps = group_by_topology(sep)
    assert labels.tolist() == [0, 1, 0] and reps == [0, 1]
    # two paths on the same side of nothing in between: one class
    tp, tm = cast_rays(path_masks([left, left2], 64), cells, normal, 64)
    assert group_by_topology(separation_matrix(tp, tm))[1] == [0]


def test_tsr_candidates_around_one_obstacle_form_two_classes():
    o = block(np.zeros((64, 64)), 1.0, 1.3, -0.4, 0.4)
    planner = TSRPlanner(TSRParams(d_g=2.0, n_occupied_samples=200))
    r = planner.plan(o, np.zeros((TAU, 64, 64)), 0.3, np.array([5.0, 0.0]))
    reps = r.representatives
    assert len(reps) == 2
    sides = sorted(np.sign(c.path[np.argmin(np.abs(c.path[:, 0] - 1.15)), 1]) for c in reps)
    assert sides == [-1.0, 1.0]
    assert r.status == "argmin" and len(r.path) >= 2 and np.allclose(r.path[0], 0.0)
    assert not r.blocked[tuple(G.point_to_cell(r.path[1:]).T)].any()


# ---------------------------------------------------------------- risk
def test_arrival_index_formula_and_clipping():
    d = np.array([0.0, 0.01, 0.04, 0.06, 0.14, 0.26, 0.4, 1.0, 5.0])
    # v_t = 0.5 > v_bar_min: a/dt = d / 0.05
    k = arrival_index(d, v_t=0.5, v_bar_min=0.2, dt=0.1, tau=TAU)
    hand = [min(TAU, max(1, math.floor(x / 0.5 / 0.1 + 0.5))) for x in d]
    assert k.tolist() == hand == [1, 1, 1, 1, 3, 5, 8, 10, 10]
    # v_t below v_bar_min (and negative) -> v_bar = v_bar_min = 0.2
    d = np.array([0.0, 0.005, 0.12, 0.29, 0.5, 3.0])
    k = arrival_index(d, v_t=-0.1, v_bar_min=0.2, dt=0.1, tau=TAU)
    hand = [min(TAU, max(1, math.floor(x / 0.2 / 0.1 + 0.5))) for x in d]
    assert k.tolist() == hand == [1, 1, 6, 10, 10, 10]


def _line_path(n: int = 10) -> tuple[np.ndarray, np.ndarray]:
    cells = np.column_stack([np.arange(n), np.full(n, 32)])
    return G.cell_to_point(cells), cells


def _moving_forecast(toward: bool, n: int = 10) -> np.ndarray:
    f = np.zeros((TAU, 64, 64))
    for k in range(1, TAU + 1):
        row = (n - k) if toward else (k - 1)
        f[k - 1, row, 31:34] = 1.0
    return f


def test_directivity_sign_toward_and_away():
    path, _ = _line_path()
    for toward, sign in ((True, 1.0), (False, -1.0)):
        r = occupancy_profile(_moving_forecast(toward), path, G)
        j = directivity_cost(path, r, peak_threshold=0.3, B=3, dt=0.1)
        assert np.sign(j) == sign
        # 9 edges, each rho = 1, |v_e| = 0.1 m / 0.1 s = 1 m/s
        assert math.isclose(abs(j), 9 * math.tanh(1.0), rel_tol=1e-9)
    # static occupancy (a plateau): no edges, zero cost
    f = np.zeros((TAU, 64, 64))
    f[:, 0:10, 32] = 1.0
    assert directivity_cost(path, occupancy_profile(f, path, G), 0.3, 3, 0.1) == 0.0


def test_directivity_window_B():
    path, _ = _line_path()
    f = np.zeros((TAU, 64, 64))
    for j in range(10):  # peak at point j at layer 1 + 4 j mod ... jump of 4 layers > B = 3
        k = min(TAU, 1 + 4 * (j % 3))
        f[k - 1, j, 32] = 1.0
    r = occupancy_profile(f, path, G)
    assert directivity_cost(path, r, 0.3, B=3, dt=0.1) == 0.0
    assert directivity_cost(path, r, 0.3, B=8, dt=0.1) != 0.0


def test_arrival_time_cost_counts_only_matched_layer():
    path, _ = _line_path()
    d = cumulative_distance(path)
    k = arrival_index(d, 0.5, 0.2, 0.1, TAU)
    f = np.zeros((TAU, 64, 64))
    f[k[5] - 1, 5, 32] = 0.7  # occupied exactly when the robot arrives at p^5
    f[(k[6] % TAU), 6, 32] = 0.9  # occupied at p^6, but not at its arrival layer
    r = occupancy_profile(f, path, G)
    assert math.isclose(arrival_time_cost(r, k), 0.7)


# ---------------------------------------------------------------- selection
def test_select_guidance_path_rule():
    risks = np.array([0.1, 0.8, 3.0])
    assert select_guidance_path(risks, 0.5, 1, eta=1.0) == (-1, "reuse")
    assert select_guidance_path(risks, 1.5, 1, eta=1.0) == (1, "same_class")
    assert select_guidance_path(risks, 1.5, 2, eta=1.0) == (0, "argmin")
    assert select_guidance_path(risks, None, None, eta=1.0) == (0, "argmin")
    assert select_guidance_path(np.zeros(0), None, None, eta=1.0) == (-1, "argmin")


def test_same_class_selection_reads_the_previous_class_representative():
    """Known answer: representatives listed in an order different from their classes
    (candidate 0 represents class 2, candidate 1 class 0, candidate 2 class 1). pi_prev* is too
    risky, pi_prev's class in this cycle is 1 and its representative (candidate 2) is safe:
    TSR keeps class 1 (candidate 2), not the candidate at position 1."""
    from forte_gym.planning.tsr import Candidate, PreviousPath

    def cand(cls: int, risk: float) -> Candidate:
        pts = np.array([[0.0, 0.0], [1.0, 0.1 * cls]])
        return Candidate(goal_index=cls, cells=np.zeros((2, 2), np.int64), path=pts, length=1.0,
                         topology_class=cls, is_representative=True, J_risk=risk)

    candidates = [cand(2, 0.2), cand(0, 3.0), cand(1, 0.9)]
    prev = PreviousPath(np.array([[0.0, 0.0], [1.0, 0.0]]), None, 1.5)  # J_risk above eta
    planner = TSRPlanner(TSRParams(eta=1.0))
    path, risk, mode, chosen, chosen_class = planner._select(candidates, prev, 1, None, None)
    assert (mode, chosen, chosen_class, risk) == ("same_class", 2, 1, 0.9)
    # without a previous class: the least risky representative, whatever its position
    _, risk, mode, chosen, chosen_class = planner._select(candidates, prev, -1, None, None)
    assert (mode, chosen, chosen_class, risk) == ("argmin", 0, 2, 0.2)


def test_hysteresis_keeps_class_until_risk_exceeds_eta():
    o = block(np.zeros((64, 64)), 1.0, 1.3, -0.4, 0.4)
    planner = TSRPlanner(TSRParams(d_g=2.0, n_occupied_samples=200, eta=1.0))
    goal = np.array([5.0, 0.0])
    empty = np.zeros((TAU, 64, 64))
    first = planner.plan(o, empty, 0.3, goal)
    side = np.sign(first.path[-1, 1])
    # same scene again: the previous path is reused (risk 0 <= eta)
    again = planner.plan(o, empty, 0.3, goal, first.path)
    assert again.status == "reuse" and np.sign(again.path[-1, 1]) == side
    assert again.J_risk <= 1.0
    # low predicted occupancy on the chosen side (risk below eta): still kept
    f = np.zeros((TAU, 64, 64))
    c = G.cell_centers()
    band = (np.sign(c[..., 1]) == side) & (np.abs(c[..., 1]) > 0.45) & (c[..., 0] > 0.6)
    f[:, band] = 0.05
    kept = planner.plan(o, f, 0.3, goal, first.path)
    assert kept.status == "reuse" and kept.J_risk <= 1.0 and np.sign(kept.path[-1, 1]) == side
    # heavy predicted occupancy on that side: risk > eta, switch to the other class
    f[:, band] = 0.9
    switched = planner.plan(o, f, 0.3, goal, first.path)
    assert switched.prev_J_risk > 1.0
    assert switched.status == "argmin"
    assert np.sign(switched.path[-1, 1]) == -side
    assert switched.chosen_class != switched.prev_class


# ---------------------------------------------------------------- corner cases
def test_no_free_segment_falls_back_and_boxed_in_gives_no_path():
    o = block(np.zeros((64, 64)), 0.9, 1.1, -3.2, 3.2)  # wall across the whole grid at 1 m
    r = TSRPlanner(TSRParams(d_g=1.0)).plan(o, np.zeros((TAU, 64, 64)), 0.3, np.array([5.0, 0.0]))
    assert r.status == "fallback" and len(r.local_goals) == 0 and len(r.path) >= 2
    assert r.path[-1, 0] < 0.9
    box = block(np.zeros((64, 64)), 0.2, 0.3, -0.5, 0.5)
    box = block(box, 0.0, 0.3, 0.4, 0.5)
    box = block(box, 0.0, 0.3, -0.5, -0.4)
    r = TSRPlanner().plan(box, np.zeros((TAU, 64, 64)), 0.0, np.array([5.0, 0.0]))
    assert r.status == "no_path" and r.path.shape == (1, 2)


def test_a_stack_of_samples_is_refused_the_forecast_mean_is_read():
    o = np.zeros((64, 64))
    with pytest.raises(ValueError, match="Forecast boundary"):
        TSRPlanner().plan(o, np.zeros((8, TAU, 64, 64)), 0.3, np.array([3.0, 1.0]))
    r = TSRPlanner().plan(o, np.zeros((TAU, 64, 64)), 0.3, np.array([3.0, 1.0]))
    assert r.status == "argmin" and len(r.representatives) == 1


def test_params_are_strict():
    with pytest.raises(ConfigError):
        TSRParams.from_kwargs(etaa=1.0)
    assert TSRParams().lookahead == pytest.approx(0.5)  # d_g = v_max * tau * dt
    with pytest.raises(ValueError):
        TSRParams(dt=0.0)


# ---------------------------------------------------------------- grid search
def test_dijkstra_and_astar_agree():
    o = block(np.zeros((64, 64)), 1.0, 1.5, -1.0, 0.5).astype(bool)
    free = ~o
    g = build_search_graph(free, 0.1)
    start, goal = 32, 30 * 64 + 32
    dist, pred = dijkstra_from(g, start)
    p1 = extract_path(pred, start, goal, 64)
    p2 = astar(g, start, goal, 64, 0.1)
    length = lambda p: np.hypot(*np.diff(p, axis=0).T).sum()  # noqa: E731
    assert math.isclose(length(p1) * 0.1, dist[goal], rel_tol=1e-9)
    assert math.isclose(length(p1), length(p2), rel_tol=1e-9)
    assert free[p2[:, 0], p2[:, 1]].all()


def test_reference_planner_avoids_flattened_forecast():
    o = np.zeros((64, 64))
    f = np.zeros((TAU, 64, 64))
    block(f[5], 1.5, 2.0, -0.6, 0.6)  # a pedestrian predicted on the straight line
    r = AStarReferencePlanner().plan(o, f, 0.3, np.array([10.0, 0.0]))
    assert r.status == "ok"
    cells = G.point_to_cell(r.path[1:])
    assert not r.blocked[cells[:, 0], cells[:, 1]].any()
    assert np.abs(r.path[:, 1]).max() > 0.6
    assert tuple(project_goal_to_grid(np.array([10.0, 0.0]), G, 1.4)) == (63, 32)


def test_previous_path_starting_behind_the_robot_is_reused():
    """Regression: pi_prev's first point (the last cycle's p^0) lies just behind the robot
    once it has moved; pruning must drop it, or pi_prev* falls off the grid (x < 0), is
    never evaluated, and the hysteresis never acts."""
    from forte_gym.planning.tsr import prune_previous_path

    planner = TSRPlanner(TSRParams(d_g=2.0))
    goal = np.array([5.0, 0.0])
    empty = np.zeros((TAU, 64, 64))
    first = planner.plan(np.zeros((64, 64)), empty, 0.3, goal)
    prev = first.path - np.array([0.05, 0.0])  # the robot moved 5 cm forward
    assert prev[0, 0] < 0
    pruned = prune_previous_path(prev, first.goal_line)
    assert np.allclose(pruned[0], 0.0) and (pruned[1:, 0] >= 0).all()
    again = planner.plan(np.zeros((64, 64)), empty, 0.3, goal, prev)
    assert again.prev_extended is not None and np.isfinite(again.prev_J_risk)
    assert again.status == "reuse"


def test_risk_inflation_sees_a_thin_forecast_arc_next_to_the_path():
    """A LiDAR-style forecast marks only a thin arc; with ``risk_inflation`` a path passing
    within the robot's footprint of it carries risk, without it the path slips through."""
    path = np.column_stack([np.linspace(0.0, 2.0, 21), np.zeros(21)])
    f = np.zeros((TAU, 64, 64))
    c = G.cell_centers()
    arc = (np.abs(c[..., 0] - 1.05) < 0.05) & (np.abs(c[..., 1] - 0.2) < 0.05)  # one cell, 0.2 m aside
    f[:, arc] = 1.0
    p0 = TSRPlanner(TSRParams(d_g=2.0))
    p1 = TSRPlanner(TSRParams(d_g=2.0, risk_inflation=0.3))
    assert p0._risk(path, f, 0.5)[1] == 0.0
    from forte_gym.planning.tsr import dilate_forecast

    assert p1._risk(path, dilate_forecast(f, 0.3, G.resolution), 0.5)[1] > 0.0


def test_shortcut_paths_head_for_a_lateral_goal_from_the_start():
    """Regression: an 8-connected Dijkstra path to a lateral goal runs straight first and
    turns late; string-pulled, it deviates from the start (the any-angle shortest path)."""
    from forte_gym.planning.tsr import shortcut_cells

    # the shape Dijkstra returns for a goal 2 m ahead, 1 m right: 10 straight, 10 diagonal
    raw = np.array([(i, 32) for i in range(10)] + [(10 + k, 32 - k) for k in range(11)])
    free = np.ones((64, 64), dtype=bool)
    pulled = shortcut_cells(raw, free)
    assert (pulled[0] == raw[0]).all() and (pulled[-1] == raw[-1]).all()

    def dev(cells):  # largest distance (cells) from the straight segment start -> end
        d = (cells - cells[0]).astype(float)
        e = d[-1] / np.linalg.norm(d[-1])
        return np.abs(d[:, 0] * e[1] - d[:, 1] * e[0]).max()

    assert dev(raw) > 3.0 and dev(pulled) <= 0.75
    assert (np.abs(np.diff(pulled, axis=0)).max(axis=1) <= 1).all()
    # around an obstacle the pulled path stays on free cells and 8-connected
    o = block(np.zeros((64, 64)), 0.8, 1.2, -0.6, 0.6)
    res = TSRPlanner(TSRParams(d_g=2.0, shortcut_paths=True)).plan(o, np.zeros((TAU, 64, 64)), 0.3, np.array([4.0, 0.0]))
    for c in res.candidates:
        assert (~res.blocked[c.cells[1:, 0], c.cells[1:, 1]]).all()
        assert (np.abs(np.diff(c.cells, axis=0)).max(axis=1) <= 1).all()
    assert shortcut_cells(np.array([[0, 32]]), ~res.blocked).shape == (1, 2)


def test_min_risk_representative_picks_the_safe_member_of_a_class():
    """Paths that no occupied cell separates share a class; with representative="min_risk"
    the class is scored by its least risky member, not by its shortest one, so predicted
    occupancy on the straight path does not condemn the whole (obstacle-free) class."""
    f = np.zeros((TAU, 64, 64))
    c = G.cell_centers()
    f[:, (np.abs(c[..., 1]) < 0.35) & (c[..., 0] > 0.5) & (c[..., 0] < 2.5)] = 1.0
    goal = np.array([5.0, 0.0])
    kw = dict(d_g=2.0, shortcut_paths=True)
    shortest = TSRPlanner(TSRParams(**kw)).plan(np.zeros((64, 64)), f, 0.5, goal)
    safe = TSRPlanner(TSRParams(representative="min_risk", **kw)).plan(np.zeros((64, 64)), f, 0.5, goal)
    assert len(shortest.representatives) == len(safe.representatives) == 1
    assert shortest.J_risk > safe.J_risk
    assert abs(safe.path[-1, 1]) > 0.35


def test_final_approach_ends_at_the_goal():
    """Goal within d_g: the chosen path ends at the goal itself (not at a laterally offset
    local goal on the goal line); a goal beyond d_g leaves the path ending on the line."""
    from forte_gym.planning.tsr import TSRParams, TSRPlanner

    o = np.zeros((64, 64))
    fc = np.zeros((10, 64, 64))
    fc[:, 12:20, 28:37] = 1.0  # a blob on the straight line pushes paths off to one side
    near = TSRPlanner(TSRParams(d_g=2.5)).plan(o, fc, 0.4, np.array([2.0, 0.0]))
    assert np.hypot(*(near.path[-1] - [2.0, 0.0])) < 1e-9
    off = TSRPlanner(TSRParams(d_g=2.5, finish_at_goal=False)).plan(o, fc, 0.4, np.array([2.0, 0.0]))
    assert np.hypot(*(off.path[-1] - [2.0, 0.0])) > 0.1  # the offset local goal of the same choice
    far = TSRPlanner(TSRParams(d_g=2.5)).plan(o, fc, 0.4, np.array([5.0, 0.0]))
    assert abs(far.path[-1][0] - 2.5) < 0.15
