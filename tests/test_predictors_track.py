"""cv-track: constant-velocity object tracks on aligned OGMs (forte_gym.prediction.track)."""
import numpy as np
import pytest

from forte_gym.prediction.track import TrackParams, blob_velocity, dynamic_blobs, track_forecast

T, H = 10, 64


def _arc_scene(step_rows: float = 1.0, step_cols: float = 0.0):
    """A 2 x 3 arc moving (step_rows, step_cols) cells per step and a static wall at column 50."""
    past = np.zeros((T, H, H), np.float32)
    static = np.zeros((H, H), bool)
    static[:, 50] = True
    for t in range(T):
        r, c = int(round(10 + step_rows * t)), int(round(20 + step_cols * t))
        past[t, r:r + 2, c:c + 3] = 1
        past[t, :, 50] = 1
    return past, static


def test_blobs_group_an_arc_with_gaps_and_skip_static_cells():
    o = np.zeros((H, H), bool)
    o[5, [10, 12, 14]] = True  # one arc with one-cell gaps (a LiDAR's beam spacing)
    o[40, 40] = True  # a second object far away
    o[:, 50] = True  # a wall
    static = np.zeros((H, H), bool)
    static[:, 50] = True
    blobs = sorted(dynamic_blobs(o, static), key=len)
    assert [len(b) for b in blobs] == [1, 3]
    assert blobs[1][:, 0].tolist() == [5, 5, 5]


def test_an_arc_walking_one_row_per_step_keeps_walking():
    """Known answer: layer k holds the arc k rows beyond its last position; the wall stays."""
    past, static = _arc_scene(1.0)
    fc = track_forecast(past, static, tau=5)
    assert fc.shape == (5, H, H) and fc.dtype == np.float32
    for k in range(1, 6):
        rows = np.flatnonzero(fc[k - 1][:, 19:24].any(axis=1))
        assert rows.tolist() == [19 + k, 20 + k]
        assert fc[k - 1][:, 50].all()
        assert fc[k - 1].sum() == 6 + H  # the arc moved, nothing left behind


def test_velocity_is_the_least_squares_slope_of_the_centroids():
    past, static = _arc_scene(0.5, -1.0)  # rounded positions: the fit reads the mean slope
    cents = [np.array([b.mean(0) for b in dynamic_blobs(p >= 0.5, static)]) for p in past]
    v = blob_velocity(cents, cents[-1][0], TrackParams())
    assert v == pytest.approx([0.5, -1.0], abs=0.1)


def test_a_blob_without_a_track_stays_and_speed_is_capped():
    past, static = _arc_scene(1.0)
    past[:-1, :, :] = 0  # seen only at t: no track
    past[:, :, 50] = 1
    fc = track_forecast(past, static, tau=3)
    assert np.array_equal(fc[2], past[-1])
    fast, static = _arc_scene(1.5)
    v = blob_velocity([np.array([b.mean(0) for b in dynamic_blobs(p >= 0.5, static)]) for p in fast],
                      np.array([b.mean(0) for b in dynamic_blobs(fast[-1] >= 0.5, static)])[0],
                      TrackParams(max_speed_cells=1.0))
    assert np.hypot(*v) == pytest.approx(1.0)


def test_params_are_validated():
    with pytest.raises(ValueError):
        TrackParams(gate_cells=0)
    with pytest.raises(ValueError):
        TrackParams(min_track=1)
