"""Validation and calibration statistics of the LDM during training: reconstruction IoU of the
autoencoder, per-step forecast scores against copy-last, and the residual scale."""
from __future__ import annotations

from typing import Any

import numpy as np
import torch

from .data import get_batch
from .model import LatentDiffusionOGM


@torch.no_grad()
def reconstruction_iou(model: LatentDiffusionOGM, ds: Any, indices: np.ndarray, device: torch.device, batch: int = 32) -> float:
    """Dataset-level IoU (threshold 0.5) of D(E(o)) on the future OGMs of ``indices``."""
    inter = union = 0.0
    model.eval()
    for lo in range(0, len(indices), batch):
        b = get_batch(ds, indices[lo : lo + batch])
        o = b["future_ogm"].to(device)
        n, t, h, w = o.shape
        x = o.reshape(n * t, 1, h, w)
        rec = model.autoencoder.decode(model.autoencoder.encode(x).mode()) > 0.5
        tgt = x > 0.5
        inter += float((rec & tgt).sum())
        union += float((rec | tgt).sum())
    return inter / max(union, 1.0)


@torch.no_grad()
def forecast_scores(
    model: LatentDiffusionOGM, ds: Any, indices: np.ndarray, device: torch.device, n_samples: int = 4,
    num_steps: int | None = None, seed: int = 0, batch: int = 16, thresholds: tuple[float, ...] = (0.5, 0.2),
) -> dict[str, np.ndarray]:
    """Validation scores of the sample-mean forecast on ``indices``, per step: dataset IoU at
    thresholds[0] (``iou``) and of copy-last (``copy_iou``), and the motion scores
    (``forte_gym.metrics.prediction.motion_scores``) at each threshold (``new_recall@0.2`` ...)."""
    from forte_gym.metrics.prediction import motion_counts, motion_scores

    tau = model.cfg.tau
    acc = np.zeros((2, 2, tau))  # (model|copy, inter|union, step)
    mc = {t: np.zeros((5, tau)) for t in thresholds}
    g = torch.Generator().manual_seed(seed)
    model.eval()
    for lo in range(0, len(indices), batch):
        b = get_batch(ds, indices[lo : lo + batch])
        past, static, fut = (b[k].to(device) for k in ("past_ogm", "static_map", "future_ogm"))
        probs = model.sample(past, static, n_samples, num_steps, g).mean(1)
        tgt = fut > 0.5
        for j, pred in enumerate((probs > thresholds[0], (past[:, -1:] > 0.5).expand_as(tgt))):
            acc[j, 0] += (pred & tgt).sum(dim=(0, 2, 3)).cpu().numpy()
            acc[j, 1] += (pred | tgt).sum(dim=(0, 2, 3)).cpu().numpy()
        p_np, f_np, last = probs.cpu().numpy(), fut.cpu().numpy(), past[:, -1:].cpu().numpy()
        for t in thresholds:
            mc[t] += motion_counts(p_np, f_np, last, t).sum(1)
    iou = acc[:, 0] / np.maximum(acc[:, 1], 1)
    out = {"iou": iou[0], "copy_iou": iou[1]}
    for t in thresholds:
        out.update({f"{k}@{t:g}": v for k, v in motion_scores(mc[t]).items()})
    return out


def forecast_iou(
    model: LatentDiffusionOGM, ds: Any, indices: np.ndarray, device: torch.device, n_samples: int = 4,
    num_steps: int | None = None, seed: int = 0, batch: int = 16, threshold: float = 0.5,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-step dataset IoU of the sample-mean forecast and of copy-last on ``indices``."""
    r = forecast_scores(model, ds, indices, device, n_samples, num_steps, seed, batch, (threshold,))
    return r["iou"], r["copy_iou"]


@torch.no_grad()
def residual_scale(model: LatentDiffusionOGM, ds: Any, seed: int, n_windows: int = 256, batch: int = 32) -> float:
    """1 / std of the residual z_{t+k} - b_k over ``n_windows`` training windows (unit-variance target)."""
    rs = np.random.default_rng(seed + 7)
    idx = np.sort(rs.choice(len(ds), min(n_windows, len(ds)), replace=False))
    dev = next(model.parameters()).device
    res = []
    for lo in range(0, len(idx), batch):
        b = get_batch(ds, idx[lo : lo + batch])
        past, static, fut = (b[k].to(dev) for k in ("past_ogm", "static_map", "future_ogm"))
        base = model.residual_base(past, static)
        res.append((model.encode_latents(fut) - base).flatten().cpu())
    return float(1.0 / torch.cat(res).std().clamp_min(1e-6))

