"""Dynamic Window Approach (Fox, Burgard, Thrun 1997), vectorized over velocity samples.

Per cycle: the dynamic window is the set of (v, omega) reachable within one control period
under the acceleration limits, intersected with the velocity limits; it is sampled on an
``n_v x n_omega`` lattice; each sample is rolled out as a constant-(v, omega) arc for
``n_steps`` steps of ``sim_dt`` (10 x 0.1 s by default, matching the forecast layers); a
rollout is rejected when any of its poses collides with o_t, or (``use_forecast``) with the
forecast layer matching its time (pose at t = k * sim_dt against o~_{t+k}). The admissible
rollout of lowest cost wins, the cost being a weighted sum of

* ``path``: mean distance (m) of the rollout's poses to the guidance path;
* ``heading``: |heading error| / pi at the end pose w.r.t. the path tangent there;
* ``progress``: remaining path arc length from the end pose's projection, over path length;
* ``clearance``: 1 - min(c, clearance_max) / clearance_max, c the rollout's smallest
  obstacle clearance (m, beyond the robot radius) on o_t;
* ``speed``: (v_max - v) / v_max.

Forecast reading (``forecast``, a :class:`~forte_gym.planning.forecast.ForecastReading`;
``DWA_FORECAST`` by default, the FORTE variants set ``margin`` and ``beyond_horizon``, see
``policies.forte.FORTE_DWA``):

* ``margin``: forecast layers are inflated by ``robot_radius + margin`` (a LiDAR-style forecast
  marks only the visible arc of a pedestrian, so the bare robot radius leaves no room for the
  body behind the arc or for the 0.1 m cells);
* ``beyond_horizon``: rollouts longer than the forecast (``n_steps`` > its layers) check the
  steps past the horizon against nothing (``"ignore"``, the default), the last layer
  (``"hold"``, TSR's clipping k = min(tau, ...)) or the last layer's cell-wise motion continued
  (``"extrapolate"``, :func:`forte_gym.mapping.extrapolate.extrapolate_layers`), so a 2 s
  rollout sees where a crossing occupancy heads.

``w_forecast_clearance`` (0 by default) adds the cost ``1 - min(c_k, max) / max`` with c_k the
clearance of rollout pose k to forecast layer k (``forecast_clearance`` in ``cost_terms``).

Forecast samples as hypotheses (``chance_alpha``, off by default here; the FORTE variants set
it, ``policies.forte.FORTE_CHANCE_ALPHA``; our extension, not in the paper): given the
predictor's N_s samples beside the aggregate (``plan(forecast_samples=...)``), each rollout is
checked against every sample on its own and its collision probability is the fraction of
samples it meets (:mod:`forte_gym.planning.hypotheses`); a rollout is admissible when that is
at most ``chance_alpha`` (a chance constraint; 0 is the max aggregate's check), and it costs
``w_collision_prob`` times it. When no rollout meets the constraint, the ``static_only`` set is
the rollouts free on o_t that meet the fewest samples, ranked by the recovery below. The
aggregate still gives the forecast-clearance cost; without samples (a deterministic predictor)
the aggregate's check is the only one.

Besides the constant-(v, omega) lattice, one *braking* rollout per omega sample is checked:
the command is the window's lowest v and the rollout keeps decelerating at ``acc_v`` to
``v_cmd_min`` (what the robot does if it keeps braking), so that "stop and let it pass" is an
admissible choice even when every constant-speed arc would run into the forecast
(``braking_rollouts``, on by default).

Static layer: by default the o_t checks (collision and clearance) use o_t itself, the
forward 64 x 64 grid. When the caller passes ``local_map``, a robot-*centred* occupancy grid
of the same current scan on ``params.local_grid`` (6.4 m x 6.4 m around the robot, like
Nav2's rolling-window local costmap; see :data:`LOCAL_GRID`), the checks use it instead, so
a rollout that turns toward a pedestrian beside the robot (outside the forward grid, still
inside the LiDAR's 270 deg) is rejected; the forecast checks stay on the forward grid.

Recovery, in order: when no rollout survives the forecast check, the forecast check is
relaxed (status ``"static_only"``) to the rollout free on o_t that violates the forecast
least: the smallest worst penetration depth max_k max(0, r_f - c_k) of rollout pose k into the
inflated forecast layer k (r_f the forecast inflation radius, c_k the distance to the nearest
occupied cell of layer k), ties going to the later first hit and then to the usual cost: the
robot steps out of the predicted occupancy's way (a smaller overlap) rather than driving on or
stopping in it (a summed depth would instead favour rushing through quickly). When none
survives o_t either, the robot decelerates as hard as allowed and turns in place toward the
path (status ``"recovery"``, ``best_index = -1``). A guidance path that is a single point (TSR
``no_path``) gives status ``"no_path"`` and a braking command.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from forte_gym.config import from_kwargs
from forte_gym.geometry import wrap_angle
from forte_gym.mapping.grid import DEFAULT_GRID, LOCAL_GRID, GridSpec
from forte_gym.planning.collision import lookup
from forte_gym.planning.forecast import ForecastReading, as_reading, planner_forecast, read_layers
from forte_gym.planning.grid_search import obstacle_clearance
from forte_gym.planning.hypotheses import MAX_HYPOTHESES, hypothesis_hits, inflated_hypotheses
from forte_gym.spec import CONTROL_DT, DEFAULT_ROBOT

__all__ = ["DWAParams", "DWAResult", "DWAPlanner", "DWA_FORECAST", "ForecastCheck", "dynamic_window", "rollout_arcs",
           "rollout_profile", "rollouts", "braking_rollouts", "static_check", "forecast_occupancy", "sample_occupancy",
           "forecast_check", "HypothesisCheck", "hypothesis_check", "admissible_set", "forecast_clearance_term", "cost_terms",
           "weighted_cost", "least_penetration_cost", "recovery_command", "project_on_path", "path_distance", "LOCAL_GRID"]

# DWA's forecast reading: steps past the forecast unchecked, inflated by the robot radius alone
DWA_FORECAST = ForecastReading(beyond_horizon="ignore", margin=0.0)


@dataclass(frozen=True)
class DWAParams:
    """Parameters of the DWA local planner. ``forecast`` may be given as a dict of overrides of
    :data:`DWA_FORECAST`."""

    v_cmd_min: float = 0.0  # m/s, lowest commanded speed (the robot allows -0.2; DWA drives forward)
    v_max: float = DEFAULT_ROBOT.v_max  # m/s
    omega_max: float = DEFAULT_ROBOT.omega_max  # rad/s, |omega| limit
    acc_v: float = DEFAULT_ROBOT.acc_v  # m/s^2
    acc_omega: float = DEFAULT_ROBOT.acc_omega  # rad/s^2
    dt: float = CONTROL_DT  # s, control period (dynamic window width = acc * dt)
    sim_dt: float = 0.1  # s, rollout step
    n_steps: int = 10  # rollout steps
    n_v: int = 11  # velocity samples
    n_omega: int = 21  # angular velocity samples
    robot_radius: float = DEFAULT_ROBOT.radius  # m
    occupancy_threshold: float = 0.5  # o_t cells >= this are occupied
    use_forecast: bool = True  # reject rollouts against the time-matched forecast layer
    forecast: ForecastReading = DWA_FORECAST  # how the forecast is read (module docstring)
    w_forecast_clearance: float = 0.0  # weight of the time-matched clearance to the forecast
    forecast_clearance_max: float = 0.8  # m, forecast clearance beyond which that cost is 0
    w_path: float = 1.0
    w_heading: float = 0.3
    w_progress: float = 1.0
    w_clearance: float = 0.3
    w_speed: float = 0.2
    clearance_max: float = 0.5  # m, clearance beyond which the clearance cost is 0
    path_horizon: float = 2.0  # m, only this much of the guidance path is followed
    w_risk_speed: float = 1.5  # weight of the risk-scaled speed cost (see ``plan(risk_speed=...)``)
    braking_rollouts: bool = True  # also check decelerate-to-v_cmd_min rollouts (one per omega sample)
    # forecast samples as hypotheses (module docstring): admissible when the fraction of the N_s
    # samples a rollout meets is at most chance_alpha; None: off (the aggregate's check alone)
    chance_alpha: float | None = None
    w_collision_prob: float = 1.0  # weight of that fraction in the cost (with chance_alpha)
    grid: GridSpec = DEFAULT_GRID
    local_grid: GridSpec = LOCAL_GRID  # geometry of the optional ``local_map`` passed to plan()

    def __post_init__(self) -> None:
        object.__setattr__(self, "forecast", as_reading(self.forecast, DWA_FORECAST))
        if not (self.v_max > self.v_cmd_min and self.omega_max > 0 and self.acc_v > 0 and self.acc_omega > 0):
            raise ValueError("DWAParams: need v_max > v_cmd_min, omega_max, acc_v, acc_omega > 0")
        if self.chance_alpha is not None and not 0.0 <= self.chance_alpha < 1.0:
            raise ValueError(f"DWAParams: chance_alpha must be in [0, 1) or None, got {self.chance_alpha!r}")
        if self.n_v < 1 or self.n_omega < 1 or self.n_steps < 1 or not self.dt > 0 or not self.sim_dt > 0:
            raise ValueError("DWAParams: n_v, n_omega, n_steps >= 1 and dt, sim_dt > 0")

    @classmethod
    def from_kwargs(cls, **kwargs) -> DWAParams:
        return from_kwargs(cls, **kwargs)


@dataclass
class DWAResult:
    """One DWA cycle (robot frame)."""

    v: float  # m/s command
    omega: float  # rad/s command
    status: str  # ok | static_only | recovery | no_path
    samples: np.ndarray  # (S, 2) sampled (v, omega)
    trajectories: np.ndarray  # (S, n_steps + 1, 3) rollouts (x, y, yaw), pose 0 = robot
    admissible: np.ndarray  # (S,) bool, passed the check that was used for the choice
    costs: np.ndarray  # (S,) total cost, inf where not admissible
    cost_terms: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (S,) unweighted
    best_index: int = -1  # index into samples, -1 for recovery / no_path

    @property
    def best_trajectory(self) -> np.ndarray | None:
        return None if self.best_index < 0 else self.trajectories[self.best_index]


def dynamic_window(v_t: float, omega_t: float, p: DWAParams) -> tuple[float, float, float, float]:
    """(v_lo, v_hi, w_lo, w_hi): velocities reachable in one period, within the limits.

    A current velocity outside the limits (e.g. reversing while v_cmd_min = 0) is first brought
    back toward the limits as fast as the acceleration allows.
    """
    def window(x: float, a: float, lo: float, hi: float) -> tuple[float, float]:
        a_lo, a_hi = max(lo, x - a), min(hi, x + a)
        if a_lo > a_hi:  # x lies outside [lo, hi] by more than one step: move toward it
            a_lo = a_hi = x + a if x < lo else x - a
        return a_lo, a_hi

    v_lo, v_hi = window(float(v_t), p.acc_v * p.dt, p.v_cmd_min, p.v_max)
    w_lo, w_hi = window(float(omega_t), p.acc_omega * p.dt, -p.omega_max, p.omega_max)
    return v_lo, v_hi, w_lo, w_hi


def rollout_arcs(v: np.ndarray, omega: np.ndarray, n_steps: int, sim_dt: float) -> np.ndarray:
    """Exact constant-(v, omega) unicycle arcs from the origin: (S, n_steps + 1, 3)."""
    v = np.asarray(v, dtype=np.float64)[:, None]
    w = np.asarray(omega, dtype=np.float64)[:, None]
    t = np.arange(n_steps + 1)[None, :] * sim_dt
    a = w * t
    x = v * t * np.sinc(a / np.pi)
    y = v * t * np.sin(0.5 * a) * np.sinc(a / (2.0 * np.pi))
    return np.stack([x, y, np.broadcast_to(a, x.shape)], axis=-1)


def rollout_profile(v: np.ndarray, omega: np.ndarray, sim_dt: float) -> np.ndarray:
    """Unicycle rollouts from the origin for per-step velocities (S, T): (S, T + 1, 3).

    Step k moves along the exact arc of (v[:, k], omega[:, k]) for ``sim_dt``.
    """
    v = np.asarray(v, dtype=np.float64)
    w = np.asarray(omega, dtype=np.float64)
    S, T = v.shape
    out = np.zeros((S, T + 1, 3))
    dth = w * sim_dt
    # chord of an arc: length v dt sinc(dth / 2), direction yaw + dth / 2
    chord = v * sim_dt * np.sinc(dth / (2.0 * np.pi))
    yaw = np.concatenate([np.zeros((S, 1)), np.cumsum(dth, axis=1)], axis=1)
    mid = yaw[:, :-1] + 0.5 * dth
    out[:, 1:, 0] = np.cumsum(chord * np.cos(mid), axis=1)
    out[:, 1:, 1] = np.cumsum(chord * np.sin(mid), axis=1)
    out[:, :, 2] = yaw
    return out


def project_on_path(pts: np.ndarray, path: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project points (M, 2) on a polyline (L+1, 2): (distance, arc length s, tangent yaw)."""
    a, b = path[:-1], path[1:]
    ab = b - a
    ll = np.maximum((ab**2).sum(1), 1e-12)
    t = np.clip(((pts[:, None, :] - a[None]) * ab[None]).sum(-1) / ll[None], 0.0, 1.0)  # (M, L)
    proj = a[None] + t[..., None] * ab[None]
    d = np.hypot(*(pts[:, None, :] - proj).transpose(2, 0, 1))
    k = d.argmin(1)
    m = np.arange(len(pts))
    seg_len = np.sqrt(ll)
    s0 = np.concatenate([[0.0], np.cumsum(seg_len)])[:-1]
    s = s0[k] + t[m, k] * seg_len[k]
    yaw = np.arctan2(ab[k, 1], ab[k, 0])
    return d[m, k], s, yaw


def path_distance(pts: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance (M,) of points (M, 2) to a polyline (L+1, 2); the distance part of
    :func:`project_on_path` without the arc length, about twice as fast."""
    a = path[:-1]
    ab = path[1:] - a
    ll = np.maximum((ab**2).sum(1), 1e-12)
    ax = pts[:, 0:1] - a[None, :, 0]  # (M, L)
    ay = pts[:, 1:2] - a[None, :, 1]
    t = np.clip((ax * ab[:, 0] + ay * ab[:, 1]) / ll, 0.0, 1.0)
    dx = ax - t * ab[:, 0]
    dy = ay - t * ab[:, 1]
    return np.sqrt((dx * dx + dy * dy).min(axis=1))


def _truncate(path: np.ndarray, horizon: float) -> np.ndarray:
    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = int(np.searchsorted(s, horizon, side="right"))
    return path[: max(n, 2)]


@dataclass(frozen=True)
class ForecastCheck:
    """Rollouts against the time-matched forecast layers (pose k vs. layer k)."""

    clearance: np.ndarray  # (S, n) m, distance of pose k to the nearest occupied cell of its layer
    hit: np.ndarray  # (S,) bool, some pose lies inside the inflated layer (clearance < r_f)
    penetration: np.ndarray  # (S,) m, worst depth max_k max(0, r_f - c_k) into the inflated layers
    first_hit: np.ndarray  # (S,) int, first step inside an inflated layer (n if none)
    n_checked: int  # n, rollout steps checked


def rollouts(v_t: float, window: tuple[float, float, float, float], p: DWAParams) -> tuple[np.ndarray, np.ndarray]:
    """The sampled commands and their rollouts: ``(samples (S, 2) (v m/s, omega rad/s),
    trajectories (S, n_steps + 1, 3))``, the constant-(v, omega) lattice over the dynamic
    window (omega = 0 added when inside it), then the braking rollouts (:func:`braking_rollouts`)."""
    v_lo, v_hi, w_lo, w_hi = window
    vs = np.linspace(v_lo, v_hi, p.n_v) if p.n_v > 1 else np.array([v_hi])
    ws = np.linspace(w_lo, w_hi, p.n_omega) if p.n_omega > 1 else np.array([0.5 * (w_lo + w_hi)])
    if w_lo < 0.0 < w_hi:
        ws = np.unique(np.append(ws, 0.0))
    vv, ww = np.meshgrid(vs, ws, indexing="ij")
    samples = np.stack([vv.ravel(), ww.ravel()], axis=1)
    traj = rollout_arcs(samples[:, 0], samples[:, 1], p.n_steps, p.sim_dt)
    if p.braking_rollouts and v_t > p.v_cmd_min + 1e-6:
        b_samples, b_traj = braking_rollouts(v_t, ws, v_lo, v_hi, p)
        samples = np.vstack([samples, b_samples])
        traj = np.concatenate([traj, b_traj], axis=0)
    return samples, traj


def braking_rollouts(v_t: float, ws: np.ndarray, v_lo: float, v_hi: float,
                     p: DWAParams) -> tuple[np.ndarray, np.ndarray]:
    """One rollout per omega sample that keeps decelerating at ``acc_v`` from ``v_t`` to
    ``v_cmd_min`` (capped at the window's v_hi): ``(samples (W, 2) as (v_lo, omega), (W, n_steps + 1, 3))``."""
    t_end = np.arange(1, p.n_steps + 1) * p.sim_dt  # speed over step k: v at its end
    v_prof = np.maximum(float(v_t) - p.acc_v * t_end, p.v_cmd_min)
    v_prof = np.minimum(v_prof, v_hi)
    bv = np.broadcast_to(v_prof, (len(ws), p.n_steps))
    bw = np.broadcast_to(ws[:, None], (len(ws), p.n_steps))
    return np.stack([np.full(len(ws), v_lo), ws], axis=1), rollout_profile(bv, bw, p.sim_dt)


def static_check(pts: np.ndarray, o_t: np.ndarray, local_map: np.ndarray | None,
                 p: DWAParams) -> tuple[np.ndarray, np.ndarray]:
    """Rollout poses (S, T, 2) m against o_t, or the robot-centred ``local_map`` when given:
    ``(clearance (S, T) m to the nearest occupied cell (inf off the grid), collision-free (S,))``."""
    static, sg = (o_t, p.grid) if local_map is None else (local_map, p.local_grid)
    clearance = obstacle_clearance(np.asarray(static) >= p.occupancy_threshold, sg.resolution)
    c_pts = lookup(clearance, pts, sg, outside=np.inf)
    return c_pts, (c_pts >= p.robot_radius + 0.5 * sg.resolution).all(axis=1)


def forecast_occupancy(forecast: np.ndarray, p: DWAParams, grid: GridSpec | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Occupied forecast layers and the layer each rollout step is checked against:
    ``(occupied (L, H, W) bool, layer (n,) int)``. Step k (time k * sim_dt) meets layer k;
    steps past the horizon as ``p.forecast.beyond_horizon`` says
    (:func:`~forte_gym.planning.forecast.read_layers`). ``grid``: the forecast's geometry
    (None: ``p.grid``)."""
    occ, layer = sample_occupancy(planner_forecast(forecast)[None], p, grid)
    return occ[0], layer


def sample_occupancy(samples: np.ndarray, p: DWAParams, grid: GridSpec | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`forecast_occupancy` of each of N forecasts (N, tau, H, W) at once (the samples
    read as hypotheses): ``(occupied (N, L, H, W) bool, layer (n,) int)``, each thresholded,
    held and extrapolated on its own."""
    g = p.grid if grid is None else grid
    f = np.asarray(samples)
    n_layers = min(p.n_steps, f.shape[1])
    occ_f = f[:, :n_layers] >= np.float64(p.forecast.occupied_threshold)  # as the float64 aggregate is compared
    return read_layers(occ_f, np.arange(p.n_steps), p.forecast, g.resolution)


def forecast_check(pts: np.ndarray, forecast: np.ndarray, p: DWAParams, grid: GridSpec | None = None) -> ForecastCheck:
    """Rollout poses (S, T, 2) m against the time-matched forecast layers inflated by
    r_f = robot_radius + forecast.margin + half a cell (:func:`forecast_occupancy`); ``grid`` is
    the forecast's geometry (None: the forward grid ``p.grid``; e.g. ``WIDE_GRID``, which also
    covers the robot's sides and rear). Poses off the forecast grid are free of it."""
    g = p.grid if grid is None else grid
    occ_f, layer = forecast_occupancy(forecast, p, g)
    n = len(layer)
    # distance (m) of every cell to the nearest occupied cell of each forecast layer;
    # "blocked" (the disc footprint of radius r_f, as in inflate_layers) is c < r_f
    dyn = np.stack([obstacle_clearance(lay, g.resolution) for lay in occ_f])
    r_f = p.robot_radius + p.forecast.margin + 0.5 * g.resolution
    cells = g.point_to_cell(pts[:, :n])
    inb = g.in_bounds(cells)
    ci = np.clip(cells, 0, g.size - 1)
    c_dyn = np.where(inb, dyn[layer[None, :], ci[..., 0], ci[..., 1]], np.inf)  # (S, n)
    hit = c_dyn < r_f
    return ForecastCheck(
        clearance=c_dyn, hit=hit.any(axis=1), penetration=np.clip(r_f - c_dyn, 0.0, None).max(axis=1),
        first_hit=np.where(hit.any(axis=1), hit.argmax(axis=1), n), n_checked=n,
    )


@dataclass(frozen=True)
class HypothesisCheck:
    """Rollouts against each of the N_s forecast samples (``chance_alpha``)."""

    hits: np.ndarray  # (S, N) bool, rollout i meets sample j (some pose inside its inflated layer)
    p_collision: np.ndarray  # (S,) fraction of the samples it meets (the constraint and the cost)


def hypothesis_check(pts: np.ndarray, samples: np.ndarray, p: DWAParams,
                     grid: GridSpec | None = None) -> HypothesisCheck:
    """Rollout poses (S, T, 2) m against each sample (N, tau, H, W) of the forecast, each
    thresholded, read past its horizon and inflated by r_f as :func:`forecast_check` treats
    the aggregate (:func:`forecast_occupancy`)."""
    g = p.grid if grid is None else grid
    samples = np.asarray(samples)
    if samples.ndim != 4 or not 1 <= len(samples) <= MAX_HYPOTHESES:
        raise ValueError(f"forecast samples must be (N, tau, H, W) with 1 <= N <= {MAX_HYPOTHESES}, "
                         f"got {samples.shape}")
    occ, layer = sample_occupancy(samples, p, g)
    r_f = p.robot_radius + p.forecast.margin + 0.5 * g.resolution
    packed = inflated_hypotheses(occ, r_f, g.resolution)
    hits = hypothesis_hits(pts, layer, packed, len(samples), g)
    return HypothesisCheck(hits=hits, p_collision=hits.mean(axis=1))


def admissible_set(ok_static: np.ndarray, check: ForecastCheck | None,
                   hypotheses: HypothesisCheck | None = None,
                   alpha: float | None = None) -> tuple[np.ndarray, str]:
    """``(admissible (S,) bool, status)``: free on o_t and on the forecast (``"ok"``); when no
    rollout is, the forecast check is relaxed (``"static_only"``) to those free on o_t.

    With ``hypotheses`` and ``alpha`` (the chance constraint) "free on the forecast" is "meets at
    most a fraction alpha of the samples", and the relaxed set is cut to the rollouts free on
    o_t that meet the fewest samples."""
    if check is None:
        return ok_static, "ok"
    chance = hypotheses is not None and alpha is not None
    p_col = hypotheses.p_collision if chance else None
    ok_dyn = ok_static & (p_col <= alpha + 1e-9 if chance else ~check.hit)
    if ok_dyn.any():
        return ok_dyn, "ok"
    if chance and ok_static.any():
        ok_static = ok_static & (p_col <= p_col[ok_static].min() + 1e-9)
    return ok_static, "static_only"


def forecast_clearance_term(check: ForecastCheck | None, n_samples: int, p: DWAParams) -> np.ndarray:
    """``1 - min(c, max) / max`` (S,), c the rollout's smallest clearance (m, beyond the robot
    radius) to its time-matched forecast layers; 0 without forecast or ``w_forecast_clearance``."""
    if check is None or not p.w_forecast_clearance > 0:
        return np.zeros(n_samples)
    c_min = (check.clearance.min(axis=1) - p.robot_radius).clip(0.0, p.forecast_clearance_max)
    return 1.0 - c_min / p.forecast_clearance_max


def cost_terms(traj: np.ndarray, samples: np.ndarray, path: np.ndarray, c_pts: np.ndarray,
               forecast_clearance: np.ndarray, risk_speed: float, p: DWAParams,
               collision_prob: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The unweighted cost terms (S,) of each rollout against the truncated guidance path
    (see the module docstring): path distance (m), heading, progress, clearance, speed,
    forecast clearance, the risk-scaled speed and the collision probability over the forecast
    samples (0 without them)."""
    S = len(samples)
    pts = traj[:, 1:, :2]
    length = float(np.hypot(*np.diff(path, axis=0).T).sum())
    _, s_end, yaw_t = project_on_path(pts[:, -1], path)
    c_min = np.minimum(c_pts.min(axis=1) - p.robot_radius, p.clearance_max).clip(0.0)
    return {
        "path": path_distance(pts.reshape(-1, 2), path).reshape(S, -1).mean(axis=1),
        "heading": np.abs(wrap_angle(traj[:, -1, 2] - yaw_t)) / np.pi,
        "progress": (length - s_end) / max(length, 1e-6),
        "clearance": 1.0 - c_min / p.clearance_max,
        "speed": (p.v_max - samples[:, 0]) / p.v_max,
        "forecast_clearance": forecast_clearance,
        "risk_speed": float(np.clip(risk_speed, 0.0, 1.0)) * samples[:, 0] / p.v_max,
        "collision_prob": np.zeros(S) if collision_prob is None else np.asarray(collision_prob, dtype=np.float64),
    }


def weighted_cost(terms: dict[str, np.ndarray], p: DWAParams) -> np.ndarray:
    """The usual DWA cost (S,): the terms weighted by ``w_<term>`` and summed in a fixed order."""
    weights = (("path", p.w_path), ("heading", p.w_heading), ("progress", p.w_progress),
               ("clearance", p.w_clearance), ("speed", p.w_speed),
               ("forecast_clearance", p.w_forecast_clearance), ("risk_speed", p.w_risk_speed),
               ("collision_prob", p.w_collision_prob))
    cost = weights[0][1] * terms[weights[0][0]]
    for name, w in weights[1:]:
        cost = cost + w * terms[name]
    return cost


def least_penetration_cost(check: ForecastCheck, cost: np.ndarray) -> np.ndarray:
    """The ``static_only`` ranking, lexicographic: worst
    penetration depth (m, in 1 mm steps), then later first hit, then the usual cost."""
    late = 1.0 - check.first_hit / max(check.n_checked, 1)
    return np.round(check.penetration, 3) + 1e-4 * late + 1e-7 * np.minimum(cost, 10.0)


def recovery_command(path: np.ndarray, window: tuple[float, float, float, float],
                     p: DWAParams) -> tuple[float, float]:
    """No admissible rollout: brake as hard as allowed (v_lo, m/s) and turn in place toward
    the path (rad/s, clipped to the window)."""
    v_lo, _, w_lo, w_hi = window
    yaw_goal = float(np.arctan2(*(path[min(len(path) - 1, 3)] - path[0])[::-1]))
    return float(v_lo), float(np.clip(np.sign(yaw_goal) * p.omega_max, w_lo, w_hi))


class DWAPlanner:
    """DWA local planner; stateless apart from its parameters."""

    def __init__(self, params: DWAParams | None = None) -> None:
        self.params = params or DWAParams()

    def reset(self) -> None:  # symmetry with the other planners
        pass

    def plan(
        self,
        o_t: np.ndarray,
        forecast: np.ndarray | None,
        path_robot_frame: np.ndarray,
        v_t: float,
        omega_t: float,
        local_map: np.ndarray | None = None,
        risk_speed: float = 0.0,
        forecast_grid: GridSpec | None = None,
        forecast_samples: np.ndarray | None = None,
    ) -> DWAResult:
        """One DWA cycle: ``o_t`` (H, W), ``forecast`` (tau, H, W) / None,
        guidance path (n, 2) m in the robot frame, current (v_t m/s, omega_t rad/s), and
        optionally the robot-centred ``local_map`` (on ``params.local_grid``) of the same scan,
        which then replaces o_t in the static collision and clearance checks. ``forecast_grid``
        is the forecast's geometry when it is not the forward grid (e.g. ``WIDE_GRID``).

        ``risk_speed`` in [0, 1] (0: off) adds the cost ``w_risk_speed * risk_speed * v / v_max``:
        when the guidance path is risky (the policy derives it from TSR's J_risk) slower
        rollouts are preferred, so the robot approaches a predicted conflict cautiously or
        waits short of it instead of driving up to it; admissibility is unchanged, so an
        evasive rollout still wins when slowing would collide.

        ``forecast_samples`` (N, tau, H, W): the N_s samples the aggregate ``forecast`` was made
        of, on its grid and frame; read only with ``chance_alpha`` (module docstring)."""
        p = self.params
        window = v_lo, v_hi, w_lo, w_hi = dynamic_window(v_t, omega_t, p)
        samples, traj = rollouts(v_t, window, p)
        pts = traj[:, 1:, :2]  # (S, T, 2), pose 0 is where the robot already is
        c_pts, ok_static = static_check(pts, o_t, local_map, p)
        check = forecast_check(pts, forecast, p, forecast_grid) if p.use_forecast and forecast is not None else None
        hyp = (hypothesis_check(pts, forecast_samples, p, forecast_grid)
               if check is not None and p.chance_alpha is not None and forecast_samples is not None else None)
        admissible, status = admissible_set(ok_static, check, hyp, p.chance_alpha)
        path = np.asarray(path_robot_frame, dtype=np.float64).reshape(-1, 2)
        S = len(samples)
        if len(path) < 2 or np.hypot(*(path[-1] - path[0])) < 1e-6:
            v_cmd, w_cmd = float(np.clip(0.0, v_lo, v_hi)), float(np.clip(0.0, w_lo, w_hi))
            return DWAResult(v_cmd, w_cmd, "no_path", samples, traj, admissible, np.full(S, np.inf))
        path = _truncate(path, p.path_horizon)
        terms = cost_terms(traj, samples, path, c_pts, forecast_clearance_term(check, S, p), risk_speed, p,
                           None if hyp is None else hyp.p_collision)
        cost = weighted_cost(terms, p)
        if not admissible.any():
            v_cmd, w_cmd = recovery_command(path, window, p)
            return DWAResult(v_cmd, w_cmd, "recovery", samples, traj, admissible, np.full(S, np.inf), terms, -1)
        if status == "static_only" and check is not None:
            terms["penetration"] = check.penetration
            cost = least_penetration_cost(check, cost)
        costs = np.where(admissible, cost, np.inf)
        best = int(np.argmin(costs))
        return DWAResult(float(samples[best, 0]), float(samples[best, 1]), status, samples, traj,
                         admissible, costs, terms, best)
