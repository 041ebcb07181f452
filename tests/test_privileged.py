"""Known answers of the privileged planner (``make_policy("privileged")``, policies/privileged.py)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

import forte_gym  # noqa: F401  (registers the envs)
from envs.base import ForteEnv
from envs.scenario_base import Scenario
from forte_gym.rollout import rollout
from forte_gym.sim.crowd import PedestrianSpec
from forte_gym.sim.world import StaticWorld, rectangle_segments
from policies import get_method, make_policy
from policies.privileged import PrivilegedConfig, plan_episode, replay_plan

GOAL = (6.0, 0.0)
CROSS_X = 3.0


class _Open(Scenario):
    """An 9 m x 8 m walled hall, robot at the origin facing +x, goal 6 m ahead."""

    name = "test_open"
    robot_start = (0.0, 0.0, 0.0)
    goal = GOAL
    width = 8.0
    time_limit = 40.0
    peds: tuple[PedestrianSpec, ...] = ()
    walls: tuple[tuple[float, float, float, float], ...] = ()

    @property
    def n_pedestrians(self) -> int:  # type: ignore[override]
        return len(self.peds)

    def build_world(self, p):
        return StaticWorld(rectangle_segments(-1.5, -4.0, 7.5, 4.0) + list(self.walls), bounds=(-1.5, -4.0, 7.5, 4.0))

    def sample_pedestrians(self, rng, p):
        return list(self.peds)


def _straight_steps(distance: float, v_max: float = 0.5, acc: float = 1.0, dt: float = 0.1, tol: float = 0.3) -> int:
    """Env steps of the straight accelerate-and-cruise run to within ``tol`` of a goal ``distance`` ahead."""
    x, v, n = 0.0, 0.0, 0
    while distance - x > tol:
        for _ in range(2):  # the env's two substeps of the velocity smoother
            v = min(v + acc * dt / 2, v_max)
            x += v * dt / 2
        n += 1
    return n


def _crossing_env() -> ForteEnv:
    """One pedestrian crosses the straight line at x = 3 m when the robot, at full speed, would be there."""
    t_there = 0.25 + (CROSS_X - 0.125) / 0.5  # accelerate 0.5 s, then cruise at 0.5 m/s
    speed = 1.0
    sc = _Open()
    sc.peds = (PedestrianSpec((CROSS_X, -3.5), ((CROSS_X, 3.5),), speed, 0.3, t_there - 3.5 / speed, "once"),)
    return ForteEnv(scenario=sc)


def test_registered_as_a_privileged_method():
    m = get_method("privileged")
    assert m.privileged and m.local_planner == "--" and "upper bound" in m.description
    policy = make_policy("privileged", margin=0.05)
    assert policy.config.margin == 0.05


def test_empty_corridor_plan_is_the_straight_line_kinematic_time():
    env = gym.make("ForteCorridor-v0", n_pedestrians=0)
    env.reset(seed=0)
    res = plan_episode(env)
    assert res.status == "solvable" and res.verified
    best = _straight_steps(9.5)
    assert best - 1 <= len(res.commands) <= best + 2, (len(res.commands), best)
    assert res.planned_ttg == pytest.approx(len(res.commands) * 0.1)
    # accelerate, then cruise at v_max straight along the axis
    assert np.all(res.commands[5:, 0] == pytest.approx(0.5)) and np.abs(res.states[:, 1]).max() < 0.05
    env.close()


def test_a_crossing_pedestrian_makes_it_wait_or_detour_and_the_replay_reaches_the_goal():
    env = _crossing_env()
    env.reset(seed=0)
    naive = np.tile([0.5, 0.0], (_straight_steps(6.0), 1))
    assert replay_plan(env, naive)["outcome"] == "collision_pedestrian"  # the straight run is hit
    quick = {"max_expansions": 2000}  # A* gives up early here: the beam finds the wait
    res = plan_episode(env, PrivilegedConfig(**quick))
    assert res.status == "solvable" and res.verified
    assert len(res.commands) > _straight_steps(6.0)  # it lost time waiting or going around
    policy = make_policy("privileged", **quick)
    policy.attach_env(env)
    ro = rollout(env, policy, seed=0)
    assert ro.outcome == "success" and ro.min_dist > 0.0
    assert ro.steps == len(policy.last_plan.commands) and policy.last_plan.status == "solvable"
    np.testing.assert_array_equal(policy.last_plan.commands, res.commands)  # deterministic
    env.close()


def test_a_walled_off_goal_is_unsolvable_with_a_certificate():
    sc = _Open()
    sc.walls = tuple(rectangle_segments(GOAL[0] - 0.7, -0.7, GOAL[0] + 0.7, 0.7))
    env = ForteEnv(scenario=sc)
    env.reset(seed=0)
    res = plan_episode(env)
    assert res.status == "unsolvable" and res.certified and res.planned_ttg is None
    assert "not connected" in res.reason
    policy = make_policy("privileged")
    policy.attach_env(env)
    ro = rollout(env, policy, seed=0, max_steps=30)
    assert ro.outcome != "success" and not ro.outcome.startswith("collision")


def test_a_start_inside_a_pedestrian_is_unsolvable():
    sc = _Open()
    sc.peds = (PedestrianSpec((0.1, 0.0), ((0.1, 0.0),), 1.0, 0.3, 100.0, "once"),)  # stands on the robot
    env = ForteEnv(scenario=sc)
    env.reset(seed=0)
    res = plan_episode(env)
    assert res.status == "unsolvable" and res.certified and "overlaps a pedestrian" in res.reason


def test_a_tiny_budget_gives_unknown_never_a_fake_success():
    env = _crossing_env()
    env.reset(seed=0)
    res = plan_episode(env, PrivilegedConfig(max_expansions=3, beam_widths=()))
    assert res.status == "unknown" and res.planned_ttg is None and not res.certified
    assert len(res.commands) >= 1  # the best partial plan it drives before holding still
    policy = make_policy("privileged", max_expansions=3, beam_widths=())
    policy.attach_env(env)
    obs, _ = env.reset(seed=0)
    a, _ = policy.predict({k: v[None] for k, v in obs.items()}, episode_start=np.array([True]))
    assert a.shape == (1, 2) and np.all(np.isfinite(a)) and policy.last_plan.status == "unknown"
    obs, _ = env.reset(seed=1)  # a new episode is noticed without episode_start too
    policy.predict({k: v[None] for k, v in obs.items()})
    assert len(policy.plans) == 2 and len(policy.timings) == 2


def test_a_benchmark_plan_replays_open_loop_through_rollout():
    env = gym.make("ForteScenario2-v0")
    policy = make_policy("privileged")
    policy.attach_env(env)
    ro = rollout(env, policy, seed=0)
    p = policy.last_plan
    assert p.status == "solvable" and p.verified and ro.outcome == "success"
    assert ro.info["sim_time"] == pytest.approx(p.planned_ttg)
    # a straight run would take 7.2 m / 0.5 m/s + the ramp; the plan stays within 2 s of it
    assert p.planned_ttg <= _straight_steps(7.5) * 0.1 + 2.0
    np.testing.assert_allclose(ro.xy[-1], p.states[-1, :2], atol=1e-9)  # the env followed the plan exactly
    assert policy.timings[-1]["total"] == pytest.approx(p.plan_time_s)
    env.close()


def test_a_crowd_that_reacts_to_the_robot_is_refused():
    policy = make_policy("privileged")
    for setting in ({"robot_interaction": "visible"}, {"crowd_model": "pedsim", "robot_interaction": "partial"}):
        env = gym.make("ForteScenario1-v0", **setting)
        with pytest.raises(ValueError, match="react"):
            policy.attach_env(env)
        env.close()
    env = gym.make("ForteScenario1-v0", crowd_model="pedsim")  # pedsim, invisible: a fixed future
    policy.attach_env(env)
    fake = SimpleNamespace(unwrapped=SimpleNamespace(config=SimpleNamespace(robot_interaction="yield")))
    with pytest.raises(ValueError, match="robot_interaction='yield'"):
        policy.attach_env(fake)
    env.close()


def test_predict_needs_the_env():
    obs = {"pose": np.zeros((1, 3), np.float32)}
    with pytest.raises(RuntimeError, match="attach_env"):
        make_policy("privileged").predict(obs)
    assert math.isfinite(PrivilegedConfig().weight)
