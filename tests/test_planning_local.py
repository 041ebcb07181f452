"""DWA and TEB-like local planners: collision-free choices, limits, Jacobian, recovery."""
from __future__ import annotations

import numpy as np
import pytest

from forte_gym.geometry import constant_velocity_pose
from forte_gym.mapping.grid import DEFAULT_GRID as G
from forte_gym.planning.dwa import DWAParams, DWAPlanner, dynamic_window, rollout_arcs
from forte_gym.planning.grid_search import obstacle_clearance
from forte_gym.planning.teb import TEBParams, TEBPlanner, teb_sparsity
from forte_gym.planning.tsr import TSRParams, TSRPlanner

TAU = 10
R_COLLIDE = 0.18 + 0.05  # radius + half a cell: the planners' collision rule


def block(grid: np.ndarray, x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    c = G.cell_centers()
    grid[(c[..., 0] >= x0) & (c[..., 0] <= x1) & (c[..., 1] >= y0) & (c[..., 1] <= y1)] = 1
    return grid


def straight_path(length: float = 2.0, y: float = 0.0) -> np.ndarray:
    xs = np.linspace(0.0, length, 21)
    return np.column_stack([xs, np.linspace(0.0, y, 21)])


def collides(traj_xy: np.ndarray, occ: np.ndarray) -> bool:
    clear = obstacle_clearance(occ >= 0.5, G.resolution)
    cells = G.point_to_cell(traj_xy)
    inb = G.in_bounds(cells)
    c = np.clip(cells, 0, 63)
    return bool((clear[c[:, 0], c[:, 1]][inb] < R_COLLIDE).any())


def scenes() -> list[np.ndarray]:
    out = []
    out.append(block(np.zeros((64, 64)), 0.5, 0.7, -1.0, 1.0))  # wall right ahead
    g = block(np.zeros((64, 64)), 0.4, 0.6, -3.2, -0.25)  # narrow gap
    out.append(block(g, 0.4, 0.6, 0.25, 3.2))
    rng = np.random.default_rng(3)
    for _ in range(6):  # random clutter, kept off the robot
        g = np.zeros((64, 64))
        for _ in range(8):
            x, y = rng.uniform(0.4, 2.0), rng.uniform(-1.0, 1.0)
            block(g, x, x + 0.2, y, y + 0.2)
        out.append(g)
    return out


@pytest.mark.parametrize("v_t,omega_t", [(0.0, 0.0), (0.3, 0.0), (0.5, 1.0)])
def test_dwa_never_returns_colliding_trajectory(v_t, omega_t):
    dwa = DWAPlanner()
    for occ in scenes():
        for path in (straight_path(), straight_path(1.5, 1.0), straight_path(1.5, -1.0)):
            r = dwa.plan(occ, None, path, v_t, omega_t)
            if r.best_index >= 0:
                assert r.admissible[r.best_index]
                assert not collides(r.best_trajectory[1:, :2], occ)
            else:
                assert r.status in ("recovery", "no_path")
            assert not collides(r.trajectories[r.admissible][:, 1:, :2].reshape(-1, 2), occ)


def test_dwa_rejects_forecast_collisions_and_relaxes_when_needed():
    occ = np.zeros((64, 64))
    f = np.zeros((TAU, 64, 64))
    for k in range(1, TAU + 1):  # a pedestrian crossing the straight line right ahead
        block(f[k - 1], 0.25 + 0.03 * k, 0.45 + 0.03 * k, -0.3, 0.3)
    r = DWAPlanner().plan(occ, f, straight_path(), 0.3, 0.0)
    assert r.status == "ok"
    traj = r.best_trajectory
    for k in range(1, TAU + 1):
        assert not collides(traj[k : k + 1, :2], f[k - 1])
    # the same prediction ignored: the straight, fast rollout is taken
    r2 = DWAPlanner(DWAParams(use_forecast=False)).plan(occ, f, straight_path(), 0.3, 0.0)
    assert r2.v > r.v or abs(r2.omega) < abs(r.omega)
    # a forecast that blocks everything, even standing still: fall back to o_t only
    f_all = np.ones((TAU, 64, 64))
    r3 = DWAPlanner().plan(occ, f_all, straight_path(), 0.3, 0.0)
    assert r3.status == "static_only" and r3.best_index >= 0


def test_dwa_window_and_recovery():
    p = DWAParams()
    assert dynamic_window(0.3, 0.0, p) == pytest.approx((0.2, 0.4, -0.3, 0.3))
    assert dynamic_window(0.0, 1.5, p)[:2] == pytest.approx((0.0, 0.1))
    tr = rollout_arcs(np.array([0.5]), np.array([1.0]), 10, 0.1)
    ref = constant_velocity_pose(np.zeros(3), 0.5, 1.0, 1.0)
    assert np.allclose(tr[0, -1], ref)
    # obstacle touching the robot on all sides: every rollout collides -> recovery
    occ = block(np.zeros((64, 64)), 0.0, 0.3, -0.3, 0.3)
    occ[0, 32] = 0
    r = DWAPlanner().plan(occ, None, straight_path(), 0.3, 0.0)
    assert r.status == "recovery" and r.best_index == -1 and r.v == pytest.approx(0.2)
    r = DWAPlanner().plan(np.zeros((64, 64)), None, np.zeros((1, 2)), 0.3, 0.0)
    assert r.status == "no_path" and r.v == pytest.approx(0.2)


def test_dwa_follows_path_in_free_space():
    r = DWAPlanner().plan(np.zeros((64, 64)), None, straight_path(), 0.4, 0.0)
    assert r.v == pytest.approx(0.5) and abs(r.omega) < 0.05
    r = DWAPlanner().plan(np.zeros((64, 64)), None, straight_path(1.0, 1.0), 0.4, 0.0)
    assert r.omega > 0.1


# ---------------------------------------------------------------- TEB
def _teb_scene():
    o = block(np.zeros((64, 64)), 0.8, 1.1, -0.4, 0.4)
    o[:, :2] = 1
    o[:, 62:] = 1
    # the guidance path passes the block on the right (-y): a forecast walker in the left gap
    # makes that class the least risky (with no forecast both classes tie at J_risk = 0)
    f = np.zeros((TAU, 64, 64))
    f[:] = block(np.zeros((64, 64)), 0.7, 1.2, 0.5, 0.9)
    path = TSRPlanner(TSRParams(d_g=1.5)).plan(o, f, 0.3, np.array([5.0, 0.0])).path
    return o, path


def test_teb_jacobian_matches_finite_differences_and_pattern():
    o, path = _teb_scene()
    f = np.repeat(o[None], TAU, axis=0)
    teb = TEBPlanner()
    teb.plan(o, f, path, 0.3, 0.0)
    ev, z0, _ = teb.last_problem
    z = z0 + np.random.default_rng(0).normal(0.0, 0.05, z0.shape)
    z[-11:] = np.abs(z[-11:]) + 0.05
    _, J = ev(z)
    J = J.toarray()
    eye = np.eye(len(z)) * 1e-6
    Jn = np.stack([(ev(z + e)[0] - ev(z - e)[0]) / 2e-6 for e in eye], axis=1)
    assert np.abs(J - Jn).max() < 1e-4
    pattern = teb_sparsity(TEBParams().n_poses).toarray().astype(bool)
    assert np.all(J[~pattern] == 0.0)


def test_teb_respects_velocity_and_acceleration_limits():
    p = TEBParams()
    o, path = _teb_scene()
    teb = TEBPlanner(p)
    v, w = 0.0, 0.0
    # the commanded velocity is fed back as the current one (the scene held fixed in the
    # robot frame, so the warm start is not moved)
    for it in range(15):
        r = teb.plan(o, None, path, v, w, delta_pose=np.zeros(3) if it else None)
        assert r.status in ("ok", "infeasible")
        assert p.v_cmd_min - 1e-9 <= r.v <= p.v_max + 1e-9
        assert abs(r.omega) <= p.omega_max + 1e-9
        assert abs(r.v - v) <= p.acc_v * p.dt + 1e-9
        assert abs(r.omega - w) <= p.acc_omega * p.dt + 1e-9
        # the optimised band itself stays (softly) inside the limits
        vel = r.velocities
        assert vel[:, 0].max() <= 1.1 * p.v_max and vel[:, 0].min() >= -0.05
        assert np.abs(vel[:, 1]).max() <= 1.1 * p.omega_max
        assert np.all((r.dts >= p.dT_min - 1e-12) & (r.dts <= p.dT_max + 1e-12))
        v, w = r.v, r.omega
    assert v > 0.2  # it got going


def test_teb_band_clears_obstacles_and_warm_starts():
    o, path = _teb_scene()
    teb = TEBPlanner()
    r1 = teb.plan(o, None, path, 0.3, 0.0)
    assert not r1.warm_started
    r2 = teb.plan(o, None, path, 0.3, 0.0, delta_pose=np.zeros(3))
    assert r2.warm_started
    clear = obstacle_clearance(o >= 0.5, G.resolution)
    cells = np.clip(G.point_to_cell(r2.poses[:, :2]), 0, 63)
    assert clear[cells[:, 0], cells[:, 1]].min() >= R_COLLIDE
    teb.reset()
    assert teb.state is None
    r = teb.plan(o, None, np.zeros((1, 2)), 0.3, 0.0)
    assert r.status == "no_path" and r.v == pytest.approx(0.2)


def _dot(f: np.ndarray, x: float, y: float, layers) -> np.ndarray:
    for k in layers:
        block(f[k], x - 0.05, x + 0.05, y - 0.05, y + 0.05)
    return f


def test_dwa_forecast_hold_checks_rollout_steps_past_the_horizon():
    """With n_steps > tau and beyond_horizon "hold", steps past the forecast meet its last layer;
    with "ignore" (DWA's default) they meet nothing."""
    occ = np.zeros((64, 64))
    f = _dot(np.zeros((TAU, 64, 64)), 0.85, 0.0, [TAU - 1])  # appears at t + 1 s, 0.85 m ahead
    short = DWAPlanner(DWAParams(n_steps=10)).plan(occ, f, straight_path(), 0.5, 0.0)
    assert short.status == "ok" and short.v == pytest.approx(0.5)  # 1 s at 0.5 m/s stops short
    held = DWAPlanner(DWAParams(n_steps=20, forecast={"beyond_horizon": "hold"})).plan(occ, f, straight_path(), 0.5, 0.0)
    traj = held.best_trajectory
    assert held.status == "ok"
    assert np.hypot(traj[10:, 0] - 0.85, traj[10:, 1]).min() >= 0.18 + 0.05
    no_hold = DWAPlanner(DWAParams(n_steps=20)).plan(occ, f, straight_path(), 0.5, 0.0)
    assert no_hold.v == pytest.approx(0.5) and abs(no_hold.omega) < 1e-9


def test_dwa_forecast_margin_widens_the_time_matched_check():
    occ = np.zeros((64, 64))
    f = np.zeros((TAU, 64, 64))
    for k in range(TAU):  # a thin arc 0.35 m beside the straight line, at every layer
        block(f[k], 0.0, 1.0, 0.33, 0.37)  # cell centres at y = 0.35
    plain = DWAPlanner(DWAParams()).plan(occ, f, straight_path(), 0.3, 0.0)
    assert plain.admissible[np.argmin(np.abs(plain.samples[:, 1]) + np.abs(plain.samples[:, 0] - 0.4))]
    wide = DWAPlanner(DWAParams(forecast={"margin": 0.15})).plan(occ, f, straight_path(), 0.3, 0.0)
    straight = (np.abs(wide.samples[:, 1]) < 1e-9) & (wide.samples[:, 0] > 0.1)
    assert not wide.admissible[straight].any()


def test_dwa_forecast_clearance_cost_prefers_distance_to_predicted_occupancy():
    occ = np.zeros((64, 64))
    f = np.zeros((TAU, 64, 64))
    for k in range(TAU):
        block(f[k], 0.3, 1.5, 0.45, 0.55)  # predicted occupancy on the left, not blocking
    r = DWAPlanner(DWAParams(w_forecast_clearance=2.0)).plan(occ, f, straight_path(), 0.3, 0.0)
    assert r.status == "ok" and r.omega < 0.0  # steers away (right)
    assert r.cost_terms["forecast_clearance"].max() > 0.0


def test_extrapolate_layers_continues_cellwise_motion_and_keeps_static_cells():
    from forte_gym.mapping.extrapolate import extrapolate_layers

    early = np.zeros((64, 64), dtype=bool)
    last = np.zeros((64, 64), dtype=bool)
    early[10, 20] = last[10, 25] = True  # a cell moving +5 columns over the lag
    early[40, 5] = last[40, 5] = True  # a static cell
    out = extrapolate_layers(early, last, 5, 10, 9.0)
    assert out.shape == (10, 64, 64)
    assert out[4, 10, 30] and out[9, 10, 35] and not out[9, 10, 25]
    assert out[:, 40, 5].all()
    # a match farther than max_shift is treated as static
    assert extrapolate_layers(early, last, 5, 3, 2.0)[2, 10, 25]


def test_extrapolate_layers_on_a_stack_equals_one_call_per_forecast():
    """N forecasts continued at once (the samples DWA reads as hypotheses) give what N calls
    give, including an empty early layer (no motion) and an empty last layer (nothing)."""
    from forte_gym.mapping.extrapolate import extrapolate_layers

    rng = np.random.default_rng(3)
    early = rng.random((8, 64, 64)) < 0.03
    last = rng.random((8, 64, 64)) < 0.03
    early[2] = False
    last[5] = False
    stacked = extrapolate_layers(early, last, 5, 10, 9.0)
    assert stacked.shape == (8, 10, 64, 64)
    for j in range(8):
        np.testing.assert_array_equal(stacked[j], extrapolate_layers(early[j], last[j], 5, 10, 9.0))
    # the cell of sample 0 moves on its own; the same cell in sample 1, static there, stays
    e, la = np.zeros((2, 64, 64), bool), np.zeros((2, 64, 64), bool)
    e[0, 10, 20] = la[0, 10, 25] = la[1, 10, 25] = e[1, 10, 25] = True
    out = extrapolate_layers(e, la, 5, 10, 9.0)
    assert out[0, 9, 10, 35] and not out[0, 9, 10, 25] and out[1, :, 10, 25].all() and not out[1, 9, 10, 35]


def test_dwa_extrapolated_forecast_sees_a_crosser_past_the_horizon():
    """A cell-wise moving occupancy whose path crosses the robot's line only after 1 s is
    caught by a 2 s rollout with extrapolation, but not by the held last layer."""
    occ = np.zeros((64, 64))
    f = np.zeros((TAU, 64, 64))
    for k in range(TAU):  # crossing from the right at 1 m/s toward y = 0 at x = 0.9 m
        block(f[k], 0.85, 0.95, -1.95 + 0.1 * (k + 1), -1.85 + 0.1 * (k + 1))
    held = DWAPlanner(DWAParams(n_steps=20, forecast={"beyond_horizon": "hold"})).plan(occ, f, straight_path(), 0.5, 0.0)
    ext = DWAPlanner(DWAParams(n_steps=20, forecast={"beyond_horizon": "extrapolate"})).plan(
        occ, f, straight_path(), 0.5, 0.0)
    fast_straight = lambda r: (np.abs(r.samples[:, 1]) < 1e-9) & (r.samples[:, 0] > 0.45)  # noqa: E731
    assert held.admissible[fast_straight(held)].any()
    assert not ext.admissible[fast_straight(ext)].any()


def test_dwa_local_costmap_sees_beside_the_robot():
    """A pedestrian at the robot's left, reaching behind it (x < 0, outside the forward OGM;
    here o_t is left empty as if it saw nothing): without the local map DWA follows a path
    bending left straight into it; with the robot-centred local map it keeps the disc clear."""
    from forte_gym.planning.dwa import LOCAL_GRID

    cx, cy, rr = -0.05, 0.5, 0.25
    lc = LOCAL_GRID.cell_centers()
    local = (np.hypot(lc[..., 0] - cx, lc[..., 1] - cy) < rr).astype(np.float64)
    path_left = np.column_stack([np.linspace(0.0, 0.5, 21), np.linspace(0.0, 2.0, 21)])
    p = DWAParams(n_steps=20)
    blind = DWAPlanner(p).plan(np.zeros((64, 64)), None, path_left, 0.3, 0.8)
    seen = DWAPlanner(p).plan(np.zeros((64, 64)), None, path_left, 0.3, 0.8, local_map=local)

    def gap(traj):  # surface distance robot centre -> disc
        return np.hypot(traj[:, 0] - cx, traj[:, 1] - cy).min() - rr

    assert gap(blind.best_trajectory) < 0.18  # the robot disc would overlap the pedestrian
    assert seen.status == "ok" and seen.admissible.sum() < blind.admissible.sum()
    assert gap(seen.best_trajectory) >= 0.18
    for t in seen.trajectories[seen.admissible]:
        assert gap(t[1:]) >= 0.18 - 0.05 - 1e-9  # the grid rule: radius + half a cell


def test_dwa_path_distance_matches_projection():
    from forte_gym.planning.dwa import path_distance, project_on_path

    rng = np.random.default_rng(0)
    path = np.cumsum(rng.normal(0.1, 0.05, (15, 2)), axis=0)
    pts = rng.uniform(-1, 2, (200, 2))
    assert np.allclose(path_distance(pts, path), project_on_path(pts, path)[0])
    assert path_distance(np.array([[1.0, 1.0]]), np.array([[0.0, 0.0], [2.0, 0.0]]))[0] == pytest.approx(1.0)


def test_dwa_least_penetration_fallback():
    """A pedestrian-sized occupancy comes head-on, offset 0.3 m to the left, fast enough that
    every rollout (braking included) meets the inflated forecast: status static_only. The
    recovery picks the rollout of least worst-case overlap (it veers right, away from the
    occupancy)."""
    f = np.zeros((TAU, 64, 64))
    c = G.cell_centers()
    for k in range(1, TAU + 1):
        f[k - 1][np.hypot(c[..., 0] - (1.3 - 0.15 * k), c[..., 1] - 0.3) < 0.2] = 1
    occ = np.zeros((64, 64))
    base = dict(v_cmd_min=0.0, n_steps=TAU)
    least = DWAPlanner(DWAParams(**base)).plan(occ, f, straight_path(), 0.5, 0.0)
    assert least.status == "static_only"
    pen = least.cost_terms["penetration"]
    assert pen[least.best_index] == pytest.approx(pen[least.admissible].min())
    assert pen[least.best_index] < pen[least.admissible].max()
    assert least.omega < 0.0  # away from the occupancy on the left


def test_dwa_risk_speed_prefers_slow_rollouts():
    """risk_speed = 0 drives at full speed on a free path; risk_speed = 1 makes slow
    rollouts cheaper (the robot approaches a risky guidance path cautiously)."""
    occ = np.zeros((64, 64))
    fast = DWAPlanner(DWAParams(n_steps=20)).plan(occ, None, straight_path(), 0.5, 0.0)
    slow = DWAPlanner(DWAParams(n_steps=20)).plan(occ, None, straight_path(), 0.5, 0.0, risk_speed=1.0)
    assert fast.v == pytest.approx(0.5) and slow.v < fast.v
    assert slow.cost_terms["risk_speed"][slow.best_index] == pytest.approx(slow.v / 0.5)


def test_teb_local_costmap_sees_beside_the_robot():
    """A guidance path bending left through a pedestrian at the robot's left (mostly outside
    the forward OGM; o_t empty): blind, TEB drives on ("ok"); with the local map it reports
    the band infeasible and brakes."""
    from forte_gym.planning.dwa import LOCAL_GRID

    cx, cy, rr = 0.1, 0.45, 0.25
    lc = LOCAL_GRID.cell_centers()
    local = (np.hypot(lc[..., 0] - cx, lc[..., 1] - cy) < rr).astype(np.float64)
    path = np.column_stack([np.linspace(0.0, 0.3, 21), np.linspace(0.0, 2.0, 21)])
    blind = TEBPlanner().plan(np.zeros((64, 64)), None, path, 0.2, 0.5)
    seen = TEBPlanner().plan(np.zeros((64, 64)), None, path, 0.2, 0.5, local_map=local)
    assert blind.status == "ok" and seen.status == "infeasible"
    assert seen.v <= blind.v and seen.v == pytest.approx(0.1)  # decelerating at acc_v
