"""The denoiser: a small 2-level U-Net over the whole future latent sequence.

The (z, 16, 16) latent of each future step is first patchified (p x p patches, p = 2 by
default, as in DiT/U-ViT) to (c0, 8, 8); level 1 runs at 4x4; the output is un-patchified by
a pixel shuffle. This keeps the per-step cost low enough for 4 DDIM steps over
N_s * tau = 80 latents on a 2-core CPU.

``forward(x, t, cond)``: ``x`` (B * tau, z, 16, 16) noisy latents with the tau future steps of
each sample contiguous, ``t`` (B,) diffusion timesteps (integers or fractional, in
[0, num_train_timesteps)), ``cond`` c_t (Bc, Cc, 8, 8) (level-0 resolution) together with the E latents of the last
past OGM and of the static map (Bc, Cz, 16, 16), as a tuple, with B a multiple of Bc (each
condition serves B / Bc consecutive samples, so N_s samples share one c_t). Returns the
v-prediction of the same shape as ``x``.

Every residual block applies a temporal shift (``temporal_shift.py``) to its features before
its first convolution, exchanging channels between adjacent future steps; a diffusion-timestep
embedding plus a learned future-step embedding is added after the first convolution; c_t enters
at both resolutions through projections computed once per forecast (``prepare_condition``) and
reused at every sampler step.
"""
from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from .config import UNetConfig
from .layers import group_norm, sinusoidal_embedding
from .temporal_shift import TemporalShift


class PreparedCondition(NamedTuple):
    """Condition projections at U-Net level 0 and level 1 (one per condition, not per sample),
    and the projection of the per-step residual base b_k at level 0 (Bc * tau, c0, 8, 8), or None."""

    level0: torch.Tensor
    level1: torch.Tensor
    frame0: torch.Tensor | None = None


class ShiftResBlock(nn.Module):
    """GN-SiLU-shift-conv (+emb) GN-SiLU-conv + skip."""

    def __init__(self, c_in: int, c_out: int, emb_dim: int, tau: int, cfg: UNetConfig) -> None:
        super().__init__()
        self.norm1 = group_norm(c_in, cfg.groups)
        self.shift = TemporalShift(c_in, tau, cfg.shift_fraction)
        self.conv1 = nn.Conv2d(c_in, c_out, 3, padding=1)
        self.emb = nn.Linear(emb_dim, c_out)
        self.norm2 = group_norm(c_out, cfg.groups)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, padding=1)
        nn.init.zeros_(self.conv2.weight)
        nn.init.zeros_(self.conv2.bias)
        self.skip = nn.Identity() if c_in == c_out else nn.Conv2d(c_in, c_out, 1)

    def forward(self, x: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        h = self.conv1(self.shift(F.silu(self.norm1(x))))
        h = h + self.emb(emb)[:, :, None, None]
        h = self.conv2(F.silu(self.norm2(h)))
        return self.skip(x) + h


class LatentSequenceUNet(nn.Module):
    """U-Net denoiser over (B * tau) future latents; see the module docstring."""

    def __init__(
        self, cfg: UNetConfig, z_channels: int, cond_channels: int, tau: int, num_train_timesteps: int,
        cond_latent_channels: int = 0, frame_cond_channels: int = 0,
    ) -> None:
        super().__init__()
        if len(cfg.channels) != 2:
            raise ValueError("this U-Net has exactly 2 levels: channels=(c0, c1)")
        c0, c1 = cfg.channels
        p = cfg.patch_size
        d = cfg.emb_dim
        self.cfg, self.tau, self.z_channels = cfg, tau, z_channels
        self.num_train_timesteps = num_train_timesteps
        self.time_mlp = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))
        self.step_emb = nn.Parameter(torch.zeros(tau, d))
        nn.init.normal_(self.step_emb, std=0.02)
        self.emb_act = nn.SiLU()
        # condition projections (computed once per forecast)
        # c_t arrives at level-0 resolution (latent / p)
        self.cond0 = nn.Sequential(
            nn.Conv2d(cond_channels, c0, 3, padding=1), nn.SiLU(), nn.Conv2d(c0, c0, 3, padding=1)
        )
        # conditioning latents (E of the last OGM and of m_t) at latent resolution, patchified
        # like x_t: equivalent to concatenating them to the U-Net input, but computed once
        self.cond_latent = nn.Conv2d(cond_latent_channels, c0, p, stride=p) if cond_latent_channels else None
        self.cond1 = nn.Conv2d(c0, c1, 4, stride=2, padding=1)
        # per-step conditioning latents (the residual base b_k), patchified like x_t: equivalent
        # to concatenating b_k to the U-Net input frame by frame, computed once per forecast
        self.cond_frame = nn.Conv2d(frame_cond_channels, c0, p, stride=p) if frame_cond_channels else None
        # patch embedding: (z, S, S) -> (c0, S/p, S/p)
        self.conv_in = nn.Conv2d(z_channels, c0, p, stride=p)
        nb = cfg.blocks_per_level
        self.down0 = nn.ModuleList([ShiftResBlock(c0, c0, d, tau, cfg) for _ in range(nb)])
        self.downsample = nn.Conv2d(c0, c1, 3, stride=2, padding=1)
        self.down1 = nn.ModuleList([ShiftResBlock(c1, c1, d, tau, cfg) for _ in range(nb)])
        self.mid = ShiftResBlock(c1, c1, d, tau, cfg)
        self.up1 = nn.ModuleList([ShiftResBlock(2 * c1 if i == 0 else c1, c1, d, tau, cfg) for i in range(nb)])
        self.upsample = nn.Conv2d(c1, c0, 3, padding=1)
        self.up0 = nn.ModuleList([ShiftResBlock(2 * c0 if i == 0 else c0, c0, d, tau, cfg) for i in range(nb)])
        self.norm_out = group_norm(c0, cfg.groups)
        # un-patchify: (c0, S/p, S/p) -> (z * p * p, S/p, S/p) -> pixel shuffle -> (z, S, S)
        self.conv_out = nn.Conv2d(c0, z_channels * p * p, 3, padding=1)
        self.unpatch = nn.PixelShuffle(p)
        nn.init.zeros_(self.conv_out.weight)
        nn.init.zeros_(self.conv_out.bias)

    def prepare_condition(self, cond: torch.Tensor | tuple) -> PreparedCondition:
        """Project the condition to both U-Net resolutions; reuse the result across sampler steps.

        ``cond``: c_t (Bc, Cc, 8, 8), or (c_t, latents (Bc, Cz, 16, 16) or None), or
        (c_t, latents or None, per-step base (Bc * tau, z, 16, 16) or None).
        """
        if not isinstance(cond, tuple):
            cond = (cond,)
        feats, lat, frame = (*cond, None, None)[:3]
        c0 = self.cond0(feats)
        if self.cond_latent is not None:
            if lat is None:
                raise ValueError("this U-Net expects conditioning latents (c_t, latents)")
            c0 = c0 + self.cond_latent(lat)
        f0 = None
        if self.cond_frame is not None:
            if frame is None:
                raise ValueError("this U-Net expects a per-step residual base (c_t, latents, base)")
            f0 = self.cond_frame(frame)
        return PreparedCondition(c0, self.cond1(c0), f0)

    def _expand_frames(self, f: torch.Tensor, n_batch: int) -> torch.Tensor:
        """(Bc * tau, C, H, W) -> (n_batch * tau, C, H, W): each sample of a condition gets its b_k."""
        bc = f.shape[0] // self.tau
        rep = n_batch // bc
        f = f.reshape(bc, 1, self.tau, *f.shape[1:]).expand(bc, rep, self.tau, *f.shape[1:])
        return f.reshape(n_batch * self.tau, *f.shape[3:])

    def _expand(self, c: torch.Tensor, n_batch: int) -> torch.Tensor:
        bc = c.shape[0]
        if n_batch % bc:
            raise ValueError(f"sample batch {n_batch} is not a multiple of condition batch {bc}")
        rep = n_batch // bc
        # (Bc, C, H, W) -> (Bc * rep * tau, C, H, W), samples of one condition contiguous
        c = c[:, None].expand(bc, rep * self.tau, *c.shape[1:])
        return c.reshape(bc * rep * self.tau, *c.shape[2:])

    def embed(self, t: torch.Tensor, n_batch: int) -> torch.Tensor:
        """(B,) timesteps -> (B * tau, emb_dim): timestep MLP + learned future-step embedding."""
        t = t.reshape(-1).expand(n_batch) if t.numel() == 1 else t.reshape(-1)
        e = sinusoidal_embedding(t * (1000.0 / self.num_train_timesteps), self.cfg.emb_dim)
        e = self.time_mlp(e.to(self.step_emb.dtype))
        e = e[:, None, :] + self.step_emb[None]
        return self.emb_act(e.reshape(n_batch * self.tau, -1))

    def forward(
        self,
        x: torch.Tensor,
        t: torch.Tensor,
        cond: torch.Tensor | tuple | PreparedCondition,
    ) -> torch.Tensor:
        bt = x.shape[0]
        if bt % self.tau:
            raise ValueError(f"x has {bt} frames, not a multiple of tau={self.tau}")
        n_batch = bt // self.tau
        c0, c1, f0 = cond if isinstance(cond, PreparedCondition) else self.prepare_condition(cond)
        emb = self.embed(t, n_batch)
        h = self.conv_in(x) + self._expand(c0, n_batch)
        if f0 is not None:
            h = h + self._expand_frames(f0, n_batch)
        for blk in self.down0:
            h = blk(h, emb)
        s0 = h
        h = self.downsample(h) + self._expand(c1, n_batch)
        for blk in self.down1:
            h = blk(h, emb)
        s1 = h
        h = self.mid(h, emb)
        h = torch.cat([h, s1], dim=1)
        for blk in self.up1:
            h = blk(h, emb)
        h = self.upsample(F.interpolate(h, scale_factor=2.0, mode="nearest"))
        h = torch.cat([h, s0], dim=1)
        for blk in self.up0:
            h = blk(h, emb)
        return self.unpatch(self.conv_out(F.silu(self.norm_out(h))))
