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
