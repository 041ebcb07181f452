"""The recurrent HEIGHT-style agent (sb3-contrib RecurrentPPO, an LSTM of 128 after the HEIGHT
extractor): its state really carries history, it resets at episode starts, a zip written by
``train`` loads into the ``height`` method and acts, ``--init-from`` a feed-forward zip loads
the extractor only, and the feed-forward switch still trains and loads."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.policies import MultiInputActorCriticPolicy

import forte_gym  # noqa: F401  (registers the envs)
from baselines.height import HeightConfig, HeightPolicy, make_height
from baselines.height.policy import agent_spaces, build_actor_critic
from forte_gym.rollout import rollout

REC = HeightConfig(arch="recurrent")


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread):
    yield


def _net(seed: int = 0):
    """A fresh recurrent actor-critic whose action head is scaled up 100x (SB3 initializes it
    with gain 0.01, near-uniform probabilities), so its actions depend on its input as a
    trained one's do."""
    torch.manual_seed(seed)
    net = build_actor_critic(REC).eval()
    with torch.no_grad():
        net.action_net.weight.mul_(100.0)
    return net


def _obs(seed: int) -> dict[str, np.ndarray]:
    """One random agent observation (batch of 1) with 3 humans in view."""
    obs_space, _ = agent_spaces(REC)
    obs_space.seed(seed)
    o = {k: np.asarray(v, np.float32)[None] for k, v in obs_space.sample().items()}
    o["humans_mask"][:] = 0.0
    o["humans_mask"][0, :3] = 1.0
    return o


def _probs(net, obs, state, start: bool) -> tuple[np.ndarray, tuple]:
    """Action probabilities and the next (h, c) after ``obs`` from ``state`` (None = zeros)."""
    obs_t, _ = net.obs_to_tensor(obs)
    shape = (1, 1, REC.lstm_hidden_size)
    if state is None:
        state = (torch.zeros(shape), torch.zeros(shape))
    with torch.no_grad():
        dist, new = net.get_distribution(obs_t, state, torch.tensor([float(start)]))
    return dist.distribution.probs.numpy()[0], new


def _run(net, history: list[dict[str, np.ndarray]]):
    state = None
    for i, o in enumerate(history):
        _, state = _probs(net, o, state, start=(i == 0))
    return state


def test_hidden_state_changes_the_action_given_the_same_observation():
    """Same observation x, after two different 5-step histories: the LSTM state differs and so
    do the action probabilities and the sampled actions; the same history gives the same."""
    net, x = _net(), _obs(99)
    hist_a, hist_b = [_obs(s) for s in range(5)], [_obs(s) for s in range(10, 15)]
    pa, sa = _probs(net, x, _run(net, hist_a), start=False)
    pb, sb = _probs(net, x, _run(net, hist_b), start=False)
    pa2, _ = _probs(net, x, _run(net, hist_a), start=False)
    assert np.array_equal(pa, pa2)
    assert float(np.abs(pa - pb).max()) > 1e-3
    assert not torch.allclose(sa[0], sb[0])
    # the sampled action too: same observation, same sampling seed, different histories
    acts = {}
    for name, hist in (("a", hist_a), ("b", hist_b)):
        state = _run(net, hist)
        obs_t, _ = net.obs_to_tensor(x)
        with torch.no_grad():
            dist, _ = net.get_distribution(obs_t, state, torch.tensor([0.0]))
            torch.manual_seed(0)
            acts[name] = dist.distribution.sample((2000,)).numpy()
    assert (acts["a"] != acts["b"]).any()


def test_state_resets_at_episode_start():
    """After any history, an observation with episode_start=True gives exactly the action,
    probabilities and state of a fresh start."""
    net, x = _net(), _obs(7)
    p0, s0 = _probs(net, x, None, start=True)
    for hist in ([_obs(s) for s in range(5)], [_obs(s) for s in range(20, 32)]):
        p, s = _probs(net, x, _run(net, hist), start=True)
        assert np.array_equal(p, p0) and torch.equal(s[0], s0[0]) and torch.equal(s[1], s0[1])


def test_height_policy_keeps_and_resets_the_lstm_state():
    """HeightPolicy on raw Forte observations (no state passed, as rollout / eval-nav call it)
    matches the network driven with its state passed explicitly; episode_start and reset()
    start it again from zeros."""
    net = _net(3)
    pol = HeightPolicy(net, REC)
    env = gym.make("ForteScenario6-v0")
    pol.attach_env(env)
    obs, _ = env.reset(seed=2)
    seq, state = [], None
    for k in range(8):
        batch = {kk: v[None] for kk, v in obs.items()}
        act, state_out = pol.predict(batch, episode_start=np.array([k == 0]))
        seq.append((batch, act))
        obs, *_ = env.step(act[0])
    ref = HeightPolicy(net, REC).attach_env(env)
    state = None
    for k, (batch, act) in enumerate(seq):
        a, state = ref.predict(batch, state=state, episode_start=np.array([k == 0]))
        assert np.array_equal(a, act)
    assert pol._lstm_state is not None and np.abs(pol._lstm_state[0]).sum() > 0
    fresh = HeightPolicy(net, REC).attach_env(env)
    a_fresh, s_fresh = fresh.predict(seq[0][0], episode_start=np.array([True]))
    a_used, s_used = pol.predict(seq[0][0], episode_start=np.array([True]))
    assert np.array_equal(a_fresh, a_used) and np.array_equal(s_fresh[0], s_used[0])
    pol.reset()
    assert pol._lstm_state is None
    env.close()


def _tiny_train(tmp_path, arch: str, init_from: str = ""):
    from baselines.height.train import TrainConfig, train

    cfg = TrainConfig(out=str(tmp_path / arch), arch=arch, n_envs=1, n_steps=8, total_steps=16,
                      eval_every=10**9, eval_per_env=1, ckpt_every=10**9, env_ids=("ForteCorridor-v0",),
                      progress=False, init_from=init_from)
    return train(cfg), cfg


def test_a_trained_recurrent_zip_loads_into_the_height_method_and_acts(tmp_path):
    final, _ = _tiny_train(tmp_path, "recurrent")
    pol = make_height(weights=final)
    assert pol.config.arch == "recurrent" and pol.config.lstm_hidden_size == 128
    assert type(pol.net).__name__ == "RecurrentMultiInputActorCriticPolicy"
    env = gym.make("ForteCorridor-v0", max_episode_steps=12)
    pol.attach_env(env)
    ro = rollout(env, pol, seed=0, record=False)
    assert 1 <= ro.steps <= 12 and math.isfinite(ro.total_reward)
    rewards, lengths = evaluate_policy(pol, env, n_eval_episodes=2, return_episode_rewards=True, warn=False)
    assert all(n <= 12 for n in lengths) and all(math.isfinite(r) for r in rewards)
    from sb3_contrib import RecurrentPPO

    assert RecurrentPPO.load(final, device="cpu").num_timesteps == 16  # resumable
    env.close()


def test_feedforward_switch_trains_and_loads_and_inits_the_recurrent_extractor(tmp_path):
    """--arch feedforward still gives an SB3 PPO zip that loads as a feed-forward HeightPolicy;
    a zip JSON without ``arch`` (written before it) reads as feed-forward; --init-from that zip
    in a recurrent run loads the extractor's tensors only."""
    from stable_baselines3 import PPO

    ff_zip, _ = _tiny_train(tmp_path, "feedforward")
    pol = make_height(weights=ff_zip)
    assert pol.config.arch == "feedforward" and type(pol.net) is MultiInputActorCriticPolicy
    assert PPO.load(ff_zip, device="cpu").num_timesteps == 16
    env = gym.make("ForteCorridor-v0", max_episode_steps=5)
    pol.attach_env(env)
    assert rollout(env, pol, seed=0, record=False).steps <= 5
    old = HeightConfig().to_dict()
    del old["arch"], old["lstm_hidden_size"]
    assert HeightConfig.from_dict(old).arch == "feedforward"

    from baselines.height.train import (
        TrainConfig,
        agent_config,
        init_weights,
        make_train_vec_env,
        new_model,
    )

    cfg = TrainConfig(n_envs=1, n_steps=8, env_ids=("ForteCorridor-v0",))
    agent = agent_config(cfg)
    venv = make_train_vec_env(cfg, agent)
    model = new_model(cfg, agent, venv)
    keys = init_weights(model, ff_zip, agent)
    ff_state, rec_state = pol.net.state_dict(), model.policy.state_dict()
    assert keys and all(k.startswith(("features_extractor.", "pi_features", "vf_features")) for k in keys)
    assert all(torch.equal(rec_state[k], ff_state[k]) for k in keys)
    assert not any(k.startswith("lstm") for k in keys)
    with pytest.raises(ValueError, match="not this run's"):
        init_weights(model, ff_zip, agent_config(TrainConfig(action="continuous")))
    venv.close()
    env.close()


def test_training_env_mix_is_one_process_by_default():
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.height.train import TrainConfig, agent_config, make_train_vec_env

    cfg = TrainConfig(n_envs=2, env_ids=("ForteCorridor-v0",))
    venv = make_train_vec_env(cfg, agent_config(cfg))
    assert isinstance(venv, DummyVecEnv) and venv.num_envs == 2  # one core: no SubprocVecEnv
    venv.close()
