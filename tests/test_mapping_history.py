"""HistoryBuffer and the FORTE input pipeline."""
from __future__ import annotations

import numpy as np
import pytest

from forte_gym.data.synthetic import synthetic_episode
from forte_gym.mapping import (
    ForteInputs,
    HistoryBuffer,
    align_scans,
    bayesian_static_map,
    forte_prediction_frame,
    prepare_forte_inputs,
)
from forte_gym.prediction.base import History
from forte_gym.spec import SensorSpec


def test_history_buffer_pads_with_first_entry_and_rolls():
    buf = HistoryBuffer(tau=4, sensor=SensorSpec(n_beams=5))
    with pytest.raises(RuntimeError):
        buf.as_history()
    for k in range(2):
        buf.push(np.full(5, k), [k, 0, 0], [0.1 * k, 0])
    assert not buf.full and len(buf) == 2
    h = buf.as_history()
    assert isinstance(h, History) and h.tau == 4
    np.testing.assert_array_equal(h.poses[:, 0], [0, 0, 0, 1])
    np.testing.assert_array_equal(h.scans[:, 0], [0, 0, 0, 1])
    for k in range(2, 7):
        buf.push(np.full(5, k), [k, 0, 0], [0.1 * k, 0])
    assert buf.full
    np.testing.assert_array_equal(buf.as_history().poses[:, 0], [3, 4, 5, 6])
    buf.reset()
    assert len(buf) == 0 and buf.empty
    buf.push_obs({"scan": np.ones(5), "pose": np.array([1.0, 2.0, 0.5]), "velocity": np.array([0.2, 0.1])})
    np.testing.assert_array_equal(buf.as_history().poses, np.tile([1.0, 2.0, 0.5], (4, 1)))
    buf.reset()
    buf.push(np.zeros(5), [0, 0, 0], [0, 0])
    with pytest.raises(ValueError, match="6 beams, the sensor 5"):
        buf.push(np.zeros(6), [0, 0, 0], [0, 0])


def test_prepare_forte_inputs_matches_the_pieces():
    scans, poses, vels = synthetic_episode(np.random.default_rng(1), 10)
    h = History(scans, poses, vels)
    fi = prepare_forte_inputs(h)
    assert isinstance(fi, ForteInputs)
    assert fi.past_ogm.shape == (10, 64, 64) and fi.past_ogm.dtype == np.float32
    assert fi.static_prob.shape == (64, 64) and fi.static_binary.shape == (64, 64)
    frame = forte_prediction_frame(poses, vels)
    np.testing.assert_allclose(fi.frame, frame)
    np.testing.assert_array_equal(fi.past_ogm, align_scans(scans, poses, frame))
    p, b = bayesian_static_map(scans, poses, frame)
    np.testing.assert_allclose(fi.static_prob, p)
    np.testing.assert_array_equal(fi.static_binary, b)
