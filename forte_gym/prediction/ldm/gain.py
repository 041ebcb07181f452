"""Per-step residual gains g_k of a residual-parameterized LDM, read off validation windows.

The shipped denoisers generate the residual r_k = (z_{t+k} - b_k) * residual_scale of the
future latents over a no-learning base b_k (cv-track's forecast), and a sample is
z_k = b_k + r_k / residual_scale. At small k the base is already close to the truth: a walker
moves a few cells in 0.1-0.3 s and cv-track moves it there; a sampled residual then mostly
blurs the edges (along drives the LDM's IoU at k = 1 was below cv-track's and copy-last's,
docs/prediction.md). ``LDMPredictor(residual_gain=)`` scales the residual per step,
z_k = b_k + g_k r_k / residual_scale, and this module picks the g_k (a shrinkage toward the
base, our extension; not in the paper):

    g_k = argmax_{g in candidates} IoU_k(g)

where IoU_k(g) is the dataset IoU at ``threshold`` of the planners' aggregate of the N_s
samples at step k (``aggregate``, e.g. "fraction": what DWA's chance constraint counts) against
the recorded future, over validation windows the model was not trained on; ties go to the
larger g (the model's own). The samples are drawn once per window and z_k is linear in g, so
every candidate decodes the same generated residual (no candidate is favoured by other noise).

``forte-gym fit-residual-gain`` runs it on a collected dataset's val split and writes the
gains with the per-candidate scores.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .data import get_batch
from .model import LatentDiffusionOGM

DEFAULT_CANDIDATES = (0.0, 0.25, 0.5, 0.75, 1.0)


@dataclass
class GainFit:
    """The fit: ``gains`` (tau,), the chosen g_k; ``iou`` and ``brier`` (n_candidates, tau), the
    score of every candidate at every step; ``candidates``; ``windows``: how many were scored."""

    candidates: tuple[float, ...]
    iou: np.ndarray
    brier: np.ndarray
    gains: np.ndarray
    windows: int
    threshold: float
    aggregate: str

    def to_json(self) -> dict:
        return {
            "residual_gain": [float(g) for g in self.gains],
            "candidates": [float(c) for c in self.candidates],
            "iou": np.round(self.iou, 5).tolist(),
            "brier": np.round(self.brier, 6).tolist(),
            "windows": int(self.windows),
            "threshold": float(self.threshold),
            "aggregate": self.aggregate,
        }


def aggregate_samples(samples: torch.Tensor, aggregate: str) -> torch.Tensor:
    """(B, N_s, ...) sample forecasts -> (B, ...) per ``aggregate`` (``LDMPredictor``'s names)."""
    from .predictor import parse_aggregate, pool_samples

    return pool_samples(samples, parse_aggregate(aggregate), 1)


def choose_gains(iou: np.ndarray, candidates: tuple[float, ...]) -> np.ndarray:
    """Per step k (columns of ``iou``, (n_candidates, tau)) the candidate of highest IoU; ties
    (to 1e-9) go to the larger candidate."""
    cand = np.asarray(candidates, dtype=np.float64)
    order = np.argsort(-cand, kind="stable")  # largest g first, so argmax keeps it on a tie
    scores = np.round(np.asarray(iou, dtype=np.float64)[order], 9)
    return cand[order][np.argmax(scores, axis=0)]


@torch.no_grad()
def fit_residual_gain(
    model: LatentDiffusionOGM, ds, indices: np.ndarray, candidates: tuple[float, ...] = DEFAULT_CANDIDATES,
    n_samples: int = 8, num_steps: int | None = None, seed: int = 0, batch: int = 8, threshold: float = 0.5,
    aggregate: str = "fraction",
) -> GainFit:
    """Score every candidate gain at every step on the windows ``indices`` of ``ds`` and pick
    g_k (module docstring). The model must have a residual base."""
    if model.cfg.diffusion.residual == "none":
        raise ValueError("fit_residual_gain: the model generates the latents themselves (diffusion.residual = 'none')")
    tau = model.cfg.tau
    cand = tuple(float(c) for c in candidates)
    inter = np.zeros((len(cand), tau))
    union = np.zeros((len(cand), tau))
    sq = np.zeros((len(cand), tau))
    cells = 0
    g = torch.Generator().manual_seed(seed)
    model.eval()
    for lo in range(0, len(indices), batch):
        b = get_batch(ds, indices[lo : lo + batch])
        past, static, fut = (b[k] for k in ("past_ogm", "static_map", "future_ogm"))
        nb = past.shape[0]
        run = model._sampling_run(past.to(model.dtype), static.to(model.dtype), n_samples, num_steps, g, None)
        z1 = run.latents(run.x_T, g)  # g_k = 1: b_k + r_k / residual_scale, (B * N_s * tau, z, h, w)
        base = run.expanded_base(n_samples)
        tgt = fut > 0.5
        cells += tgt[:, 0].numel()
        for i, gk in enumerate(cand):
            z = base + gk * (z1 - base)
            probs = model.decode_latents(z.to(model.dtype)).float().reshape(nb, n_samples, tau, *fut.shape[-2:])
            agg = aggregate_samples(probs, aggregate)
            pred = agg >= threshold
            inter[i] += (pred & tgt).sum(dim=(0, 2, 3)).numpy()
            union[i] += (pred | tgt).sum(dim=(0, 2, 3)).numpy()
            sq[i] += ((agg - tgt.float()) ** 2).sum(dim=(0, 2, 3)).numpy()
    iou = inter / np.maximum(union, 1.0)
    return GainFit(cand, iou, sq / max(cells, 1), choose_gains(iou, cand), len(indices), threshold, aggregate)
