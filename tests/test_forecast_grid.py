"""The wide forecast grid (ForteConfig.forecast_grid="wide"): geometry, the local
planners' checks on it, and a walker beside the robot entering the oracle's wide forecast."""
from __future__ import annotations

import numpy as np
import pytest

from envs.base import ForteEnv, Scenario
from forte_gym.config import ConfigError
from forte_gym.mapping.grid import DEFAULT_GRID, LOCAL_GRID, WIDE_GRID, GridSpec, sub_grid_slices
from forte_gym.planning.dwa import DWAParams, forecast_check
from forte_gym.planning.protocol import PlanContext
from forte_gym.planning.teb import TEBParams, build_problem
from forte_gym.sim.crowd import PedestrianSpec
from forte_gym.sim.world import StaticWorld, rectangle_segments
from policies import make_policy
from policies.forte import ForteConfig

TAU = 10


def test_forward_grid_is_the_wide_grids_sub_block():
    rows, cols = sub_grid_slices(WIDE_GRID, DEFAULT_GRID)
    assert (rows, cols) == (slice(32, 96), slice(16, 80))
    assert np.allclose(WIDE_GRID.cell_centers()[rows, cols], DEFAULT_GRID.cell_centers())
    # x in [-3.2, 6.4), y in [-4.8, 4.8)
    assert (WIDE_GRID.x_min, WIDE_GRID.x_max, WIDE_GRID.y_min, WIDE_GRID.y_max) == pytest.approx((-3.2, 6.4, -4.8, 4.8))
    assert sub_grid_slices(WIDE_GRID, LOCAL_GRID) == (slice(0, 64), slice(16, 80))
    with pytest.raises(ValueError, match="lattice"):
        sub_grid_slices(WIDE_GRID, GridSpec(x_min=0.05))
    with pytest.raises(ValueError, match="inside"):
        sub_grid_slices(DEFAULT_GRID, WIDE_GRID)
    with pytest.raises(ValueError, match="resolution"):
        sub_grid_slices(WIDE_GRID, GridSpec(resolution=0.05))


def _wide_layers_with_cell(x: float, y: float) -> np.ndarray:
    fc = np.zeros((TAU, WIDE_GRID.size, WIDE_GRID.size))
    i, j = WIDE_GRID.point_to_cell(np.array([x, y]))
    fc[:, i, j] = 1.0
    return fc


def test_dwa_checks_a_rollout_against_occupancy_behind_the_forward_grid():
    # occupancy in the cell centred at (-0.25, 0.05), 0.2 m behind the forward grid's edge x = 0;
    # a pose at (0.02, 0.0) (cell centre (0.05, 0.05)) is about 0.3 m from it, within
    # r_f = 0.18 + 0.1 + 0.05 = 0.33 m
    p = DWAParams(forecast_margin=0.1)
    fc = _wide_layers_with_cell(-0.25, 0.05)
    pts = np.tile(np.array([[0.02, 0.0]]), (1, TAU, 1))  # (S=1, T, 2)
    wide = forecast_check(pts, fc, p, WIDE_GRID)
    assert wide.hit.tolist() == [True] and wide.first_hit.tolist() == [0]
    assert 0.0 < wide.penetration[0] < 0.05
    rows, cols = sub_grid_slices(WIDE_GRID, DEFAULT_GRID)
    forward = forecast_check(pts, fc[:, rows, cols], p)  # the forward crop holds nothing of it
    assert forward.hit.tolist() == [False]


def test_plan_context_hands_the_local_planner_the_wide_forecast():
    fwd = np.zeros((TAU, 64, 64))
    wide = _wide_layers_with_cell(-1.0, 2.0)
    base = dict(o_t=np.zeros((64, 64)), goal=np.array([3.0, 0.0]), v=0.0, omega=0.0)
    ctx = PlanContext(forecast=fwd, local_forecast=wide, local_forecast_grid=WIDE_GRID, **base)
    f, g = ctx.local_planner_forecast()
    assert f is wide and g == WIDE_GRID
    f, g = PlanContext(forecast=fwd, **base).local_planner_forecast()
    assert f is fwd and g is None


def test_teb_reads_the_forecast_on_its_own_grid():
    p = TEBParams()
    ref = np.column_stack([np.linspace(0, 2, p.n_poses), np.zeros(p.n_poses)])
    args = (ref, np.zeros(p.n_poses), np.full((64, 64), 2.0), DEFAULT_GRID)
    pb = build_problem(*args, _wide_layers_with_cell(-1.0, 0.0), 0.0, 0.0, p, WIDE_GRID)
    assert pb.grid == WIDE_GRID and pb.dynamic.shape[1:] == (96, 96)
    assert build_problem(*args, np.zeros((TAU, 64, 64)), 0.0, 0.0, p).grid == p.grid


def test_forecast_grid_is_validated():
    with pytest.raises(ConfigError, match="forecast_grid"):
        ForteConfig(predictor="oracle", forecast_grid="round")
    with pytest.raises(ConfigError, match="builds its grids from the scans"):
        ForteConfig(predictor="vdt", forecast_grid="wide")  # fixed position embedding: its grid only
    assert ForteConfig(predictor="cv-track", forecast_grid="wide").forecast_grid == "wide"
    assert ForteConfig(predictor="ldm", forecast_grid="wide").forecast_grid == "wide"  # fully convolutional
    assert ForteConfig().forecast_grid == "forward"  # the paper's


class _BesideScenario(Scenario):
    """Robot at (0, 0) facing +x in a 14 m x 12 m box; one walker 0.8 m behind and 4.3 m to the
    left, walking to the right along x = -0.8, 100 to 115 deg off the heading over the test:
    inside the LiDAR's 270 deg, outside the forward grid (x >= 0)."""

    name = "beside"
    robot_start = (0.0, 0.0, 0.0)
    time_limit = 30.0
    goal = (5.0, 0.0)
    n_pedestrians = 1

    def build_world(self, p):
        return StaticWorld(rectangle_segments(-6.0, -6.0, 8.0, 6.0))

    def sample_pedestrians(self, rng, p):
        return [PedestrianSpec((-0.8, 4.3), ((-0.8, -4.0),), speed=1.0, radius=0.25, depart_time=0.0)]


@pytest.mark.parametrize("predictor", ["oracle", "cv-track", "ldm"])  # ldm: the shipped weights, run on 96 x 96
def test_a_walker_beside_the_robot_enters_the_wide_forecast_only(predictor):
    results = {}
    for grid in ("forward", "wide"):
        env = ForteEnv(scenario=_BesideScenario(), lidar={"noise_std": 0.0})
        pol = make_policy("forte-dwa", predictor=predictor, forecast_grid=grid).attach_env(env)
        obs, _ = env.reset(seed=0)
        for k in range(6):  # cv-track needs a few frames of the walker's motion
            a, _ = pol.predict({kk: v[None] for kk, v in obs.items()}, episode_start=np.array([k == 0]))
            obs, *_ = env.step(np.zeros(2, np.float32))  # the robot stays put; the walker closes in
        a, _ = pol.predict({kk: v[None] for kk, v in obs.items()}, episode_start=np.array([False]))
        st = pol._states[0]
        results[grid] = (pol.last_records[0].forecast, st)
    fwd_forecast, _ = results["forward"]
    assert fwd_forecast.shape == (TAU, 64, 64) and fwd_forecast.max() < 0.5  # nothing of it ahead
    wide_fwd, _ = results["wide"]
    assert wide_fwd.shape == (TAU, 64, 64) and wide_fwd.max() < 0.5  # TSR's forward sub-block: the same
    # the local planner's wide forecast marks the walker behind-left of the robot at every k
    env = ForteEnv(scenario=_BesideScenario(), lidar={"noise_std": 0.0})
    pol = make_policy("forte-dwa", predictor=predictor, forecast_grid="wide").attach_env(env)
    captured = []
    orig = pol._states[0].local.plan
    pol._states[0].local.plan = lambda ctx, g: (captured.append(ctx), orig(ctx, g))[1]
    obs, _ = env.reset(seed=0)
    for k in range(12):
        a, _ = pol.predict({kk: v[None] for kk, v in obs.items()}, episode_start=np.array([k == 0]))
        obs, *_ = env.step(np.zeros(2, np.float32))
    ctx = captured[-1]
    assert ctx.local_forecast_grid == WIDE_GRID and ctx.local_forecast.shape == (TAU, 96, 96)
    centres = WIDE_GRID.cell_centers()
    for k in (0, TAU - 1):
        occ = centres[ctx.local_forecast[k] >= 0.5]
        assert len(occ) > 0, k
        assert occ[:, 0].max() < 0.0  # all of it behind the robot's axle line
        assert np.abs(occ[:, 0] + 0.8).min() < 0.35  # the walker's near arc, x about -0.8 + 0.25
    # the walker moves right (-y) over the horizon, about 1 m/s x 0.9 s between layers 1 and 10
    y0 = centres[ctx.local_forecast[0] >= 0.5][:, 1].mean()
    y9 = centres[ctx.local_forecast[TAU - 1] >= 0.5][:, 1].mean()
    assert 0.5 < y0 - y9 < 1.3


# --- the TEB-like band against the time-matched forecast, and its DWA fallback ----------------

def _straight_band(p: TEBParams, v: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Poses x_i = v * 0.1 * i on y = 0 and dT_i = 0.1 s: pose i (time 0.1 i) meets layer i - 1."""
    n = 12
    poses = np.zeros((n, 3))
    poses[:, 0] = v * 0.1 * np.arange(n)
    return poses, np.full(n - 1, 0.1)


def test_band_forecast_check_is_time_matched():
    from forte_gym.planning.teb import band_forecast_check

    p = TEBParams()
    poses, dts = _straight_band(p)

    def check(poses, dts, forecast, p):  # the band's problem holds the forecast's clearance fields
        return band_forecast_check(poses, dts, build_problem(poses[:, :2], np.zeros(len(poses)), np.full((64, 64), 2.0),
                                                             DEFAULT_GRID, forecast, 0.0, 0.0, p))

    late = np.zeros((TAU, 64, 64))
    late[TAU - 1, 5, 32] = 1.0  # cell centre (0.55, 0.05), where pose 10 is at t = 1.0 s
    chk = check(poses, dts, late, p)
    assert chk.hit and chk.first_hit == 9 and chk.layer[9] == 9
    assert chk.penetration == pytest.approx(p.robot_radius + p.forecast_check_margin + 0.05)  # same cell
    early = np.zeros((TAU, 64, 64))
    early[0, 5, 32] = 1.0  # the same cell at k = 1: the band is 0.5 m short of it then
    assert not check(poses, dts, early, p).hit
    # pose 11 (t = 1.1 s) is past the 1 s horizon: not checked
    assert not np.isfinite(check(poses, dts, late, p).clearance[10])


def _walled_context(blocked: bool) -> PlanContext:
    fc = np.zeros((TAU, 64, 64))
    if blocked:  # predicted occupancy across the path, 0.6-0.7 m ahead, |y| <= 0.4 m, all the horizon
        fc[:, 6, 28:37] = 1.0
    return PlanContext(o_t=np.zeros((64, 64)), forecast=fc, goal=np.array([3.0, 0.0]), v=0.3, omega=0.0)


def test_teb_with_fallback_drives_dwa_when_the_band_meets_the_forecast():
    from forte_gym.planning.protocol import Guidance
    from forte_gym.planning.registry import TEBWithFallback, make_local
    from forte_gym.spec import CONTROL_DT, DEFAULT_ROBOT

    path = np.column_stack([np.linspace(0, 3, 31), np.zeros(31)])
    guid = Guidance(path)

    def planners():
        teb = make_local("teb", {}, DEFAULT_ROBOT, CONTROL_DT, TAU)
        dwa = make_local("dwa", {"forecast_margin": 0.1}, DEFAULT_ROBOT, CONTROL_DT, TAU)
        return TEBWithFallback(teb, dwa), make_local("teb", {}, DEFAULT_ROBOT, CONTROL_DT, TAU), \
            make_local("dwa", {"forecast_margin": 0.1}, DEFAULT_ROBOT, CONTROL_DT, TAU)

    wrapped, teb, dwa = planners()
    clear = wrapped.plan(_walled_context(False), guid)
    alone = teb.plan(_walled_context(False), guid)
    assert clear.result.status == "ok" and clear.result.fallback is None
    assert (clear.v, clear.omega) == (alone.v, alone.omega)  # a free band drives itself

    wrapped, teb, dwa = planners()
    ctx = _walled_context(True)
    cmd = wrapped.plan(ctx, guid)
    assert cmd.result.status == "fallback" and cmd.result.fallback["band_check"].hit
    ref = dwa.plan(ctx, guid)
    assert (cmd.v, cmd.omega) == (ref.v, ref.omega)  # DWA's command, forecast check included
    assert cmd.result.fallback["dwa"].status == ref.result.status


def test_teb_fallback_switch_builds_the_wrapper():
    from forte_gym.planning.registry import TEBWithFallback

    pol = make_policy("forte-teb", predictor="copy-last", teb_fallback=True)
    assert isinstance(pol._states[0].local, TEBWithFallback)
    assert not isinstance(make_policy("forte-teb", predictor="copy-last")._states[0].local, TEBWithFallback)


def test_teb_risk_speed_lowers_the_bands_speed_limit():
    from forte_gym.planning.protocol import Guidance
    from forte_gym.planning.registry import make_local
    from forte_gym.spec import CONTROL_DT, DEFAULT_ROBOT

    path = np.column_stack([np.linspace(0, 3, 31), np.zeros(31)])
    v_t = 0.3  # the window reaches 0.3 +- acc_v * dt from here

    def speed(span, risk, cycles=6):
        ctx = PlanContext(o_t=np.zeros((64, 64)), forecast=np.zeros((TAU, 64, 64)), goal=np.array([3.0, 0.0]),
                          v=v_t, omega=0.0)
        teb = make_local("teb", {}, DEFAULT_ROBOT, CONTROL_DT, TAU, risk_speed_span=span)
        for _ in range(cycles):
            cmd = teb.plan(ctx, Guidance(path, risk=risk))
        return cmd.v

    step = DEFAULT_ROBOT.acc_v * CONTROL_DT
    cut = TEBParams().risk_speed_cut
    v_free = speed(None, 10.0)  # no span: the band speeds up on a free path
    assert v_free == pytest.approx(v_t + step, abs=1e-6)
    assert speed(10.0, -1.0) == pytest.approx(v_free)  # J_risk under eta: no slowing
    # r = 0.5: limit v_max (1 - 0.8 * 0.5) = 0.3 m/s; r = 1: 0.1 m/s, braking as fast as allowed
    assert speed(10.0, 5.0) == pytest.approx(min(v_t + step, DEFAULT_ROBOT.v_max * (1 - cut * 0.5)), abs=1e-6)
    assert speed(10.0, 20.0) == pytest.approx(max(v_t - step, DEFAULT_ROBOT.v_max * (1 - cut)), abs=1e-6)
    # the switch: only teb_risk_speed hands the TEB-like band the span
    assert make_policy("forte-teb", predictor="copy-last")._states[0].local.risk_speed_span is None
    assert make_policy("forte-teb", predictor="copy-last", teb_risk_speed=True)._states[0].local.risk_speed_span == 10.0
