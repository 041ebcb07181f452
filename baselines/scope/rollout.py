"""SCOPE's multi-step forecast: autoregressive, re-aligned per horizon, as a triangular batch.

The published decoder (TempleRAIL ``scope/scripts/decode_demo.py``) predicts horizon T = 1..10
separately: the 10 past scans are aligned to the constant-velocity frame F^_{t+T}, and the
one-step network is rolled T times, each pass reading the last 10 frames of the sliding
window (the oldest dropped, the newest prediction appended) with a fresh ConvLSTM state;
the T-th prediction is step T, in F^_{t+T}. That is 1 + 2 + ... + 10 = 55 passes.

Here every roll step r = 1..tau runs the passes of all horizons T >= r and all N_s samples in
one batch (a triangular batch: horizon T needs only T passes), and two things are shared
without changing the result, since the ConvLSTM restarts from zeros on each window:

* the state after the window's past frames (past scans r-1..9 aligned to F^_{t+T}) does not
  depend on the sample, so it is computed once per (T, r) and carried into the N_s
  per-sample continuations over the r - 1 fed-back predictions;
* at r = 1 the whole window is past, so the encoder's posterior is computed once per
  horizon and only the latent draws differ between samples.

Shapes: ``aligned`` (B, tau, T_past, H, W) with ``aligned[:, k]`` the past OGMs in F^_{t+k+1}
(``prepare_scope_inputs``, or the dataset's ``past_ogm_scope``); ``static`` (B, tau, H, W)
binary static maps in the same frames (SCOPE++ only). Output (B, N_s, tau, H, W), step k in
F^_{t+k+1}.
"""
from __future__ import annotations

from typing import Protocol

import torch

from .model import ConvLSTMCell, ScopeNet, SOScopeNet, reparameterize, run_convlstm


class OneStepNet(Protocol):
    """What the rollout needs of a network: its ConvLSTM cell and the step from the last hidden state."""

    convlstm: ConvLSTMCell

    def next_ogm(self, h: torch.Tensor, static: torch.Tensor | None, n_draws: int,
                 generator: torch.Generator | None) -> torch.Tensor: ...


def next_ogm(net: ScopeNet | SOScopeNet | OneStepNet, h: torch.Tensor, static: torch.Tensor | None,
             n_draws: int, generator: torch.Generator | None) -> torch.Tensor:
    """Last hidden state h (M, C, H, W) [+ static (M, H, W)] -> next OGM (M, n_draws, H, W):
    n_draws latent draws from one posterior (SCOPE/SCOPE++); SO-SCOPE's one output repeated."""
    if isinstance(net, ScopeNet):
        mu, log_sigma = net.latent_posterior(h, static)
        if n_draws > 1:
            mu, log_sigma = (t.repeat_interleave(n_draws, 0) for t in (mu, log_sigma))
        z, _ = reparameterize(mu, log_sigma, generator)
        return net.decode(z).reshape(h.shape[0], n_draws, *h.shape[-2:])
    if isinstance(net, SOScopeNet):
        return net.readout(h)[:, None].expand(-1, n_draws, -1, -1)
    return net.next_ogm(h, static, n_draws, generator)


def expand_state(state: tuple[torch.Tensor, torch.Tensor], n: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Repeat each of the M states n times along the batch: (M, ...) -> (M * n, ...)."""
    return tuple(s.repeat_interleave(n, 0) for s in state)  # type: ignore[return-value]


@torch.no_grad()
def triangular_rollout(
    net: ScopeNet | SOScopeNet | OneStepNet,
    aligned: torch.Tensor,
    n_samples: int = 1,
    generator: torch.Generator | None = None,
    static: torch.Tensor | None = None,
) -> torch.Tensor:
    """Re-aligned autoregressive forecast of ``tau = aligned.shape[1]`` steps (module docstring).

    aligned (B, tau, T_past, H, W) -> (B, n_samples, tau, H, W) probabilities.
    """
    b, tau, t_past, hh, ww = aligned.shape
    if tau > t_past:
        raise ValueError(f"a {tau}-step rollout needs at least {tau} past frames, got {t_past}")
    ns = int(n_samples)
    # fed[:, a, s, j]: the (j + 1)-th prediction of horizon a + 1, sample s
    fed = aligned.new_zeros(b, tau, ns, tau, hh, ww)
    out = aligned.new_zeros(b, ns, tau, hh, ww)
    for r in range(1, tau + 1):
        act = tau - r + 1  # horizons T = r..tau are still rolling
        past = aligned[:, r - 1 :, r - 1 :].reshape(b * act, t_past - r + 1, hh, ww)
        state = run_convlstm(net.convlstm, past)  # shared by the samples
        stat = None if static is None else static[:, r - 1 :].reshape(b * act, hh, ww)
        if r == 1:
            pred = next_ogm(net, state[0], stat, ns, generator)  # (b * act, ns, H, W)
        else:
            state = expand_state(state, ns)
            preds = fed[:, r - 1 :, :, : r - 1].reshape(b * act * ns, r - 1, hh, ww)
            h, _ = run_convlstm(net.convlstm, preds, state)
            stat = None if stat is None else stat.repeat_interleave(ns, 0)
            pred = next_ogm(net, h, stat, 1, generator)
        pred = pred.reshape(b, act, ns, hh, ww)
        out[:, :, r - 1] = pred[:, 0]  # horizon T = r is done
        if r < tau:
            fed[:, r - 1 :, :, r - 1] = pred
    return out
