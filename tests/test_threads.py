"""Library thread use: the grid transform and the LDM choose their torch threads deliberately."""
from __future__ import annotations

import numpy as np
import pytest
import torch

import forte_gym.threads as threads
from forte_gym.mapping.transform import transform_grids
from forte_gym.threads import predictor_threads, set_torch_threads, torch_threads


@pytest.fixture
def restore_threads(monkeypatch):
    n = torch.get_num_threads()
    monkeypatch.setattr(threads, "_chosen", None)
    yield
    torch.set_num_threads(n)


def test_torch_threads_sets_and_restores(restore_threads):
    torch.set_num_threads(2)
    with torch_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == 2
    with torch_threads(None):
        assert torch.get_num_threads() == 2
    with pytest.raises(ValueError, match="n >= 1"):
        with torch_threads(0):
            pass


def test_set_torch_threads_is_the_predictor_knob(restore_threads):
    assert predictor_threads() == threads.PREDICTOR_THREADS == 1
    set_torch_threads(2)
    assert torch.get_num_threads() == 2 and predictor_threads() == 2
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="positive int"):
            set_torch_threads(bad)


def test_transform_runs_on_one_thread_and_leaves_the_global_count(restore_threads, monkeypatch):
    import torch.nn.functional as F

    seen = []
    real = F.grid_sample
    monkeypatch.setattr(F, "grid_sample", lambda *a, **k: seen.append(torch.get_num_threads()) or real(*a, **k))
    torch.set_num_threads(2)
    p = (np.random.default_rng(0).random((3, 64, 64)) > 0.8).astype(np.float32)
    out = transform_grids(p, np.zeros(3), np.array([0.2, 0.0, 0.1]))
    assert seen == [threads.TRANSFORM_THREADS] and torch.get_num_threads() == 2
    with torch_threads(2):
        np.testing.assert_array_equal(out, transform_grids(p, np.zeros(3), np.array([0.2, 0.0, 0.1])))


def test_ldm_predictor_thread_choice(restore_threads, tmp_path):
    from forte_gym.prediction.ldm import LatentDiffusionOGM, LDMPredictor, save_model
    from forte_gym.prediction.ldm.config import (
        AutoencoderConfig,
        ConditionConfig,
        LDMConfig,
        UNetConfig,
    )

    tiny = LDMConfig(autoencoder=AutoencoderConfig(enc_channels=8, enc_blocks=1, dec_channels=8, dec_blocks=1),
                     condition=ConditionConfig(stem_channels=8, hidden_channels=8, static_channels=8),
                     unet=UNetConfig(channels=(8, 16), emb_dim=16))
    path = save_model(LatentDiffusionOGM(tiny).eval(), tmp_path / "w.safetensors")
    torch.set_num_threads(2)
    for kw, want in (({}, 1), ({"threads": 2}, 2)):
        pred = LDMPredictor(weights=path, **kw)
        seen = []
        real = pred.model.sample
        pred.model.sample = lambda *a, seen=seen, real=real, **k: seen.append(torch.get_num_threads()) or real(*a, **k)
        pred.forecast_from_inputs(np.zeros((10, 64, 64)), np.zeros((64, 64)), 1)
        assert seen == [want] and torch.get_num_threads() == 2
    set_torch_threads(2)
    assert LDMPredictor(weights=path).threads is None and predictor_threads() == 2
    with pytest.raises(ValueError, match="threads"):
        LDMPredictor(weights=path, threads=0)


def test_measure_step_reports_every_stage():
    from forte_gym.commands.bench.step import measure_step

    t = measure_step(predictor="copy-last", steps=3, warmup=1)
    assert set(t) >= {"prediction", "transform", "guidance", "local_planner", "total"}
    assert all(np.isfinite(v[k]) and v[k] > 0 for v in t.values() for k in ("median", "p95"))
    assert all(v["p95"] >= v["median"] for v in t.values())


def test_bench_step_prints_median_and_p95_per_stage_with_the_machine(capsys):
    from forte_gym.cli import main

    assert main(["bench", "step", "--predictor", "copy-last", "--steps", "3", "--warmup", "1"]) == 0
    out = capsys.readouterr().out
    assert "machine:" in out and "thread(s)" in out and "| stage | median ms | p95 ms |" in out
    assert all(f"| {s} |" in out for s in ("prediction", "transform", "guidance", "local_planner", "total"))


def test_bf16_on_a_cpu_that_emulates_it_warns(monkeypatch):
    import warnings

    import forte_gym.threads as threads

    monkeypatch.setattr(threads, "cpu_bf16_supported", lambda: False)
    with pytest.warns(UserWarning, match="emulates"):
        threads.warn_if_bf16_emulated("x")
    monkeypatch.setattr(threads, "cpu_bf16_supported", lambda: True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        threads.warn_if_bf16_emulated("x")
