"""Known-answer tests of the simulator parts: LiDAR, detections, robot kinematics, crowd."""
from __future__ import annotations

import numpy as np
import pytest

from envs.base import ForteEnv, Scenario, ScenarioParams
from forte_gym.sim.crowd import Crowd, PedestrianSpec
from forte_gym.sim.lidar import Lidar
from forte_gym.sim.robot import DiffDriveRobot
from forte_gym.sim.world import StaticWorld, rectangle_segments
from forte_gym.spec import RobotSpec, SensorSpec


class BoxScenario(Scenario):
    """A 10 m x 6 m room, robot at (1, 0) facing +x, wall x = 9 ahead (8 m), optional people."""

    name = "box"
    robot_start = (1.0, 0.0, 0.0)
    goal = (8.0, 2.5)
    time_limit = 30.0

    def __init__(self, peds=()):
        self.peds = list(peds)
        self.n_pedestrians = len(self.peds)

    def build_world(self, p: ScenarioParams) -> StaticWorld:
        return StaticWorld(rectangle_segments(-1.0, -3.0, 9.0, 3.0))

    def sample_pedestrians(self, rng, p):
        return list(self.peds)


def standing(x, y, r=0.25):
    return PedestrianSpec((x, y), ((x, y),), speed=1.0, radius=r, depart_time=1e9)


def test_wall_at_known_distance():
    lidar = Lidar(SensorSpec())
    wall = np.array([[3.0, -50.0, 3.0, 50.0]])  # x = 3, robot at x = 1 -> 2 m ahead
    r, hit = lidar.cast(np.array([1.0, 0.0, 0.0]), wall, np.zeros((0, 3)))
    a = lidar.angles
    front = np.abs(a) < np.pi / 2 - 1e-3
    np.testing.assert_allclose(r[front], np.minimum(2.0 / np.cos(a[front]), 20.0), rtol=1e-5)
    assert r[np.argmin(np.abs(a))] == pytest.approx(2.0, abs=1e-5)
    assert np.all(r[~front] == 20.0)  # beams pointing away: no return = max range
    assert np.all(hit == -1)


def test_rotated_robot_and_segment_ends():
    lidar = Lidar(SensorSpec(n_beams=361, fov_deg=360.0))
    seg = np.array([[0.0, 2.0, 1.0, 2.0]])  # short segment straight "ahead" of a robot facing +y
    r, _ = lidar.cast(np.array([0.5, 0.0, np.pi / 2]), seg, np.zeros((0, 3)))
    hit = r < 20.0
    ang = lidar.angles[hit]
    # the segment spans +-atan(0.5 / 2) around the heading
    assert np.abs(ang).max() <= np.arctan2(0.5, 2.0) + 1e-6
    assert r[np.argmin(np.abs(lidar.angles))] == pytest.approx(2.0, abs=1e-5)


def test_circle_known_answer_and_beam_set():
    lidar = Lidar(SensorSpec())
    circ = np.array([[3.0, 0.0, 0.25]])
    r, hit = lidar.cast(np.zeros(3), np.zeros((0, 4)), circ)
    a = lidar.angles
    expected = np.abs(np.sin(a)) * 3.0 < 0.25 - 1e-4
    expected &= np.abs(a) < np.pi / 2
    assert np.all(hit[expected] == 0) and np.all(r[expected] < 20)
    margin = np.abs(np.abs(np.sin(a)) * 3.0 - 0.25) < 2e-3  # grazing beams may go either way
    assert np.all(hit[~expected & ~margin] == -1)
    exact = 3.0 * np.cos(a[expected]) - np.sqrt(0.25**2 - (3.0 * np.sin(a[expected])) ** 2)
    np.testing.assert_allclose(r[expected], exact, atol=2e-5)
    assert r[np.argmin(np.abs(a))] == pytest.approx(2.75, abs=1e-4)  # beams sit at +-0.125 deg


def test_pedestrian_is_hit_and_reported_in_humans():
    env = ForteEnv(scenario=BoxScenario([standing(4.0, 0.0, 0.25), standing(1.0, 2.0, 0.3)]), lidar={"noise_std": 0.0})
    obs, _ = env.reset(seed=0)
    a = env.lidar_angles
    centre = np.argmin(np.abs(a))
    assert obs["scan"][centre] == pytest.approx(2.75, abs=1e-4)
    left = np.argmin(np.abs(a - np.pi / 2))
    assert obs["scan"][left] == pytest.approx(1.7, abs=1e-4)
    assert obs["humans_mask"].sum() == 2
    np.testing.assert_allclose(obs["humans"][0], [0.0, 2.0, 0.0, 0.0, 0.3], atol=1e-6)  # nearest first
    np.testing.assert_allclose(obs["humans"][1], [3.0, 0.0, 0.0, 0.0, 0.25], atol=1e-6)
    assert not obs["humans"][2:].any() and not obs["humans_mask"][2:].any()
    assert env.crowd.n == 2


def test_occluded_and_behind_pedestrians_are_not_detected():
    # one person hides behind another; one stands in the 90 deg blind cone behind the robot
    peds = [standing(3.0, 0.0, 0.3), standing(5.0, 0.0, 0.2), standing(-0.5, 0.0, 0.25)]
    env = ForteEnv(scenario=BoxScenario(peds), lidar={"noise_std": 0.0})
    obs, _ = env.reset(seed=0)
    assert obs["humans_mask"].sum() == 1
    np.testing.assert_allclose(obs["humans"][0, :2], [2.0, 0.0], atol=1e-6)


def test_humans_in_robot_frame_with_velocity():
    walker = PedestrianSpec((4.0, 1.0), ((4.0, -3.0),), speed=1.0, radius=0.25, depart_time=0.0)
    env = ForteEnv(scenario=BoxScenario([walker]), lidar={"noise_std": 0.0})
    env.reset(seed=0)
    for _ in range(15):
        obs, *_ = env.step(np.zeros(2))
    st = env.crowd.states()[0]
    # robot at (1, 0) facing +x: robot frame = world shifted by -1 in x
    np.testing.assert_allclose(obs["humans"][0], [st[0] - 1.0, st[1], st[2], st[3], 0.25], atol=1e-5)
    assert st[3] < -0.5  # walking in -y
    np.testing.assert_allclose(obs["goal"], [7.0, 2.5], atol=1e-6)


def test_scan_noise_from_env_rng_and_no_return_stays_max():
    env = ForteEnv(scenario=BoxScenario(), lidar={"noise_std": 0.05})
    obs, _ = env.reset(seed=1)
    clean = env.lidar.cast(env.robot_pose, env.world.segments, np.zeros((0, 3)))[0]
    err = obs["scan"] - clean
    assert 0.03 < err.std() < 0.07
    obs2, _ = env.reset(seed=1)
    assert np.array_equal(obs["scan"], obs2["scan"])


def test_velocity_smoother_and_unicycle():
    robot = DiffDriveRobot(RobotSpec())
    robot.reset(np.zeros(3))
    for _ in range(2):
        robot.step(0.5, 0.0, 0.05)
    assert robot.velocity[0] == pytest.approx(0.1)  # 1 m/s^2 * 0.1 s
    for _ in range(20):
        robot.step(0.5, 0.0, 0.05)
    assert robot.velocity[0] == pytest.approx(0.5)
    robot.reset(np.zeros(3))
    robot.velocity = np.array([0.5, 1.0])
    robot.step(0.5, 1.0, 0.5)  # exact arc: radius 0.5, quarter of... 0.5 rad
    np.testing.assert_allclose(robot.pose, [0.5 * np.sin(0.5), 0.5 * (1 - np.cos(0.5)), 0.5], atol=1e-12)


def test_crowd_clone_is_bit_identical_and_independent():
    specs = [PedestrianSpec((0.0, 0.2 * i), ((8.0, -0.2 * i),), 1.0 + 0.05 * i, 0.25, 0.0, "pingpong")
             for i in range(5)] + [PedestrianSpec((8.0, 0.0), ((0.0, 0.0),), 1.2, 0.25, 0.5)]
    segs = np.array(rectangle_segments(-1.0, -2.0, 9.0, 2.0))
    crowd = Crowd(specs, segments=segs)
    for _ in range(10):
        crowd.step(0.1, substeps=2)
    clone = crowd.clone()
    for _ in range(50):
        crowd.step(0.1, substeps=2)
        clone.step(0.1, substeps=2)
    assert np.array_equal(crowd.states(), clone.states())


def test_social_force_head_on_pair_passes_without_contact():
    specs = [PedestrianSpec((0.0, 0.05), ((10.0, 0.05),), 1.2, 0.25),
             PedestrianSpec((10.0, -0.05), ((0.0, -0.05),), 1.2, 0.25)]
    crowd = Crowd(specs, segments=np.array(rectangle_segments(-1.0, -1.5, 11.0, 1.5)))
    min_gap = np.inf
    for _ in range(150):
        crowd.step(0.1, substeps=2)
        d = np.linalg.norm(crowd.pos[0] - crowd.pos[1]) - 0.5
        min_gap = min(min_gap, d)
        assert np.all(np.abs(crowd.pos[:, 1]) < 1.5 - 0.2)  # walls repel
    assert min_gap > 0.0
    assert crowd.pos[0, 0] > 9.0 and crowd.pos[1, 0] < 1.0  # both arrive
    assert np.all(np.linalg.norm(crowd.vel, axis=1) <= 1.3 * 1.2 + 1e-9)


def test_route_modes():
    once = PedestrianSpec((0.0, 0.0), ((2.0, 0.0),), 1.0)
    ping = PedestrianSpec((0.0, 4.0), ((2.0, 4.0), (0.0, 4.0)), 1.0, mode="pingpong")
    late = PedestrianSpec((0.0, -4.0), ((2.0, -4.0),), 1.0, depart_time=3.0)
    crowd = Crowd([once, ping, late])
    for _ in range(30):
        crowd.step(0.1)
    assert crowd.pos[2, 0] == pytest.approx(0.0, abs=1e-3)  # has not departed yet (t = 3 s)
    for _ in range(70):
        crowd.step(0.1)
    assert crowd.finished[0] and np.linalg.norm(crowd.vel[0]) < 0.05
    assert crowd.pos[0, 0] == pytest.approx(2.0, abs=0.45)
    assert not crowd.finished[1] and np.linalg.norm(crowd.vel[1]) > 0.5
    assert crowd.pos[2, 0] > 1.0
    with pytest.raises(ValueError, match="route mode"):
        PedestrianSpec((0, 0), ((1, 1),), 1.0, mode="zigzag")


def test_world_distance():
    w = StaticWorld(rectangle_segments(0.0, 0.0, 4.0, 2.0), [(2.0, 1.0, 0.3)])
    np.testing.assert_allclose(w.distance(np.array([[1.0, 1.0], [2.0, 0.2], [3.5, 1.0]])), [0.7, 0.2, 0.5])


def test_odometry_is_exact_by_default_and_drifts_when_asked():
    env = ForteEnv(scenario=BoxScenario(), robot={"acc_v": 1e3, "acc_omega": 1e3})
    env.reset(seed=0)
    for _ in range(10):
        obs, *_ = env.step(np.array([0.5, 0.5]))
    np.testing.assert_allclose(obs["pose"], env.robot_pose, atol=1e-6)
    noisy = ForteEnv(scenario=BoxScenario(), robot={"acc_v": 1e3, "acc_omega": 1e3}, odom_noise_std=0.1)
    noisy.reset(seed=0)
    for _ in range(10):
        obs, *_ = noisy.step(np.array([0.5, 0.5]))
    np.testing.assert_allclose(noisy.robot_pose, env.robot_pose)  # the truth is unaffected
    err = np.abs(obs["pose"] - noisy.robot_pose)
    assert 1e-4 < err[:2].max() < 0.2
