"""DDIM sampler (Song et al. 2021) for the v-parameterized VP diffusion, diffusers-style API.

``set_timesteps(n)`` picks n evenly spaced continuous times from T down to T/n ("trailing"
spacing, so the first step starts from pure noise); ``step(v, t, x_t)`` returns x at the next
time (the last step lands on t = 0, i.e. the predicted clean latent); ``add_noise`` is the
forward process. ``eta`` = 0 is deterministic given the initial noise; eta > 0 injects fresh
noise drawn from ``generator``.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from .schedule import alpha_sigma, eps_from_v, q_sample, x0_from_v


@dataclass
class DDIMStepOutput:
    prev_sample: torch.Tensor
    pred_x0: torch.Tensor


class DDIMSampler:
    """Deterministic-capable DDIM over continuous time t in [0, T]."""

    def __init__(self, num_train_timesteps: int = 1000, cosine_s: float = 0.008, eta: float = 0.0) -> None:
        self.T = num_train_timesteps
        self.s = cosine_s
        self.eta = eta
        self.timesteps = torch.empty(0)
        self.num_inference_steps = 0

    def set_timesteps(self, num_inference_steps: int) -> torch.Tensor:
        if num_inference_steps < 1:
            raise ValueError("num_inference_steps must be >= 1")
        self.num_inference_steps = num_inference_steps
        self.timesteps = torch.linspace(self.T, 0.0, num_inference_steps + 1)[:-1]
        return self.timesteps

    def prev_timestep(self, t: float | torch.Tensor) -> float:
        return max(float(t) - self.T / self.num_inference_steps, 0.0)

    def _coef(self, t: float) -> tuple[torch.Tensor, torch.Tensor]:
        return alpha_sigma(torch.tensor([t]), self.T, self.s)

    def step(
        self,
        model_output: torch.Tensor,
        timestep: float | torch.Tensor,
        sample: torch.Tensor,
        eta: float | None = None,
        generator: torch.Generator | None = None,
    ) -> DDIMStepOutput:
        """One DDIM update x_t -> x_{t_prev} from the v-prediction ``model_output``."""
        if self.num_inference_steps == 0:
            raise RuntimeError("call set_timesteps() first")
        eta = self.eta if eta is None else eta
        t = float(timestep)
        t_prev = self.prev_timestep(t)
        a_t, s_t = self._coef(t)
        a_p, s_p = self._coef(t_prev)
        if t_prev == 0.0:
            a_p, s_p = torch.ones(1), torch.zeros(1)
        x0 = x0_from_v(sample, model_output, a_t, s_t)
        eps = eps_from_v(sample, model_output, a_t, s_t)
        # DDIM: sigma_eta^2 = eta^2 * (s_p^2 / s_t^2) * (1 - a_t^2 / a_p^2)
        var = (eta**2) * (s_p**2 / s_t.clamp_min(1e-12) ** 2) * (1 - (a_t**2) / (a_p**2))
        std = var.clamp_min(0).sqrt()
        dir_coef = (s_p**2 - std**2).clamp_min(0).sqrt()
        prev = float(a_p) * x0 + float(dir_coef) * eps
        if eta > 0 and float(std) > 0:
            noise = torch.randn(sample.shape, generator=generator, device=sample.device, dtype=sample.dtype)
            prev = prev + float(std) * noise
        return DDIMStepOutput(prev_sample=prev, pred_x0=x0)

    def add_noise(self, original: torch.Tensor, noise: torch.Tensor, timesteps: torch.Tensor) -> torch.Tensor:
        """x_t = alpha_t * x0 + sigma_t * eps, one timestep per leading-dim element."""
        a, s = alpha_sigma(timesteps.reshape(-1).float(), self.T, self.s)
        return q_sample(original, noise, a, s)
