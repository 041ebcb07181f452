"""kf-track, the tracker that remembers: known answers on synthetic scans of disks seen from a
standing sensor (occlusion, crossing, a receding walker) and on the env's own walls."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import forte_gym  # noqa: F401  (registers the envs)
from forte_gym.geometry import constant_velocity_pose, inverse_transform_points
from forte_gym.mapping import HistoryBuffer
from forte_gym.mapping.grid import WIDE_GRID
from forte_gym.prediction.base import available_predictors, make_predictor
from forte_gym.prediction.kalman import (
    KalmanTrackParams,
    KalmanTrackPredictor,
    cast_disks,
    detect_people,
    draw_disks,
)
from forte_gym.spec import DEFAULT_SENSOR

ANGLES, MAX_RANGE = DEFAULT_SENSOR.angles, DEFAULT_SENSOR.max_range


def cast(disks: np.ndarray, pose=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(n_beams,) ranges from ``pose`` (x, y, heading) among disks (m, 3) x, y, radius."""
    d = np.stack([np.cos(ANGLES), np.sin(ANGLES)], axis=1)  # (n, 2)
    out = np.full(len(ANGLES), MAX_RANGE)
    disks = np.asarray(disks, dtype=np.float64).reshape(-1, 3)
    disks = np.concatenate([inverse_transform_points(np.asarray(pose, float), disks[:, :2]), disks[:, 2:]], axis=1)
    for x, y, r in disks:
        b = d @ np.array([x, y])  # distance along the beam to the closest approach
        disc = b * b - (x * x + y * y - r * r)
        hit = (disc >= 0) & (b > 0)
        t = np.where(hit, b - np.sqrt(np.maximum(disc, 0)), MAX_RANGE)
        out = np.minimum(out, t)
    return out.astype(np.float32)


def occupied_near(layer: np.ndarray, xy, radius: float = 0.35) -> bool:
    """Whether an occupied cell of a WIDE_GRID layer lies within ``radius`` of ``xy`` (m)."""
    d = np.hypot(*np.moveaxis(WIDE_GRID.cell_centers() - np.asarray(xy[:2]), -1, 0))
    return bool(layer[d <= radius].any())


def run_scene(disks_at, steps: int, predictor: KalmanTrackPredictor, every: int = 1):
    """Feed the standing sensor's scans of ``disks_at(t) -> (m, 3)`` for ``steps`` steps; the
    forecasts (one per ``every`` steps) and the tracker's (ids, x) after each step."""
    buf = HistoryBuffer(10)
    fcs, states = [], []
    for k in range(steps):
        buf.push(cast(disks_at(0.1 * k)), np.zeros(3), np.zeros(2))
        if k % every == every - 1:
            fcs.append(predictor.forecast(buf.as_history()))
        tr = predictor.tracker
        states.append((tr.ids[tr.confirmed].copy(), tr.x[tr.confirmed].copy()))
    return fcs, states


def test_registered_sensor_only_with_the_scan_grid_settings():
    entry = available_predictors()["kf-track"]
    assert not entry.privileged and entry.consumes == ("tau", "grid")
    with pytest.raises(ValueError, match="footprint"):
        KalmanTrackParams(footprint="ring")
    with pytest.raises(ValueError, match="memory_s"):
        KalmanTrackParams(memory_s=-1.0)


def test_a_disk_is_detected_at_its_centre_with_its_radius():
    """A 0.25 m disk 3 m ahead: the circle behind the nearest point, on the silhouette's bisector."""
    det = detect_people(cast([[3.0, 0.5, 0.25]]), np.array([1.0, 2.0, 0.0]), ANGLES, MAX_RANGE, KalmanTrackParams())
    assert len(det.centers) == 1
    np.testing.assert_allclose(det.centers[0], [4.0, 2.5], atol=0.02)
    assert det.radii[0] == pytest.approx(0.25, abs=0.02)


def test_a_walker_behind_a_pillar_for_1_5_s_reappears_where_the_track_predicted():
    """A 0.5 m pillar at (2.5, 0); a walker at 1 m/s along x = 5 from y = -2.5 is hidden from
    the sensor for about 1.5 s. Its track coasts (same identity, in the forecast while hidden)
    and meets it on the far side within 0.15 m."""
    pillar = [2.5, 0.0, 0.5]
    walker = lambda t: [5.0, -2.5 + 1.0 * t, 0.25]  # noqa: E731
    p = KalmanTrackPredictor(tau=10, grid=WIDE_GRID, growth_sigma=0.0)
    fcs, states = run_scene(lambda t: np.array([pillar, walker(t)]), 50, p)
    alone = cast([pillar])
    scan_sees = [bool((cast([pillar, walker(0.1 * k)]) < alone - 0.01).any()) for k in range(50)]
    gap = [k for k in range(50) if not scan_sees[k]]
    assert 13 <= len(gap) <= 17, gap  # hidden about 1.5 s
    ids_before, ids_after = states[gap[0] - 1][0], states[gap[-1] + 3][0]
    assert len(ids_before) == 1 and list(ids_after) == list(ids_before)
    for k in gap:  # coasting, and in the forecast where it walks
        (ids, x) = states[k]
        assert list(ids) == list(ids_before)
        np.testing.assert_allclose(x[0, :2], walker(0.1 * k)[:2], atol=0.15)
        assert occupied_near(fcs[k].probs[0], walker(0.1 * k + 0.1))
    np.testing.assert_allclose(states[gap[-1] + 3][1][0, :2], walker(0.1 * (gap[-1] + 3))[:2], atol=0.1)


def test_two_walkers_crossing_keep_their_identities():
    """Two walkers cross side by side 0.6 m apart (their segments merge for a few scans): each
    identity stays with its walker."""
    a = lambda t: [3.0 + 0.6 * t, -2.0 + 1.0 * t, 0.25]  # noqa: E731
    b = lambda t: [5.4 - 0.6 * t, -1.4 + 1.0 * t, 0.25]  # noqa: E731
    p = KalmanTrackPredictor(tau=10, grid=WIDE_GRID)
    _, states = run_scene(lambda t: np.array([a(t), b(t)]), 40, p)
    ids0, x0 = states[12]
    assert len(ids0) == 2
    id_a = ids0[np.argmin(np.hypot(*(x0[:, :2] - a(1.2)[:2]).T))]
    id_b = ids0[np.argmin(np.hypot(*(x0[:, :2] - b(1.2)[:2]).T))]
    ids1, x1 = states[39]
    assert set(ids1) == {id_a, id_b}
    np.testing.assert_allclose(x1[list(ids1).index(id_a), :2], a(3.9)[:2], atol=0.15)
    np.testing.assert_allclose(x1[list(ids1).index(id_b), :2], b(3.9)[:2], atol=0.15)


def test_a_receding_walker_is_moved_not_frozen():
    """A walker walking straight away from the sensor at 0.6 m/s: its own shadow makes the
    static map take its cells in (cv-track at the 0.5 threshold froze it); kf-track's layers
    move it on, so the last layer is clear where it stands now and holds it 1 s on."""
    w = lambda t: [1.5 + 0.6 * t, 0.3, 0.25]  # noqa: E731
    p = KalmanTrackPredictor(tau=10, grid=WIDE_GRID, growth_sigma=0.0)
    fcs, states = run_scene(lambda t: np.array([w(t)]), 30, p)
    assert len(states[-1][0]) == 1
    now, later = np.array(w(2.9)[:2]), np.array(w(3.9)[:2])
    last = fcs[-1].probs[-1]
    assert not occupied_near(last, now, 0.3) and occupied_near(last, later)


@pytest.mark.parametrize("seed,turn,tau", [(0, 0.0, 20), (1, 0.2, 10)])
def test_walls_and_pillars_never_become_tracks(seed, turn, tau):
    """Scenario 3 without pedestrians, driving at 0.3-0.4 m/s for 8 s (straight, or turning at
    0.2 rad/s after 4 s, where a wall's arc cut by the field of view's end once slid into a
    track): no confirmed track ever, so every layer is the current OGM (copy-last's forecast)."""
    env = gym.make("ForteScenario3-v0", n_pedestrians=0)
    obs, _ = env.reset(seed=seed)
    buf = HistoryBuffer(tau)
    kf = make_predictor("kf-track", tau=tau, grid=WIDE_GRID)
    copy = make_predictor("copy-last", tau=tau, grid=WIDE_GRID)
    for k in range(80):
        buf.push(obs["scan"], obs["pose"], obs["velocity"])
        fc = kf.forecast(buf.as_history())
        assert fc.info["tracks"] == 0, k
        action = [0.3, 0.0] if turn == 0.0 else [0.4, turn if k > 40 else 0.0]
        obs, *_ = env.step(np.array(action, np.float32))
    np.testing.assert_array_equal(fc.probs, copy.forecast(buf.as_history()).probs)


def test_every_new_scan_is_processed_when_the_forecast_runs_every_third_cycle():
    """Called every third cycle, the tracker still reads every scan: the same track, the same
    number of hits, nearly the same state as when called every cycle; reset() forgets it."""
    w = lambda t: [4.0, -2.0 + 1.0 * t, 0.25]  # noqa: E731
    p1, p3 = KalmanTrackPredictor(grid=WIDE_GRID), KalmanTrackPredictor(grid=WIDE_GRID)
    run_scene(lambda t: np.array([w(t)]), 30, p1)
    run_scene(lambda t: np.array([w(t)]), 30, p3, every=3)
    assert p1.tracker.hits.tolist() == p3.tracker.hits.tolist() and p1.tracker.hits[0] >= 27
    np.testing.assert_allclose(p1.tracker.x, p3.tracker.x, atol=1e-9)
    p3.reset()
    assert len(p3.tracker.x) == 0


def test_a_track_the_scan_sees_through_is_dropped():
    """A walker crossing open ground vanishes at 2 s (the beams now pass where it would be): its
    track dies after ``free_misses`` scans (a hidden one coasts: the pillar test above)."""
    w = lambda t: [4.0, -2.0 + 1.0 * t, 0.25]  # noqa: E731
    p = KalmanTrackPredictor(grid=WIDE_GRID)
    _, states = run_scene(lambda t: np.array([w(t)] if t < 2.0 else np.zeros((0, 3))), 24, p)
    assert len(states[19][0]) == 1  # confirmed before it vanished
    free = p.params.free_misses
    assert len(states[19 + free - 1][0]) == 1 and len(states[19 + free][0]) == 0


def test_the_footprint_widens_with_the_predicted_uncertainty():
    """Drawn whole, a track's disk holds more cells at 1 s than at 0.1 s ahead when its
    uncertainty widens it, and the same number without the widening."""
    w = lambda t: [4.0, -2.0 + 1.0 * t, 0.25]  # noqa: E731
    sizes = {}
    for g in (0.0, 1.0):
        p = KalmanTrackPredictor(tau=10, grid=WIDE_GRID, growth_sigma=g, footprint="disk")
        fcs, _ = run_scene(lambda t: np.array([w(t)]), 25, p)
        sizes[g] = fcs[-1].probs.sum(axis=(1, 2))
    assert sizes[0.0][0] == pytest.approx(sizes[0.0][-1], abs=3)
    assert sizes[1.0][-1] > sizes[1.0][0] + 10


def test_a_walker_seen_from_a_driving_turning_robot():
    """The robot drives at 0.4 m/s turning at 0.3 rad/s from (1, 2, 0.5); a walker crosses at
    1 m/s. The track is the walker's world state, and the forecast's first layer, in F^_{t+1},
    holds the walker where it will be 0.1 s on."""
    w = lambda t: np.array([4.5, 0.5 + 1.0 * t, 0.25])  # noqa: E731
    p = KalmanTrackPredictor(tau=10, grid=WIDE_GRID)
    buf, pose = HistoryBuffer(10), np.array([1.0, 2.0, 0.5])
    for k in range(25):
        buf.push(cast([w(0.1 * k)], pose), pose, np.array([0.4, 0.3]))
        fc = p.forecast(buf.as_history())
        pose = constant_velocity_pose(pose, 0.4, 0.3, 0.1)
    tr = p.tracker
    assert tr.confirmed.sum() == 1
    np.testing.assert_allclose(tr.x[0, :2], w(2.4)[:2], atol=0.05)
    np.testing.assert_allclose(tr.x[0, 2:], [0.0, 1.0], atol=0.15)
    in_frame = inverse_transform_points(fc.frames[0], w(2.5)[None, :2])[0]
    assert occupied_near(fc.probs[0], in_frame, 0.3)
    assert not occupied_near(fc.probs[0], inverse_transform_points(fc.frames[0], w(1.9)[None, :2])[0], 0.2)


def test_histories_without_steps_read_the_same_scans():
    """Without ``History.steps`` the tracker finds the last scan it read: the same tracks."""
    import dataclasses

    w = lambda t: [4.0, -2.0 + 1.0 * t, 0.25]  # noqa: E731
    a, b = KalmanTrackPredictor(grid=WIDE_GRID), KalmanTrackPredictor(grid=WIDE_GRID)
    buf = HistoryBuffer(10)
    for k in range(30):
        buf.push(cast([w(0.1 * k)]), np.zeros(3), np.zeros(2))
        h = buf.as_history()
        fa, fb = a.forecast(h), b.forecast(dataclasses.replace(h, steps=None))
    np.testing.assert_array_equal(a.tracker.x, b.tracker.x)
    np.testing.assert_array_equal(fa.probs, fb.probs)


def test_a_new_episode_resets_and_a_repeated_call_changes_nothing():
    """A history whose steps start again is a new episode (the old tracks go); a second call on
    the same history gives the same forecast and reads nothing twice."""
    w = lambda t: [4.0, -2.0 + 1.0 * t, 0.25]  # noqa: E731
    p = KalmanTrackPredictor(grid=WIDE_GRID)
    fcs, _ = run_scene(lambda t: np.array([w(t)]), 30, p)
    hits = p.tracker.hits.copy()
    buf = HistoryBuffer(10)
    for k in range(30):
        buf.push(cast([w(0.1 * k)]), np.zeros(3), np.zeros(2))
    again = p.forecast(buf.as_history())  # the same scans: steps 0..29 again, last step read
    np.testing.assert_array_equal(again.probs, fcs[-1].probs)
    assert p.tracker.hits.tolist() == hits.tolist()
    buf = HistoryBuffer(10)
    buf.push(cast([[3.0, 1.0, 0.25]]), np.zeros(3), np.zeros(2))
    p.forecast(buf.as_history())
    assert len(p.tracker.x) == 0  # without the reset the old track would coast here (3 s of memory)


def test_a_gap_longer_than_the_history_is_predicted_across():
    """Called every 15 cycles with a 10-scan history, the walker keeps one track: the 5 unread
    scans' time is predicted across."""
    w = lambda t: [4.0, -3.0 + 0.8 * t, 0.25]  # noqa: E731
    p = KalmanTrackPredictor(grid=WIDE_GRID)
    _, states = run_scene(lambda t: np.array([w(t)]), 75, p, every=15)
    assert p.tracker.ids.tolist() == [0]
    np.testing.assert_allclose(p.tracker.x[0, :2], w(7.4)[:2], atol=0.1)


def test_no_track_starts_from_an_arc_cut_by_the_field_of_view():
    """A disk at the end of the field of view (-135 deg) is a candidate that may update a track
    but not start one; the same disk in full view may."""
    params = KalmanTrackParams()
    edge = 3.0 * np.array([np.cos(ANGLES[0]), np.sin(ANGLES[0])])
    det = detect_people(cast([[*edge, 0.25]]), np.zeros(3), ANGLES, MAX_RANGE, params)
    assert len(det.centers) == 1 and det.occluded[0] and not det.spawn[0]
    det = detect_people(cast([[3.0, 0.0, 0.25]]), np.zeros(3), ANGLES, MAX_RANGE, params)
    assert det.spawn.tolist() == [True] and not det.occluded[0]


def test_cast_and_drawn_disks_known_answers():
    """A 0.5 m disk 3 m ahead: the beam straight ahead returns 2.5 m, the one at 90 deg nothing;
    drawn whole it covers about pi r^2 of 0.1 m cells."""
    centers, radii = np.array([[[3.0, 0.0]]]), np.array([[0.5]])
    scan = cast_disks(centers, radii, ANGLES, MAX_RANGE)[0]
    assert scan[np.argmin(np.abs(ANGLES))] == pytest.approx(2.5, abs=1e-3)
    assert scan[np.argmin(np.abs(ANGLES - np.pi / 2))] == MAX_RANGE
    np.testing.assert_allclose(scan, cast([[3.0, 0.0, 0.5]]), atol=1e-5)
    cells = draw_disks(centers, radii, WIDE_GRID)[0]
    assert abs(int(cells.sum()) - np.pi * 25) <= 6
