"""Bayesian static map with ray casting (paper Sec. IV-B)."""
from __future__ import annotations

import numpy as np
import pytest

from forte_gym.data.synthetic import cast_scan
from forte_gym.mapping import StaticMapParams, bayesian_static_map
from forte_gym.mapping.static_map import static_map_from_updates, traversed_cells

WALL = np.array([[3.0, -5.0, 3.0, 5.0]])  # x = 3 m, cells of row 30 (x in [3.0, 3.1))


def _logodds(p):
    return np.log(p / (1 - p))


def test_wall_occupied_front_free_behind_unknown():
    poses = np.zeros((10, 3))
    scans = np.stack([cast_scan(p, WALL + [0.05, 0, 0.05, 0]) for p in poses])  # wall at x = 3.05
    prm = StaticMapParams()
    probs, binary = bayesian_static_map(scans, poses, np.zeros(3), prm)
    assert probs.shape == binary.shape == (64, 64) and probs.dtype == np.float32
    assert (binary[30, 20:44] == 1).all() and probs[30, 32] == pytest.approx(prm.p_max, abs=1e-6)
    assert (probs[1:29, 20:44] < 0.5).all() and probs[10, 32] == pytest.approx(prm.p_min, abs=1e-6)
    assert np.allclose(probs[35:, 25:39], prm.p_prior)  # behind the wall: never observed
    assert binary[:29].sum() == 0 and binary[31:].sum() == 0


def test_one_scan_known_log_odds():
    prm = StaticMapParams(p_min=0.01, p_max=0.99)
    scan = cast_scan(np.zeros(3), WALL + [0.05, 0, 0.05, 0])[None]
    probs, _ = bayesian_static_map(scan, np.zeros((1, 3)), np.zeros(3), prm)
    assert probs[30, 32] == pytest.approx(prm.p_occ, abs=1e-6)
    assert probs[15, 32] == pytest.approx(prm.p_free, abs=1e-6)
    # cells outside the 270 deg field of view get no update (behind the robot is outside the grid,
    # so check a side cell seen at 90 deg: it is free)
    assert probs[0, 63] == pytest.approx(prm.p_free, abs=1e-6)


def test_moving_obstacle_is_not_static():
    poses = np.zeros((10, 3))
    scans = np.stack([cast_scan(p, WALL + [0.05, 0, 0.05, 0], discs=np.array([[1.55, -2.0 + 0.4 * k, 0.2]]))
                      for k, p in enumerate(poses)])
    probs, binary = bayesian_static_map(scans, poses, np.zeros(3))
    assert binary[30, 28:36].all()  # the wall stays
    # the person's first position (y = -2 m, column 12) was seen free by later scans
    assert probs[13, 12] < 0.5 and binary[13:16, 10:15].sum() == 0


def test_static_map_in_a_moved_frame_and_clamping():
    poses = np.column_stack([np.linspace(0, 0.9, 10), np.zeros(10), np.zeros(10)])
    scans = np.stack([cast_scan(p, WALL + [0.05, 0, 0.05, 0]) for p in poses])
    frame = np.array([1.0, 0.0, 0.0])  # wall 2.05 m ahead of this frame -> row 20
    probs, binary = bayesian_static_map(scans, poses, frame)
    assert binary[20, 25:40].all() and binary.sum() <= 2 * 64


def test_no_return_beams_free_the_cells_they_cross():
    scans = np.full((1, 1080), 20.0)
    free = traversed_cells(scans, np.zeros((1, 3)))
    assert free[0, 1:, :].all()  # everything in the field of view
    none = traversed_cells(scans, np.zeros((1, 3)), no_return_is_free=False)
    assert not none[0, 5:].any()


def test_occupied_wins_over_free_and_params_validate():
    occ = np.zeros((1, 64, 64), bool)
    occ[0, 5, 5] = True
    free = np.ones((1, 64, 64), bool)
    p, b = static_map_from_updates(occ, free, StaticMapParams(p_min=0.01, p_max=0.99))
    assert p[5, 5] == pytest.approx(0.7, abs=1e-6) and b[5, 5] == 1 and b.sum() == 1
    with pytest.raises(ValueError):
        StaticMapParams(p_occ=0.4)
    with pytest.raises(ValueError):
        StaticMapParams(p_min=0.6)
