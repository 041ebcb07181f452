"""The privileged constant-velocity diagnostics (cv-true, cv-true-memory, cv-true-scan): known
answers against the oracle and against what the sensor saw."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import forte_gym  # noqa: F401  (registers the envs)
from forte_gym.geometry import inverse_transform_points
from forte_gym.mapping import HistoryBuffer
from forte_gym.prediction.base import available_predictors, make_predictor

DIAGNOSTICS = ("cv-true", "cv-true-memory", "cv-true-scan")


def _drive(env_id: str, steps: int, v: float, seed: int = 0, **env_kwargs):
    """The env after ``steps`` steps at (v, 0) and the history of the last 11 observations."""
    env = gym.make(env_id, **env_kwargs)
    obs, _ = env.reset(seed=seed)
    buf = HistoryBuffer()
    for _ in range(steps):
        buf.push(obs["scan"], obs["pose"], obs["velocity"])
        obs, *_ = env.step(np.array([v, 0.0], np.float32))
    buf.push(obs["scan"], obs["pose"], obs["velocity"])
    return env, buf.as_history()


def _forecast(name: str, env, history, **kw):
    p = make_predictor(name, tau=10, **kw)
    p.attach_env(env)
    return p, p.forecast(history)


def test_registered_as_privileged_with_the_scan_grid_settings():
    reg = available_predictors()
    for name in DIAGNOSTICS:
        assert reg[name].privileged and reg[name].consumes == ("tau", "grid"), name
    with pytest.raises(ValueError, match="selection"):
        from forte_gym.prediction.diagnostics import TrueConstantVelocityPredictor

        TrueConstantVelocityPredictor(selection="some")


def test_without_pedestrians_every_diagnostic_is_the_oracle():
    """Walls and pillars only: nothing moves, so each layer is the oracle's, cell for cell."""
    env, h = _drive("ForteScenario3-v0", 15, 0.3, n_pedestrians=0)
    _, oracle = _forecast("oracle", env, h)
    assert oracle.probs.sum() > 0
    for name in DIAGNOSTICS:
        _, fc = _forecast(name, env, h)
        np.testing.assert_array_equal(fc.probs, oracle.probs, err_msg=name)
        np.testing.assert_array_equal(fc.frames, oracle.frames)


def test_a_walker_at_constant_velocity_gives_the_oracles_layers():
    """The corridor's head-on walker alone, at its preferred speed (-1.144 m/s) on a straight
    line 7-8 s in: the true future is constant velocity, so cv-true is the oracle exactly, and
    the walker moves across the layers."""
    env, h = _drive("ForteCorridor-v0", 80, 0.0, n_pedestrians=1)
    vx = env.unwrapped.crowd.states()[0, 2]
    assert vx == pytest.approx(-1.144, abs=2e-3)
    _, oracle = _forecast("oracle", env, h)
    _, fc = _forecast("cv-true", env, h)
    np.testing.assert_array_equal(fc.probs, oracle.probs)
    assert not np.array_equal(fc.probs[0], fc.probs[-1])  # the walker is in the grid and moves


def test_a_walker_behind_a_pillar_is_in_the_memory_row_not_the_scan_row():
    """Scenario 3, seed 1, 29 steps at 0.25 m/s: walker 0 was last hit 0.9 s ago and the line of
    sight to it crosses a pillar. cv-true-memory forecasts it where it walks; cv-true-scan does not."""
    env, h = _drive("ForteScenario3-v0", 29, 0.25, seed=1)
    u = env.unwrapped
    states, now = u.privileged_seen_humans()
    _, mem = u.privileged_seen_humans(3.0)
    assert mem[0] and not now[0] and 0.0 < u.sim_time - u._last_hit_time[0] <= 1.0
    r, p = u.robot.pose[:2], states[0, :2]
    pillar = [np.linalg.norm(r + np.clip((c[:2] - r) @ (p - r) / ((p - r) @ (p - r)), 0, 1) * (p - r) - c[:2]) < c[2]
              for c in u.world.circles]
    assert any(pillar)
    pm, memory = _forecast("cv-true-memory", env, h)
    ps, scan = _forecast("cv-true-scan", env, h)
    assert len(pm.selected_humans()) == len(ps.selected_humans()) + int(np.sum(mem & ~now))
    _, world_frame = pm.prediction_frames(h)
    ahead = states[0, :2] + 0.5 * states[0, 2:4]  # layer 5: 0.5 s ahead
    cell = pm.grid.point_to_cell(inverse_transform_points(world_frame, ahead[None]))[0]
    rows, cols = slice(cell[0] - 2, cell[0] + 3), slice(cell[1] - 2, cell[1] + 3)
    assert (memory.probs[4, rows, cols] >= 0.5).any() and not (scan.probs[4, rows, cols] >= 0.5).any()


def test_in_a_reacting_crowd_they_use_the_current_states_without_a_rollout(monkeypatch):
    """The paper's setting: the crowd reacts to the robot, so its future needs a rollout (the
    oracle's); the diagnostics read the current states only and never roll the crowd."""
    env, h = _drive("ForteScenario2-v0", 30, 0.3, crowd_model="pedsim", robot_interaction="visible")
    u = env.unwrapped

    def no_rollout(*_a, **_k):
        raise AssertionError("the diagnostics must not roll the crowd forward")

    monkeypatch.setattr(type(u), "_future_crowd", no_rollout)
    before = u.crowd.states().copy()
    p, fc = _forecast("cv-true", env, h)
    np.testing.assert_array_equal(u.crowd.states(), before)
    assert fc.info["pedestrians"] == len(before) and fc.probs.shape == (10, 64, 64)
    # layer k is the walls and the walkers' disks at their current position + k dt v
    _, world_frame = p.prediction_frames(h)
    k = 7
    disks = np.concatenate([before[:, :2] + k * u.dt * before[:, 2:4], before[:, 4:5]], axis=1)
    from forte_gym.mapping.ogm import scans_to_ogm

    scan = u.privileged_scans_of(world_frame[None], disks[None])
    expected = scans_to_ogm(scan, p.grid, h.sensor.angles, h.sensor.max_range)[0]
    np.testing.assert_array_equal(fc.probs[k - 1], expected)


def test_any_grid_and_horizon():
    from forte_gym.mapping.grid import WIDE_GRID

    env, h = _drive("ForteScenario2-v0", 12, 0.3)
    p = make_predictor("cv-true-memory", tau=20, grid=WIDE_GRID, memory_s=1.5)
    p.attach_env(env)
    fc = p.forecast(h)
    assert fc.probs.shape == (20, WIDE_GRID.size, WIDE_GRID.size) and p.memory_s == 1.5
