"""HorizonExtended: a fixed-horizon forecast continued by cv-track (horizon_extension="cv-track")."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from forte_gym.config import ConfigError
from forte_gym.data.synthetic import synthetic_episode
from forte_gym.mapping.grid import WIDE_GRID
from forte_gym.prediction.base import History, make_predictor
from forte_gym.prediction.extend import HorizonExtended
from policies import make_policy


def _history(n: int = 10) -> History:
    scans, poses, vels = synthetic_episode(np.random.default_rng(3), n_frames=n)
    return History(scans, poses, vels)


def test_layers_past_the_base_horizon_are_the_extensions():
    h = _history()
    base, track = make_predictor("copy-last", tau=10), make_predictor("cv-track", tau=20)
    fc = HorizonExtended(base, track, 20).forecast(h, n_samples=1)
    fb, ft = base.forecast(h, n_samples=1), track.forecast(h, n_samples=1)
    assert fc.probs.shape == (20, 64, 64) and fc.frames.shape == (20, 3)
    np.testing.assert_array_equal(fc.probs[:10], fb.probs)
    np.testing.assert_array_equal(fc.probs[10:], ft.probs[10:])
    np.testing.assert_array_equal(fc.frames[10:], ft.frames[10:])
    assert fc.info["extended_from"] == 10


def test_extension_must_reach_tau_and_base_must_be_shorter():
    with pytest.raises(ValueError, match="fewer than tau"):
        HorizonExtended(make_predictor("copy-last", tau=10), make_predictor("cv-track", tau=15), 20)
    with pytest.raises(ValueError, match="no extension needed"):
        HorizonExtended(make_predictor("copy-last", tau=20), make_predictor("cv-track", tau=20), 20)


def test_policy_continues_the_ldm_with_cv_track_on_its_grid():
    pol = make_policy("forte-dwa", predictor="ldm", tau=20, horizon_extension="cv-track", forecast_grid="wide",
                      n_samples=2)
    pred = pol._new_predictor()
    assert isinstance(pred, HorizonExtended) and pred.tau == 20 and pred.history_length == 10
    assert pred.base.grid == WIDE_GRID and pred.extension.grid == WIDE_GRID
    pred.base.keep_samples = True
    h = _history()
    fc = pred.forecast(h, n_samples=2, generator=torch.Generator().manual_seed(0))
    assert fc.probs.shape == (20, 96, 96) and fc.samples.shape == (2, 20, 96, 96)
    tail = make_predictor("cv-track", tau=20, grid=WIDE_GRID).forecast(h, n_samples=1).probs[10:]
    np.testing.assert_array_equal(fc.probs[10:], tail)
    np.testing.assert_array_equal(fc.samples[1, 10:], tail)
    # "none" still refuses a model shorter than tau, and names the new choice
    with pytest.raises(ConfigError, match="cv-track"):
        make_policy("forte-dwa", predictor="ldm", tau=20)._new_predictor()
