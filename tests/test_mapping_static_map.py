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


def _receding_history(speed: float = 0.6, steps: int = 10):
    """A sensor standing at the origin and a walker (0.25 m disc) on its x axis walking away at
    ``speed`` m/s from 2 m, 0.1 s per scan."""
    from forte_gym.mapping.history import History

    poses = np.zeros((steps, 3))
    scans = np.stack([cast_scan(p, WALL + [3.0, 0, 3.0, 0], discs=np.array([[2.0 + 0.1 * speed * k, 0.0, 0.25]]))
                      for k, p in enumerate(poses)])  # a far wall at x = 6 m keeps the beams finite
    return History(scans=scans.astype(np.float32), poses=poses, velocities=np.zeros((steps, 2)))


def test_a_walker_walking_away_is_static_at_one_hit_and_moving_at_three():
    from forte_gym.mapping.pipeline import prepare_forte_inputs
    from forte_gym.mapping.static_map import RECEDING_THRESHOLD, static_params

    h = _receding_history()
    for thr, most_static in ((None, True), (RECEDING_THRESHOLD, False)):
        inp = prepare_forte_inputs(h, params=static_params(thr))
        walker = inp.past_ogm[-1].astype(bool)
        walker[55:] = False  # not the wall at 6 m
        assert walker.sum() >= 3
        # its newest cells lie where the walker's own shadow kept every beam away: one hit makes
        # them static at 0.5; three consecutive hits are needed at 0.85, which they never get
        share = inp.static_binary[walker].mean()
        assert share > 0.6 if most_static else share == 0.0
        wall = inp.past_ogm[-1].astype(bool)
        wall[:59] = False
        assert wall.sum() > 10 and inp.static_binary[wall].all()  # the wall, hit every scan, stays static


def test_cv_track_moves_a_receding_walker_only_with_the_receding_threshold():
    from forte_gym.mapping.static_map import RECEDING_THRESHOLD
    from forte_gym.prediction.track import ConstantVelocityTrackPredictor

    h = _receding_history(speed=0.6)

    def walker_row(probs):  # the mean row (x, 0.1 m each) of the walker's cells, wall left out
        rows, _ = np.nonzero(probs[:55] >= 0.5)
        return rows.mean()

    frozen = ConstantVelocityTrackPredictor().forecast(h).probs
    moving = ConstantVelocityTrackPredictor(static_threshold=RECEDING_THRESHOLD).forecast(h).probs
    assert walker_row(frozen[9]) == pytest.approx(walker_row(frozen[0]), abs=0.5)  # held where it is
    # 0.6 m/s for 9 more steps: 0.54 m, about 5 rows further
    assert walker_row(moving[9]) - walker_row(moving[0]) == pytest.approx(5.4, abs=1.5)
