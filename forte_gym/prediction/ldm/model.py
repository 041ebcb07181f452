"""The latent diffusion OGM predictor as one module: E/D, conditioner, denoiser, schedule, sampler.

The denoiser is FORTE's U-Net (``unet.py``) or, for the VDT baseline, a video diffusion
transformer (``vdt.py``), picked by ``cfg.denoiser``; both take the same ``(x, t, cond)``.

Shapes (tau = 10, latents (z, h, w) = (4, 16, 16) by default):
  past_ogm (B, tau, 64, 64) aligned to F^_{t+1}; static_map (B, 64, 64) in [0, 1];
  future_ogm (B, tau, 64, 64) in {0, 1} (training target);
  samples (B, N_s, tau, 64, 64) occupancy probabilities from ``sample``.

What the denoiser generates is ``cfg.diffusion.residual``: the future latents themselves
("none", the paper), or their residual over a per-step base b_k ("last": the latent of the last
aligned past OGM; "prior": the latent of the motion prior's deterministic forecast, ``prior.py``;
"cvflow": the latent of the cv-flow predictor's forecast), scaled to unit variance by ``residual_scale``; b_k then also conditions the U-Net step by step.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from forte_gym.mapping.static_map import DEFAULT_STATIC_MAP
from forte_gym.threads import torch_threads

from .autoencoder import OGMAutoencoder
from .conditioning import Conditioner
from .config import LDMConfig, OccupancyLoss
from .prior import MotionPrior, prior_loss_weight
from .sampler import DDIMSampler
from .schedule import alpha_sigma, q_sample, v_target, x0_from_v


def _no_learning_forecast(predictor, past_ogm: torch.Tensor, static_map: torch.Tensor,
                          threshold: float = DEFAULT_STATIC_MAP.threshold) -> torch.Tensor:
    """``predictor.forecast_from_inputs`` of each window (B, tau, 64, 64), with m_t thresholded
    at ``threshold`` as the static-map pipeline does, on the CPU (numpy, no gradient)."""
    past = past_ogm.detach().float().cpu().numpy()
    static = static_map.detach().float().cpu().numpy() > threshold
    return torch.as_tensor(np.stack([predictor.forecast_from_inputs(p, s) for p, s in zip(past, static)]))


def cvflow_forecast(past_ogm: torch.Tensor, static_map: torch.Tensor, tau: int,
                    threshold: float = DEFAULT_STATIC_MAP.threshold) -> torch.Tensor:
    """The cv-flow predictor's forecast (B, tau, 64, 64) of each window (its defaults)."""
    from forte_gym.prediction.simple import ConstantVelocityFlowPredictor

    return _no_learning_forecast(ConstantVelocityFlowPredictor(tau=tau), past_ogm, static_map, threshold)


def cvtrack_forecast(past_ogm: torch.Tensor, static_map: torch.Tensor, tau: int,
                     threshold: float = DEFAULT_STATIC_MAP.threshold) -> torch.Tensor:
    """The cv-track predictor's forecast (B, tau, 64, 64) of each window (its defaults)."""
    from forte_gym.prediction.track import ConstantVelocityTrackPredictor

    return _no_learning_forecast(ConstantVelocityTrackPredictor(tau=tau), past_ogm, static_map, threshold)


NO_LEARNING_BASES = {"cvflow": cvflow_forecast, "cvtrack": cvtrack_forecast}


class LatentDiffusionOGM(nn.Module):
    """FORTE's LDM predictor network (Sec. IV-B); see the module docstring for shapes."""

    def __init__(self, cfg: LDMConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.static_threshold = DEFAULT_STATIC_MAP.threshold  # m_t's threshold for a no-learning base (run time)
        ae = cfg.autoencoder
        self.autoencoder = OGMAutoencoder(ae)
        self.conditioner = Conditioner(cfg.condition)
        patch = cfg.vdt.patch_size if cfg.denoiser == "vdt" else cfg.unet.patch_size
        level0 = ae.latent_size // patch
        if ae.grid_size // cfg.condition.downsample != level0:
            raise ValueError(
                f"condition resolution {ae.grid_size // cfg.condition.downsample} must equal the {cfg.denoiser}'s "
                f"patch grid {level0} (latent {ae.latent_size} / patch {patch})"
            )
        residual = cfg.diffusion.residual
        self.prior = MotionPrior(cfg.prior, cfg.tau) if residual == "prior" else None
        # the denoiser lives under its kind's name, so a weights file says which one it holds
        # ("unet.*" tensors for FORTE, "vdt.*" for the VDT baseline)
        if cfg.denoiser == "vdt":
            from .vdt import DiffusionTransformer

            self.vdt = DiffusionTransformer(
                cfg.vdt, ae.z_channels, ae.latent_size, self.conditioner.out_channels, cfg.tau,
                cfg.diffusion.num_train_timesteps, past_frames=cfg.condition.latent_frames,
                static_frame=cfg.condition.latent_static,
            )
        else:
            # local import keeps unet.py free of the config graph
            from .unet import LatentSequenceUNet

            self.unet = LatentSequenceUNet(
                cfg.unet, ae.z_channels, self.conditioner.out_channels, cfg.tau, cfg.diffusion.num_train_timesteps,
                cond_latent_channels=ae.z_channels * self.n_cond_latents,
                frame_cond_channels=ae.z_channels if residual != "none" else 0,
            )

    @property
    def denoiser(self) -> nn.Module:
        """The network that predicts v, ``forward(x, t, cond)`` and ``prepare_condition(cond)``:
        FORTE's U-Net (``self.unet``) or the VDT baseline's transformer (``self.vdt``)."""
        return self.vdt if self.cfg.denoiser == "vdt" else self.unet

    @property
    def n_cond_latents(self) -> int:
        c = self.cfg.condition
        return c.latent_frames + int(c.latent_static)

    def condition(
        self, past_ogm: torch.Tensor, static_map: torch.Tensor, workers: int = 1,
    ) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
        """c_t = [h_t, m_t] (B, Cc, 8, 8); the E latents of the last past OGMs and of m_t
        (B, z * n, 16, 16) (None when the config asks for none); and the residual base b_k
        (B * tau, z, 16, 16) (None unless ``diffusion.residual`` names one). ``workers`` > 1
        computes b_k in a parallel thread beside the rest (each op on one torch thread)."""
        pending = None
        if workers > 1 and self.cfg.diffusion.residual != "none":
            pending = _sample_pool(workers).submit(_one_thread, self.residual_base, past_ogm, static_map)
        feats = self.conditioner(past_ogm, static_map)
        c = self.cfg.condition
        imgs = []
        if c.latent_frames:
            imgs.append(past_ogm[:, -c.latent_frames :])
        if c.latent_static:
            imgs.append(static_map[:, None])
        base = pending.result() if pending is not None else self.residual_base(past_ogm, static_map)
        if not imgs:
            return feats, None, base
        x = torch.cat(imgs, 1)
        b, n, h, w = x.shape
        with torch.no_grad():
            z = self.autoencoder.encode(x.reshape(b * n, 1, h, w)).mode()
        d = self.cfg.diffusion
        z = ((z - d.latent_shift) * d.latent_scale).reshape(b, n * z.shape[1], *z.shape[2:])
        return feats, z, base

    # ----- residual parameterization (DiffusionConfig.residual) ---------------------------
    @torch.no_grad()
    def prior_forecast(self, past_ogm: torch.Tensor, static_map: torch.Tensor) -> torch.Tensor:
        """The motion prior's deterministic forecast (B, tau, 64, 64) in [0, 1]."""
        if self.prior is None:
            raise ValueError("this model has no motion prior (diffusion.residual != 'prior')")
        return torch.sigmoid(self.prior(past_ogm, static_map).float())

    @torch.no_grad()
    def residual_base_probs(self, past_ogm: torch.Tensor, static_map: torch.Tensor) -> torch.Tensor | None:
        """The forecast (B, tau, 64, 64) in [0, 1] whose latents are the residual base b_k: the last
        aligned past OGM held (``"last"``), the prior's forecast (``"prior"``), cv-flow's
        (``"cvflow"``) or cv-track's (``"cvtrack"``); None for ``"none"``. A sample whose generated
        residual is zero decodes to (about) this forecast. The no-learning bases threshold m_t at
        ``self.static_threshold`` (the static map's default 0.5 unless set; a run-time setting,
        ``LDMPredictor(static_threshold=)``, not part of the weights)."""
        residual, tau = self.cfg.diffusion.residual, self.cfg.tau
        if residual == "none":
            return None
        if residual == "last":
            return past_ogm[:, -1:].expand(-1, tau, -1, -1)
        if residual in NO_LEARNING_BASES:
            return NO_LEARNING_BASES[residual](past_ogm, static_map, tau, self.static_threshold).to(
                past_ogm.device, past_ogm.dtype)
        return self.prior_forecast(past_ogm, static_map).to(past_ogm.dtype)

    @torch.no_grad()
    def residual_base(self, past_ogm: torch.Tensor, static_map: torch.Tensor) -> torch.Tensor | None:
        """b_k (B * tau, z, 16, 16) in scaled latent units: E of :meth:`residual_base_probs`'s
        forecast (for ``"last"``, E of the last OGM repeated over the tau steps); None for ``"none"``."""
        residual, tau = self.cfg.diffusion.residual, self.cfg.tau
        if residual == "none":
            return None
        if residual == "last":
            return self.encode_latents(past_ogm[:, -1:]).repeat_interleave(tau, dim=0)
        return self.encode_latents(self.residual_base_probs(past_ogm, static_map))

    def diffusion_target(self, z_future: torch.Tensor, base: torch.Tensor | None) -> torch.Tensor:
        """x0 of the diffusion: the future latents, or (z_{t+k} - b_k) * residual_scale."""
        if base is None:
            return z_future
        return (z_future - base) * self.cfg.diffusion.residual_scale

    def latents_from_target(self, x0: torch.Tensor, base: torch.Tensor | None) -> torch.Tensor:
        """Inverse of :meth:`diffusion_target`: x0 -> future latents z_{t+k}."""
        if base is None:
            return x0
        return base + x0 / self.cfg.diffusion.residual_scale

    # ----- latents -------------------------------------------------------------------------
    @property
    def latent_shape(self) -> tuple[int, int, int]:
        ae = self.cfg.autoencoder
        return (ae.z_channels, ae.latent_size, ae.latent_size)

    def latent_shape_for(self, height: int, width: int) -> tuple[int, int, int]:
        """The latent shape of a (height, width) OGM. The U-Net and every encoder are fully
        convolutional, so a model trained on the 64 x 64 grid also samples other grids whose
        sides are multiples of the conditioner's downsampling (e.g. the 96 x 96 wide grid);
        the VDT denoiser (fixed position embedding) takes only the trained size."""
        ae, r = self.cfg.autoencoder, self.cfg.condition.downsample
        if (height, width) != (ae.grid_size, ae.grid_size):
            if self.cfg.denoiser == "vdt":
                raise ValueError(f"the VDT denoiser samples only its {ae.grid_size} x {ae.grid_size} grid, "
                                 f"got {height} x {width}")
            if height % r or width % r:
                raise ValueError(f"grid sides must be multiples of {r} (the conditioner's downsampling), "
                                 f"got {height} x {width}")
        return (ae.z_channels, height // ae.downsample, width // ae.downsample)

    def encode_latents(self, ogm: torch.Tensor, generator: torch.Generator | None = None, sample: bool = False) -> torch.Tensor:
        """(B, T, 64, 64) -> scaled diffusion latents (B * T, z, 16, 16) (mode, or a posterior sample)."""
        b, t, h, w = ogm.shape
        post = self.autoencoder.encode(ogm.reshape(b * t, 1, h, w))
        z = post.sample(generator) if sample else post.mode()
        d = self.cfg.diffusion
        return (z - d.latent_shift) * d.latent_scale

    def decode_latents(self, z: torch.Tensor) -> torch.Tensor:
        """Scaled latents (N, z, 16, 16) -> occupancy probabilities (N, 64, 64)."""
        d = self.cfg.diffusion
        return self.autoencoder.decode(z / d.latent_scale + d.latent_shift)[:, 0]

    # ----- training ------------------------------------------------------------------------
    def diffusion_loss(
        self,
        past_ogm: torch.Tensor,
        static_map: torch.Tensor,
        future_ogm: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
        z0: torch.Tensor | None = None,
        occupancy: OccupancyLoss | None = None,
    ) -> torch.Tensor:
        """v-prediction MSE at t ~ U(0, T), one t per sequence (shared by its tau steps), plus,
        with ``occupancy`` (weight > 0; off in the paper's recipe), ``occupancy.weight`` times the
        weighted BCE of the decoded x0 estimate (:meth:`occupancy_loss`).

        ``z0``: the future latents ``encode_latents(future_ogm)`` when already computed; with a
        residual base the diffusion target is their residual over it (:meth:`diffusion_target`).
        """
        if z0 is None:
            with torch.no_grad():
                z0 = self.encode_latents(future_ogm)
        cond = self.condition(past_ogm, static_map)
        z0 = self.diffusion_target(z0, cond[2])
        b = past_ogm.shape[0]
        dev = z0.device
        tau = self.cfg.tau
        T = self.cfg.diffusion.num_train_timesteps
        t = torch.rand(b, generator=generator).to(dev) * T
        eps = torch.randn(z0.shape, generator=generator).to(dev)
        a, s = alpha_sigma(t.cpu(), T, self.cfg.diffusion.cosine_s)
        a, s = a.to(dev).repeat_interleave(tau), s.to(dev).repeat_interleave(tau)
        x_t = q_sample(z0, eps, a, s)
        v_pred = self.denoiser(x_t, t, cond)
        loss = F.mse_loss(v_pred.float(), v_target(z0, eps, a, s))
        if occupancy is None or occupancy.weight <= 0:
            return loss
        if future_ogm is None:
            raise ValueError("the decoded-x0 occupancy term needs future_ogm")
        x0_hat = self.latents_from_target(x0_from_v(x_t, v_pred, a, s), cond[2])
        occ = self.occupancy_loss(x0_hat, past_ogm, future_ogm, occupancy, generator)
        return loss + occupancy.weight * occ

    def occupancy_loss(self, z_hat: torch.Tensor, past_ogm: torch.Tensor, future_ogm: torch.Tensor,
                       occupancy: OccupancyLoss, generator: torch.Generator | None = None) -> torch.Tensor:
        """Weighted BCE of the decoded x0 estimate D(z^_0) against the true future OGMs, on
        ``occupancy.frames`` random future steps per window (decoding all tau costs the most):
        cells that become occupied (``prior_loss_weight``) count ``occupancy.new_weight``.
        The frozen decoder passes the gradient to the denoiser. ``z_hat`` (B * tau, z, h, w)."""
        b, tau, h, w = future_ogm.shape
        n = min(max(1, occupancy.frames), tau)
        pick = torch.stack([torch.randperm(tau, generator=generator)[:n] for _ in range(b)]).to(z_hat.device)
        rows = (torch.arange(b, device=z_hat.device)[:, None] * tau + pick).reshape(-1)
        d = self.cfg.diffusion
        logits = self.autoencoder.decode_logits(z_hat[rows] / d.latent_scale + d.latent_shift)[:, 0].float()
        target = future_ogm.reshape(b * tau, h, w)[rows]
        weight = prior_loss_weight(past_ogm, future_ogm, occupancy.new_weight).reshape(b * tau, h, w)[rows]
        return F.binary_cross_entropy_with_logits(logits, target, weight=weight)

    # ----- inference -----------------------------------------------------------------------
    @property
    def dtype(self) -> torch.dtype:
        return next(self.denoiser.parameters()).dtype

    @torch.no_grad()
    def sample_latents(
        self,
        past_ogm: torch.Tensor,
        static_map: torch.Tensor,
        n_samples: int = 8,
        num_steps: int | None = None,
        generator: torch.Generator | None = None,
        eta: float | None = None,
    ) -> torch.Tensor:
        """DDIM from x_T ~ N(0, I): (B, tau, 64, 64) history -> latents (B * N_s * tau, z, 16, 16).

        With a residual base the sampler generates the residual, and the base b_k is added back
        (:meth:`latents_from_target`) before the latents are returned.

        The initial noise is drawn on the CPU from ``generator`` (so a seed gives the same
        bits on any device); N_s samples of all B histories go through the U-Net in one batch;
        c_t and its projections are computed once and reused at every step. The network runs
        in the module's dtype (float32, or bfloat16 after ``.to(torch.bfloat16)``); the sampler
        arithmetic is always float32.
        """
        run = self._sampling_run(past_ogm, static_map, n_samples, num_steps, generator, eta)
        return run.latents(run.x_T, generator)

    def _sampling_run(self, past_ogm, static_map, n_samples, num_steps, generator, eta, workers=1) -> _SamplingRun:
        """What every sample of one call shares: the sampler, x_T (B * N_s * tau, z, h, w), the
        prepared condition and the residual base."""
        d = self.cfg.diffusion
        sampler = DDIMSampler(d.num_train_timesteps, d.cosine_s, d.eta if eta is None else eta)
        sampler.set_timesteps(num_steps or d.sample_steps)
        b = past_ogm.shape[0]
        shape = self.latent_shape_for(*past_ogm.shape[-2:])
        x = torch.randn((b * n_samples * self.cfg.tau, *shape), generator=generator).to(past_ogm.device)
        dt = self.dtype
        cond = self.condition(past_ogm.to(dt), static_map.to(dt), workers)
        return _SamplingRun(self, sampler, x, self.denoiser.prepare_condition(cond), cond[2], b)

    @torch.no_grad()
    def sample(
        self,
        past_ogm: torch.Tensor,
        static_map: torch.Tensor,
        n_samples: int = 8,
        num_steps: int | None = None,
        generator: torch.Generator | None = None,
        eta: float | None = None,
        workers: int = 1,
    ) -> torch.Tensor:
        """Sampled occupancy probabilities (B, N_s, tau, 64, 64); with one worker all B*N_s*tau
        are denoised and decoded in one batch.

        ``workers`` > 1 splits the N_s samples into that many groups after the shared condition
        is computed, and denoises and decodes the groups in parallel threads, each op on one
        torch thread (on a busy small CPU whole groups in parallel wait less than every small
        convolution split over threads; docs/timings.md). The result is the one-worker result
        (the same x_T, the same arithmetic per sample; bit for bit with groups of two or more
        samples, to float32 rounding with single-sample groups, whose convolutions block
        differently). With DDIM eta > 0 the steps draw fresh noise from ``generator`` in order,
        so such calls run on one worker.
        """
        b = past_ogm.shape[0]
        groups = min(int(workers), n_samples)
        if groups > 1:
            with torch_threads(1):
                run = self._sampling_run(past_ogm, static_map, n_samples, num_steps, generator, eta, groups)
        else:
            run = self._sampling_run(past_ogm, static_map, n_samples, num_steps, generator, eta, 1)
        if groups <= 1 or run.sampler.eta > 0:
            probs = self.decode_latents(run.latents(run.x_T, generator).to(self.dtype))
            return probs.float().reshape(b, n_samples, self.cfg.tau, *probs.shape[-2:])
        x = run.x_T.reshape(b, n_samples, -1, *run.x_T.shape[1:])
        chunks = [c.reshape(-1, *x.shape[3:]) for c in x.tensor_split(groups, dim=1)]

        def group(x_T: torch.Tensor) -> torch.Tensor:
            probs = self.decode_latents(run.latents(x_T, None).to(self.dtype)).float()
            return probs.reshape(b, -1, self.cfg.tau, *probs.shape[-2:])

        with torch_threads(1):
            out = list(_sample_pool(groups).map(_one_thread, [group] * len(chunks), chunks))
        return torch.cat(out, dim=1)

    def num_parameters(self) -> dict[str, int]:
        def count(m: nn.Module) -> int:
            return sum(p.numel() for p in m.parameters())

        return {
            "encoder": count(self.autoencoder.encoder),
            "decoder": count(self.autoencoder.decoder),
            "conditioner": count(self.conditioner),
            "prior": count(self.prior) if self.prior is not None else 0,
            self.cfg.denoiser: count(self.denoiser),
            "total": count(self),
        }


class _SamplingRun:
    """One ``sample`` call's shared state; :meth:`latents` denoises any group of its samples."""

    def __init__(self, model: LatentDiffusionOGM, sampler: DDIMSampler, x_T: torch.Tensor, cond_feats: Any,
                 base: torch.Tensor | None, b: int) -> None:
        self.model, self.sampler, self.x_T, self.cond_feats = model, sampler, x_T, cond_feats
        self.base, self.b = base, b

    def latents(self, x: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        """x_T of a group of samples (B * n * tau, z, h, w; every history's n samples
        contiguous) -> their latents z_{t+k}."""
        m, tau = self.model, self.model.cfg.tau
        n = x.shape[0] // (self.b * tau)
        dt, dev = m.dtype, x.device
        for t in self.sampler.timesteps:
            tb = torch.full((self.b * n,), float(t), device=dev)
            v = m.denoiser(x.to(dt), tb, self.cond_feats)
            x = self.sampler.step(v.float(), t, x, generator=generator).prev_sample
        return m.latents_from_target(x, self.expanded_base(n))

    def expanded_base(self, n: int) -> torch.Tensor | None:
        """The residual base b_k (B * tau, ...) repeated for n samples of each history:
        (B * n * tau, ...) in float32, every history's samples contiguous (None without a base)."""
        if self.base is None:
            return None
        tau, shape = self.model.cfg.tau, self.base.shape[1:]
        return self.base.float().reshape(self.b, 1, tau, *shape).expand(self.b, n, tau, *shape).reshape(-1, *shape)


_POOLS: dict[int, ThreadPoolExecutor] = {}


def _one_thread(fn, *args):
    """``fn(*args)`` in a pool thread, every torch op on this one thread (the thread's own
    OpenMP count, whatever it started with)."""
    torch.set_num_threads(1)
    return fn(*args)


def _sample_pool(workers: int) -> ThreadPoolExecutor:
    """A process-wide pool of ``workers`` threads for :meth:`LatentDiffusionOGM.sample`."""
    if workers not in _POOLS:
        _POOLS[workers] = ThreadPoolExecutor(workers, thread_name_prefix="ldm-sample")
    return _POOLS[workers]
