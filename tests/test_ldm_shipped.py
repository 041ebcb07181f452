"""The shipped LDM weights: present, loadable by default, and (slow) fast enough."""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from forte_gym.prediction.ldm import DEFAULT_WEIGHTS, LDMPredictor

REPO_ROOT = Path(__file__).resolve().parents[1]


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


def test_shipped_ldm_moves_a_walking_arc():
    """Known answer for the shipped weights: a 2 x 4 arc (a pedestrian as the LiDAR sees it)
    crossing 3 m ahead at one cell per step (1 m/s), in an empty scene. The mean forecast at
    k = 5 marks it about five cells on, and the cells it leaves behind fade."""
    from forte_gym.prediction.base import make_predictor

    pred = make_predictor("ldm")
    past = np.zeros((10, 64, 64), np.float32)
    for t in range(10):
        past[t, 30:32, 40 - t:44 - t] = 1.0  # columns 31-34 at t, one column less per step
    static = np.zeros((64, 64), np.float32)
    mean, _ = pred.forecast_from_inputs(past, static, 8, torch.Generator().manual_seed(0))
    ahead = mean[4, 29:33, 25:31].max()  # k = 5: columns 26-29 (a row and a column of slack)
    now = mean[4, 28:34, 31:36].max()  # where it is at t: left behind
    assert ahead > 0.5 and now < 0.05, (ahead, now)


def test_committed_training_state_matches_the_shipped_weights():
    """train-ldm --resume-from checkpoints/ldm_ogm continues the shipped model:
    the committed state's config is the shipped config (but for the DDIM steps, chosen after
    training) and its EMA is the shipped weights."""
    from safetensors import safe_open

    from forte_gym.prediction.ldm.checkpoint import read_config

    state_dir = REPO_ROOT / "checkpoints" / "ldm_ogm"  # outside the package: not in the wheel
    if not state_dir.is_dir():
        pytest.skip("the training state is in the repository, not in an installed package")
    state = json.loads((state_dir / "state.json").read_text())
    cfg, _ = read_config(DEFAULT_WEIGHTS)
    trained, shipped_cfg = state["model_config"], json.loads(json.dumps(cfg.to_dict()))
    for c in (trained, shipped_cfg):
        c["diffusion"].pop("sample_steps")
    assert trained == shipped_cfg and state["stage"] == "done"
    assert (state_dir / "prior.safetensors").is_file()  # the autoencoder the denoiser stage starts from
    with safe_open(str(state_dir / "ldm_train.safetensors"), "pt") as ckpt, \
            safe_open(str(DEFAULT_WEIGHTS), "pt") as shipped:
        ema = [k for k in ckpt.keys() if k.startswith("ema.")]
        assert len(ema) > 50
        for k in ema:
            assert torch.equal(ckpt.get_tensor(k), shipped.get_tensor(k[len("ema."):])), k
