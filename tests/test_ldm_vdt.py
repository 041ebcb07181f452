"""The VDT baseline's denoiser (``forte_gym/prediction/ldm/vdt.py``): shapes, adaLN-Zero identity,
which attention mixes which tokens, the config switch, checkpoints, the predictor, training."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from forte_gym.config import ConfigError
from forte_gym.prediction.ldm import (
    DEFAULT_WEIGHTS,
    LatentDiffusionOGM,
    LDMWeightsError,
    VDTPredictor,
    load_model,
    save_model,
)
from forte_gym.prediction.ldm.config import (
    AutoencoderConfig,
    ConditionConfig,
    DiffusionConfig,
    LDMConfig,
    UNetConfig,
    VDTConfig,
    ldm_config_from_dict,
    with_denoiser,
)
from forte_gym.prediction.ldm.data import synthetic_windows
from forte_gym.prediction.ldm.train import TrainConfig, Trainer
from forte_gym.prediction.ldm.unet import LatentSequenceUNet
from forte_gym.prediction.ldm.vdt import (
    DiffusionTransformer,
    PreparedFrames,
    VDTBlock,
    sincos_1d,
    sincos_2d,
)

TINY_UNET = LDMConfig(
    autoencoder=AutoencoderConfig(enc_channels=16, enc_blocks=1, dec_channels=16, dec_blocks=1),
    condition=ConditionConfig(stem_channels=8, hidden_channels=8, static_channels=8),
    unet=UNetConfig(channels=(16, 32), emb_dim=32),
    diffusion=DiffusionConfig(sample_steps=2),
)
TINY = with_denoiser(dataclasses.replace(TINY_UNET, vdt=VDTConfig(hidden_size=32, depth=2, num_heads=2)), "vdt")


def _inputs(b: int = 1, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(b, 10, 64, 64, generator=g) < 0.05).float(), torch.rand(b, 64, 64, generator=g)


def _randomize(module: torch.nn.Module, seed: int = 0) -> torch.nn.Module:
    """Overwrite every parameter with N(0, 0.3) so that no branch is switched off by its zero init."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(0.3 * torch.randn(p.shape, generator=g))
    return module


# ----- shapes ---------------------------------------------------------------------------------
@torch.no_grad()
def test_denoiser_shapes_and_prepared_condition():
    m = _randomize(LatentDiffusionOGM(TINY)).eval()
    assert isinstance(m.denoiser, DiffusionTransformer) and m.denoiser is m.vdt
    past, static = _inputs(2)
    cond = m.condition(past, static)
    assert cond[1].shape == (2, 4 * 2, 16, 16) and cond[2] is None  # E(last past OGM), E(static map)
    given = m.vdt.prepare_condition(cond)
    # given frames [c_t, static map, last past OGM], 8x8 = 64 patch tokens each, width 32
    assert isinstance(given, PreparedFrames) and given.tokens.shape == (2, 3, 64, 32)
    x = torch.randn(2 * 3 * 10, 4, 16, 16)  # 3 samples per history, 10 future latents each
    t = torch.full((6,), 500.0)
    v = m.vdt(x, t, cond)
    assert v.shape == x.shape and v.dtype == torch.float32 and torch.isfinite(v).all()
    assert torch.equal(v, m.vdt(x, t, given))  # the prepared condition gives the same v
    with pytest.raises(ValueError, match="multiple of tau"):
        m.vdt(torch.randn(15, 4, 16, 16), t, cond)
    with pytest.raises(ValueError, match="conditioning latent frames"):
        m.vdt(x, t, (cond[0], None, None))


def test_patchify_unpatchify_round_trip():
    vdt = LatentDiffusionOGM(TINY).vdt
    z = torch.randn(2, 10, 4, 16, 16)
    p, g = 2, 8  # token (i, j) of a frame holds latent cells [2i:2i+2, 2j:2j+2] of all 4 channels
    patches = z.reshape(2, 10, 4, g, p, g, p).permute(0, 1, 3, 5, 4, 6, 2).reshape(2, 10, g * g, p * p * 4)
    assert torch.equal(vdt.unpatchify(patches), z.reshape(20, 4, 16, 16))


def test_sincos_embeddings_known_values():
    e = sincos_1d(4, torch.tensor([0.0, 1.0]))  # omega = (1, 1/100)
    assert torch.allclose(e[0], torch.tensor([0.0, 0.0, 1.0, 1.0]))
    assert torch.allclose(e[1], torch.tensor([np.sin(1.0), np.sin(0.01), np.cos(1.0), np.cos(0.01)], dtype=torch.float32))
    pos = sincos_2d(8, 3)  # row-major 3x3 grid: token 5 = row 1, column 2
    assert pos.shape == (9, 8)
    assert torch.allclose(pos[5], torch.cat([sincos_1d(4, torch.tensor([1.0]))[0], sincos_1d(4, torch.tensor([2.0]))[0]]))


# ----- adaLN-Zero and the two attentions ------------------------------------------------------
@torch.no_grad()
def test_fresh_block_is_the_identity_and_fresh_denoiser_predicts_zero():
    """adaLN-Zero: zero gates (and zero temporal_fc) make a freshly initialised block the identity;
    the zero final layer makes a fresh VDT predict v = 0 whatever its input."""
    torch.manual_seed(0)
    block = VDTBlock(32, 2)
    x, c = torch.randn(3, 5, 16, 32), torch.randn(3, 32)
    assert torch.equal(block(x, c), x)
    m = LatentDiffusionOGM(TINY).eval()
    past, static = _inputs(1)
    v = m.vdt(torch.randn(10, 4, 16, 16), torch.tensor([300.0]), m.condition(past, static))
    assert torch.equal(v, torch.zeros_like(v))


def _changed(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(B, F, N, D) pair -> (F, N) bool: which tokens differ."""
    return ((a - b).abs().amax(dim=(0, 3)) > 1e-6)


@torch.no_grad()
def test_spatial_attention_mixes_within_a_frame_and_temporal_attention_across_frames():
    """Known answer: perturb token (frame 1, patch 5). Spatial attention changes frame 1 only (all
    of its patches); temporal attention changes patch 5 only (in every frame); a block without
    temporal attention (VDT's image mode) changes frame 1 only; a VDT block changes every frame."""
    f, n, d = 4, 9, 16
    x = torch.randn(2, f, n, d, generator=torch.Generator().manual_seed(0))
    y = x.clone()
    y[:, 1, 5] += torch.randn(d, generator=torch.Generator().manual_seed(1))  # not constant: LayerNorm would remove it
    c = torch.randn(2, d)
    video = _randomize(VDTBlock(d, 2, temporal=True))
    image = _randomize(VDTBlock(d, 2, temporal=False), seed=1)

    spatial = _changed(video.attend_within_frames(x), video.attend_within_frames(y))
    expect = torch.zeros(f, n, dtype=torch.bool)
    expect[1] = True
    assert torch.equal(spatial, expect)

    temporal = _changed(video.attend_across_frames(x), video.attend_across_frames(y))
    expect = torch.zeros(f, n, dtype=torch.bool)
    expect[:, 5] = True
    assert torch.equal(temporal, expect)

    image_mode = _changed(image(x, c), image(y, c))
    assert image_mode[1].all() and not image_mode[[0, 2, 3]].any()
    assert _changed(video(x, c), video(y, c)).all()


@torch.no_grad()
def test_future_frames_see_the_given_frames():
    """The given frames condition the prediction: another past OGM changes v (mask modeling: the
    clean frames share the token sequence), and each condition serves its own samples."""
    m = _randomize(LatentDiffusionOGM(TINY)).eval()
    past, static = _inputs(2)
    x, t = torch.randn(20, 4, 16, 16), torch.full((2,), 400.0)
    v = m.vdt(x, t, m.condition(past, static))
    past2 = past.clone()
    past2[1, -1] = 1.0 - past2[1, -1]  # change the second history's last OGM only
    v2 = m.vdt(x, t, m.condition(past2, static))
    assert torch.allclose(v[:10], v2[:10], atol=1e-5) and not torch.allclose(v[10:], v2[10:], atol=1e-3)


# ----- configuration and checkpoints ----------------------------------------------------------
def test_default_config_builds_the_unet_and_the_shipped_weights_load_as_before():
    m = LatentDiffusionOGM(LDMConfig())
    assert LDMConfig().denoiser == "unet" and isinstance(m.denoiser, LatentSequenceUNet) and not hasattr(m, "vdt")
    shipped = json.loads(DEFAULT_WEIGHTS.with_suffix(".json").read_text())["config"]
    assert shipped.get("denoiser", "unet") == "unet"  # configs written before the switch have no key
    model, _ = load_model(DEFAULT_WEIGHTS)  # strict: every tensor name and shape as before
    assert model.cfg.denoiser == "unet" and isinstance(model.denoiser, LatentSequenceUNet)
    assert all(not k.startswith("vdt.") for k in model.state_dict())


def test_config_switch_is_strict_and_round_trips():
    d = TINY.to_dict()
    assert d["denoiser"] == "vdt" and d["vdt"]["hidden_size"] == 32
    assert ldm_config_from_dict(json.loads(json.dumps(d))) == TINY
    with pytest.raises(ConfigError, match="denoiser"):
        ldm_config_from_dict({**d, "denoiser": "dit"})
    with pytest.raises(ConfigError, match="unknown"):
        ldm_config_from_dict({**d, "vdt": {**d["vdt"], "hiden_size": 64}})
    with pytest.raises(ConfigError, match="num_heads"):
        VDTConfig(hidden_size=30, num_heads=4)
    with pytest.raises(ConfigError, match="residual"):
        dataclasses.replace(TINY, diffusion=DiffusionConfig(residual="last"))
    assert with_denoiser(TINY, "unet").denoiser == "unet" and with_denoiser(TINY, "unet").condition == TINY.condition


def test_checkpoint_round_trip_rebuilds_a_vdt_predictor(tmp_path):
    from forte_gym.data.synthetic import synthetic_episode
    from forte_gym.prediction.base import History, Predictor, make_predictor

    m = _randomize(LatentDiffusionOGM(TINY)).eval()
    path = save_model(m, tmp_path / "vdt.safetensors", {"note": "test"})
    m2, _ = load_model(path)
    assert m2.cfg == TINY and isinstance(m2.denoiser, DiffusionTransformer)
    assert any(k.startswith("vdt.blocks.0.temporal_attn.") for k in m2.state_dict())
    past, static = _inputs(1, seed=3)
    a = m.sample(past, static, 2, generator=torch.Generator().manual_seed(0))
    b = m2.sample(past, static, 2, generator=torch.Generator().manual_seed(0))
    assert torch.equal(a, b)

    pred = make_predictor("vdt", weights=path, keep_samples=True)
    assert isinstance(pred, VDTPredictor) and isinstance(pred, Predictor) and pred.name == "vdt"
    scans, poses, vels = synthetic_episode(np.random.default_rng(0), n_frames=10)
    fc = pred.forecast(History(scans, poses, vels), n_samples=3, generator=torch.Generator().manual_seed(0))
    assert fc.probs.shape == (10, 64, 64) and fc.samples.shape == (3, 10, 64, 64)
    assert fc.frames.shape == (10, 3) and 0.0 <= fc.probs.min() and fc.probs.max() <= 1.0


def test_vdt_predictor_names_a_missing_or_wrong_weights_file(tmp_path):
    missing = tmp_path / "vdt_ogm.safetensors"
    with pytest.raises(LDMWeightsError, match=r"VDT weights file not found: .*vdt_ogm\.safetensors.*--denoiser vdt"):
        VDTPredictor(weights=missing)
    unet = save_model(LatentDiffusionOGM(TINY_UNET).eval(), tmp_path / "unet.safetensors")
    with pytest.raises(LDMWeightsError, match="'unet' denoiser, not VDT"):
        VDTPredictor(weights=unet)


# ----- training -------------------------------------------------------------------------------
def test_tiny_vdt_training_lowers_the_loss():
    torch.manual_seed(0)
    data = synthetic_windows(8, seed=0)
    m = LatentDiffusionOGM(TINY)
    opt = torch.optim.Adam(list(m.conditioner.parameters()) + list(m.denoiser.parameters()), 2e-3)
    with torch.no_grad():
        z0 = m.encode_latents(data.future_ogm)

    def eval_loss() -> float:  # fixed noise and timesteps, so the comparison is fair
        with torch.no_grad():
            return float(np.mean([float(m.diffusion_loss(data.past_ogm, data.static_map, generator=torch.Generator().manual_seed(k), z0=z0)) for k in range(4)]))

    before = eval_loss()
    g = torch.Generator().manual_seed(1)
    for _ in range(20):  # 0.65 x the initial loss after 20 steps, 0.53 after 30
        loss = m.diffusion_loss(data.past_ogm, data.static_map, generator=g, z0=z0)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert eval_loss() < 0.8 * before


def test_trainer_trains_vdt_in_the_latent_space_of_given_weights(tmp_path):
    """--init-autoencoder with --denoiser vdt: E/D and the latent statistics come from the given
    (U-Net) weights unchanged, only the conditioner and the transformer train, and the export is a VDT."""
    src_model = _randomize(LatentDiffusionOGM(dataclasses.replace(
        TINY_UNET, diffusion=DiffusionConfig(sample_steps=2, latent_scale=1.7, latent_shift=-0.1))))
    src = save_model(src_model.eval(), tmp_path / "src.safetensors")
    out = tmp_path / "run"
    cfg = TrainConfig(out=str(out), ldm_minutes=1.0, ldm_max_steps=3, ldm_batch=4, val_windows=4, progress=False,
                      log_every=1, warmup_steps=1, init_autoencoder=str(src))
    Trainer(cfg, TINY, synthetic_windows(8, seed=0), synthetic_windows(4, seed=1)).run()
    vdt, meta = load_model(out / "ldm_ogm.safetensors")
    assert vdt.cfg.denoiser == "vdt" and meta["steps"]["ldm"] == 3 and meta["wall_s"]["ae"] == 0.0
    assert vdt.cfg.diffusion.latent_scale == 1.7 and vdt.cfg.diffusion.latent_shift == -0.1
    for k, v in src_model.autoencoder.state_dict().items():
        assert torch.equal(vdt.autoencoder.state_dict()[k], v), k
    assert meta["params"]["vdt"] == sum(p.numel() for p in vdt.vdt.parameters())


def test_train_ldm_command_takes_the_denoiser():
    import argparse

    from forte_gym.commands import train_ldm

    p = argparse.ArgumentParser()
    train_ldm.add_arguments(p)
    args = p.parse_args(["--data", "d", "--denoiser", "vdt", "--init-autoencoder", str(DEFAULT_WEIGHTS)])
    assert args.denoiser == "vdt" and args.init_autoencoder == str(DEFAULT_WEIGHTS)
    assert p.parse_args(["--data", "d"]).denoiser is None
