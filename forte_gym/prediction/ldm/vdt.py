"""The VDT baseline's denoiser: a video diffusion transformer (Lu et al., "VDT: General-purpose
Video Diffusion Transformers via Mask Modeling", ICLR 2024; code RERV/VDT ``models.py``) in
place of FORTE's U-Net, in the same latent space and with the same ``forward(x, t, cond)``
contract, so the sampler, trainer, predictor and checkpoints work unchanged.

The parts, named as in VDT's code:

- ``x_embedder``: patch embedding of each (z, 16, 16) latent frame into (16/p)^2 tokens of
  width D (a p x p, stride p convolution, as timm's ``PatchEmbed``);
- ``pos_embed`` / ``time_embed``: fixed 2-D sin-cos embedding of the patch position and 1-D
  sin-cos embedding of the frame index, added to every token (VDT freezes both);
- ``t_embedder``: sinusoidal diffusion-timestep features -> MLP -> c (B, D);
- ``blocks``: ``VDTBlock`` = temporal attention across the frames at each patch position
  (TimeSformer-style: its own LayerNorm, attention and ``temporal_fc``), then spatial
  self-attention within each frame and an MLP, both modulated and gated by c (adaLN-Zero, DiT);
- ``final_layer``: adaLN-modulated LayerNorm and a linear map of each token to its p x p x z
  patch, ``unpatchify``-ed back to latents.

Conditioning, the way VDT predicts video: the given frames enter as clean frames of the same
token sequence as the noisy frames (VDT's mask modeling with the frame mask of its prediction
task: ``training_losses`` concatenates ``condition_frames`` before ``x_t`` along time and keeps
the output of the predicted frames only). The given frames here are everything the U-Net is
given: the ConvLSTM motion feature c_t (one frame of tokens, a 1x1 embedding of its 8x8 cells),
the E latent of the static map and the E latents of the most recent ``condition.latent_frames``
past OGMs (1 by default, as the U-Net gets; ``{"condition": {"latent_frames": 10}}`` in
``--model-config`` gives every past OGM as a given frame, at about 1.7 times the tokens). The
denoisers thus differ in the network only, not in what they are given. Sequence order:
``[c_t, static map, past_1 .. past_n, future_1 .. future_tau]``.

Differences from VDT's code, each because this LDM needs it: the output is v (this LDM's
target), not epsilon with a learned variance; there is no class-label embedder; ``temporal_fc``
starts at zero (TimeSformer's initialisation), so a fresh block is the identity, as adaLN-Zero
intends, rather than a random map; c_t and the static map are extra given frames; the given
frames are embedded once per forecast (``prepare_condition``), as they are the same at every
sampler step; nothing is cached across blocks, so every step still runs all frames.

Shapes: ``x`` (B * tau, z, 16, 16) noisy latents, the tau future steps of each sample
contiguous; ``t`` (B,) timesteps in [0, num_train_timesteps); ``cond`` the model's condition
tuple (c_t (Bc, Cc, 8, 8), latents (Bc, z * n, 16, 16), None) with B a multiple of Bc, or its
``prepare_condition``; returns v of the shape of ``x``. Tokens inside are (B, F, N, D): F frames
of N = (16/p)^2 patches.
"""
from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn

from .config import VDTConfig
from .layers import sinusoidal_embedding

# ------------------------------------------------------------------------------------------
# fixed sin-cos embeddings (MAE's pos_embed.py, as VDT)


def sincos_1d(dim: int, positions: torch.Tensor) -> torch.Tensor:
    """(M,) positions -> (M, dim): [sin(pos * w_k), cos(pos * w_k)], w_k = 10000^(-2k / dim)."""
    omega = 1.0 / 10000 ** (torch.arange(dim // 2, dtype=torch.float64) / (dim / 2))
    out = positions.double()[:, None] * omega[None]
    return torch.cat([torch.sin(out), torch.cos(out)], dim=1).float()


def sincos_2d(dim: int, grid_size: int) -> torch.Tensor:
    """(grid_size^2, dim) embedding of a square patch grid, row-major: half the width encodes
    the row, half the column (MAE's ``get_2d_sincos_pos_embed``)."""
    rows, cols = torch.meshgrid(torch.arange(grid_size), torch.arange(grid_size), indexing="ij")
    return torch.cat([sincos_1d(dim // 2, rows.reshape(-1)), sincos_1d(dim // 2, cols.reshape(-1))], dim=1)


# ------------------------------------------------------------------------------------------
# layers


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """adaLN: x (B, F, N, D) * (1 + scale) + shift, with per-sample shift and scale (B, D)."""
    return x * (1 + scale[:, None, None]) + shift[:, None, None]


class Attention(nn.Module):
    """Multi-head self-attention over the middle axis of (S, L, D) (timm's ``Attention``)."""

    def __init__(self, dim: int, num_heads: int) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        s, n, d = x.shape
        qkv = self.qkv(x).reshape(s, n, 3, self.num_heads, d // self.num_heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]  # (S, heads, L, D / heads)
        # explicit softmax(q k^T / sqrt(d)) v: for these short sequences (L <= 64) it is several
        # times faster on a CPU than torch's flash kernel, whose bfloat16 backward is slow
        attn = torch.softmax((q * (q.shape[-1] ** -0.5)) @ k.transpose(-2, -1), dim=-1)
        out = attn @ v
        return self.proj(out.transpose(1, 2).reshape(s, n, d))


class Mlp(nn.Module):
    """Linear - GELU (tanh) - Linear (timm's ``Mlp`` as DiT/VDT use it)."""

    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU(approximate="tanh")
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(self.act(self.fc1(x)))


class TimestepEmbedder(nn.Module):
    """(B,) diffusion timesteps -> c (B, D): sinusoidal features of t, then an MLP (DiT/VDT)."""

    def __init__(self, hidden_size: int, num_train_timesteps: int, frequency_size: int = 256) -> None:
        super().__init__()
        self.frequency_size = frequency_size
        self.scale = 1000.0 / num_train_timesteps  # features of t on VDT's 1000-step scale
        self.mlp = nn.Sequential(nn.Linear(frequency_size, hidden_size), nn.SiLU(), nn.Linear(hidden_size, hidden_size))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        freq = sinusoidal_embedding(t * self.scale, self.frequency_size)
        return self.mlp(freq.to(self.mlp[0].weight.dtype))


class VDTBlock(nn.Module):
    """One VDT block on tokens (B, F, N, D) with timestep conditioning c (B, D):

    x += temporal_fc(TemporalAttn(LN(x)))            across the F frames at each patch position
    x += gate_msa * SpatialAttn(adaLN(x; shift_msa, scale_msa))   within each frame
    x += gate_mlp * MLP(adaLN(x; shift_mlp, scale_mlp))

    The six modulations come from ``adaLN_modulation(c)``, zero at initialisation (adaLN-Zero),
    and ``temporal_fc`` starts at zero, so a fresh block is the identity. ``temporal=False``
    is VDT's image mode (no temporal attention).
    """

    def __init__(self, hidden_size: int, num_heads: int, mlp_ratio: float = 4.0, temporal: bool = True) -> None:
        super().__init__()
        d = hidden_size
        self.temporal = temporal
        if temporal:
            self.temporal_norm1 = nn.LayerNorm(d)
            self.temporal_attn = Attention(d, num_heads)
            self.temporal_fc = nn.Linear(d, d)
        self.norm1 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.attn = Attention(d, num_heads)
        self.norm2 = nn.LayerNorm(d, elementwise_affine=False, eps=1e-6)
        self.mlp = Mlp(d, int(d * mlp_ratio))
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(d, 6 * d))
        self.zero_branches()

    def zero_branches(self) -> None:
        """adaLN-Zero: zero modulations (so zero gates) and a zero ``temporal_fc``; the block is
        then the identity until training opens its branches."""
        zero = [self.adaLN_modulation[-1]] + ([self.temporal_fc] if self.temporal else [])
        for m in zero:
            nn.init.zeros_(m.weight)
            nn.init.zeros_(m.bias)

    def attend_across_frames(self, x: torch.Tensor) -> torch.Tensor:
        """Temporal attention branch: (B, F, N, D) -> (B, F, N, D), each patch position attends
        over its F frames only."""
        b, f, n, d = x.shape
        h = self.temporal_norm1(x).transpose(1, 2).reshape(b * n, f, d)
        h = self.temporal_attn(h).reshape(b, n, f, d).transpose(1, 2)
        return self.temporal_fc(h)

    def attend_within_frames(self, x: torch.Tensor) -> torch.Tensor:
        """Spatial attention: (B, F, N, D) -> (B, F, N, D), each frame's N tokens attend among themselves."""
        b, f, n, d = x.shape
        return self.attn(x.reshape(b * f, n, d)).reshape(b, f, n, d)

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        shift_msa, scale_msa, gate_msa, shift_mlp, scale_mlp, gate_mlp = self.adaLN_modulation(c).chunk(6, dim=1)
        if self.temporal:
            x = x + self.attend_across_frames(x)
        x = x + gate_msa[:, None, None] * self.attend_within_frames(modulate(self.norm1(x), shift_msa, scale_msa))
        x = x + gate_mlp[:, None, None] * self.mlp(modulate(self.norm2(x), shift_mlp, scale_mlp))
        return x


class FinalLayer(nn.Module):
    """adaLN-modulated LayerNorm, then each token (D) -> its patch (p * p * z); zero at start."""

    def __init__(self, hidden_size: int, patch_size: int, out_channels: int) -> None:
        super().__init__()
        self.norm_final = nn.LayerNorm(hidden_size, elementwise_affine=False, eps=1e-6)
        self.linear = nn.Linear(hidden_size, patch_size * patch_size * out_channels)
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(hidden_size, 2 * hidden_size))

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        shift, scale = self.adaLN_modulation(c).chunk(2, dim=1)
        return self.linear(modulate(self.norm_final(x), shift, scale))


class PreparedFrames(NamedTuple):
    """The given frames embedded as tokens (Bc, Fc, N, D), position and frame embeddings added;
    computed once per forecast and reused at every sampler step."""

    tokens: torch.Tensor


# ------------------------------------------------------------------------------------------
# the denoiser


class DiffusionTransformer(nn.Module):
    """VDT over the given + future latent frames; see the module docstring for the contract."""

    def __init__(
        self, cfg: VDTConfig, z_channels: int, latent_size: int, cond_channels: int, tau: int,
        num_train_timesteps: int, past_frames: int, static_frame: bool,
    ) -> None:
        super().__init__()
        p, d = cfg.patch_size, cfg.hidden_size
        if latent_size % p:
            raise ValueError(f"latent size {latent_size} is not a multiple of the patch size {p}")
        self.cfg, self.tau, self.z_channels = cfg, tau, z_channels
        self.grid = latent_size // p  # patches per side
        self.past_frames, self.static_frame = past_frames, static_frame
        self.n_given = 1 + int(static_frame) + past_frames  # c_t, static map, past latents
        self.x_embedder = nn.Conv2d(z_channels, d, p, stride=p)  # latent frames, given and noisy alike
        self.motion_embedder = nn.Conv2d(cond_channels, d, 1)  # c_t: one token per 8x8 cell
        self.t_embedder = TimestepEmbedder(d, num_train_timesteps)
        self.register_buffer("pos_embed", sincos_2d(d, self.grid), persistent=False)  # (N, D)
        n_frames = self.n_given + tau
        self.register_buffer("time_embed", sincos_1d(d, torch.arange(n_frames)), persistent=False)  # (F, D)
        self.blocks = nn.ModuleList([VDTBlock(d, cfg.num_heads, cfg.mlp_ratio) for _ in range(cfg.depth)])
        self.final_layer = FinalLayer(d, p, z_channels)
        self.initialize_weights()

    def initialize_weights(self) -> None:
        """VDT's initialisation: xavier-uniform linears and patch embeddings, N(0, 0.02) timestep
        MLP, zero adaLN modulations and output layer; plus zero ``temporal_fc`` (TimeSformer)."""
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        for emb in (self.x_embedder, self.motion_embedder):
            nn.init.xavier_uniform_(emb.weight.view(emb.weight.shape[0], -1))
            nn.init.zeros_(emb.bias)
        nn.init.normal_(self.t_embedder.mlp[0].weight, std=0.02)
        nn.init.normal_(self.t_embedder.mlp[2].weight, std=0.02)
        for block in self.blocks:
            block.zero_branches()
        for m in (self.final_layer.adaLN_modulation[-1], self.final_layer.linear):
            nn.init.zeros_(m.weight)
            nn.init.zeros_(m.bias)

    # -- tokens ----------------------------------------------------------------------------
    def patchify(self, latents: torch.Tensor) -> torch.Tensor:
        """(B, T, z, 16, 16) latent frames -> (B, T, N, D) tokens (patch embedding only)."""
        b, t = latents.shape[:2]
        h = self.x_embedder(latents.reshape(b * t, *latents.shape[2:]))  # (B T, D, g, g)
        return h.flatten(2).transpose(1, 2).reshape(b, t, self.grid * self.grid, -1)

    def unpatchify(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, N, p * p * z) patch predictions -> (B * T, z, 16, 16) latents."""
        b, t, _, _ = x.shape
        p, g, z = self.cfg.patch_size, self.grid, self.z_channels
        x = x.reshape(b * t, g, g, p, p, z)
        return torch.einsum("nhwpqc->nchpwq", x).reshape(b * t, z, g * p, g * p)

    def embed_positions(self, tokens: torch.Tensor, first_frame: int) -> torch.Tensor:
        """Add pos_embed (patch position) and time_embed (frame index from ``first_frame``) to (B, T, N, D)."""
        t = tokens.shape[1]
        return tokens + self.pos_embed[None, None] + self.time_embed[first_frame : first_frame + t][None, :, None]

    def prepare_condition(self, cond: tuple | PreparedFrames) -> PreparedFrames:
        """The given frames as tokens: (c_t (Bc, Cc, g, g), latents (Bc, z * n, 16, 16), base)
        -> (Bc, n_given, N, D) in sequence order [c_t, static map, past latents]."""
        if isinstance(cond, PreparedFrames):
            return cond
        feats, lat, base = (*cond, None, None)[:3] if isinstance(cond, tuple) else (cond, None, None)
        if base is not None:
            raise ValueError("the VDT denoiser takes no per-step residual base (diffusion.residual must be 'none')")
        bc = feats.shape[0]
        if feats.shape[-1] != self.grid:
            raise ValueError(f"c_t is {feats.shape[-1]}x{feats.shape[-1]}, the patch grid {self.grid}x{self.grid}")
        motion = self.motion_embedder(feats).flatten(2).transpose(1, 2)[:, None]  # (Bc, 1, N, D)
        frames = [motion]
        n_lat = self.past_frames + int(self.static_frame)
        if n_lat:
            if lat is None or lat.shape[1] != n_lat * self.z_channels:
                raise ValueError(f"the VDT denoiser expects {n_lat} conditioning latent frames, got "
                                 f"{None if lat is None else lat.shape[1] // self.z_channels}")
            lat = self.patchify(lat.reshape(bc, n_lat, self.z_channels, *lat.shape[2:]))  # (Bc, n_lat, N, D)
            past, static = lat[:, : self.past_frames], lat[:, self.past_frames :]  # model order: past..., static
            frames += [static, past]
        return PreparedFrames(self.embed_positions(torch.cat(frames, dim=1), 0))

    def _expand(self, given: torch.Tensor, n_batch: int) -> torch.Tensor:
        """(Bc, Fc, N, D) -> (n_batch, Fc, N, D): each condition serves n_batch / Bc consecutive samples."""
        bc = given.shape[0]
        if n_batch % bc:
            raise ValueError(f"sample batch {n_batch} is not a multiple of condition batch {bc}")
        return given.repeat_interleave(n_batch // bc, dim=0)

    def forward(self, x: torch.Tensor, t: torch.Tensor, cond: tuple | PreparedFrames) -> torch.Tensor:
        bt = x.shape[0]
        if bt % self.tau:
            raise ValueError(f"x has {bt} frames, not a multiple of tau={self.tau}")
        n_batch = bt // self.tau
        given = self._expand(self.prepare_condition(cond).tokens, n_batch)
        noisy = self.embed_positions(self.patchify(x.reshape(n_batch, self.tau, *x.shape[1:])), self.n_given)
        h = torch.cat([given.to(noisy.dtype), noisy], dim=1)  # (B, n_given + tau, N, D)
        t = t.reshape(-1).expand(n_batch) if t.numel() == 1 else t.reshape(-1)
        c = self.t_embedder(t)
        for block in self.blocks:
            h = block(h, c)
        out = self.final_layer(h[:, self.n_given :], c)  # predicted frames only
        return self.unpatchify(out)

