"""The TEB-like planner's least-squares problem: residuals and analytic Jacobian of a band.

The unknowns ``z`` are the free poses s_1..s_{n-1} (x m, y m, theta rad; s_0 is the robot,
fixed at the origin) followed by the intervals dT_0..dT_{n-2} (s): ``z = (x_1, y_1, th_1,
..., x_{n-1}, y_{n-1}, th_{n-1}, dT_0, ..., dT_{n-2})``, 4 (n - 1) values. Residual rows, in
order (m = n - 1; see :mod:`forte_gym.planning.teb` for the terms):

* ``2 m`` path following (x, y of poses 1..n-1; the last pose toward the path end), then
  ``1`` goal heading;
* ``m`` clearance on o_t, ``m`` time-indexed clearance on the forecast (zero without one);
* ``5 m`` per segment i: v_i above v_max, v_i below v_cmd_min, |omega_i| above omega_max,
  kinematics, forward driving;
* ``2 m`` accelerations (v, omega) per segment, the first against (v_t, omega_t);
* ``m`` time optimality.

:func:`band_residuals` is a pure function of ``z`` and a :class:`TEBProblem` (what one
cycle's optimisation holds fixed); its sparsity pattern is
:func:`forte_gym.planning.teb.teb_sparsity`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix

from forte_gym.config import from_kwargs
from forte_gym.geometry import wrap_angle
from forte_gym.mapping.grid import DEFAULT_GRID, LOCAL_GRID, GridSpec
from forte_gym.planning.forecast import ForecastReading, as_reading
from forte_gym.spec import CONTROL_DT, DEFAULT_ROBOT

__all__ = ["TEBParams", "TEB_FORECAST", "TEBProblem", "BandIndex", "band_index", "unpack_band", "forecast_layer", "interpolate_field", "band_residuals",
           "BandObjective", "WEIGHTS"]

# the band's forecast reading: poses past the horizon meet the last layer (the only mode the
# band's forecast term implements), kept robot_radius + 0.12 m from forecast occupancy
TEB_FORECAST = ForecastReading(beyond_horizon="hold", margin=0.12)


@dataclass(frozen=True)
class TEBParams:
    """Parameters of the TEB-like planner. ``forecast`` may be given as a dict of overrides of
    :data:`TEB_FORECAST`; its ``margin`` is the forecast term's wanted clearance beyond the
    robot radius, as ``min_obstacle_dist`` is o_t's."""

    n_poses: int = 12  # band poses including the robot's
    horizon: float = 1.5  # m, guidance path length the band covers
    v_cmd_min: float = 0.0  # m/s, lowest band speed (the robot allows -0.2; forward by default)
    v_max: float = DEFAULT_ROBOT.v_max  # m/s
    omega_max: float = DEFAULT_ROBOT.omega_max  # rad/s
    acc_v: float = DEFAULT_ROBOT.acc_v  # m/s^2
    acc_omega: float = DEFAULT_ROBOT.acc_omega  # rad/s^2
    dt: float = CONTROL_DT  # s, control period and forecast step
    tau: int = 10  # forecast layers
    dT_min: float = 0.02  # s, bounds of each band interval
    dT_max: float = 1.0  # s
    robot_radius: float = DEFAULT_ROBOT.radius  # m
    min_obstacle_dist: float = 0.12  # m, wanted clearance from o_t beyond the robot radius
    occupancy_threshold: float = 0.5
    use_forecast: bool = True
    forecast: ForecastReading = TEB_FORECAST  # how the forecast is read (threshold, margin)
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
        object.__setattr__(self, "forecast", as_reading(self.forecast, TEB_FORECAST))
        self.forecast.check("TEBParams", ("hold",))
        if self.n_poses < 3:
            raise ValueError("TEBParams.n_poses must be >= 3")
        if not (self.v_max > self.v_cmd_min and self.omega_max > 0 and self.acc_v > 0 and self.acc_omega > 0):
            raise ValueError("TEBParams: need v_max > v_cmd_min and positive omega_max, acc_v, acc_omega")
        if not 0 < self.dT_min < self.dT_max:
            raise ValueError("TEBParams: need 0 < dT_min < dT_max")

    @classmethod
    def from_kwargs(cls, **kwargs) -> TEBParams:
        return from_kwargs(cls, **kwargs)


WEIGHTS = ("w_path", "w_goal", "w_goal_heading", "w_obstacle", "w_dynamic", "w_velocity", "w_acceleration",
           "w_kinematics", "w_forward", "w_time")


@dataclass(frozen=True)
class BandIndex:
    """Row and column bookkeeping of a band with ``m`` segments (:func:`band_index`)."""

    m: int
    n_vars: int  # Jacobian columns, 4 m; column n_vars is a dummy for the fixed s_0 (dropped)
    seg: np.ndarray  # (m,) segment indices 0..m-1
    cx0: np.ndarray  # (m,) column of x_i, the start pose of segment i (the dummy for s_0)
    cy0: np.ndarray  # (m,) column of y_i
    cth0: np.ndarray  # (m,) column of theta_i
    cx1: np.ndarray  # (m,) column of x_{i+1}, the end pose of segment i (y, theta follow)
    cT: np.ndarray  # (m,) column of dT_i
    r_obs0: int  # first row of each residual block
    r_dyn0: int
    r_seg0: int
    r_acc0: int
    r_t0: int
    n_res: int


def band_index(m: int) -> BandIndex:
    """The layout of a band with ``m`` segments (``m + 1`` poses)."""
    nv = 4 * m
    seg = np.arange(m)
    cx0 = np.where(seg == 0, nv, 3 * (seg - 1))
    r_obs0 = 2 * m + 1
    r_dyn0 = r_obs0 + m
    r_seg0 = r_dyn0 + m
    r_acc0 = r_seg0 + 5 * m
    r_t0 = r_acc0 + 2 * m
    return BandIndex(
        m=m, n_vars=nv, seg=seg, cx0=cx0, cy0=np.where(cx0 == nv, nv, cx0 + 1),
        cth0=np.where(cx0 == nv, nv, cx0 + 2), cx1=3 * seg, cT=3 * m + seg, r_obs0=r_obs0,
        r_dyn0=r_dyn0, r_seg0=r_seg0, r_acc0=r_acc0, r_t0=r_t0, n_res=r_t0 + m,
    )


@dataclass(frozen=True)
class TEBProblem:
    """What one cycle's band optimisation holds fixed (robot frame)."""

    ref: np.ndarray  # (n, 2) m, reference points along the guidance path
    ref_yaw: np.ndarray  # (n,) rad, path tangent at the reference points
    clearance: np.ndarray  # (H, W) m, o_t clearance capped at 2 d_min, on ``static_grid``
    static_grid: GridSpec
    dynamic: np.ndarray | None  # (L, H, W) m, per forecast layer clearance capped at 2 d_forecast, or None
    grid: GridSpec  # grid of the forecast layers
    d_min: float  # m, wanted clearance from o_t: robot radius + min_obstacle_dist
    d_forecast: float  # m, wanted clearance from the forecast: robot radius + forecast.margin
    v_t: float  # m/s, current speed (first acceleration)
    omega_t: float  # rad/s
    params: TEBParams
    sqrt_weights: dict[str, float]  # sqrt of each ``w_*`` of :data:`WEIGHTS`
    index: BandIndex  # layout of z and of the residual rows


def unpack_band(z: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """``z`` -> (poses (m + 1, 3) with s_0 = 0, dts (m,) s)."""
    poses = np.vstack([np.zeros((1, 3)), z[: 3 * m].reshape(m, 3)])
    return poses, z[3 * m:]


def interpolate_field(f: np.ndarray, xy: np.ndarray, k: np.ndarray | None, g: GridSpec):
    """Bilinear value and gradient (per m) of a cell-centred field at points (M, 2) m:
    ``(value, d/dx, d/dy)``, each (M,); ``f`` (H, W), or (L, H, W) read at layer ``k`` (M,).
    Points are clamped to the cell centres' hull, where the gradient across the edge is 0."""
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


class _Triplets:
    """Jacobian entries (row, column, value), summed per (row, column) at the end."""

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []

    def put(self, r, cl, vl) -> None:
        self.rows.append(np.broadcast_to(r, np.shape(vl)).ravel())
        self.cols.append(np.broadcast_to(cl, np.shape(vl)).ravel())
        self.vals.append(np.asarray(vl, dtype=np.float64).ravel())

    def dense(self, n_res: int, n_vars: int) -> np.ndarray:
        """(n_res, n_vars) matrix; the dummy column ``n_vars`` (fixed s_0) is dropped."""
        rr, cc, vv = np.concatenate(self.rows), np.concatenate(self.cols), np.concatenate(self.vals)
        return np.bincount(rr * (n_vars + 1) + cc, weights=vv,
                           minlength=n_res * (n_vars + 1)).reshape(n_res, n_vars + 1)[:, :n_vars]


@dataclass(frozen=True)
class _Segments:
    """Per-segment quantities of a band and the derivatives of v_i and omega_i."""

    c: np.ndarray  # (n,) cos theta_i
    s: np.ndarray  # (n,) sin theta_i
    dx: np.ndarray  # (m,) m
    dy: np.ndarray  # (m,) m
    fwd: np.ndarray  # (m,) m, segment projected on the heading of its start pose
    v: np.ndarray  # (m,) m/s, signed by the driving direction
    w: np.ndarray  # (m,) rad/s
    dv_dx1: np.ndarray  # dv_i / dx_{i+1} (= -dv_i / dx_i)
    dv_dy1: np.ndarray
    dv_dT: np.ndarray
    dw_dth1: np.ndarray  # domega_i / dtheta_{i+1} (= -domega_i / dtheta_i)
    dw_dT: np.ndarray


def _segments(poses: np.ndarray, dts: np.ndarray) -> _Segments:
    x, y, th = poses[:, 0], poses[:, 1], poses[:, 2]
    dx, dy = np.diff(x), np.diff(y)
    dth = wrap_angle(np.diff(th))
    c, s_ = np.cos(th), np.sin(th)
    fwd = dx * c[:-1] + dy * s_[:-1]
    dist = np.maximum(np.hypot(dx, dy), 1e-9)
    sg = np.where(fwd >= 0, 1.0, -1.0)
    v = sg * dist / dts
    w = dth / dts
    return _Segments(c, s_, dx, dy, fwd, v, w, dv_dx1=sg * dx / (dist * dts), dv_dy1=sg * dy / (dist * dts),
                     dv_dT=-v / dts, dw_dth1=1.0 / dts, dw_dT=-w / dts)


def _path_residuals(xy: np.ndarray, th_end: float, pb: TEBProblem, J: _Triplets) -> tuple[np.ndarray, float]:
    """Path following (2 m) and goal heading (1)."""
    ix, sw = pb.index, pb.sqrt_weights
    m, seg_i = ix.m, ix.seg
    wts = np.full(m, sw["w_path"])
    wts[-1] = sw["w_goal"]
    r_path = (wts[:, None] * (xy - pb.ref[1:])).ravel()
    J.put(2 * seg_i, 3 * seg_i, wts)
    J.put(2 * seg_i + 1, 3 * seg_i + 1, wts)
    r_gh = sw["w_goal_heading"] * wrap_angle(th_end - pb.ref_yaw[-1])
    J.put(2 * m, 3 * (m - 1) + 2, sw["w_goal_heading"])
    return r_path, r_gh


def _clearance_residuals(field: np.ndarray, xy: np.ndarray, k: np.ndarray | None, g: GridSpec, d_min: float,
                         weight: str, row0: int, pb: TEBProblem, J: _Triplets) -> np.ndarray:
    """Hinge ``max(0, d_min - D(x_i, y_i))`` (m) on a clearance field, one row per free pose."""
    ix, sq = pb.index, pb.sqrt_weights[weight]
    dval, gx, gy = interpolate_field(field, xy, k, g)
    act = (d_min - dval > 0).astype(np.float64)
    J.put(row0 + ix.seg, 3 * ix.seg, -sq * act * gx)
    J.put(row0 + ix.seg, 3 * ix.seg + 1, -sq * act * gy)
    return sq * np.maximum(0.0, d_min - dval)


def forecast_layer(dts: np.ndarray, n_layers: int, dt: float) -> np.ndarray:
    """Layer (0-based) of each free pose: k = clip(round(t_i / dt), 1, L) - 1, t_i the band time."""
    return np.clip(np.floor(np.cumsum(dts) / dt + 0.5).astype(np.int64), 1, n_layers) - 1


def _segment_residuals(sg: _Segments, pb: TEBProblem, J: _Triplets) -> np.ndarray:
    """Per segment: v above v_max, v below v_cmd_min, |omega| above omega_max, kinematics and
    forward driving; (m, 5) rows."""
    ix, sw, p = pb.index, pb.sqrt_weights, pb.params
    m, cx0, cy0, cth0, cx1, cT = ix.m, ix.cx0, ix.cy0, ix.cth0, ix.cx1, ix.cT
    c, s_, dx, dy, v, w = sg.c, sg.s, sg.dx, sg.dy, sg.v, sg.w
    rs = ix.r_seg0 + 5 * ix.seg
    sv, sk, sf = sw["w_velocity"], sw["w_kinematics"], sw["w_forward"]
    a_hi = (v > p.v_max).astype(np.float64) * sv
    a_lo = (v < p.v_cmd_min).astype(np.float64) * -sv
    for off, a in ((0, a_hi), (1, a_lo)):
        J.put(rs + off, cx1, a * sg.dv_dx1)
        J.put(rs + off, cx1 + 1, a * sg.dv_dy1)
        J.put(rs + off, cx0, -a * sg.dv_dx1)
        J.put(rs + off, cy0, -a * sg.dv_dy1)
        J.put(rs + off, cT, a * sg.dv_dT)
    a_w = (np.abs(w) > p.omega_max) * np.sign(w) * sv
    J.put(rs + 2, cx1 + 2, a_w * sg.dw_dth1)
    J.put(rs + 2, cth0, -a_w * sg.dw_dth1)
    J.put(rs + 2, cT, a_w * sg.dw_dT)
    cs, ss = c[:-1] + c[1:], s_[:-1] + s_[1:]
    r_kin = sk * (cs * dy - ss * dx)
    J.put(rs + 3, cx1, -sk * ss)
    J.put(rs + 3, cx0, sk * ss)
    J.put(rs + 3, cx1 + 1, sk * cs)
    J.put(rs + 3, cy0, -sk * cs)
    J.put(rs + 3, cth0, sk * (-s_[:-1] * dy - c[:-1] * dx))
    J.put(rs + 3, cx1 + 2, sk * (-s_[1:] * dy - c[1:] * dx))
    if p.v_cmd_min >= 0:
        r_fwd = sf * np.maximum(0.0, -sg.fwd)
        af = (sg.fwd < 0).astype(np.float64) * -sf
        J.put(rs + 4, cx1, af * c[:-1])
        J.put(rs + 4, cx0, -af * c[:-1])
        J.put(rs + 4, cx1 + 1, af * s_[:-1])
        J.put(rs + 4, cy0, -af * s_[:-1])
        J.put(rs + 4, cth0, af * (-dx * s_[:-1] + dy * c[:-1]))
    else:
        r_fwd = np.zeros(m)
    return np.stack([np.maximum(0.0, v - p.v_max) * sv, np.maximum(0.0, p.v_cmd_min - v) * sv,
                     np.maximum(0.0, np.abs(w) - p.omega_max) * sv, r_kin, r_fwd], axis=1)


def _acceleration_residuals(sg: _Segments, dts: np.ndarray, pb: TEBProblem, J: _Triplets) -> np.ndarray:
    """Hinges on |a_v| above acc_v and |a_omega| above acc_omega per segment, the first
    against the current (v_t, omega_t); (m, 2) rows."""
    ix, p = pb.index, pb.params
    seg_i, cx0, cy0, cth0, cx1, cT = ix.seg, ix.cx0, ix.cy0, ix.cth0, ix.cx1, ix.cT
    v, w = sg.v, sg.w
    dv_dx1, dv_dy1, dv_dT, dw_dth1, dw_dT = sg.dv_dx1, sg.dv_dy1, sg.dv_dT, sg.dw_dth1, sg.dw_dT
    vprev = np.concatenate([[pb.v_t], v[:-1]])
    wprev = np.concatenate([[pb.omega_t], w[:-1]])
    tmid = np.concatenate([[dts[0]], 0.5 * (dts[:-1] + dts[1:])])
    av = (v - vprev) / tmid
    aw = (w - wprev) / tmid
    sa = pb.sqrt_weights["w_acceleration"]
    r_av = sa * np.maximum(0.0, np.abs(av) - p.acc_v)
    r_aw = sa * np.maximum(0.0, np.abs(aw) - p.acc_omega)
    gav = (np.abs(av) > p.acc_v) * np.sign(av) * sa / tmid
    gaw = (np.abs(aw) > p.acc_omega) * np.sign(aw) * sa / tmid
    ra, rw = ix.r_acc0 + 2 * seg_i, ix.r_acc0 + 2 * seg_i + 1
    # + d v_i
    J.put(ra, cx1, gav * dv_dx1)
    J.put(ra, cx1 + 1, gav * dv_dy1)
    J.put(ra, cx0, -gav * dv_dx1)
    J.put(ra, cy0, -gav * dv_dy1)
    J.put(ra, cT, gav * (dv_dT - av * np.where(seg_i == 0, 1.0, 0.5)))
    J.put(rw, cx1 + 2, gaw * dw_dth1)
    J.put(rw, cth0, -gaw * dw_dth1)
    J.put(rw, cT, gaw * (dw_dT - aw * np.where(seg_i == 0, 1.0, 0.5)))
    # - d v_{i-1} and the T_{i-1} share of tmid (i >= 1)
    q = seg_i[1:]
    gq, hq = gav[1:], gaw[1:]
    J.put(ra[1:], cx1[q - 1], -gq * dv_dx1[q - 1])
    J.put(ra[1:], cx1[q - 1] + 1, -gq * dv_dy1[q - 1])
    J.put(ra[1:], cx0[q - 1], gq * dv_dx1[q - 1])
    J.put(ra[1:], cy0[q - 1], gq * dv_dy1[q - 1])
    J.put(ra[1:], cT[q - 1], gq * (-dv_dT[q - 1] - 0.5 * av[1:]))
    J.put(rw[1:], cx1[q - 1] + 2, -hq * dw_dth1[q - 1])
    J.put(rw[1:], cth0[q - 1], hq * dw_dth1[q - 1])
    J.put(rw[1:], cT[q - 1], hq * (-dw_dT[q - 1] - 0.5 * aw[1:]))
    return np.stack([r_av, r_aw], axis=1)


def _time_residuals(dts: np.ndarray, pb: TEBProblem, J: _Triplets) -> np.ndarray:
    """Time optimality ``sqrt(w_time) dT_i`` (s)."""
    ix, st = pb.index, pb.sqrt_weights["w_time"]
    J.put(ix.r_t0 + ix.seg, ix.cT, np.full(ix.m, st))
    return st * dts


def band_residuals(z: np.ndarray, pb: TEBProblem) -> tuple[np.ndarray, np.ndarray | csr_matrix]:
    """Residuals (n_res,) and their Jacobian (n_res, 4 m) at ``z`` (CSR when
    ``params.sparse_jacobian``, else dense)."""
    ix = pb.index
    poses, dts = unpack_band(z, ix.m)
    xy = poses[1:, :2]
    J = _Triplets()
    r_path, r_gh = _path_residuals(xy, poses[-1, 2], pb, J)
    r_obs = _clearance_residuals(pb.clearance, xy, None, pb.static_grid, pb.d_min, "w_obstacle", ix.r_obs0, pb, J)
    if pb.dynamic is not None:
        k = forecast_layer(dts, len(pb.dynamic), pb.params.dt)
        r_dyn = _clearance_residuals(pb.dynamic, xy, k, pb.grid, pb.d_forecast, "w_dynamic", ix.r_dyn0, pb, J)
    else:
        r_dyn = np.zeros(ix.m)
    sg = _segments(poses, dts)
    r_seg = _segment_residuals(sg, pb, J)
    r_acc = _acceleration_residuals(sg, dts, pb, J)
    r_t = _time_residuals(dts, pb, J)
    r = np.concatenate([r_path, [r_gh], r_obs, r_dyn, r_seg.ravel(), r_acc.ravel(), r_t])
    jac = J.dense(ix.n_res, ix.n_vars)
    return r, (csr_matrix(jac) if pb.params.sparse_jacobian else jac)


class BandObjective:
    """:func:`band_residuals` for ``least_squares``: ``(r, J)`` at ``z``, remembering the last
    ``z`` (the solver asks for the residuals and the Jacobian at the same point)."""

    def __init__(self, problem: TEBProblem) -> None:
        self.problem = problem
        self._key: bytes | None = None
        self._value: tuple[np.ndarray, np.ndarray | csr_matrix] | None = None

    def __call__(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray | csr_matrix]:
        key = z.tobytes()
        if self._key != key:
            self._key, self._value = key, band_residuals(z, self.problem)
        return self._value

    def residuals(self, z: np.ndarray) -> np.ndarray:
        return self(z)[0]

    def jacobian(self, z: np.ndarray) -> np.ndarray | csr_matrix:
        return self(z)[1]
