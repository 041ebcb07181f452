"""Progressive distillation of the DDIM sampler (Salimans & Ho 2022, Alg. 2)."""
from __future__ import annotations

import torch

from .model import LatentDiffusionOGM
from .schedule import alpha_sigma, q_sample, v_target, x0_from_v


def distillation_loss(
    teacher: LatentDiffusionOGM, student: LatentDiffusionOGM, past: torch.Tensor, static: torch.Tensor,
    z0: torch.Tensor, n_teacher: int, gen: torch.Generator,
) -> torch.Tensor:
    """Student v-loss against the target x~ that makes one student step from t to t - 1/N'
    (N' = N/2) land where two teacher DDIM steps land (Salimans & Ho 2022, Alg. 2)."""
    d = teacher.cfg.diffusion
    T, tau, dev = d.num_train_timesteps, teacher.cfg.tau, z0.device
    b = past.shape[0]
    n_student = n_teacher // 2
    i = torch.randint(1, n_student + 1, (b,), generator=gen)
    t = i.float() * (T / n_student)
    t1, t2 = t - 0.5 * T / n_student, t - T / n_student

    def coef(tt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        a, s = alpha_sigma(tt, T, d.cosine_s)
        a = torch.where(tt <= 0, torch.ones_like(a), a)
        s = torch.where(tt <= 0, torch.zeros_like(s), s)
        return a.to(dev).repeat_interleave(tau), s.to(dev).repeat_interleave(tau)

    (a, s), (a1, s1), (a2, s2) = coef(t), coef(t1), coef(t2)
    with torch.no_grad():
        cond_teacher = teacher.condition(past, static)
    base = cond_teacher[2] if isinstance(cond_teacher, tuple) and len(cond_teacher) > 2 else None
    if base is not None:  # residual parameterization: distil on the residual target
        z0 = teacher.diffusion_target(z0, base)
    eps = torch.randn(z0.shape, generator=gen).to(dev)
    z = q_sample(z0, eps, a, s)

    def bc(c: torch.Tensor) -> torch.Tensor:
        return c.view(-1, 1, 1, 1)

    with torch.no_grad():
        cond_t = teacher.denoiser.prepare_condition(cond_teacher)
        x_hat = x0_from_v(z, teacher.denoiser(z, t.to(dev), cond_t).float(), a, s)
        z1 = bc(a1) * x_hat + bc(s1 / s) * (z - bc(a) * x_hat)
        x_hat1 = x0_from_v(z1, teacher.denoiser(z1, t1.to(dev), cond_t).float(), a1, s1)
        z2 = bc(a2) * x_hat1 + bc(s2 / s1.clamp_min(1e-8)) * (z1 - bc(a1) * x_hat1)
        ratio = bc(s2 / s)
        x_tilde = (z2 - ratio * z) / (bc(a2) - ratio * bc(a))
        eps_tilde = (z - bc(a) * x_tilde) / bc(s)
        v_tilde = v_target(x_tilde, eps_tilde, a, s)
    v_pred = student.denoiser(z, t.to(dev), student.condition(past, static)).float()
    return torch.mean((v_pred - v_tilde) ** 2)

