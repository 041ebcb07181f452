"""FORTE as a stable-baselines3-style policy (paper Sec. IV-V).

Per control step and per batch index::

    HistoryBuffer.push(scan, pose, velocity)
      -> predictor.forecast(history, N_s)          # FORTE frame F^_{t+1} (scan alignment inside)
      -> transform_grids(..., current pose)        # o~_{t+1:t+tau} in the current robot frame
      -> PlanContext(o_t, forecast, goal, ...)     # forte_gym.planning.protocol
      -> guidance.plan(ctx): TSR | A* on the flattened forecast | straight line to the goal
      -> local.plan(ctx, guidance): DWA | TEB-like # (v, omega) in m/s, rad/s

Planners and predictors come from registries by name (``forte_gym.planning.registry``,
``forte_gym.prediction.base.PREDICTOR_REGISTRY``). The robot's limits, the LiDAR geometry and
the control period are taken once, from the env the policy is attached to or given
(``FortePolicy(robot=..., sensor=..., dt=...)``); every planner's limits, the history and the
OGMs derive from them. The policy reads only ``scan``, ``pose``, ``velocity`` and ``goal``
from the observation; ``humans`` / ``humans_mask`` are never touched. The previous guidance
path is carried across cycles in the odometry frame and brought into the current robot frame
each cycle.
"""
from __future__ import annotations

import dataclasses
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from forte_gym.config import ConfigError, from_kwargs
from forte_gym.geometry import inverse_transform_points, se2_relative, transform_points
from forte_gym.mapping.grid import DEFAULT_GRID, WIDE_GRID, GridSpec, sub_grid_slices
from forte_gym.mapping.history import HistoryBuffer
from forte_gym.mapping.ogm import points_to_ogm, scan_to_points
from forte_gym.mapping.transform import transform_grids
from forte_gym.planning.forecast import FORECAST_SAMPLES
from forte_gym.planning.protocol import PlanContext
from forte_gym.planning.registry import (
    check_planner_keys,
    check_planner_name,
    make_guidance,
    make_local,
)
from forte_gym.prediction.base import Forecast
from forte_gym.spec import CONTROL_DT, DEFAULT_ROBOT, DEFAULT_SENSOR, RobotSpec, SensorSpec
from policies.observation import check_finite

__all__ = ["ForteConfig", "FortePolicy", "StepRecord", "resolve_default_predictor", "STAGES", "FORTE_PLANNERS",
           "FORTE_CHANCE_ALPHA",
           "fit_horizon", "aged_forecast"]

STAGES = ("prediction", "transform", "guidance", "local_planner", "total")
OBS_KEYS = ("scan", "pose", "velocity", "goal")  # the only keys the policy reads

# TSR settings of the FORTE variants (TSRParams documents each knob):
# d_g: the goal-line distance. The paper's rule d_g = v_max * tau * dt gives 0.5 m for a 0.5 m/s
#   robot, about three robot radii ahead, where the candidate paths barely diverge around a
#   pedestrian; a head-on pedestrian closing at ~1.5 m/s must enter the goal-line region
#   ~1.5 s before contact for its topology class to exist, hence 2.5 m (tsr={"d_g": None}: the rule).
# risk_inflation: J_risk reads the forecast max-filtered over the robot's footprint plus a
#   margin (0.35 m), since a LiDAR-style forecast marks only thin arcs a path slips between;
# representative="min_risk": a class is scored by its least risky member;
# shortcut_paths: candidate grid paths are string-pulled (line of sight on inflated o_t).
DEFAULT_D_G = 2.5  # m
FORTE_TSR: dict[str, Any] = {"d_g": DEFAULT_D_G, "risk_inflation": 0.35, "representative": "min_risk",
                             "shortcut_paths": True}
# DWA's chance constraint (our extension): with a sampling predictor DWA checks each rollout
# against each of the N_s samples and admits it when it meets at most this fraction of them
# (DWAParams.chance_alpha; 2 of 8, set before any run). A predictor without samples (cv-track,
# the oracle) is unaffected. None: the per-cell aggregate's check alone (docs/navigation.md,
# "The samples as hypotheses").
FORTE_CHANCE_ALPHA = 0.25
# DWA settings of the FORTE variants: forecast inflated by robot radius + 0.1 m, a
# time-matched forecast-clearance cost, 2 s rollouts whose steps past the 1 s forecast meet
# the forecast's own cell-wise motion continued (forecast.beyond_horizon="extrapolate"), and the
# samples read as hypotheses (chance_alpha).
FORTE_DWA: dict[str, Any] = {"forecast": {"beyond_horizon": "extrapolate", "margin": 0.1},
                             "w_forecast_clearance": 0.5, "n_steps": 20, "chance_alpha": FORTE_CHANCE_ALPHA}
# The planner namespaces of a default ForteConfig (ForteConfig.planners)
FORTE_PLANNERS: dict[str, dict[str, Any]] = {"tsr": FORTE_TSR, "dwa": FORTE_DWA}

# Risk-aware speed (our extension of the paper's pipeline): TSR scores the chosen path's risk
# J_risk but the paper's DWA drives at whatever speed its own cost prefers, so in a doorway the
# robot drives up to the door while the stream comes through. With
# r = clip((J_risk - eta) / span, 0, 1) DWA prefers slower rollouts on a risky path; the span
# is docs/navigation.md's measured choice.
DEFAULT_RISK_SPEED_SPAN = 10.0

# How the N_s forecast samples of a sampling predictor (the LDM, VDT) become the one forecast the
# planners read (our choice; the paper averages them, "mean", still available): the per-cell
# max marks a cell that any sample puts a walker in, so DWA's 0.5 threshold sees the motion
# that the mean spreads thin (docs/navigation.md has the comparison).
FORTE_SAMPLE_AGGREGATE = "max"

# The grid the forecast is made on (ForteConfig.forecast_grid). "forward" is the paper's (and
# OGM-Turtlebot2's) 6.4 m x 6.4 m grid ahead of the robot; "wide" (our extension) also covers
# the robot's sides and the rear-side sectors its 270 deg LiDAR sees, so a walker closing from
# beside or behind is in the forecast the local planner checks. TSR still plans on the forward
# sub-block. Only predictors that take the grid (PredictorEntry.consumes "grid") can make it.
FORECAST_GRIDS: dict[str, GridSpec] = {"forward": DEFAULT_GRID, "wide": WIDE_GRID}
# ForteConfig.horizon_extension: what the planners read beyond a predictor's own horizon
HORIZON_EXTENSIONS = ("none", "hold", "cv-track")
# ForteConfig fields of experiments measured and not adopted, removed in 0.2.0 (each was off by
# default: the residual base among the samples, DWA behind the TEB-like band, the band's
# risk-aware speed)
REMOVED_CONFIG_FIELDS = ("sample_base", "teb_fallback", "teb_risk_speed")


def resolve_default_predictor(warn: bool = True) -> str:
    """"ldm-occ" (the LDM fine-tuned to keep the walkers) when its shipped weights exist, else
    "ldm" (the LDM the paper's recipe trains), else "copy-last" (warned unless ``warn`` is false).
    With FORTE's chance-constrained DWA, ldm-occ is the measured best of the three
    (docs/navigation.md, "The samples as hypotheses")."""
    from forte_gym.prediction.ldm.checkpoint import DEFAULT_WEIGHTS
    from forte_gym.prediction.ldm.predictor import OCCUPANCY_WEIGHTS

    for name, weights in (("ldm-occ", OCCUPANCY_WEIGHTS), ("ldm", DEFAULT_WEIGHTS)):
        if weights.exists() and weights.with_suffix(".json").exists():
            return name
    if warn:
        warnings.warn("LDM weights not found in forte_gym/assets/; FORTE falls back to the copy-last predictor",
                      stacklevel=3)
    return "copy-last"


@dataclass(frozen=True)
class ForteConfig:
    """One FORTE configuration (a named variant is one of these; see ``policies.make_policy``).

    predictor: "default" (ldm-occ, else ldm, whichever weights exist first, else copy-last;
        ``resolve_default_predictor``), "none" (no forecast:
        planners see o_t only) or any registered predictor
        (``forte_gym.prediction.base.available_predictors()``: ldm, vdt, copy-last, oracle,
        cv-flow, cv-track, the SCOPE family, ...)
    guidance: a registered guidance planner: "tsr" (the TSR planner), "astar" (A* to the goal
        on the flattened forecast, the w/o-TSR ablation) or "straight" (the straight line)
    local_planner: a registered local planner ("dwa", "teb", "mppi", ...)
    n_samples: N_s, stochastic forecast samples per cycle
    sample_aggregate: how a sampling predictor's N_s samples become the planners' forecast
        (it reaches the predictors whose entry consumes "aggregate"): "max" (default, see
        FORTE_SAMPLE_AGGREGATE), "mean" (the paper) or "q<percent>"
    risk_speed_span: with DWA, the guidance path's J_risk above eta scales DWA's preference
        for slow rollouts by r = clip((J_risk - eta) / span, 0, 1)
        (``DWAPlanner.plan(risk_speed=r)``); None: off (the paper's pipeline). Our extension,
        not in the paper: see DEFAULT_RISK_SPEED_SPAN
    local_costmap: the local planner checks static collisions and clearance on a robot-centred
        grid of the current scan (its ``local_grid``, the LiDAR's full 270 deg) instead of the
        forward OGM o_t, like Nav2's local costmap; the forecast stays on its own grid
    tau: the planning horizon in control periods: the forecast layers every planner reads, and
        the predictor's horizon for predictors that take it (entry consumes "tau")
    horizon_extension: a predictor with a fixed horizon shorter than ``tau`` (a trained model)
        is refused at construction ("none", a ``ConfigError``), its last layer is held up to
        ``tau`` ("hold"), or the layers past its horizon come from cv-track's forecast of the same
        history on the same grid ("cv-track", ``forte_gym.prediction.extend.HorizonExtended``;
        our extension); a longer one is cut to ``tau``
    forecast_every: a new forecast every so many control cycles (1: every cycle, the paper's).
        In between, the planners read the last forecast aged by the cycles since it was made
        (:func:`aged_forecast`: its first layers dropped, the last held), as on a robot whose
        predictor runs slower than its controller; our extension, for predictors this CPU cannot
        run at 10 Hz (the SCOPE rows), with the rate stated wherever it is used
    forecast_grid: "forward" (the paper's grid ahead of the robot) or "wide" (our extension:
        ``WIDE_GRID``, which also covers the sides and rear; the local planner checks the whole
        of it, TSR its forward sub-block); "wide" needs a predictor that consumes "grid"
    forecast_calibration: path of a ``forte_gym.metrics.calibration.Calibrator`` JSON (fitted by
        ``forecast-closed-loop --fit-calibration``) applied to every forecast layer before the
        planners read it; "" (the default, the paper's): the predictor's probabilities as they are
    planners: each planner's own parameter namespace, planner name -> overrides of its
        parameter dataclass (strict keys; planner-specific knobs only: the robot's limits, the
        control period and tau come from the robot spec, the env and ``tau``), as nav2's
        per-plugin namespaces. A planner without an entry runs on its dataclass defaults.
        ``make_policy`` merges given namespaces into the variant's (and accepts a planner
        name as a keyword: ``dwa={"n_steps": 30}``)
    predictor_kwargs: extra kwargs of the predictor factory (not the settings above that the
        policy hands it: ``tau``, ``grid``, ``aggregate``, ``keep_samples``)
    seed: seed of the per-index torch generators (forecast sampling)
    """

    predictor: str = "default"
    guidance: str = "tsr"
    local_planner: str = "dwa"
    n_samples: int = 8
    sample_aggregate: str = FORTE_SAMPLE_AGGREGATE
    local_costmap: bool = True
    risk_speed_span: float | None = DEFAULT_RISK_SPEED_SPAN
    tau: int = 10  # planning horizon (forecast layers)
    horizon_extension: str = "none"
    forecast_every: int = 1  # control cycles per forecast
    forecast_grid: str = "forward"
    forecast_calibration: str = ""
    planners: dict[str, dict[str, Any]] = field(
        default_factory=lambda: {k: dict(v) for k, v in FORTE_PLANNERS.items()})
    predictor_kwargs: dict[str, Any] = field(default_factory=dict)
    seed: int = 0

    def __post_init__(self) -> None:
        from forte_gym.prediction.base import CONSUMABLE, available_predictors

        predictors = available_predictors()
        if self.predictor not in ("default", "none") and self.predictor not in predictors:
            raise ConfigError(f"unknown predictor {self.predictor!r}; registered: "
                              f"{sorted(predictors) + ['default', 'none']}")
        if isinstance(self.tau, bool) or not isinstance(self.tau, int) or self.tau < 1:
            raise ConfigError(f"tau must be an int >= 1, got {self.tau!r}")
        if self.horizon_extension not in HORIZON_EXTENSIONS:
            raise ConfigError(f"horizon_extension must be one of {HORIZON_EXTENSIONS}, got {self.horizon_extension!r}")
        if isinstance(self.forecast_every, bool) or not isinstance(self.forecast_every, int) or self.forecast_every < 1:
            raise ConfigError(f"forecast_every must be an int >= 1 (control cycles per forecast), got {self.forecast_every!r}")
        if self.forecast_grid not in FORECAST_GRIDS:
            raise ConfigError(f"unknown forecast_grid {self.forecast_grid!r}; one of {sorted(FORECAST_GRIDS)}")
        if self.forecast_grid != "forward" and "grid" not in self._consumes():
            takers = sorted(n for n, e in predictors.items() if "grid" in e.consumes)
            raise ConfigError(f"forecast_grid={self.forecast_grid!r} needs a predictor that builds its grids from the "
                              f"scans or takes the grid ({', '.join(takers)}), not {self.predictor!r}")
        handed = sorted(set(self.predictor_kwargs) & set(CONSUMABLE))
        if handed:
            raise ConfigError(f"predictor_kwargs {handed}: the policy hands these to the predictor from its own "
                              f"settings (tau, forecast_grid, sample_aggregate, the planners' reads); set those instead")
        from forte_gym.prediction.ldm.predictor import parse_aggregate

        try:
            parse_aggregate(self.sample_aggregate)
        except ValueError as e:
            raise ConfigError(f"sample_aggregate: {e}") from None
        if self.forecast_calibration and not Path(self.forecast_calibration).is_file():
            raise ConfigError(f"forecast_calibration: no such file {self.forecast_calibration!r}")
        # the planner names and each namespace's keys now (strict), not at the first step; the
        # values are checked against the robot when the policy builds its planners
        if not isinstance(self.planners, dict) or not all(isinstance(v, dict) for v in self.planners.values()):
            raise ConfigError(f"planners must map planner names to dicts of overrides, got {self.planners!r}")
        check_planner_name("guidance", self.guidance)
        check_planner_name("local", self.local_planner)
        for name, overrides in self.planners.items():
            check_planner_keys(name, overrides)

    def _consumes(self) -> tuple[str, ...]:
        from forte_gym.prediction.base import predictor_entry

        name = resolve_default_predictor(warn=False) if self.predictor == "default" else self.predictor
        return () if name == "none" else predictor_entry(name).consumes

    def planner_overrides(self, name: str) -> dict[str, Any]:
        """The namespace of planner ``name`` ({} for one without an entry)."""
        return dict(self.planners.get(name, {}))

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> ForteConfig:
        from forte_gym.planning.registry import planner_names

        legacy = sorted(set(kwargs) & planner_names())
        if legacy:
            raise ConfigError(f"planner overrides go in their namespace: planners={{{legacy[0]!r}: {{...}}}} "
                              f"(make_policy also takes {legacy[0]}={{...}} as a keyword), not {legacy}")
        removed = sorted(set(kwargs) & set(REMOVED_CONFIG_FIELDS))
        if removed:
            raise ConfigError(f"{removed} removed in 0.2.0 (experiments measured and not adopted, docs/navigation.md "
                              f"'Tried and removed'; their off value is today's behaviour)")
        return from_kwargs(cls, **kwargs)


@dataclass
class StepRecord:
    """What one cycle of one batch index computed (robot frame of that cycle)."""

    pose: np.ndarray  # (3,) odometry pose of the planning frame
    o_t: np.ndarray  # (H, W) current OGM
    forecast: np.ndarray | None  # (tau, H, W) in the current robot frame
    guidance: Any  # the guidance planner's own result: TSRResult | AStarResult | None (straight line)
    path: np.ndarray  # (n, 2) guidance path handed to the local planner
    local: Any  # the local planner's own result: DWAResult | TEBResult
    action: np.ndarray  # (2,) (v, omega)


class _IndexState:
    """Everything FORTE keeps per batch index (one episode at a time)."""

    def __init__(self, policy: FortePolicy) -> None:
        cfg, robot, dt = policy.config, policy.robot, policy.dt
        self.guidance = make_guidance(cfg.guidance, cfg.planner_overrides(cfg.guidance), robot, dt, cfg.tau)
        self.local = make_local(cfg.local_planner, cfg.planner_overrides(cfg.local_planner), robot, dt, cfg.tau,
                                risk_speed_span=cfg.risk_speed_span)
        # what the planners declare they read beyond o_t, the forecast and the guidance: the
        # predictor keeps the individual samples only when one of them reads them
        self.reads = frozenset(getattr(self.guidance, "reads", ())) | frozenset(getattr(self.local, "reads", ()))
        self.predictor = policy._new_predictor(keep_samples=FORECAST_SAMPLES in self.reads)
        # the scans the predictor reads: a trained model declares its own count, others take tau
        history_length = getattr(self.predictor, "history_length", None) or cfg.tau
        self.history = HistoryBuffer(int(history_length), dt, policy.sensor)
        self.generator = torch.Generator().manual_seed(cfg.seed)
        self.prev_path_world: np.ndarray | None = None  # guidance path in the odometry frame
        self.prev_pose: np.ndarray | None = None
        self.last: StepRecord | None = None
        self.forecast: Forecast | None = None  # the last forecast made (forecast_every > 1)
        self.forecast_age = 0  # control cycles since it was made

    def reset(self, seed: int) -> None:
        self.history.reset()
        self.generator.manual_seed(seed)
        self.guidance.reset()
        self.local.reset()
        if hasattr(self.predictor, "reset"):  # a stateful predictor (a tracker) forgets the last episode
            self.predictor.reset()
        if hasattr(self.local, "seed"):  # a sampling local planner (MPPI) draws from the episode's seed
            self.local.seed(seed)
        self.prev_path_world = None
        self.prev_pose = None
        self.last = None
        self.forecast = None
        self.forecast_age = 0


def fit_horizon(fc: Forecast, tau: int) -> Forecast:
    """``fc`` with exactly ``tau`` layers: a longer forecast is cut to its first ``tau``, a
    shorter one has its last layer (and that layer's frame) held up to ``tau``
    (``ForteConfig.horizon_extension="hold"``); ``fc`` itself when it has ``tau``."""
    n = len(fc.probs)
    if n == tau:
        return fc
    idx = np.minimum(np.arange(tau), n - 1)
    return dataclasses.replace(fc, probs=fc.probs[idx], frames=np.asarray(fc.frames)[idx],
                               samples=None if fc.samples is None else fc.samples[:, idx])


def _aged_layers(tau: int, age: int) -> np.ndarray:
    """Layer k of a forecast made ``age`` cycles ago is its layer k + age, the last one held."""
    return np.minimum(np.arange(tau) + int(age), tau - 1)


def aged_samples(fc: Forecast, age: int) -> np.ndarray | None:
    """``fc.samples`` (N_s, tau, H, W) aged as :func:`aged_forecast` ages ``fc.probs`` (None without samples)."""
    if fc.samples is None or age <= 0:
        return fc.samples
    return fc.samples[:, _aged_layers(fc.samples.shape[1], age)]


def aged_forecast(fc: Forecast, age: int) -> tuple[np.ndarray, np.ndarray]:
    """The forecast ``fc`` (made ``age`` control cycles ago) as the planners read it now:
    layer k of the current cycle is ``fc``'s layer k + age (the same instant, in that layer's own
    frame), and the last ``age`` layers, beyond ``fc``'s horizon, repeat its last layer (held).
    Returns (probs (tau, H, W), frames (tau, 3)); age 0 gives ``fc``'s own arrays."""
    if age <= 0:
        return fc.probs, fc.frames
    idx = _aged_layers(len(fc.probs), age)
    return fc.probs[idx], np.asarray(fc.frames)[idx]


class FortePolicy:
    """FORTE planner-as-policy with SB3's ``predict`` interface.

    ``FortePolicy(config=None, name="forte", robot=None, sensor=None, dt=None, **config_kwargs)``;
    see :class:`ForteConfig`. ``robot`` (:class:`~forte_gym.spec.RobotSpec`), ``sensor``
    (:class:`~forte_gym.spec.SensorSpec`) and ``dt`` (s) describe the robot it drives; left
    out, they are taken from the env given to :meth:`attach_env` (the defaults until then).
    Given and attached to an env that disagrees, they raise ``ConfigError``. The predictor is
    built (and its weights loaded and checked) at construction.

    Attributes: ``timings`` is a list of per-cycle dicts (seconds) with keys ``STAGES``
    (``guidance`` is the TSR / A* time) plus ``index``; ``timing_summary()`` gives the median
    per stage in ms. ``last_records[i]`` is the last :class:`StepRecord` of batch index i;
    ``draw_overlay(frame, world_to_px)`` draws index ``overlay_index``'s last cycle.
    """

    def __init__(self, config: ForteConfig | None = None, name: str = "forte", robot: RobotSpec | None = None,
                 sensor: SensorSpec | None = None, dt: float | None = None, **kwargs: Any) -> None:
        if config is not None and kwargs:
            raise ConfigError("pass either a ForteConfig or config kwargs, not both")
        self.config = config if config is not None else ForteConfig.from_kwargs(**kwargs)
        self.name = name
        self.predictor_name = self.config.predictor
        if self.predictor_name == "default":
            self.predictor_name = resolve_default_predictor()
        self._given = {"robot": robot, "sensor": sensor, "dt": dt}
        self.robot: RobotSpec = robot or DEFAULT_ROBOT
        self.sensor: SensorSpec = sensor or DEFAULT_SENSOR
        self.dt: float = CONTROL_DT if dt is None else float(dt)
        self.grid = DEFAULT_GRID
        self._states: list[_IndexState] = []
        self._envs: list[Any] = []
        self._episodes: list[int] = []
        self.timings: list[dict[str, float]] = []
        self.overlay_index = 0
        self.calibrator = None
        if self.config.forecast_calibration:
            from forte_gym.metrics.calibration import Calibrator

            self.calibrator = Calibrator.load(self.config.forecast_calibration)
        self._state(0)  # build the planners and the predictor now: bad weights fail here

    # -- setup ---------------------------------------------------------------------------
    def _new_predictor(self, keep_samples: bool = False):
        """The predictor with the settings its registry entry consumes (tau, grid, aggregate, and
        ``keep_samples``: whether its forecasts carry the individual samples), its horizon
        reconciled with ``tau`` (``ConfigError`` when it is shorter and ``horizon_extension`` is
        "none")."""
        if self.predictor_name == "none":
            return None
        from forte_gym.prediction.base import consumed_kwargs, make_predictor

        cfg = self.config
        kw = consumed_kwargs(self.predictor_name, tau=cfg.tau, grid=FORECAST_GRIDS[cfg.forecast_grid],
                             aggregate=cfg.sample_aggregate, keep_samples=keep_samples)
        predictor = make_predictor(self.predictor_name, **cfg.predictor_kwargs, **kw)
        horizon = int(predictor.tau)
        if horizon < cfg.tau and cfg.horizon_extension == "none":
            raise ConfigError(f"predictor {self.predictor_name!r} forecasts {horizon} layers but the planners' horizon "
                              f"is tau={cfg.tau}: set tau <= {horizon}, or horizon_extension='hold' to hold its "
                              f"last layer up to tau (or 'cv-track' to continue it with cv-track's forecast)")
        if horizon < cfg.tau and cfg.horizon_extension == "cv-track":
            from forte_gym.prediction.extend import HorizonExtended

            track = make_predictor("cv-track", tau=cfg.tau, grid=FORECAST_GRIDS[cfg.forecast_grid])
            predictor = HorizonExtended(predictor, track, cfg.tau)
        return predictor

    def attach_env(self, env: Any) -> FortePolicy:
        """Take the robot, sensor and control period from ``env`` and give the privileged oracle
        predictor its simulator(s).

        ``env`` is a gymnasium env (batch index 0) or a VecEnv with ``.envs`` (index i gets
        ``envs[i]``, e.g. a ``DummyVecEnv``). A Forte env exposes ``robot_spec``,
        ``sensor_spec`` and ``dt``; the planners and histories are rebuilt when they differ
        from the policy's (before the first episode, as one attaches an env).
        """
        envs = list(env.envs) if hasattr(env, "envs") else [env]
        self._envs = envs
        u = getattr(envs[0], "unwrapped", envs[0])
        specs = {"robot": getattr(u, "robot_spec", None), "sensor": getattr(u, "sensor_spec", None),
                 "dt": getattr(u, "dt", None)}
        for key, value in specs.items():
            given = self._given[key]
            if value is not None and given is not None and given != value:
                raise ConfigError(f"FortePolicy was given {key}={given!r} but the env has {value!r}")
        new = (specs["robot"] or self.robot, specs["sensor"] or self.sensor,
               self.dt if specs["dt"] is None else float(specs["dt"]))
        if new != (self.robot, self.sensor, self.dt):
            self.robot, self.sensor, self.dt = new
            self._states = [_IndexState(self) for _ in self._states]
        for i, st in enumerate(self._states):
            self._attach(st, i)
        return self

    def _attach(self, st: _IndexState, i: int) -> None:
        if i < len(self._envs) and st.predictor is not None and hasattr(st.predictor, "attach_env"):
            st.predictor.attach_env(self._envs[i])

    def _state(self, i: int) -> _IndexState:
        while len(self._states) <= i:
            st = _IndexState(self)
            self._attach(st, len(self._states))
            self._states.append(st)
        while len(self._episodes) <= i:
            self._episodes.append(0)
        return self._states[i]

    def reset(self, index: int | None = None) -> None:
        """Forget the history of one batch index (or all)."""
        for i in range(len(self._states)) if index is None else [index]:
            st = self._state(i)
            self._episodes[i] += 1
            st.reset(self.config.seed + 1000003 * self._episodes[i] + i)

    # -- SB3 interface -------------------------------------------------------------------
    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """Actions (B, 2) (v m/s, omega rad/s) for a batched dict observation (B, ...).

        An unbatched observation (``scan`` of shape (n_beams,)) gives an unbatched (2,) action.
        ``episode_start[i]`` true resets index i's history and previous path. ``state`` is
        passed through (the policy keeps its own per-index state). A NaN or infinite ``pose``,
        ``velocity`` or ``goal`` is a ``ValueError`` naming the key; the scan's NaN, inf or 0
        beams read as no return.
        """
        missing = [k for k in OBS_KEYS if k not in observation]
        if missing:
            raise KeyError(f"FortePolicy needs observation keys {OBS_KEYS}; missing {missing}")
        obs = {k: np.asarray(observation[k]) for k in OBS_KEYS}  # never reads humans keys
        check_finite(obs)
        single = obs["scan"].ndim == 1
        if single:
            obs = {k: v[None] for k, v in obs.items()}
        b = obs["scan"].shape[0]
        starts = np.zeros(b, dtype=bool) if episode_start is None else np.asarray(episode_start, dtype=bool).reshape(b)
        actions = np.zeros((b, 2), dtype=np.float32)
        for i in range(b):
            st = self._state(i)
            if starts[i]:
                self.reset(i)
            actions[i] = self._step(i, st, obs["scan"][i], obs["pose"][i], obs["velocity"][i], obs["goal"][i])
        return (actions[0] if single else actions), state

    # -- one cycle -----------------------------------------------------------------------
    def _step(self, i: int, st: _IndexState, scan, pose, velocity, goal) -> np.ndarray:
        cfg, g = self.config, self.grid
        t0 = time.perf_counter()
        pose = np.asarray(pose, dtype=np.float64)
        v_t, w_t = (float(x) for x in velocity)
        st.history.push(scan, pose, velocity)
        tm = {"index": i}

        # prediction (scan alignment to F^_{t+1} happens inside the predictor)
        fc_probs = fc_frames = fc_samples = None
        if st.predictor is not None:
            if st.forecast is None or st.forecast_age >= cfg.forecast_every:
                st.forecast = fit_horizon(st.predictor.forecast(st.history.as_history(), n_samples=cfg.n_samples,
                                                                generator=st.generator), cfg.tau)
                if self.calibrator is not None:
                    st.forecast = dataclasses.replace(st.forecast, probs=self.calibrator(st.forecast.probs))
                st.forecast_age = 0
            fc_probs, fc_frames = aged_forecast(st.forecast, st.forecast_age)
            if FORECAST_SAMPLES in st.reads:
                fc_samples = aged_samples(st.forecast, st.forecast_age)
            st.forecast_age += 1
        t1 = time.perf_counter()
        tm["prediction"] = t1 - t0

        # grid transform into the current robot frame F_cur, and o_t from the current scan;
        # a wide forecast goes to the local planner whole, and to TSR as its forward sub-block
        forecast = local_forecast = local_samples = None
        fc_grid = FORECAST_GRIDS[cfg.forecast_grid]
        if fc_probs is not None:
            forecast = transform_grids(fc_probs, fc_frames, pose, fc_grid)
            if fc_samples is not None:  # the samples the local planner reads, on its grid (one call)
                local_samples = transform_grids(fc_samples, fc_frames, pose, fc_grid)
            if fc_grid != g:
                rows, cols = sub_grid_slices(fc_grid, g)
                local_forecast, forecast = forecast, np.ascontiguousarray(forecast[:, rows, cols])
        # beam endpoints once, for both grids, at the sensor's angles and no-return range
        pts = scan_to_points(np.asarray(scan, dtype=np.float32), self.sensor.angles, self.sensor.max_range)
        o_t = points_to_ogm(pts, g)
        local_grid = getattr(st.local, "local_grid", None)
        local_map = points_to_ogm(pts, local_grid) if cfg.local_costmap and local_grid is not None else None
        t2 = time.perf_counter()
        tm["transform"] = t2 - t1

        ctx = PlanContext(
            o_t=o_t, forecast=forecast, goal=np.asarray(goal, dtype=np.float64), v=v_t, omega=w_t,
            previous_path=None if st.prev_path_world is None else inverse_transform_points(pose, st.prev_path_world),
            delta_pose=None if st.prev_pose is None else se2_relative(st.prev_pose, pose),
            local_map=local_map, local_forecast=local_forecast,
            local_forecast_grid=None if local_forecast is None else fc_grid,
            local_forecast_samples=local_samples,
        )
        # guidance path (robot frame)
        guid = st.guidance.plan(ctx)
        path = guid.path
        t3 = time.perf_counter()
        tm["guidance"] = t3 - t2
        st.prev_path_world = transform_points(pose, path) if len(path) > 1 else None

        # local planner
        cmd = st.local.plan(ctx, guid)
        t4 = time.perf_counter()
        tm["local_planner"] = t4 - t3
        tm["total"] = t4 - t0
        st.prev_pose = pose
        action = np.array([cmd.v, cmd.omega], dtype=np.float32)
        st.last = StepRecord(pose, o_t, forecast, guid.result, path, cmd.result, action)
        self.timings.append(tm)
        return action

    # -- diagnostics -----------------------------------------------------------------------
    @property
    def last_records(self) -> list[StepRecord | None]:
        return [st.last for st in self._states]

    def timing_summary(self, timings: list[dict[str, float]] | None = None) -> dict[str, float]:
        """Median wall time per stage in ms over ``timings`` (default: every recorded cycle)."""
        rows = self.timings if timings is None else timings
        if not rows:
            return {s: float("nan") for s in STAGES}
        return {s: 1e3 * float(np.median([r[s] for r in rows])) for s in STAGES}

    def clear_timings(self) -> None:
        self.timings = []

    def draw_overlay(self, frame: np.ndarray, world_to_px) -> None:
        """Draw the last cycle of ``overlay_index`` into ``frame`` (H, W, 3) uint8 in place.

        For ``env.unwrapped.set_render_overlay(policy.draw_overlay)``: o_t (grey), the
        forecast (cells >= 0.5, tinted from yellow at k = 1 to red at k = tau), the goal line,
        TSR candidates (thin, one colour per topology class), the chosen guidance path
        (thick green) and the local plan (DWA trajectory / TEB band, blue).
        """
        from policies.overlay import draw_record

        if self.overlay_index < len(self._states) and self._states[self.overlay_index].last is not None:
            draw_record(frame, world_to_px, self._states[self.overlay_index].last, self.grid)
