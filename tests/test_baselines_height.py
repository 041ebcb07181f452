"""The HEIGHT-style DRL baseline: extractor shapes and masking, action increments and reward
terms with known answers, a learn(256) smoke run, save/load, and evaluate_policy on a
registered env through the loaded HeightPolicy."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.evaluation import evaluate_policy

import forte_gym  # noqa: F401  (registers the envs)
from baselines.height import (
    DEFAULT_WEIGHTS,
    HeightConfig,
    HeightExtractor,
    HeightIncrementActions,
    HeightObsConfig,
    HeightPolicy,
    HeightRewardParams,
    ScenarioMix,
    height_reward_terms,
    integrate_increment,
    make_height,
    wrap_height_env,
)
from baselines.height.observation import downsample_scan, height_observation_space
from baselines.height.policy import height_policy_kwargs, write_height_config
from baselines.height.scenarios import EVAL_SEED0, TRAIN_SEEDS, eval_episodes
from forte_gym.spec import DEFAULT_ROBOT

N_MAX = 24
P = HeightRewardParams()


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread):
    yield


def _extractor() -> HeightExtractor:
    torch.manual_seed(0)
    return HeightExtractor(height_observation_space(N_MAX)).eval()


def _batch(n_valid: list[int], seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    b = len(n_valid)
    mask = torch.zeros(b, N_MAX)
    for i, k in enumerate(n_valid):
        mask[i, :k] = 1.0
    return {"robot_node": torch.randn(b, 5, generator=g), "humans": torch.randn(b, N_MAX, 4, generator=g) * 3,
            "humans_mask": mask, "obstacles": torch.rand(b, 180, generator=g) * 10}


@pytest.mark.parametrize("n_valid", [[0], [0, 0], [3, 0, 7], [N_MAX], [N_MAX, 0, 1]])
def test_extractor_shapes_and_finite_for_0_some_and_max_humans(n_valid):
    fx = _extractor()
    with torch.no_grad():
        out = fx(_batch(n_valid))
    assert out.shape == (len(n_valid), fx.features_dim) == (len(n_valid), 128)
    assert torch.isfinite(out).all()
    w = fx.last_rh_weights  # robot-human attention: the null token plus the valid humans only
    assert torch.allclose(w.sum(-1), torch.ones(len(n_valid)))
    for i, k in enumerate(n_valid):
        assert float(w[i, 1 + k:].abs().sum()) == 0.0


def test_masked_humans_do_not_change_the_output():
    fx = _extractor()
    obs = _batch([0, 4, N_MAX - 1])
    junk = {k: v.clone() for k, v in obs.items()}
    pad = obs["humans_mask"] < 0.5
    junk["humans"][pad] = torch.tensor([float("nan"), float("inf"), -1e6, 42.0])
    with torch.no_grad():
        a, b = fx(obs), fx(junk)
    assert torch.equal(a, b)


def test_extractor_gradients_are_finite_with_no_humans():
    fx = _extractor().train()
    out = fx(_batch([0, 0]))
    out.sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in fx.parameters() if p.grad is not None)


def test_increments_clip_to_the_robot_limits():
    r = DEFAULT_ROBOT  # v in [-0.2, 0.5] m/s, |omega| <= 1.5 rad/s
    assert np.allclose(integrate_increment([0.48, 1.45], 0, r), [0.5, 1.5])  # (+0.05, +0.1) clipped
    assert np.allclose(integrate_increment([-0.2, -1.5], 8, r), [-0.2, -1.5])  # (-0.05, -0.1) clipped
    assert np.allclose(integrate_increment([0.0, 0.0], 5, r), [0.0, -0.1])
    assert np.allclose(integrate_increment([0.1, 0.2], 4, r), [0.1, 0.2])  # (0, 0)
    assert np.allclose(integrate_increment([[0.0, 0.0], [0.5, 0.0]], [1, 1], r), [[0.05, 0.0], [0.5, 0.0]])


def test_increment_wrapper_integrates_and_resets():
    env = HeightIncrementActions(gym.make("ForteCorridor-v0"))
    env.reset(seed=0)
    for _ in range(12):
        env.step(1)  # +0.05 m/s each step
    assert np.allclose(env.command, [0.5, 0.0])  # 12 x 0.05 = 0.6 clipped to v_max
    env.reset(seed=1)
    assert np.allclose(env.command, [0.0, 0.0])
    env.close()


def test_reward_terms_known_answers():
    r = DEFAULT_ROBOT
    t = height_reward_terms(None, False, 4.97, 5.0, 1.0, 0.3, 0.0, P, r)
    assert t["potential"] == pytest.approx(0.06) and t["time"] == -0.025 and t["spin"] == 0.0
    t = height_reward_terms(None, False, 4.8, 5.0, 1.0, 0.3, 0.0, P, r)
    assert t["potential"] == pytest.approx(0.1)  # 0.4 clipped to 2 * 0.1 s * 0.5 m/s
    t = height_reward_terms(None, False, 4.9, 5.0, 0.15, -0.1, 1.0, P, r)
    assert t["discomfort"] == pytest.approx((0.15 - 0.25) * 10 * 0.1) and t["potential"] == 0.0
    assert t["spin"] == pytest.approx(-0.05) and t["back"] == pytest.approx(-0.01)
    t = height_reward_terms("success", False, 0.2, 0.25, 0.1, 0.5, 0.0, P, r)
    assert sum(t.values()) == pytest.approx(20 - 0.025) and t["discomfort"] == 0.0
    t = height_reward_terms("collision_static", False, 3.0, 3.0, 2.0, 0.2, 2.0, P, r)
    assert t["collision"] == -20.0 and t["spin"] == pytest.approx(-0.05 * 1.5 ** 2)
    t = height_reward_terms("timeout", True, 3.0, 3.5, 2.0, 0.0, 0.0, P, r)
    assert sum(t.values()) == pytest.approx(-0.025)


def test_reward_wrapper_on_a_scripted_step():
    env = wrap_height_env(gym.make("ForteCorridor-v0"), HeightConfig(action="continuous"), monitor=False)
    _, info = env.reset(seed=0)
    d0 = info["distance_to_goal"]
    obs, reward, *_, info = env.step(np.array([1.0, 0.0], np.float32))  # full speed ahead
    terms = info["height_reward_terms"]
    assert reward == pytest.approx(sum(terms.values()))
    assert terms["potential"] == pytest.approx(2.0 * (d0 - info["distance_to_goal"]), abs=1e-6)
    assert terms["potential"] > 0 and terms["time"] == -0.025 and terms["back"] == 0.0
    assert obs["obstacles"].shape == (180,) and obs["robot_node"][4] == pytest.approx(info["distance_to_goal"], abs=1e-4)
    env.close()


def test_downsample_takes_the_nearest_return_per_block():
    r = np.full(1080, 20.0, np.float32)
    r[7] = 2.0  # block 1 (beams 6-11)
    out = downsample_scan(r, 180, 10.0)
    assert out.shape == (180,) and out[1] == 2.0 and out[0] == 10.0 and out.max() == 10.0


def test_static_obstacles_exclude_humans():
    env = wrap_height_env(gym.make("ForteScenario5-v0"), HeightConfig(), monitor=False)
    raw_env = wrap_height_env(gym.make("ForteScenario5-v0"), HeightConfig(obs=HeightObsConfig(obstacles="raw")),
                              monitor=False)
    for _ in range(2):
        o, _ = env.reset(seed=3)
        r, _ = raw_env.reset(seed=3)
    for _ in range(60):
        o, *_ = env.step(4)
        r, *_ = raw_env.step(4)
    assert r["humans_mask"].sum() > 0  # people in view: the raw scan sees them, the static one does not
    assert (o["obstacles"] >= r["obstacles"] - 0.05).all() and (o["obstacles"] > r["obstacles"] + 0.5).any()


def test_scenario_mix_fixed_episodes_repeat_and_seeds_are_held_out():
    eps = eval_episodes(1, ("ForteCorridor-v0", "ForteScenario6-v0"))
    assert all(s == EVAL_SEED0 and s < TRAIN_SEEDS[0] for _, _, s in eps)
    mix = ScenarioMix(episodes=eps)
    first = [mix.reset()[1]["env_id"] for _ in range(3)]
    mix.rewind()
    assert first == ["ForteCorridor-v0", "ForteScenario6-v0", "ForteCorridor-v0"]
    assert mix.reset()[0]["scan"].shape == (1080,)
    train = ScenarioMix()
    _, info = train.reset(seed=0)
    assert TRAIN_SEEDS[0] <= info["episode_seed"] < TRAIN_SEEDS[1]


def _tiny_ppo(env, action="increments") -> PPO:
    return PPO("MultiInputPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu",
               policy_kwargs=height_policy_kwargs(HeightConfig(action=action)))


def test_learn_256_updates_the_policy_on_finite_rollouts():
    env = wrap_height_env(ScenarioMix(("ForteCorridor-v0", "ForteScenario6-v0")), HeightConfig())
    model = _tiny_ppo(env)
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(256)
    assert model.num_timesteps == 256
    buf = model.rollout_buffer
    assert np.all(np.isfinite(buf.rewards)) and np.all(np.isfinite(buf.values)) and np.all(np.isfinite(buf.returns))
    changed = [not torch.equal(a, b.detach()) for a, b in zip(before, model.policy.parameters())]
    assert sum(changed) > len(changed) // 2  # two PPO updates moved most tensors
    env.close()


@pytest.mark.parametrize("action", ["increments", "continuous"])
def test_save_load_gives_identical_actions_and_height_policy_matches(tmp_path, action):
    cfg = HeightConfig(action=action)
    env = wrap_height_env(gym.make("ForteScenario6-v0"), cfg)
    model = _tiny_ppo(env, action)
    path = tmp_path / "agent.zip"
    model.save(path)
    write_height_config(path, cfg)
    loaded = PPO.load(path, device="cpu")
    policy = HeightPolicy.load(path)
    raw = gym.make("ForteScenario6-v0")
    policy.attach_env(raw)
    obs, _ = raw.reset(seed=5)
    agent_env = wrap_height_env(gym.make("ForteScenario6-v0"), cfg, monitor=False)
    a_obs, _ = agent_env.reset(seed=5)
    for k in range(15):
        a1, _ = model.predict(a_obs, deterministic=True)
        a2, _ = loaded.predict(a_obs, deterministic=True)
        assert np.array_equal(a1, a2)
        cmd, _ = policy.predict({kk: v[None] for kk, v in obs.items()}, episode_start=np.array([k == 0]))
        a_obs, *_ = agent_env.step(a1)
        obs, *_ = raw.step(cmd[0])
        if action == "increments":
            sent = agent_env.command
        else:
            lo, hi = np.array([-0.2, -1.5]), np.array([0.5, 1.5])
            sent = lo + (np.clip(a1, -1, 1) + 1) / 2 * (hi - lo)
        assert np.allclose(cmd[0], sent, atol=1e-5)
    for e in (env, raw, agent_env):
        e.close()


def test_missing_weights_name_the_file(tmp_path):
    missing = tmp_path / "nope.zip"
    with pytest.raises(FileNotFoundError, match="nope.zip"):
        make_height(weights=missing)


def test_evaluate_policy_runs_the_shipped_model_on_a_registered_env():
    assert DEFAULT_WEIGHTS.is_file(), f"shipped weights missing: {DEFAULT_WEIGHTS}"
    env = gym.make("ForteScenario6-v0", max_episode_steps=10)
    policy = make_height().attach_env(env)
    rewards, lengths = evaluate_policy(policy, env, n_eval_episodes=2, return_episode_rewards=True, warn=False)
    assert len(rewards) == 2 and all(n <= 10 for n in lengths) and all(math.isfinite(r) for r in rewards)
    summary = policy.timing_summary()
    assert summary["total"] > 0 and summary["prediction"] == 0.0
    env.close()


def test_a_non_finite_velocity_or_goal_is_a_clear_error():
    """Known answer: the agent reads velocity and goal besides the scan; a NaN or infinite one is
    a ValueError naming the key, before the env is needed."""
    policy = make_height()
    obs = {"scan": np.full(1080, 5.0, np.float32), "pose": np.zeros(3, np.float32),
           "velocity": np.array([np.nan, 0.0], np.float32), "goal": np.array([3.0, 0.0], np.float32),
           "humans": np.zeros((0, 4), np.float32), "humans_mask": np.zeros(0, np.float32)}
    with pytest.raises(ValueError, match=r"observation\['velocity'\] must be finite"):
        policy.predict(obs)
    obs["velocity"][:] = 0.0
    obs["goal"][1] = np.inf
    with pytest.raises(ValueError, match=r"observation\['goal'\] must be finite"):
        policy.predict(obs)


def test_rollout_log_joins_resumed_parts_and_the_curve_is_drawn(tmp_path):
    """A resumed run's ``progress_until_<steps>.csv`` and ``progress.csv`` join into one curve
    sorted by steps; rows before the first episode (empty success) are skipped; the plot with
    both curves is a PNG."""
    from baselines.height.plots import plot_learning_curve, read_rollout_log

    head = "time/total_timesteps,rollout/success_rate,rollout/ep_rew_mean,train/loss\n"
    (tmp_path / "progress_until_2048.csv").write_text(head + "1024,,,0.1\n2048,0.0,-30.0,0.2\n")
    (tmp_path / "progress.csv").write_text(head + "3072,0.25,-10.0,0.3\n4096,0.5,2.5,0.4\n")
    log = read_rollout_log(tmp_path)
    assert log == {"timesteps": [2048.0, 3072.0, 4096.0], "success_rate": [0.0, 0.25, 0.5],
                   "mean_return": [-30.0, -10.0, 2.5]}
    (tmp_path / "eval_log.csv").write_text("timesteps,success_rate,mean_return,std_return,mean_length,wall_s\n"
                                           "0,0.0,-31.0,1.0,170,0\n4096,0.25,-5.0,2.0,300,60\n")
    png = plot_learning_curve(tmp_path / "eval_log.csv", tmp_path / "curve.png", rollouts=log)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_init_from_loads_the_agent_weights_and_refuses_another_config(tmp_path):
    """``--init-from``: a fresh PPO gets the agent zip's policy weights exactly; a zip of
    another agent config (continuous actions) is refused."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.height.train import TrainConfig, agent_config, init_weights, new_model

    arch = HeightPolicy.load(DEFAULT_WEIGHTS).config.arch  # the shipped agent's (recurrent or feed-forward)
    cfg = TrainConfig(arch=arch, n_envs=1, n_steps=16, env_ids=("ForteCorridor-v0",))
    agent = agent_config(cfg)
    env = DummyVecEnv([lambda: wrap_height_env(ScenarioMix(cfg.env_ids), agent)])
    model = new_model(cfg, agent, env)
    init_weights(model, DEFAULT_WEIGHTS, agent)
    shipped = HeightPolicy.load(DEFAULT_WEIGHTS).net.state_dict()
    assert all(torch.equal(v, shipped[k]) for k, v in model.policy.state_dict().items())
    with pytest.raises(ValueError, match="not this run's"):
        init_weights(model, DEFAULT_WEIGHTS, agent_config(TrainConfig(action="continuous")))
    env.close()


def test_log_std_init_reaches_the_continuous_policy_only():
    """``log_std_init`` sets the Gaussian's initial log std of a continuous agent; an increment
    agent's kwargs do not carry it (a Categorical has none)."""
    from stable_baselines3.common.policies import MultiInputActorCriticPolicy

    from baselines.height.policy import agent_spaces

    cont = HeightConfig(action="continuous", log_std_init=-1.0)
    obs_space, act_space = agent_spaces(cont)
    net = MultiInputActorCriticPolicy(obs_space, act_space, lambda _: 0.0, **height_policy_kwargs(cont))
    assert torch.allclose(net.log_std, torch.full((2,), -1.0))
    assert "log_std_init" not in height_policy_kwargs(HeightConfig(log_std_init=-1.0))
    assert HeightConfig.from_dict(cont.to_dict()) == cont


def test_rollout_csv_round_trips_and_runs_compare(tmp_path):
    """``write_rollout_log`` keeps the rollout curve (steps, success, return) as a small CSV that
    reads back as written, and ``plot_run_comparison`` draws runs from it."""
    from baselines.height.plots import plot_run_comparison, read_eval_log, write_rollout_log

    run = tmp_path / "run"
    run.mkdir()
    (run / "progress.csv").write_text("time/total_timesteps,rollout/success_rate,rollout/ep_rew_mean\n"
                                      "1024,0.0,-30.0\n2048,0.125,-12.5\n")
    (run / "eval_log.csv").write_text("timesteps,success_rate,mean_return,std_return,mean_length,wall_s\n"
                                      "0,0.0,-31.0,1.0,170,0\n2048,0.25,-5.0,2.0,300,60\n")
    csv_path = write_rollout_log(run, tmp_path / "rollouts.csv")
    assert read_eval_log(csv_path) == {"timesteps": [1024.0, 2048.0], "success_rate": [0.0, 0.125],
                                       "mean_return": [-30.0, -12.5]}
    png = plot_run_comparison({"a": (run / "eval_log.csv", csv_path), "b": (run / "eval_log.csv", None)},
                              tmp_path / "cmp.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
