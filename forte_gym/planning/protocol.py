"""One protocol for guidance planners and one for local planners (what a navigation pipeline plugs).

A cycle of a planner-as-policy (FORTE, the SCOPE pipeline, plain DWA) is::

    ctx = PlanContext(o_t, forecast, goal, v, omega, previous_path, delta_pose, local_map)
    guidance = guidance_planner.plan(ctx)          # TSR | A* | straight line -> Guidance
    command = local_planner.plan(ctx, guidance)     # DWA | TEB-like -> LocalCommand (v, omega)

Everything is in the robot frame of the current cycle (x forward, y left, m). Planners are
built by name from ``forte_gym.planning.registry`` with the robot's limits
(:class:`forte_gym.spec.RobotSpec`), the control period and the forecast horizon, so a new
planner plugs in there without touching a policy.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from forte_gym.mapping.grid import GridSpec

__all__ = ["PlanContext", "Guidance", "LocalCommand", "GuidancePlanner", "LocalPlanner"]


@dataclass(frozen=True)
class PlanContext:
    """What every planner of one cycle sees (robot frame of this cycle).

    o_t: (H, W) current OGM from the scan (1 = an endpoint), on the forward grid
    forecast: (tau, H, W) forecast probabilities o~_{t+1:t+tau} (``Forecast.probs``: the predictor's
        per-cell aggregate of its samples, in FORTE by default their per-cell max), or
        None without a predictor
    goal: (2,) goal position in m
    v, omega: measured velocity (m/s, rad/s)
    previous_path: (n, 2) the last cycle's guidance path brought into this frame, or None
    delta_pose: (3,) motion (dx, dy, dyaw) since the last cycle in the last cycle's frame, or None
    local_map: (H', W') robot-centred OGM on the local planner's ``local_grid``, or None
    local_forecast: (tau, H'', W'') the same forecast on a grid that also covers the robot's sides
        and rear (``local_forecast_grid``, e.g. :data:`~forte_gym.mapping.grid.WIDE_GRID`) for
        the local planner, or None (the local planner reads ``forecast``); ``forecast`` is then
        its forward sub-block
    local_forecast_grid: the geometry of ``local_forecast``
    local_forecast_samples: (N_s, tau, H'', W'') the predictor's individual samples that the local
        planner's forecast aggregates, on its grid and in this frame, or None (a deterministic
        predictor, or no planner declares ``FORECAST_SAMPLES`` in its ``reads``)
    """

    o_t: np.ndarray
    forecast: np.ndarray | None
    goal: np.ndarray
    v: float
    omega: float
    previous_path: np.ndarray | None = None
    delta_pose: np.ndarray | None = None
    local_map: np.ndarray | None = None
    local_forecast: np.ndarray | None = None
    local_forecast_grid: GridSpec | None = None
    local_forecast_samples: np.ndarray | None = None

    def local_planner_forecast(self) -> tuple[np.ndarray | None, GridSpec | None]:
        """(forecast, its grid) the local planner checks: ``local_forecast`` when given, else
        ``forecast`` (grid None: the planner's own forward grid)."""
        if self.local_forecast is not None:
            return self.local_forecast, self.local_forecast_grid
        return self.forecast, None


@dataclass
class Guidance:
    """A guidance planner's answer: the path to follow and the risk it carries.

    path: (n, 2) m, robot frame, starting at the robot
    risk: how far the path's spatiotemporal risk exceeds the planner's threshold
        (TSR: J_risk - eta; may be negative), or None where the planner has no risk estimate
    result: the planner's own result (``TSRResult``, ``AStarResult``) for drawing and analysis
    """

    path: np.ndarray
    risk: float | None = None
    result: Any = None


@dataclass
class LocalCommand:
    """A local planner's answer: the command and the planner's own result (``DWAResult``, ...)."""

    v: float  # m/s
    omega: float  # rad/s
    result: Any = None


@runtime_checkable
class GuidancePlanner(Protocol):
    """Turns the context into a guidance path (``reset()`` at every episode start)."""

    def reset(self) -> None:
        ...

    def plan(self, ctx: PlanContext) -> Guidance:
        ...


@runtime_checkable
class LocalPlanner(Protocol):
    """Follows a guidance path under the robot's dynamics. ``local_grid`` is the geometry of the
    ``PlanContext.local_map`` it reads (None: it does not read one). Optionally ``reads``: what
    else it reads (:data:`~forte_gym.planning.forecast.FORECAST_SAMPLES`); the policy builds
    only what its planners declare (none without the attribute)."""

    local_grid: GridSpec | None

    def reset(self) -> None:
        ...

    def plan(self, ctx: PlanContext, guidance: Guidance) -> LocalCommand:
        ...
