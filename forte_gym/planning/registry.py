"""Guidance and local planners by name, behind the protocols of ``forte_gym.planning.protocol``.

``make_guidance(name, overrides, robot, dt, tau)`` and ``make_local(name, overrides, robot,
dt, tau, risk_speed_span)`` build a planner from its parameter dataclass. The robot's limits
(radius, speeds, accelerations), the control period ``dt`` and the forecast horizon ``tau``
come from the caller's :class:`~forte_gym.spec.RobotSpec` and time settings, never from the
overrides: ``overrides`` hold only planner-specific knobs (a limit there is a ``ConfigError``).

Registered guidance planners: ``tsr`` (the TSR planner, paper Sec. V), ``astar`` (A* on the
flattened forecast, the w/o-TSR ablation and the SCOPE pipeline's global planner) and
``straight`` (the straight line robot -> goal). Local planners: ``dwa``, ``teb``, ``mppi`` and ``lattice``.
Add one with :func:`register_guidance` / :func:`register_local`: its parameter dataclass is
its own namespace, ``ForteConfig.planners[name]`` (``make_policy("forte-dwa",
local_planner="mine", planners={"mine": {...}})``), validated key by key; a field whose default
is a dataclass (the local planners' ``forecast``,
:class:`~forte_gym.planning.forecast.ForecastReading`) is a nested namespace, validated the same way.

A local planner declares what it reads beyond o_t, the forecast and the guidance in ``reads``
(:data:`~forte_gym.planning.forecast.FORECAST_SAMPLES`: the forecast's individual samples); the
policy builds its predictor and ``PlanContext`` from the declarations of its planners.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, is_dataclass
from typing import Any, NamedTuple

import numpy as np

from forte_gym.config import ConfigError, from_kwargs
from forte_gym.planning.astar import AStarParams, AStarReferencePlanner
from forte_gym.planning.dwa import DWAParams, DWAPlanner
from forte_gym.planning.forecast import FORECAST_SAMPLES
from forte_gym.planning.lattice import LatticeParams, LatticePlanner
from forte_gym.planning.mppi import MPPIParams, MPPIPlanner
from forte_gym.planning.protocol import Guidance, LocalCommand, PlanContext
from forte_gym.planning.teb import TEBParams, TEBPlanner
from forte_gym.planning.tsr import TSRParams, TSRPlanner
from forte_gym.spec import RobotSpec

__all__ = ["make_guidance", "make_local", "check_planner_keys", "check_planner_name", "LIMIT_FIELDS",
           "derived_limits", "register_guidance", "register_local", "planner_names", "local_planner_label",
           "PlannerEntry", "GUIDANCE_PLANNERS", "LOCAL_PLANNERS", "straight_path", "risk_speed_weight",
           "RENAMED_KNOBS", "REMOVED_KNOBS", "upgrade_knobs"]


# ParamsDataclass fields that are the robot's limits, the control period or the forecast horizon:
# filled from the RobotSpec, dt and tau, never given as planner overrides
LIMIT_FIELDS = ("robot_radius", "v_max", "omega_max", "acc_v", "acc_omega", "dt", "tau")


def derived_limits(params_cls: type, robot: RobotSpec, dt: float, tau: int) -> dict[str, Any]:
    """The fields of ``params_cls`` that are the robot's limits, the control period or the
    forecast horizon (``LIMIT_FIELDS``), with their values from ``robot``, ``dt`` and ``tau``."""
    values = {"robot_radius": robot.radius, "v_max": robot.v_max, "omega_max": robot.omega_max,
              "acc_v": robot.acc_v, "acc_omega": robot.acc_omega, "dt": dt, "tau": tau}
    names = {f.name for f in fields(params_cls)}
    return {k: values[k] for k in LIMIT_FIELDS if k in names}


def _check_no_limits(owner: str, overrides: dict[str, Any], params_cls: type) -> None:
    names = {f.name for f in fields(params_cls)}
    given = sorted(set(overrides) & set(LIMIT_FIELDS) & names)
    if given:
        raise ConfigError(f"{owner}: {given} come from the robot's RobotSpec, the control period and the forecast "
                          f"horizon (the env's, or FortePolicy(robot=..., dt=...) / ForteConfig.tau), not from "
                          f"planner overrides")


def _params(params_cls: type, overrides: dict[str, Any], robot: RobotSpec, dt: float, tau: int, owner: str):
    _check_no_limits(owner, overrides, params_cls)
    params = from_kwargs(params_cls, **overrides, **derived_limits(params_cls, robot, dt, tau))
    v_cmd_min = getattr(params, "v_cmd_min", None)
    if v_cmd_min is not None and v_cmd_min < robot.v_min:
        raise ConfigError(f"{owner}: v_cmd_min={v_cmd_min} m/s is below the robot's v_min={robot.v_min} m/s")
    return params


# -- guidance --------------------------------------------------------------------------------

class TSRGuidance:
    """The TSR planner (paper Sec. V); ``Guidance.risk`` is the chosen path's J_risk - eta."""

    def __init__(self, params: TSRParams) -> None:
        self.planner = TSRPlanner(params)

    def reset(self) -> None:
        self.planner.reset()

    def plan(self, ctx: PlanContext) -> Guidance:
        res = self.planner.plan(ctx.o_t, ctx.forecast, ctx.v, ctx.goal, ctx.previous_path)
        J = float(getattr(res, "J_risk", np.nan))
        return Guidance(res.path, J - self.planner.params.eta if np.isfinite(J) else None, res)


class AStarGuidance:
    """A* to the goal on o_t with the forecast flattened in (no risk estimate)."""

    def __init__(self, params: AStarParams) -> None:
        self.planner = AStarReferencePlanner(params)

    def reset(self) -> None:
        self.planner.reset()

    def plan(self, ctx: PlanContext) -> Guidance:
        res = self.planner.plan(ctx.o_t, ctx.forecast, ctx.v, ctx.goal, ctx.previous_path)
        return Guidance(res.path, None, res)


def straight_path(goal: np.ndarray, step: float = 0.1, max_len: float = 6.0) -> np.ndarray:
    """pi_ref: the straight line robot -> goal (robot frame), sampled every ``step`` m, at most
    ``max_len`` m long."""
    d = float(np.hypot(*goal[:2]))
    if d < 1e-6:
        return np.zeros((1, 2))
    L = min(d, max_len)
    s = np.append(np.arange(0.0, L, step), L)
    return s[:, None] * (goal[:2] / d)[None]


@dataclass(frozen=True)
class StraightParams:
    step: float = 0.1  # m, spacing of the path samples
    max_len: float = 6.0  # m, the path stops this far ahead


class StraightGuidance:
    """The straight line to the goal (plain DWA's reference)."""

    def __init__(self, params: StraightParams) -> None:
        self.params = params

    def reset(self) -> None:
        pass

    def plan(self, ctx: PlanContext) -> Guidance:
        return Guidance(straight_path(np.asarray(ctx.goal, dtype=np.float64), self.params.step, self.params.max_len))


# -- local -----------------------------------------------------------------------------------

class DWALocal:
    """DWA on the guidance path. With ``risk_speed_span`` (our extension, see
    ``policies.forte.DEFAULT_RISK_SPEED_SPAN``) a risky guidance path (``Guidance.risk`` > 0)
    makes DWA prefer slow rollouts by r = clip(risk / span, 0, 1). With
    ``DWAParams.chance_alpha`` it reads the forecast's samples (``reads``)."""

    def __init__(self, params: DWAParams, risk_speed_span: float | None = None) -> None:
        self.planner = DWAPlanner(params)
        self.local_grid = params.local_grid
        self.risk_speed_span = risk_speed_span
        self.reads = frozenset({FORECAST_SAMPLES}) if params.chance_alpha is not None else frozenset()

    def reset(self) -> None:
        self.planner.reset()

    def risk_speed(self, guidance: Guidance) -> float:
        """r in [0, 1], the weight of DWA's slow-rollout preference for this guidance."""
        return risk_speed_weight(guidance, self.risk_speed_span)

    def plan(self, ctx: PlanContext, guidance: Guidance) -> LocalCommand:
        forecast, forecast_grid = ctx.local_planner_forecast()
        res = self.planner.plan(ctx.o_t, forecast, guidance.path, ctx.v, ctx.omega, local_map=ctx.local_map,
                                risk_speed=self.risk_speed(guidance), forecast_grid=forecast_grid,
                                forecast_samples=ctx.local_forecast_samples)
        return LocalCommand(res.v, res.omega, res)


def risk_speed_weight(guidance: Guidance, span: float | None) -> float:
    """r = clip(risk / span, 0, 1) of a guidance path (0 without a span or a risk estimate)."""
    if span is None or guidance.risk is None:
        return 0.0
    return float(np.clip(guidance.risk / span, 0.0, 1.0))


class TEBLocal:
    """The TEB-like band on the guidance path, warm-started through ``PlanContext.delta_pose``.
    ``risk_speed_span`` is accepted and not used: the band times its speed on its own."""

    reads: frozenset[str] = frozenset()

    def __init__(self, params: TEBParams, risk_speed_span: float | None = None) -> None:
        self.planner = TEBPlanner(params)
        self.local_grid = params.local_grid

    def reset(self) -> None:
        self.planner.reset()

    def plan(self, ctx: PlanContext, guidance: Guidance) -> LocalCommand:
        forecast, forecast_grid = ctx.local_planner_forecast()
        res = self.planner.plan(ctx.o_t, forecast, guidance.path, ctx.v, ctx.omega, delta_pose=ctx.delta_pose,
                                local_map=ctx.local_map, forecast_grid=forecast_grid)
        return LocalCommand(res.v, res.omega, res)


class _SpaceTimeLocal:
    """A local planner that costs its plans against the local planner's forecast layer by layer
    and reads the goal (MPPI, the lattice search): ``planner.plan(o_t, forecast, path, v, omega,
    local_map=, forecast_grid=, goal=)``. ``risk_speed_span`` is accepted and not used: these
    planners time their speed on the forecast."""

    reads: frozenset[str] = frozenset()

    def __init__(self, planner: Any, local_grid: Any) -> None:
        self.planner = planner
        self.local_grid = local_grid

    def reset(self) -> None:
        self.planner.reset()

    def plan(self, ctx: PlanContext, guidance: Guidance) -> LocalCommand:
        forecast, forecast_grid = ctx.local_planner_forecast()
        res = self.planner.plan(ctx.o_t, forecast, guidance.path, ctx.v, ctx.omega, local_map=ctx.local_map,
                                forecast_grid=forecast_grid, goal=ctx.goal)
        return LocalCommand(res.v, res.omega, res)


class MPPILocal(_SpaceTimeLocal):
    """MPPI on the guidance path (``forte_gym.planning.mppi``); ``seed(s)`` restarts its sampler
    (the FORTE policy seeds it per episode)."""

    def __init__(self, params: MPPIParams, risk_speed_span: float | None = None) -> None:
        super().__init__(MPPIPlanner(params), params.local_grid)

    def seed(self, seed: int) -> None:
        self.planner.seed(seed)


class LatticeLocal(_SpaceTimeLocal):
    """The space-time lattice search on the guidance path (``forte_gym.planning.lattice``);
    deterministic, so it has no ``seed``."""

    def __init__(self, params: LatticeParams, risk_speed_span: float | None = None) -> None:
        super().__init__(LatticePlanner(params), params.local_grid)


# -- registries --------------------------------------------------------------------------------

class PlannerEntry(NamedTuple):
    """One registered planner: its parameter dataclass (the planner's own namespace in
    ``ForteConfig.planners``), its factory and the label a results table shows for it."""

    params_cls: type
    factory: Callable[..., Any]
    label: str


GUIDANCE_PLANNERS: dict[str, PlannerEntry] = {
    "tsr": PlannerEntry(TSRParams, TSRGuidance, "TSR"),
    "astar": PlannerEntry(AStarParams, AStarGuidance, "A*"),
    "straight": PlannerEntry(StraightParams, StraightGuidance, "straight line"),
}
LOCAL_PLANNERS: dict[str, PlannerEntry] = {
    "dwa": PlannerEntry(DWAParams, DWALocal, "DWA"),
    "teb": PlannerEntry(TEBParams, TEBLocal, "TEB-like"),
    "mppi": PlannerEntry(MPPIParams, MPPILocal, "MPPI"),
    "lattice": PlannerEntry(LatticeParams, LatticeLocal, "ST-lattice"),
}


def register_guidance(name: str, params_cls: type, factory: Callable[..., Any], label: str | None = None) -> None:
    """Add a guidance planner: ``factory(params)`` returns a ``GuidancePlanner``; ``params_cls``
    is its parameter dataclass (configured through ``ForteConfig.planners[name]``)."""
    _register(GUIDANCE_PLANNERS, LOCAL_PLANNERS, name, PlannerEntry(params_cls, factory, label or name))


def register_local(name: str, params_cls: type, factory: Callable[..., Any], label: str | None = None) -> None:
    """Add a local planner: ``factory(params, risk_speed_span=...)`` returns a ``LocalPlanner``;
    ``params_cls`` is its parameter dataclass (configured through ``ForteConfig.planners[name]``)."""
    _register(LOCAL_PLANNERS, GUIDANCE_PLANNERS, name, PlannerEntry(params_cls, factory, label or name))


def _register(registry: dict[str, PlannerEntry], other: dict[str, PlannerEntry], name: str,
              entry: PlannerEntry) -> None:
    if name in registry or name in other:
        raise ValueError(f"planner {name!r} is registered already (planner names share one namespace)")
    registry[name] = entry


# knobs renamed so that each name means one thing: (planner, old) -> new (a dotted name is a key
# of a nested namespace). v_min is the robot's reverse limit (RobotSpec); the planners' floors are
# the lowest commanded speed (DWA, TEB) and the floor of TSR's arrival-time speed v_bar. The
# local planners' forecast knobs are one ForecastReading, ``forecast``
_FORECAST_KNOBS = {"forecast_threshold": "forecast.occupied_threshold", "forecast_margin": "forecast.margin",
                   "extrapolate_lag": "forecast.extrapolate_lag",
                   "extrapolate_max_shift": "forecast.extrapolate_max_shift"}
_BEYOND_HORIZON_KNOBS = {"dwa": ("forecast_hold", "forecast_extrapolate"), "mppi": ("beyond_horizon",),
                         "lattice": ("beyond_horizon",)}
RENAMED_KNOBS: dict[tuple[str, str], str] = {
    ("tsr", "v_min"): "v_bar_min", ("dwa", "v_min"): "v_cmd_min", ("teb", "v_min"): "v_cmd_min",
    ("mppi", "v_min"): "v_cmd_min", ("lattice", "v_min"): "v_cmd_min",
    ("teb", "forecast_threshold"): "forecast.occupied_threshold",
    **{(p, k): v for p in ("dwa", "mppi", "lattice") for k, v in _FORECAST_KNOBS.items()},
    **{(p, k): "forecast.beyond_horizon" for p, ks in _BEYOND_HORIZON_KNOBS.items() for k in ks},
}
# knobs of experiments measured and not adopted, removed in 0.2.0: (planner, knob) -> the value
# that gives the behaviour without it (the off value)
REMOVED_KNOBS: dict[tuple[str, str], Any] = {
    ("dwa", "chance_steps"): None, ("dwa", "hard_last_sample"): False, ("dwa", "n_ramp_v"): 0,
    ("dwa", "n_ramp_omega"): 11, ("dwa", "ramp_when"): "blocked", ("dwa", "fallback"): "least_penetration",
    ("teb", "risk_speed_cut"): 0.8, ("teb", "forecast_check_margin"): 0.1,
}


def upgrade_knobs(name: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """Planner ``name``'s namespace ``overrides`` with its renamed knobs (``RENAMED_KNOBS``) under
    today's names, e.g. a run folder's ``{"forecast_hold": True, "forecast_extrapolate": True,
    "forecast_margin": 0.1}`` as ``{"forecast": {"beyond_horizon": "extrapolate", "margin": 0.1}}``.
    Removed knobs are kept as they are."""
    out: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for k, v in overrides.items():
        new = RENAMED_KNOBS.get((name, k))
        if new is None:
            out[k] = v
        elif "." in new:
            outer, inner = new.split(".", 1)
            nested.setdefault(outer, {})[inner] = v
        else:
            out[new] = v
    if name == "dwa" and ("forecast_hold" in overrides or "forecast_extrapolate" in overrides):  # two switches, one mode
        mode = ("extrapolate" if overrides.get("forecast_extrapolate") else "hold") if overrides.get("forecast_hold") \
            else "ignore"
        nested.setdefault("forecast", {})["beyond_horizon"] = mode
    for outer, values in nested.items():
        out[outer] = {**(out.get(outer) or {}), **values}
    return out


def planner_names() -> set[str]:
    """Every registered planner name, guidance and local (one namespace)."""
    return set(GUIDANCE_PLANNERS) | set(LOCAL_PLANNERS)


def local_planner_label(name: str) -> str:
    """The results-table label of local planner ``name`` ("DWA", "TEB-like", ...)."""
    return _lookup(LOCAL_PLANNERS, "local", name).label


def _lookup(registry: dict[str, PlannerEntry], kind: str, name: str) -> PlannerEntry:
    if name not in registry:
        raise ConfigError(f"unknown {kind} planner {name!r}; registered: {sorted(registry)}")
    return registry[name]


def check_planner_name(kind: str, name: str) -> None:
    """Raise ``ConfigError`` for a ``kind`` ("guidance" or "local") planner that is not registered."""
    _lookup(GUIDANCE_PLANNERS if kind == "guidance" else LOCAL_PLANNERS, kind, name)


def check_planner_keys(name: str, overrides: dict[str, Any]) -> None:
    """Raise ``ConfigError`` for an unregistered planner, a knob its parameter dataclass lacks
    (naming a renamed or removed knob as such), a key a nested namespace lacks, or a robot
    limit / control period / horizon among ``overrides`` (values are checked when the planner
    is built with the robot it drives)."""
    entry = GUIDANCE_PLANNERS.get(name) or LOCAL_PLANNERS.get(name)
    if entry is None:
        raise ConfigError(f"planners: unknown planner {name!r}; registered: {sorted(planner_names())}")
    owner = f"planners[{name!r}]"
    known = {f.name: f for f in fields(entry.params_cls)}
    renamed = sorted(k for k in overrides if k not in known and (name, k) in RENAMED_KNOBS)
    if renamed:
        raise ConfigError(f"{owner}: " + ", ".join(_renamed(name, k) for k in renamed))
    removed = sorted(k for k in overrides if k not in known and (name, k) in REMOVED_KNOBS)
    if removed:
        raise ConfigError(f"{owner}: {removed} removed in 0.2.0 (experiments measured and not adopted, "
                          f"docs/navigation.md 'Tried and removed'; their off value is today's behaviour)")
    unknown = sorted(set(overrides) - set(known))
    if unknown:
        raise ConfigError(f"{owner}: unknown key(s) {unknown}; valid: {sorted(known)}")
    for k, value in overrides.items():
        default = known[k].default
        if is_dataclass(default) and isinstance(value, dict):
            inner = {f.name for f in fields(default)}
            if set(value) - inner:
                raise ConfigError(f"{owner}[{k!r}]: unknown key(s) {sorted(set(value) - inner)}; valid: {sorted(inner)}")
    _check_no_limits(owner, overrides, entry.params_cls)


def _renamed(name: str, knob: str) -> str:
    new = RENAMED_KNOBS[name, knob]
    if "." not in new:
        return f"{knob} is now {new}"
    outer, inner = new.split(".", 1)
    hint = " ('ignore' | 'hold' | 'extrapolate')" if inner == "beyond_horizon" else ""
    return f"{knob} is now {new}{hint}: {{{outer!r}: {{{inner!r}: ...}}}}"


def make_guidance(name: str, overrides: dict[str, Any], robot: RobotSpec, dt: float, tau: int):
    """The guidance planner ``name`` with the robot's limits and the planner ``overrides``."""
    params_cls, factory, _ = _lookup(GUIDANCE_PLANNERS, "guidance", name)
    return factory(_params(params_cls, overrides, robot, dt, tau, f"guidance planner {name!r}"))


def make_local(name: str, overrides: dict[str, Any], robot: RobotSpec, dt: float, tau: int,
               risk_speed_span: float | None = None):
    """The local planner ``name`` with the robot's limits and the planner ``overrides``."""
    params_cls, factory, _ = _lookup(LOCAL_PLANNERS, "local", name)
    return factory(_params(params_cls, overrides, robot, dt, tau, f"local planner {name!r}"),
                   risk_speed_span=risk_speed_span)
