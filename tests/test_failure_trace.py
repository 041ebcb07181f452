"""Failure tracing of FORTE episodes (forte_gym.metrics.failures) on known answers."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import forte_gym  # noqa: F401
from forte_gym.mapping.grid import DEFAULT_GRID
from forte_gym.metrics.failures import _footprint_max, classify_collision, trace_episode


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
    assert _footprint_max(prob, DEFAULT_GRID, np.array([2.15, 0.5]), 0.25) == pytest.approx(0.9)
    assert _footprint_max(prob, DEFAULT_GRID, np.array([3.0, 0.5]), 0.25) == 0.0
    assert _footprint_max(prob, DEFAULT_GRID, np.array([-1.0, 0.0]), 0.25) is None  # behind: off the forward grid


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

    def fake_trace(policy, env, seed, threshold=0.5):
        traced.append((env.spec.id, seed, env.unwrapped.config.crowd_model))
        raise StopIteration

    monkeypatch.setattr("forte_gym.metrics.failures.trace_episode", fake_trace)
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
    with pytest.raises(SystemExit, match="no episodes to trace"):
        tf.run(p.parse_args(["--only-failed", cv_ids, "--solved-in", ldm_ids]))
    with pytest.raises(SystemExit, match="needs --only-failed"):
        tf.run(p.parse_args(["--solved-in", cv_ids]))
