"""The shipped LDM weights: present, loadable by default, and (slow) fast enough."""
from __future__ import annotations

import json
import time

import numpy as np
import pytest
import torch

from forte_gym.prediction.ldm import DEFAULT_WEIGHTS, LDMPredictor


def test_shipped_weights_exist_and_are_small():
    assert DEFAULT_WEIGHTS.is_file(), f"missing {DEFAULT_WEIGHTS}; train with `forte-gym train-ldm`"
    assert DEFAULT_WEIGHTS.with_suffix(".json").is_file()
    assert DEFAULT_WEIGHTS.stat().st_size < 8 * 2**20
    meta = json.loads(DEFAULT_WEIGHTS.with_suffix(".json").read_text())["meta"]
    assert meta["train_windows"] > 0 and "command" in meta


def test_shipped_weights_load_by_default_and_forecast():
    from forte_gym.prediction.base import make_predictor

    pred = make_predictor("ldm")
    assert pred.name == "ldm" and pred.weights == DEFAULT_WEIGHTS
    past = np.zeros((10, 64, 64), np.float32)
    past[:, 40, :] = 1.0  # a static wall across the grid
    static = np.zeros((64, 64), np.float32)
    static[40, :] = 0.95
    mean, samples = pred.forecast_from_inputs(past, static, 2, torch.Generator().manual_seed(0))
    assert mean.shape == (10, 64, 64) and samples.shape == (2, 10, 64, 64)
    # a trained model keeps a wall that the static map and every past frame agree on
    assert mean[:, 40, 8:56].mean() > 0.5 and mean[:, :30].mean() < 0.05


@pytest.mark.slow
def test_shipped_ldm_latency_budget():
    """N_s = 8 forecast from aligned inputs <= 80 ms median with 2 torch threads (2-core CPU)."""
    torch.set_num_threads(2)
    pred = LDMPredictor()
    rng = np.random.default_rng(0)
    past = (rng.random((10, 64, 64)) < 0.03).astype(np.float32)
    static = rng.random((64, 64)).astype(np.float32) * 0.2
    g = torch.Generator().manual_seed(0)
    for _ in range(3):
        pred.forecast_from_inputs(past, static, 8, g)
    ts = []
    for _ in range(30):
        t0 = time.perf_counter()
        pred.forecast_from_inputs(past, static, 8, g)
        ts.append(time.perf_counter() - t0)
    assert np.median(ts) <= 0.080, f"median {1000 * np.median(ts):.1f} ms"
