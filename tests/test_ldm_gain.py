"""Per-step residual gains of the LDM (LDMPredictor(residual_gain=), forte_gym.prediction.ldm.gain)."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from test_ldm_residual import TINY, _with_residual

from forte_gym.prediction.ldm import LatentDiffusionOGM, LDMPredictor
from forte_gym.prediction.ldm.data import synthetic_windows
from forte_gym.prediction.ldm.gain import aggregate_samples, choose_gains, fit_residual_gain
from forte_gym.prediction.track import track_forecast


def _moving_blob() -> tuple[np.ndarray, np.ndarray]:
    past = np.zeros((10, 64, 64), np.float32)
    for k in range(10):
        past[k, 10 + k : 12 + k, 30:32] = 1.0
    return past, np.zeros((64, 64), np.float32)


def _model(residual: str = "cvtrack") -> LatentDiffusionOGM:
    torch.manual_seed(0)
    return LatentDiffusionOGM(_with_residual(TINY, residual)).eval()


def test_zero_gain_steps_are_the_base_forecast_and_unit_gain_is_the_model():
    """Known answer: g_k = 0 makes step k of every sample cv-track's forecast itself (a 2 x 2
    blob moving one row per step, at k = 1 rows 20-21), g_k = 1 leaves the trained model's
    sample unchanged (the same noise, bit for bit), and a gain of 0.5 lies between: its latents
    are the base's plus half the generated residual."""
    m = _model()
    past, static = _moving_blob()
    base = track_forecast(past, static > 0.5, 10)
    gains = [0.0, 0.0, 0.0] + [1.0] * 7
    _, plain = LDMPredictor(model=m, aggregate="max").forecast_from_inputs(past, static, 4, torch.Generator().manual_seed(1))
    _, shrunk = LDMPredictor(model=m, aggregate="max", residual_gain=gains).forecast_from_inputs(
        past, static, 4, torch.Generator().manual_seed(1))
    assert shrunk.shape == plain.shape == (4, 10, 64, 64)
    for s in range(4):
        assert np.array_equal(shrunk[s, :3], base[:3])
    assert np.array_equal(shrunk[:, 3:], plain[:, 3:])
    assert shrunk[0, 0, 20:22, 30:32].sum() == 4 and shrunk[0, 0].sum() == 4
    # linear in latent space: z(0.5) = (z(0) + z(1)) / 2, both taken from the same draw
    g = torch.Generator().manual_seed(3)
    p = torch.as_tensor(past)[None]
    st = torch.as_tensor(static)[None]
    run = m._sampling_run(p, st, 2, None, g, None)
    z1 = run.latents(run.x_T, None)
    run.gain = torch.full((10,), 0.5)
    zh = run.latents(run.x_T, None)
    run.gain = torch.zeros(10)
    z0 = run.latents(run.x_T, None)
    assert torch.allclose(zh, (z0 + z1) / 2, atol=1e-5)
    assert not torch.allclose(z0, z1, atol=1e-3)


def test_residual_gain_is_checked_and_read_from_a_fit_file(tmp_path):
    m = _model()
    with pytest.raises(ValueError, match="10 finite floats"):
        LDMPredictor(model=m, residual_gain=[1.0] * 9)
    with pytest.raises(ValueError, match="10 finite floats"):
        LDMPredictor(model=m, residual_gain=[float("nan")] * 10)
    with pytest.raises(ValueError, match="residual base"):
        LDMPredictor(model=_model("none"), residual_gain=[1.0] * 10)
    f = tmp_path / "gain.json"
    f.write_text(json.dumps({"residual_gain": [0.0, 0.5] + [1.0] * 8}))
    assert LDMPredictor(model=m, residual_gain=str(f)).residual_gain.tolist() == [0.0, 0.5] + [1.0] * 8


def test_choose_gains_takes_the_best_candidate_per_step_and_the_larger_on_a_tie():
    """Known answer on a hand-made score table: step 1 is best at g = 0, step 2 at 0.5, step 3
    ties between 0.5 and 1 (-> 1, the model's own), step 4 is best at 1."""
    iou = np.array([
        [0.70, 0.60, 0.40, 0.30],  # g = 0
        [0.65, 0.62, 0.45, 0.35],  # g = 0.5
        [0.60, 0.61, 0.45, 0.40],  # g = 1
    ])
    assert choose_gains(iou, (0.0, 0.5, 1.0)).tolist() == [0.0, 0.5, 1.0, 1.0]
    assert choose_gains(iou[::-1], (1.0, 0.5, 0.0)).tolist() == [0.0, 0.5, 1.0, 1.0]


def test_aggregate_samples_names():
    s = torch.tensor([[0.2, 0.9], [0.6, 0.1], [0.7, 0.8], [0.1, 0.4]])[None]  # (1, N_s = 4, 2 cells)
    assert torch.allclose(aggregate_samples(s, "fraction"), torch.tensor([[0.5, 0.5]]))
    assert torch.allclose(aggregate_samples(s, "max"), torch.tensor([[0.7, 0.9]]))
    assert torch.allclose(aggregate_samples(s, "mean"), torch.tensor([[0.4, 0.55]]))


def test_fit_recovers_the_gain_that_made_the_truth():
    """Known answer: the recorded futures are the model's own one-sample forecast at g = 0.5
    (the same noise the fit draws), so at every step g = 0.5 scores IoU 1 and the fit picks it
    wherever the other candidates score less; the scores are IoUs of shape (candidates, tau)."""
    from forte_gym.data.windows import TensorWindows

    m = _model()
    ds = synthetic_windows(4, seed=2, n_blobs=2)
    past, static = ds.past_ogm, ds.static_map
    run = m._sampling_run(past, static, 1, None, torch.Generator().manual_seed(5), None)
    run.gain = torch.full((10,), 0.5)
    truth = (m.decode_latents(run.latents(run.x_T, None)).reshape(4, 10, 64, 64) >= 0.5).float()
    fit = fit_residual_gain(m, TensorWindows(past, static, truth), np.arange(4), (0.0, 0.5, 1.0), n_samples=1,
                            seed=5, batch=4, aggregate="fraction")
    assert fit.iou.shape == (3, 10) and fit.brier.shape == (3, 10)
    assert np.allclose(fit.iou[1], 1.0) and np.allclose(fit.brier[1], 0.0)
    worse = (fit.iou[0] < 1) & (fit.iou[2] < 1)
    assert worse.sum() >= 5
    assert np.all(fit.gains[worse] == 0.5) and np.all(fit.gains[~worse] >= 0.5)
    js = fit.to_json()
    assert len(js["residual_gain"]) == 10 and len(js["iou"]) == 3 and js["windows"] == 4


def test_static_threshold_reaches_the_residual_base():
    """Known answer: with a static-map probability of 0.7 under a moving blob (one hit, as for a
    walker walking away from the sensor), the default threshold 0.5 masks it and the base holds
    it still; ``static_threshold=0.85`` leaves it to cv-track, which moves it one row per step.
    With zero gains every sample is that base exactly."""
    from forte_gym.mapping.static_map import RECEDING_THRESHOLD

    m = _model()
    past, _ = _moving_blob()
    static = np.where(past[-1] > 0, 0.7, 0.2).astype(np.float32)  # p_occ after one hit
    zero = [0.0] * 10
    g = torch.Generator
    _, held = LDMPredictor(model=m, residual_gain=zero).forecast_from_inputs(past, static, 2, g().manual_seed(1))
    _, moved = LDMPredictor(model=m, residual_gain=zero, static_threshold=RECEDING_THRESHOLD).forecast_from_inputs(
        past, static, 2, g().manual_seed(1))
    assert np.array_equal(held[0], track_forecast(past, static > 0.5, 10))
    assert np.array_equal(moved[0], track_forecast(past, static > RECEDING_THRESHOLD, 10))
    assert held[0, 9, 19:21, 30:32].sum() == 4  # the blob's last place (rows 19-20), kept
    assert moved[0, 9, 29:31, 30:32].sum() == 4  # ten rows on
