"""Failure tracing of FORTE episodes (forte_gym.metrics.failures, forte_gym.commands.trace) on known answers."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import forte_gym  # noqa: F401
from forte_gym.commands.trace.episode import trace_episode
from forte_gym.mapping.grid import DEFAULT_GRID
from forte_gym.metrics.failures import (
    classify_collision,
    conflicts_of_drive,
    coverage_summary,
    footprint_max,
)


def test_collision_classes_on_hand_made_coverage():
    # covered[L]: did the forecast made L steps before the collision show the walker there?
    assert classify_collision({1: True, 2: True, 3: True, 4: False}) == "seen"  # 0.3 s ahead is enough
    assert classify_collision({1: True, 2: True, 3: False, 4: False}) == "late"
    assert classify_collision({1: False, 2: False, 3: False}) == "missed"
    assert classify_collision({1: None, 2: None}) == "off-grid"
    # on the grid a second ahead, but beside / behind at the contact: not a forecast miss on the grid
    assert classify_collision({1: None, 2: None, 9: False, 10: False}) == "off-grid"
    assert classify_collision({1: None, 2: False, 5: None}) == "missed"  # on the grid at the contact, never shown
    assert classify_collision({}) == "off-grid"
    assert classify_collision({1: True, 2: True}, lead_min=2) == "seen"


def test_footprint_reads_the_cells_around_a_point_and_knows_the_grid_edge():
    prob = np.zeros((DEFAULT_GRID.size, DEFAULT_GRID.size), np.float32)
    i, j = DEFAULT_GRID.point_to_cell(np.array([[2.0, 0.5]]))[0]
    prob[i, j] = 0.9
    assert footprint_max(prob, DEFAULT_GRID, np.array([2.15, 0.5]), 0.25) == pytest.approx(0.9)
    assert footprint_max(prob, DEFAULT_GRID, np.array([3.0, 0.5]), 0.25) == 0.0
    assert footprint_max(prob, DEFAULT_GRID, np.array([-1.0, 0.0]), 0.25) is None  # behind: off the forward grid


def test_an_oracle_forecast_that_still_collides_is_seen_and_no_phantom_blocks_it():
    """With the true future as its forecast a FORTE (DWA) collision is never 'missed' or 'late'
    (the forecast showed the walker), and the oracle makes no phantoms."""
    from policies import make_policy

    env = gym.make("ForteScenario2-v0")
    tr = trace_episode(make_policy("forte-dwa", predictor="oracle"), env, seed=0)
    env.close()
    assert tr.phantom_blocked_s == 0.0
    assert tr.failure in (None, "seen", "off-grid")
    if tr.outcome == "collision_pedestrian":
        assert any(tr.covered.values())


def _head_on_drive():
    """The robot drives +x at 1 m/s (0.1 m per step) from the origin and a walker (r = 0.2 m)
    comes head-on from x = 3 m at 1 m/s, on a 15-step drive. Forecasts made at every step t:
    "truth" draws the walker where it is at t + k in layer k, "copy" where it is at t."""
    g, r, n = DEFAULT_GRID, 0.2, 14
    robot_xy = np.array([[0.1 * s, 0.0] for s in range(n + 1)])
    humans = [np.array([[3.0 - 0.1 * s, 0.0, -1.0, 0.0, r]]) for s in range(1, n + 1)]  # after step s
    c = g.cell_centers()

    def disc(x):
        return ((c[..., 0] - x) ** 2 + c[..., 1] ** 2 <= r ** 2).astype(np.float32)

    drive = []
    for t in range(n):
        pose = np.array([0.1 * t, 0.0, 0.0])
        truth = np.stack([disc(3.0 - 0.1 * (t + k) - 0.1 * t) for k in range(1, 11)])
        copy = np.stack([disc(3.0 - 0.2 * t)] * 10)
        drive.append((pose, {"truth": truth, "copy": copy}))
    return drive, robot_xy, humans, g


def test_conflict_coverage_of_a_head_on_walker():
    """Known answer: the footprints first come within 0.3 m at time 12 (gap 3.0 - 0.2 s - 0.4 <
    0.3 for s >= 12), so the close passes are the (t, k) with t + k in 12 .. 14, 10 each: 30.
    The true future covers all of them; the walker held where it was covers only the first
    layers (it is 0.1 k m off by layer k) and none at k >= 6; the per-cell max of the two covers
    all."""
    drive, robot_xy, humans, g = _head_on_drive()
    conflicts = conflicts_of_drive(drive, robot_xy, humans, robot_radius=0.2, grid=g, margin=0.3)
    assert len(conflicts) == 30 and {c.t + c.k for c in conflicts} == {12, 13, 14}
    s = coverage_summary(conflicts, 0.5, unions={"copy | truth": ("copy", "truth")})
    assert s["truth"]["all"] == 1.0 and s["copy | truth"]["all"] == 1.0
    assert s["copy"]["k>5"] == 0.0 and 0.0 < s["copy"]["k<=5"] < 1.0
    assert all(c.p["copy"] >= 0.5 for c in conflicts if c.k == 1)
    # a wider margin finds the walker earlier, a drive without forecasts at some steps skips them
    assert len(conflicts_of_drive(drive, robot_xy, humans, 0.2, g, margin=0.6)) > 30
    holes = [None if t % 2 else d for t, d in enumerate(drive)]
    assert {c.t % 2 for c in conflicts_of_drive(holes, robot_xy, humans, 0.2, g)} == {0}


def test_trace_measures_the_conflict_coverage_of_compared_forecasts():
    """On a real drive with the oracle as the planners' forecast, the oracle covers (almost)
    every close pass, and copy-last, compared on the same history, covers fewer of them."""
    from forte_gym.prediction.base import make_predictor
    from policies import make_policy

    env = gym.make("ForteScenario2-v0")
    tr = trace_episode(make_policy("forte-dwa", predictor="oracle"), env, seed=0,
                       compare={"copy-last": make_predictor("copy-last", tau=10, grid=DEFAULT_GRID)})
    env.close()
    assert tr.conflicts and set(tr.conflicts[0].p) == {"oracle", "copy-last"}
    s = coverage_summary(tr.conflicts)
    assert s["oracle"]["all"] >= 0.95 and s["copy-last"]["k>5"] < s["oracle"]["k>5"]


def _episodes_csv(path, rows):
    import csv

    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["method", "env", "seed", "success"])
        w.writeheader()
        for r in rows:
            w.writerow(dict(zip(["method", "env", "seed", "success"], r)))
    return str(path)


def test_only_failed_and_solved_in_pick_the_episodes_one_forecast_loses_and_the_other_wins(tmp_path, monkeypatch):
    import argparse

    from forte_gym.commands import trace_failures as tf

    ldm = _episodes_csv(tmp_path / "ldm.csv", [("forte-dwa", "S1", 0, 0), ("forte-dwa", "S1", 1, 0),
                                              ("forte-dwa", "S2", 0, 1), ("dwa-plain", "S1", 2, 0)])
    cv = _episodes_csv(tmp_path / "cv.csv", [("forte-dwa", "S1", 0, 1), ("forte-dwa", "S1", 1, 0),
                                            ("forte-dwa", "S2", 0, 1)])
    assert tf.episodes_with(ldm, "forte-dwa", success=False) == [("S1", 0), ("S1", 1)]
    assert tf.episodes_with(cv, "forte-dwa", success=True) == [("S1", 0), ("S2", 0)]
    with pytest.raises(SystemExit, match="no episodes of 'forte-teb'"):
        tf.episodes_with(ldm, "forte-teb", success=False)

    traced = []

    def fake_trace(policy, env, seed, threshold=0.5, **kw):
        traced.append((env.spec.id, seed, env.unwrapped.config.crowd_model))
        raise StopIteration

    monkeypatch.setattr("forte_gym.commands.trace.episode.trace_episode", fake_trace)
    monkeypatch.setattr("forte_gym.commands.nav.protocol.check_envs", lambda envs: None)
    p = argparse.ArgumentParser()
    tf.add_arguments(p)
    # S1 seed 0 only: failed in the LDM rows, solved in the cv-track rows; the env gets the kwargs
    rows = [("forte-dwa", "ForteScenario1-v0", 0, 0), ("forte-dwa", "ForteScenario1-v0", 1, 0)]
    ldm_ids = _episodes_csv(tmp_path / "ldm_ids.csv", rows)
    cv_ids = _episodes_csv(tmp_path / "cv_ids.csv", [("forte-dwa", "ForteScenario1-v0", 0, 1),
                                                    ("forte-dwa", "ForteScenario1-v0", 1, 0)])
    args = p.parse_args(["--only-failed", ldm_ids, "--solved-in", cv_ids, "--predictor", "cv-track",
                         "--env-kwargs", '{"crowd_model": "pedsim"}'])
    with pytest.raises(StopIteration):
        tf.run(args)
    assert traced == [("ForteScenario1-v0", 0, "pedsim")]
    # --envs narrows --only-failed's episodes (S2's failure is left out); without it, all are traced
    two = _episodes_csv(tmp_path / "two.csv", [("forte-dwa", "ForteScenario1-v0", 0, 0),
                                              ("forte-dwa", "ForteScenario2-v0", 3, 0)])
    traced.clear()
    with pytest.raises(StopIteration):
        tf.run(p.parse_args(["--only-failed", two, "--envs", "ForteScenario2-v0"]))
    assert traced == [("ForteScenario2-v0", 3, "social_force")]
    with pytest.raises(SystemExit, match="among ForteScenario3-v0"):
        tf.run(p.parse_args(["--only-failed", two, "--envs", "ForteScenario3-v0"]))
    with pytest.raises(SystemExit, match="no episodes to trace"):
        tf.run(p.parse_args(["--only-failed", cv_ids, "--solved-in", ldm_ids]))
    with pytest.raises(SystemExit, match="needs --only-failed"):
        tf.run(p.parse_args(["--solved-in", cv_ids]))
