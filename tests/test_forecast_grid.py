"""The wide forecast grid (ForteConfig.forecast_grid="wide"): geometry, the local
planners' checks on it, a walker beside the robot entering the oracle's wide forecast, and the
TEB-like band's forecast margin."""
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
    p = DWAParams(forecast={"margin": 0.1})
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


# --- the TEB-like band reads the forecast through its ForecastReading ----------------------------

def test_teb_keeps_its_forecast_margin_from_the_forecast():
    """The band's forecast term wants d = robot_radius + forecast.margin (0.12 m by default, as
    o_t's min_obstacle_dist), its clearance fields capped at 2 d; o_t keeps min_obstacle_dist.
    Past the horizon the band holds the last layer, the only reading it implements."""
    p = TEBParams()
    assert p.forecast.margin == p.min_obstacle_dist == 0.12 and p.forecast.beyond_horizon == "hold"
    ref = np.column_stack([np.linspace(0, 2, p.n_poses), np.zeros(p.n_poses)])
    args = (ref, np.zeros(p.n_poses), np.full((64, 64), 2.0), DEFAULT_GRID, np.zeros((TAU, 64, 64)), 0.0, 0.0)
    pb = build_problem(*args, p)
    assert pb.d_forecast == pb.d_min == pytest.approx(p.robot_radius + 0.12)
    wide = build_problem(*args, TEBParams(forecast={"margin": 0.3}))
    assert wide.d_forecast == pytest.approx(p.robot_radius + 0.3) and wide.d_min == pb.d_min
    assert wide.dynamic.max() == pytest.approx(2 * (p.robot_radius + 0.3))  # an empty layer: the cap
    assert wide.clearance.max() == pytest.approx(2 * pb.d_min)
    with pytest.raises(ValueError, match="beyond_horizon"):
        TEBParams(forecast={"beyond_horizon": "extrapolate"})
