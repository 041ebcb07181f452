"""LDM predictor: shapes, temporal shift, schedule / v-parameterization, sampler."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from forte_gym.config import ConfigError
from forte_gym.prediction.ldm import DDIMSampler, LatentDiffusionOGM, LDMConfig
from forte_gym.prediction.ldm.config import ldm_config_from_dict
from forte_gym.prediction.ldm.schedule import (
    alpha_sigma,
    cosine_alpha_bar,
    eps_from_v,
    q_sample,
    v_target,
    x0_from_v,
)
from forte_gym.prediction.ldm.temporal_shift import TemporalShift, temporal_shift


@pytest.fixture(scope="module")
def model() -> LatentDiffusionOGM:
    torch.manual_seed(0)
    return LatentDiffusionOGM(LDMConfig()).eval()


def _inputs(b: int = 1, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    past = (torch.rand(b, 10, 64, 64, generator=g) < 0.05).float()
    static = torch.rand(b, 64, 64, generator=g)
    return past, static


@torch.no_grad()
def test_autoencoder_shapes(model):
    x = (torch.rand(6, 1, 64, 64) < 0.05).float()
    post = model.autoencoder.encode(x)
    assert post.mean.shape == (6, 4, 16, 16) and post.mean.dtype == torch.float32
    assert post.logvar.shape == (6, 4, 16, 16)
    logits = model.autoencoder.decode_logits(post.sample())
    assert logits.shape == (6, 1, 64, 64) and logits.dtype == torch.float32
    p = model.autoencoder.decode(post.mode())
    assert float(p.min()) >= 0.0 and float(p.max()) <= 1.0
    assert post.kl().shape == (6,)


@torch.no_grad()
def test_conditioner_and_unet_shapes(model):
    past, static = _inputs(2)
    feats = model.conditioner(past, static)
    assert feats.shape == (2, model.conditioner.out_channels, 8, 8)
    cond = model.condition(past, static)
    assert torch.equal(cond[0], feats)
    assert cond[1].shape == (2, 4 * 2, 16, 16)  # E(last past OGM), E(static map)
    # 3 samples per history -> 6 sequences of 10 latents
    x = torch.randn(2 * 3 * 10, 4, 16, 16)
    t = torch.full((6,), 500.0)
    out = model.unet(x, t, cond)
    assert out.shape == x.shape and out.dtype == torch.float32
    # precomputed condition features give the same result
    assert torch.equal(out, model.unet(x, t, model.unet.prepare_condition(cond)))
    with pytest.raises(ValueError):
        model.unet(torch.randn(15, 4, 16, 16), t, cond)  # not a multiple of tau


def test_sample_shapes_and_range(model):
    past, static = _inputs(1)
    g = torch.Generator().manual_seed(0)
    s = model.sample(past, static, n_samples=3, num_steps=2, generator=g)
    assert s.shape == (1, 3, 10, 64, 64) and s.dtype == torch.float32
    assert float(s.min()) >= 0.0 and float(s.max()) <= 1.0
    z = model.sample_latents(past, static, n_samples=3, num_steps=2, generator=g)
    assert z.shape == (30, 4, 16, 16)


def test_temporal_shift_known_answer():
    # 2 sequences x 3 steps, 8 channels, 1x1 spatial; value = 100*seq + 10*step + channel
    b, t, c = 2, 3, 8
    x = torch.zeros(b, t, c, 1, 1)
    for i in range(b):
        for k in range(t):
            for ch in range(c):
                x[i, k, ch] = 100 * i + 10 * k + ch
    out = temporal_shift(x.view(b * t, c, 1, 1), n_steps=t, fold=2).view(b, t, c)
    for i in range(b):
        for k in range(t):
            for ch in range(c):
                if ch < 2:  # forward in time: step k receives step k-1, step 0 zeros
                    want = 0.0 if k == 0 else 100 * i + 10 * (k - 1) + ch
                elif ch < 4:  # backward in time: step k receives step k+1, last step zeros
                    want = 0.0 if k == t - 1 else 100 * i + 10 * (k + 1) + ch
                else:  # untouched
                    want = 100 * i + 10 * k + ch
                assert float(out[i, k, ch]) == want, (i, k, ch)
    # the module picks fold = fraction * channels; sequences never mix
    m = TemporalShift(channels=8, n_steps=3, fraction=0.25)
    assert m.fold == 2
    assert torch.equal(m(x.view(b * t, c, 1, 1)), out.view(b * t, c, 1, 1))


def test_temporal_shift_rejects_bad_batch():
    with pytest.raises(ValueError):
        temporal_shift(torch.zeros(7, 8, 2, 2), n_steps=3, fold=1)


def test_schedule_is_variance_preserving_and_monotone():
    t = torch.linspace(0, 1000, 101)
    a, s = alpha_sigma(t, 1000)
    assert torch.allclose(a**2 + s**2, torch.ones_like(a), atol=1e-6)
    ab = cosine_alpha_bar(t, 1000)
    assert float(ab[0]) == pytest.approx(1.0, abs=1e-6)
    assert float(ab[-1]) < 1e-6
    assert bool((ab[1:] <= ab[:-1]).all())
    # the cosine formula at the midpoint
    s0 = 0.008
    want = math.cos((0.5 + s0) / (1 + s0) * math.pi / 2) ** 2 / math.cos(s0 / (1 + s0) * math.pi / 2) ** 2
    assert float(cosine_alpha_bar(torch.tensor([500.0]), 1000)) == pytest.approx(want, rel=1e-5)


def test_v_parameterization_identity():
    g = torch.Generator().manual_seed(0)
    x0 = torch.randn(5, 4, 16, 16, generator=g)
    eps = torch.randn(5, 4, 16, 16, generator=g)
    t = torch.tensor([1.0, 100.0, 500.0, 900.0, 999.0])
    a, s = alpha_sigma(t, 1000)
    v = v_target(x0, eps, a, s)
    ab = a.view(-1, 1, 1, 1)
    sb = s.view(-1, 1, 1, 1)
    assert torch.allclose(v, ab * eps - sb * x0)
    xt = q_sample(x0, eps, a, s)
    assert torch.allclose(x0_from_v(xt, v, a, s), x0, atol=1e-5)
    assert torch.allclose(eps_from_v(xt, v, a, s), eps, atol=1e-5)


def test_ddim_api_and_exact_recovery():
    sch = DDIMSampler(1000)
    ts = sch.set_timesteps(4)
    assert ts.tolist() == [1000.0, 750.0, 500.0, 250.0]
    g = torch.Generator().manual_seed(1)
    x0 = torch.randn(3, 4, 8, 8, generator=g)
    eps = torch.randn(3, 4, 8, 8, generator=g)
    # with the exact v of a fixed (x0, eps) pair, every DDIM step stays on that trajectory
    x = sch.add_noise(x0, eps, torch.full((3,), 1000.0))
    for t in ts:
        a, s = alpha_sigma(torch.full((3,), float(t)), 1000)
        out = sch.step(v_target(x0, eps, a, s), t, x)
        a_p, s_p = alpha_sigma(torch.full((3,), sch.prev_timestep(t)), 1000)
        if sch.prev_timestep(t) > 0:
            assert torch.allclose(out.prev_sample, q_sample(x0, eps, a_p, s_p), atol=1e-4)
        x = out.prev_sample
    assert torch.allclose(x, x0, atol=1e-4)
    with pytest.raises(RuntimeError):
        DDIMSampler(1000).step(x, 10.0, x)


def test_sampler_reproducible_with_generator(model):
    past, static = _inputs(1)
    a = model.sample(past, static, 2, 2, torch.Generator().manual_seed(7))
    b = model.sample(past, static, 2, 2, torch.Generator().manual_seed(7))
    c = model.sample(past, static, 2, 2, torch.Generator().manual_seed(8))
    assert torch.equal(a, b)
    # with eta > 0 the fresh noise also comes from the generator
    d = model.sample(past, static, 2, 2, torch.Generator().manual_seed(7), eta=1.0)
    e = model.sample(past, static, 2, 2, torch.Generator().manual_seed(7), eta=1.0)
    assert torch.equal(d, e)
    z1 = model.sample_latents(past, static, 2, 2, torch.Generator().manual_seed(7))
    z2 = model.sample_latents(past, static, 2, 2, torch.Generator().manual_seed(8))
    assert not torch.equal(z1, z2)
    assert not torch.equal(a, c)


def test_config_round_trip_and_strict():
    cfg = LDMConfig()
    assert ldm_config_from_dict(cfg.to_dict()) == cfg
    bad = cfg.to_dict()
    bad["unet"]["chanels"] = [8, 16]
    with pytest.raises(ConfigError):
        ldm_config_from_dict(bad)
    with pytest.raises(ConfigError):
        ldm_config_from_dict({**cfg.to_dict(), "typo": 1})


@pytest.mark.parametrize("residual", ["none", "cvtrack"])
def test_parallel_sample_groups_give_the_one_worker_forecast(residual):
    """workers=n splits the N_s samples into n groups after the shared condition: the same
    x_T and the same arithmetic per sample, so the forecast is the one-worker forecast, for
    one history and for a batch of two (each history's samples stay together)."""
    import dataclasses

    cfg = LDMConfig()
    cfg = dataclasses.replace(cfg, diffusion=dataclasses.replace(cfg.diffusion, residual=residual))
    torch.manual_seed(0)
    m = LatentDiffusionOGM(cfg).eval()
    for b in (1, 2):
        past, static = _inputs(b, seed=b)
        one = m.sample(past, static, 6, 2, torch.Generator().manual_seed(3))
        for workers in (2, 3):
            par = m.sample(past, static, 6, 2, torch.Generator().manual_seed(3), workers=workers)
            assert par.shape == one.shape == (b, 6, cfg.tau, 64, 64)
            assert torch.allclose(par, one, atol=1e-5)
    # 5 samples over 2 groups (3 + 2), and more groups than samples
    past, static = _inputs(1)
    one = m.sample(past, static, 5, 2, torch.Generator().manual_seed(4))
    for workers in (2, 9):
        assert torch.allclose(m.sample(past, static, 5, 2, torch.Generator().manual_seed(4), workers=workers),
                              one, atol=1e-5)
    # eta > 0 draws step noise from the generator in order: such calls run on one worker
    d = m.sample(past, static, 4, 2, torch.Generator().manual_seed(7), eta=1.0)
    e = m.sample(past, static, 4, 2, torch.Generator().manual_seed(7), eta=1.0, workers=2)
    assert torch.equal(d, e)


def test_parallel_sample_groups_leave_the_caller_thread_count():
    from forte_gym.prediction.ldm.predictor import LDMPredictor

    torch.manual_seed(0)
    m = LatentDiffusionOGM(LDMConfig()).eval()
    before = torch.get_num_threads()
    past, static = _inputs(1)
    a = LDMPredictor(model=m, threads=2, sample_parallel=True)
    b = LDMPredictor(model=m, threads=2, sample_parallel=False)
    pa, _ = a.forecast_from_inputs(past[0].numpy(), static[0].numpy(), 4, torch.Generator().manual_seed(1))
    pb, _ = b.forecast_from_inputs(past[0].numpy(), static[0].numpy(), 4, torch.Generator().manual_seed(1))
    assert np.allclose(pa, pb, atol=1e-5)
    assert torch.get_num_threads() == before


def test_compile_refuses_the_sample_parallel_layout():
    from forte_gym.prediction.ldm.predictor import LDMPredictor

    with pytest.raises(ValueError, match="intra-op layout only"):
        LDMPredictor(model=LatentDiffusionOGM(LDMConfig()).eval(), threads=2, sample_parallel=True, compile=True)


def test_compiled_networks_give_the_eager_forecast():
    """compile=True torch.compile's the denoiser, autoencoder and conditioner in place: same
    parameters and state-dict keys (the weights still save and load), and the forecast is the
    eager one to float32 rounding. The first forecast compiles (tens of seconds on 2 cores)."""
    import copy

    from forte_gym.prediction.ldm.predictor import LDMPredictor

    torch.manual_seed(0)
    m = LatentDiffusionOGM(LDMConfig()).eval()
    eager = LDMPredictor(model=copy.deepcopy(m), threads=1, aggregate="max")
    keys = list(m.state_dict())
    comp = LDMPredictor(model=m, threads=1, aggregate="max", compile=True)
    assert comp.compiled and list(comp.model.state_dict()) == keys
    assert all(net._compiled_call_impl is not None
               for net in (m.denoiser, m.autoencoder.encoder, m.autoencoder.decoder, m.conditioner))
    past, static = _inputs(1, seed=5)
    for seed in (1, 2):  # the second call runs the compiled kernels without recompiling
        a, sa = eager.forecast_from_inputs(past[0].numpy(), static[0].numpy(), 2, torch.Generator().manual_seed(seed))
        b, sb = comp.forecast_from_inputs(past[0].numpy(), static[0].numpy(), 2, torch.Generator().manual_seed(seed))
        assert np.abs(a - b).max() < 1e-4 and np.abs(sa - sb).max() < 1e-4
