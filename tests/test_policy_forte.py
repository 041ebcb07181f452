"""FORTE as a policy: evaluate_policy on every variant, batching, history reset, no humans
keys, and a known answer in an empty corridor."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

import forte_gym  # noqa: F401  (registers the envs)
from forte_gym.config import ConfigError
from policies import FORTE_VARIANTS, STAGES, FortePolicy, make_policy

N_BEAMS = 1080


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread):
    yield


def _fast(name: str, **kw) -> FortePolicy:
    # copy-last instead of the (possibly slow) default predictor; oracle stays oracle
    if name not in ("forte-oracle", "dwa-plain") and "predictor" not in kw:
        kw["predictor"] = "copy-last"
    return make_policy(name, **kw)


@pytest.mark.parametrize("name", sorted(FORTE_VARIANTS))
def test_evaluate_policy_runs_every_variant(name):
    env = gym.make("ForteScenario1-v0", max_episode_steps=8)
    policy = _fast(name)
    policy.attach_env(env)
    rewards, lengths = evaluate_policy(policy, env, n_eval_episodes=2, return_episode_rewards=True, warn=False)
    assert len(rewards) == 2 and all(n == 8 for n in lengths)
    assert len(policy.timings) == 16
    summary = policy.timing_summary()
    assert set(summary) == set(STAGES) and all(np.isfinite(v) and v >= 0 for v in summary.values())
    env.close()


def test_oracle_combines_with_each_variant():
    for name in ("forte-no-tsr", "forte-no-dir", "forte-teb"):
        p = make_policy(name, predictor="oracle")
        assert p.predictor_name == "oracle"
    cfg = make_policy("forte-no-dir", predictor="oracle", tsr={"eta": 2.0}).config
    assert cfg.planners["tsr"]["w_dir"] == 0.0 and cfg.planners["tsr"]["eta"] == 2.0
    # the same through the namespace mapping
    cfg = make_policy("forte-no-dir", planners={"tsr": {"eta": 2.0}}).config
    assert cfg.planners["tsr"]["w_dir"] == 0.0 and cfg.planners["tsr"]["eta"] == 2.0


def test_strict_overrides():
    with pytest.raises(ConfigError):
        make_policy("forte-dwa", predicter="oracle")
    with pytest.raises(ConfigError):
        make_policy("forte-dwa", tsr={"w_dirr": 0.0})
    with pytest.raises(KeyError):
        make_policy("forte-nope")


def _obs(batch: int, dist: float = 4.0) -> dict[str, np.ndarray]:
    """Synthetic observation without humans keys: an empty corridor 4 m wide, goal ahead."""
    ang = np.linspace(-3 * np.pi / 4, 3 * np.pi / 4, N_BEAMS)
    with np.errstate(divide="ignore"):
        r = np.where(np.abs(np.sin(ang)) > 1e-6, 2.0 / np.abs(np.sin(ang)), 20.0)
    scan = np.minimum(r, 20.0).astype(np.float32)
    return {
        "scan": np.tile(scan, (batch, 1)),
        "pose": np.zeros((batch, 3), np.float32),
        "velocity": np.tile(np.array([0.3, 0.0], np.float32), (batch, 1)),
        "goal": np.tile(np.array([dist, 0.0], np.float32), (batch, 1)),
    }


@pytest.mark.parametrize("name", ["forte-dwa", "forte-teb", "forte-no-tsr", "dwa-plain"])
def test_empty_corridor_drives_toward_goal(name):
    policy = _fast(name)
    obs = _obs(1)
    act, _ = policy.predict(obs, episode_start=np.array([True]))
    for _ in range(3):
        act, _ = policy.predict(obs, episode_start=np.array([False]))
    v, w = act[0]
    # TEB-like: its first band segment currently turns at the window limit (0.3 rad/s) on a
    # near-straight path (see the report); DWA and the rest go straight
    assert v > 0.1 and abs(w) < (0.31 if name == "forte-teb" else 0.1)
    # a goal to the left turns the robot left
    obs_l = _obs(1)
    obs_l["goal"][:] = (2.0, 1.0)  # inside the corridor
    act, _ = _fast(name).predict(obs_l, episode_start=np.array([True]))
    assert act[0, 1] > 0.0


def test_batched_observation_keeps_one_state_per_index():
    policy = _fast("forte-dwa")
    obs = _obs(2)
    obs["goal"][1] = (2.0, -1.0)  # index 1 turns right, index 0 goes straight
    act, state = policy.predict(obs, state=None, episode_start=np.array([True, True]))
    assert act.shape == (2, 2) and act.dtype == np.float32 and state is None
    assert act[1, 1] < act[0, 1]
    for _ in range(3):
        policy.predict(obs, episode_start=np.array([False, False]))
    assert [len(s.history) for s in policy._states] == [4, 4]
    # unbatched observations give an unbatched action
    single = {k: v[0] for k, v in obs.items()}
    a1, _ = policy.predict(single)
    assert a1.shape == (2,)


def test_history_reset_on_episode_start():
    policy = _fast("forte-dwa")
    obs = _obs(2)
    for _ in range(5):
        policy.predict(obs, episode_start=np.array([False, False]))
    assert [len(s.history) for s in policy._states] == [5, 5]
    assert policy._states[0].prev_path_world is not None
    policy.predict(obs, episode_start=np.array([True, False]))
    assert [len(s.history) for s in policy._states] == [1, 6]


def test_policy_never_reads_humans_keys():
    class Guard(dict):
        def __getitem__(self, k):
            if k.startswith("humans"):
                raise AssertionError(f"policy read {k!r}")
            return super().__getitem__(k)

    obs = Guard(_obs(1))
    obs["humans"] = np.zeros((1, 24, 5), np.float32)
    obs["humans_mask"] = np.zeros((1, 24), np.int8)
    act, _ = _fast("forte-dwa").predict(obs, episode_start=np.array([True]))
    assert np.all(np.isfinite(act))
    act, _ = _fast("forte-dwa").predict(_obs(1))  # and no humans keys at all
    assert np.all(np.isfinite(act))


def test_previous_path_carried_into_the_new_frame():
    policy = _fast("forte-dwa")
    obs = _obs(1)
    obs["pose"][:] = 0.0
    policy.predict(obs, episode_start=np.array([True]))
    world = policy._states[0].prev_path_world.copy()  # cycle 1's path, robot at the world origin
    np.testing.assert_allclose(world[0], [0.0, 0.0], atol=1e-12)
    seen = []
    guidance = policy._states[0].guidance
    plan = guidance.plan
    guidance.plan = lambda ctx: (seen.append(ctx.previous_path), plan(ctx))[1]
    obs2 = _obs(1)
    obs2["pose"][:] = (0.2, 0.1, 0.3)
    policy.predict(obs2)
    prev = seen[0]
    assert prev is not None and prev.shape == world.shape
    # the old start (0, 0) seen from (0.2, 0.1, 0.3): R(-0.3) (-0.2, -0.1), worked by hand
    np.testing.assert_allclose(prev[0], [-0.220619, -0.036430], atol=1e-6)
    # and every point moved rigidly: distances between points are kept
    np.testing.assert_allclose(np.diff(prev, axis=0), np.diff(world, axis=0) @ np.array(
        [[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]]), atol=1e-6)


def test_draw_overlay_on_env_frame():
    env = gym.make("ForteScenario1-v0", render_mode="rgb_array", max_episode_steps=3)
    policy = make_policy("forte-oracle")
    policy.attach_env(env)
    obs, _ = env.reset(seed=0)
    plain = env.unwrapped.render_frame().copy()
    policy.predict({k: v[None] for k, v in obs.items()}, episode_start=np.array([True]))
    env.unwrapped.set_render_overlay(policy.draw_overlay)
    frame = env.render()
    assert frame.shape == plain.shape and frame.dtype == np.uint8
    assert (frame != plain).any()
    env.close()


def test_oracle_with_vec_env_attaches_per_index():
    venv = DummyVecEnv([lambda: gym.make("ForteScenario1-v0", max_episode_steps=4) for _ in range(2)])
    policy = make_policy("forte-oracle")
    policy.attach_env(venv)
    rewards, lengths = evaluate_policy(policy, venv, n_eval_episodes=2, return_episode_rewards=True, warn=False)
    assert len(lengths) == 2
    assert policy._states[1].predictor.env is venv.envs[1]


def test_sample_aggregate_reaches_the_sampling_predictor():
    """FORTE hands the LDM its sample aggregation (default "max", the paper's "mean" a switch);
    it is the one setting (predictor_kwargs may not carry it); a bad value fails at construction."""
    from policies.forte import FORTE_SAMPLE_AGGREGATE

    assert make_policy("forte-dwa", predictor="ldm")._new_predictor().aggregate == FORTE_SAMPLE_AGGREGATE == "max"
    assert make_policy("forte-dwa", predictor="ldm", sample_aggregate="mean")._new_predictor().aggregate == "mean"
    assert make_policy("forte-dwa", predictor="ldm", sample_aggregate="q75")._new_predictor().aggregate == "q75"
    with pytest.raises(ConfigError, match="sample_aggregate"):
        make_policy("forte-dwa", predictor="ldm", predictor_kwargs={"aggregate": "q75"})
    assert not hasattr(make_policy("forte-dwa", predictor="cv-track")._new_predictor(), "aggregate")
    with pytest.raises(ConfigError, match="sample_aggregate"):
        make_policy("forte-dwa", sample_aggregate="median")


@pytest.mark.parametrize("key, bad", [("pose", np.nan), ("velocity", np.inf), ("goal", -np.inf)])
def test_a_non_finite_pose_velocity_or_goal_is_a_clear_error(key, bad):
    """Known answer: a NaN or infinite entry of pose, velocity or goal is a ValueError naming the
    key (and the batch index), raised before the policy's state changes."""
    policy = _fast("forte-dwa")
    obs = _obs(2)
    policy.predict(obs, episode_start=np.array([True, True]))
    obs[key][1, 0] = bad
    with pytest.raises(ValueError, match=rf"observation\['{key}'\]\[1\] must be finite, got \[.*{bad}"):
        policy.predict(obs)
    assert [len(s.history) for s in policy._states] == [1, 1]  # nothing was pushed
    single = {k: v[1] for k, v in obs.items()}
    with pytest.raises(ValueError, match=rf"observation\['{key}'\] must be finite"):
        policy.predict(single)


def test_nan_inf_and_zero_beams_drive_as_no_return():
    """Known answer: the corridor's no-return beams (at the 20 m maximum range) given as NaN, inf
    or 0 give the clean scan's actions, cycle by cycle."""
    clean = _obs(1)
    far = clean["scan"][0] >= 20.0
    assert far.any()
    for value in (np.nan, np.inf, 0.0):
        obs = {k: v.copy() for k, v in clean.items()}
        obs["scan"][0, far] = value
        a, b = _fast("forte-dwa"), _fast("forte-dwa")
        for k in range(3):
            start = np.array([k == 0])
            assert np.array_equal(a.predict(obs, episode_start=start)[0], b.predict(clean, episode_start=start)[0])
