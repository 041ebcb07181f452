"""A fixed-horizon forecast continued past its horizon by a second predictor.

A trained model forecasts the horizon it was trained for (the shipped LDM: tau = 10 layers,
1 s); the space-time local planners read 2 s and more (``ForteConfig.tau = 20``). Holding the
last layer (``horizon_extension="hold"``) freezes every walker at 1 s. ``HorizonExtended``
instead takes layers ``base.tau .. tau - 1`` from another predictor's forecast of the same
history (``horizon_extension="cv-track"``: the no-learning tracker the shipped LDM diffuses its
residual over, so beyond 1 s the forecast is that residual's own base). Our extension; the
paper's LDM forecasts its own horizon only.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
import torch

from forte_gym.prediction.base import Forecast, History


class HorizonExtended:
    """``base``'s forecast, layers ``base.tau .. tau - 1`` taken from ``extension``'s.

    Both must express their layers on the same grid; ``extension`` must forecast at least
    ``tau`` layers. The frames of the added layers are ``extension``'s. Individual samples
    (``Forecast.samples``) get the extension's deterministic layers appended.
    """

    def __init__(self, base: Any, extension: Any, tau: int) -> None:
        if int(extension.tau) < tau:
            raise ValueError(f"the extension forecasts {extension.tau} layers, fewer than tau={tau}")
        if int(base.tau) >= tau:
            raise ValueError(f"the base already forecasts {base.tau} >= tau={tau} layers; no extension needed")
        self.base, self.extension, self.tau = base, extension, int(tau)
        self.name = f"{base.name}+{extension.name}"

    @property
    def history_length(self) -> int | None:
        return getattr(self.base, "history_length", None)

    def attach_env(self, env: Any) -> None:
        for p in (self.base, self.extension):
            if hasattr(p, "attach_env"):
                p.attach_env(env)

    def forecast(self, history: History, n_samples: int = 8, generator: torch.Generator | None = None) -> Forecast:
        fb = self.base.forecast(history, n_samples=n_samples, generator=generator)
        t0 = time.perf_counter()
        fe = self.extension.forecast(history, n_samples=1)
        k0 = len(fb.probs)
        tail = np.asarray(fe.probs[k0 : self.tau], dtype=np.float32)
        if tail.shape[1:] != fb.probs.shape[1:]:
            raise ValueError(f"extension layers {tail.shape[1:]} differ from the base's {fb.probs.shape[1:]}")
        samples = None
        if fb.samples is not None:
            rep = np.broadcast_to(tail, (len(fb.samples), *tail.shape))
            samples = np.concatenate([fb.samples, rep], axis=1)
        info = {**fb.info, "time_extension_s": time.perf_counter() - t0, "extended_from": k0}
        return dataclasses.replace(
            fb, probs=np.concatenate([fb.probs, tail], axis=0),
            frames=np.concatenate([np.asarray(fb.frames), np.asarray(fe.frames)[k0 : self.tau]], axis=0),
            samples=samples, info=info,
        )
