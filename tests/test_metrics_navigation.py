"""Known answers of the navigation metrics (forte_gym.metrics.navigation)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from forte_gym.metrics.navigation import (
    PERSONAL_SPACE_RADIUS,
    count_entries,
    path_length,
    pedestrian_distances,
    stage_time_stats,
    static_distances,
    time_inside,
    wilson_interval,
)


@pytest.mark.parametrize("k, n, lo, hi", [(10, 20, 0.299, 0.701), (0, 10, 0.0, 0.278), (20, 20, 0.839, 1.0),
                                          (42, 50, 0.715, 0.917)])
def test_wilson_interval_known_answers(k, n, lo, hi):
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=1e-3)


def test_wilson_interval_without_episodes_is_uninformative():
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_path_length_of_a_known_polyline():
    assert path_length(np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]])) == pytest.approx(7.0)
    assert path_length(np.array([[1.0, 2.0]])) == 0.0


def test_static_distance_to_a_wall_and_a_pillar():
    wall = np.array([[0.0, 0.0, 5.0, 0.0]])  # along the x axis, 5 m long
    pillar = np.array([[3.0, 1.5, 0.4]])
    robot_r = 0.2
    xy = np.array([[1.0, 0.5],   # 0.5 m above the wall: 0.5 - 0.2
                   [7.0, 0.0],   # 2 m past the wall's end: 2 - 0.2
                   [3.0, 0.95]])  # between wall (0.95 m) and pillar (0.55 - 0.4 = 0.15 m)
    d = static_distances(xy, wall, pillar, robot_r)
    assert d == pytest.approx([0.3, 1.8, 0.15 - 0.2])
    assert static_distances(xy, np.zeros((0, 4)), np.zeros((0, 3)), robot_r).tolist() == [math.inf] * 3


def test_robot_parked_beside_a_pedestrian_path_known_intrusion_time():
    """The robot (r = 0.2 m) is parked for 2 s with its centre 0.5 m from the straight path of
    a pedestrian (r = 0.3 m) walking by at 1 m/s, centred on the robot's abscissa. Surface to
    surface, the pedestrian is inside the 0.5 m personal space while its centre is within
    0.5 + 0.2 + 0.3 = 1 m of the robot's, i.e. for |x| < sqrt(1 - 0.5^2) = 0.866 m: 1.732 s
    in continuous time; sampled every 0.1 s at x = -0.9, -0.8, ..., 1.0, 17 samples are inside."""
    dt, v, steps = 0.1, 1.0, 20
    t = dt * np.arange(1, steps + 1)
    ped_x = -1.0 + v * t
    humans = np.zeros((steps, 1, 5))
    humans[:, 0, 0], humans[:, 0, 2], humans[:, 0, 4] = ped_x, v, 0.3
    robot_xy = np.tile([0.0, 0.5], (steps, 1))
    d = pedestrian_distances(robot_xy, humans, robot_radius=0.2)
    assert d.min() == pytest.approx(0.0)  # closest approach: centres 0.5 m apart
    assert PERSONAL_SPACE_RADIUS == 0.5
    assert time_inside(d, dt) == pytest.approx(1.7)
    assert abs(time_inside(d, dt) - 2 * math.sqrt(1 - 0.25) / v) <= dt
    assert count_entries(d) == 1


def test_count_entries_counts_each_entry_and_an_inside_start():
    assert count_entries(np.array([1.0, 0.4, 0.3, 0.6, 0.2, 0.7])) == 2
    assert count_entries(np.array([0.1, 0.6, 0.4])) == 2
    assert count_entries(np.array([0.5, 0.9])) == 0  # exactly at the radius is outside
    assert count_entries(np.array([])) == 0


def test_no_pedestrians_give_infinite_distance():
    d = pedestrian_distances(np.zeros((3, 2)), np.zeros((3, 0, 5)), 0.2)
    assert np.isinf(d).all() and time_inside(d, 0.1) == 0.0


def test_stage_time_stats_in_ms():
    timings = [{"total": 1e-3 * k, "guidance": 2e-3} for k in range(1, 101)]
    st = stage_time_stats(timings, ("guidance", "total", "prediction"))
    assert st["total"] == pytest.approx({"median": 50.5, "mean": 50.5, "p95": 95.05})
    assert st["guidance"]["p95"] == pytest.approx(2.0)
    assert "prediction" not in st
