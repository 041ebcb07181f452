"""The motion prior: a deterministic forecast that the residual denoiser refines.

FORTE's LDM (Sec. IV-B) generates the tau future latents from noise given c_t. Trained on a
2-core CPU for tens of minutes, such a denoiser learns to reproduce what persists (walls, the
last OGM) but not where people move: whole-grid MSE is dominated by static structure. With
``DiffusionConfig.residual == "prior"`` the denoiser instead generates the residual between the
true future latents and the latents of this module's deterministic forecast, as residual video
diffusion does with its deterministic next-frame predictor (Yang, Srivastava & Mandt,
"Diffusion probabilistic modeling for video generation", 2023): the prior places the expected
motion, the diffusion corrects it and spreads the samples over what is uncertain.

Shapes: past_ogm (B, tau, 64, 64) aligned to F^_{t+1}, static_map (B, 64, 64) ->
logits (B, tau, 64, 64) of all tau future OGMs at once (non-autoregressive, like the LDM).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .conditioning import ConvLSTMCell
from .config import PriorConfig


def _down4(c_out: int) -> nn.Sequential:
    """(N, 1, 64, 64) -> (N, c_out, 16, 16): two stride-2 3x3 convs."""
    return nn.Sequential(
        nn.Conv2d(1, c_out // 2, 3, stride=2, padding=1), nn.SiLU(),
        nn.Conv2d(c_out // 2, c_out, 3, stride=2, padding=1), nn.SiLU(),
    )


class MotionPrior(nn.Module):
    """Strided encoder -> ConvLSTM over the tau aligned past OGMs at 16x16 -> decoder to the tau
    future OGMs, with full-resolution skips of the last OGM and m_t (so what persists is copied
    cell by cell and only motion has to be learned)."""

    def __init__(self, cfg: PriorConfig, tau: int) -> None:
        super().__init__()
        c, hc = cfg.channels, cfg.hidden_channels
        self.cfg, self.tau = cfg, tau
        self.frame_enc = _down4(c)
        self.static_enc = _down4(c)
        self.cell = ConvLSTMCell(c, hc)
        self.fuse = nn.Sequential(nn.Conv2d(hc + c, c, 3, padding=1), nn.SiLU())
        self.up1 = nn.Sequential(nn.ConvTranspose2d(c, c, 4, stride=2, padding=1), nn.SiLU())  # 32x32
        self.up2 = nn.Sequential(nn.ConvTranspose2d(c, c // 2, 4, stride=2, padding=1), nn.SiLU())  # 64x64
        self.head = nn.Sequential(nn.Conv2d(c // 2 + 2, c // 2, 3, padding=1), nn.SiLU(), nn.Conv2d(c // 2, tau, 3, padding=1))

    def forward(self, past_ogm: torch.Tensor, static_map: torch.Tensor) -> torch.Tensor:
        """Logits (B, tau, 64, 64) of the future OGMs."""
        b, tau, h, w = past_ogm.shape
        feats = self.frame_enc(past_ogm.reshape(b * tau, 1, h, w)).view(b, tau, -1, h // 4, w // 4)
        state = None
        for k in range(tau):
            state = self.cell(feats[:, k], state)
        x = self.fuse(torch.cat([state[0], self.static_enc(static_map[:, None])], 1))
        x = self.up2(self.up1(x))
        skips = torch.stack([past_ogm[:, -1], static_map], 1)
        return self.head(torch.cat([x, skips.to(x.dtype)], 1))

    def loss(self, past_ogm: torch.Tensor, static_map: torch.Tensor, future_ogm: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
        """BCE over all cells, cells that become occupied (future 1, last past 0) weighted ``new_weight``."""
        logits = self(past_ogm, static_map).float()
        weight = prior_loss_weight(past_ogm, future_ogm, self.cfg.new_weight, self.cfg.new_dilation)
        loss = F.binary_cross_entropy_with_logits(logits, future_ogm, weight=weight)
        with torch.no_grad():
            pred = logits > 0
            new = (future_ogm > 0.5) & (past_ogm[:, -1:] < 0.5)
            recall = float((pred & new).sum() / new.sum().clamp_min(1))
        return loss, {"new_recall": recall}


def prior_loss_weight(
    past_ogm: torch.Tensor, future_ogm: torch.Tensor, new_weight: float, dilation: int = 0
) -> torch.Tensor:
    """Per-cell BCE weight: ``new_weight`` where a cell is occupied at t+k and free in the last
    past OGM dilated by ``dilation`` cells (it became occupied: motion), 1 elsewhere."""
    last = past_ogm[:, -1:]
    if dilation > 0:
        last = F.max_pool2d(last, 2 * dilation + 1, stride=1, padding=dilation)
    new = (future_ogm > 0.5) & (last < 0.5)
    return torch.where(new, torch.full_like(future_ogm, new_weight), torch.ones_like(future_ogm))
