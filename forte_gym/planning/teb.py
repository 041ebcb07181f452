"""A TEB-like local planner: a timed elastic band solved by sparse nonlinear least squares.

After Roesmann et al. (timed elastic band): the band is ``n_poses`` poses s_i = (x_i, y_i,
theta_i) (s_0 is the robot, fixed at the origin of the robot frame) and ``n_poses - 1`` time
intervals dT_i. Soft constraints, each a weighted residual (hinges ``max(0, .)`` for the
inequalities):

* path following: s_i toward reference points spread evenly (in arc length) along the
  guidance path, the last pose toward the path end (``w_path``, ``w_goal``);
* obstacle clearance on o_t: ``max(0, d_min - D(x_i, y_i))``, D the bilinearly interpolated
  distance field (m) of o_t (``w_obstacle``);
* time-indexed clearance on the forecast: the same against the distance field of the layer
  o~_{t+k}, k = clip(round(t_i / dt), 1, tau), t_i the band's time at s_i (``w_dynamic``);
* velocity limits v_i in [v_min, v_max], |omega_i| <= omega_max (``w_velocity``);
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
from scipy.sparse import csr_matrix, lil_matrix

from forte_gym.config import from_kwargs
from forte_gym.geometry import constant_velocity_pose, se2_inverse, transform_points, wrap_angle
from forte_gym.mapping.grid import DEFAULT_GRID, LOCAL_GRID, GridSpec
from forte_gym.planning.grid_search import obstacle_clearance

__all__ = ["TEBParams", "TEBState", "TEBResult", "TEBPlanner", "init_band_from_path", "teb_sparsity"]


@dataclass(frozen=True)
class TEBParams:
    """Parameters of the TEB-like planner."""

    n_poses: int = 12  # band poses including the robot's
    horizon: float = 1.5  # m, guidance path length the band covers
    v_min: float = 0.0  # m/s (robot allows -0.2; driving forward by default)
    v_max: float = 0.5  # m/s
    omega_max: float = 1.5  # rad/s
    acc_v: float = 1.0  # m/s^2
    acc_omega: float = 3.0  # rad/s^2
    dt: float = 0.1  # s, control period and forecast step
    tau: int = 10  # forecast layers
    dT_min: float = 0.02  # s, bounds of each band interval
    dT_max: float = 1.0  # s
    robot_radius: float = 0.18  # m
    min_obstacle_dist: float = 0.12  # m, wanted clearance beyond the robot radius
    occupancy_threshold: float = 0.5
    forecast_threshold: float = 0.5
    use_forecast: bool = True
    w_path: float = 0.3
    w_goal: float = 3.0
    w_goal_heading: float = 0.2
    w_obstacle: float = 20.0
    w_dynamic: float = 10.0
    w_velocity: float = 10.0
    w_acceleration: float = 3.0
    w_kinematics: float = 30.0
    w_forward: float = 10.0
    w_time: float = 0.5
    max_nfev: int = 10  # least-squares budget per cycle (function evaluations; warm start carries on)
    sparse_jacobian: bool = True  # analytic Jacobian as scipy.sparse CSR + LSMR; False: dense + exact
    reinit_distance: float = 0.3  # m, path-end jump that discards the warm start
    n_check: int = 5  # poses checked against o_t before the command is issued
    grid: GridSpec = DEFAULT_GRID
    local_grid: GridSpec = LOCAL_GRID  # geometry of the optional ``local_map`` passed to plan()

    def __post_init__(self) -> None:
        if self.n_poses < 3:
            raise ValueError("TEBParams.n_poses must be >= 3")
        if not (self.v_max > self.v_min and self.omega_max > 0 and self.acc_v > 0 and self.acc_omega > 0):
            raise ValueError("TEBParams: need v_max > v_min and positive omega_max, acc_v, acc_omega")
        if not 0 < self.dT_min < self.dT_max:
            raise ValueError("TEBParams: need 0 < dT_min < dT_max")

    @classmethod
    def from_kwargs(cls, **kwargs) -> TEBParams:
        return from_kwargs(cls, **kwargs)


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
    """Jacobian pattern of :func:`TEBPlanner` residuals for a band of ``n`` poses."""
    m = n - 1  # free poses 1..n-1, intervals 0..n-2
    nv = 3 * m + m

    def pose(i: int) -> list[int]:
        return [] if i == 0 else [3 * (i - 1), 3 * (i - 1) + 1, 3 * (i - 1) + 2]

    def dtv(i: int) -> list[int]:
        return [3 * m + i]

    rows: list[list[int]] = []
    for _ in range(2):  # path x, y residuals for poses 1..n-1
        pass
    for i in range(1, n):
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

    def _warm(self, path: np.ndarray, delta_pose: np.ndarray | None) -> TEBState | None:
        p, st = self.params, self.state
        if st is None:
            return None
        if delta_pose is None:  # assume the last command was executed for one period
            delta_pose = constant_velocity_pose(np.zeros(3), *self._last_cmd, p.dt)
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

    def plan(
        self,
        o_t: np.ndarray,
        forecast: np.ndarray | None,
        path_robot_frame: np.ndarray,
        v_t: float,
        omega_t: float,
        delta_pose: np.ndarray | None = None,
        local_map: np.ndarray | None = None,
    ) -> TEBResult:
        """One cycle. ``delta_pose`` (3,) is the current robot pose in the previous cycle's
        robot frame (odometry); None assumes the last command was executed for ``dt``.
        ``local_map`` (on ``params.local_grid``, robot-centred, as in DWA) replaces o_t in the
        static clearance term and the final feasibility check when given."""
        p, g = self.params, self.params.grid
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
        warm = self._warm(path, delta_pose)
        st = warm if warm is not None else init_band_from_path(path, p)

        sgrid = g if local_map is None else p.local_grid  # grid of the static layer
        occupied = np.asarray(o_t if local_map is None else local_map) >= p.occupancy_threshold
        d_min = p.robot_radius + p.min_obstacle_dist
        clear = np.minimum(obstacle_clearance(occupied, sgrid.resolution), 2.0 * d_min)
        dyn = None
        if p.use_forecast and forecast is not None:
            f = np.asarray(forecast, dtype=np.float64)
            f = f.mean(axis=0) if f.ndim == 4 else f
            dyn = np.stack([np.minimum(obstacle_clearance(f[k] >= p.forecast_threshold, g.resolution), 2.0 * d_min)
                            for k in range(min(p.tau, f.shape[0]))])
        m = n - 1
        sw = {k: np.sqrt(getattr(p, k)) for k in ("w_path", "w_goal", "w_goal_heading", "w_obstacle", "w_dynamic",
                                                   "w_velocity", "w_acceleration", "w_kinematics", "w_forward", "w_time")}

        def unpack(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            poses = np.vstack([np.zeros((1, 3)), z[: 3 * m].reshape(m, 3)])
            return poses, z[3 * m:]

        nv = 4 * m
        FIX = nv  # dummy column for the fixed pose s_0, dropped from the Jacobian
        seg_i = np.arange(m)
        cx0 = np.where(seg_i == 0, FIX, 3 * (seg_i - 1))  # x_i of segment i (pose i)
        cx1 = 3 * seg_i  # x_{i+1}
        cT = 3 * m + seg_i
        r_obs0 = 2 * m + 1
        r_dyn0 = r_obs0 + m
        r_seg0 = r_dyn0 + m
        r_acc0 = r_seg0 + 5 * m
        r_t0 = r_acc0 + 2 * m
        n_res = r_t0 + m
        cache: dict[str, object] = {}

        def field_grad(f: np.ndarray, xy: np.ndarray, k: np.ndarray | None, g: GridSpec = g):
            u = (xy[:, 0] - g.x_min) / g.resolution - 0.5
            ww = (xy[:, 1] - g.y_min) / g.resolution - 0.5
            inside_u = (u > 0.0) & (u < g.size - 1.000001)
            inside_w = (ww > 0.0) & (ww < g.size - 1.000001)
            u = np.clip(u, 0.0, g.size - 1.000001)
            ww = np.clip(ww, 0.0, g.size - 1.000001)
            i0, j0 = u.astype(np.int64), ww.astype(np.int64)
            fu, fw = u - i0, ww - j0
            if k is None:
                f00, f10, f01, f11 = f[i0, j0], f[i0 + 1, j0], f[i0, j0 + 1], f[i0 + 1, j0 + 1]
            else:
                f00, f10, f01, f11 = f[k, i0, j0], f[k, i0 + 1, j0], f[k, i0, j0 + 1], f[k, i0 + 1, j0 + 1]
            val = (1 - fu) * (1 - fw) * f00 + fu * (1 - fw) * f10 + (1 - fu) * fw * f01 + fu * fw * f11
            gx = ((1 - fw) * (f10 - f00) + fw * (f11 - f01)) / g.resolution * inside_u
            gy = ((1 - fu) * (f01 - f00) + fu * (f11 - f10)) / g.resolution * inside_w
            return val, gx, gy

        def evaluate(z: np.ndarray):
            key = z.tobytes()
            if cache.get("key") == key:
                return cache["r"], cache["J"]
            poses, dts = unpack(z)
            x, y, th = poses[:, 0], poses[:, 1], poses[:, 2]
            dx, dy = np.diff(x), np.diff(y)
            dth = wrap_angle(np.diff(th))
            c, s_ = np.cos(th), np.sin(th)
            fwd = dx * c[:-1] + dy * s_[:-1]
            dist = np.maximum(np.hypot(dx, dy), 1e-9)
            sg = np.where(fwd >= 0, 1.0, -1.0)
            v = sg * dist / dts
            w = dth / dts
            xy = poses[1:, :2]
            rows, cols, vals = [], [], []

            def put(r, cl, vl):
                rows.append(np.broadcast_to(r, np.shape(vl)).ravel())
                cols.append(np.broadcast_to(cl, np.shape(vl)).ravel())
                vals.append(np.asarray(vl, dtype=np.float64).ravel())

            # path following and goal
            wts = np.full(m, sw["w_path"])
            wts[-1] = sw["w_goal"]
            r_path = (wts[:, None] * (xy - ref[1:])).ravel()
            put(2 * seg_i, 3 * seg_i, wts)
            put(2 * seg_i + 1, 3 * seg_i + 1, wts)
            r_gh = sw["w_goal_heading"] * wrap_angle(th[-1] - ref_yaw[-1])
            put(2 * m, 3 * (m - 1) + 2, sw["w_goal_heading"])
            # clearance on o_t and on the time-matched forecast layer
            dval, gx, gy = field_grad(clear, xy, None, sgrid)
            act = (d_min - dval > 0).astype(np.float64)
            r_obs = sw["w_obstacle"] * np.maximum(0.0, d_min - dval)
            put(r_obs0 + seg_i, 3 * seg_i, -sw["w_obstacle"] * act * gx)
            put(r_obs0 + seg_i, 3 * seg_i + 1, -sw["w_obstacle"] * act * gy)
            if dyn is not None:
                k = np.clip(np.floor(np.cumsum(dts) / p.dt + 0.5).astype(np.int64), 1, len(dyn)) - 1
                dval, gx, gy = field_grad(dyn, xy, k)
                act = (d_min - dval > 0).astype(np.float64)
                r_dyn = sw["w_dynamic"] * np.maximum(0.0, d_min - dval)
                put(r_dyn0 + seg_i, 3 * seg_i, -sw["w_dynamic"] * act * gx)
                put(r_dyn0 + seg_i, 3 * seg_i + 1, -sw["w_dynamic"] * act * gy)
            else:
                r_dyn = np.zeros(m)
            # per segment: dv/d(x_i, y_i, x_i+1, y_i+1, T_i), dw/d(th_i, th_i+1, T_i)
            dv_dx1 = sg * dx / (dist * dts)
            dv_dy1 = sg * dy / (dist * dts)
            dv_dT = -v / dts
            dw_dth1 = 1.0 / dts
            dw_dT = -w / dts
            rs = r_seg0 + 5 * seg_i
            sv, sk, sf = sw["w_velocity"], sw["w_kinematics"], sw["w_forward"]
            a_hi = (v > p.v_max).astype(np.float64) * sv
            a_lo = (v < p.v_min).astype(np.float64) * -sv
            for off, a in ((0, a_hi), (1, a_lo)):
                put(rs + off, cx1, a * dv_dx1)
                put(rs + off, cx1 + 1, a * dv_dy1)
                put(rs + off, cx0, -a * dv_dx1)
                put(rs + off, np.where(cx0 == FIX, FIX, cx0 + 1), -a * dv_dy1)
                put(rs + off, cT, a * dv_dT)
            a_w = (np.abs(w) > p.omega_max) * np.sign(w) * sv
            cth0 = np.where(cx0 == FIX, FIX, cx0 + 2)
            put(rs + 2, cx1 + 2, a_w * dw_dth1)
            put(rs + 2, cth0, -a_w * dw_dth1)
            put(rs + 2, cT, a_w * dw_dT)
            cs, ss = c[:-1] + c[1:], s_[:-1] + s_[1:]
            r_kin = sk * (cs * dy - ss * dx)
            cy0 = np.where(cx0 == FIX, FIX, cx0 + 1)
            put(rs + 3, cx1, -sk * ss)
            put(rs + 3, cx0, sk * ss)
            put(rs + 3, cx1 + 1, sk * cs)
            put(rs + 3, cy0, -sk * cs)
            put(rs + 3, cth0, sk * (-s_[:-1] * dy - c[:-1] * dx))
            put(rs + 3, cx1 + 2, sk * (-s_[1:] * dy - c[1:] * dx))
            if p.v_min >= 0:
                r_fwd = sf * np.maximum(0.0, -fwd)
                af = (fwd < 0).astype(np.float64) * -sf
                put(rs + 4, cx1, af * c[:-1])
                put(rs + 4, cx0, -af * c[:-1])
                put(rs + 4, cx1 + 1, af * s_[:-1])
                put(rs + 4, cy0, -af * s_[:-1])
                put(rs + 4, cth0, af * (-dx * s_[:-1] + dy * c[:-1]))
            else:
                r_fwd = np.zeros(m)
            # accelerations, the first against the current (v_t, omega_t)
            vprev = np.concatenate([[v_t], v[:-1]])
            wprev = np.concatenate([[omega_t], w[:-1]])
            tmid = np.concatenate([[dts[0]], 0.5 * (dts[:-1] + dts[1:])])
            av = (v - vprev) / tmid
            aw = (w - wprev) / tmid
            sa = sw["w_acceleration"]
            r_av = sa * np.maximum(0.0, np.abs(av) - p.acc_v)
            r_aw = sa * np.maximum(0.0, np.abs(aw) - p.acc_omega)
            gav = (np.abs(av) > p.acc_v) * np.sign(av) * sa / tmid
            gaw = (np.abs(aw) > p.acc_omega) * np.sign(aw) * sa / tmid
            ra, rw = r_acc0 + 2 * seg_i, r_acc0 + 2 * seg_i + 1
            # + d v_i
            put(ra, cx1, gav * dv_dx1)
            put(ra, cx1 + 1, gav * dv_dy1)
            put(ra, cx0, -gav * dv_dx1)
            put(ra, cy0, -gav * dv_dy1)
            put(ra, cT, gav * (dv_dT - av * np.where(seg_i == 0, 1.0, 0.5)))
            put(rw, cx1 + 2, gaw * dw_dth1)
            put(rw, cth0, -gaw * dw_dth1)
            put(rw, cT, gaw * (dw_dT - aw * np.where(seg_i == 0, 1.0, 0.5)))
            # - d v_{i-1} and the T_{i-1} share of tmid (i >= 1)
            q = seg_i[1:]
            gq, hq = gav[1:], gaw[1:]
            put(ra[1:], cx1[q - 1], -gq * dv_dx1[q - 1])
            put(ra[1:], cx1[q - 1] + 1, -gq * dv_dy1[q - 1])
            put(ra[1:], cx0[q - 1], gq * dv_dx1[q - 1])
            put(ra[1:], cy0[q - 1], gq * dv_dy1[q - 1])
            put(ra[1:], cT[q - 1], gq * (-dv_dT[q - 1] - 0.5 * av[1:]))
            put(rw[1:], cx1[q - 1] + 2, -hq * dw_dth1[q - 1])
            put(rw[1:], cth0[q - 1], hq * dw_dth1[q - 1])
            put(rw[1:], cT[q - 1], hq * (-dw_dT[q - 1] - 0.5 * aw[1:]))
            # time optimality
            r_t = sw["w_time"] * dts
            put(r_t0 + seg_i, cT, np.full(m, sw["w_time"]))

            r = np.concatenate([r_path, [r_gh], r_obs, r_dyn,
                                np.stack([np.maximum(0.0, v - p.v_max) * sv, np.maximum(0.0, p.v_min - v) * sv,
                                          np.maximum(0.0, np.abs(w) - p.omega_max) * sv, r_kin, r_fwd], axis=1).ravel(),
                                np.stack([r_av, r_aw], axis=1).ravel(), r_t])
            rr, cc, vv = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
            J = np.bincount(rr * (nv + 1) + cc, weights=vv, minlength=n_res * (nv + 1)).reshape(n_res, nv + 1)[:, :nv]
            if p.sparse_jacobian:
                J = csr_matrix(J)
            cache.update(key=key, r=r, J=J)
            return r, J

        z0 = np.concatenate([st.poses[1:].ravel(), st.dts])
        lb = np.concatenate([np.full(3 * m, -np.inf), np.full(m, p.dT_min)])
        ub = np.concatenate([np.full(3 * m, np.inf), np.full(m, p.dT_max)])
        z0 = np.clip(z0, lb + 1e-9, ub - 1e-9)
        self.last_problem = (evaluate, z0.copy(), (lb, ub))  # residuals+Jacobian, for tests/debugging
        t1 = time.perf_counter()
        sol = least_squares(lambda z: evaluate(z)[0], z0, jac=lambda z: evaluate(z)[1], bounds=(lb, ub),
                            method="trf", max_nfev=p.max_nfev, x_scale="jac", xtol=1e-4, ftol=1e-4, gtol=1e-6,
                            tr_solver="lsmr" if p.sparse_jacobian else "exact")
        t2 = time.perf_counter()
        poses, dts = unpack(sol.x)
        poses[:, 2] = wrap_angle(poses[:, 2])
        dx, dy = np.diff(poses[:, 0]), np.diff(poses[:, 1])
        fwd = dx * np.cos(poses[:-1, 2]) + dy * np.sin(poses[:-1, 2])
        vel = np.column_stack([np.where(fwd >= 0, 1.0, -1.0) * np.hypot(dx, dy) / dts,
                               wrap_angle(np.diff(poses[:, 2])) / dts])
        self.state = TEBState(poses.copy(), dts.copy(), path[-1].copy())
        status = "ok"
        chk = poses[1: 1 + p.n_check, :2]
        cells = sgrid.point_to_cell(chk)
        inb = sgrid.in_bounds(cells)
        ci = np.clip(cells, 0, sgrid.size - 1)
        c_at = np.where(inb, obstacle_clearance(occupied, sgrid.resolution)[ci[:, 0], ci[:, 1]], np.inf)
        if np.any(c_at < p.robot_radius + 0.5 * sgrid.resolution):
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
        v = float(np.clip(v, max(p.v_min, v_t - p.acc_v * p.dt), min(p.v_max, v_t + p.acc_v * p.dt)))
        w = float(np.clip(w, max(-p.omega_max, omega_t - p.acc_omega * p.dt), min(p.omega_max, omega_t + p.acc_omega * p.dt)))
        return v, w
