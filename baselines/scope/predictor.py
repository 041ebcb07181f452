"""``ScopePredictor``: SCOPE, SCOPE++ and SO-SCOPE behind the Predictor interface.

``forecast(history)``: scans -> ``prepare_inputs`` (the past scans aligned to every
constant-velocity frame F^_{t+k}, and for SCOPE++ the static map in each) ->
``triangular_rollout`` (re-aligned autoregressive rollout, N_s samples in one batch) -> mean
over the samples. Step k is expressed in its own frame F^_{t+k}: ``Forecast.frames[k]`` is
that pose, and the shared grid transform brings every step into the current robot frame.

SO-SCOPE is deterministic (one sample whatever ``n_samples`` says; ``Forecast.n_samples`` = 1)
and carries SCOPE's statistical uncertainty estimate: ``Forecast.info["entropy"]`` (tau, H, W),
looked up per cell and step from its predicted probability in the precomputed per-probability
tables shipped with its weights (:mod:`baselines.scope.uncertainty`).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from forte_gym.prediction.base import Forecast, History
from forte_gym.threads import predictor_threads, torch_threads, warn_if_bf16_emulated

from .checkpoint import DEFAULT_WEIGHTS, load_network, to_device
from .inputs import prepare_inputs
from .model import METHODS, ScopeNet, SOScopeNet
from .rollout import triangular_rollout
from .uncertainty import EntropyTable


class ScopePredictor:
    """A SCOPE-family predictor (``method`` "scope", "scope++" or "so-scope").

    weights: .safetensors with its .json beside it (None: the shipped ``baselines/assets`` file)
    tau: forecast steps (<= 10; SCOPE's navigation stack uses 6)
    dtype: "float32" or "bfloat16" (the network only; bf16 is faster on CPUs with AMX)
    keep_samples: also return the N_s individual sample forecasts
    threads: torch CPU threads of the network (None: ``forte_gym.threads.predictor_threads()``)
    net: an already built network (tests); then ``weights`` is not read

    The weights are loaded and checked (finiteness, shapes) here, so bad weights fail at
    construction, never at the first forecast.
    """

    def __init__(self, method: str = "scope", weights: str | Path | None = None, tau: int = 10,
                 device: str = "cpu", dtype: str = "float32", keep_samples: bool = False,
                 threads: int | None = None, net: ScopeNet | SOScopeNet | None = None) -> None:
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        self.name = method
        self.weights = Path(weights) if weights is not None else DEFAULT_WEIGHTS[method]
        self.meta: dict = {}
        if net is None:
            net, self.meta = load_network(self.weights, method)
        if net.cfg.method != method:
            raise ValueError(f"the network is {net.cfg.method!r}, not {method!r}")
        if not 1 <= int(tau) <= net.cfg.seq_len:
            raise ValueError(f"tau must be in 1..{net.cfg.seq_len}, got {tau!r}")
        if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
            raise ValueError(f"threads must be a positive int or None, got {threads!r}")
        if dtype == "bfloat16" and str(device) == "cpu":
            warn_if_bf16_emulated(f"the {method} predictor")
        self.net = to_device(net, device, dtype)
        self.device, self.dtype = torch.device(device), getattr(torch, dtype)
        self.tau, self.keep_samples, self.threads = int(tau), keep_samples, threads
        self.entropy_table = EntropyTable.from_meta(self.meta) if method == "so-scope" else None

    @property
    def history_length(self) -> int:
        """The past scans the network reads (its ConvLSTM's sequence length, as the reference)."""
        return int(self.net.cfg.seq_len)

    @torch.no_grad()
    def forecast_from_inputs(self, aligned: np.ndarray, static: np.ndarray | None = None, n_samples: int = 8,
                             generator: torch.Generator | None = None) -> np.ndarray:
        """Aligned (tau, T_past, H, W) past OGMs [+ (tau, H, W) static maps] -> samples (N_s, tau, H, W)."""
        with torch_threads(self.threads or predictor_threads()):
            x = torch.as_tensor(np.asarray(aligned, np.float32))[None].to(self.device, self.dtype)
            st = None if static is None else torch.as_tensor(np.asarray(static, np.float32))[None].to(self.device, self.dtype)
            return triangular_rollout(self.net, x, n_samples, generator, st)[0].float().cpu().numpy()

    def forecast(self, history: History, n_samples: int = 8, generator: torch.Generator | None = None) -> Forecast:
        t0 = time.perf_counter()
        inputs = prepare_inputs(history, self.tau, self.net.cfg.static_map)
        t1 = time.perf_counter()
        ns = 1 if self.entropy_table is not None else int(n_samples)
        samples = self.forecast_from_inputs(inputs.aligned, inputs.static, ns, generator)
        t2 = time.perf_counter()
        probs = samples.mean(0).astype(np.float32)
        info = {"time_inputs_s": t1 - t0, "time_model_s": t2 - t1, "passes": self.tau * (self.tau + 1) // 2}
        if self.entropy_table is not None:
            info["entropy"] = self.entropy_table.lookup(probs)
        return Forecast(probs=probs, frames=inputs.frames, n_samples=ns,
                        samples=samples.astype(np.float32) if self.keep_samples else None, info=info)


def make_scope_predictor(**kwargs) -> ScopePredictor:
    """Registry factory ``make_predictor("scope", ...)``."""
    return ScopePredictor(method="scope", **kwargs)


def make_scope_plus_plus_predictor(**kwargs) -> ScopePredictor:
    """Registry factory ``make_predictor("scope++", ...)``."""
    return ScopePredictor(method="scope++", **kwargs)


def make_so_scope_predictor(**kwargs) -> ScopePredictor:
    """Registry factory ``make_predictor("so-scope", ...)``."""
    return ScopePredictor(method="so-scope", **kwargs)
