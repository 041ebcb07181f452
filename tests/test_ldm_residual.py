"""Residual parameterization of the LDM (DiffusionConfig.residual), the motion prior, the
motion metrics and bit-for-bit resumption of training from a saved state."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from forte_gym.metrics.prediction import motion_counts, motion_scores
from forte_gym.prediction.ldm import LatentDiffusionOGM, load_model, save_model
from forte_gym.prediction.ldm.config import (
    AutoencoderConfig,
    ConditionConfig,
    ConfigError,
    DiffusionConfig,
    LDMConfig,
    PriorConfig,
    UNetConfig,
    ldm_config_from_dict,
)
from forte_gym.prediction.ldm.data import synthetic_windows
from forte_gym.prediction.ldm.prior import prior_loss_weight
from forte_gym.prediction.ldm.train import TrainConfig, Trainer

TINY = LDMConfig(
    autoencoder=AutoencoderConfig(enc_channels=16, enc_blocks=1, dec_channels=16, dec_blocks=1),
    condition=ConditionConfig(stem_channels=8, hidden_channels=8, static_channels=8),
    unet=UNetConfig(channels=(16, 32), emb_dim=32),
    diffusion=DiffusionConfig(sample_steps=2),
    prior=PriorConfig(channels=8, hidden_channels=8),
)


def _with_residual(cfg: LDMConfig, residual: str, scale: float = 1.0) -> LDMConfig:
    return dataclasses.replace(cfg, diffusion=dataclasses.replace(cfg.diffusion, residual=residual, residual_scale=scale))


# ----- motion metrics --------------------------------------------------------------------


def _blob_moved(shift: int) -> tuple[np.ndarray, np.ndarray]:
    last = np.zeros((1, 64, 64))
    last[0, 20:24, 30:34] = 1.0
    future = np.zeros((1, 64, 64))
    future[0, 20 + shift : 24 + shift, 30:34] = 1.0
    return last, future


def test_motion_metrics_of_a_blob_moved_by_three_cells():
    """Known answer: a 4x4 blob moved 3 cells (rows 20-23 -> 23-26). Away from o_t dilated by
    one cell (rows 19-24) the truth holds rows 25-26: 8 new cells. The perfect forecast has
    change IoU and new recall/precision 1; copy-last has change IoU 0 and recall 0."""
    last, future = _blob_moved(3)
    c = motion_counts(future, future, last)
    assert c[3, 0] == 8
    perfect = motion_scores(c)
    assert perfect["change_iou"][0] == 1.0 and perfect["new_recall"][0] == 1.0 and perfect["new_precision"][0] == 1.0
    copy = motion_scores(motion_counts(last, future, last))
    assert copy["change_iou"][0] == 0.0 and copy["new_recall"][0] == 0.0
    assert np.isnan(copy["new_precision"][0])  # nothing forecast away from o_t: undefined, not 0 or 1
    # without the dilation every cell of rows 24-26 counts as new
    assert motion_counts(future, future, last, dilation=0)[3, 0] == 12


def test_motion_metrics_do_not_reward_blurring_o_t():
    """A forecast that only dilates o_t by one cell predicts no motion: recall 0 (it would
    score 1 / 3 of the 3-cell move without the dilation)."""
    from scipy import ndimage

    last, future = _blob_moved(3)
    blur = ndimage.binary_dilation(last[0])[None].astype(float)
    assert motion_scores(motion_counts(blur, future, last))["new_recall"][0] == 0.0
    assert motion_scores(motion_counts(blur, future, last, dilation=0))["new_recall"][0] == pytest.approx(4 / 12)


def test_motion_metrics_of_a_half_right_forecast():
    """A forecast of the blob 5 cells on (rows 25-28) when it moved 3 (rows 23-26): it marks
    rows 25-28 away from o_t (16 cells), of which rows 25-26 (8) are right."""
    last, future = _blob_moved(3)
    _, fc = _blob_moved(5)
    s = motion_scores(motion_counts(fc, future, last))
    assert s["new_recall"][0] == 1.0 and s["new_precision"][0] == pytest.approx(8 / 16)
    assert s["change_iou"][0] == pytest.approx(8 / 16)


# ----- residual parameterization ---------------------------------------------------------


def test_residual_config_is_validated():
    with pytest.raises(ConfigError, match="residual"):
        DiffusionConfig(residual="mean")
    with pytest.raises(ConfigError, match="residual_scale"):
        DiffusionConfig(residual_scale=0.0)
    cfg = _with_residual(TINY, "prior", 2.5)
    assert ldm_config_from_dict(cfg.to_dict()) == cfg
    # a config file from before the switch existed reads as the paper's parameterization
    old = TINY.to_dict()
    old.pop("prior")
    for k in ("residual", "residual_scale"):
        old["diffusion"].pop(k)
    assert ldm_config_from_dict(old).diffusion.residual == "none"


def test_residual_target_of_a_static_scene_is_zero_and_inverts():
    """Known answer: with residual "last", a scene where nothing moves (future = last past OGM)
    has diffusion target exactly 0, and latents_from_target inverts diffusion_target."""
    torch.manual_seed(0)
    m = LatentDiffusionOGM(_with_residual(TINY, "last", 3.0)).eval()
    past = torch.zeros(2, 10, 64, 64)
    past[:, :, 40, :] = 1.0
    static = past[:, -1] * 0.9
    future = past[:, -1:].expand(2, 10, 64, 64)
    with torch.no_grad():
        base = m.residual_base(past, static)
        z = m.encode_latents(future)
        x0 = m.diffusion_target(z, base)
    assert base.shape == (20, 4, 16, 16)
    assert torch.allclose(x0, torch.zeros_like(x0), atol=1e-6)
    rnd = torch.randn_like(z)
    assert torch.allclose(m.latents_from_target(m.diffusion_target(rnd, base), base), rnd, atol=1e-5)
    assert torch.allclose(m.diffusion_target(z + 1.0, base), torch.full_like(z, 3.0), atol=1e-5)


def test_prior_loss_weight_marks_cells_that_become_occupied():
    last, future = _blob_moved(3)
    past = torch.zeros(1, 10, 64, 64)
    past[0, -1] = torch.as_tensor(last[0])
    fut = torch.as_tensor(future[0])[None, None].expand(1, 10, 64, 64).float()
    w = prior_loss_weight(past, fut, 4.0)
    assert float(w.max()) == 4.0 and int((w == 4.0).sum()) == 10 * 12  # 12 new cells per step
    assert float(w[0, 0, 20, 30]) == 1.0  # a cell occupied before and after: weight 1


@pytest.mark.parametrize("residual", ["none", "last", "prior", "cvflow", "cvtrack"])
def test_sampling_shapes_and_round_trip(tmp_path, residual):
    torch.manual_seed(0)
    m = LatentDiffusionOGM(_with_residual(TINY, residual, 1.7)).eval()
    assert (m.prior is not None) == (residual == "prior")
    d = synthetic_windows(2, seed=0)
    g = torch.Generator().manual_seed(3)
    out = m.sample(d.past_ogm, d.static_map, 3, generator=g)
    assert out.shape == (2, 3, 10, 64, 64) and torch.isfinite(out).all()
    path = save_model(m, tmp_path / "w.safetensors")
    m2, _ = load_model(path)
    out2 = m2.sample(d.past_ogm, d.static_map, 3, generator=torch.Generator().manual_seed(3))
    assert torch.equal(out, out2)
    loss = m.diffusion_loss(d.past_ogm, d.static_map, d.future_ogm, generator=torch.Generator().manual_seed(0))
    assert torch.isfinite(loss)


def test_untrained_residual_denoiser_reproduces_its_base():
    """With the U-Net's zero-initialised output layer (v = 0) a single DDIM step from t = T
    predicts x0 = alpha_T x_T ~ 0, so the sampled latents are the base: with residual "last"
    and a static wall, the forecast keeps the wall (the paper's parameterization would not)."""
    torch.manual_seed(0)
    m = LatentDiffusionOGM(_with_residual(TINY, "last")).eval()
    past = torch.zeros(1, 10, 64, 64)
    past[:, :, 40, :] = 1.0
    static = past[:, -1] * 0.9
    z = m.sample_latents(past, static, 2, num_steps=1, generator=torch.Generator().manual_seed(0))
    base = m.residual_base(past, static).repeat(2, 1, 1, 1)
    assert torch.allclose(z, base, atol=1e-2)


# ----- the trainer: the prior stage and bit-for-bit resumption ---------------------------


def _train_cfg(out, **kw) -> TrainConfig:
    base = dict(out=str(out), ae_minutes=5.0, prior_minutes=5.0, ldm_minutes=5.0, ae_max_steps=3, prior_max_steps=4,
                ldm_max_steps=6, ldm_batch=4, ae_batch=16, val_windows=4, val_every_s=1e9, ckpt_every_s=1e9,
                progress=False, log_every=1, warmup_steps=2, seed=0)
    base.update(kw)
    return TrainConfig(**base)


def test_prior_stage_trains_and_sets_the_residual_scale(tmp_path):
    cfg = _with_residual(TINY, "prior")
    path = Trainer(_train_cfg(tmp_path), cfg, synthetic_windows(12, seed=0), synthetic_windows(4, seed=1)).run()
    state = json.loads((tmp_path / "state.json").read_text())
    assert state["stage"] == "done" and state["steps"] == {"ae": 3, "prior": 4, "ldm": 6}
    m, meta = load_model(path)
    assert m.prior is not None and m.cfg.diffusion.residual_scale != 1.0
    assert meta["total_train_s"] > 0 and meta["steps"] == {"prior": 4, "ldm": 6, "ae": 3}
    rows = (tmp_path / "prior_log.csv").read_text().splitlines()
    assert rows[0].startswith("step,elapsed_s,lr,loss") and len(rows) == 5


def _weights(out) -> dict[str, torch.Tensor]:
    from safetensors.torch import load_file

    return load_file(str(out / "ldm_ogm.safetensors"))


def test_training_resumes_bit_for_bit_from_a_saved_state(tmp_path):
    """A run paused after 3 denoiser steps (its state saved to disk, the process gone) and run
    again ends with exactly the weights of the same run uninterrupted."""
    cfg = _with_residual(TINY, "prior")
    data, val = synthetic_windows(12, seed=0), synthetic_windows(4, seed=1)
    Trainer(_train_cfg(tmp_path / "a"), cfg, data, val).run()
    # b: the same run, paused twice (in the prior stage and in the denoiser stage)
    t = Trainer(_train_cfg(tmp_path / "b", session_max_steps=5), cfg, data, val)
    assert t.run() is None and t.paused
    assert json.loads((tmp_path / "b" / "state.json").read_text())["stage"] == "prior"
    t = Trainer(_train_cfg(tmp_path / "b", session_max_steps=3), cfg, data, val)
    assert t.run() is None
    state = json.loads((tmp_path / "b" / "state.json").read_text())
    assert state["stage"] == "ldm" and state["paused_at"]["ldm"]["step"] == 1
    assert Trainer(_train_cfg(tmp_path / "b"), cfg, data, val).run() is not None
    wa, wb = _weights(tmp_path / "a"), _weights(tmp_path / "b")
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k


def test_a_finished_run_with_a_larger_budget_continues_the_denoiser(tmp_path):
    cfg = _with_residual(TINY, "last")
    data, val = synthetic_windows(12, seed=0), synthetic_windows(4, seed=1)
    Trainer(_train_cfg(tmp_path), cfg, data, val).run()
    before = _weights(tmp_path)
    Trainer(_train_cfg(tmp_path, ldm_max_steps=9), cfg, data, val).run()
    state = json.loads((tmp_path / "state.json").read_text())
    assert state["stage"] == "done" and state["steps"]["ldm"] == 9
    after = _weights(tmp_path)
    assert any(not torch.equal(before[k], after[k]) for k in before if k.startswith("unet."))
    assert all(torch.equal(before[k], after[k]) for k in before if k.startswith("autoencoder."))


def test_init_autoencoder_takes_the_autoencoder_and_skips_its_stage(tmp_path):
    cfg = _with_residual(TINY, "last")
    data, val = synthetic_windows(12, seed=0), synthetic_windows(4, seed=1)
    src = Trainer(_train_cfg(tmp_path / "src"), TINY, data, val).run()
    out = Trainer(_train_cfg(tmp_path / "new", init_autoencoder=str(src)), cfg, data, val).run()
    a, b = _weights(tmp_path / "src"), _weights(tmp_path / "new")
    assert all(torch.equal(a[k], b[k]) for k in a if k.startswith("autoencoder."))
    state = json.loads((tmp_path / "new" / "state.json").read_text())
    assert "ae" not in state["steps"] and state["ae_from"]["steps"] == 3
    m, _ = load_model(out)
    assert m.cfg.diffusion.latent_scale == load_model(src)[0].cfg.diffusion.latent_scale


def test_sample_aggregation_of_the_predictor(tmp_path):
    from forte_gym.prediction.ldm import LDMPredictor

    torch.manual_seed(0)
    m = LatentDiffusionOGM(TINY).eval()
    d = synthetic_windows(1, seed=0)
    out = {}
    for agg in ("mean", "max", "q50", "fraction"):
        p = LDMPredictor(model=m, aggregate=agg)
        out[agg], samples = p.forecast_from_inputs(d.past_ogm[0], d.static_map[0], 4, torch.Generator().manual_seed(1))
    assert np.allclose(out["mean"], samples.mean(0), atol=1e-6)
    assert np.allclose(out["max"], samples.max(0)) and np.allclose(out["q50"], np.median(samples, 0), atol=1e-6)
    # "fraction": of the 4 samples, how many mark the cell (p >= 0.5), what the chance constraint counts
    assert np.array_equal(out["fraction"], (samples >= 0.5).mean(0).astype(np.float32))
    assert set(np.unique(out["fraction"])) <= {0.0, 0.25, 0.5, 0.75, 1.0}
    with pytest.raises(ValueError, match="aggregate"):
        LDMPredictor(model=m, aggregate="q0")


def test_cvflow_base_is_the_cv_flow_forecast():
    """Known answer: residual "cvflow" encodes exactly what the cv-flow predictor forecasts from
    the same aligned inputs (a blob moving one cell per step keeps moving)."""
    from forte_gym.prediction.ldm.model import cvflow_forecast
    from forte_gym.prediction.simple import flow_forecast

    past = torch.zeros(1, 10, 64, 64)
    for k in range(10):
        past[0, k, 10 + k : 12 + k, 30:32] = 1.0
    static = torch.zeros(1, 64, 64)
    base = cvflow_forecast(past, static, 10)
    assert torch.equal(base[0], torch.as_tensor(flow_forecast(past[0].numpy(), static[0].numpy() > 0.5, 10, 3, 4.8)))
    # the last blob (rows 19-20) has moved on by k = 5 (nearest-cell matching over 3 steps
    # reads 2-3 cells: rows 22-25), none of it is left where it was
    assert float(base[0, 4, 22:26, 30:32].sum()) >= 4 and float(base[0, 4, 19:21, 30:32].sum()) == 0.0


def test_cvtrack_base_is_the_cv_track_forecast():
    """Known answer: residual "cvtrack" encodes exactly what the cv-track predictor forecasts
    (a 2 x 2 blob moving one row per step is 5 rows on at k = 5, nothing left behind)."""
    from forte_gym.prediction.ldm.model import cvtrack_forecast
    from forte_gym.prediction.track import track_forecast

    past = torch.zeros(1, 10, 64, 64)
    for k in range(10):
        past[0, k, 10 + k : 12 + k, 30:32] = 1.0
    static = torch.zeros(1, 64, 64)
    base = cvtrack_forecast(past, static, 10)
    assert torch.equal(base[0], torch.as_tensor(track_forecast(past[0].numpy(), static[0].numpy() > 0.5, 10)))
    assert float(base[0, 4, 24:26, 30:32].sum()) == 4 and float(base[0, 4].sum()) == 4


def test_static_threshold_reaches_the_residual_base():
    """Known answer: with a static-map probability of 0.7 under a moving blob (one hit, as for a
    walker walking away from the sensor), the default threshold 0.5 masks it and the residual
    base (cv-track's forecast) holds it still; ``LDMPredictor(static_threshold=0.85)`` leaves it
    to cv-track, which moves it one row per step."""
    from forte_gym.mapping.static_map import RECEDING_THRESHOLD
    from forte_gym.prediction.ldm import LDMPredictor
    from forte_gym.prediction.track import track_forecast

    torch.manual_seed(0)
    m = LatentDiffusionOGM(_with_residual(TINY, "cvtrack")).eval()
    past = np.zeros((10, 64, 64), np.float32)
    for k in range(10):
        past[k, 10 + k : 12 + k, 30:32] = 1.0
    static = np.where(past[-1] > 0, 0.7, 0.2).astype(np.float32)  # p_occ after one hit
    bases = {}
    for threshold in (None, RECEDING_THRESHOLD):
        LDMPredictor(model=m, static_threshold=threshold).forecast_from_inputs(past, static, 1, torch.Generator())
        bases[threshold] = m.residual_base_probs(torch.as_tensor(past)[None], torch.as_tensor(static)[None])[0].numpy()
    held, moved = bases[None], bases[RECEDING_THRESHOLD]
    assert np.array_equal(held, track_forecast(past, static > 0.5, 10))
    assert np.array_equal(moved, track_forecast(past, static > RECEDING_THRESHOLD, 10))
    assert held[9, 19:21, 30:32].sum() == 4  # the blob's last place (rows 19-20), kept
    assert moved[9, 29:31, 30:32].sum() == 4  # ten rows on
