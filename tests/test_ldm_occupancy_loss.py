"""The decoded-x0 occupancy term of the denoiser stage (``OccupancyLoss``, ``train-ldm
--occupancy-weight``): what it computes, where its gradient goes, and that a continued run
records it."""
from __future__ import annotations

import dataclasses
import json

import pytest
import torch
import torch.nn.functional as F

from forte_gym.prediction.ldm import LatentDiffusionOGM, OccupancyLoss, load_model
from forte_gym.prediction.ldm.data import synthetic_windows
from forte_gym.prediction.ldm.prior import prior_loss_weight
from forte_gym.prediction.ldm.train import Trainer
from tests.test_ldm_residual import TINY, _train_cfg, _with_residual


def test_occupancy_term_is_the_weighted_bce_of_the_decoded_x0_estimate():
    """With every future step decoded (frames = tau) the term is the BCE of D(z^) against the
    truth, new cells weighted new_weight, averaged over all cells."""
    torch.manual_seed(0)
    m = LatentDiffusionOGM(TINY).eval()
    d = synthetic_windows(2, seed=0)
    z_hat = torch.randn(2 * TINY.tau, *m.latent_shape)
    occ = OccupancyLoss(weight=1.0, new_weight=4.0, frames=TINY.tau)
    got = m.occupancy_loss(z_hat, d.past_ogm, d.future_ogm, occ, torch.Generator().manual_seed(0))
    dc = TINY.diffusion
    logits = m.autoencoder.decode_logits(z_hat / dc.latent_scale + dc.latent_shift)[:, 0]
    weight = prior_loss_weight(d.past_ogm, d.future_ogm, 4.0).reshape(logits.shape)
    want = F.binary_cross_entropy_with_logits(logits, d.future_ogm.reshape(logits.shape), weight=weight)
    assert torch.allclose(got, want, atol=1e-6)


def test_erasing_a_walker_costs_new_weight_times_its_cells():
    """A decoded estimate with the walker's new cells certain-free costs exactly new_weight
    times those cells' BCE more than one that keeps them (known answer on a one-cell decoder)."""
    d = synthetic_windows(1, seed=3, n_blobs=1)
    new = prior_loss_weight(d.past_ogm, d.future_ogm, 2.0) > 1.5  # the cells the blob moves into
    assert new.any()

    class Identity(torch.nn.Module):  # a "decoder" that returns the logits it is given
        def forward(self, x):
            return x

    m = LatentDiffusionOGM(TINY).eval()
    m.autoencoder.decoder = Identity()
    m.cfg = dataclasses.replace(TINY, diffusion=dataclasses.replace(TINY.diffusion, latent_scale=1.0, latent_shift=0.0))
    truth_logits = (d.future_ogm[0] * 2 - 1) * 6.0  # (tau, 64, 64): the truth, confident
    erased = truth_logits.masked_fill(new[0], -6.0)
    losses = {}
    for w in (1.0, 5.0):
        occ = OccupancyLoss(weight=1.0, new_weight=w, frames=TINY.tau)
        keep = m.occupancy_loss(truth_logits[:, None], d.past_ogm, d.future_ogm, occ)
        drop = m.occupancy_loss(erased[:, None], d.past_ogm, d.future_ogm, occ)
        losses[w] = float(drop - keep)
    assert losses[1.0] > 0
    assert losses[5.0] == pytest.approx(5.0 * losses[1.0], rel=1e-4)


def test_the_term_trains_the_denoiser_through_the_frozen_decoder():
    torch.manual_seed(0)
    m = LatentDiffusionOGM(_with_residual(TINY, "last")).train()
    for p in m.autoencoder.parameters():
        p.requires_grad_(False)
    d = synthetic_windows(2, seed=0)
    g = lambda: torch.Generator().manual_seed(1)  # noqa: E731
    plain = m.diffusion_loss(d.past_ogm, d.static_map, d.future_ogm, generator=g())
    with_term = m.diffusion_loss(d.past_ogm, d.static_map, d.future_ogm, generator=g(),
                                 occupancy=OccupancyLoss(weight=2.0, frames=3))
    assert float(with_term.detach()) > float(plain.detach())  # the same t and noise, plus a positive BCE
    m.zero_grad()
    (with_term - plain).backward()  # the term alone
    grads = [p.grad for p in m.denoiser.parameters() if p.grad is not None]
    assert grads and any(float(gr.abs().sum()) > 0 for gr in grads)
    assert all(p.grad is None for p in m.autoencoder.parameters())
    off = m.diffusion_loss(d.past_ogm, d.static_map, d.future_ogm, generator=g(), occupancy=OccupancyLoss(weight=0.0))
    assert torch.equal(off, plain)


def test_a_continued_run_records_the_term_and_its_command(tmp_path):
    """Fine-tuning a finished run with the term (as ``--resume-from`` + ``--occupancy-weight``
    does) records from which denoiser step it applied and the continuing command."""
    cfg = _with_residual(TINY, "last")
    data, val = synthetic_windows(12, seed=0), synthetic_windows(4, seed=1)
    Trainer(_train_cfg(tmp_path), cfg, data, val, command="first").run()
    path = Trainer(_train_cfg(tmp_path, ldm_max_steps=9, occupancy_weight=2.0, occupancy_frames=2), cfg, data, val,
                   command="fine-tune").run()
    state = json.loads((tmp_path / "state.json").read_text())
    assert state["command"] == "first" and state["continued_by"] == ["fine-tune"]
    assert state["occupancy_loss"] == [{"weight": 2.0, "new_weight": 5.0, "frames": 2, "from_step": 6}]
    _, meta = load_model(path)
    assert meta["occupancy_loss"][0]["from_step"] == 6 and state["steps"]["ldm"] == 9


def test_the_shipped_occupancy_weights_are_the_fine_tuned_shipped_model():
    """"ldm-occ" loads its shipped weights: the shipped LDM's network, autoencoder and latent
    statistics unchanged, its denoiser continued with the occupancy term, which the meta records."""
    from forte_gym.prediction.base import make_predictor
    from forte_gym.prediction.ldm import LDMWeightsError
    from forte_gym.prediction.ldm.checkpoint import DEFAULT_WEIGHTS, load_tensors
    from forte_gym.prediction.ldm.predictor import OCCUPANCY_WEIGHTS, make_ldm_occ_predictor

    pred = make_predictor("ldm-occ", aggregate="max")
    base, base_meta = load_model(DEFAULT_WEIGHTS)
    assert pred.weights == OCCUPANCY_WEIGHTS and pred.model.cfg == base.cfg
    a, b = load_tensors(OCCUPANCY_WEIGHTS), load_tensors(DEFAULT_WEIGHTS)
    assert all(torch.equal(a[k], b[k]) for k in a if k.startswith("autoencoder."))
    assert any(not torch.equal(a[k], b[k]) for k in a if k.startswith("unet."))
    meta = pred.meta
    assert meta["occupancy_loss"][0]["weight"] > 0 and meta["occupancy_loss"][0]["from_step"] == base_meta["steps"]["ldm"]
    assert meta["selected"]["step"] > base_meta["steps"]["ldm"]
    assert meta["total_train_s"] > base_meta["total_train_s"]
    with pytest.raises(LDMWeightsError, match="occupancy"):
        make_ldm_occ_predictor(weights="no/such/file.safetensors")


def test_a_paused_fine_tune_records_its_term_once(tmp_path):
    """Paused by the session limit and run again, the fine-tune is one record, not one per invocation."""
    cfg = _with_residual(TINY, "last")
    data, val = synthetic_windows(12, seed=0), synthetic_windows(4, seed=1)
    Trainer(_train_cfg(tmp_path), cfg, data, val, command="first").run()
    kw = dict(ldm_max_steps=12, occupancy_weight=2.0)
    assert Trainer(_train_cfg(tmp_path, session_max_steps=2, **kw), cfg, data, val, command="fine-tune").run() is None
    assert Trainer(_train_cfg(tmp_path, **kw), cfg, data, val, command="fine-tune").run() is not None
    state = json.loads((tmp_path / "state.json").read_text())
    assert state["steps"]["ldm"] == 12 and state["continued_by"] == ["fine-tune"]
    assert [r["from_step"] for r in state["occupancy_loss"]] == [6]
