"""The two-lane directivity probe (ForteDirectivityProbe-v0): per seed one lane holds
walkers coming toward the robot and the other slower walkers going its way, the side drawn per
seed; and TSR's directivity cost prefers the receding lane on the oracle forecast."""
from __future__ import annotations

import gymnasium as gym
import numpy as np

import forte_gym  # noqa: F401  (registers the envs)
from policies import make_policy


def _lanes(env) -> tuple[float, float]:
    """(sign of y of the oncoming walkers, sign of y of the receding ones)."""
    pos = env.unwrapped.crowd.pos
    return float(np.sign(pos[0, 1])), float(np.sign(pos[1, 1]))


def test_one_lane_comes_toward_the_robot_the_other_recedes_slower():
    env = gym.make("ForteDirectivityProbe-v0")
    sides = []
    for seed in range(8):
        env.reset(seed=seed)
        for _ in range(30):  # 3 s: everyone has departed (departures <= 4 s: the oncoming may still wait)
            env.step(np.zeros(2, dtype=np.float32))
        u = env.unwrapped
        pos, vel = u.crowd.pos, u.crowd.states()[:, 2:4]
        on, rec = _lanes(env)
        assert on == -rec  # opposite lanes, either side of the divider
        assert np.all(np.sign(pos[1::2, 1]) == rec) and np.all(np.sign(pos[0::2, 1]) == on)
        assert np.all(vel[1::2, 0] > 0.2) and np.all(vel[1::2, 0] < 0.45)  # receding, slower than the robot
        assert np.all(vel[0::2, 0] < 0.05)  # oncoming (or not yet departed: social-force drift only)
        sides.append(on)
    assert len(set(sides)) == 2  # the oncoming side is drawn per seed


def test_fast_probe_receding_walkers_move_at_the_oncoming_speeds():
    env = gym.make("ForteDirectivityProbeFast-v0")
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.zeros(2, dtype=np.float32))
    vel = env.unwrapped.crowd.states()[:, 2:4]
    assert np.all(vel[1::2, 0] > 0.8)  # receding at 0.9-1.3 m/s (accelerating from rest)


def test_the_divider_gives_tsr_one_representative_path_per_lane():
    from forte_gym.geometry import transform_points

    env = gym.make("ForteDirectivityProbe-v0")
    obs, _ = env.reset(seed=0)
    policy = make_policy("forte-dwa", predictor="oracle")
    policy.attach_env(env)
    found = None
    for _ in range(80):  # the robot nears the divider's start (x = 3 m)
        a, _ = policy.predict(obs)
        obs, *_ = env.step(a)
        rec = policy.last_records[0]
        sides = set()
        for c in rec.guidance.representatives:
            xy = transform_points(rec.pose, c.path)  # world frame
            inside = (xy[:, 0] > 3.5) & (xy[:, 0] < 5.0)
            if inside.any():
                sides.add(float(np.sign(np.median(xy[inside, 1]))))
        if sides >= {-1.0, 1.0}:
            found = rec
            break
    assert found is not None, "no cycle offered both lanes"
    assert len({c.topology_class for c in found.guidance.representatives}) >= 2


def test_probe_lane_choice_reads_the_lanes_from_the_seed():
    from envs.scenarios import probe_lane_choice

    env = gym.make("ForteDirectivityProbe-v0")
    env.reset(seed=3)
    _, rec = _lanes(env)
    x = np.linspace(0.0, 16.0, 50)
    through = lambda s: np.stack([x, np.where((x > 3) & (x < 14), s * 1.25, 0.0)], 1)  # noqa: E731
    assert probe_lane_choice(3, through(rec)) == "receding"
    assert probe_lane_choice(3, through(-rec)) == "oncoming"
    assert probe_lane_choice(3, np.array([[0.0, 0.0], [2.0, 0.1]])) == "none"
