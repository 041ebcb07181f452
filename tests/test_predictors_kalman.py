"""kf-track, the tracker that remembers: known answers on synthetic scans of disks seen from a
standing sensor (occlusion, crossing, a receding walker) and on the env's own walls."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import forte_gym  # noqa: F401  (registers the envs)
from forte_gym.mapping import HistoryBuffer
from forte_gym.mapping.grid import WIDE_GRID
from forte_gym.prediction.base import available_predictors, make_predictor
from forte_gym.prediction.kalman import KalmanTrackParams, KalmanTrackPredictor, detect_people
from forte_gym.spec import DEFAULT_SENSOR

ANGLES, MAX_RANGE = DEFAULT_SENSOR.angles, DEFAULT_SENSOR.max_range


def cast(disks: np.ndarray) -> np.ndarray:
    """(n_beams,) ranges from the origin (heading +x) among disks (m, 3) x, y, radius."""
    d = np.stack([np.cos(ANGLES), np.sin(ANGLES)], axis=1)  # (n, 2)
    out = np.full(len(ANGLES), MAX_RANGE)
    for x, y, r in np.asarray(disks, dtype=np.float64).reshape(-1, 3):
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


def test_walls_and_pillars_never_become_tracks():
    """Scenario 3 without pedestrians, driving at 0.3 m/s for 8 s: no confirmed track ever, so
    every layer is the current OGM (copy-last's forecast)."""
    env = gym.make("ForteScenario3-v0", n_pedestrians=0)
    obs, _ = env.reset(seed=0)
    buf = HistoryBuffer(20)
    kf = make_predictor("kf-track", tau=20, grid=WIDE_GRID)
    copy = make_predictor("copy-last", tau=20, grid=WIDE_GRID)
    for _ in range(80):
        buf.push(obs["scan"], obs["pose"], obs["velocity"])
        fc = kf.forecast(buf.as_history())
        assert fc.info["tracks"] == 0
        obs, *_ = env.step(np.array([0.3, 0.0], np.float32))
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
