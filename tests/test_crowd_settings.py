"""The crowd settings: crowd_model x robot_interaction, the pedsim port, the oracle."""
from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import forte_gym  # noqa: F401  (registers the envs)
from forte_gym.config import ConfigError
from forte_gym.registration import ENV_IDS, PROBE_ENV_IDS
from forte_gym.sim.crowd import PedestrianSpec, make_crowd
from forte_gym.sim.pedsim import PedsimConfig, PedsimCrowd, obstacle_force, social_force

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("social_force", "pedsim")
INTERACTIONS = ("invisible", "visible", "partial")
COMBOS = [(m, i) for m in MODELS for i in INTERACTIONS]
ALL_IDS = ENV_IDS + PROBE_ENV_IDS


def _rollout(env_id: str, kwargs: dict, seed: int, actions, steps: int):
    """(privileged_humans per step, observations per step) until the end or ``steps``."""
    env = gym.make(env_id, **kwargs)
    obs, info = env.reset(seed=seed)
    humans, observations = [info["privileged_humans"]], [obs]
    for t in range(steps):
        obs, _, term, trunc, info = env.step(np.asarray(actions(t), np.float32))
        humans.append(info["privileged_humans"])
        observations.append(obs)
        if term or trunc:
            break
    env.close()
    return humans, observations


def _drive(t: int):
    return (0.45, 0.8 * math.sin(0.15 * t))


def _same(a, b) -> bool:
    ha, oa = a
    hb, ob = b
    return len(ha) == len(hb) and all(np.array_equal(x, y) for x, y in zip(ha, hb)) and all(
        all(np.array_equal(x[k], y[k]) for k in x) for x, y in zip(oa, ob))


# -- the pedsim port against libpedsim's formulas, computed by hand --------------------------------

def test_pedsim_social_force_reproduces_the_hand_computed_libpedsim_force():
    # agent i at (0, 0) walking at (1, 0) m/s, neighbour j standing at (2, 1) (ped_agent.cpp
    # socialForce, lambda 2, gamma 0.35, n 2, n' 3):
    #   d = (2, 1), |d| = sqrt(5) = 2.236068, d^ = (0.894427, 0.447214)
    #   t = 2 (v_i - v_j) + d^ = (2.894427, 0.447214), |t| = 2.928773, t^ = (0.988272, 0.152697)
    #   theta = atan2(d^) - atan2(t^) = 0.463648 - 0.153297 = 0.310351
    #   B = 0.35 |t| = 1.025070, |d| / B = 2.181380
    #   f_v = -exp(-2.181380 - (3 B theta)^2 = 0.910921) = -exp(-3.092301) = -0.045400
    #   f_a = -sign(theta) exp(-2.181380 - (2 B theta)^2 = 0.404854) = -exp(-2.586234) = -0.075305
    #   f = f_v t^ + f_a (-t^_y, t^_x) = (-0.044867 + 0.011499, -0.006932 - 0.074421)
    #     = (-0.033368, -0.081354)
    hand = np.array([-0.033368, -0.081354])
    # the same from the formula with the math module, step by step
    d = (2.0, 1.0)
    dl = math.hypot(*d)
    dh = (d[0] / dl, d[1] / dl)
    t = (2.0 * 1.0 + dh[0], 2.0 * 0.0 + dh[1])
    tl = math.hypot(*t)
    th = (t[0] / tl, t[1] / tl)
    theta = math.atan2(dh[1], dh[0]) - math.atan2(th[1], th[0])
    b = 0.35 * tl
    fv = -math.exp(-dl / b - (3.0 * b * theta) ** 2)
    fa = -math.copysign(1.0, theta) * math.exp(-dl / b - (2.0 * b * theta) ** 2)
    formula = np.array([fv * th[0] - fa * th[1], fv * th[1] + fa * th[0]])
    np.testing.assert_allclose(formula, hand, atol=2e-6)

    pos = np.array([[0.0, 0.0], [2.0, 1.0]])
    vel = np.array([[1.0, 0.0], [0.0, 0.0]])
    got = social_force(pos, vel, PedsimConfig())
    np.testing.assert_allclose(got[0], hand, atol=2e-6)
    # and j as the robot, with its position difference halved (TempleRAIL's factor 2):
    # |d| = 1.118034, direction and t unchanged, |d| / B = 1.090690
    #   f_v = -exp(-1.090690 - 0.910921) = -0.135124, f_a = -exp(-1.090690 - 0.404854) = -0.224132
    #   f = (-0.135124 * 0.988272 + 0.224132 * 0.152697, -0.135124 * 0.152697 - 0.224132 * 0.988272)
    robot = social_force(pos[:1], vel[:1], PedsimConfig(), others=np.array([[2.0, 1.0, 0.0, 0.0]]),
                         robot_distance_scale=2.0)
    np.testing.assert_allclose(robot[0], [-0.099315, -0.242136], atol=3e-6)
    # the total libpedsim acceleration of agent i in a crowd (no walls, waypoint straight ahead,
    # vmax 1.34): desired (1.34 * (1, 0) - (1, 0)) / 0.5 = (0.68, 0) plus 5.1 times the social force
    specs = [PedestrianSpec((0.0, 0.0), ((10.0, 0.0),), 1.34), PedestrianSpec((2.0, 1.0), ((2.0, 1.0),), 1.0,
                                                                           depart_time=99.0)]
    crowd = PedsimCrowd(specs)
    crowd.vel = vel.copy()
    crowd.plan(0.1)
    np.testing.assert_allclose(crowd.accelerations()[0], [0.68 + 5.1 * -0.033368, 5.1 * -0.081354], atol=2e-5)


def test_pedsim_obstacle_force_is_the_closest_surface_only():
    # pedestrian (radius 0.25) at (0, 0.5): wall y = 0 at gap 0.25 m, a pillar (r 0.3) at (0, 1.6)
    # at gap 1.6 - 0.5 - 0.3 - 0.25 = 0.55 m; libpedsim keeps the closest: 10 exp(-0.25 / 0.2) up
    crowd = PedsimCrowd([PedestrianSpec((0.0, 0.5), ((0.0, 0.5),), 1.0, 0.25, depart_time=99.0)],
                        segments=np.array([[-5.0, 0.0, 5.0, 0.0]]), circles=np.array([[0.0, 1.6, 0.3]]))
    crowd.plan(0.1)
    np.testing.assert_allclose(crowd.accelerations()[0], [0.0, 10.0 * 0.2865048], atol=1e-6)
    np.testing.assert_allclose(obstacle_force(np.array([[[0.0, 1.0], [0.0, -1.0]]]), np.array([[0.25, 0.55]]), 0.2)[0],
                               [0.0, 0.2865048], atol=1e-7)


def test_pedsim_integration_is_libpedsim_move():
    # one step of h: v <- v + h a (capped at vmax), p <- p + h v; a lone walker from rest toward
    # (10, 0) at vmax 1.2: a = (1.2, 0) / 0.5 = (2.4, 0), after 0.05 s v = 0.12, p = 0.006
    crowd = PedsimCrowd([PedestrianSpec((0.0, 0.0), ((10.0, 0.0),), 1.2)])
    crowd.plan(0.1)
    crowd.integrate(0.05)
    np.testing.assert_allclose(crowd.vel[0], [0.12, 0.0], atol=1e-12)
    np.testing.assert_allclose(crowd.pos[0], [0.006, 0.0], atol=1e-12)
    for _ in range(80):  # 4 s, about 4.5 m: still short of the waypoint
        crowd.integrate(0.05)
    # explicit Euler of dv/dt = (1.2 - v) / 0.5: v_k = 1.2 (1 - (1 - 0.05 / 0.5)^k)
    assert crowd.vel[0, 0] == pytest.approx(1.2 * (1.0 - 0.9 ** 81), rel=1e-12)
    # a speed above vmax is capped: 3 + 0.05 (1.2 - 3) / 0.5 = 2.82 -> 1.2
    crowd.vel[0] = (3.0, 0.0)
    crowd.integrate(0.05)
    np.testing.assert_allclose(crowd.vel[0], [1.2, 0.0], atol=1e-12)


# -- robot_interaction -------------------------------------------------------------------------

def _walk_past(obstacle: str, scale: float = 2.0, steps: int = 60):
    """The walker's (x, y) per step, walking along y = 0 toward (10, 0) at 1.3 m/s past something
    standing at (4, 0.3): the robot (an agent of the crowd, at rest) or a pedestrian pinned there."""
    cfg = PedsimConfig(contact_constraints=False)
    walker = PedestrianSpec((0.0, 0.0), ((10.0, 0.0),), 1.3)
    stander = PedestrianSpec((4.0, 0.3), ((4.0, 0.3),), 1.3, depart_time=1e9)
    if obstacle == "robot":
        crowd = PedsimCrowd([walker], cfg=cfg, robot_distance_scale=scale)
        robot = np.array([4.0, 0.3, 0.18, 0.0, 0.0])
    else:
        crowd = PedsimCrowd([walker, stander], cfg=cfg)
        robot = None
    path = []
    for _ in range(steps):
        crowd.plan(0.1, robot)
        for _ in range(2):  # the env's two libpedsim steps per control step
            crowd.integrate(0.05)
            if obstacle == "pedestrian":  # it stands still whatever pushes it
                crowd.pos[1], crowd.vel[1] = (4.0, 0.3), (0.0, 0.0)
                crowd.bodies[1].position, crowd.bodies[1].velocity = (4.0, 0.3), (0.0, 0.0)
        crowd.finish(0.1)
        path.append(crowd.pos[0].copy())
    return np.array(path)


def _first_turn(path: np.ndarray, dy: float = 0.05) -> int:
    """The first step at which the walker is ``dy`` m off its line."""
    return int(np.flatnonzero(np.abs(path[:, 1]) > dy)[0])


def test_pedsim_walker_turns_away_from_a_robot_earlier_than_from_a_pedestrian():
    robot, ped = _walk_past("robot"), _walk_past("pedestrian")
    assert _first_turn(robot) < _first_turn(ped)
    assert robot[:, 1].max() <= 0.0 and ped[:, 1].max() <= 0.0  # away from it, to the right
    assert robot[:, 1].min() < ped[:, 1].min()  # and further
    # with the scale set to 1 the robot is an ordinary pedestrian: the same trajectory
    assert np.array_equal(_walk_past("robot", scale=1.0), ped)
    # dividing the distance by less than 1 makes the robot count less than a pedestrian
    assert _first_turn(_walk_past("robot", scale=0.5)) > _first_turn(ped)


@pytest.mark.parametrize("model", MODELS)
def test_invisible_crowd_does_not_depend_on_the_actions(model):
    for env_id, seed in (("ForteCrowdedCorridor-v0", 2), ("ForteScenario2-v0", 3)):
        kw = {"crowd_model": model, "robot_interaction": "invisible"}
        still, _ = _rollout(env_id, kw, seed, lambda t: (0.0, 0.0), 60)
        moving, _ = _rollout(env_id, kw, seed, _drive, 60)
        n = min(len(still), len(moving))
        assert n > 20
        assert all(np.array_equal(a, b) for a, b in zip(still[:n], moving[:n]))
        # (not vacuous: a visible robot changes the crowd)
        kw["robot_interaction"] = "visible"
        still, _ = _rollout(env_id, kw, seed, lambda t: (0.0, 0.0), 60)
        moving, _ = _rollout(env_id, kw, seed, _drive, 60)
        n = min(len(still), len(moving))
        assert not all(np.array_equal(a, b) for a, b in zip(still[:n], moving[:n]))


@pytest.mark.parametrize("model", MODELS)
def test_partial_with_probability_0_is_invisible_and_with_1_is_visible(model):
    for env_id, seed in (("ForteCrowdedCorridor-v0", 2), ("ForteScenario2-v0", 3)):
        run = {i: _rollout(env_id, {"crowd_model": model, "robot_interaction": i}, seed, _drive, 80)
               for i in ("invisible", "visible")}
        assert not _same(run["invisible"], run["visible"])
        for p, other in ((0.0, "invisible"), (1.0, "visible")):
            kw = {"crowd_model": model, "robot_interaction": "partial", "reaction_probability": p}
            assert _same(_rollout(env_id, kw, seed, _drive, 80), run[other])


def test_partial_draws_who_sees_the_robot_per_episode_from_the_seed():
    env = gym.make("ForteCrowdedCorridor-v0", robot_interaction="partial", reaction_probability=0.2)
    u = env.unwrapped
    seen, masks = 0, []
    for seed in range(60):
        env.reset(seed=seed)
        seen += int(u.crowd.sees_robot.sum())
        masks.append(u.crowd.sees_robot.copy())
    n = 60 * u.crowd.n
    assert abs(seen / n - 0.2) < 0.05  # 720 pedestrians: 0.2 +- 3.4 std
    env.reset(seed=7)
    assert np.array_equal(u.crowd.sees_robot, masks[7])  # the same draw for the same seed
    assert len({m.tobytes() for m in masks}) > 30  # and different across episodes
    # the draw leaves the env's RNG alone: the pedestrians are those of the invisible setting
    other = gym.make("ForteCrowdedCorridor-v0").unwrapped
    other.reset(seed=7)
    assert np.array_equal(other.crowd.pos, u.crowd.pos) and np.array_equal(other.crowd.pref_speed,
                                                                           u.crowd.pref_speed)


def test_social_force_visible_is_the_former_pedestrians_see_robot():
    # the former pedestrians_see_robot=True passed the robot disk (x, y, r): the social-force
    # model ignores the robot's velocity, so "visible" repels from the same disk
    env = gym.make("ForteCorridor-v0", robot_interaction="visible")
    env.reset(seed=0)
    u = env.unwrapped
    disk = np.array([u.robot_pose[0], u.robot_pose[1], u.robot_spec.radius])
    twin = u.crowd.clone()
    twin.plan(0.1, disk)
    u.crowd.plan(0.1, u._robot_agent(u.robot))
    assert np.array_equal(np.array(twin._force), np.array(u.crowd._force))


def test_pedestrians_see_robot_is_replaced():
    for value in (True, False):
        with pytest.raises(ConfigError, match="robot_interaction='visible'"):
            gym.make("ForteCorridor-v0", pedestrians_see_robot=value)


# -- pedsim speeds -----------------------------------------------------------------------------

def test_pedsim_draws_desired_speeds_where_the_scenario_draws_speeds():
    env = gym.make("ForteCrowdedCorridor-v0", crowd_model="pedsim")
    speeds = []
    for seed in range(30):
        env.reset(seed=seed)
        speeds.append(env.unwrapped.crowd.pref_speed)
    s = np.concatenate(speeds)
    # 12 pedestrians, 3 of them zig-zagging crossers whose slower half range the scenario keeps
    assert abs(np.median(s) - 1.34) < 0.1 and s.max() <= 1.34 + 3 * 0.26
    # an explicit speed range is kept, and desired_speed=None keeps the scenario's draws exactly
    u = gym.make("ForteCrowdedCorridor-v0", crowd_model="pedsim", ped_speed_range=(0.5, 0.6)).unwrapped
    u.reset(seed=0)
    assert np.all((u.crowd.pref_speed >= 0.5) & (u.crowd.pref_speed <= 0.6))
    a = gym.make("ForteScenario4-v0", crowd_model="pedsim", pedsim={"desired_speed": None}).unwrapped
    b = gym.make("ForteScenario4-v0").unwrapped
    a.reset(seed=5)
    b.reset(seed=5)
    assert np.array_equal(a.crowd.pref_speed, b.crowd.pref_speed) and np.array_equal(a.crowd.pos, b.crowd.pos)
    assert isinstance(a.crowd, PedsimCrowd) and not isinstance(b.crowd, PedsimCrowd)


def test_make_crowd_rejects_an_unknown_model():
    with pytest.raises(ValueError, match="crowd model"):
        make_crowd("orca", [])


# -- the oracle in a reacting crowd ------------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_oracle_of_a_reacting_crowd_is_exact_while_the_command_is_held(model):
    env = gym.make("ForteCrowdedCorridor-v0", crowd_model=model, robot_interaction="visible")
    env.reset(seed=11)
    u = env.unwrapped
    for _ in range(15):
        env.step(np.array([0.3, 0.2], np.float32))
    future = u.privileged_future_humans(10)
    real = []
    for _ in range(10):  # the same command: the forecast is what happens
        _, _, term, _, info = env.step(np.array([0.3, 0.2], np.float32))
        assert not term
        real.append(info["privileged_humans"])
    np.testing.assert_array_equal(future, np.array(real))
    # a different command: the crowd reacts otherwise than forecast
    future = u.privileged_future_humans(10)
    real = []
    for _ in range(10):
        real.append(env.step(np.array([-0.2, -1.5], np.float32))[4]["privileged_humans"])
    assert not np.array_equal(future, np.array(real))


def test_oracle_scans_of_a_reacting_crowd_are_the_real_scans_while_the_command_is_held():
    kw = {"crowd_model": "pedsim", "robot_interaction": "visible", "lidar": {"noise_std": 0.0}}
    envs = [gym.make("ForteScenario2-v0", **kw) for _ in range(2)]
    for env in envs:
        env.reset(seed=3)
        for _ in range(12):
            env.step(np.array([0.4, -0.3], np.float32))
    poses, scans = [], []
    for _ in range(8):
        obs, _, term, _, _ = envs[0].step(np.array([0.4, -0.3], np.float32))
        assert not term
        poses.append(envs[0].unwrapped.robot_pose)
        scans.append(obs["scan"])
    np.testing.assert_array_equal(envs[1].unwrapped.privileged_future_scans(np.array(poses)), np.array(scans))


# -- every registered id, every setting --------------------------------------------------------

@pytest.mark.parametrize(("model", "interaction"), COMBOS)
@pytest.mark.parametrize("env_id", ALL_IDS)
def test_every_env_id_builds_runs_and_passes_the_checker(env_id, model, interaction):
    env = gym.make(env_id, crowd_model=model, robot_interaction=interaction, reaction_probability=0.5)
    check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=0)
    for _ in range(5):
        obs, _, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and np.isfinite(info["privileged_humans"]).all()
        if term or trunc:
            break
    assert np.isfinite(env.unwrapped.privileged_future_humans(3)).all()


_DIGESTS = """
import hashlib, json, math, sys
import numpy as np, gymnasium as gym
import forte_gym
ids, combos = json.loads(sys.argv[1]), json.loads(sys.argv[2])
out = {}
for env_id in ids:
    for model, inter in combos:
        env = gym.make(env_id, crowd_model=model, robot_interaction=inter, reaction_probability=0.5)
        obs, info = env.reset(seed=3)
        h = hashlib.sha256(info["privileged_humans"].tobytes())
        for t in range(8):
            obs, r, term, trunc, info = env.step(np.array([0.4, math.sin(0.3 * t)], np.float32))
            h.update(info["privileged_humans"].tobytes()); h.update(obs["scan"].tobytes())
            if term or trunc:
                break
        h.update(env.unwrapped.privileged_future_humans(3).tobytes())
        out[env_id + "/" + model + "/" + inter] = h.hexdigest()
print(json.dumps(out))
"""


def test_same_seed_rollouts_are_identical_across_processes_in_every_setting():
    args = [json.dumps(list(ALL_IDS)), json.dumps(COMBOS)]
    here = subprocess.run([sys.executable, "-c", _DIGESTS, *args], capture_output=True, text=True, check=True,
                          cwd=ROOT).stdout
    there = subprocess.run([sys.executable, "-c", _DIGESTS, *args], capture_output=True, text=True, check=True,
                           cwd=ROOT, env={**os.environ, "PYTHONHASHSEED": "123"}).stdout
    a, b = json.loads(here), json.loads(there)
    assert len(a) == len(ALL_IDS) * len(COMBOS) and a == b
    # and the settings are different crowds (pedsim vs social force, visible vs invisible)
    cid = ALL_IDS[0]
    assert len({a[f"{cid}/{m}/{i}"] for m, i in COMBOS}) >= 4
    assert hashlib.sha256(here.encode()).hexdigest() == hashlib.sha256(there.encode()).hexdigest()
