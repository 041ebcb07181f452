"""Pure functions of the variance-preserving noise schedule and the v-parameterization.

Forward process (VP): x_t = alpha_t * x0 + sigma_t * eps with alpha_t^2 + sigma_t^2 = 1.
Schedule: the cosine schedule of Nichol & Dhariwal (2021),
``alpha_bar(t) = f(t) / f(0)``, ``f(t) = cos^2(((t / T + s) / (1 + s)) * pi / 2)``, evaluated at
continuous t in [0, T] (so distilled samplers can use any step grid), with alpha_bar clipped
to [1e-8, 1] (at t = T, alpha_bar = 1e-8: essentially pure noise, so sampling from
x_T ~ N(0, I) matches training).
v-parameterization (Salimans & Ho 2022): v = alpha_t * eps - sigma_t * x0, hence
x0 = alpha_t * x_t - sigma_t * v and eps = sigma_t * x_t + alpha_t * v.
"""
from __future__ import annotations

import math

import torch


def cosine_alpha_bar(t: torch.Tensor, num_train_timesteps: int, s: float = 0.008) -> torch.Tensor:
    """alpha_bar(t) = alpha_t^2 of the cosine schedule, t in [0, T] (float tensor)."""
    t = t.double() / num_train_timesteps
    f = torch.cos((t + s) / (1 + s) * math.pi / 2) ** 2
    f0 = math.cos(s / (1 + s) * math.pi / 2) ** 2
    return (f / f0).clamp(1e-8, 1.0).float()


def alpha_sigma(t: torch.Tensor, num_train_timesteps: int, s: float = 0.008) -> tuple[torch.Tensor, torch.Tensor]:
    """(alpha_t, sigma_t) with alpha_t^2 + sigma_t^2 = 1."""
    ab = cosine_alpha_bar(t, num_train_timesteps, s)
    return ab.sqrt(), (1.0 - ab).sqrt()


def log_snr(t: torch.Tensor, num_train_timesteps: int, s: float = 0.008) -> torch.Tensor:
    """lambda_t = log(alpha_t^2 / sigma_t^2)."""
    ab = cosine_alpha_bar(t, num_train_timesteps, s)
    return torch.log(ab) - torch.log1p(-ab.clamp(max=1 - 1e-7))


def _b(a: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Broadcast per-frame coefficients (N,) against x (N, ...)."""
    return a.reshape(a.shape[0] if a.ndim else 1, *([1] * (x.ndim - 1))).to(device=x.device, dtype=x.dtype)


def q_sample(x0: torch.Tensor, eps: torch.Tensor, alpha: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """x_t = alpha * x0 + sigma * eps."""
    return _b(alpha, x0) * x0 + _b(sigma, x0) * eps


def v_target(x0: torch.Tensor, eps: torch.Tensor, alpha: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """v = alpha * eps - sigma * x0."""
    return _b(alpha, x0) * eps - _b(sigma, x0) * x0


def x0_from_v(x_t: torch.Tensor, v: torch.Tensor, alpha: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """x0 = alpha * x_t - sigma * v."""
    return _b(alpha, x_t) * x_t - _b(sigma, x_t) * v


def eps_from_v(x_t: torch.Tensor, v: torch.Tensor, alpha: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """eps = sigma * x_t + alpha * v."""
    return _b(sigma, x_t) * x_t + _b(alpha, x_t) * v
