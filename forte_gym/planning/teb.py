"""A TEB-like local planner: a timed elastic band solved by sparse nonlinear least squares.

After Roesmann et al. (timed elastic band): the band is ``n_poses`` poses s_i = (x_i, y_i,
theta_i) (s_0 is the robot, fixed at the origin of the robot frame) and ``n_poses - 1`` time
intervals dT_i. Soft constraints, each a weighted residual (hinges ``max(0, .)`` for the
inequalities):

* path following: s_i toward reference points spread evenly (in arc length) along the
  guidance path, the last pose toward the path end (``w_path``, ``w_goal``);
* obstacle clearance on o_t: ``max(0, d_min - D(x_i, y_i))``, d_min = robot_radius +
  ``min_obstacle_dist``, D the bilinearly interpolated distance field (m) of o_t (``w_obstacle``);
* time-indexed clearance on the forecast: the same hinge with d_min = robot_radius +
  ``forecast.margin`` against the distance field of the layer o~_{t+k}, k = clip(round(t_i /
  dt), 1, tau), t_i the band's time at s_i (``w_dynamic``; poses past the horizon meet the last
  layer, ``forecast.beyond_horizon="hold"``);
* velocity limits v_i in [v_cmd_min, v_max], |omega_i| <= omega_max (``w_velocity``);
* acceleration limits, the first one against the current (v_t, omega_t) (``w_acceleration``);
* differential-drive kinematics (non-holonomic arc condition, ``w_kinematics``);
* forward driving (``w_forward``), time optimality (``w_time * dT_i``).

The problem is solved by ``scipy.optimize.least_squares`` (trust-region reflective) with a
sparse Jacobian pattern (``jac_sparsity``, grouped finite differences) and dT_i bounded to
[dT_min, dT_max]. The planner warm-starts from its last band, moved into the current robot
frame; it re-initialises from the guidance path when the path's end moved by more than
``reinit_distance`` (a topology switch) or on the first cycle. The command is the first
segment's (v_0, omega_0), clipped to the velocity limits and to the dynamic window reachable
from (v_t, omega_t) in one control period. When the first ``n_check`` poses of the band
collide with o_t the planner brakes (status ``"infeasible"``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from forte_gym.geometry import constant_velocity_pose, se2_inverse, transform_points, wrap_angle
from forte_gym.mapping.grid import GridSpec
from forte_gym.planning.collision import lookup
from forte_gym.planning.forecast import planner_forecast
from forte_gym.planning.grid_search import obstacle_clearance
from forte_gym.planning.teb_problem import (
    WEIGHTS,
    BandObjective,
    TEBParams,
    TEBProblem,
    band_index,
    unpack_band,
)

__all__ = ["TEBParams", "TEBState", "TEBResult", "TEBPlanner", "init_band_from_path", "teb_sparsity", "warm_start",
           "static_layer", "forecast_clearance", "build_problem", "initial_guess", "solve_band", "band_velocities",
           "collides_ahead"]


@dataclass
class TEBState:
    """A band in the robot frame of the cycle that produced it."""

    poses: np.ndarray  # (n, 3)
    dts: np.ndarray  # (n - 1,) s
    path_end: np.ndarray  # (2,) guidance path end it was optimised for


@dataclass
class TEBResult:
    v: float  # m/s command
    omega: float  # rad/s command
    status: str  # ok | infeasible | no_path
    poses: np.ndarray  # (n, 3) optimised band
    dts: np.ndarray  # (n - 1,) s
    velocities: np.ndarray  # (n - 1, 2) band (v_i, omega_i)
    warm_started: bool
    nfev: int
    cost: float
    timings: dict[str, float] = field(default_factory=dict)


def _resample(path: np.ndarray, n: int, horizon: float) -> tuple[np.ndarray, np.ndarray]:
    """n points evenly spaced in arc length over the first ``horizon`` m, and their tangents."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    length = min(float(s[-1]), horizon)
    q = np.linspace(0.0, length, n)
    pts = np.stack([np.interp(q, s, path[:, 0]), np.interp(q, s, path[:, 1])], axis=1)
    k = np.clip(np.searchsorted(s, q, side="right") - 1, 0, len(seg) - 1)
    d = path[k + 1] - path[k]
    return pts, np.arctan2(d[:, 1], d[:, 0])


def init_band_from_path(path: np.ndarray, p: TEBParams) -> TEBState:
    """A band along the guidance path: poses on its first ``horizon`` m, dT from v_max."""
    pts, yaw = _resample(path, p.n_poses, p.horizon)
    poses = np.column_stack([pts, yaw])
    poses[0] = 0.0
    seg = np.hypot(*np.diff(pts, axis=0).T)
    dts = np.clip(seg / (0.8 * p.v_max), p.dT_min, p.dT_max)
    return TEBState(poses, dts, path[-1].copy())


def teb_sparsity(n: int) -> lil_matrix:
    """Jacobian pattern of :func:`forte_gym.planning.teb_problem.band_residuals` for a band of ``n`` poses."""
    m = n - 1  # free poses 1..n-1, intervals 0..n-2
    nv = 3 * m + m

    def pose(i: int) -> list[int]:
        return [] if i == 0 else [3 * (i - 1), 3 * (i - 1) + 1, 3 * (i - 1) + 2]

    def dtv(i: int) -> list[int]:
        return [3 * m + i]

    rows: list[list[int]] = []
    for i in range(1, n):  # path x, y residuals for poses 1..n-1
        rows.append([3 * (i - 1)])
        rows.append([3 * (i - 1) + 1])
    rows.append(pose(n - 1)[2:])  # goal heading
    for _ in range(2):  # obstacle on o_t, then time-indexed obstacle on the forecast
        for i in range(1, n):  # (the layer index is piecewise constant in dT: no dT column)
            rows.append(pose(i)[:2])
    for i in range(m):  # v upper, v lower, omega, kinematics, forward
        dep = pose(i) + pose(i + 1) + dtv(i)
        rows.extend([dep] * 5)
    for i in range(m):  # acceleration v and omega
        dep = pose(i) + pose(i + 1) + dtv(i)
        if i > 0:
            dep = pose(i - 1) + dep + dtv(i - 1)
        rows.extend([dep, dep])
    for i in range(m):  # time
        rows.append(dtv(i))
    sp = lil_matrix((len(rows), nv), dtype=np.int8)
    for r, deps in enumerate(rows):
        for c in deps:
            sp[r, c] = 1
    return sp


def warm_start(state: TEBState | None, path: np.ndarray, delta_pose: np.ndarray | None,
               last_cmd: tuple[float, float], p: TEBParams) -> TEBState | None:
    """The last band moved into the current robot frame and resampled to ``n_poses`` along
    what is left of it, extended toward the new path end; None (re-initialise) without a
    band, when the path end moved by more than ``reinit_distance`` (m), or when nothing is
    left. ``delta_pose`` (3,) is the current pose in the last cycle's robot frame; None
    assumes ``last_cmd`` (v m/s, omega rad/s) was executed for one period ``dt``."""
    st = state
    if st is None:
        return None
    if delta_pose is None:  # assume the last command was executed for one period
        delta_pose = constant_velocity_pose(np.zeros(3), *last_cmd, p.dt)
    inv = se2_inverse(np.asarray(delta_pose, dtype=np.float64))
    pts = transform_points(inv, st.poses[:, :2])
    yaw = wrap_angle(st.poses[:, 2] + inv[2])
    end = transform_points(inv, st.path_end[None])[0]
    if np.hypot(*(end - path[-1])) > p.reinit_distance:
        return None
    # drop the poses already passed; keep the band's timing along what is left
    k = int(np.argmin(np.hypot(pts[:, 0], pts[:, 1])))
    k = min(k + 1, len(pts) - 2)
    keep = np.vstack([[0.0, 0.0], pts[k:]])
    keep_yaw = np.concatenate([[0.0], yaw[k:]])
    keep_dt = st.dts[k - 1:] if k >= 1 else st.dts
    keep_dt = keep_dt[: len(keep) - 1]
    if len(keep_dt) < len(keep) - 1:
        keep_dt = np.concatenate([keep_dt, np.full(len(keep) - 1 - len(keep_dt), keep_dt[-1] if len(keep_dt) else p.dT_max)])
    # resample to n poses in arc length, extending the end toward the new path end
    keep = np.vstack([keep, path[-1][None]]) if np.hypot(*(keep[-1] - path[-1])) > 1e-3 else keep
    seg = np.hypot(*np.diff(keep, axis=0).T)
    if len(keep_yaw) < len(keep):
        keep_yaw = np.append(keep_yaw, np.arctan2(*(keep[-1] - keep[-2])[::-1]))
        keep_dt = np.append(keep_dt, seg[-1] / (0.8 * p.v_max))
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] < 1e-6:
        return None
    q = np.linspace(0.0, min(s[-1], p.horizon + 0.2), p.n_poses)
    new_pts = np.stack([np.interp(q, s, keep[:, 0]), np.interp(q, s, keep[:, 1])], axis=1)
    new_yaw = np.interp(q, s, np.unwrap(keep_yaw))
    tcum = np.concatenate([[0.0], np.cumsum(keep_dt)])
    new_t = np.interp(q, s, tcum)
    dts = np.clip(np.diff(new_t), p.dT_min, p.dT_max)
    poses = np.column_stack([new_pts, wrap_angle(new_yaw)])
    poses[0] = 0.0
    return TEBState(poses, dts, path[-1].copy())


def static_layer(o_t: np.ndarray, local_map: np.ndarray | None, p: TEBParams) -> tuple[np.ndarray, GridSpec]:
    """``(clearance (H, W) m to the nearest occupied cell, its grid)`` of o_t, or of the
    robot-centred ``local_map`` when given."""
    sgrid = p.grid if local_map is None else p.local_grid
    occupied = np.asarray(o_t if local_map is None else local_map) >= p.occupancy_threshold
    return obstacle_clearance(occupied, sgrid.resolution), sgrid


def forecast_clearance(forecast: np.ndarray, cap: float, p: TEBParams) -> np.ndarray:
    """(L, H, W) m: clearance to each forecast layer's occupied cells (>=
    ``forecast.occupied_threshold``), capped at ``cap`` m, for the first L = min(tau, layers) layers."""
    f = planner_forecast(forecast)
    return np.stack([np.minimum(obstacle_clearance(f[k] >= p.forecast.occupied_threshold, p.grid.resolution), cap)
                     for k in range(min(p.tau, f.shape[0]))])


def build_problem(ref: np.ndarray, ref_yaw: np.ndarray, static_clearance: np.ndarray, static_grid: GridSpec,
                  forecast: np.ndarray | None, v_t: float, omega_t: float, p: TEBParams,
                  forecast_grid: GridSpec | None = None) -> TEBProblem:
    """The fixed part of one cycle's band optimisation; clearance fields are capped at twice their
    wanted clearance. ``forecast_grid``: the forecast's geometry (None: the forward grid ``p.grid``)."""
    d_min = p.robot_radius + p.min_obstacle_dist
    d_forecast = p.robot_radius + p.forecast.margin
    dyn = forecast_clearance(forecast, 2.0 * d_forecast, p) if p.use_forecast and forecast is not None else None
    return TEBProblem(
        ref=ref, ref_yaw=ref_yaw, clearance=np.minimum(static_clearance, 2.0 * d_min), static_grid=static_grid,
        dynamic=dyn, grid=p.grid if forecast_grid is None else forecast_grid, d_min=d_min, d_forecast=d_forecast,
        v_t=v_t, omega_t=omega_t, params=p,
        sqrt_weights={k: np.sqrt(getattr(p, k)) for k in WEIGHTS}, index=band_index(p.n_poses - 1),
    )


def initial_guess(st: TEBState, p: TEBParams) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """``(z0, (lower, upper))``: the band as the unknowns (see :mod:`.teb_problem`), dT_i
    bounded to [dT_min, dT_max] s and z0 moved just inside the bounds."""
    m = p.n_poses - 1
    z0 = np.concatenate([st.poses[1:].ravel(), st.dts])
    lb = np.concatenate([np.full(3 * m, -np.inf), np.full(m, p.dT_min)])
    ub = np.concatenate([np.full(3 * m, np.inf), np.full(m, p.dT_max)])
    return np.clip(z0, lb + 1e-9, ub - 1e-9), (lb, ub)


def solve_band(objective: BandObjective, z0: np.ndarray, bounds: tuple[np.ndarray, np.ndarray], p: TEBParams):
    """Trust-region reflective least squares within ``max_nfev`` evaluations (scipy's result)."""
    return least_squares(objective.residuals, z0, jac=objective.jacobian, bounds=bounds,
                         method="trf", max_nfev=p.max_nfev, x_scale="jac", xtol=1e-4, ftol=1e-4, gtol=1e-6,
                         tr_solver="lsmr" if p.sparse_jacobian else "exact")


def band_velocities(poses: np.ndarray, dts: np.ndarray) -> np.ndarray:
    """(n - 1, 2) per-segment (v m/s, signed by the driving direction; omega rad/s)."""
    dx, dy = np.diff(poses[:, 0]), np.diff(poses[:, 1])
    fwd = dx * np.cos(poses[:-1, 2]) + dy * np.sin(poses[:-1, 2])
    return np.column_stack([np.where(fwd >= 0, 1.0, -1.0) * np.hypot(dx, dy) / dts,
                            wrap_angle(np.diff(poses[:, 2])) / dts])


def collides_ahead(poses: np.ndarray, static_clearance: np.ndarray, static_grid: GridSpec, p: TEBParams) -> bool:
    """Whether one of the first ``n_check`` band poses after the robot lies closer than
    robot_radius + half a cell (m) to an occupied static cell (off the grid: free)."""
    c_at = lookup(static_clearance, poses[1: 1 + p.n_check, :2], static_grid, outside=np.inf)
    return bool(np.any(c_at < p.robot_radius + 0.5 * static_grid.resolution))


class TEBPlanner:
    """TEB-like planner; keeps the last band for warm starting (``reset`` drops it)."""

    def __init__(self, params: TEBParams | None = None) -> None:
        self.params = params or TEBParams()
        self.state: TEBState | None = None
        self.last_problem = None
        self._last_cmd = (0.0, 0.0)

    def reset(self) -> None:
        self.state = None
        self._last_cmd = (0.0, 0.0)

    def plan(
        self,
        o_t: np.ndarray,
        forecast: np.ndarray | None,
        path_robot_frame: np.ndarray,
        v_t: float,
        omega_t: float,
        delta_pose: np.ndarray | None = None,
        local_map: np.ndarray | None = None,
        forecast_grid: GridSpec | None = None,
    ) -> TEBResult:
        """One cycle. ``delta_pose`` (3,) is the current robot pose in the previous cycle's
        robot frame (odometry); None assumes the last command was executed for ``dt``.
        ``local_map`` (on ``params.local_grid``, robot-centred, as in DWA) replaces o_t in the
        static clearance term and the final feasibility check when given. ``forecast_grid`` is the
        forecast's geometry when it is not the forward grid (e.g. ``WIDE_GRID``)."""
        p = self.params
        t0 = time.perf_counter()
        n = p.n_poses
        path = np.asarray(path_robot_frame, dtype=np.float64).reshape(-1, 2)
        if len(path) < 2 or np.hypot(*(path[-1] - path[0])) < 1e-6:
            self.state = None
            v, w = self._window(0.0, 0.0, v_t, omega_t)
            self._last_cmd = (v, w)
            return TEBResult(v, w, "no_path", np.zeros((n, 3)), np.full(n - 1, p.dT_max),
                             np.zeros((n - 1, 2)), False, 0, np.nan)
        ref, ref_yaw = _resample(path, n, p.horizon)
        warm = warm_start(self.state, path, delta_pose, self._last_cmd, p)
        st = warm if warm is not None else init_band_from_path(path, p)
        clearance, sgrid = static_layer(o_t, local_map, p)
        objective = BandObjective(build_problem(ref, ref_yaw, clearance, sgrid, forecast, v_t, omega_t, p, forecast_grid))
        z0, bounds = initial_guess(st, p)
        self.last_problem = (objective, z0.copy(), bounds)  # the cycle's problem, for analysis and tests
        t1 = time.perf_counter()
        sol = solve_band(objective, z0, bounds, p)
        t2 = time.perf_counter()
        poses, dts = unpack_band(sol.x, n - 1)
        poses[:, 2] = wrap_angle(poses[:, 2])
        vel = band_velocities(poses, dts)
        self.state = TEBState(poses.copy(), dts.copy(), path[-1].copy())
        status = "ok"
        if collides_ahead(poses, clearance, sgrid, p):
            status = "infeasible"
            v, w = self._window(0.0, 0.0, v_t, omega_t)
            self.state = None
        else:
            v, w = self._window(float(vel[0, 0]), float(vel[0, 1]), v_t, omega_t)
        self._last_cmd = (v, w)
        return TEBResult(v, w, status, poses, dts, vel, warm is not None, int(sol.nfev), float(sol.cost),
                         {"setup": t1 - t0, "solve": t2 - t1, "total": time.perf_counter() - t0})

    def _window(self, v: float, w: float, v_t: float, omega_t: float) -> tuple[float, float]:
        """Clip a command to the limits and to what one period of acceleration reaches."""
        p = self.params

        def clip(x: float, x_t: float, a: float, lo: float, hi: float) -> float:
            # a limit outside the reachable window: as close as reachable
            r_lo, r_hi = max(lo, x_t - a), min(hi, x_t + a)
            return float(np.clip(x, r_lo, r_hi)) if r_lo <= r_hi else (r_hi if x_t < lo else r_lo)

        return (clip(v, v_t, p.acc_v * p.dt, p.v_cmd_min, p.v_max),
                clip(w, omega_t, p.acc_omega * p.dt, -p.omega_max, p.omega_max))
