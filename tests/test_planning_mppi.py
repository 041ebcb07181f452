"""MPPI local planner: known answers (a crossing walker, a wall, an empty scene, the time index of
the forecast critic), the robot model, determinism and the policy wiring."""
from __future__ import annotations

import numpy as np
import pytest

from forte_gym.mapping.grid import DEFAULT_GRID, LOCAL_GRID, WIDE_GRID
from forte_gym.planning.grid_search import obstacle_clearance
from forte_gym.planning.mppi import (
    MPPIParams,
    MPPIPlanner,
    PathField,
    forecast_layers,
    forecast_step_cost,
    layer_clearance,
    rollout,
    shift_controls,
    static_occupancy,
)
from forte_gym.sim.robot import DiffDriveRobot
from forte_gym.spec import DEFAULT_ROBOT

TAU = 20
R_WALKER = 0.25


def straight(length: float = 3.0) -> np.ndarray:
    xs = np.linspace(0.0, length, 31)
    return np.column_stack([xs, np.zeros_like(xs)])


def disc_layers(centres: np.ndarray, grid=WIDE_GRID, radius: float = R_WALKER) -> np.ndarray:
    """(L, H, W) forecast with a filled disc at each layer's centre (L, 2)."""
    c = grid.cell_centers()
    d = np.hypot(c[None, ..., 0] - centres[:, None, None, 0], c[None, ..., 1] - centres[:, None, None, 1])
    return (d < radius).astype(np.float64)


def params(**kw) -> MPPIParams:
    return MPPIParams.from_kwargs(**kw)


def test_rollout_matches_the_env_robot():
    """The planner's model is the env's DiffDriveRobot: smoother per substep, exact arcs."""
    p = params(n_steps=15)
    rng = np.random.default_rng(0)
    u = np.column_stack([rng.uniform(-0.4, 0.8, 15), rng.uniform(-2.0, 2.0, 15)])
    reached, states = rollout(u[None], 0.2, -0.3, p)
    robot = DiffDriveRobot(DEFAULT_ROBOT)
    robot.reset(np.zeros(3))
    robot.velocity = np.array([0.2, -0.3])
    for k in range(15):
        v, w = robot.clip_command(*u[k])
        for _ in range(p.substeps):
            robot.step(v, w, p.model_dt / p.substeps)
        np.testing.assert_allclose(states[0, k + 1, :2], robot.pose[:2], atol=1e-6)
        np.testing.assert_allclose(reached[0, k], robot.velocity, atol=1e-9)
    # commanding the reached velocities drives the same trajectory
    _, again = rollout(reached, 0.2, -0.3, p)
    np.testing.assert_allclose(again, states, atol=1e-9)


def test_forecast_cost_is_read_at_the_step_the_state_is_reached():
    """A sequence whose state k sits on a cell occupied only in layer k - 1 (time t + k dt) is
    costed at step k and at no other step; the same cell in the next layer costs nothing."""
    p = params(n_steps=20, forecast_clearance=0.0)
    xy = np.column_stack([0.5 * 0.1 * np.arange(1, 21), np.zeros(20)])[None]  # 0.05 m per step
    k = 12  # the state reached after 12 steps, at t + 1.2 s: layer 11
    cell = WIDE_GRID.point_to_cell(xy[0, k - 1])
    for layer_with_cell in (k - 1, k, k - 2):
        occ = np.zeros((TAU, WIDE_GRID.size, WIDE_GRID.size), dtype=bool)
        occ[layer_with_cell, cell[0], cell[1]] = True
        _, layer, beyond = forecast_layers(occ.astype(float), p, WIDE_GRID)
        assert beyond == 0 and list(layer) == list(range(20))
        hit, _ = forecast_step_cost(xy, layer_clearance(occ, WIDE_GRID.resolution), layer, WIDE_GRID, p)
        # states k - 6 .. k + 6 all lie within r_f of the cell (0.05 m apart): only the one
        # reached at the layer's instant is costed
        assert list(np.flatnonzero(hit[0])) == [layer_with_cell]
    # the total: one step in collision, discounted by its step
    from forte_gym.planning.mppi import CostMaps, cost_terms

    occ = np.zeros((TAU, WIDE_GRID.size, WIDE_GRID.size), dtype=bool)
    occ[k - 1, cell[0], cell[1]] = True
    states = np.zeros((1, 21, 3))
    states[0, 1:, :2] = xy[0]
    maps = CostMaps(PathField(straight(), 2.0, 0.05), None, None, None, LOCAL_GRID, layer_clearance(occ, 0.1),
                    np.arange(20), WIDE_GRID, 1.0)
    terms, f_hit, _ = cost_terms(np.full((1, 20, 2), [0.5, 0.0]), states, 0.0, maps, p)
    assert np.isclose(terms["forecast"][0], p.w_forecast_collision * p.collision_discount ** (k - 1)
                      + p.w_forecast_margin / 20)


def test_forecast_layers_past_the_horizon():
    """Past the forecast: held (the last layer) or extrapolated (the last layers' motion continued)."""
    centres = np.column_stack([np.full(TAU, 2.0), 1.0 - 0.1 * np.arange(TAU)])  # 1 m/s toward -y
    f = disc_layers(centres)
    p_hold = params(n_steps=25, forecast={"beyond_horizon": "hold"})
    p_ext = params(n_steps=25)  # MPPI's default reading extrapolates
    occ_h, layer_h, beyond = forecast_layers(f, p_hold, WIDE_GRID)
    assert beyond == 5 and list(layer_h[-6:]) == [19] * 6
    occ_e, layer_e, _ = forecast_layers(f, p_ext, WIDE_GRID)
    assert list(layer_e) == list(range(25)) and len(occ_e) == 25
    # step 25 (t + 2.5 s): the walker would be at y = 1.0 - 2.4 = -1.4 m; the last layer holds it
    # at -0.9 m; the cell-wise extrapolation moves the occupancy on toward -y
    y_last = WIDE_GRID.cell_to_point(np.argwhere(occ_h[19]))[:, 1].mean()
    y_ext = WIDE_GRID.cell_to_point(np.argwhere(occ_e[24]))[:, 1].mean()
    assert abs(y_last + 0.9) < 0.05 and -1.5 < y_ext < y_last - 0.25


def test_crossing_walker_slows_down_and_passes_behind():
    """A walker crosses 0.8 m ahead (1 m/s, from the left, on the robot's line at t = 1.2 s). Driving
    on at 0.5 m/s meets it; the planner slows down, and its sequence clears the walker at every
    step and passes the walker's line behind it within the horizon."""
    p = params()
    t = 0.1 * np.arange(1, TAU + 1)
    walker = lambda tt: np.column_stack([np.full_like(tt, 0.8), 1.2 - tt])  # noqa: E731
    f = disc_layers(walker(t))
    o_t = np.zeros((64, 64))
    local_map = np.zeros((64, 64))
    planner = MPPIPlanner(p, seed=3)
    res = planner.plan(o_t, f, straight(), 0.5, 0.0, local_map=local_map, forecast_grid=WIDE_GRID,
                       goal=np.array([6.0, 0.0]))
    assert res.v < 0.45  # the first command brakes
    xy = res.trajectory[1:, :2]
    tt = 0.1 * np.arange(1, p.n_steps + 1)
    d = np.hypot(*(xy - walker(tt)).T)
    assert (d > DEFAULT_ROBOT.radius + R_WALKER).all()
    # the forecast critic sees no step of the chosen sequence inside the inflated forecast
    occ, layer, _ = forecast_layers(f, p, WIDE_GRID)
    hit, _ = forecast_step_cost(res.trajectory[None, 1:, :2], layer_clearance(occ, 0.1), layer, WIDE_GRID, p)
    assert not hit.any()
    # within the horizon it enters the walker's lane (|x - 0.8| < both radii), and only once the
    # walker has left the robot's line toward -y: it passes behind
    lane = np.flatnonzero(xy[:, 0] > 0.8 - (DEFAULT_ROBOT.radius + R_WALKER))
    assert len(lane) and walker(tt[lane[:1]])[0, 1] < -(DEFAULT_ROBOT.radius + R_WALKER)


def wall_frame(pose: np.ndarray, grid, wall_x: float) -> np.ndarray:
    """A wall x in [wall_x, wall_x + 0.2] (world) on ``grid`` in the robot frame of ``pose``."""
    c = grid.cell_centers()
    cw, sw = np.cos(pose[2]), np.sin(pose[2])
    xw = pose[0] + cw * c[..., 0] - sw * c[..., 1]
    return ((xw >= wall_x) & (xw <= wall_x + 0.2)).astype(np.float64)


def drive_toward_wall(plan, wall_x: float = 1.2, cycles: int = 40) -> list:
    """Closed loop on the env's robot from 0.5 m/s toward a wall across the straight guidance path
    (``wall_frame``); ``plan(o_t, forecast, path, v, omega, local_map=, goal=)`` is a planner's
    ``plan``. Every substep asserts that no pose comes closer to the wall than the robot's radius.
    Returns the cycles' results and the robot."""
    robot = DiffDriveRobot(DEFAULT_ROBOT)
    robot.reset(np.zeros(3))
    robot.velocity = np.array([0.5, 0.0])
    results = []
    for _ in range(cycles):
        pose = robot.pose.copy()
        o_t, lm = wall_frame(pose, DEFAULT_GRID, wall_x), wall_frame(pose, LOCAL_GRID, wall_x)
        res = plan(o_t, None, straight(), *robot.velocity, local_map=lm, goal=np.array([5.0, 0.0]))
        results.append(res)
        for _ in range(2):
            robot.step(*robot.clip_command(res.v, res.omega), 0.05)
            assert robot.pose[0] < wall_x - DEFAULT_ROBOT.radius
    return results, robot


def test_static_wall_is_never_entered():
    """A wall across the guidance path 1.2 m ahead: closed loop on the env's robot for 4 s, the
    robot stops short of it (no pose ever closer than its radius) although the path runs through."""
    p = params()
    results, _ = drive_toward_wall(MPPIPlanner(p, seed=0).plan)
    assert not any(res.status == "ok" and res.terms["static"] >= p.w_static_collision for res in results)


def follow_curve(plan, cycles: int = 40, settle: int = 10):
    """Closed loop on the env's robot along a gentle curve (y = 0.3 sin(x / 2)), no forecast
    occupancy and no walls; ``plan`` as in :func:`drive_toward_wall`, also given the forecast
    grid. Returns (the cycles' results, the speeds and the distances to the curve after the
    first ``settle`` cycles)."""
    s = np.linspace(0.0, 8.0, 81)
    path_world = np.column_stack([s, 0.3 * np.sin(s / 2.0)])
    robot = DiffDriveRobot(DEFAULT_ROBOT)
    robot.reset(np.array([0.0, 0.0, np.arctan2(0.15, 1.0)]))
    empty = np.zeros((TAU, WIDE_GRID.size, WIDE_GRID.size))
    field_ = PathField(path_world, 20.0, 0.05)
    results, speeds, dists = [], [], []
    for c in range(cycles):
        x, y, th = robot.pose
        rel = path_world - [x, y]
        path = np.column_stack([np.cos(th) * rel[:, 0] + np.sin(th) * rel[:, 1],
                                -np.sin(th) * rel[:, 0] + np.cos(th) * rel[:, 1]])
        path = np.vstack([[0.0, 0.0], path[np.argmin(np.hypot(*path.T)):]])
        res = plan(np.zeros((64, 64)), empty, path, *robot.velocity, local_map=np.zeros((64, 64)),
                   forecast_grid=WIDE_GRID, goal=path[-1])
        results.append(res)
        for _ in range(2):
            robot.step(*robot.clip_command(res.v, res.omega), 0.05)
        if c >= settle:
            speeds.append(robot.velocity[0])
            dists.append(field_.lookup(robot.pose[None, :2])[0][0])
    return results, speeds, dists


def test_empty_scene_follows_the_path_at_full_speed():
    """No forecast occupancy, no walls: from rest the robot follows the guidance path (a gentle
    curve) at ~v_max."""
    p = params()
    _, speeds, dists = follow_curve(MPPIPlanner(p, seed=0).plan)
    assert np.mean(speeds) > 0.95 * p.v_max
    assert max(dists) < 0.1


def test_static_occupancy_clears_vacated_cells():
    """A scan cell the forecast shows vacated (a walker moving off) is no wall; a wall stays."""
    p = params()
    lm = np.zeros((64, 64))
    lc = LOCAL_GRID.cell_centers()
    wall = (lc[..., 1] > 1.0) & (lc[..., 1] < 1.2)
    walker_now = np.hypot(lc[..., 0] - 1.0, lc[..., 1]) < R_WALKER
    lm[wall | walker_now] = 1.0
    centres = np.column_stack([np.full(TAU, 1.0), -0.1 * np.arange(1, TAU + 1)])
    wc = WIDE_GRID.cell_centers()
    f = disc_layers(centres) + ((wc[..., 1] > 1.0) & (wc[..., 1] < 1.2))[None]
    occ_f, _, _ = forecast_layers(f, p, WIDE_GRID)
    st = static_occupancy(lm, LOCAL_GRID, occ_f, WIDE_GRID, p)
    assert st[wall].all() and not st[walker_now & ~wall].any()
    assert (static_occupancy(lm, LOCAL_GRID, None, WIDE_GRID, p) == (lm >= 0.5)).all()


def test_seeded_and_deterministic():
    p = params(iterations=2)
    f = disc_layers(np.column_stack([np.full(TAU, 1.5), 1.0 - 0.1 * np.arange(TAU)]))
    args = (np.zeros((64, 64)), f, straight(), 0.3, 0.0)
    kw = {"local_map": np.zeros((64, 64)), "forecast_grid": WIDE_GRID, "goal": np.array([5.0, 0.0])}
    a, b = MPPIPlanner(p, seed=7), MPPIPlanner(p, seed=7)
    ra, rb = a.plan(*args, **kw), b.plan(*args, **kw)
    assert ra.v == rb.v and ra.omega == rb.omega
    np.testing.assert_array_equal(ra.controls, rb.controls)
    state = np.random.get_state()
    a.reset()
    assert a.plan(*args, **kw).v == ra.v  # reset: the same seed again, no warm start
    assert np.random.get_state()[1].tolist() == state[1].tolist()  # the global RNG is untouched
    np.testing.assert_allclose(shift_controls(ra.controls)[:-1], ra.controls[1:])


def test_policy_builds_forte_mppi():
    from forte_gym.planning.registry import MPPILocal
    from policies import FORTE_VARIANTS, available_methods, make_policy

    assert FORTE_VARIANTS["forte-dwa"][1] == {} and FORTE_VARIANTS["forte-teb"][1] == {"local_planner": "teb"}
    assert available_methods()["forte-mppi"].local_planner == "MPPI"
    pol = make_policy("forte-mppi", predictor="copy-last", mppi={"batch_size": 64})
    assert pol.config.planners["mppi"] == {"batch_size": 64}
    st = pol._states[0]
    assert isinstance(st.local, MPPILocal) and st.local.planner.params.batch_size == 64
    assert st.local.planner.params.v_max == DEFAULT_ROBOT.v_max  # limits from the robot spec
    from forte_gym.config import ConfigError

    with pytest.raises(ConfigError):
        make_policy("forte-mppi", mppi={"v_max": 1.0})  # a robot limit is not a planner knob
    with pytest.raises(ConfigError):
        make_policy("forte-mppi", mppi={"v_cmd_min": -0.5})  # below the robot's reverse limit


def env_actions(method: str, steps: int = 5, **options) -> np.ndarray:
    """The actions (steps, 2) of ``make_policy(method, **options)`` over the first control steps
    of ForteScenario2-v0 seed 0."""
    import gymnasium as gym

    import forte_gym  # noqa: F401  (registers the envs)
    from policies import make_policy

    env = gym.make("ForteScenario2-v0")
    pol = make_policy(method, **options).attach_env(env)
    obs, _ = env.reset(seed=0)
    acts = []
    for k in range(steps):
        a, _ = pol.predict(obs, episode_start=np.array([k == 0]))
        acts.append(a)
        obs, *_ = env.step(a)
    env.close()
    return np.array(acts)


def test_forte_mppi_drives_the_env():
    """A few control steps of FORTE (MPPI) in a scenario, seeded per episode: the same actions twice."""
    options = {"predictor": "copy-last", "mppi": {"batch_size": 64}}
    a, b = env_actions("forte-mppi", **options), env_actions("forte-mppi", **options)
    np.testing.assert_array_equal(a, b)
    assert (a[:, 0] >= -0.15 - 1e-6).all() and (a[:, 0] <= 0.5 + 1e-6).all()


def test_clearance_helper_agrees_with_obstacle_clearance():
    occ = np.zeros((3, 40, 40), dtype=bool)
    occ[0, 5, 5] = occ[2, 30, 10] = occ[2, 3, 33] = True
    lc = layer_clearance(occ, 0.1)
    np.testing.assert_allclose(lc[0], obstacle_clearance(occ[0], 0.1))
    assert np.isinf(lc[1]).all()
    np.testing.assert_allclose(lc[2], obstacle_clearance(occ[2], 0.1))


def test_arrival_ends_the_costs_and_heading_critic():
    """After a state within goal_tolerance of the goal, no forecast cost; the goal-heading critic
    is 0 within goal_heading_free of the goal's bearing and 1 facing straight away."""
    from forte_gym.planning.mppi import CostMaps, cost_terms

    p = params(n_steps=20, w_goal_heading=1.0)
    xy = np.column_stack([0.05 * np.arange(1, 21), np.zeros(20)])
    states = np.zeros((1, 21, 3))
    states[0, 1:, :2] = xy
    occ = np.zeros((TAU, WIDE_GRID.size, WIDE_GRID.size), dtype=bool)
    cell = WIDE_GRID.point_to_cell(xy[15])
    occ[15, cell[0], cell[1]] = True  # met at step 16, at x = 0.8 m
    clear = layer_clearance(occ, 0.1)
    u = np.full((1, 20, 2), [0.5, 0.0])

    def forecast_cost(goal):
        maps = CostMaps(PathField(straight(), 2.0, 0.05), goal, goal, None, LOCAL_GRID, clear, np.arange(20),
                        WIDE_GRID, 1.0)
        return cost_terms(u, states, 0.0, maps, p)[1][0]

    assert forecast_cost(np.array([3.0, 0.0])).any()  # the goal beyond: the hit counts
    assert not forecast_cost(np.array([0.5, 0.0])).any()  # arrived at step 10: it does not
    far = np.array([10.0, 0.0])
    maps = CostMaps(PathField(straight(), 2.0, 0.05), None, far, None, LOCAL_GRID, None, None, WIDE_GRID, 1.0)
    for yaw, expect in ((0.0, 0.0), (1.5, 0.0), (np.pi, 1.0)):
        st = states.copy()
        st[0, 1:, 2] = yaw
        assert np.isclose(cost_terms(u, st, 0.0, maps, p)[0]["goal_heading"][0], expect, atol=1e-3)
