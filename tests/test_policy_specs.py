"""The policy takes the robot, sensor and control period from its env.

Known answers: a wall 2 m ahead lands in the policy's o_t at x = 2 m whatever the LiDAR's
field of view; a no-return beam of a short-range LiDAR marks nothing; an env with
v_max = 0.3 m/s gets commands of at most 0.3 m/s from every planner.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import forte_gym  # noqa: F401
from envs.base import ForteEnv
from envs.scenario_base import Scenario, ScenarioParams
from forte_gym.config import ConfigError
from forte_gym.mapping.grid import DEFAULT_GRID
from forte_gym.sim.world import StaticWorld
from forte_gym.spec import RobotSpec, SensorSpec
from policies import make_policy


class WallAhead(Scenario):
    """Robot at the origin facing +x; one wall across x = 2.05 m (a cell centre); nothing else within 8 m."""

    name = "wall_ahead"
    goal = (1.5, 0.0)
    width = 20.0

    def build_world(self, p: ScenarioParams) -> StaticWorld:
        return StaticWorld([(2.05, -8.0, 2.05, 8.0)])

    def sample_pedestrians(self, rng, p):
        return []


def _policy_o_t(env: ForteEnv) -> np.ndarray:
    policy = make_policy("dwa-plain").attach_env(env)
    obs, _ = env.reset(seed=0)
    policy.predict(obs, episode_start=np.array([True]))
    return policy.last_records[0].o_t


def _wall_cells() -> np.ndarray:
    """The true o_t: the wall's column x in [2.0, 2.1) m over the grid's y extent."""
    g = DEFAULT_GRID
    want = np.zeros((g.size, g.size), np.float32)
    want[int(round((2.05 - g.x_min) / g.resolution)), :] = 1.0
    return want


@pytest.mark.parametrize("fov", [270.0, 180.0, 120.0])
def test_o_t_puts_the_wall_where_it_is_for_any_field_of_view(fov):
    env = ForteEnv(scenario=WallAhead(), lidar={"fov_deg": fov, "noise_std": 0.0})
    o_t = _policy_o_t(env)
    want = _wall_cells()
    g = DEFAULT_GRID
    # the beams reach the wall out to |y| = 2 tan(fov/2) (all of the grid's 3.2 m for 120 deg and wider)
    assert o_t.sum() > 0 and np.array_equal(o_t * (1 - want), np.zeros_like(o_t))  # nothing off the wall
    half = min(3.2, 2.05 * np.tan(np.deg2rad(min(fov, 179.0)) / 2))
    ys = g.y_min + (np.arange(g.size) + 0.5) * g.resolution
    seen = np.abs(ys) < half - g.resolution
    assert o_t[int(round((2.05 - g.x_min) / g.resolution)), seen].all()


def test_no_return_beams_of_a_short_range_lidar_mark_nothing():
    # max_range 3 m: beams past the wall's ends (|angle| > atan(8/2)) and behind report 3 m,
    # which must not become a phantom arc at 3 m (the policy once assumed 20 m)
    env = ForteEnv(scenario=WallAhead(), lidar={"max_range": 3.0, "noise_std": 0.0})
    o_t = _policy_o_t(env)
    assert np.array_equal(o_t * (1 - _wall_cells()), np.zeros_like(o_t))
    g = DEFAULT_GRID
    ys = g.y_min + (np.arange(g.size) + 0.5) * g.resolution
    col = o_t[int(round((2.05 - g.x_min) / g.resolution))]
    in_range = np.hypot(2.05, np.abs(ys) + g.resolution) < 3.0
    assert col[in_range].all() and not col[np.hypot(2.05, np.abs(ys) - g.resolution) > 3.0].any()
    env10 = ForteEnv(scenario=WallAhead(), lidar={"max_range": 10.0, "noise_std": 0.0})
    assert np.array_equal(_policy_o_t(env10), _wall_cells())


@pytest.mark.parametrize("name", ["dwa-plain", "forte-dwa", "forte-teb", "forte-mppi"])
def test_a_slow_robot_is_never_commanded_faster(name):
    env = gym.make("ForteCorridor-v0", robot={"v_max": 0.3})
    policy = make_policy(name, predictor="oracle") if name != "dwa-plain" else make_policy(name)
    policy.attach_env(env)
    local = policy._states[0].local.planner.params
    assert local.v_max == 0.3
    obs, _ = env.reset(seed=0)
    vs = []
    for k in range(25):
        a, _ = policy.predict(obs, episode_start=np.array([k == 0]))
        vs.append(float(a[0]))
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    assert max(vs) <= 0.3 + 1e-6 and max(vs) > 0.2  # drives, and no faster than the robot can


def test_planner_limits_come_from_the_spec_not_the_overrides():
    with pytest.raises(ConfigError, match="RobotSpec"):
        make_policy("forte-dwa", dwa={"v_max": 0.8})
    with pytest.raises(ConfigError, match="RobotSpec"):
        make_policy("forte-dwa", tsr={"robot_radius": 0.3})
    p = make_policy("forte-dwa", predictor="copy-last", robot=RobotSpec(radius=0.25, v_max=0.4), dt=0.2)
    st = p._states[0]
    assert st.guidance.planner.params.robot_radius == 0.25 and st.guidance.planner.params.dt == 0.2
    assert st.local.planner.params.v_max == 0.4 and st.history.dt == 0.2
    with pytest.raises(ConfigError, match="robot"):
        p.attach_env(gym.make("ForteCorridor-v0"))  # given a different robot than the env's


def test_attach_env_rebuilds_the_history_for_the_env_sensor():
    env = gym.make("ForteCorridor-v0", lidar={"n_beams": 360, "fov_deg": 180.0})
    p = make_policy("forte-dwa", predictor="copy-last")
    assert p._states[0].history.sensor == SensorSpec()
    p.attach_env(env)
    assert p.sensor == env.unwrapped.sensor_spec and p._states[0].history.sensor.n_beams == 360
    obs, _ = env.reset(seed=0)
    a, _ = p.predict(obs, episode_start=np.array([True]))
    assert a.shape == (2,)
