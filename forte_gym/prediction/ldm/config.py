"""Typed, strict configuration of the LDM predictor, saved as JSON next to the weights.

Every sub-config is a frozen dataclass; :func:`ldm_config_from_dict` rejects unknown keys so
a misspelt key in a JSON file is an error, never silently ignored.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from forte_gym.config import ConfigError, from_kwargs, to_dict


@dataclass(frozen=True)
class AutoencoderConfig:
    """KL-regularized conv autoencoder E/D mapping one 64x64 OGM to a latent (z_ch, 16, 16)."""

    grid_size: int = 64  # cells per side of the OGM
    z_channels: int = 4  # latent channels
    downsample: int = 4  # latent side = grid_size / downsample (pixel-unshuffle factor)
    enc_channels: int = 32  # encoder width at latent resolution
    enc_blocks: int = 2  # encoder residual blocks
    dec_channels: int = 32  # decoder width at latent resolution (runs on N_s * tau latents)
    dec_blocks: int = 1  # decoder residual blocks
    kl_weight: float = 1e-6  # weight of the KL term in the AE loss
    pos_weight: float = 2.0  # BCE weight of occupied cells (OGMs are sparse)

    @property
    def latent_size(self) -> int:
        return self.grid_size // self.downsample


@dataclass(frozen=True)
class ConditionConfig:
    """c_t = [h_t, m_t]: ConvLSTM motion feature h_t and static-map feature m_t.

    Both are computed at grid_size / downsample (8x8 by default), which is the resolution of
    the U-Net's first level (latent 16x16 / patch 2), where c_t enters. In addition the last
    ``latent_frames`` aligned OGMs and m_t are encoded by the (frozen) E and enter at the full
    latent resolution, so that what persists (walls, still people) can be reproduced cell by cell.
    """

    downsample: int = 8  # pixel-unshuffle factor of the stems: 64x64 -> 8x8
    stem_channels: int = 32  # per-frame stem width (input of the ConvLSTM)
    hidden_channels: int = 48  # ConvLSTM hidden channels = channels of h_t
    static_channels: int = 16  # channels of the encoded static map m_t
    latent_frames: int = 1  # most recent past OGMs also given as E(o) latents at latent resolution
    latent_static: bool = True  # the static map m_t also given as its E latent


@dataclass(frozen=True)
class UNetConfig:
    """2-level U-Net over the (B * tau) future latents with temporal shift in every res block."""

    patch_size: int = 2  # the latent is patchified (p x p, stride p) before level 0
    channels: tuple[int, ...] = (32, 64)  # widths of level 0 (latent / p) and level 1 (latent / 2p)
    blocks_per_level: int = 1
    emb_dim: int = 128  # diffusion-timestep (+ future-step) embedding width
    shift_fraction: float = 0.125  # fraction of channels shifted forward, and again backward
    groups: int = 8  # GroupNorm groups


@dataclass(frozen=True)
class VDTConfig:
    """The VDT baseline's denoiser (Lu et al., ICLR 2024; ``vdt.py``): a diffusion transformer over
    p x p latent patches with spatial attention within each frame, temporal attention across the
    frames at each patch position, and adaLN-Zero timestep conditioning (as DiT).

    VDT's published sizes are VDT-S/2 (width 384, depth 12, 6 heads of 64) and VDT-L/2 (1152,
    28, 16 heads of 72), for 32x32 latents. The default is VDT-S/2 at a third of its width,
    depth and heads (head width 64 kept) for the 16x16 x 4 latents of this LDM: 1.6 M parameters,
    3.3 times the U-Net's, and several times its cost per forecast on a CPU (it attends over
    (3 given + 10 future) frames x 64 patches per sample).
    """

    patch_size: int = 2  # latent patch side: 16x16 latents -> 8x8 = 64 tokens per frame (VDT-*/2)
    hidden_size: int = 128  # token width D
    depth: int = 4  # VDT blocks
    num_heads: int = 2  # attention heads (head width D / num_heads = 64, as VDT-S/2)
    mlp_ratio: float = 4.0  # MLP hidden width = mlp_ratio * D

    def __post_init__(self) -> None:
        if self.hidden_size % self.num_heads:
            raise ConfigError(f"vdt.hidden_size {self.hidden_size} is not a multiple of num_heads {self.num_heads}")
        if self.hidden_size % 4:
            raise ConfigError(f"vdt.hidden_size {self.hidden_size} must be a multiple of 4 (2-D sin-cos embedding)")


DENOISERS = ("unet", "vdt")


@dataclass(frozen=True)
class OccupancyLoss:
    """A training-only term beside the v-MSE (off in the paper's recipe, ``weight`` 0): the
    weighted BCE of the decoded x0 estimate D(z^_0(x_t, v^)) against the true future OGMs.

    Why: the v-MSE in latent space hardly sees a walker (a few cells of a 64 x 64 grid), and a
    residual denoiser trained on it alone erases about a third of the cells cv-track moves walkers
    into (docs/forecast_calibration.md, "What erases them"). The term asks every denoising step's
    x0 estimate to keep them: cells that become occupied count ``new_weight`` (as the motion
    prior's loss does), and ``frames`` random future steps per window are decoded (the decoder at
    64 x 64 is the expensive part).
    """

    weight: float = 0.0
    new_weight: float = 5.0
    frames: int = 2


@dataclass(frozen=True)
class DiffusionConfig:
    """Variance-preserving cosine schedule (Nichol & Dhariwal 2021), v-prediction (Salimans & Ho 2022)."""

    num_train_timesteps: int = 1000
    schedule: str = "cosine"  # alpha_bar(t) = cos^2(((t/T + s)/(1 + s)) * pi/2) / alpha_bar(0)
    cosine_s: float = 0.008
    prediction_type: str = "v"  # v = alpha_t * eps - sigma_t * x0
    sample_steps: int = 4  # default DDIM steps at inference
    eta: float = 0.0  # DDIM stochasticity (0 = deterministic given the initial noise)
    latent_scale: float = 1.0  # z_diffusion = (z - latent_shift) * latent_scale (set after AE training)
    latent_shift: float = 0.0
    # What the denoiser generates (an addition to the paper, whose LDM diffuses the future latents
    # themselves, "none"): the residual x0 = (z_{t+k} - b_k) * residual_scale over a per-step base
    # b_k, in the spirit of residual video diffusion (Yang, Srivastava & Mandt 2023). "last": b_k is
    # the latent of the last aligned past OGM; "prior": b_k is the latent of the motion prior's
    # deterministic forecast (``PriorConfig``); "cvflow": b_k is the latent of the no-learning
    # constant-velocity occupancy flow (``forte_gym.prediction.simple.flow_forecast``, the cv-flow
    # predictor's defaults); "cvtrack": b_k is the latent of the no-learning constant-velocity
    # object tracks (``forte_gym.prediction.track.track_forecast``, the cv-track predictor's
    # defaults). With a base, b_k also conditions the U-Net per step.
    residual: str = "none"
    residual_scale: float = 1.0  # 1 / std of (z_{t+k} - b_k) over training windows (set before the denoiser stage)

    def __post_init__(self) -> None:
        if self.residual not in RESIDUAL_BASES:
            raise ConfigError(f"diffusion.residual must be one of {RESIDUAL_BASES}, got {self.residual!r}")
        if not self.residual_scale > 0:
            raise ConfigError(f"diffusion.residual_scale must be > 0, got {self.residual_scale}")


RESIDUAL_BASES = ("none", "last", "prior", "cvflow", "cvtrack")


@dataclass(frozen=True)
class PriorConfig:
    """The motion prior (used when ``diffusion.residual == "prior"``): a small deterministic
    forecaster of all tau future OGMs at once (strided encoder, ConvLSTM over the aligned past at
    latent resolution, decoder with full-resolution skips of the last OGM and m_t), trained before
    the denoiser with BCE that weights the cells that become occupied ``new_weight`` times."""

    channels: int = 32  # encoder / decoder width
    hidden_channels: int = 32  # ConvLSTM hidden channels (at latent resolution, 16x16)
    new_weight: float = 3.0  # BCE weight of cells occupied at t+k but free at t
    # "free at t" means farther than this many cells (3x3 max-pool steps) from o_t; 0 counts the
    # one-cell jitter of walls under ego-motion as new, 1 or more weights only real motion
    new_dilation: int = 0


@dataclass(frozen=True)
class LDMConfig:
    """The whole predictor: tau past/future steps, AE, conditioning, denoiser, diffusion.

    ``denoiser`` picks the network that predicts v: ``"unet"`` (FORTE's U-Net with temporal
    shift, sized by ``unet``; the default, so configs written before the switch existed load as
    before) or ``"vdt"`` (the VDT baseline's diffusion transformer, sized by ``vdt``).
    """

    tau: int = 10
    autoencoder: AutoencoderConfig = field(default_factory=AutoencoderConfig)
    condition: ConditionConfig = field(default_factory=ConditionConfig)
    unet: UNetConfig = field(default_factory=UNetConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)
    prior: PriorConfig = field(default_factory=PriorConfig)
    denoiser: str = "unet"  # "unet" (FORTE) | "vdt" (the VDT baseline)
    vdt: VDTConfig = field(default_factory=VDTConfig)

    def __post_init__(self) -> None:
        if self.denoiser not in DENOISERS:
            raise ConfigError(f"denoiser must be one of {DENOISERS}, got {self.denoiser!r}")
        if self.denoiser == "vdt" and self.diffusion.residual != "none":
            raise ConfigError(f"the VDT denoiser generates the future latents themselves (diffusion.residual "
                              f"'none'), got {self.diffusion.residual!r}")

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)


def with_denoiser(cfg: LDMConfig, denoiser: str) -> LDMConfig:
    """``cfg`` with the given denoiser and everything else (latent space, condition, diffusion)
    unchanged, so that the two denoisers receive the same inputs."""
    return dataclasses.replace(cfg, denoiser=denoiser)


_SUB = {
    "autoencoder": AutoencoderConfig,
    "condition": ConditionConfig,
    "unet": UNetConfig,
    "diffusion": DiffusionConfig,
    "prior": PriorConfig,
    "vdt": VDTConfig,
}


def _build(cls: type, data: dict[str, Any]) -> Any:
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name in data and isinstance(data[f.name], list):
            kwargs[f.name] = tuple(data[f.name])
        elif f.name in data:
            kwargs[f.name] = data[f.name]
    unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise ConfigError(f"unknown config key(s) {unknown} for {cls.__name__}")
    return from_kwargs(cls, **kwargs)


def ldm_config_from_dict(data: dict[str, Any]) -> LDMConfig:
    """Inverse of ``LDMConfig.to_dict``; raises ConfigError on unknown keys."""
    if not isinstance(data, dict):
        raise ConfigError(f"LDM config must be a JSON object, got {type(data).__name__}")
    top = dict(data)
    kwargs: dict[str, Any] = {}
    for name, cls in _SUB.items():
        if name in top:
            kwargs[name] = _build(cls, top.pop(name))
    if "tau" in top:
        kwargs["tau"] = int(top.pop("tau"))
    if "denoiser" in top:
        kwargs["denoiser"] = str(top.pop("denoiser"))
    if top:
        raise ConfigError(f"unknown config key(s) {sorted(top)} for LDMConfig")
    return LDMConfig(**kwargs)
