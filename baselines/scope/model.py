"""The SCOPE family's networks (Xie & Dames, SCOPE, IEEE T-RO 2025; SOGMP, CoRL 2023).

Built after TempleRAIL's published code (``scope/scripts/model.py``, ``scope_nav/src/model.py``):

* :class:`ScopeNet` (SCOPE, the former SOGMP): a ConvLSTM cell 1 -> 32 channels (3x3) runs over
  the 10 past 64x64 OGMs; its last hidden state h enters a VAE *prediction encoder*
  (conv 4x4/2 32 -> 64, conv 4x4/2 64 -> 128, two residual blocks, 1x1 convs to mu and
  log-sigma of a (2, 16, 16) latent); a mirrored *decoder* (1x1 transposed conv 2 -> 128, two
  residual blocks, transposed convs 4x4/2 to 64x64, 3x3 conv, sigmoid) gives the next OGM.
  About 730 k parameters.
* SCOPE++: the same with ``static_map=True``: the binary Bayesian static map is concatenated to
  h (33 channels) before the encoder.
* :class:`SOScopeNet` (SO-SCOPE): the ConvLSTM cell, a 1x1 conv and a sigmoid (about 38 k
  parameters), deterministic.

Tensors: OGMs are float {0, 1} (or probabilities), shape (B, T, 64, 64) for sequences and
(B, 64, 64) for one map; every network predicts one step, (B, 64, 64) probabilities.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from forte_gym.config import from_kwargs, to_dict

METHODS = ("scope", "scope++", "so-scope")

# SO-SCOPE's read-out bias starts at the logit of the training data's occupied-cell rate
# (2.7 % of the cells of data/ogm's next OGMs: log(0.027 / 0.973) = -3.6), the prior
# initialization of Lin et al. (RetinaNet, 2017). From a zero bias the summed BCE first spends
# its steps pulling every cell down to that rate, and in the ~130 steps of a CPU budget the
# student never left the constant prediction (val IoU 0); from the prior it passes copy-last's
# one-step IoU within ~250 steps (batch 16, lr 3e-3).
OCCUPANCY_PRIOR_LOGIT = -3.6


@dataclass(frozen=True)
class ScopeConfig:
    """Architecture of a SCOPE-family network (the published sizes are the defaults)."""

    method: str = "scope"  # "scope", "scope++" or "so-scope"
    grid_size: int = 64  # cells per side of the OGM (0.1 m cells)
    seq_len: int = 10  # past OGMs the ConvLSTM reads
    lstm_channels: int = 32  # ConvLSTM hidden channels (num_hiddens // 4)
    hidden_channels: int = 128  # encoder/decoder width at 16x16 (num_hiddens)
    residual_channels: int = 64  # inner width of a residual block (num_residual_hiddens)
    residual_blocks: int = 2  # residual blocks in the encoder and in the decoder
    latent_channels: int = 2  # latent (2, 16, 16) = 512 dims (embedding_dim)
    kl_weight: float = 0.01  # beta of the beta-VAE loss (BETA)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"ScopeConfig.method must be one of {METHODS}, got {self.method!r}")

    @property
    def static_map(self) -> bool:
        """SCOPE++ feeds the static map to the prediction encoder."""
        return self.method == "scope++"

    @property
    def stochastic(self) -> bool:
        return self.method != "so-scope"

    def to_dict(self) -> dict:
        return to_dict(self)


def scope_config_from_dict(d: dict) -> ScopeConfig:
    """Strict: an unknown key is a :class:`forte_gym.config.ConfigError`."""
    return from_kwargs(ScopeConfig, **d)


class ConvLSTMCell(nn.Module):
    """ConvLSTM cell (Shi et al. 2015): one conv over [x, h] gives the i, f, o, g gates."""

    def __init__(self, in_channels: int, hidden_channels: int, kernel_size: int = 3) -> None:
        super().__init__()
        self.hidden_channels = hidden_channels
        self.conv = nn.Conv2d(in_channels + hidden_channels, 4 * hidden_channels, kernel_size,
                              padding=kernel_size // 2)

    def init_state(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Zero (h, c), each (B, hidden, H, W), for a batch x (B, C, H, W).

        The state is channels-last, so the gate convolution and everything downstream run in
        oneDNN's channels-last layout (the same values up to float rounding; 1.7x faster a training step on this CPU)."""
        z = x.new_zeros(x.shape[0], self.hidden_channels, *x.shape[-2:]).contiguous(memory_format=torch.channels_last)
        return z, z

    def forward(self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """x (B, C, H, W), state (h, c) -> next (h, c)."""
        h, c = state
        i, f, o, g = torch.split(self.conv(torch.cat([x, h], 1)), self.hidden_channels, 1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        return torch.sigmoid(o) * torch.tanh(c), c


def run_convlstm(
    cell: ConvLSTMCell, frames: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Run ``cell`` over frames (B, T, H, W) oldest first from ``state`` (None: zeros); returns (h, c)."""
    x = frames[:, :, None]
    if state is None:
        state = cell.init_state(x[:, 0])
    for t in range(x.shape[1]):
        state = cell(x[:, t], state)
    return state


class Residual(nn.Module):
    """relu(x) + [ReLU, conv 3x3 C -> R, BN, ReLU, conv 1x1 R -> C, BN](x).

    The skip adds relu(x), not x: the published block (TempleRAIL ``model.py`` ``Residual``)
    starts with an in-place ``nn.ReLU(True)``, which rewrites its input tensor before
    ``x + self._block(x)`` reads it, so the reference computes relu(x) + block(x). Written
    out here without in-place ops (same values and gradients).
    """

    def __init__(self, channels: int, inner: int) -> None:
        super().__init__()
        self.block = nn.Sequential(
            nn.ReLU(), nn.Conv2d(channels, inner, 3, padding=1, bias=False), nn.BatchNorm2d(inner),
            nn.ReLU(), nn.Conv2d(inner, channels, 1, bias=False), nn.BatchNorm2d(channels),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(x) + self.block(x)


def residual_stack(cfg: ScopeConfig) -> nn.Sequential:
    """``residual_blocks`` residual blocks at ``hidden_channels``, then a ReLU."""
    return nn.Sequential(*[Residual(cfg.hidden_channels, cfg.residual_channels) for _ in range(cfg.residual_blocks)],
                         nn.ReLU())


class PredictionEncoder(nn.Module):
    """(B, C_in, 64, 64) -> mu, log_sigma, each (B, latent_channels, 16, 16)."""

    def __init__(self, cfg: ScopeConfig, in_channels: int) -> None:
        super().__init__()
        c = cfg.hidden_channels
        self.body = nn.Sequential(
            nn.Conv2d(in_channels, c // 2, 4, stride=2, padding=1), nn.BatchNorm2d(c // 2), nn.ReLU(),
            nn.Conv2d(c // 2, c, 4, stride=2, padding=1), nn.BatchNorm2d(c),
            residual_stack(cfg),
        )
        self.mu = nn.Conv2d(c, cfg.latent_channels, 1)
        self.log_sigma = nn.Conv2d(c, cfg.latent_channels, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        e = self.body(x)
        return self.mu(e), self.log_sigma(e)


class Decoder(nn.Module):
    """Latent (B, latent_channels, 16, 16) -> next-OGM probabilities (B, 64, 64)."""

    def __init__(self, cfg: ScopeConfig) -> None:
        super().__init__()
        c = cfg.hidden_channels
        self.body = nn.Sequential(
            nn.ConvTranspose2d(cfg.latent_channels, c, 1),
            residual_stack(cfg),
            nn.ReLU(), nn.ConvTranspose2d(c, c // 2, 4, stride=2, padding=1), nn.BatchNorm2d(c // 2), nn.ReLU(),
            nn.ConvTranspose2d(c // 2, c // 2, 4, stride=2, padding=1), nn.BatchNorm2d(c // 2), nn.ReLU(),
            nn.Conv2d(c // 2, 1, 3, padding=1), nn.Sigmoid(),
        )

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.body(z)[:, 0]


def reparameterize(
    mu: torch.Tensor, log_sigma: torch.Tensor, generator: torch.Generator | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """z = mu + sigma * eps and SCOPE's Monte-Carlo KL: mean over the batch of
    sum_dims [log q(z|x) - log p(z)], p = N(0, I) (a scalar)."""
    eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
    z = mu + torch.exp(log_sigma) * eps
    log_q = -0.5 * eps.square() - log_sigma
    log_p = -0.5 * z.square()
    return z, (log_q - log_p).flatten(1).sum(1).mean()


class ScopeNet(nn.Module):
    """SCOPE / SCOPE++: ConvLSTM -> VAE prediction encoder -> latent sample -> decoder.

    The forward pass is split at the points the rollout reuses: :meth:`motion_features`
    (ConvLSTM over the sequence), :meth:`latent_posterior` (encoder) and :meth:`decode`.
    """

    def __init__(self, cfg: ScopeConfig = ScopeConfig()) -> None:
        super().__init__()
        if not cfg.stochastic:
            raise ValueError("ScopeNet is SCOPE or SCOPE++; SO-SCOPE is SOScopeNet")
        self.cfg = cfg
        self.convlstm = ConvLSTMCell(1, cfg.lstm_channels)
        self.encoder = PredictionEncoder(cfg, cfg.lstm_channels + int(cfg.static_map))
        self.decoder = Decoder(cfg)

    def motion_features(self, past: torch.Tensor) -> torch.Tensor:
        """Last ConvLSTM hidden state (B, 32, 64, 64) of the past OGMs (B, T, 64, 64)."""
        return run_convlstm(self.convlstm, past)[0]

    def latent_posterior(self, h: torch.Tensor, static: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """h (B, 32, 64, 64) [+ binary static map (B, 64, 64) for SCOPE++] -> (mu, log_sigma)."""
        if self.cfg.static_map:
            if static is None:
                raise ValueError("SCOPE++ needs the static map")
            h = torch.cat([h, static[:, None].to(h.dtype)], 1)
        return self.encoder(h)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(z)

    def forward(
        self, past: torch.Tensor, static: torch.Tensor | None = None, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Past OGMs (B, 10, 64, 64) [+ static (B, 64, 64)] -> (next OGM (B, 64, 64), KL scalar)."""
        mu, log_sigma = self.latent_posterior(self.motion_features(past), static)
        z, kl = reparameterize(mu, log_sigma, generator)
        return self.decode(z), kl

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


class SOScopeNet(nn.Module):
    """SO-SCOPE: ConvLSTM 1 -> 32 over the past OGMs, 1x1 conv, sigmoid; deterministic."""

    def __init__(self, cfg: ScopeConfig = ScopeConfig(method="so-scope")) -> None:
        super().__init__()
        if cfg.stochastic:
            raise ValueError("SOScopeNet is SO-SCOPE (method='so-scope')")
        self.cfg = cfg
        self.convlstm = ConvLSTMCell(1, cfg.lstm_channels)
        self.head = nn.Conv2d(cfg.lstm_channels, 1, 1)
        nn.init.constant_(self.head.bias, OCCUPANCY_PRIOR_LOGIT)

    def motion_features(self, past: torch.Tensor) -> torch.Tensor:
        return run_convlstm(self.convlstm, past)[0]

    def readout(self, h: torch.Tensor) -> torch.Tensor:
        """Last hidden state (B, 32, 64, 64) -> next-OGM probabilities (B, 64, 64)."""
        return torch.sigmoid(self.head(h))[:, 0]

    def forward(self, past: torch.Tensor, static: torch.Tensor | None = None,
                generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Past OGMs (B, 10, 64, 64) -> (next OGM (B, 64, 64), zero KL); same signature as ScopeNet."""
        return self.readout(self.motion_features(past)), past.new_zeros(())

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


def build_network(cfg: ScopeConfig) -> ScopeNet | SOScopeNet:
    """The network of ``cfg.method``."""
    return SOScopeNet(cfg) if cfg.method == "so-scope" else ScopeNet(cfg)
