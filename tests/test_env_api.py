"""Gymnasium/SB3 API conformance of every registered Forte env."""
from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.utils.env_checker import data_equivalence

import forte_gym  # noqa: F401
from forte_gym.config import ConfigError
from forte_gym.registration import ENV_IDS, PROBE_ENV_IDS, register_envs


def test_env_ids_and_registration_idempotent():
    assert len(ENV_IDS) == 8
    assert ENV_IDS[:2] == ("ForteCorridor-v0", "ForteCrowdedCorridor-v0")
    assert ENV_IDS[2:] == tuple(f"ForteScenario{i}-v0" for i in range(1, 7))
    assert PROBE_ENV_IDS == ("ForteDirectivityProbe-v0", "ForteDirectivityProbeFast-v0")
    register_envs()
    register_envs()
    for env_id in ENV_IDS + PROBE_ENV_IDS:
        spec = gym.spec(env_id)
        assert spec.entry_point.startswith("envs.")
        assert spec.max_episode_steps is None  # the env's own time limit (its scenario's) truncates


def test_sim_does_not_import_envs():
    import subprocess
    import sys

    code = "import sys, forte_gym.sim, forte_gym.registration; print(any(m == 'envs' or m.startswith('envs.') for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("env_id", ENV_IDS + PROBE_ENV_IDS)
def test_gymnasium_check_env(env_id):
    env = gym.make(env_id, render_mode="rgb_array").unwrapped
    gym_check_env(env, skip_render_check=False)
    env.close()


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized")
@pytest.mark.filterwarnings("ignore:.*unconventional shape")
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env(env_id):
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(env_id)
    check_env(env, warn=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_rollout_observations_in_space(env_id):
    env = gym.make(env_id)
    obs, info = env.reset(seed=3)
    env.action_space.seed(3)
    u = env.unwrapped
    assert set(obs) == {"scan", "pose", "velocity", "goal", "humans", "humans_mask"}
    assert obs["scan"].shape == (1080,) and obs["scan"].dtype == np.float32
    assert obs["pose"].shape == (3,) and obs["velocity"].shape == (2,) and obs["goal"].shape == (2,)
    assert obs["humans"].shape == (u.config.max_humans, 5)
    assert u.dt == 0.1 and u.lidar_angles.shape == (1080,)
    np.testing.assert_allclose(u.lidar_angles[[0, -1]], np.deg2rad([-135.0, 135.0]))
    for _ in range(60):
        assert env.observation_space.contains(obs)
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(reward)
        assert set(info["reward_terms"]) == {"success", "collision", "progress", "discomfort", "time"}
        assert reward == pytest.approx(sum(info["reward_terms"].values()))
        assert info["privileged_humans"].shape == (u.crowd.n, 5)
        if terminated or truncated:
            assert info["outcome"] in ("success", "collision_pedestrian", "collision_static", "timeout")
            obs, info = env.reset()
        else:
            assert info["outcome"] is None
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_roundtrip_continues_identically(env_id):
    env = gym.make(env_id)
    env.reset(seed=5)
    for _ in range(5):
        env.step(np.array([0.3, 0.1], np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        a = np.array([0.4, -0.2], np.float32)
        r1 = env.step(a)
        r2 = clone.step(a)
        assert data_equivalence(r1, r2, exact=True)


def test_make_vec_async():
    envs = gym.make_vec("ForteCorridor-v0", num_envs=2, vectorization_mode="async")
    obs, info = envs.reset(seed=[0, 1])
    assert obs["scan"].shape == (2, 1080)
    for _ in range(5):
        obs, rew, term, trunc, info = envs.step(np.tile(np.array([0.3, 0.0], np.float32), (2, 1)))
    assert envs.observation_space.contains(obs)
    envs.close()


def test_nan_and_inf_actions_raise():
    env = gym.make("ForteCorridor-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="component 0 = v"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="component 1 = omega"):
        env.step(np.array([0.1, np.inf]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.array([0.1, 0.2, 0.3]))


def test_out_of_bounds_actions_are_clipped():
    env = gym.make("ForteCorridor-v0", robot={"acc_v": 1e3, "acc_omega": 1e3}).unwrapped
    env.reset(seed=0)
    obs, *_ = env.step(np.array([5.0, -9.0]))
    np.testing.assert_allclose(obs["velocity"], [0.5, -1.5])
    obs, *_ = env.step(np.array([-5.0, 9.0]))
    np.testing.assert_allclose(obs["velocity"], [-0.2, 1.5])


def test_unknown_config_key_and_unknown_id():
    with pytest.raises(ConfigError, match="n_pedestrain"):
        gym.make("ForteCorridor-v0", n_pedestrain=3)
    with pytest.raises(gym.error.Error):
        gym.make("ForteScenario7-v0")
    with pytest.raises(ConfigError, match="ped_speed_range"):
        gym.make("ForteCorridor-v0", ped_speed_range=(1.0, 0.5))


def test_config_kwargs_take_effect():
    env = gym.make("ForteCrowdedCorridor-v0", n_pedestrians=15, ped_speed_range=(1.0, 1.0),
                   corridor_width=4.0, lidar={"n_beams": 360, "fov_deg": 180.0, "max_range": 10.0,
                   "noise_std": 0.0}, robot={"v_max": 0.8}, time_limit=5.0, robot_interaction="visible",
                   reward_time=-0.5)
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    assert u.crowd.n == 15 and np.all(u.crowd.pref_speed == 1.0)
    assert obs["scan"].shape == (360,) and obs["scan"].max() <= 10.0
    assert np.ptp(u.static_segments[:, [1, 3]]) == pytest.approx(4.0)
    assert u.robot_spec.v_max == 0.8 and env.action_space.high[0] == pytest.approx(0.8)
    steps = 0
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(np.zeros(2, np.float32))
        steps += 1
        done = term or trunc
    assert info["reward_terms"]["time"] == -0.5
    assert steps <= 50


def test_rescale_action_wrapper_for_sb3():
    env = gym.wrappers.RescaleAction(gym.make("ForteCorridor-v0", robot={"acc_v": 1e3, "acc_omega": 1e3}), -1.0, 1.0)
    env.reset(seed=0)
    obs, *_ = env.step(np.array([1.0, 0.0], np.float32))
    assert obs["velocity"][0] == pytest.approx(0.5)
