"""KL-regularized convolutional autoencoder (the E and D of the LDM, Rombach et al. 2022).

E maps one 64x64 OGM in [0, 1] to a diagonal Gaussian over a (z, 16, 16) latent: a 4x4
pixel-unshuffle (space-to-depth, lossless) to (16, 16, 16), a conv to ``enc_channels`` and
residual blocks. D mirrors it: conv, residual blocks at 16x16, a conv to 16 sub-pixel logits
per latent cell and a 4x4 pixel-shuffle (sub-pixel convolution, Shi et al. 2016) to (64, 64)
occupancy logits. Everything runs at the latent resolution, which keeps the decoder cheap:
at inference it decodes N_s * tau = 80 latents per forecast.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from .config import AutoencoderConfig
from .layers import ResBlock, group_norm


@dataclass
class DiagonalGaussian:
    """q(z|o) = N(mean, exp(logvar)); ``kl()`` against N(0, I), summed over latent dims."""

    mean: torch.Tensor
    logvar: torch.Tensor

    def sample(self, generator: torch.Generator | None = None) -> torch.Tensor:
        noise = torch.randn(self.mean.shape, generator=generator, dtype=self.mean.dtype).to(self.mean.device)
        return self.mean + torch.exp(0.5 * self.logvar) * noise

    def mode(self) -> torch.Tensor:
        return self.mean

    def kl(self) -> torch.Tensor:
        return 0.5 * torch.sum(self.mean**2 + self.logvar.exp() - 1.0 - self.logvar, dim=(1, 2, 3))


class Encoder(nn.Module):
    """(N, 1, 64, 64) -> moments (N, 2 z, 16, 16)."""

    def __init__(self, cfg: AutoencoderConfig) -> None:
        super().__init__()
        r, c = cfg.downsample, cfg.enc_channels
        layers: list[nn.Module] = [nn.PixelUnshuffle(r), nn.Conv2d(r * r, c, 3, padding=1)]
        layers += [ResBlock(c, c) for _ in range(cfg.enc_blocks)]
        layers += [group_norm(c), nn.SiLU(), nn.Conv2d(c, 2 * cfg.z_channels, 3, padding=1)]
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class Decoder(nn.Module):
    """(N, z, 16, 16) -> logits (N, 1, 64, 64)."""

    def __init__(self, cfg: AutoencoderConfig) -> None:
        super().__init__()
        r, c = cfg.downsample, cfg.dec_channels
        layers: list[nn.Module] = [nn.Conv2d(cfg.z_channels, c, 3, padding=1)]
        layers += [ResBlock(c, c) for _ in range(cfg.dec_blocks)]
        layers += [group_norm(c), nn.SiLU(), nn.Conv2d(c, r * r, 3, padding=1), nn.PixelShuffle(r)]
        self.net = nn.Sequential(*layers)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.net(z)


class OGMAutoencoder(nn.Module):
    """E: (N, 1, 64, 64) in [0, 1] -> DiagonalGaussian over (N, z, 16, 16); D: latent -> logits."""

    def __init__(self, cfg: AutoencoderConfig) -> None:
        super().__init__()
        if cfg.grid_size % cfg.downsample:
            raise ValueError("grid_size must be a multiple of downsample")
        self.cfg = cfg
        self.encoder = Encoder(cfg)
        self.decoder = Decoder(cfg)

    def encode(self, ogm: torch.Tensor) -> DiagonalGaussian:
        mean, logvar = self.encoder(ogm).chunk(2, dim=1)
        return DiagonalGaussian(mean, logvar.clamp(-30.0, 20.0))

    def decode_logits(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(z)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """Occupancy probabilities (N, 1, 64, 64)."""
        return torch.sigmoid(self.decoder(z))

    def loss(
        self, ogm: torch.Tensor, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """Weighted BCE reconstruction (summed per image) + kl_weight * KL. ``ogm`` (N, 1, 64, 64)."""
        post = self.encode(ogm)
        logits = self.decode_logits(post.sample(generator)).float()
        pw = torch.tensor(self.cfg.pos_weight, device=ogm.device)
        rec = F.binary_cross_entropy_with_logits(logits, ogm, pos_weight=pw, reduction="none")
        rec = rec.sum(dim=(1, 2, 3)).mean()
        kl = post.kl().float().mean()
        loss = rec + self.cfg.kl_weight * kl
        with torch.no_grad():
            iou = binary_iou(logits > 0, ogm > 0.5)
        return loss, {"rec": float(rec.detach()), "kl": float(kl.detach()), "iou": float(iou)}


def binary_iou(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Dataset-level IoU of two boolean tensors (intersection and union summed over all cells)."""
    inter = (pred & target).sum().float()
    union = (pred | target).sum().float()
    return inter / union.clamp_min(1.0)
