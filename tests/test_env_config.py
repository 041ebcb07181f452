"""Bad env config is rejected at ``gymnasium.make`` with a ConfigError naming the field."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import forte_gym  # noqa: F401  (registers the ids)
from forte_gym.config import ConfigError
from forte_gym.registration import ENV_IDS
from forte_gym.spec import RobotSpec, SensorSpec


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("width", [0, -3, 0.1])
def test_corridor_width_below_the_scenario_minimum_is_rejected_at_make(env_id, width):
    with pytest.raises(ConfigError, match="corridor_width"):
        gym.make(env_id, corridor_width=width)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_the_narrowest_accepted_width_builds_and_runs(env_id):
    u = gym.make(env_id).unwrapped
    w_min, why = u.scenario.min_width(u.params)
    assert 0 < w_min <= u.params.width and why
    with pytest.raises(ConfigError, match=f"narrowest passage, {w_min:.2f} m"):
        gym.make(env_id, corridor_width=0.99 * w_min)
    env = gym.make(env_id, corridor_width=w_min)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros(2, np.float32))


def test_the_minimum_follows_the_bodies():
    # bigger pedestrians need a wider corridor lane band; a bigger robot a wider door
    u = gym.make("ForteCorridor-v0").unwrapped
    assert u.scenario.min_width(u.params)[0] == pytest.approx(2 * (0.5 + 0.3))
    wide = gym.make("ForteCorridor-v0", ped_radius_range=(0.2, 0.4)).unwrapped
    assert wide.scenario.min_width(wide.params)[0] == pytest.approx(2 * (0.5 + 0.4))
    door = gym.make("ForteScenario6-v0", robot={"radius": 0.4}).unwrapped
    assert door.scenario.min_width(door.params)[0] == pytest.approx(2 * (0.4 + 0.05))
    with pytest.raises(ConfigError, match="corridor_width"):
        gym.make("ForteScenario6-v0", robot={"radius": 0.6})  # the 1.2 m door is too narrow for it


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"n_pedestrians": 2.5}, "n_pedestrians"),
    ({"n_pedestrians": -1}, "n_pedestrians"),
    ({"n_pedestrians": True}, "n_pedestrians"),
    ({"max_humans": 3.5}, "max_humans"),
    ({"physics_substeps": 0}, "physics_substeps"),
    ({"goal_tolerance": -1}, "goal_tolerance"),
    ({"goal_tolerance": math.nan}, "goal_tolerance"),
    ({"time_limit": math.inf}, "time_limit"),
    ({"odom_noise_std": -0.1}, "odom_noise_std"),
    ({"comfort_distance": math.nan}, "comfort_distance"),
    ({"reward_success": math.nan}, "reward_success"),
    ({"reward_time": "0.1"}, "reward_time"),
    ({"ped_speed_range": (0.5, math.nan)}, "ped_speed_range"),
    ({"ped_radius_range": (0.0, 0.3)}, "ped_radius_range"),
    ({"ped_radius_range": 0.3}, "ped_radius_range"),
    ({"pedestrians_see_robot": True}, "pedestrians_see_robot was replaced: pass robot_interaction="),
    ({"crowd_model": "orca"}, "crowd_model must be one of"),
    ({"robot_interaction": "seen"}, "robot_interaction must be one of"),
    ({"robot_distance_scale": -2.0}, "robot_distance_scale"),
    ({"robot_distance_scale": 0}, "robot_distance_scale"),
    ({"reaction_probability": 1.5}, "reaction_probability must be in"),
    ({"reaction_probability": -0.1}, "reaction_probability"),
    ({"reaction_probability": math.nan}, "reaction_probability"),
    ({"pedsim": {"force_social": -1.0}}, "PedsimConfig.force_social"),
    ({"pedsim": {"sigma_obstacle": 0}}, "PedsimConfig.sigma_obstacle"),
    ({"pedsim": {"desired_speed": (1.34, 0.6)}}, "PedsimConfig.desired_speed"),
    ({"pedsim": {"contact_constraints": 1}}, "PedsimConfig.contact_constraints"),
    ({"pedsim": {"force": 1.0}}, "PedsimConfig"),
    ({"lidar": {"noise_std": math.nan}}, "SensorSpec.noise_std"),
    ({"lidar": {"n_beams": 720.5}}, "SensorSpec.n_beams"),
    ({"lidar": {"fov_deg": 400}}, "SensorSpec.fov_deg"),
    ({"lidar": {"max_range": 0}}, "SensorSpec.max_range"),
    ({"lidar": {"beams": 10}}, "SensorSpec"),
    ({"lidar": 5}, "lidar"),
    ({"robot": {"v_max": math.inf}}, "RobotSpec.v_max"),
    ({"robot": {"radius": -0.1}}, "RobotSpec.radius"),
    ({"robot": {"v_min": 0.1}}, "v_min"),
    ({"social_force": {"mass": 0}}, "SocialForceConfig.mass"),
    ({"social_force": {"anisotropy": 1.5}}, "SocialForceConfig.anisotropy"),
    ({"v_max": 0.3}, "robot="),
    ({"lidar_fov_deg": 180}, "lidar="),
])
def test_bad_numbers_name_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        gym.make("ForteCorridor-v0", **kwargs)


def test_nested_specs_as_dicts_or_instances_reach_the_env():
    a = gym.make("ForteCorridor-v0", robot={"v_max": 0.3}, lidar={"fov_deg": 180.0}).unwrapped
    b = gym.make("ForteCorridor-v0", robot=RobotSpec(v_max=0.3), lidar=SensorSpec(fov_deg=180.0)).unwrapped
    assert a.robot_spec == b.robot_spec == RobotSpec(v_max=0.3) and a.sensor_spec == b.sensor_spec
    assert a.action_space.high[0] == pytest.approx(0.3)
    np.testing.assert_allclose(a.lidar_angles[[0, -1]], np.deg2rad([-90.0, 90.0]))


def test_step_after_the_episode_ended_raises():
    env = gym.make("ForteCorridor-v0", time_limit=0.2, max_episode_steps=50)
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert trunc and info["outcome"] == "timeout"
    with pytest.raises(gym.error.ResetNeeded, match="episode has ended"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=1)
    env.step(np.zeros(2, np.float32))  # a reset clears it
