"""The SCOPE navigation pipeline: OGM prediction -> A* to the goal -> DWA (Xie & Dames, SCOPE).

The paper (Sec. VI-B): "Following SCOPE, the SCOPE-based methods used a conventional
hierarchical planning pipeline in which an A* planner generated a path to the navigation goal
and a local planner followed it." One policy with the predictor as a parameter gives the
SCOPE, SCOPE++ and SO-SCOPE rows. It is the planner-as-policy of ``policies.forte`` with the
same A* and DWA code (``forte_gym.planning.registry``: guidance ``astar``, local ``dwa``):

- A*: the current OGM with the forecast flattened in (cells with p >= 0.5 over any step
  block), inflated by the robot radius, with the Nav2-style clearance cost near obstacles
  (SCOPE's stack turns predicted cells into Gaussian proxemic costs in its costmaps; the
  clearance cost plays that part here, and SO-SCOPE's uncertain cells are not added);
- DWA with a 1 s simulation (10 steps of 0.1 s), rollouts checked against the time-matched
  forecast layer, on the robot-centred local costmap like every method here; no TSR, no
  risk-aware speed, none of FORTE's DWA extensions.

``n_samples`` / ``horizon``: the paper ran every predictor with 8 samples over 10 steps; SCOPE's
own stack runs SO-SCOPE with 1 sample over 6 steps at 10 Hz. ``forecast_every``: a new forecast
every so many 0.1 s control cycles, the last one aged in between (``ForteConfig.forecast_every``):
the rate a predictor that cannot keep 10 Hz on this CPU runs at (``REALTIME_SCOPE``).
"""
from __future__ import annotations

from typing import Any

__all__ = ["SCOPE_DWA", "REALTIME_SCOPE", "make_scope_pipeline", "realtime_dtype"]

SCOPE_DWA: dict[str, Any] = {"n_steps": 10, "use_forecast": True}  # 1 s rollouts against the forecast

# SCOPE's stack setting (1 sample, 6 steps) at the rate one core of this 2-core Xeon sustains:
# bfloat16 (AMX; the same IoU as float32 to 0.002 on 30 test windows), 0.60 s per SCOPE forecast
# and 0.48 s per SO-SCOPE one on one thread (idle machine), so a new forecast every 6 cycles
# (0.6 s, 1.7 Hz), which its 6 steps still cover. At 10 Hz one 20-seed row would take ~6 h here.
# "dtype": "auto" is bfloat16 where the CPU runs it natively and float32 where torch would
# emulate it (``realtime_dtype``; an AMD EPYC without AVX512-BF16 takes minutes a forecast in
# emulated bf16, 1.9 s in float32); the resolved dtype is what the run's config.json records.
REALTIME_SCOPE: dict[str, Any] = {"n_samples": 1, "horizon": 6, "forecast_every": 6, "dtype": "auto"}


def realtime_dtype(dtype: str = "auto") -> str:
    """``dtype``, with "auto" resolved to "bfloat16" on CPUs with native bf16, else "float32"."""
    if dtype != "auto":
        return dtype
    from forte_gym.threads import cpu_bf16_supported

    return "bfloat16" if cpu_bf16_supported() else "float32"


def make_scope_pipeline(predictor: str = "scope", n_samples: int = 8, horizon: int = 10, seed: int = 0,
                        name: str | None = None, forecast_every: int = 1, **predictor_kwargs: Any):
    """A ``policies.FortePolicy`` running ``predictor`` -> A* -> DWA (see the module docstring)."""
    from policies.forte import ForteConfig, FortePolicy

    cfg = ForteConfig(predictor=predictor, guidance="astar", local_planner="dwa", n_samples=n_samples, tau=horizon,
                      forecast_every=forecast_every, risk_speed_span=None, planners={"dwa": dict(SCOPE_DWA)},
                      predictor_kwargs=dict(predictor_kwargs), seed=seed)
    return FortePolicy(cfg, name=name or predictor)
