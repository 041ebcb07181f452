"""The space-time lattice search: known answers (a crossing walker, a head-on walker in a
corridor, a wall, an empty scene, the goal, the time index of the forecast cost), its robot
model against MPPI's, the beam's selection and the policy wiring."""
from __future__ import annotations

import numpy as np
import pytest
from test_planning_mppi import (
    R_WALKER,
    TAU,
    disc_layers,
    drive_toward_wall,
    env_actions,
    follow_curve,
    straight,
)

from forte_gym.mapping.grid import DEFAULT_GRID, WIDE_GRID
from forte_gym.planning.lattice import (
    LatticeParams,
    LatticePlanner,
    advance,
    children,
    commands,
    forecast_clearance_at,
    select_beam,
    step_costs,
)
from forte_gym.planning.mppi import rollout
from forte_gym.sim.robot import DiffDriveRobot
from forte_gym.spec import DEFAULT_ROBOT

GOAL = np.array([6.0, 0.0])


def params(**kw) -> LatticeParams:
    return LatticeParams.from_kwargs(**kw)


def plan(planner: LatticePlanner, forecast, path=None, v=0.5, w=0.0, o_t=None, goal=GOAL):
    o_t = np.zeros((64, 64)) if o_t is None else o_t
    return planner.plan(o_t, forecast, straight() if path is None else path, v, w, local_map=np.zeros((64, 64)),
                        forecast_grid=WIDE_GRID, goal=goal)


def test_primitives_are_the_robot_model():
    """A primitive holds one command for a segment: every child's steps are MPPI's rollout (the env
    robot's smoother and arcs) of that command from its parent's state; the commands are every
    speed level (stop and a small reverse included) with every turn level."""
    p = params()
    cmds = commands(p)
    assert len(cmds) == (len(p.speed_levels) + 1) * len(p.turn_levels)
    assert {0.0, p.v_max, p.v_cmd_min} <= set(cmds[:, 0]) and {-p.omega_max, 0.0, p.omega_max} <= set(cmds[:, 1])
    X = np.array([[0.3, -0.2, 0.4, 0.2, -0.3], [0.0, 0.0, 0.0, 0.0, 0.0]])
    Y, parent = children(X, p)
    C = len(cmds)
    assert Y.shape == (2 * C, p.segment_steps, 5) and list(parent) == [0] * C + [1] * C
    for i in (0, 5, C + 3, 2 * C - 1):
        x, cmd = X[parent[i]], cmds[i % C]
        reached, st = rollout(np.tile(cmd, (1, p.segment_steps, 1)), x[3], x[4], p.maps_params())
        c, s_ = np.cos(x[2]), np.sin(x[2])
        dx, dy, dth = st[0, 1:].T
        np.testing.assert_allclose(Y[i, :, 0], x[0] + c * dx - s_ * dy, atol=1e-9)
        np.testing.assert_allclose(Y[i, :, 1], x[1] + s_ * dx + c * dy, atol=1e-9)
        np.testing.assert_allclose(Y[i, :, 2], x[2] + dth, atol=1e-9)
        np.testing.assert_allclose(Y[i, :, 3:], reached[0], atol=1e-9)
    # and advance, step by step, is the env's robot
    robot = DiffDriveRobot(DEFAULT_ROBOT)
    robot.reset(np.zeros(3))
    robot.velocity = np.array([0.2, -0.3])
    S = np.array([[0.0, 0.0, 0.0, 0.2, -0.3]])
    for vc, wc in [(0.3, 0.0), (0.4, 0.3), (0.5, 0.6), (0.4, 0.3), (0.3, 0.0)]:
        S = advance(S, np.array([vc]), np.array([wc]), p)
        for _ in range(p.substeps):
            robot.step(vc, wc, p.model_dt / p.substeps)
        np.testing.assert_allclose(S[0, :2], robot.pose[:2], atol=1e-6)
        np.testing.assert_allclose(S[0, 3:], robot.velocity, atol=1e-9)


def test_forecast_cost_is_read_at_the_step_the_state_is_reached():
    """A state on a cell occupied only in layer k - 1 costs a collision at step k and nothing at
    steps k - 1 and k + 1; the collision is discounted by its step."""
    p = params(n_steps=20, forecast_clearance=0.0, forecast={"margin": 0.0}, w_static_margin=0.0)
    planner = LatticePlanner(p)
    X = np.array([[1.05, 0.55, 0.0, 0.5, 0.0]])  # a cell centre
    cell = WIDE_GRID.point_to_cell(X[0, :2])
    k = 12
    occ = np.zeros((TAU, WIDE_GRID.size, WIDE_GRID.size))
    occ[k - 1, cell[0], cell[1]] = 1.0
    sm, _ = planner.search_maps(np.zeros((64, 64)), occ, straight(), GOAL, np.zeros((64, 64)), WIDE_GRID)
    costs = {kk: step_costs(X, kk, sm, p) for kk in (k - 1, k, k + 1)}
    assert costs[k][1][0] and not costs[k - 1][1][0] and not costs[k + 1][1][0]
    assert forecast_clearance_at(X, k, sm)[0] < 0.05
    np.testing.assert_allclose(costs[k][0][0], p.model_dt + p.w_forecast_collision * p.collision_discount ** (k - 1))
    np.testing.assert_allclose(costs[k - 1][0][0], p.model_dt)


def test_empty_scene_follows_the_path_at_full_speed():
    """No forecast occupancy, no walls: from rest the robot follows a gentle curve at ~v_max."""
    p = params()
    results, speeds, dists = follow_curve(LatticePlanner(p).plan)
    assert all(res.status == "ok" for res in results)
    assert np.mean(speeds) > 0.95 * p.v_max
    assert max(dists) < 0.1


def test_crossing_walker_slows_down_and_passes_behind():
    """A walker crosses 0.8 m ahead (1 m/s from the left, on the robot's line at t = 1.2 s): the
    first command brakes, the plan keeps out of the walker at every step and enters its lane
    only after it has left the robot's line."""
    p = params()
    t = 0.1 * np.arange(1, TAU + 1)
    walker = lambda tt: np.column_stack([np.full_like(tt, 0.8), 1.2 - tt])  # noqa: E731
    res = plan(LatticePlanner(p), disc_layers(walker(t)))
    assert res.status == "ok" and res.v < 0.45
    xy = res.trajectory[1:, :2]
    tt = 0.1 * np.arange(1, p.n_steps + 1)
    assert (np.hypot(*(xy - walker(tt)).T) > DEFAULT_ROBOT.radius + R_WALKER).all()
    lane = np.flatnonzero(xy[:, 0] > 0.8 - (DEFAULT_ROBOT.radius + R_WALKER))
    assert len(lane) and walker(tt[lane[:1]])[0, 1] < -(DEFAULT_ROBOT.radius + R_WALKER)


def corridor(grid, half_width: float = 1.25) -> np.ndarray:
    c = grid.cell_centers()
    return ((np.abs(c[..., 1]) > half_width) & (np.abs(c[..., 1]) < half_width + 0.2)).astype(np.float64)


def test_head_on_walker_in_a_corridor_is_passed_aside():
    """A 2.5 m corridor, a walker coming head-on on the robot's line at 1 m/s from 2.6 m: every
    straight or braking sequence meets it within 2.5 s. The plan moves aside and clears it at
    every step without touching a wall: the beam keeps the states that turned away early,
    although they look worse at first (off the path), because the braking foresight ranks the
    states standing in the walker's way below them."""
    p = params()
    t = 0.1 * np.arange(1, TAU + 1)
    walker = lambda tt: np.column_stack([2.6 - 1.0 * tt, np.zeros_like(tt)])  # noqa: E731
    f = np.clip(disc_layers(walker(t)) + corridor(WIDE_GRID)[None], 0.0, 1.0)
    res = plan(LatticePlanner(p), f, o_t=corridor(DEFAULT_GRID))
    assert res.status == "ok"
    xy = res.trajectory[1:, :2]
    tt = 0.1 * np.arange(1, p.n_steps + 1)
    past = np.minimum(tt, t[-1])  # the walker holds its last layer's position beyond 2 s at most
    assert (np.hypot(*(xy - walker(past)).T) > DEFAULT_ROBOT.radius + R_WALKER).all()
    assert np.abs(xy[:, 1]).max() > DEFAULT_ROBOT.radius + R_WALKER - 0.05  # it moved aside
    assert (np.abs(xy[:, 1]) < 1.25 - DEFAULT_ROBOT.radius).all()  # and stayed off the walls
    # without the foresight, a beam of the cheapest states does not find it
    blind = plan(LatticePlanner(params(braking_weight=0.0)), f, o_t=corridor(DEFAULT_GRID))
    assert blind.status == "forecast_hit" and blind.cost > res.cost + p.w_forecast_collision / 2


def test_static_wall_is_never_entered():
    """A wall across the guidance path 1.2 m ahead: closed loop on the env's robot for 4 s, the
    robot stops short of it although the path runs through."""
    _, robot = drive_toward_wall(LatticePlanner(params()).plan)
    assert robot.velocity[0] < 0.05


def test_goal_within_reach_is_an_arrival():
    """The goal 0.8 m ahead, nothing around: the plan arrives (status "arrived") at the least
    time the speed limit allows and costs that time."""
    p = params()
    empty = np.zeros((TAU, WIDE_GRID.size, WIDE_GRID.size))
    goal = np.array([0.8, 0.0])
    res = plan(LatticePlanner(p), empty, straight(0.8), v=0.5, goal=goal)
    assert res.status == "arrived"
    end = res.trajectory[-1, :2]
    assert np.hypot(*(end - goal)) <= p.goal_tolerance
    steps = len(res.controls)
    assert steps == int(np.ceil((0.8 - p.goal_tolerance) / (p.v_max * p.model_dt) - 1e-9))
    assert res.cost < steps * p.model_dt + 0.2


def test_beam_keeps_a_slow_state_beside_cheaper_fast_ones():
    """Duplicates on the lattice keep their cheapest; the round robin keeps a slow state that the
    cheapest-first rule alone would drop."""
    p = params(beam_width=4, greedy_share=0.5)
    fast = np.array([[1.0 + 0.05 * i, 0.0, 0.0, 0.5, 0.0] for i in range(5)])  # one square, one band
    slow = np.array([[0.6, 0.0, 0.0, 0.0, 0.0]])
    X = np.concatenate([fast, fast[:1], slow])
    f = np.concatenate([np.arange(5.0), [-1.0], [100.0]])
    sel = select_beam(X, f, p)
    assert len(sel) == 4 and 5 in sel and 0 not in sel  # the duplicate with the lower f won
    assert 6 in sel  # the slow state, last by f, is kept
    assert 6 not in select_beam(X, f, params(beam_width=4, greedy_share=1.0))


def test_deterministic_and_stateless():
    p = params()
    f = disc_layers(np.column_stack([np.full(TAU, 1.5), 1.0 - 0.1 * np.arange(TAU)]))
    a, b = plan(LatticePlanner(p), f, v=0.3), plan(LatticePlanner(p), f, v=0.3)
    assert a.v == b.v and a.omega == b.omega
    np.testing.assert_array_equal(a.trajectory, b.trajectory)


def test_policy_builds_forte_lattice_and_drives_the_env():
    from forte_gym.config import ConfigError
    from forte_gym.planning.registry import LatticeLocal
    from policies import available_methods, make_policy

    assert available_methods()["forte-lattice"].local_planner == "ST-lattice"
    pol = make_policy("forte-lattice", predictor="copy-last", lattice={"beam_width": 64})
    st = pol._states[0]
    assert isinstance(st.local, LatticeLocal) and st.local.planner.params.beam_width == 64
    assert st.local.planner.params.v_max == DEFAULT_ROBOT.v_max
    with pytest.raises(ConfigError):
        make_policy("forte-lattice", lattice={"v_max": 1.0})

    options = {"predictor": "copy-last", "lattice": {"beam_width": 64}}
    a, b = env_actions("forte-lattice", **options), env_actions("forte-lattice", **options)
    np.testing.assert_array_equal(a, b)
    assert (a[:, 0] >= -0.15 - 1e-6).all() and (a[:, 0] <= 0.5 + 1e-6).all()
