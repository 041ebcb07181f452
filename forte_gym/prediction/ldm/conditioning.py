"""The condition c_t = [h_t, m_t] of the denoiser (FORTE Sec. IV-B).

h_t: a ConvLSTM (Shi et al. 2015; as in SCOPE) run over the tau aligned past OGMs, each first
encoded by a stem (8x8 pixel-unshuffle, lossless, then two 3x3 convs); its last hidden state
is the motion feature. m_t: the Bayesian static map, encoded by a stem of the same form. Both
are (B, C, 8, 8), concatenated along channels. In training the ConvLSTM runs on every window
of the batch, so its resolution is chosen to match the U-Net's first level, not finer.
"""
from __future__ import annotations

import torch
from torch import nn

from .config import ConditionConfig


class ConvLSTMCell(nn.Module):
    """One ConvLSTM step: gates from a 3x3 conv over [x, h]; returns (h, c)."""

    def __init__(self, c_in: int, c_hidden: int) -> None:
        super().__init__()
        self.c_hidden = c_hidden
        self.gates = nn.Conv2d(c_in + c_hidden, 4 * c_hidden, 3, padding=1)

    def forward(
        self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        if state is None:
            z = x.new_zeros(x.shape[0], self.c_hidden, x.shape[2], x.shape[3])
            state = (z, z)
        h, c = state
        i, f, o, g = self.gates(torch.cat([x, h], dim=1)).chunk(4, dim=1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        return h, c


def _stem(c_out: int, downsample: int) -> nn.Sequential:
    """(N, 1, H, W) -> (N, c_out, H / r, W / r): lossless pixel-unshuffle, then two convs."""
    r2 = downsample * downsample
    return nn.Sequential(
        nn.PixelUnshuffle(downsample), nn.Conv2d(r2, c_out, 3, padding=1), nn.SiLU(),
        nn.Conv2d(c_out, c_out, 3, padding=1), nn.SiLU(),
    )


class MotionEncoder(nn.Module):
    """ConvLSTM over the aligned past OGMs (B, tau, 64, 64) -> h_t (B, hidden, 64 / r, 64 / r)."""

    def __init__(self, cfg: ConditionConfig) -> None:
        super().__init__()
        self.r = cfg.downsample
        self.stem = _stem(cfg.stem_channels, cfg.downsample)
        self.cell = ConvLSTMCell(cfg.stem_channels, cfg.hidden_channels)

    def forward(self, past_ogm: torch.Tensor) -> torch.Tensor:
        b, tau, h, w = past_ogm.shape
        feats = self.stem(past_ogm.reshape(b * tau, 1, h, w)).view(b, tau, -1, h // self.r, w // self.r)
        state = None
        for k in range(tau):
            state = self.cell(feats[:, k], state)
        return state[0]


class Conditioner(nn.Module):
    """(past_ogm (B, tau, 64, 64), static_map (B, 64, 64)) -> c_t (B, hidden + static, 8, 8)."""

    def __init__(self, cfg: ConditionConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.motion = MotionEncoder(cfg)
        self.static = _stem(cfg.static_channels, cfg.downsample)

    @property
    def out_channels(self) -> int:
        return self.cfg.hidden_channels + self.cfg.static_channels

    def forward(self, past_ogm: torch.Tensor, static_map: torch.Tensor) -> torch.Tensor:
        h_t = self.motion(past_ogm)
        m_t = self.static(static_map.unsqueeze(1))
        return torch.cat([h_t, m_t], dim=1)
