"""kf-track: a multi-target tracker that remembers, read from the scans alone.

cv-track (:mod:`forte_gym.prediction.track`) re-detects every pedestrian in every call from the
last few aligned OGMs and forgets whoever the current scan misses. kf-track keeps tracks from
cycle to cycle, in the odometry frame, the textbook way (Bar-Shalom, Li and Kirubarajan 2001,
ch. 6; the people trackers of mobile robots, e.g. Arras et al. 2008 and Linder et al. 2016):

1. **Detection.** Each new scan is split into segments where consecutive beam endpoints lie
   more than ``jump`` apart; a segment at most ``max_width`` wide is a person candidate (walls
   are longer). Its centre is the circle of the estimated radius behind the segment's nearest
   point, on the bearing halfway between its two silhouette edges, exact for a disk seen from
   outside; a candidate with a hidden edge (a nearer return beside it, or the end of the field
   of view) is a partial arc, whose centre is a least-squares circle of the default radius
   through its points, measured with ``occluded_noise`` times the noise. A candidate most of
   whose cells lie in the Bayesian static map (threshold
   :data:`~forte_gym.mapping.static_map.RECEDING_THRESHOLD`, three hits) may update a track
   but never starts one, so walls and pillars seen for a while never become tracks; nor does a
   candidate outside the forecast grid (where the static map cannot vouch for it), a partial
   arc of fewer than ``spawn_points`` endpoints or one at the end of the field of view (where
   a fixed-radius fit slides as the robot turns). A track that leaves the grid by more than
   ``grid_margin`` is dropped.
2. **Motion filter.** A constant-velocity Kalman filter per track, state (x, y, vx, vy), white
   acceleration noise of ``accel_std``; the first velocity is unknown (``init_speed_std``).
3. **Association.** Hungarian assignment (:func:`scipy.optimize.linear_sum_assignment`) on the
   squared Mahalanobis distance of each detection to each track's predicted measurement (the
   detection's own noise included), gated by the chi-square ``gate_chi2`` and by ``max_gate``
   metres.
4. **Track management.** A track is confirmed once it has ``n_confirm`` hits by candidates
   that are not static-like (a wall fragment newly revealed is static by its third hit) and
   moves at ``min_speed`` or faster (a pillar or a person who stands stays in o_t in place);
   a tentative one dies at its first miss. A missed confirmed track coasts (its covariance
   grows) while it is occluded or out of view, for at most ``memory_s`` since its last hit; it
   dies when ``free_misses`` scans in a row see through where it should be (the beams toward
   its centre and half its radius to either side pass beyond it: negative evidence). A track
   that ``still_scans`` static candidates in a row have updated and that moves slower than
   ``min_speed`` has settled on a wall or a pillar (a walker passing one can hand its track
   over) and dies. Of two tracks closer than ``merge_dist`` (two on one person) the one hit
   more recently stays.
5. **Forecast.** Layer k (t + k dt) holds the static cells of o_t, every dynamic cell of o_t no
   confirmed track explains (in place, as cv-track keeps its untracked blobs), and every
   confirmed track at its predicted position: a disk of its radius widened by
   ``growth_sigma`` times the predicted position standard deviation (at most ``max_growth``),
   cast as a scan from F^_{t+1} among the layer's disks (``footprint="scan"``: the arcs the
   sensor would see, the disks occluding each other, as the oracle and the privileged
   diagnostics cast theirs) or drawn whole (``"disk"``). A receding walker, whose cells the
   static map takes in, is moved by its track and not frozen.

The tracker is stateful: each ``forecast`` call reads the history's scans it has not read
(``History.steps``; one per control cycle, more when the forecast runs every k cycles, and a
gap longer than the history is predicted across) and ``reset()`` empties it (the FORTE policy
calls it at every episode start). A second call on the same history gives the same forecast.
Deterministic.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment

from forte_gym.geometry import inverse_transform_points, transform_points
from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.mapping.history import History
from forte_gym.mapping.ogm import scan_to_points, scans_to_ogm
from forte_gym.mapping.static_map import RECEDING_THRESHOLD, static_params
from forte_gym.prediction.base import Forecast
from forte_gym.spec import CONTROL_DT

__all__ = ["KalmanTrackParams", "Detections", "detect_people", "KalmanTracker", "KalmanTrackPredictor"]

FOOTPRINTS = ("scan", "disk")


@dataclass(frozen=True)
class KalmanTrackParams:
    """The tracker's settings (module docstring), in metres, seconds and m/s."""

    jump: float = 0.25  # m, a gap between consecutive endpoints that starts a new segment
    max_width: float = 1.0  # m, wider segments are not people
    min_points: int = 2  # fewer endpoints: no detection
    spawn_points: int = 4  # a partial arc (a hidden edge) starts a track only with this many endpoints
    radius: float = 0.25  # m, the body radius a detection is given before its own estimate
    radius_range: tuple[float, float] = (0.15, 0.4)  # m, the estimates' clip
    static_fraction: float = 0.5  # a candidate with more of its cells static starts no track
    accel_std: float = 1.5  # m/s^2, white acceleration noise of the motion model
    meas_std: float = 0.06  # m, centre measurement noise
    init_speed_std: float = 1.0  # m/s, the unknown first velocity
    max_speed: float = 1.8  # m/s, cap on a track's forecast speed
    min_speed: float = 0.25  # m/s, a track is confirmed only once it moves at least this fast
    still_scans: int = 10  # a track updated this many scans in a row by static candidates, slower than min_speed, dies
    occluded_noise: float = 3.0  # measurement std factor of a candidate with an occluded edge
    gate_chi2: float = 13.8  # squared Mahalanobis gate (chi-square, 2 dof, 0.999)
    max_gate: float = 1.0  # m, and never farther than this
    n_confirm: int = 3  # hits before a track is forecast
    memory_s: float = 3.0  # s, a missed track is kept this long after its last hit
    free_misses: int = 2  # scans that see through a track's predicted position before it dies
    growth_sigma: float = 0.0  # footprint widening per predicted position standard deviation (0: none)
    max_growth: float = 0.5  # m, cap on the widening
    grid_margin: float = 1.0  # m, a track this far outside the forecast grid is dropped
    merge_dist: float = 0.3  # m, of two tracks closer than this the better one stays
    footprint: str = "scan"  # "scan" | "disk" (module docstring, step 5)

    def __post_init__(self) -> None:
        positive = ("jump", "max_width", "radius", "accel_std", "meas_std", "init_speed_std", "max_speed",
                    "gate_chi2", "max_gate", "occluded_noise", "merge_dist")
        for name in positive:
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"KalmanTrackParams.{name} must be a finite number > 0, got {getattr(self, name)!r}")
        for name in ("memory_s", "growth_sigma", "max_growth", "grid_margin", "min_speed"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"KalmanTrackParams.{name} must be a finite number >= 0, got {getattr(self, name)!r}")
        if min(self.min_points, self.spawn_points, self.n_confirm, self.free_misses, self.still_scans) < 1:
            raise ValueError("KalmanTrackParams.min_points, spawn_points, n_confirm, free_misses and still_scans "
                             "must be >= 1")
        lo, hi = self.radius_range
        if not 0 < lo <= self.radius <= hi:
            raise ValueError(f"KalmanTrackParams.radius_range must hold radius: {self.radius_range}, {self.radius}")
        if not 0 <= self.static_fraction <= 1:
            raise ValueError(f"KalmanTrackParams.static_fraction must be in [0, 1], got {self.static_fraction}")
        if self.footprint not in FOOTPRINTS:
            raise ValueError(f"KalmanTrackParams.footprint must be one of {FOOTPRINTS}, got {self.footprint!r}")


@dataclass
class Detections:
    """The person candidates of one scan, in the odometry frame.

    centers: (n, 2) estimated body centres; radii: (n,) estimated radii; points: one (m_i, 2)
    array of endpoints per candidate; occluded: (n,) bool, an edge of it is hidden (by something
    nearer or the field of view's end), its centre a fit of the default radius; static: (n,)
    bool, most of its cells in the static map; spawn: (n,) bool, may start a track (not static,
    near the grid)
    """

    centers: np.ndarray
    radii: np.ndarray
    points: list[np.ndarray]
    occluded: np.ndarray
    static: np.ndarray
    spawn: np.ndarray


def _segments(ranges: np.ndarray, pts: np.ndarray, jump: float) -> list[tuple[int, int]]:
    """(start, stop) beam index ranges of runs of valid endpoints no more than ``jump`` apart."""
    valid = np.isfinite(pts[:, 0])
    gap = np.hypot(*(pts[1:] - pts[:-1]).T)
    brk = ~(valid[1:] & valid[:-1] & (gap <= jump))  # NaN gaps break too
    starts = np.concatenate([[0], np.flatnonzero(brk) + 1])
    stops = np.concatenate([starts[1:], [len(ranges)]])
    return [(int(a), int(b)) for a, b in zip(starts, stops) if valid[a]]


def _hidden_edges(ranges: np.ndarray, a: int, b: int, jump: float) -> bool:
    """Whether segment [a, b) ends at the field of view or next to a nearer return."""
    n = len(ranges)
    left = a == 0 or ranges[a - 1] < ranges[a] - jump
    right = b == n or ranges[b] < ranges[b - 1] - jump
    return bool(left or right)


def _fit_circle(pts: np.ndarray, radius: float, center: np.ndarray, iters: int = 6) -> np.ndarray:
    """Centre of the circle of ``radius`` through the points (Gauss-Newton from ``center``,
    which sits behind the arc as seen from the sensor, so the fit stays on that side)."""
    c = center.astype(np.float64).copy()
    for _ in range(iters):
        d = c[None, :] - pts
        dist = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
        J = d / dist[:, None]
        res = dist - radius
        A = J.T @ J + 1e-6 * np.eye(2)
        c = c - np.linalg.solve(A, J.T @ res)
    return c


def detect_people(scan: np.ndarray, pose: np.ndarray, angles: np.ndarray, max_range: float,
                  params: KalmanTrackParams) -> Detections:
    """Person candidates of one scan (module docstring, step 1), in the frame of ``pose``'s
    parent (the odometry frame); none is static (the predictor fills ``static``); ``spawn``
    holds the whole silhouettes and the partial arcs of at least ``spawn_points`` endpoints
    that do not touch the field of view's ends (the predictor narrows it further)."""
    ranges = np.asarray(scan, dtype=np.float64)
    local = scan_to_points(ranges, angles, max_range)
    centers, radii, points, occluded, spawn = [], [], [], [], []
    lo, hi = params.radius_range
    step = abs(angles[1] - angles[0])
    for a, b in _segments(ranges, local, params.jump):
        if b - a < params.min_points or np.hypot(*(local[b - 1] - local[a])) > params.max_width:
            continue
        r_near = float(ranges[a:b].min())
        bearing = 0.5 * (angles[a] + angles[b - 1])
        hidden = _hidden_edges(ranges, a, b, params.jump)
        if hidden:  # a partial arc: the default radius fitted to the points
            radius = params.radius
            guess = (r_near + radius) * np.array([np.cos(bearing), np.sin(bearing)])
            center = _fit_circle(local[a:b], radius, guess)
        else:  # the disk whose silhouette spans the segment, behind its nearest point
            s = np.sin(min(0.5 * abs(angles[b - 1] - angles[a]) + 0.5 * step, 1.2))
            radius = float(np.clip(r_near * s / (1.0 - s), lo, hi))
            center = (r_near + radius) * np.array([np.cos(bearing), np.sin(bearing)])
        centers.append(center)
        radii.append(radius)
        points.append(local[a:b])
        occluded.append(hidden)
        # a track starts from a whole silhouette, or a partial arc of enough points away from
        # the field of view's ends (there a fixed-radius fit slides as the robot turns)
        spawn.append(not hidden or (b - a >= params.spawn_points and a > 0 and b < len(ranges)))
    n = len(centers)
    if not n:
        return Detections(np.zeros((0, 2)), np.zeros(0), [], np.zeros(0, bool), np.zeros(0, bool), np.zeros(0, bool))
    pose = np.asarray(pose, dtype=np.float64)
    return Detections(transform_points(pose, np.asarray(centers)), np.asarray(radii),
                      [transform_points(pose, p) for p in points], np.asarray(occluded),
                      np.zeros(n, bool), np.asarray(spawn))


class KalmanTracker:
    """Constant-velocity Kalman tracks in the odometry frame (module docstring, steps 2-4).

    Arrays of every live track: ``conf`` (n,) confirmed, ``x`` (n, 4) state, ``P`` (n, 4, 4) covariance, ``radius`` (n,),
    ``hits`` (n,) hits by non-static candidates, ``still`` (n,) consecutive updates by static ones, ``age_miss`` (n,) seconds since the last hit, ``free`` (n,) consecutive
    see-through misses, ``ids`` (n,) identities (increasing, never reused within an episode).
    """

    def __init__(self, params: KalmanTrackParams = KalmanTrackParams(), dt: float = CONTROL_DT) -> None:
        self.params, self.dt = params, float(dt)
        self.reset()

    def reset(self) -> None:
        self.x = np.zeros((0, 4))
        self.P = np.zeros((0, 4, 4))
        self.radius = np.zeros(0)
        self.hits = np.zeros(0, np.int64)
        self.age_miss = np.zeros(0)
        self.free = np.zeros(0, np.int64)
        self.ids = np.zeros(0, np.int64)
        self.conf = np.zeros(0, bool)
        self.still = np.zeros(0, np.int64)
        self.matched: dict[int, int] = {}  # detection index -> track id, of the last step
        self._next_id = 0

    @property
    def confirmed(self) -> np.ndarray:
        """(n,) bool: the tracks that are forecast."""
        return self.conf

    def _motion(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        q = self.params.accel_std ** 2
        g = np.array([[dt ** 4 / 4, dt ** 3 / 2], [dt ** 3 / 2, dt ** 2]]) * q
        Q = np.zeros((4, 4))
        Q[np.ix_([0, 2], [0, 2])] = g
        Q[np.ix_([1, 3], [1, 3])] = g
        return F, Q

    def predict(self, dt: float | None = None) -> None:
        """Every track moved on by ``dt`` (the control period by default)."""
        F, Q = self._motion(self.dt if dt is None else dt)
        self.x = self.x @ F.T
        self.P = F @ self.P @ F.T + Q

    def _associate(self, det: Detections) -> list[tuple[int, int]]:
        """(track index, detection index) pairs inside the gates, by Hungarian assignment."""
        if len(self.x) == 0 or len(det.centers) == 0:
            return []
        p = self.params
        r2 = (p.meas_std * np.where(det.occluded, p.occluded_noise, 1.0)) ** 2  # (m,) per detection
        S = self.P[:, None, :2, :2] + r2[None, :, None, None] * np.eye(2)  # (n, m, 2, 2)
        d = det.centers[None, :, :] - self.x[:, None, :2]  # (n, m, 2)
        m2 = np.einsum("nmi,nmij,nmj->nm", d, np.linalg.inv(S), d)
        ok = (m2 <= p.gate_chi2) & (np.hypot(d[..., 0], d[..., 1]) <= p.max_gate)
        cost = np.where(ok, m2, 1e6)
        rows, cols = linear_sum_assignment(cost)
        return [(int(r), int(c)) for r, c in zip(rows, cols) if ok[r, c]]

    def _update(self, i: int, z: np.ndarray, radius: float, static: bool, occluded: bool) -> None:
        R = np.eye(2) * (self.params.meas_std * (self.params.occluded_noise if occluded else 1.0)) ** 2
        S = self.P[i, :2, :2] + R
        K = self.P[i, :, :2] @ np.linalg.inv(S)  # (4, 2)
        self.x[i] = self.x[i] + K @ (z - self.x[i, :2])
        self.P[i] = (np.eye(4) - K @ np.eye(2, 4)) @ self.P[i]
        if not occluded:  # a partial arc says nothing of the radius
            self.radius[i] = 0.7 * self.radius[i] + 0.3 * radius
        self.hits[i] += not static  # only what moves confirms a track
        self.still[i] = self.still[i] + 1 if static else 0
        self.age_miss[i] = 0.0
        self.free[i] = 0

    def _spawn(self, det: Detections, idx: list[int]) -> None:
        if not idx:
            return
        n = len(idx)
        x = np.zeros((n, 4))
        x[:, :2] = det.centers[idx]
        P = np.zeros((n, 4, 4))
        P[:, 0, 0] = P[:, 1, 1] = self.params.meas_std ** 2
        P[:, 2, 2] = P[:, 3, 3] = self.params.init_speed_std ** 2
        self.x, self.P = np.concatenate([self.x, x]), np.concatenate([self.P, P])
        self.radius = np.concatenate([self.radius, det.radii[idx]])
        self.hits = np.concatenate([self.hits, np.ones(n, np.int64)])
        self.age_miss = np.concatenate([self.age_miss, np.zeros(n)])
        self.free = np.concatenate([self.free, np.zeros(n, np.int64)])
        self.ids = np.concatenate([self.ids, self._next_id + np.arange(n)])
        self.conf = np.concatenate([self.conf, np.zeros(n, bool)])
        self.still = np.concatenate([self.still, np.zeros(n, np.int64)])
        self._next_id += n

    def keep(self, keep: np.ndarray) -> None:
        """Drop every track where ``keep`` (n,) bool is False."""
        for name in ("x", "P", "radius", "hits", "age_miss", "free", "ids", "conf", "still"):
            setattr(self, name, getattr(self, name)[keep])

    def _duplicates(self) -> np.ndarray:
        """(n,) bool: tracks within ``merge_dist`` of a better one (hit more recently, then hit
        more often, then older), two tracks on one person."""
        n = len(self.x)
        dup = np.zeros(n, bool)
        if n < 2:
            return dup
        d = np.hypot(*(self.x[:, None, :2] - self.x[None, :, :2]).transpose(2, 0, 1))
        rank = np.lexsort((self.ids, -self.hits, self.age_miss))  # best first
        for a_pos, i in enumerate(rank):
            if not dup[i]:
                later = rank[a_pos + 1:]
                dup[later[d[i, later] < self.params.merge_dist]] = True
        return dup

    def _seen_through(self, scan: np.ndarray, pose: np.ndarray, angles: np.ndarray, max_range: float) -> np.ndarray:
        """(n,) bool: the scan's beams toward each track's predicted centre and half its radius
        to either side all pass beyond it (it should have been seen and was not there)."""
        if len(self.x) == 0:
            return np.zeros(0, bool)
        rel = inverse_transform_points(np.asarray(pose, dtype=np.float64), self.x[:, :2])
        dist = np.maximum(np.hypot(rel[:, 0], rel[:, 1]), 1e-6)
        spread = np.arcsin(np.minimum(0.5 * self.radius / dist, 1.0))
        bearing = np.arctan2(rel[:, 1], rel[:, 0])[:, None] + spread[:, None] * np.array([-1.0, 0.0, 1.0])
        in_fov = (bearing[:, 0] >= angles[0]) & (bearing[:, 2] <= angles[-1]) & (dist < max_range)
        beam = np.clip(np.rint((bearing - angles[0]) / (angles[1] - angles[0])).astype(np.int64), 0, len(angles) - 1)
        rng = np.asarray(scan, dtype=np.float64)[beam]
        return in_fov & (rng > (dist + self.radius)[:, None]).all(axis=1)

    def step(self, det: Detections, scan: np.ndarray, pose: np.ndarray, angles: np.ndarray, max_range: float,
             dt: float | None = None) -> None:
        """One scan, ``dt`` after the last (the control period by default): predict, associate,
        update, coast or delete, start tracks (steps 2-4)."""
        p = self.params
        dt = self.dt if dt is None else float(dt)
        self.predict(dt)
        pairs = self._associate(det)
        hit = np.zeros(len(self.x), bool)
        used = np.zeros(len(det.centers), bool)
        self.matched = {}
        for i, j in pairs:
            self._update(i, det.centers[j], float(det.radii[j]), bool(det.static[j]), bool(det.occluded[j]))
            hit[i] = used[j] = True
            self.matched[j] = int(self.ids[i])
        through = self._seen_through(scan, pose, angles, max_range)
        miss = ~hit
        self.age_miss[miss] += dt
        self.free[miss & through] += 1
        self.free[miss & ~through] = 0
        speed = np.hypot(self.x[:, 2], self.x[:, 3])
        self.conf |= hit & (self.hits >= p.n_confirm) & (speed >= p.min_speed)
        keep = hit | (self.conf & (self.age_miss <= p.memory_s) & (self.free < p.free_misses))
        keep &= ~((self.still >= p.still_scans) & (speed < p.min_speed))  # settled on a wall or a pillar
        self.keep(keep)
        self.keep(~self._duplicates())
        self._spawn(det, [j for j in range(len(det.centers)) if not used[j] and det.spawn[j]])

    def forecast_states(self, tau: int) -> tuple[np.ndarray, np.ndarray]:
        """Of the confirmed tracks: (tau, n, 2) predicted centres at t + k dt, k = 1..tau, speed
        capped at ``max_speed``, and (tau, n) footprint radii (radius + the widening)."""
        p = self.params
        c = self.confirmed
        x, P, r = self.x[c], self.P[c], self.radius[c]
        v = x[:, 2:4]
        speed = np.hypot(v[:, 0], v[:, 1])
        v = v * np.minimum(1.0, p.max_speed / np.maximum(speed, 1e-9))[:, None]
        t = self.dt * np.arange(1, tau + 1)
        centers = x[None, :, :2] + t[:, None, None] * v[None]
        # the track's own uncertainty carried to t + k dt at constant velocity (the estimate's
        # position and velocity variance, which grow while it coasts; not the future's
        # accelerations, which would widen every track alike)
        var_p = 0.5 * (P[:, 0, 0] + P[:, 1, 1])
        var_v = 0.5 * (P[:, 2, 2] + P[:, 3, 3])
        cov_pv = 0.5 * (P[:, 0, 2] + P[:, 1, 3])
        var = var_p[None] + 2 * t[:, None] * cov_pv[None] + t[:, None] ** 2 * var_v[None]
        grow = np.minimum(p.growth_sigma * np.sqrt(np.maximum(var, 0.0)), p.max_growth)
        return centers, r[None, :] + grow


def draw_disks(centers: np.ndarray, radii: np.ndarray, grid: GridSpec) -> np.ndarray:
    """(tau, H, W) bool: layer k holds the cells whose centres lie within ``radii[k, i]`` of
    ``centers[k, i]`` (grid frame, m)."""
    tau, n = radii.shape
    out = np.zeros((tau, grid.size, grid.size), bool)
    if n == 0:
        return out
    res = grid.resolution
    reach = int(np.ceil(float(radii.max()) / res)) + 1
    off = np.arange(-reach, reach + 1)
    ci = np.floor((centers[..., 0] - grid.x_min) / res).astype(np.int64)  # (tau, n)
    cj = np.floor((centers[..., 1] - grid.y_min) / res).astype(np.int64)
    ii = ci[..., None, None] + off[:, None]  # (tau, n, S, 1)
    jj = cj[..., None, None] + off[None, :]  # (tau, n, 1, S)
    px = grid.x_min + (ii + 0.5) * res - centers[..., 0, None, None]
    py = grid.y_min + (jj + 0.5) * res - centers[..., 1, None, None]
    inside = px * px + py * py <= radii[..., None, None] ** 2
    ii, jj = np.broadcast_to(ii, inside.shape), np.broadcast_to(jj, inside.shape)
    ok = inside & (ii >= 0) & (ii < grid.size) & (jj >= 0) & (jj < grid.size)
    k = np.broadcast_to(np.arange(tau)[:, None, None, None], inside.shape)
    out[k[ok], ii[ok], jj[ok]] = True
    return out


def cast_disks(centers: np.ndarray, radii: np.ndarray, angles: np.ndarray, max_range: float) -> np.ndarray:
    """(tau, n_beams) ranges of a LiDAR at the origin (heading +x, beams at ``angles``) among
    the disks of each layer: ``centers`` (tau, n, 2), ``radii`` (tau, n), m; ``max_range`` where
    a beam meets none (a disk around the origin is left out: see ``draw_disks``)."""
    tau, n = radii.shape
    out = np.full((tau, len(angles)), float(max_range))
    if n == 0:
        return out
    d = np.stack([np.cos(angles), np.sin(angles)], axis=-1)  # (B, 2)
    b = np.einsum("kni,bi->knb", centers, d)  # distance along each beam to the closest approach
    c2 = (centers ** 2).sum(-1) - radii ** 2  # (tau, n): > 0 outside the disk
    disc = b * b - c2[..., None]
    t = b - np.sqrt(np.maximum(disc, 0.0))
    hit = (disc >= 0) & (t > 0) & (c2[..., None] > 0)
    return np.minimum(out, np.where(hit, t, max_range).min(axis=1))


class KalmanTrackPredictor:
    """kf-track (module docstring): the tracker fed with every new scan of the history, its
    confirmed tracks drawn over o_t's static and unexplained cells in F^_{t+1}.

    ``static_threshold``: the static map's binary threshold (default
    :data:`~forte_gym.mapping.static_map.RECEDING_THRESHOLD`); the other keywords are
    :class:`KalmanTrackParams`'.
    """

    name = "kf-track"

    def __init__(self, tau: int = 10, grid: GridSpec = DEFAULT_GRID, static_threshold: float = RECEDING_THRESHOLD,
                 **params) -> None:
        self.tau, self.grid = int(tau), grid
        self.static_map = static_params(static_threshold)
        self.params = KalmanTrackParams(**params)
        self.tracker = KalmanTracker(self.params)  # its dt is each history's
        self.reset()

    def reset(self) -> None:
        """Forget every track (a new episode)."""
        self.tracker.reset()
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # the last scan and pose read
        self._last_step: int | None = None  # its History.steps entry
        self._last_det: Detections | None = None  # its candidates (which cells of o_t the tracks explain)

    def _new_entries(self, history: History) -> list[tuple[int, int]]:
        """(index, control steps since the entry read before it) of the history's entries the
        tracker has not read. By ``History.steps``: an entry is new when its step is past the
        last one read, and a new episode (the tracker resets) shows as a last step below the
        last one read or a different scan at that step. Without steps, the entries after the
        last scan and pose read (all of them, after the warm-start copies of the first, when
        that one is not there; an entry equal to it counts as read), one step apart."""
        scans, poses = np.asarray(history.scans), np.asarray(history.poses)
        if history.steps is None:
            start = None
            if self._last is not None:
                start = next((j + 1 for j in range(len(scans) - 1, -1, -1) if self._is_last(scans[j], poses[j])), None)
                if start is None:
                    self.reset()
            if start is None:
                start = 0
                while start + 1 < len(scans) and np.array_equal(scans[start + 1], scans[0]) \
                        and np.array_equal(poses[start + 1], poses[0]):
                    start += 1
            return [(j, 1) for j in range(start, len(scans))]
        steps = np.asarray(history.steps, dtype=np.int64)
        if self._last_step is not None:
            at = np.flatnonzero(steps == self._last_step)
            if steps[-1] < self._last_step or (len(at) and not self._is_last(scans[at[-1]], poses[at[-1]])):
                self.reset()
        out, prev = [], self._last_step
        for j in range(len(steps)):
            if (prev is None or steps[j] > prev) and (j == 0 or steps[j] != steps[j - 1]):
                out.append((j, 1 if prev is None else int(steps[j] - prev)))
                prev = int(steps[j])
        return out

    def _is_last(self, scan: np.ndarray, pose: np.ndarray) -> bool:
        return self._last is not None and np.array_equal(scan, self._last[0]) and np.array_equal(pose, self._last[1])

    def forecast(self, history: History, n_samples: int = 8, generator: torch.Generator | None = None) -> Forecast:
        from forte_gym.mapping.pipeline import prepare_forte_inputs

        inp = prepare_forte_inputs(history, self.grid, self.static_map)
        static = inp.static_binary >= 0.5
        angles, max_range = history.sensor.angles, history.sensor.max_range
        self.tracker.dt, self._sensor = float(history.dt), history.sensor
        for j, gap in self._new_entries(history):
            det = detect_people(history.scans[j], history.poses[j], angles, max_range, self.params)
            det.static = self._static_like(det, static, inp.frame)
            det.spawn &= ~det.static & self._near_grid(det.centers, inp.frame, 0.0)
            self.tracker.step(det, history.scans[j], history.poses[j], angles, max_range, dt=gap * self.tracker.dt)
            self._last = (np.array(history.scans[j]), np.array(history.poses[j]))
            self._last_step = None if history.steps is None else int(history.steps[j])
            self._last_det = det
        self.tracker.keep(self._near_grid(self.tracker.x[:, :2], inp.frame, self.params.grid_margin))
        probs = self._layers(inp.past_ogm[-1] >= 0.5, inp.frame, self._last_det)
        return Forecast(probs=probs.astype(np.float32), frames=np.tile(np.asarray(inp.frame, dtype=np.float64), (self.tau, 1)),
                        n_samples=1, info={"tracks": int(self.tracker.confirmed.sum())})

    def _cells(self, pts_world: np.ndarray, frame: np.ndarray) -> np.ndarray:
        """(m, 2) in-bounds grid cells of odometry-frame points, in F^_{t+1}."""
        cells = self.grid.point_to_cell(inverse_transform_points(frame, pts_world))
        return cells[self.grid.in_bounds(cells)]

    def _near_grid(self, pts_world: np.ndarray, frame: np.ndarray, margin: float) -> np.ndarray:
        """(n,) bool: odometry-frame points within ``margin`` m of the forecast grid (F^_{t+1})."""
        g, q = self.grid, inverse_transform_points(frame, pts_world)
        return ((q[:, 0] >= g.x_min - margin) & (q[:, 0] <= g.x_max + margin)
                & (q[:, 1] >= g.y_min - margin) & (q[:, 1] <= g.y_max + margin))

    def _static_like(self, det: Detections, static: np.ndarray, frame: np.ndarray) -> np.ndarray:
        """(n,) bool: more than ``static_fraction`` of the candidate's cells in the grid are static."""
        out = np.zeros(len(det.points), bool)
        for i, pts in enumerate(det.points):
            c = np.unique(self._cells(pts, frame), axis=0)
            out[i] = len(c) > 0 and static[c[:, 0], c[:, 1]].mean() > self.params.static_fraction
        return out

    def _layers(self, o_t: np.ndarray, frame: np.ndarray, det: Detections | None) -> np.ndarray:
        """(tau, H, W) bool forecast (module docstring, step 5)."""
        tr = self.tracker
        explained = np.zeros_like(o_t)
        if det is not None:
            confirmed_ids = set(tr.ids[tr.confirmed].tolist())
            for j, tid in tr.matched.items():
                if tid in confirmed_ids:
                    c = self._cells(det.points[j], frame)
                    explained[c[:, 0], c[:, 1]] = True
        base = o_t & ~explained  # static cells and whatever no confirmed track explains, in place
        centers, radii = tr.forecast_states(self.tau)
        local = inverse_transform_points(frame, centers.reshape(-1, 2)).reshape(centers.shape)
        if self.params.footprint == "disk":
            return base[None] | draw_disks(local, radii, self.grid)
        scans = cast_disks(local, radii, self._sensor.angles, self._sensor.max_range)
        inside = np.hypot(local[..., 0], local[..., 1]) <= radii  # a disk over the sensor: drawn whole
        whole = draw_disks(np.where(inside[..., None], local, 1e6), radii, self.grid)
        return base[None] | (scans_to_ogm(scans, self.grid, self._sensor.angles, self._sensor.max_range) >= 0.5) | whole
