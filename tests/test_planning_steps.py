"""Known answers for the planners' step functions (TSR pipeline, DWA checks, TEB problem)."""
from __future__ import annotations

import numpy as np
import pytest

from forte_gym.mapping.grid import DEFAULT_GRID as G
from forte_gym.planning.dwa import (
    DWAParams,
    admissible_set,
    forecast_check,
    forecast_occupancy,
    least_penetration_cost,
    rollout_arcs,
    weighted_cost,
)
from forte_gym.planning.forecast import planner_forecast
from forte_gym.planning.teb import (
    TEBParams,
    TEBState,
    build_problem,
    static_layer,
    teb_sparsity,
    warm_start,
)
from forte_gym.planning.teb_problem import band_residuals
from forte_gym.planning.tsr import (
    TopologyClasses,
    TSRParams,
    candidate_paths,
    class_of_previous_path,
    extend_previous_path,
    least_risky_members,
    local_goals,
    search_space,
)

TAU = 10


def disc(center: tuple[float, float], radius: float) -> np.ndarray:
    c = G.cell_centers()
    return (np.hypot(c[..., 0] - center[0], c[..., 1] - center[1]) < radius).astype(np.float64)


# --- forecast --------------------------------------------------------------------------

def test_planners_read_one_forecast_and_refuse_a_stack_of_samples():
    f = np.random.default_rng(0).uniform(size=(3, TAU, 4, 4))
    assert planner_forecast(f[0].astype(np.float32)).dtype == np.float64
    assert np.array_equal(planner_forecast(f[0]), f[0])
    with pytest.raises(ValueError, match="Forecast boundary"):
        planner_forecast(f)


# --- DWA ------------------------------------------------------------------------------

def _straight_and_turning(p: DWAParams) -> np.ndarray:
    traj = rollout_arcs(np.array([0.5, 0.5]), np.array([0.0, 1.5]), p.n_steps, p.sim_dt)
    return traj[:, 1:, :2]


def test_dwa_forecast_blob_on_one_rollout_makes_only_that_one_inadmissible():
    p = DWAParams()
    pts = _straight_and_turning(p)  # straight ahead to x = 0.5 m; a left arc of radius 1/3 m
    fc = np.repeat(disc((0.6, -0.05), 0.1)[None], TAU, axis=0)  # nearest occupied cell centre (0.55, -0.05)
    chk = forecast_check(pts, fc, p)
    assert chk.hit.tolist() == [True, False]
    assert chk.n_checked == TAU
    # r_f = 0.18 + 0.05 m, read at the pose's cell centre: step j = 5 (pose 6 at x = 0.3 m, cell
    # centre (0.35, 0.05), 0.224 m from (0.55, -0.05)) is the first within r_f; step 4 (0.316 m) not
    assert chk.first_hit.tolist() == [5, TAU]
    assert chk.penetration[0] > 0.0 and chk.penetration[1] == 0.0
    adm, status = admissible_set(np.array([True, True]), chk)
    assert adm.tolist() == [False, True] and status == "ok"


def test_dwa_admissible_set_relaxes_to_static():
    p = DWAParams()
    pts = _straight_and_turning(p)
    fc = np.repeat((disc((0.3, 0.0), 0.25) + disc((0.3, 0.3), 0.25)).clip(0, 1)[None], TAU, axis=0)
    chk = forecast_check(pts, fc, p)
    assert chk.hit.all()
    ok_static = np.array([True, True])
    adm, status = admissible_set(ok_static, chk)
    assert status == "static_only" and adm.tolist() == [True, True]
    assert admissible_set(ok_static, None) == (ok_static, "ok")


def test_dwa_forecast_hold_checks_steps_past_the_horizon_against_the_last_layer():
    p = DWAParams(n_steps=14, forecast={"beyond_horizon": "hold"})
    occ, layer = forecast_occupancy(np.zeros((TAU, 64, 64)), p)
    assert occ.shape == (TAU, 64, 64)
    assert layer.tolist() == list(range(TAU)) + [TAU - 1] * 4
    assert forecast_occupancy(np.zeros((TAU, 64, 64)), DWAParams(n_steps=14))[1].tolist() == list(range(TAU))


def test_dwa_weighted_cost_and_least_penetration_ranking():
    p = DWAParams()
    names = ("path", "heading", "progress", "clearance", "speed", "forecast_clearance", "risk_speed", "collision_prob")
    terms = {k: np.array([1.0, 0.0]) for k in names}
    expected = (p.w_path + p.w_heading + p.w_progress + p.w_clearance + p.w_speed + p.w_forecast_clearance
                + p.w_risk_speed + p.w_collision_prob)
    assert weighted_cost(terms, p) == pytest.approx([expected, 0.0])
    # lexicographic: the smaller worst depth wins over a later first hit and a lower cost
    chk = forecast_check(np.zeros((3, 10, 2)), np.zeros((TAU, 64, 64)), p)
    chk = type(chk)(chk.clearance, chk.hit, np.array([0.05, 0.02, 0.02]), np.array([9, 1, 5]), 10)
    rank = least_penetration_cost(chk, np.array([0.0, 0.0, 5.0]))
    assert np.argsort(rank).tolist() == [2, 1, 0]


# --- TSR ------------------------------------------------------------------------------

def test_tsr_candidate_paths_reach_every_local_goal_in_free_space():
    p = TSRParams()
    space = search_space(np.zeros((64, 64)), p)
    line, goals, goal_cells = local_goals(np.array([5.0, 0.0]), space.free, p)
    assert len(goals) == p.n_local_goals
    cands = candidate_paths(space, goal_cells, shortcut=False)
    assert [c.goal_index for c in cands] == list(range(len(goals)))
    for c in cands:
        assert np.array_equal(c.path[0], [0.0, 0.0]) and np.array_equal(c.cells[-1], goal_cells[c.goal_index])
        assert c.length == pytest.approx(np.hypot(*np.diff(c.path, axis=0).T).sum())


def test_tsr_previous_path_extension_reaches_the_nearest_goal_or_gives_up():
    p = TSRParams()
    space = search_space(np.zeros((64, 64)), p)
    _, goals, goal_cells = local_goals(np.array([5.0, 0.0]), space.free, p)
    pruned = np.array([[0.0, 0.0], [0.5, 0.3], [1.0, 0.6]])
    path, cells = extend_previous_path(pruned, goals, goal_cells, space)
    assert np.array_equal(path[:3], pruned) and len(path) == len(cells)
    nearest = int(np.argmin(np.hypot(*(goals - pruned[-1]).T)))
    assert np.array_equal(cells[-1], goal_cells[nearest])
    assert extend_previous_path(np.array([[0.0, 0.0], [1.0, 9.0]]), goals, goal_cells, space) is None  # off the grid
    blocked = search_space(disc((1.0, 0.6), 0.2), p)
    assert extend_previous_path(pruned, goals, goal_cells, blocked) is None  # through an obstacle


def test_tsr_least_risky_members_and_class_of_previous_path():
    # candidates 0..3; classes {0, 2} and {1, 3}; lengths order 2, 0, 3, 1
    order = np.array([2, 0, 3, 1])
    sep = np.array([[0, 1, 0, 1, 1], [1, 0, 1, 0, 0], [0, 1, 0, 1, 1], [1, 0, 1, 0, 0], [1, 0, 1, 0, 0]], dtype=bool)
    classes = TopologyClasses(np.array([0, 1, 0, 1]), [2, 3], order, sep, np.zeros((0, 2), dtype=np.int64))
    assert least_risky_members(classes, np.array([1.0, 3.0, 2.0, 3.0])) == [0, 3]  # tie 1 vs 3: the shorter, 3
    assert class_of_previous_path(classes, [2, 3]) == 1  # pi_prev (last row) is only not separated from class 1
    no_prev = TopologyClasses(classes.labels, classes.shortest, order, sep[:4, :4], classes.sampled)
    assert class_of_previous_path(no_prev, [2, 3]) == -1


# --- TEB ------------------------------------------------------------------------------

def _small_problem(p: TEBParams):
    o = disc((0.8, 0.15), 0.15)
    fc = np.stack([disc((1.2 - 0.05 * k, -0.2), 0.15) for k in range(TAU)])
    clearance, sgrid = static_layer(o, None, p)
    n = p.n_poses
    ref = np.column_stack([np.linspace(0.0, 1.2, n), np.linspace(0.0, 0.2, n)])
    return build_problem(ref, np.full(n, 0.15), clearance, sgrid, fc, 0.3, 0.2, p)


@pytest.mark.parametrize("sparse", [True, False])
def test_teb_band_jacobian_matches_finite_differences_of_its_residuals(sparse):
    p = TEBParams(n_poses=6, sparse_jacobian=sparse)
    pb = _small_problem(p)
    m = p.n_poses - 1
    rng = np.random.default_rng(1)
    xs = np.linspace(0.263, 1.221, m)  # off the cell centres (kinks of the bilinear field); poses near the obstacle and the blob, segments fast enough
    poses = np.column_stack([xs, 0.1 * rng.normal(size=m), rng.normal(0.0, 0.6, m)])  # to hit the hinges
    z = np.concatenate([poses.ravel(), rng.uniform(0.15, 0.4, m)])
    r, J = band_residuals(z, pb)
    J = J.toarray() if sparse else J
    assert r.shape == (pb.index.n_res,) and J.shape == (pb.index.n_res, 4 * m)
    eps = 1e-6
    Jn = np.stack([(band_residuals(z + e, pb)[0] - band_residuals(z - e, pb)[0]) / (2 * eps)
                   for e in np.eye(len(z)) * eps], axis=1)
    assert np.abs(J - Jn).max() < 1e-4
    assert np.count_nonzero(r) > 3 * m  # hinges active, so the check is not trivially zero
    assert np.all(J[~teb_sparsity(p.n_poses).toarray().astype(bool)] == 0.0)


def test_teb_warm_start_moves_the_band_and_reinitialises_on_a_path_jump():
    p = TEBParams(n_poses=5)
    poses = np.column_stack([np.linspace(0.0, 1.2, 5), np.zeros(5), np.zeros(5)])
    st = TEBState(poses, np.full(4, 0.6), np.array([2.0, 0.0]))
    path = np.array([[0.0, 0.0], [2.0, 0.0]])
    assert warm_start(None, path, np.zeros(3), (0.0, 0.0), p) is None
    w = warm_start(st, path - [0.1, 0.0], np.array([0.1, 0.0, 0.0]), (0.0, 0.0), p)
    assert w is not None and len(w.poses) == 5 and np.array_equal(w.poses[0], [0.0, 0.0, 0.0])
    assert np.allclose(w.poses[1:, 1], 0.0) and np.all(np.diff(w.poses[:, 0]) > 0)
    # the last command (0.5 m/s for dt) stands in for odometry
    assert warm_start(st, path - [0.05, 0.0], None, (0.5, 0.0), p) is not None
    assert warm_start(st, path + [0.0, 1.0], np.zeros(3), (0.0, 0.0), p) is None
