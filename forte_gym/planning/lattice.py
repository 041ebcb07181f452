"""A space-time lattice search on the time-indexed forecast: the second design beside MPPI.

MPPI (:mod:`forte_gym.planning.mppi`) samples command sequences around a warm start and
averages them; where a walker closes in, the few sequences that wait, back off or slip through
a gap are a small share of the batch. This planner enumerates them instead: a time-layered
beam search over the robot's reachable commands, in the manner of the privileged planner's
beam fallback (:mod:`policies.privileged`), but on what FORTE knows: the forecast layers and the
scan, in the robot frame of the cycle. Per cycle:

1. **Motion primitives** (:func:`commands`, :func:`children`): a primitive holds one command for
   a segment of ``segment_steps`` steps of ``model_dt`` (0.5 s): every speed of
   ``speed_levels`` x v_max and v_cmd_min (stop and a small reverse included) with every turn
   rate of ``turn_levels`` x omega_max. Each step goes through the robot's velocity smoother
   and unicycle arcs at ``substeps`` substeps (:func:`advance`: the same operations as
   :func:`forte_gym.planning.mppi.rollout` and the env's
   :class:`~forte_gym.sim.robot.DiffDriveRobot`). One segment is one layer of the search.
2. **Costs per step, in seconds** (:func:`step_costs`): the state reached at step k against the
   forecast layer of that instant and the static map, on MPPI's maps
   (:meth:`~forte_gym.planning.mppi.MPPIPlanner.cost_maps`: beyond the forecast's horizon the
   last layers' motion continued or the last layer held; scan cells the forecast shows vacated
   are a walker's, not a wall's), read through :class:`PaddedLayers`. A step costs
   ``model_dt``; a forecast collision (the footprint on a forecast cell)
   ``w_forecast_collision`` s, discounted by ``collision_discount`` ** (k - 1); a margin band
   around the *moving* forecast cells (:func:`moving_clearance`) up to ``w_forecast_margin`` s
   per step; a static collision ``w_static_collision`` s (never chosen while another plan
   exists), the static margin up to ``w_static_margin`` s; reversing ``w_reverse`` s per step.
   A state within ``goal_tolerance`` of the goal has arrived: later steps cost nothing and it
   leaves the search with its arrival time as its cost.
3. **Cost to go** (:func:`cost_to_go`, :func:`path_progress`): the time to drive what remains
   of the guidance path at v_max (arc length left from the state's projection, plus the
   distance to the path, plus the goal's distance from its end), plus ``turn_weight`` times the
   turn onto its tangent at omega_max. So f = time so far + penalties + cost to go estimates
   the arrival time.
4. **Beam** (:func:`select_beam`) after each segment: duplicates on a (x, y, theta, v, omega)
   lattice (:func:`lattice_keys`) keep their cheapest; ``beam_width`` states go on, a
   ``greedy_share`` by least f and the rest round robin over the groups of
   :func:`diversity_keys` (position square, heading, speed, turn rate), so a state that turned
   away early or slowed down stays beside the ones that rush ahead. The ranking adds the
   **braking foresight** (:func:`braking_risk`): the forecast collisions a state would still
   meet if it braked to a stop now.
5. **Choice**: the least f among the last layer and the arrived states; the command is its
   first step's reached velocity. ``status``: "ok", "arrived", "forecast_hit" (even the chosen
   plan enters the inflated forecast), "brake" (every plan entered the static map: (0, 0)),
   "no_path" (no guidance: the straight line to the goal).

The inner loops (the children and their step costs, the cost to go, the braking foresight, the
beam's selection, the moving cells' distance transform) run as compiled kernels
(:mod:`forte_gym.planning.lattice_kernels`, numba) that compute what the numpy functions here
compute, in the same operations and order, so the plans are the same bit for bit; those
functions (:func:`expand_segment`, :func:`cost_to_go`, :func:`braking_risk`,
:func:`select_beam`) stay as the kernels' references.

The search is deterministic (no sampling, no warm start). Everything is in the robot frame of the cycle
(x forward, y left, m).
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from functools import partial

import numpy as np
from scipy import ndimage

from forte_gym.config import from_kwargs
from forte_gym.geometry import wrap_angle
from forte_gym.mapping.grid import DEFAULT_GRID, LOCAL_GRID, GridSpec
from forte_gym.planning import lattice_kernels as kernels
from forte_gym.planning.forecast import ForecastReading, as_reading
from forte_gym.planning.mppi import (
    SPACE_TIME_MODES,
    CostMaps,
    MPPIParams,
    MPPIPlanner,
    PathField,
    crop_to_window,
    truncate_path,
)
from forte_gym.spec import CONTROL_DT, DEFAULT_ROBOT

__all__ = ["LatticeParams", "LatticeResult", "LatticePlanner", "LATTICE_FORECAST", "children", "step_costs", "cost_to_go",
           "select_beam", "lattice_keys", "diversity_keys", "advance", "forecast_clearance_at", "path_progress",
           "braking_risk", "commands", "moving_clearance", "expand_segment", "KernelInputs", "kernel_inputs",
           "braking_risk_compiled", "select_beam_compiled", "cost_to_go_compiled", "PaddedLayers", "SearchMaps"]


# the lattice's forecast reading: MPPI's (steps past the forecast meet its extrapolated motion)
LATTICE_FORECAST = ForecastReading(beyond_horizon="extrapolate", margin=0.1)


@dataclass(frozen=True)
class LatticeParams:
    """Parameters of the space-time lattice search (the robot's limits and ``dt`` come from the
    robot spec and the policy through ``registry.derived_limits``). The forecast, static and
    path fields mean what MPPI's of the same name mean (:class:`MPPIParams`); ``forecast`` may
    be given as a dict of overrides of :data:`LATTICE_FORECAST`."""

    # robot and time
    v_cmd_min: float = -0.15  # m/s, lowest command (a small reverse)
    v_max: float = DEFAULT_ROBOT.v_max  # m/s
    omega_max: float = DEFAULT_ROBOT.omega_max  # rad/s
    acc_v: float = DEFAULT_ROBOT.acc_v  # m/s^2
    acc_omega: float = DEFAULT_ROBOT.acc_omega  # rad/s^2
    robot_radius: float = DEFAULT_ROBOT.radius  # m
    dt: float = CONTROL_DT  # s, control period = forecast layer spacing
    substeps: int = 2  # velocity-smoother substeps per model step
    model_dt: float = 0.1  # s, one layer of the search
    n_steps: int = 25  # layers (2.5 s)
    # search
    segment_steps: int = 5  # model steps a primitive holds its command (0.5 s): one layer of the search
    speed_levels: tuple[float, ...] = (0.0, 0.5, 1.0)  # commanded speeds / v_max (+ v_cmd_min)
    turn_levels: tuple[float, ...] = (-1.0, -0.6, -0.25, 0.0, 0.25, 0.6, 1.0)  # commanded turn rates / omega_max
    beam_width: int = 192  # states kept per layer
    greedy_share: float = 0.5  # of them, the cheapest by f; the rest round robin over diversity groups
    diversity_cell: float = 0.25  # m, the round robin's squares
    diversity_heading: float = 0.25  # rad, and its heading sectors
    diversity_speed: float = 0.2  # m/s, and its speed bands
    diversity_turn: float = 0.6  # rad/s, and its turn-rate bands
    braking_weight: float = 1.0  # share of the braking foresight in the beam's ranking (0: none)
    xy_res: float = 0.05  # m, duplicate lattice
    heading_res: float = 0.0873  # rad (5 deg), duplicate lattice
    # forecast costs (MPPI's critics)
    forecast: ForecastReading = LATTICE_FORECAST  # how the forecast is read (threshold, margin, past the horizon)
    forecast_clearance: float = 0.6  # m, soft margin beyond forecast.margin
    collision_discount: float = 0.97  # per step
    w_forecast_collision: float = 20.0  # s per step inside the inflated forecast
    w_forecast_margin: float = 1.0  # s per step at full intrusion of the margin band
    margin_moving_only: bool = True  # the margin band around moving forecast cells only (not walls)
    # static costs
    occupancy_threshold: float = 0.5
    static_from_forecast: bool = True
    static_tolerance: float = 0.15  # m
    w_static_collision: float = 1000.0  # s per step inside the static map
    clearance_max: float = 0.25  # m, soft static margin
    w_static_margin: float = 0.05  # s per step at full intrusion
    w_reverse: float = 0.05  # s per step reversing at v_cmd_min
    # path and goal
    path_horizon: float = 3.0  # m of the guidance path followed
    path_resolution: float = 0.05  # m
    turn_weight: float = 0.5  # share of the heading error to the path tangent counted in the cost to go
    goal_tolerance: float = 0.25  # m, a state this close to the goal has arrived
    grid: GridSpec = DEFAULT_GRID
    local_grid: GridSpec = LOCAL_GRID

    def __post_init__(self) -> None:
        object.__setattr__(self, "forecast", as_reading(self.forecast, LATTICE_FORECAST))
        self.forecast.check("LatticeParams", SPACE_TIME_MODES)
        if not (self.v_max > 0 >= self.v_cmd_min and self.omega_max > 0 and self.acc_v > 0 and self.acc_omega > 0):
            raise ValueError("LatticeParams: need v_max > 0 >= v_cmd_min and omega_max, acc_v, acc_omega > 0")
        if (self.n_steps < 1 or self.beam_width < 1 or self.substeps < 1 or self.segment_steps < 1
                or self.n_steps % self.segment_steps or not self.speed_levels or not self.turn_levels):
            raise ValueError("LatticeParams: n_steps, beam_width, substeps, segment_steps >= 1, n_steps a multiple of "
                             "segment_steps, speed_levels and turn_levels not empty")
        if not (self.model_dt > 0 and self.dt > 0 and self.xy_res > 0 and self.heading_res > 0
                and self.diversity_cell > 0 and self.diversity_heading > 0 and self.diversity_speed > 0 and self.diversity_turn > 0
                and 0.0 <= self.greedy_share <= 1.0):
            raise ValueError("LatticeParams: model_dt, dt, xy_res, heading_res and the diversity_* sizes > 0, "
                             "greedy_share in [0, 1]")

    @classmethod
    def from_kwargs(cls, **kwargs) -> LatticeParams:
        return from_kwargs(cls, **kwargs)

    def maps_params(self) -> MPPIParams:
        """The same maps and critics as MPPI's (the fields both dataclasses share)."""
        names = {f.name for f in fields(MPPIParams)}
        return MPPIParams(**{f.name: getattr(self, f.name) for f in fields(self) if f.name in names})


@dataclass
class LatticeResult:
    """One cycle of the lattice search (robot frame)."""

    v: float  # m/s command
    omega: float  # rad/s command
    status: str  # ok | arrived (the plan reaches the goal) | forecast_hit | brake | no_path
    controls: np.ndarray  # (T, 2) the chosen sequence of reached (v, omega)
    trajectory: np.ndarray  # (T + 1, 3) its states (x, y, yaw), state 0 = robot
    cost: float  # s, its f (time so far + penalties + cost to go)
    n_expanded: int = 0  # states expanded this cycle
    layers_beyond: int = 0  # layers costed past the forecast horizon

    @property
    def best_trajectory(self) -> np.ndarray:
        return self.trajectory


# -- the search's pieces ---------------------------------------------------------------------------

def commands(p: LatticeParams) -> np.ndarray:
    """The primitives' commands (C, 2): every speed of ``speed_levels`` (fractions of v_max, and
    v_cmd_min when it reverses) with every turn rate of ``turn_levels`` (fractions of omega_max)."""
    v = [f * p.v_max for f in p.speed_levels] + ([p.v_cmd_min] if p.v_cmd_min < 0 else [])
    w = [f * p.omega_max for f in p.turn_levels]
    return np.array([(vv, ww) for vv in v for ww in w], dtype=np.float64)


def children(X: np.ndarray, p: LatticeParams, cmds: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Every state (N, 5) = (x, y, theta, v, omega) driven ``segment_steps`` steps of ``model_dt``
    under each command of :func:`commands` held for the segment (the velocity smoother moves
    the reached velocity toward it under the acceleration limits). Returns ``(states (N * C,
    segment_steps, 5) after each step, parent (N * C,) int)``; a state's v, omega are the
    velocities reached at that step (commanding them drives the same step)."""
    X = np.asarray(X, dtype=np.float64)
    cmds = commands(p) if cmds is None else cmds
    C = len(cmds)
    parent = np.repeat(np.arange(len(X)), C)
    vc, wc = np.tile(cmds[:, 0], len(X)), np.tile(cmds[:, 1], len(X))
    Y = X[parent]
    out = np.empty((len(Y), p.segment_steps, 5))
    for j in range(p.segment_steps):
        Y = advance(Y, vc, wc, p)
        out[:, j] = Y
    return out, parent


def advance(X: np.ndarray, v_cmd: np.ndarray, w_cmd: np.ndarray, p: LatticeParams) -> np.ndarray:
    """States (N, 5) one ``model_dt`` step on under commands (N,) already within the limits:
    ``substeps`` substeps of the velocity smoother (a_v h, a_omega h per substep) and the exact
    unicycle arc (the chord v h sinc(omega h / 2) at the mid heading, sinc by its series)."""
    x, y, th, v, w = X[:, 0], X[:, 1], X[:, 2], X[:, 3], X[:, 4]
    h = p.model_dt / p.substeps
    sv, sw = p.acc_v * h, p.acc_omega * h
    for _ in range(p.substeps):
        v = np.minimum(np.maximum(v_cmd, v - sv), v + sv)
        w = np.minimum(np.maximum(w_cmd, w - sw), w + sw)
        dth = w * h
        chord = v * h * (1.0 - dth * dth / 24.0)
        mid = th + 0.5 * dth
        x = x + chord * np.cos(mid)
        y = y + chord * np.sin(mid)
        th = th + dth
    out = np.empty((len(X), 5))
    out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4] = x, y, th, v, w
    return out


class PaddedLayers:
    """Layers (L, n, n) (or one (n, n)) on a square grid, padded by one cell of ``outside`` and
    flattened, so that a point anywhere reads its cell's value with two floors, a clip and one
    index (a point off the grid reads the padding: ``outside``)."""

    def __init__(self, layers: np.ndarray, grid: GridSpec, outside: float = np.inf) -> None:
        layers = np.asarray(layers, dtype=np.float64)
        layers = layers[None] if layers.ndim == 2 else layers
        n = grid.size
        pad = np.full((len(layers), n + 2, n + 2), outside)
        pad[:, 1:-1, 1:-1] = layers
        self.flat = pad.reshape(-1)
        self.width, self.stride, self.n = n + 2, (n + 2) ** 2, n
        self.x0, self.y0, self.res = grid.x_min, grid.y_min, grid.resolution
        # the same, as the compiled kernels read it (lattice_kernels.cell_index)
        self.geo = (int(self.width), int(self.stride), int(self.n), float(self.x0), float(self.y0), float(self.res))

    def index(self, xy: np.ndarray) -> np.ndarray:
        """Flat cell index (within a layer) of points (..., 2)."""
        i = np.clip(np.floor((xy[..., 0] - self.x0) / self.res), -1, self.n).astype(np.int64) + 1
        j = np.clip(np.floor((xy[..., 1] - self.y0) / self.res), -1, self.n).astype(np.int64) + 1
        return i * self.width + j

    def at(self, index: np.ndarray, layer) -> np.ndarray:
        """Values at flat cell ``index`` of ``layer`` (an int or an array broadcasting with it)."""
        return self.flat[np.asarray(layer) * self.stride + index]


@dataclass
class SearchMaps:
    """What one cycle's search reads: MPPI's maps (:meth:`MPPIPlanner.cost_maps`) and their
    clearance fields as :class:`PaddedLayers`: ``forecast`` (every forecast cell), ``moving``
    (the cells not in the static map, :func:`moving_clearance`), ``static`` (the static map),
    each None when absent; ``layer`` (T,) the forecast layer of each step."""

    maps: CostMaps
    forecast: PaddedLayers | None
    moving: PaddedLayers | None
    static: PaddedLayers | None
    layer: np.ndarray | None


def forecast_clearance_at(X: np.ndarray, k: int, sm: SearchMaps) -> np.ndarray:
    """Distance (m) from states (N, 5) reached at step k (1-based) to the nearest occupied cell
    centre of the forecast layer of that step (inf off the grid or without a forecast)."""
    if sm.forecast is None:
        return np.full(len(X), np.inf)
    return sm.forecast.at(sm.forecast.index(X[:, :2]), sm.layer[k - 1])


def moving_clearance(maps: CostMaps) -> np.ndarray | None:
    """Clearance layers (L', H', W') m like ``maps.forecast_clearance`` but to the forecast cells
    that are not in the static map (dilated by one cell): the walkers, not the walls (which the
    oracle's and the learned forecasts show too). None without a forecast, a static map or a
    shared cell lattice."""
    if maps.forecast_clearance is None or maps.static_clearance is None:
        return None
    static = crop_to_window(maps.static_clearance <= 0.0, maps.static_grid, maps.forecast_grid)
    if static is None:
        return None
    static = ndimage.binary_dilation(static, iterations=1)
    # mppi.layer_clearance, by the compiled exact distance transform (the same values)
    return kernels.layer_clearance(np.ascontiguousarray((maps.forecast_clearance <= 0.0) & ~static[None]),
                                   float(maps.forecast_grid.resolution))


def step_costs(X: np.ndarray, k: int, sm: SearchMaps, p: LatticeParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Costs (s) of states (N, 5) reached at step k (1-based) against the forecast layer of that
    step and the static map: ``(cost (N,), forecast_hit (N,) bool, static_hit (N,) bool)``.

    Against the forecast, with c the clearance to the layer's nearest occupied cell centre:
    c < r_c = robot_radius + half a cell is a collision (the footprint meets a forecast cell):
    ``w_forecast_collision`` s, discounted by ``collision_discount`` ** (k - 1); below r_c + b,
    b = ``forecast.margin`` + ``forecast_clearance``, a penalty ``w_forecast_margin`` * ((r_c +
    b - c) / b)^2, so the deeper a state cuts into the margin, the more it costs.
    ``forecast_hit`` is c < r_c + forecast.margin (MPPI's inflated occupancy). With ``sm.moving`` (:func:`moving_clearance`)
    the margin is measured to the moving cells only: walls keep the static margin, so a doorway
    is no wider a detour than it is. Against the static map (MPPI's ``static_step_cost``):
    closer than robot_radius + half a cell is a collision (``w_static_collision``), then a soft
    margin of ``clearance_max`` m (``w_static_margin``)."""
    N = len(X)
    cost = np.full(N, p.model_dt)
    xy = X[:, :2]
    f_hit = np.zeros(N, dtype=bool)
    if sm.forecast is not None:
        fi = sm.forecast.index(xy)
        layer = sm.layer[k - 1]
        c = sm.forecast.at(fi, layer)
        r_c = p.robot_radius + 0.5 * sm.forecast.res
        band = p.forecast.margin + p.forecast_clearance
        f_hit = c < r_c + p.forecast.margin
        cost += (p.w_forecast_collision * p.collision_discount ** (k - 1)) * (c < r_c)
        if band > 0:
            cm = c if sm.moving is None else sm.moving.at(fi, layer)
            cost += p.w_forecast_margin * np.clip((r_c + band - cm) / band, 0.0, 1.0) ** 2
    s_hit = np.zeros(N, dtype=bool)
    if sm.static is not None:
        cs = sm.static.at(sm.static.index(xy), 0)
        r_s = p.robot_radius + 0.5 * sm.static.res
        s_hit = cs < r_s
        cost += p.w_static_collision * s_hit + p.w_static_margin * np.clip(
            1.0 - (cs - r_s) / max(p.clearance_max, 1e-6), 0.0, 1.0)
    if p.v_cmd_min < 0:
        cost += p.w_reverse * np.clip(-X[:, 3], 0.0, None) / -p.v_cmd_min
    return cost, f_hit, s_hit


def path_progress(xy: np.ndarray, field: PathField, path: np.ndarray,
                  s_path: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (N, 2) against the guidance path (n, 2) (arc lengths ``s_path`` (n,)): ``(distance
    (N,) m, arc length (N,) m, tangent yaw (N,) rad)`` of the nearest path point. The path field
    gives the nearest point's arc length and tangent on its grid; the point's offset from there
    along the tangent refines the arc length and the distance, so both are continuous in the
    point (a few centimetres more progress always count)."""
    _, s, tan = field.lookup(xy)
    foot = np.stack([np.interp(s, s_path, path[:, 0]), np.interp(s, s_path, path[:, 1])], axis=1)
    rel = xy - foot
    c, si = np.cos(tan), np.sin(tan)
    along = rel[:, 0] * c + rel[:, 1] * si
    return np.abs(rel[:, 1] * c - rel[:, 0] * si), s + along, tan


def cost_to_go(X: np.ndarray, sm: SearchMaps, path: np.ndarray, s_path: np.ndarray, goal_beyond: float,
               p: LatticeParams) -> np.ndarray:
    """Lower bound (s) on the time still to drive from states (N, 5): what remains of the
    guidance ``path`` (its arc length left + the distance to it + ``goal_beyond`` m, the goal's
    distance from the path's end) at v_max, plus ``turn_weight`` times the turn onto the path's
    tangent at omega_max."""
    d, s, tan = path_progress(X[:, :2], sm.maps.path, path, s_path)
    rest = np.clip(s_path[-1] - s, 0.0, None) + d + goal_beyond
    turn = np.abs(wrap_angle(X[:, 2] - tan)) / p.omega_max
    return rest / p.v_max + p.turn_weight * turn


def cost_to_go_compiled(X: np.ndarray, sm: SearchMaps, path: np.ndarray, s_path: np.ndarray, goal_beyond: float,
                        p: LatticeParams) -> np.ndarray:
    """:func:`cost_to_go` by the compiled kernel (:func:`lattice_kernels.cost_to_go_states`)."""
    field = sm.maps.path
    g = field.grid
    geo = (float(g.x_min), float(g.y_min), float(g.resolution), int(g.size))
    return kernels.cost_to_go_states(np.ascontiguousarray(X, dtype=np.float64), field.s, field.yaw, geo,
                                     np.ascontiguousarray(path[:, 0], dtype=np.float64),
                                     np.ascontiguousarray(path[:, 1], dtype=np.float64),
                                     np.ascontiguousarray(s_path, dtype=np.float64), float(goal_beyond),
                                     (float(p.v_max), float(p.omega_max), float(p.turn_weight)))


def braking_risk(X: np.ndarray, k: int, sm: SearchMaps, p: LatticeParams) -> np.ndarray:
    """The foresight of the beam (s, (N,)): the forecast collisions that states (N, 5) reached at
    step k would still meet if they braked to a stop now (command (0, 0) to the horizon's end),
    at ``w_forecast_collision`` * ``collision_discount`` ** (step - 1) each, times
    ``braking_weight``. A state from which even braking meets a walker (it stands in the
    walker's way) ranks below one that has moved out of it, although the collision itself lies
    beyond the layers searched so far."""
    risk = np.zeros(len(X))
    if sm.forecast is None or k >= p.n_steps:
        return risk
    r_c = p.robot_radius + 0.5 * sm.forecast.res
    # the smoother stops every state within n_stop steps; from then on the pose stays put
    dv, dw = p.acc_v * p.model_dt, p.acc_omega * p.model_dt
    n_stop = int(np.ceil(max(np.abs(X[:, 3]).max() / dv, np.abs(X[:, 4]).max() / dw, 0.0) - 1e-9))
    zero = np.zeros(len(X))
    Y = X
    kk = k
    for kk in range(k + 1, min(k + n_stop, p.n_steps) + 1):
        Y = advance(Y, zero, zero, p)
        risk += (forecast_clearance_at(Y, kk, sm) < r_c) * p.collision_discount ** (kk - 1)
    rest = np.arange(kk + 1, p.n_steps + 1)
    if len(rest):  # standing still: the same cell in every later layer
        c = sm.forecast.at(sm.forecast.index(Y[:, :2])[None], sm.layer[rest - 1][:, None])
        risk += ((c < r_c) * (p.collision_discount ** (rest - 1))[:, None]).sum(axis=0)
    return p.w_forecast_collision * p.braking_weight * risk


def expand_segment(X: np.ndarray, g: np.ndarray, layer: int, sm: SearchMaps, cmds: np.ndarray, p: LatticeParams):
    """The children of the beam states ``X`` (time so far ``g``) over segment ``layer``:
    ``(states (M, seg, 5), parent (M,), time so far (M,), f_hit (M, seg), s_hit (M, seg),
    arrived_at (M,))``, ``arrived_at`` the step in the segment a child reached the goal (-1:
    not), its hits counted up to that step. The planner runs the same by a compiled kernel
    (:func:`lattice_kernels.expand_segment`); this is its numpy reference."""
    maps, seg = sm.maps, p.segment_steps
    Y, parent = children(X, p, cmds)
    M = len(Y)
    gy = g[parent].copy()
    f_hit = np.zeros((M, seg), dtype=bool)
    s_hit = np.zeros((M, seg), dtype=bool)
    live = np.ones(M, dtype=bool)  # not yet at the goal
    arrived_at = np.full(M, -1)
    for j in range(seg):
        c, f_hit[:, j], s_hit[:, j] = step_costs(Y[:, j], layer * seg + j + 1, sm, p)
        gy += np.where(live, c, 0.0)
        if maps.goal is not None:  # a state at the goal ends the episode: later steps cost nothing
            at = live & (np.hypot(Y[:, j, 0] - maps.goal[0], Y[:, j, 1] - maps.goal[1]) <= p.goal_tolerance)
            arrived_at[at] = j
            live &= ~at
    until = np.arange(seg)[None] <= np.where(arrived_at < 0, seg, arrived_at)[:, None]  # steps up to arrival
    return Y, parent, gy, f_hit & until, s_hit & until, arrived_at


@dataclass
class KernelInputs:
    """One cycle's :class:`SearchMaps` and the parameters as the compiled kernels read them
    (:mod:`forte_gym.planning.lattice_kernels`): each map ``(flat, geo)`` (empty when absent),
    ``layer`` (n_steps,) int64 the forecast layer of each step, ``motion`` and ``costs`` the
    tuples ``kernels.MOTION`` and ``kernels.COSTS`` name, ``disc`` (n_steps,) the collision
    discount ``collision_discount ** (k - 1)`` of each step k by Python's pow (as
    :func:`step_costs` takes it), ``disc_rest`` the same by numpy's (as :func:`braking_risk`'s
    standing still), ``goal`` (2,) m or empty."""

    forecast: tuple[np.ndarray, tuple]
    moving: tuple[np.ndarray, tuple]
    static: tuple[np.ndarray, tuple]
    layer: np.ndarray
    motion: tuple
    costs: tuple
    disc: np.ndarray
    disc_rest: np.ndarray
    goal: np.ndarray


def kernel_inputs(sm: SearchMaps, p: LatticeParams) -> KernelInputs:
    """The :class:`KernelInputs` of a cycle's maps: the constants of :func:`step_costs`,
    :func:`advance` and :func:`braking_risk`, computed as they compute them."""
    def arrays(pl: PaddedLayers | None) -> tuple[np.ndarray, tuple]:
        return (np.zeros(0), (0, 0, 0, 0.0, 0.0, 1.0)) if pl is None else (pl.flat, pl.geo)

    h = p.model_dt / p.substeps
    r_c = 0.0 if sm.forecast is None else p.robot_radius + 0.5 * sm.forecast.res
    r_s = 0.0 if sm.static is None else p.robot_radius + 0.5 * sm.static.res
    band = p.forecast.margin + p.forecast_clearance
    costs = [p.model_dt, r_c, r_c + p.forecast.margin, band, r_c + band, p.w_forecast_collision, p.w_forecast_margin,
             r_s, p.w_static_collision, p.w_static_margin, max(p.clearance_max, 1e-6), p.w_reverse,
             -p.v_cmd_min if p.v_cmd_min < 0 else 0.0, p.goal_tolerance]
    layer = np.zeros(p.n_steps, dtype=np.int64) if sm.layer is None else sm.layer
    goal = np.zeros(0) if sm.maps.goal is None else sm.maps.goal[:2]
    return KernelInputs(arrays(sm.forecast), arrays(sm.moving), arrays(sm.static),
                        np.ascontiguousarray(layer, dtype=np.int64),
                        (int(p.substeps), float(h), float(p.acc_v * h), float(p.acc_omega * h)),
                        tuple(float(c) for c in costs),
                        np.array([p.collision_discount ** (k - 1) for k in range(1, p.n_steps + 1)], dtype=np.float64),
                        np.asarray(p.collision_discount ** (np.arange(1, p.n_steps + 1) - 1), dtype=np.float64),
                        np.ascontiguousarray(goal, dtype=np.float64))


def braking_risk_compiled(X: np.ndarray, k: int, sm: SearchMaps, p: LatticeParams, ki: KernelInputs) -> np.ndarray:
    """:func:`braking_risk` by the compiled kernel (:func:`lattice_kernels.braking_segment`)."""
    if sm.forecast is None or k >= p.n_steps or len(X) < 2:  # one state: numpy's sum of its column is pairwise
        return braking_risk(X, k, sm, p)
    dv, dw = p.acc_v * p.model_dt, p.acc_omega * p.model_dt
    n_stop = int(np.ceil(max(np.abs(X[:, 3]).max() / dv, np.abs(X[:, 4]).max() / dw, 0.0) - 1e-9))
    return kernels.braking_segment(np.ascontiguousarray(X, dtype=np.float64), k, n_stop, p.n_steps, ki.motion,
                                   *ki.forecast, ki.layer, ki.costs[1], ki.disc, ki.disc_rest,
                                   p.w_forecast_collision * p.braking_weight)


def lattice_keys(X: np.ndarray, p: LatticeParams) -> np.ndarray:
    """One int64 per state: its cell of the duplicate lattice (x, y, theta, v, omega)."""
    ix = np.rint(X[:, 0] / p.xy_res).astype(np.int64) + 4096
    iy = np.rint(X[:, 1] / p.xy_res).astype(np.int64) + 4096
    it = np.rint(wrap_angle(X[:, 2]) / p.heading_res).astype(np.int64) + 64
    iv = np.rint(X[:, 3] / (0.5 * p.acc_v * p.model_dt)).astype(np.int64) + 64
    iw = np.rint(X[:, 4] / (0.5 * p.acc_omega * p.model_dt)).astype(np.int64) + 64
    return ((((ix * 8192 + iy) * 128 + it) * 128 + iv) * 128) + iw


def diversity_keys(X: np.ndarray, p: LatticeParams) -> np.ndarray:
    """One int64 per state: its group of the round robin, a ``diversity_cell`` m square, a
    ``diversity_heading`` rad sector of heading, a ``diversity_speed`` m/s band of speed and a
    ``diversity_turn`` rad/s band of turn rate (so the states that turn away early, or slow down,
    keep places beside those that rush on, long before their positions differ)."""
    ix = np.floor(X[:, 0] / p.diversity_cell).astype(np.int64) + 512
    iy = np.floor(X[:, 1] / p.diversity_cell).astype(np.int64) + 512
    it = np.floor(wrap_angle(X[:, 2]) / p.diversity_heading).astype(np.int64) + 64
    iv = np.floor(X[:, 3] / p.diversity_speed).astype(np.int64) + 64
    iw = np.floor(X[:, 4] / p.diversity_turn).astype(np.int64) + 64
    return (((ix * 1024 + iy) * 128 + it) * 128 + iv) * 128 + iw


def select_beam(X: np.ndarray, f: np.ndarray, p: LatticeParams, foresight=None) -> np.ndarray:
    """Indices of the states (N, 5) that go on, cheapest first: duplicates on the lattice keep
    their least f; ``foresight(states) -> (M,)`` (optional) is added to the f of the distinct
    states; then ``greedy_share`` of ``beam_width`` by least f, the rest round robin over the
    groups of :func:`diversity_keys` (each group's cheapest, then each one's second, ...)."""
    order = np.argsort(f, kind="stable")
    _, first = np.unique(lattice_keys(X[order], p), return_index=True)
    idx = order[np.sort(first)]  # distinct states, by f
    if foresight is not None:
        idx = idx[np.argsort(f[idx] + foresight(X[idx]), kind="stable")]
    W = p.beam_width
    if len(idx) <= W:
        return idx
    n_greedy = int(round(p.greedy_share * W))
    greedy, rest = idx[:n_greedy], idx[n_greedy:]
    sq = diversity_keys(X[rest], p)
    by_sq = np.lexsort((np.arange(len(rest)), sq))  # grouped by square, by f inside
    sqs = sq[by_sq]
    start = np.r_[0, np.flatnonzero(np.diff(sqs)) + 1]
    rank = np.arange(len(rest)) - np.repeat(start, np.diff(np.r_[start, len(rest)]))
    rr = by_sq[np.lexsort((by_sq, rank))][: W - n_greedy]  # round robin, cheapest first in each round
    return np.concatenate([greedy, rest[rr]])


def select_beam_compiled(X: np.ndarray, f: np.ndarray, p: LatticeParams, foresight=None) -> np.ndarray:
    """:func:`select_beam` by the compiled kernels (:func:`lattice_kernels.distinct_states`,
    :func:`lattice_kernels.round_robin`): the same states in the same order."""
    X = np.ascontiguousarray(X, dtype=np.float64)
    res = (float(p.xy_res), float(p.heading_res), float(0.5 * p.acc_v * p.model_dt), float(0.5 * p.acc_omega * p.model_dt))
    idx = kernels.distinct_states(X, np.argsort(f, kind="stable"), res)
    if foresight is not None:
        idx = idx[np.argsort(f[idx] + foresight(X[idx]), kind="stable")]
    W = p.beam_width
    if len(idx) <= W:
        return idx
    n_greedy = int(round(p.greedy_share * W))
    cell = (float(p.diversity_cell), float(p.diversity_heading), float(p.diversity_speed), float(p.diversity_turn))
    return np.concatenate([idx[:n_greedy], kernels.round_robin(X, idx[n_greedy:], W - n_greedy, cell)])


# -- the planner -------------------------------------------------------------------------------------

class LatticePlanner:
    """Space-time lattice search on the forecast; stateless between cycles (``reset`` is a no-op)."""

    def __init__(self, params: LatticeParams | None = None) -> None:
        self.params = params or LatticeParams()
        self._maps = MPPIPlanner(self.params.maps_params())  # its cost_maps: MPPI's maps for this search

    def reset(self) -> None:
        pass

    def search_maps(self, o_t: np.ndarray, forecast: np.ndarray | None, path: np.ndarray, goal: np.ndarray | None,
                    local_map: np.ndarray | None, forecast_grid: GridSpec | None) -> tuple[SearchMaps, int]:
        """The cycle's :class:`SearchMaps` (inputs as :meth:`plan`'s) and the steps past the forecast horizon."""
        maps, beyond = self._maps.cost_maps(o_t, forecast, path, goal, local_map, forecast_grid)
        fc = mv = st = None
        if maps.forecast_clearance is not None:
            fc = PaddedLayers(maps.forecast_clearance, maps.forecast_grid)
            moving = moving_clearance(maps) if self.params.margin_moving_only else None
            mv = None if moving is None else PaddedLayers(moving, maps.forecast_grid)
        if maps.static_clearance is not None:
            st = PaddedLayers(maps.static_clearance, maps.static_grid)
        return SearchMaps(maps, fc, mv, st, maps.forecast_layer), beyond

    def plan(self, o_t: np.ndarray, forecast: np.ndarray | None, path_robot_frame: np.ndarray, v_t: float,
             omega_t: float, local_map: np.ndarray | None = None, forecast_grid: GridSpec | None = None,
             goal: np.ndarray | None = None) -> LatticeResult:
        """One cycle, with the inputs of :meth:`MPPIPlanner.plan`: ``o_t`` (H, W) on
        ``params.grid``, ``forecast`` (tau, H', W') or None on ``forecast_grid``, the guidance path
        (n, 2) m, the measured (v_t, omega_t), the optional ``local_map`` and the goal (2,) m."""
        p = self.params
        path = np.asarray(path_robot_frame, dtype=np.float64).reshape(-1, 2)
        status = "ok"
        if len(path) < 2 or np.hypot(*(path[-1] - path[0])) < 1e-6:
            status = "no_path"
            if goal is None or np.hypot(*goal[:2]) < 1e-6:
                return self._hold(v_t, omega_t, "no_path")
            path = np.stack([np.zeros(2), np.asarray(goal[:2], dtype=np.float64)])
        sm, beyond = self.search_maps(o_t, forecast, path, goal, local_map, forecast_grid)
        guide = truncate_path(path, p.path_horizon)  # the path of sm.maps.path
        s_guide = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(guide, axis=0).T))])
        goal_beyond = 0.0 if goal is None else float(np.hypot(*(np.asarray(goal[:2], dtype=np.float64) - guide[-1])))
        layers, arrival, last_f, n_expanded = self.search(sm, guide, s_guide, goal_beyond, v_t, omega_t)
        cost, states, f_hits, s_hits, arrived = _chosen_plan(layers, arrival, last_f, p.n_steps // p.segment_steps)
        if arrived and status == "ok":
            status = "arrived"
        S = np.array(states)
        controls = S[:, 3:5]
        trajectory = np.concatenate([np.zeros((1, 3)), S[:, :3]], axis=0)
        if any(s_hits):
            status = "brake"
            if sm.static is not None and not step_costs(np.zeros((1, 5)), 1, sm, p)[2][0]:
                return self._hold(v_t, omega_t, "brake", n_expanded, beyond, cost)
        elif any(f_hits) and status in ("ok", "arrived"):
            status = "forecast_hit"
        return LatticeResult(float(controls[0, 0]), float(controls[0, 1]), status, controls, trajectory, cost,
                             n_expanded, beyond)

    def search(self, sm: SearchMaps, guide: np.ndarray, s_guide: np.ndarray, goal_beyond: float, v_t: float,
               omega_t: float) -> tuple[list, tuple | None, np.ndarray | None, int]:
        """The beam search from (v_t, omega_t) along ``guide`` (its arc lengths ``s_guide``, the
        goal ``goal_beyond`` m past its end): ``(layers, arrival, last_f, n_expanded)``, ``layers``
        the beam of each segment ``(states (N, seg, 5), parent, f_hit, s_hit)``, ``arrival`` the
        cheapest arrival ``(cost, its layer, step in the segment, (states, parent, f_hit,
        s_hit))`` or None, ``last_f`` the f of the last beam (None when none was kept)."""
        p = self.params
        X = np.array([[0.0, 0.0, 0.0, float(v_t), float(omega_t)]])
        g = np.zeros(1)
        cmds = commands(p)
        ki = kernel_inputs(sm, p)
        n_layers = p.n_steps // p.segment_steps
        layers: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        arrival = None
        n_expanded, last_f = 0, None
        for layer in range(n_layers):
            Y, parent, gy, f_hit, s_hit, arrived_at = self._expand(X, g, layer, sm, cmds, ki)
            n_expanded += len(X)
            done = arrived_at >= 0
            if done.any():
                i = int(np.flatnonzero(done)[np.argmin(gy[done])])
                if arrival is None or gy[i] < arrival[0]:  # this layer's parents are layers[-1]
                    arrival = (float(gy[i]), len(layers), int(arrived_at[i]), (Y[i], int(parent[i]), f_hit[i], s_hit[i]))
            go = ~done
            if not go.any():
                break
            if not go.all():
                Y, parent, gy, f_hit, s_hit = Y[go], parent[go], gy[go], f_hit[go], s_hit[go]
            last = np.ascontiguousarray(Y[:, -1])
            f = gy + cost_to_go_compiled(last, sm, guide, s_guide, goal_beyond, p)
            if arrival is not None and f.min() >= arrival[0]:  # nothing left can arrive sooner
                break
            foresight = None
            if p.braking_weight > 0 and layer + 1 < n_layers:
                foresight = partial(braking_risk_compiled, k=(layer + 1) * p.segment_steps, sm=sm, p=p, ki=ki)
            sel = select_beam_compiled(last, f, p, foresight)
            layers.append((Y[sel], parent[sel], f_hit[sel], s_hit[sel]))
            X, g, last_f = last[sel], gy[sel], f[sel]
        return layers, arrival, last_f, n_expanded

    def _expand(self, X: np.ndarray, g: np.ndarray, layer: int, sm: SearchMaps, cmds: np.ndarray,
                ki: KernelInputs):
        """:func:`expand_segment` by the compiled kernel (:func:`lattice_kernels.expand_segment`)."""
        p = self.params
        return kernels.expand_segment(np.ascontiguousarray(X, dtype=np.float64), np.ascontiguousarray(g, dtype=np.float64),
                                      cmds, p.segment_steps, layer * p.segment_steps, ki.motion, *ki.forecast,
                                      ki.moving[0], *ki.static, ki.layer, ki.costs, ki.disc, ki.goal)

    def _hold(self, v_t: float, omega_t: float, status: str, n_expanded: int = 0, beyond: int = 0,
              cost: float = float("nan")) -> LatticeResult:
        """Brake: command (0, 0) and the states the smoother drives to a stop."""
        p = self.params
        X = np.array([[0.0, 0.0, 0.0, float(v_t), float(omega_t)]])
        states = []
        for _ in range(p.n_steps):
            X = advance(X, np.zeros(1), np.zeros(1), p)
            states.append(X[0])
        S = np.array(states)
        return LatticeResult(0.0, 0.0, status, S[:, 3:5], np.concatenate([np.zeros((1, 3)), S[:, :3]]), cost,
                             n_expanded, beyond)


def _chosen_plan(layers: list, arrival: tuple | None, last_f: np.ndarray | None,
                 n_layers: int) -> tuple[float, list, list, list, bool]:
    """The least f among the last beam and the cheapest arrival (:meth:`LatticePlanner.search`):
    ``(cost, states, forecast hits, static hits, arrived)`` of every step of that plan."""
    if arrival is not None and (last_f is None or len(layers) < n_layers or arrival[0] <= last_f.min()):
        cost, at_layer, j, (Yi, par, fh, sh) = arrival
        states, f_hits, s_hits = _backtrack(layers, at_layer - 1, par)
        return cost, states + list(Yi[:j + 1]), f_hits + list(fh[:j + 1]), s_hits + list(sh[:j + 1]), True
    i = int(np.argmin(last_f))
    states, f_hits, s_hits = _backtrack(layers, len(layers) - 1, i)
    return float(last_f[i]), states, f_hits, s_hits, False


def _backtrack(layers: list, i: int, j: int) -> tuple[list, list, list]:
    """States, forecast hits and static hits of every step from the first to the end of row j of
    layer i (0-based), each layer holding ``(states (N, seg, 5), parent, f_hit (N, seg), s_hit)``."""
    parts = []
    while i >= 0:
        Y, parent, f_hit, s_hit = layers[i]
        parts.append((list(Y[j]), list(f_hit[j]), list(s_hit[j])))
        j = int(parent[j])
        i -= 1
    states, f_hits, s_hits = [], [], []
    for st, fh, sh in parts[::-1]:
        states += st
        f_hits += [bool(x) for x in fh]
        s_hits += [bool(x) for x in sh]
    return states, f_hits, s_hits
