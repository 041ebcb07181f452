"""MPPI: a sampling space-time local planner on the time-indexed forecast (Williams et al., ICRA 2017).

In the manner of Nav2's ``nav2_mppi_controller`` (critics, temperature, iterations, a shifted
warm start), written for this package's robot and forecast. Per cycle:

1. **Warm start** (:func:`shift_controls`): the last cycle's optimal command sequence shifted by
   the one step just executed (the last command repeated); the first cycle starts from a
   path-tracking sequence at v_max.
2. **Sampling** (:func:`sample_noise`): ``batch_size`` command sequences of ``n_steps`` steps
   (2.5 s by default) around the nominal, with noise that is smooth in time (Gaussian at knots
   every ``knot_steps`` steps, linearly interpolated, plus a little white noise), so that
   "wait, then go", "slow down", "sidestep" and "back off a little" are all in the batch. A
   few *structured* sequences join every batch (:func:`structured_controls`): path tracking
   (pure pursuit on the guidance path) under fixed speed profiles: full, 60 %, 30 %, stop,
   stop for 0.5 / 1 / 1.5 s then go, reverse for 0.5 s then go.
3. **Rollout** (:func:`rollout`): each sequence is driven through the robot's own model, the
   env's :class:`~forte_gym.sim.robot.DiffDriveRobot`: the command clipped to the velocity
   limits, approached under the acceleration limits at every physics substep (``substeps``
   per ``model_dt``), the pose moved along the exact unicycle arc. The *reached* velocities
   replace the sampled commands (commanding them drives the same trajectory), so averaging
   happens on feasible controls.
4. **Critics** (:func:`cost_terms`, one (S,) array each, weighted by ``w_<name>``):

   * ``forecast``: the state reached at step k (time t + k * model_dt) against the forecast
     layer of that instant (:func:`forecast_layers`, :func:`forecast_step_cost`): inside the
     layer's occupancy inflated by r_f = robot_radius + forecast.margin + half a cell costs
     ``w_forecast_collision`` per step (discounted by ``collision_discount`` ** k), a soft
     margin ``forecast_clearance`` m beyond r_f costs up to ``w_forecast_margin``. Beyond the
     forecast's horizon the last layer's cell-wise motion is continued
     (``forecast.beyond_horizon="extrapolate"``, :data:`MPPI_FORECAST`,
     :func:`forte_gym.mapping.extrapolate.extrapolate_layers`) or the last layer is held
     (``"hold"``);
   * ``static``: the states against the robot-centred local map of the current scan (or o_t)
     (:func:`static_occupancy`, :func:`static_step_cost`): a state closer than robot_radius +
     half a cell to an occupied cell costs ``w_static_collision`` per step and is never chosen
     (the final check replaces such a sequence by braking); ``clearance_max`` m of soft margin.
     With ``static_from_forecast`` a scan cell that the forecast shows vacated (free at the
     middle and the last forecast layers, ``static_tolerance`` m around it) is a walker's, not
     a wall's: it is left to the forecast critic, so the robot may pass where a walker was;
   * ``path``: mean distance (m) of the states to the guidance path;
     ``goal_progress``: 1 - (|g| - |g - x_T|) / min(reach, |g|), the goal distance gained by the
     last state (robust where the guidance path swings from side to side); ``path_angle``: mean
     |heading - path tangent| / pi; ``progress``: 1 - s_T / s_ref, the arc length reached on the
     path by the last state over what v_max allows (:class:`PathField` holds the distance, arc
     length and tangent of the nearest path point on a fine grid); ``goal``: when the goal is within
     reach, the mean over the steps of the distance still to go to it (beyond ``goal_tolerance``,
     the closest approach so far: arriving early pays), over the reach. A state within
     ``goal_tolerance`` of the goal ends the episode: no forecast or static cost after it;
   * ``forward``: mean reverse speed over |v_cmd_min| (prefer forward); ``smooth``: mean |d omega|
     per step over what the acceleration limit allows.

5. **Update** (:func:`mppi_weights`): weights exp(-(J - J_min) / temperature), the nominal
   becomes the weighted mean of the reached controls; ``iterations`` times, the noise
   shrinking by ``noise_decay`` each time.
6. **Choice and safety**: the averaged sequence is rolled out and costed once more; when a
   sampled sequence costs less (the average of two modes, left and right of a walker, may run
   between them) that one is kept. A chosen sequence that enters the static map is replaced by
   braking. The first control is the command; the sequence is the next cycle's warm start.

Randomness comes from the planner's own ``numpy.random.Generator`` (``seed(s)``; the FORTE
policy seeds it per episode), never the global RNG, so a cycle is deterministic given the
seed and the inputs. Everything is in the robot frame of the cycle (x forward, y left, m).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from forte_gym.config import from_kwargs
from forte_gym.geometry import wrap_angle
from forte_gym.mapping.grid import DEFAULT_GRID, LOCAL_GRID, GridSpec
from forte_gym.planning.collision import lookup
from forte_gym.planning.forecast import ForecastReading, as_reading, planner_forecast, read_layers
from forte_gym.planning.grid_search import obstacle_clearance
from forte_gym.spec import CONTROL_DT, DEFAULT_ROBOT

__all__ = ["MPPIParams", "MPPIResult", "MPPIPlanner", "MPPI_FORECAST", "SPACE_TIME_MODES", "PathField", "rollout", "forecast_layers",
           "layer_clearance", "forecast_step_cost", "static_occupancy", "static_step_cost", "cost_terms",
           "weighted_cost", "mppi_weights", "window_grid", "crop_to_window", "sample_noise", "shift_controls", "speed_profiles",
           "structured_controls", "truncate_path", "COST_TERMS"]

COST_TERMS = ("forecast", "static", "path", "path_angle", "progress", "goal_progress", "goal", "goal_heading",
              "forward", "smooth")
# MPPI's forecast reading: steps past the forecast meet its extrapolated motion, 0.1 m margin
MPPI_FORECAST = ForecastReading(beyond_horizon="extrapolate", margin=0.1)
SPACE_TIME_MODES = ("hold", "extrapolate")  # forecast.beyond_horizon values MPPI and the lattice implement


@dataclass(frozen=True)
class MPPIParams:
    """Parameters of the MPPI local planner (the robot's limits and ``dt`` come from the robot
    spec and the policy through ``registry.derived_limits``). ``forecast`` may be given as a
    dict of overrides of :data:`MPPI_FORECAST`."""

    # robot and time (filled from the RobotSpec and the control period)
    v_cmd_min: float = -0.15  # m/s, lowest command (small reverse; the robot allows -0.2)
    v_max: float = DEFAULT_ROBOT.v_max  # m/s
    omega_max: float = DEFAULT_ROBOT.omega_max  # rad/s, |omega| limit
    acc_v: float = DEFAULT_ROBOT.acc_v  # m/s^2, velocity smoother's linear limit
    acc_omega: float = DEFAULT_ROBOT.acc_omega  # rad/s^2, velocity smoother's angular limit
    robot_radius: float = DEFAULT_ROBOT.radius  # m
    dt: float = CONTROL_DT  # s, control period = forecast layer spacing
    substeps: int = 2  # velocity-smoother substeps per model step (the env's physics_substeps)
    # horizon and sampling
    model_dt: float = 0.1  # s, one step of a control sequence
    n_steps: int = 25  # steps per sequence (2.5 s)
    batch_size: int = 384  # sampled sequences per iteration
    iterations: int = 2  # MPPI updates per cycle
    temperature: float = 0.15  # lambda of the weights exp(-(J - J_min) / lambda)
    std_v: float = 0.25  # m/s, noise of the commanded speed at the knots
    std_omega: float = 0.8  # rad/s, noise of the commanded turn rate at the knots
    white_std: float = 0.25  # white noise per step, as a fraction of the knot noise
    knot_steps: int = 5  # steps between noise knots (0.5 s)
    noise_decay: float = 0.6  # noise scale factor per further iteration
    structured: bool = True  # add the path-tracking speed-profile sequences to every batch
    lookahead: float = 0.6  # m, pure-pursuit lookahead of the structured sequences
    heading_gain: float = 2.5  # 1/s, their omega = gain * heading error to the lookahead point
    # forecast critic
    forecast: ForecastReading = MPPI_FORECAST  # how the forecast is read (threshold, margin, past the horizon)
    forecast_clearance: float = 0.35  # m, soft margin beyond the inflated occupancy
    collision_discount: float = 0.97  # per-step factor of the collision costs (later = less sure)
    w_forecast_collision: float = 60.0  # per step inside the inflated forecast
    w_forecast_margin: float = 3.0  # soft margin (mean over steps of the squared intrusion)
    # static critic
    occupancy_threshold: float = 0.5  # map cells >= this are occupied
    static_from_forecast: bool = True  # scan cells the forecast shows vacated are not walls
    static_tolerance: float = 0.15  # m, a scan cell is a wall's when forecast-occupied this close
    w_static_collision: float = 1000.0  # per step inside the static map (never chosen)
    clearance_max: float = 0.25  # m beyond the footprint, soft static margin
    w_static_margin: float = 0.5
    # path and goal critics
    path_horizon: float = 3.0  # m of the guidance path that are followed
    path_resolution: float = 0.05  # m, cells of the path field
    w_path: float = 1.0  # per m of mean distance to the path
    w_path_angle: float = 0.2
    w_progress: float = 2.0
    w_goal_progress: float = 0.5  # 1 - (|goal| - |goal - x_T|) / reach: the goal's distance gained
    w_goal: float = 1.0
    goal_tolerance: float = 0.25  # m, a state this close to the goal has arrived (the env ends at 0.3 m)
    w_goal_heading: float = 0.0  # heading turned away from the goal's bearing beyond goal_heading_free
    goal_heading_free: float = 1.5708  # rad, headings within this of the goal's bearing cost nothing
    w_forward: float = 0.5
    w_smooth: float = 0.05
    grid: GridSpec = DEFAULT_GRID  # geometry of o_t (and of the forecast unless one is given)
    local_grid: GridSpec = LOCAL_GRID  # geometry of the optional local_map

    def __post_init__(self) -> None:
        object.__setattr__(self, "forecast", as_reading(self.forecast, MPPI_FORECAST))
        self.forecast.check("MPPIParams", SPACE_TIME_MODES)
        if not (self.v_max > 0 >= self.v_cmd_min and self.omega_max > 0 and self.acc_v > 0 and self.acc_omega > 0):
            raise ValueError("MPPIParams: need v_max > 0 >= v_cmd_min and omega_max, acc_v, acc_omega > 0")
        if self.n_steps < 1 or self.batch_size < 1 or self.iterations < 1 or self.substeps < 1 or self.knot_steps < 1:
            raise ValueError("MPPIParams: n_steps, batch_size, iterations, substeps, knot_steps >= 1")
        if not (self.model_dt > 0 and self.dt > 0 and self.temperature > 0):
            raise ValueError("MPPIParams: model_dt, dt and temperature must be > 0")

    @classmethod
    def from_kwargs(cls, **kwargs) -> MPPIParams:
        return from_kwargs(cls, **kwargs)

    @property
    def horizon(self) -> float:
        """s, the length of a control sequence."""
        return self.n_steps * self.model_dt

    @property
    def reach(self) -> float:
        """m, the farthest a sequence can drive (v_max over the horizon)."""
        return self.v_max * self.horizon


@dataclass
class MPPIResult:
    """One MPPI cycle (robot frame)."""

    v: float  # m/s command
    omega: float  # rad/s command
    status: str  # ok | forecast_hit (least-cost sequence still meets the forecast) | brake | no_path
    controls: np.ndarray  # (T, 2) the chosen sequence of reached (v, omega)
    trajectory: np.ndarray  # (T + 1, 3) its states (x, y, yaw), state 0 = robot
    cost: float  # its total cost
    terms: dict[str, float] = field(default_factory=dict)  # its unweighted critics
    samples: np.ndarray | None = None  # (K, T + 1, 3) a few of the last iteration's rollouts, for drawing
    n_rollouts: int = 0  # sequences rolled out this cycle
    chose_sample: bool = False  # a sampled sequence beat the weighted mean
    layers_beyond: int = 0  # steps costed past the forecast horizon (extrapolated or held)

    @property
    def best_trajectory(self) -> np.ndarray:
        return self.trajectory


# -- the model -----------------------------------------------------------------------------------

def rollout(u: np.ndarray, v0: float, w0: float, p: MPPIParams) -> tuple[np.ndarray, np.ndarray]:
    """Drive command sequences (S, T, 2) from the origin through the robot's model.

    Each model step lasts ``model_dt`` and holds its command for ``substeps`` substeps of the
    velocity smoother (:meth:`forte_gym.sim.robot.DiffDriveRobot.step`): the command is clipped
    to [v_cmd_min, v_max] x [-omega_max, omega_max], the velocity moves toward it by at most
    acc * h per substep, the pose follows the exact arc of each substep. Returns ``(reached
    (S, T, 2) the velocity at the end of each step, states (S, T + 1, 3))``, state 0 the origin.
    """
    u = np.asarray(u, dtype=np.float64)
    S, T, _ = u.shape
    n, h = p.substeps, p.model_dt / p.substeps
    dv, dw = p.acc_v * h, p.acc_omega * h
    vc = np.clip(u[..., 0], p.v_cmd_min, p.v_max)
    wc = np.clip(u[..., 1], -p.omega_max, p.omega_max)
    v_sub = np.empty((S, T * n))
    w_sub = np.empty((S, T * n))
    v = np.full(S, float(v0))
    w = np.full(S, float(w0))
    for k in range(T):
        for j in range(n):
            v = np.minimum(np.maximum(vc[:, k], v - dv), v + dv)
            w = np.minimum(np.maximum(wc[:, k], w - dw), w + dw)
            v_sub[:, k * n + j] = v
            w_sub[:, k * n + j] = w
    states = _arcs(v_sub, w_sub, h)[:, ::n]
    reached = np.stack([v_sub[:, n - 1::n], w_sub[:, n - 1::n]], axis=-1)
    return reached, states


def _arcs(v: np.ndarray, w: np.ndarray, h: float) -> np.ndarray:
    """Poses (S, N + 1, 3) from the origin along per-substep arcs of (v, w) (S, N) held ``h`` s:
    the chord v h sinc(w h / 2) at the mid heading (sinc by its series, |w h| <= 0.1 rad here)."""
    S, N = v.shape
    dth = w * h
    chord = v * h * (1.0 - dth * dth / 24.0)
    out = np.zeros((S, N + 1, 3))
    yaw = np.cumsum(dth, axis=1)
    out[:, 1:, 2] = yaw
    mid = yaw - 0.5 * dth
    out[:, 1:, 0] = np.cumsum(chord * np.cos(mid), axis=1)
    out[:, 1:, 1] = np.cumsum(chord * np.sin(mid), axis=1)
    return out


def shift_controls(u: np.ndarray, steps: int = 1) -> np.ndarray:
    """The warm start: the sequence (T, 2) moved ``steps`` steps earlier, its last control repeated."""
    u = np.asarray(u, dtype=np.float64)
    if steps <= 0:
        return u.copy()
    steps = min(steps, len(u) - 1)
    return np.concatenate([u[steps:], np.repeat(u[-1:], steps, axis=0)], axis=0)


def sample_noise(rng: np.random.Generator, n: int, p: MPPIParams, scale: float = 1.0) -> np.ndarray:
    """(n, T, 2) noise smooth in time: N(0, std) at knots every ``knot_steps`` steps, linearly
    interpolated over the steps, plus white noise of ``white_std`` times that scale."""
    T = p.n_steps
    std = scale * np.array([p.std_v, p.std_omega])
    n_knots = -(-T // p.knot_steps) + 1
    knots = rng.standard_normal((n, n_knots, 2)) * std
    t = np.arange(T) / p.knot_steps  # fractional knot index of step k
    i0 = np.minimum(t.astype(np.int64), n_knots - 2)
    a = (t - i0)[None, :, None]
    smooth = (1.0 - a) * knots[:, i0] + a * knots[:, i0 + 1]
    return smooth + p.white_std * std * rng.standard_normal((n, T, 2))


def speed_profiles(p: MPPIParams) -> np.ndarray:
    """(P, T) commanded speeds of the structured sequences (m/s): v_max, 60 %, 30 %, stop, stop for
    0.5 / 1 / 1.5 s then v_max, reverse at v_cmd_min for 0.5 s then v_max."""
    T = p.n_steps
    k = np.arange(T) * p.model_dt
    rows = [np.full(T, p.v_max), np.full(T, 0.6 * p.v_max), np.full(T, 0.3 * p.v_max), np.zeros(T)]
    rows += [np.where(k < t_wait, 0.0, p.v_max) for t_wait in (0.5, 1.0, 1.5)]
    if p.v_cmd_min < 0:
        rows.append(np.where(k < 0.5, p.v_cmd_min, p.v_max))
    return np.stack(rows)


def structured_controls(profiles: np.ndarray, path: np.ndarray, v0: float, w0: float,
                        p: MPPIParams) -> np.ndarray:
    """Path-tracking command sequences (P, T, 2) under the speed ``profiles`` (P, T): each step's
    omega turns toward the path point ``lookahead`` m beyond the nearest one (omega =
    heading_gain * heading error, clipped); reversing steps keep the heading (omega 0). The
    commands are made on a coarse model (one Euler step per model step, the accelerations
    limited per step); :func:`rollout` then drives them exactly."""
    P, T = profiles.shape
    path = np.asarray(path, dtype=np.float64)
    seg = np.hypot(*np.diff(path, axis=0).T)
    s_path = np.concatenate([[0.0], np.cumsum(seg)])
    ss = np.arange(0.0, s_path[-1] + 0.05, 0.05)
    dense = np.stack([np.interp(ss, s_path, path[:, 0]), np.interp(ss, s_path, path[:, 1])], axis=1)
    look = np.minimum(np.searchsorted(ss, ss + p.lookahead), len(ss) - 1)
    u = np.zeros((P, T, 2))
    u[..., 0] = profiles
    x, y, th = np.zeros(P), np.zeros(P), np.zeros(P)
    v, w = np.full(P, float(v0)), np.full(P, float(w0))
    dv, dw, dt = p.acc_v * p.model_dt, p.acc_omega * p.model_dt, p.model_dt
    for k in range(T):
        i = ((dense[None, :, 0] - x[:, None]) ** 2 + (dense[None, :, 1] - y[:, None]) ** 2).argmin(axis=1)
        tx, ty = dense[look[i], 0], dense[look[i], 1]
        err = wrap_angle(np.arctan2(ty - y, tx - x) - th)
        w_cmd = np.where(profiles[:, k] < 0, 0.0, np.clip(p.heading_gain * err, -p.omega_max, p.omega_max))
        u[:, k, 1] = w_cmd
        v = np.clip(profiles[:, k], v - dv, v + dv)
        w = np.clip(w_cmd, w - dw, w + dw)
        th = th + w * dt
        x = x + v * dt * np.cos(th)
        y = y + v * dt * np.sin(th)
    return u


# -- the forecast and the static map -------------------------------------------------------------

def window_grid(half: float, resolution: float) -> GridSpec:
    """A square grid centred on the robot, at least ``half`` m to each side."""
    n = 2 * int(np.ceil(half / resolution))
    return GridSpec(size=n, resolution=resolution, x_min=-0.5 * n * resolution, y_min=-0.5 * n * resolution)


def crop_to_window(layers: np.ndarray, grid: GridSpec, window: GridSpec) -> np.ndarray | None:
    """``layers`` (..., H, W) on ``grid`` cut (and padded with 0 / False, i.e. free) to ``window``
    (same resolution, on the grid's cell lattice); None where the lattices differ."""
    if not np.isclose(grid.resolution, window.resolution):
        return None
    di = (window.x_min - grid.x_min) / grid.resolution
    dj = (window.y_min - grid.y_min) / grid.resolution
    i0, j0 = int(round(di)), int(round(dj))
    if not (np.isclose(di, i0) and np.isclose(dj, j0)):
        return None
    n = window.size
    layers = np.asarray(layers)
    out = np.zeros(layers.shape[:-2] + (n, n), dtype=layers.dtype)
    a0, a1 = max(i0, 0), min(i0 + n, grid.size)
    b0, b1 = max(j0, 0), min(j0 + n, grid.size)
    if a0 < a1 and b0 < b1:
        out[..., a0 - i0:a1 - i0, b0 - j0:b1 - j0] = layers[..., a0:a1, b0:b1]
    return out


def forecast_layers(forecast: np.ndarray, p: MPPIParams, grid: GridSpec | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """The occupied forecast layers and the layer each step's state meets.

    Step k (k = 1 .. n_steps, the state at t + k * model_dt) wants layer round(k * model_dt /
    dt) - 1 (layer 0 is o~_{t+1}); steps past the forecast's L layers meet what
    ``p.forecast.beyond_horizon`` says (:func:`~forte_gym.planning.forecast.read_layers`).
    Returns ``(occupied (L', H, W) bool, layer (n_steps,) int, beyond)``, ``beyond`` the number
    of steps past the horizon."""
    g = p.grid if grid is None else grid
    f = planner_forecast(forecast)
    want = np.maximum(np.rint(np.arange(1, p.n_steps + 1) * p.model_dt / p.dt).astype(np.int64) - 1, 0)
    beyond = int((want >= f.shape[0]).sum())
    occ, layer = read_layers(f >= p.forecast.occupied_threshold, want, p.forecast, g.resolution)
    return occ, layer, beyond


def layer_clearance(occupied: np.ndarray, resolution: float) -> np.ndarray:
    """Distance (m) of every cell centre to the nearest occupied cell centre of its own layer,
    (L, H, W) -> (L, H, W), inf in an empty layer."""
    occ = np.asarray(occupied, dtype=bool)
    out = np.full(occ.shape, np.inf)
    for k in np.flatnonzero(occ.reshape(len(occ), -1).any(axis=1)):
        out[k] = ndimage.distance_transform_edt(~occ[k]) * resolution
    return out


def forecast_step_cost(xy: np.ndarray, clearance: np.ndarray, layer: np.ndarray, grid: GridSpec,
                       p: MPPIParams) -> tuple[np.ndarray, np.ndarray]:
    """Per-step forecast costs of states (S, T, 2), state k (k = 1..T, index k - 1) against
    ``clearance[layer[k - 1]]`` (:func:`layer_clearance` of :func:`forecast_layers`), off the
    grid free. Returns ``(collision (S, T) bool: inside r_f = robot_radius + forecast.margin +
    half a cell, margin (S, T) in [0, 1]: ((r_f + forecast_clearance - c) / forecast_clearance)^2
    outside r_f, 1 inside)``."""
    cells = grid.point_to_cell(xy)
    inb = grid.in_bounds(cells)
    ci = np.clip(cells, 0, grid.size - 1)
    c = np.where(inb, clearance[layer[None, :], ci[..., 0], ci[..., 1]], np.inf)
    r_f = p.robot_radius + p.forecast.margin + 0.5 * grid.resolution
    hit = c < r_f
    if p.forecast_clearance > 0:
        margin = np.clip((r_f + p.forecast_clearance - c) / p.forecast_clearance, 0.0, 1.0) ** 2
    else:
        margin = hit.astype(np.float64)
    return hit, margin


def static_occupancy(static: np.ndarray, static_grid: GridSpec, occ_forecast: np.ndarray | None,
                     forecast_grid: GridSpec | None, p: MPPIParams) -> np.ndarray:
    """(H, W) bool: the scan's occupied cells that are walls for the whole horizon. With
    ``static_from_forecast`` and a forecast, a cell inside the forecast's grid counts only when
    the forecast still shows occupancy within ``static_tolerance`` m of it at the middle or the
    last layer (``occ_forecast`` (L, H', W') on ``forecast_grid``); a vacated cell was a walker."""
    occ = np.asarray(static) >= p.occupancy_threshold
    if not p.static_from_forecast or occ_forecast is None or not occ.any():
        return occ
    L = len(occ_forecast)
    keep = occ_forecast[[L // 2, L - 1]].any(axis=0)
    r = int(np.ceil(p.static_tolerance / forecast_grid.resolution))
    if r > 0:
        keep = ndimage.binary_dilation(keep, iterations=r)
    cells = np.argwhere(occ)
    fc = forecast_grid.point_to_cell(static_grid.cell_to_point(cells))
    inb = forecast_grid.in_bounds(fc)
    ci = np.clip(fc, 0, forecast_grid.size - 1)
    wall = ~inb | keep[ci[:, 0], ci[:, 1]]
    out = np.zeros_like(occ)
    out[cells[wall, 0], cells[wall, 1]] = True
    return out


def static_step_cost(xy: np.ndarray, clearance: np.ndarray, grid: GridSpec,
                     p: MPPIParams) -> tuple[np.ndarray, np.ndarray]:
    """Per-step static costs of states (S, T, 2) against a static clearance field (H, W) m:
    ``(collision (S, T) bool: closer than robot_radius + half a cell, margin (S, T) in [0, 1]:
    1 - (c - r) / clearance_max beyond it)``; off the grid free."""
    c = lookup(clearance, xy, grid, outside=np.inf)
    r = p.robot_radius + 0.5 * grid.resolution
    hit = c < r
    margin = np.clip(1.0 - (c - r) / max(p.clearance_max, 1e-6), 0.0, 1.0)
    return hit, margin


# -- the path --------------------------------------------------------------------------------------

def truncate_path(path: np.ndarray, horizon: float) -> np.ndarray:
    """The first ``horizon`` m of a polyline (n, 2) (at least two points)."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = int(np.searchsorted(s, horizon, side="right"))
    return path[: max(n, 2)]


class PathField:
    """Distance (m), arc length (m) and tangent yaw (rad) of the nearest point of a guidance path,
    on a fine grid around the robot (``resolution`` m cells, ``half`` m to each side), for O(1)
    lookups of every state. The path is resampled every half cell; off the field a point reads
    the border cell, its distance grown by how far it lies beyond."""

    def __init__(self, path: np.ndarray, half: float, resolution: float) -> None:
        path = np.asarray(path, dtype=np.float64)
        seg = np.hypot(*np.diff(path, axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(s[-1])
        n = max(int(np.ceil(self.length / (0.5 * resolution))), 1) + 1
        ss = np.linspace(0.0, self.length, n)
        pts = np.stack([np.interp(ss, s, path[:, 0]), np.interp(ss, s, path[:, 1])], axis=1)
        k = np.clip(np.searchsorted(s, ss, side="right") - 1, 0, len(seg) - 1)
        d = np.diff(path, axis=0)[k]
        yaw = np.arctan2(d[:, 1], d[:, 0])
        size = int(np.ceil(2 * half / resolution))
        self.grid = GridSpec(size=size, resolution=resolution, x_min=-half, y_min=-half)
        cells = self.grid.point_to_cell(pts)
        inb = self.grid.in_bounds(cells)
        self.end = path[-1].copy()
        s_cell = np.full((size, size), np.inf)
        yaw_cell = np.zeros((size, size))
        if not inb.any():  # the path lies off the field: fall back to its start
            cells, ss, yaw, inb = self.grid.point_to_cell(path[:1]), ss[:1], yaw[:1], np.array([True])
            cells = np.clip(cells, 0, size - 1)
        ci, ss, yaw = cells[inb][::-1], ss[inb][::-1], yaw[inb][::-1]  # reversed: the first visit wins
        s_cell[ci[:, 0], ci[:, 1]] = ss
        yaw_cell[ci[:, 0], ci[:, 1]] = yaw
        on = np.isfinite(s_cell)
        dist, (ii, jj) = ndimage.distance_transform_edt(~on, return_indices=True)
        self.dist = dist * resolution
        self.s = s_cell[ii, jj]
        self.yaw = yaw_cell[ii, jj]

    def lookup(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(distance m, arc length m, tangent yaw rad) at robot-frame points (..., 2)."""
        g = self.grid
        cells = g.point_to_cell(pts)
        ci = np.clip(cells, 0, g.size - 1)
        out = np.hypot(*((cells - ci) * g.resolution).transpose(-1, *range(cells.ndim - 1)))
        i, j = ci[..., 0], ci[..., 1]
        return self.dist[i, j] + out, self.s[i, j], self.yaw[i, j]


# -- critics -----------------------------------------------------------------------------------------

@dataclass
class CostMaps:
    """What one cycle's critics read (built once per cycle)."""

    path: PathField
    goal: np.ndarray | None  # (2,) m, robot frame, when within reach; else None
    goal_far: np.ndarray | None  # (2,) m, robot frame, the goal wherever it is (None: unknown)
    static_clearance: np.ndarray | None  # (H, W) m on static_grid
    static_grid: GridSpec
    forecast_clearance: np.ndarray | None  # (L', H', W') m
    forecast_layer: np.ndarray | None  # (T,) int
    forecast_grid: GridSpec
    s_ref: float  # m, the arc length v_max allows over the horizon (at most the path's)


def cost_terms(reached: np.ndarray, states: np.ndarray, w_prev: float, maps: CostMaps,
               p: MPPIParams) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """The unweighted critics (S,) of rolled-out sequences (see the module docstring), and the
    per-step forecast and static collisions ``(terms, forecast_hit (S, T), static_hit (S, T))``."""
    S, T = reached.shape[:2]
    xy = states[:, 1:, :2]
    disc = p.collision_discount ** np.arange(T)
    # a sequence that reaches the goal ends the episode there: later steps cost nothing
    if maps.goal is not None:
        d_goal = np.hypot(xy[..., 0] - maps.goal[0], xy[..., 1] - maps.goal[1])
        d_min = np.minimum.accumulate(d_goal, axis=1)
        live = np.concatenate([np.ones((S, 1), dtype=bool), d_min[:, :-1] > p.goal_tolerance], axis=1)
    else:
        d_min, live = None, np.ones((S, T), dtype=bool)
    if maps.forecast_clearance is not None:
        f_hit, f_margin = forecast_step_cost(xy, maps.forecast_clearance, maps.forecast_layer, maps.forecast_grid, p)
        f_hit &= live
        forecast = (p.w_forecast_collision * (f_hit * disc).sum(axis=1)
                    + p.w_forecast_margin * (f_margin * live).mean(axis=1))
    else:
        f_hit, forecast = np.zeros((S, T), dtype=bool), np.zeros(S)
    if maps.static_clearance is not None:
        s_hit, s_margin = static_step_cost(xy, maps.static_clearance, maps.static_grid, p)
        s_hit &= live
        static = p.w_static_collision * s_hit.sum(axis=1) + p.w_static_margin * (s_margin * live).mean(axis=1)
    else:
        s_hit, static = np.zeros((S, T), dtype=bool), np.zeros(S)
    d, s, tan = maps.path.lookup(xy)
    heading = np.abs(wrap_angle(states[:, 1:, 2] - tan)) / np.pi
    progress = np.clip(1.0 - s[:, -1] / max(maps.s_ref, 1e-6), 0.0, None)
    if d_min is not None:  # the goal within reach: how long it stays unreached, and how far
        goal = np.clip(d_min - p.goal_tolerance, 0.0, None).mean(axis=1) / max(p.reach, 1e-6)
    else:
        goal = np.zeros(S)
    if maps.goal_far is not None and maps.goal is None and p.w_goal_heading > 0:
        bearing = float(np.arctan2(maps.goal_far[1], maps.goal_far[0]))
        off = np.abs(wrap_angle(states[:, 1:, 2] - bearing)) - p.goal_heading_free
        goal_heading = np.clip(off / max(np.pi - p.goal_heading_free, 1e-6), 0.0, None).mean(axis=1)
    else:
        goal_heading = np.zeros(S)
    v = reached[..., 0]
    forward = np.clip(-v, 0.0, None).mean(axis=1) / max(-p.v_cmd_min, 1e-6) if p.v_cmd_min < 0 else np.zeros(S)
    w = np.concatenate([np.full((S, 1), float(w_prev)), reached[..., 1]], axis=1)
    smooth = np.abs(np.diff(w, axis=1)).mean(axis=1) / (p.acc_omega * p.model_dt)
    if maps.goal_far is not None:
        d0 = float(np.hypot(*maps.goal_far))
        d_T = np.hypot(xy[:, -1, 0] - maps.goal_far[0], xy[:, -1, 1] - maps.goal_far[1])
        if d_min is not None:  # arrived: the closest approach counts
            d_T = np.minimum(d_T, d_min[:, -1])
        goal_progress = 1.0 - (d0 - d_T) / max(min(p.reach, d0), 1e-6)
    else:
        goal_progress = np.zeros(S)
    terms = {"forecast": forecast, "static": static, "path": d.mean(axis=1), "path_angle": heading.mean(axis=1),
             "progress": progress, "goal_progress": goal_progress, "goal": goal, "goal_heading": goal_heading, "forward": forward, "smooth": smooth}
    return terms, f_hit, s_hit


def weighted_cost(terms: dict[str, np.ndarray], p: MPPIParams) -> np.ndarray:
    """The total cost (S,): forecast and static are already weighted inside; the rest by ``w_<name>``."""
    return (terms["forecast"] + terms["static"] + p.w_path * terms["path"] + p.w_path_angle * terms["path_angle"]
            + p.w_progress * terms["progress"] + p.w_goal_progress * terms["goal_progress"] + p.w_goal * terms["goal"]
            + p.w_goal_heading * terms["goal_heading"] + p.w_forward * terms["forward"]
            + p.w_smooth * terms["smooth"])


def mppi_weights(costs: np.ndarray, temperature: float) -> np.ndarray:
    """The MPPI weights (S,): exp(-(J - J_min) / temperature), normalized to sum 1."""
    c = np.asarray(costs, dtype=np.float64)
    w = np.exp(-(c - c.min()) / temperature)
    return w / w.sum()


# -- the planner ---------------------------------------------------------------------------------------

class MPPIPlanner:
    """MPPI local planner; keeps its warm start and its random generator between cycles."""

    def __init__(self, params: MPPIParams | None = None, seed: int = 0) -> None:
        self.params = params or MPPIParams()
        self._seed = int(seed)
        self.rng = np.random.default_rng(self._seed)
        self.nominal: np.ndarray | None = None

    def seed(self, seed: int) -> None:
        """Restart the random generator from ``seed`` (the policy does so at every episode)."""
        self._seed = int(seed)
        self.rng = np.random.default_rng(self._seed)

    def reset(self) -> None:
        """Forget the warm start and restart the generator from the last seed."""
        self.nominal = None
        self.rng = np.random.default_rng(self._seed)

    def cost_maps(self, o_t: np.ndarray, forecast: np.ndarray | None, path: np.ndarray, goal: np.ndarray | None,
                  local_map: np.ndarray | None, forecast_grid: GridSpec | None) -> tuple[CostMaps, int]:
        """The cycle's critic inputs (see :class:`CostMaps`) and the steps past the forecast horizon."""
        p = self.params
        fg = p.grid if forecast_grid is None else forecast_grid
        # the critics read the maps only where a state can be: crop them to that window (their
        # clearances are exact there up to the margins) before the distance transforms
        half = p.reach + p.robot_radius + p.forecast.margin + p.forecast_clearance + 0.1
        f_clear = f_layer = occ_f = None
        beyond = 0
        if forecast is not None:
            occ_f, f_layer, beyond = forecast_layers(forecast, p, fg)
            fw = window_grid(half, fg.resolution)
            cropped = crop_to_window(occ_f, fg, fw)
            f_grid = fg if cropped is None else fw
            f_clear = layer_clearance(occ_f if cropped is None else cropped, fg.resolution)
        else:
            f_grid = fg
        static, sg = (o_t, p.grid) if local_map is None else (local_map, p.local_grid)
        static_occ = static_occupancy(static, sg, occ_f, fg, p)
        sw = window_grid(p.reach + p.robot_radius + max(p.clearance_max, 0.0) + 0.1, sg.resolution)
        cropped = crop_to_window(static_occ, sg, sw)
        if cropped is not None:
            static_occ, sg = cropped, sw
        s_clear = obstacle_clearance(static_occ, sg.resolution)
        path = truncate_path(path, p.path_horizon)
        field_ = PathField(path, p.reach + 0.75, p.path_resolution)
        g = None
        if goal is not None and float(np.hypot(*goal[:2])) < p.reach + 0.5:
            g = np.asarray(goal[:2], dtype=np.float64)
        s_ref = min(p.reach, field_.length) if field_.length > 1e-6 else p.reach
        g_far = None if goal is None else np.asarray(goal[:2], dtype=np.float64)
        return CostMaps(field_, g, g_far, s_clear, sg, f_clear, f_layer, f_grid, s_ref), beyond

    def evaluate(self, u: np.ndarray, v0: float, w0: float, maps: CostMaps):
        """Roll out and cost sequences (S, T, 2): ``(reached, states, cost (S,), terms, f_hit, s_hit)``."""
        reached, states = rollout(u, v0, w0, self.params)
        terms, f_hit, s_hit = cost_terms(reached, states, w0, maps, self.params)
        return reached, states, weighted_cost(terms, self.params), terms, f_hit, s_hit

    def initial_nominal(self, path: np.ndarray, v0: float, w0: float) -> np.ndarray:
        """The first cycle's nominal: path tracking at v_max."""
        p = self.params
        return structured_controls(np.full((1, p.n_steps), p.v_max), path, v0, w0, p)[0]

    def plan(self, o_t: np.ndarray, forecast: np.ndarray | None, path_robot_frame: np.ndarray, v_t: float,
             omega_t: float, local_map: np.ndarray | None = None, forecast_grid: GridSpec | None = None,
             goal: np.ndarray | None = None) -> MPPIResult:
        """One MPPI cycle: ``o_t`` (H, W) on ``params.grid``, ``forecast`` (tau, H', W') or None on
        ``forecast_grid`` (None: ``params.grid``), the guidance path (n, 2) m, the measured
        (v_t m/s, omega_t rad/s), the optional robot-centred ``local_map`` (on
        ``params.local_grid``, replacing o_t in the static critic) and the goal (2,) m."""
        p = self.params
        path = np.asarray(path_robot_frame, dtype=np.float64).reshape(-1, 2)
        status = "ok"
        if len(path) < 2 or np.hypot(*(path[-1] - path[0])) < 1e-6:
            status = "no_path"  # no guidance: head for the goal, the forecast still decides the timing
            if goal is None or np.hypot(*goal[:2]) < 1e-6:
                z = np.zeros((p.n_steps, 2))
                reached, states = rollout(z[None], v_t, omega_t, p)
                return MPPIResult(float(reached[0, 0, 0]), float(reached[0, 0, 1]), "no_path", reached[0],
                                  states[0], float("nan"))
            path = np.stack([np.zeros(2), np.asarray(goal[:2], dtype=np.float64)])
        maps, beyond = self.cost_maps(o_t, forecast, path, goal, local_map, forecast_grid)

        shift = max(int(round(p.dt / p.model_dt)), 1)  # model steps one control period executed
        nominal = self.initial_nominal(path, v_t, omega_t) if self.nominal is None else shift_controls(self.nominal, shift)
        fixed = None
        if p.structured:
            fixed = structured_controls(speed_profiles(p), path, v_t, omega_t, p)
        best = (np.inf, None, None, None)  # cost, reached, states, terms of the best sample
        n_rollouts = 0
        samples_draw = None
        for it in range(p.iterations):
            noise = sample_noise(self.rng, p.batch_size, p, p.noise_decay ** it)
            noise[0] = 0.0  # the nominal itself
            u = nominal[None] + noise
            if fixed is not None:
                u = np.concatenate([u, fixed], axis=0)
            reached, states, cost, terms, _, _ = self.evaluate(u, v_t, omega_t, maps)
            n_rollouts += len(u)
            i = int(np.argmin(cost))
            if cost[i] < best[0]:
                best = (float(cost[i]), reached[i], states[i], {k: float(t[i]) for k, t in terms.items()})
            wts = mppi_weights(cost, p.temperature)
            nominal = (wts[:, None, None] * reached).sum(axis=0)
            samples_draw = states[np.argsort(cost)[:8]]
        reached, states, cost, terms, f_hit, s_hit = self.evaluate(nominal[None], v_t, omega_t, maps)
        n_rollouts += 1
        chosen_u, chosen_x, chosen_c = reached[0], states[0], float(cost[0])
        chosen_terms = {k: float(t[0]) for k, t in terms.items()}
        chose_sample = False
        if best[0] < chosen_c:
            chose_sample = True
            chosen_c, chosen_u, chosen_x, chosen_terms = best[0], best[1], best[2], best[3]
            _, _, _, _, f_hit, s_hit = self.evaluate(chosen_u[None], v_t, omega_t, maps)
        inside_now = bool(maps.static_clearance is not None and static_step_cost(
            np.zeros((1, 1, 2)), maps.static_clearance, maps.static_grid, p)[0][0, 0])
        if s_hit[0].any() and not inside_now:  # never drive into the static map: brake (keep turning as planned)
            brake = np.zeros((p.n_steps, 2))
            brake[:, 1] = chosen_u[:, 1]
            r_b, x_b, c_b, t_b, _, s_b = self.evaluate(brake[None], v_t, omega_t, maps)
            if s_b[0].any():
                brake[:, 1] = 0.0
                r_b, x_b, c_b, t_b, _, s_b = self.evaluate(brake[None], v_t, omega_t, maps)
            chosen_u, chosen_x, chosen_c = r_b[0], x_b[0], float(c_b[0])
            chosen_terms = {k: float(t[0]) for k, t in t_b.items()}
            status = "brake"
        elif f_hit[0].any() and status == "ok":
            status = "forecast_hit"
        self.nominal = chosen_u.copy()
        return MPPIResult(float(chosen_u[0, 0]), float(chosen_u[0, 1]), status, chosen_u, chosen_x, chosen_c,
                          chosen_terms, samples_draw, n_rollouts, chose_sample, beyond)
