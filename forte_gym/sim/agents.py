"""The pedestrians of one episode: their specs, the contact constraints every crowd model
shares, and the social-force crowd (:class:`Crowd`, the base class of the pedsim crowd).

A vectorized Helbing-Molnar social-force model drives pymunk bodies. Each pedestrian is a
pymunk dynamic body (a disk) that follows a route of waypoints. The social force (goal
attraction, pedestrian-pedestrian and wall repulsion, and optionally repulsion from the robot)
is computed for the whole crowd at once in numpy and applied as body forces; pymunk integrates
the motion.

Pedestrian shapes collide with the robot only (pymunk filters). Contacts between people and
with walls are resolved by the social force plus speculative velocity constraints (impulses
that stop a body from closing a gap within the step, like a contact solver), computed in
numpy from the state alone. Pymunk's own contact solver would carry warm-start caches that a
copy does not reproduce; this way a clone rolled forward gives bit-identical futures
(``Crowd.clone``), which the privileged oracle API relies on.

The crowd models by name (:func:`forte_gym.sim.crowd.make_crowd`) live in
:mod:`forte_gym.sim.crowd`, above this module and :mod:`forte_gym.sim.pedsim`.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pymunk

from forte_gym.sim.config import SocialForceConfig
from forte_gym.sim.world import (
    CAT_PEDESTRIAN,
    CAT_ROBOT,
    COLLISION_PEDESTRIAN,
    closest_points_on_segments,
)

ROUTE_MODES = ("once", "pingpong", "loop")


@dataclass(frozen=True)
class PedestrianSpec:
    """One pedestrian: where it starts, the waypoints it walks, how fast and when.

    ``mode``: ``"once"`` stops at the last waypoint, ``"pingpong"`` walks the route back and
    forth, ``"loop"`` returns to the first waypoint after the last.
    """

    start: tuple[float, float]  # m, world
    waypoints: tuple[tuple[float, float], ...]  # m, world
    speed: float  # m/s, preferred walking speed
    radius: float = 0.25  # m
    depart_time: float = 0.0  # s, stands still at the start until then
    mode: str = "once"

    def __post_init__(self) -> None:
        if self.mode not in ROUTE_MODES:
            raise ValueError(f"route mode must be one of {ROUTE_MODES}, got {self.mode!r}")
        if len(self.waypoints) == 0:
            raise ValueError("a pedestrian needs at least one waypoint")
        if self.speed <= 0 or self.radius <= 0:
            raise ValueError("pedestrian speed and radius must be > 0")


def social_force(
    pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    desired_vel: np.ndarray,
    cfg: SocialForceConfig,
    segments: np.ndarray,
    circles: np.ndarray,
    others: np.ndarray | None = None,
    static: tuple[np.ndarray, np.ndarray] | None = None,
    others_mask: np.ndarray | None = None,
) -> np.ndarray:
    """Social-force accelerations (N, 2) in m/s^2.

    Args:
        pos, vel: (N, 2) positions (m) and velocities (m/s).
        radius: (N,) radii (m).
        desired_vel: (N, 2) preferred velocity toward the current waypoint (m/s).
        segments: (S, 4) static wall segments; circles: (P, 3) static pillars.
        others: optional (M, 3) extra agents (x, y, radius) that repel but are not moved
            (the robot, when pedestrians see it).
        static: optional precomputed ``static_geometry(pos, radius, segments, circles)``.
        others_mask: optional (N, M) bool, which pedestrian is repelled by which extra agent
            (all of them if None).
    """
    acc = (desired_vel - vel) / cfg.relaxation_time
    n = len(pos)
    speed = np.sqrt((desired_vel * desired_vel).sum(-1))
    e = desired_vel / np.maximum(speed, 1e-9)[:, None]  # walking direction (0 when standing)
    src_pos, src_rad = pos, radius
    if others is not None and len(others):
        src_pos = np.concatenate([pos, others[:, :2]])
        src_rad = np.concatenate([radius, others[:, 2]])
    if len(src_pos) > 1:
        d = pos[:, None, :] - src_pos[None, :, :]  # (N, N+M, 2) from source to pedestrian
        dist = np.sqrt((d * d).sum(-1))
        idx = np.arange(n)
        dist[idx, idx] = np.inf  # no self interaction
        nrm = d / np.maximum(dist, 1e-9)[..., None]
        mag = cfg.ped_strength * np.exp((radius[:, None] + src_rad[None, :] - dist) / cfg.ped_range)
        cos_phi = -(nrm * e[:, None, :]).sum(-1)  # 1 when the source is straight ahead
        w = cfg.anisotropy + (1.0 - cfg.anisotropy) * 0.5 * (1.0 + cos_phi)
        mag = np.where(dist < cfg.interaction_cutoff, mag * w, 0.0)
        if others_mask is not None and src_pos.shape[0] > n:
            mag[:, n:] = np.where(others_mask, mag[:, n:], 0.0)
        acc = acc + (mag[..., None] * nrm).sum(1)
        # sidestep to the right of the walking direction for people ahead (breaks the
        # symmetric head-on deadlock of the pure model; right-hand traffic convention)
        ahead = mag * np.maximum(cos_phi, 0.0)
        right = np.stack([e[:, 1], -e[:, 0]], axis=-1)
        acc = acc + cfg.side_bias * ahead.sum(1)[:, None] * right
    normals, gaps = static_geometry(pos, radius, segments, circles) if static is None else static
    if gaps.shape[1]:
        mag = cfg.wall_strength * np.exp(-gaps / cfg.wall_range)
        acc = acc + (mag[..., None] * normals).sum(1)
    a = np.sqrt((acc * acc).sum(-1))
    return acc * np.minimum(1.0, cfg.max_accel / np.maximum(a, 1e-12))[:, None]


def static_geometry(
    pos: np.ndarray, radius: np.ndarray, segments: np.ndarray, circles: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals (N, S+P, 2) from every wall segment and pillar to each pedestrian,
    and the surface gaps (N, S+P) in m (negative when overlapping)."""
    normals, gaps = [np.zeros((len(pos), 0, 2))], [np.zeros((len(pos), 0))]
    if len(segments):
        q, d = closest_points_on_segments(pos, segments)
        normals.append((pos[:, None, :] - q) / np.maximum(d, 1e-9)[..., None])
        gaps.append(d - radius[:, None])
    if len(circles):
        w = pos[:, None, :] - circles[None, :, :2]
        d = np.sqrt((w * w).sum(-1))
        normals.append(w / np.maximum(d, 1e-9)[..., None])
        gaps.append(d - radius[:, None] - circles[None, :, 2])
    return np.concatenate(normals, axis=1), np.concatenate(gaps, axis=1)


def wall_constraint(vel: np.ndarray, normals: np.ndarray, gaps: np.ndarray, dt: float,
                    skin: float = 0.25) -> np.ndarray:
    """Non-penetration of walls and pillars as a speculative velocity constraint (m/s).

    For every static surface within ``skin`` m (``normals``, ``gaps`` from
    ``static_geometry``), the velocity component into it is limited to what closes the gap
    within ``dt`` (an overlapping pedestrian is pushed out over one step). Returns a copy.
    A pure function of the state, so it keeps crowd clones exact (pymunk contacts would
    carry hidden solver state between steps).
    """
    vel = vel.copy()
    for i, j in zip(*np.nonzero(gaps < skin)):  # few contacts at a time
        vn_min = -gaps[i, j] / dt
        vn = vel[i] @ normals[i, j]
        if vn < vn_min:
            vel[i] = vel[i] + (vn_min - vn) * normals[i, j]
    return vel


def pedestrian_constraint(pos: np.ndarray, vel: np.ndarray, radius: np.ndarray, dt: float,
                          skin: float = 0.25) -> np.ndarray:
    """Non-overlap of pedestrians as a speculative velocity constraint (m/s): for pairs within
    ``skin`` m, the closing normal speed is limited to what closes the gap within ``dt`` (an
    overlap is undone over one step); both people share the correction. Returns a copy."""
    vel = vel.copy()
    n = len(pos)
    if n < 2:
        return vel
    d = pos[:, None, :] - pos[None, :, :]
    dist = np.sqrt((d * d).sum(-1))
    gap = dist - radius[:, None] - radius[None, :]
    ii, jj = np.nonzero(gap < skin)
    keep = ii < jj
    ii, jj = ii[keep], jj[keep]
    for i, j in zip(ii, jj):
        nrm = d[i, j] / max(dist[i, j], 1e-9)  # from j to i
        closing = (vel[j] - vel[i]) @ nrm  # > 0 when approaching
        allowed = gap[i, j] / dt
        if closing > allowed:
            corr = 0.5 * (closing - allowed) * nrm
            vel[i] = vel[i] + corr
            vel[j] = vel[j] - corr
    return vel


class Crowd:
    """The pedestrians of one episode: route-following state plus pymunk bodies.

    Args:
        specs: the pedestrians.
        space: the pymunk space to add the bodies to (a private one if None).
        cfg: social-force parameters.
        segments, circles: static geometry the pedestrians avoid (arrays as in StaticWorld).
        sees_robot: (N,) bool, which pedestrians react to the robot when one is passed to
            ``plan``/``step`` (all if None; the env's ``robot_interaction="partial"`` draws it).
    """

    def __init__(
        self,
        specs: Sequence[PedestrianSpec],
        space: pymunk.Space | None = None,
        cfg: SocialForceConfig | None = None,
        segments: np.ndarray | None = None,
        circles: np.ndarray | None = None,
        sees_robot: np.ndarray | None = None,
    ) -> None:
        self.cfg = cfg or SocialForceConfig()
        self.space = space if space is not None else _empty_space()
        self.segments = np.zeros((0, 4)) if segments is None else segments
        self.circles = np.zeros((0, 3)) if circles is None else circles
        n = len(specs)
        self.n = n
        self.radius = np.array([s.radius for s in specs], dtype=np.float64)
        self.pref_speed = np.array([s.speed for s in specs], dtype=np.float64)
        self.depart_time = np.array([s.depart_time for s in specs], dtype=np.float64)
        w = max((len(s.waypoints) for s in specs), default=1)
        self.routes = np.zeros((n, w, 2))
        self.n_waypoints = np.array([len(s.waypoints) for s in specs], dtype=np.int64)
        for i, s in enumerate(specs):
            self.routes[i, : len(s.waypoints)] = s.waypoints
        self.modes = [s.mode for s in specs]
        self._stops_at_end = np.array([m == "once" for m in self.modes], dtype=bool)
        self.sees_robot = np.ones(n, dtype=bool) if sees_robot is None else np.asarray(sees_robot, dtype=bool).copy()
        if self.sees_robot.shape != (n,):
            raise ValueError(f"sees_robot must have shape ({n},), got {self.sees_robot.shape}")
        self._vmax = self._speed_cap()
        self._rows = np.arange(n)
        self.wp_index = np.zeros(n, dtype=np.int64)
        self.wp_step = np.ones(n, dtype=np.int64)  # +1 / -1 for pingpong
        self.finished = np.zeros(n, dtype=bool)
        self.pos = np.array([s.start for s in specs], dtype=np.float64).reshape(n, 2)
        self.vel = np.zeros((n, 2))
        self.time = 0.0  # s since the episode start
        self.bodies: list[pymunk.Body] = []
        self._add_bodies()

    # -- construction ------------------------------------------------------------------
    def _speed_cap(self) -> np.ndarray:
        """(N,) m/s, the speed no pedestrian exceeds."""
        return self.cfg.max_speed_factor * self.pref_speed

    def _add_bodies(self) -> None:
        filt = pymunk.ShapeFilter(categories=CAT_PEDESTRIAN, mask=CAT_ROBOT)
        for i in range(self.n):
            body = pymunk.Body(self.cfg.mass, math.inf)
            body.position = (float(self.pos[i, 0]), float(self.pos[i, 1]))
            body.velocity = (float(self.vel[i, 0]), float(self.vel[i, 1]))
            shape = pymunk.Circle(body, float(self.radius[i]))
            shape.collision_type = COLLISION_PEDESTRIAN
            shape.filter = filt
            self.space.add(body, shape)
            self.bodies.append(body)

    def clone(self) -> Crowd:
        """An independent copy in a private space whose future is bit-identical to this one's."""
        c = type(self).__new__(type(self))
        c.cfg, c.space, c.segments, c.circles, c.n = self.cfg, _empty_space(), self.segments, self.circles, self.n
        for name in ("radius", "pref_speed", "depart_time", "routes", "n_waypoints", "wp_index",
                     "wp_step", "finished", "pos", "vel", "_stops_at_end", "_vmax", "_rows", "sees_robot"):
            setattr(c, name, getattr(self, name).copy())
        c.modes, c.time, c.bodies = list(self.modes), self.time, []
        c._add_bodies()
        return c

    # -- dynamics ----------------------------------------------------------------------
    def _update_waypoints(self) -> None:
        if self.n == 0:
            return
        target = self.routes[self._rows, self.wp_index]
        reached = ((self.pos - target) ** 2).sum(-1) < self.cfg.waypoint_radius ** 2
        reached &= ~self.finished
        for i in np.flatnonzero(reached):  # rare events: a plain loop is clearer
            k, last, mode = self.wp_index[i], self.n_waypoints[i] - 1, self.modes[i]
            if mode == "once":
                if k < last:
                    self.wp_index[i] = k + 1
                else:
                    self.finished[i] = True
            elif mode == "loop":
                self.wp_index[i] = (k + 1) % (last + 1)
            elif last > 0:  # pingpong
                if not 0 <= k + self.wp_step[i] <= last:
                    self.wp_step[i] = -self.wp_step[i]
                self.wp_index[i] = k + self.wp_step[i]

    def desired_velocity(self) -> np.ndarray:
        """(N, 2) preferred velocity toward the current waypoint (0 before departure / at the end)."""
        d = self.routes[self._rows, self.wp_index] - self.pos
        dist = np.sqrt((d * d).sum(-1))
        active = (self.time >= self.depart_time) & ~self.finished
        # slow down over the last metre before a final stop
        speed = self.pref_speed * active
        final = self._stops_at_end & (self.wp_index == self.n_waypoints - 1)
        speed = np.where(final, speed * np.minimum(1.0, dist), speed)
        return d * (speed / np.maximum(dist, 1e-9))[:, None]

    def step(self, dt: float, robot: np.ndarray | None = None, substeps: int = 1) -> None:
        """Advance by ``dt`` seconds: one social-force evaluation (pedestrians decide at the
        control rate), held over ``substeps`` pymunk integration steps.

        ``robot`` (x, y, radius[, vx, vy]) makes the pedestrians in ``sees_robot`` avoid the
        robot (this model uses its disk only).
        """
        self.plan(dt, robot)
        for _ in range(substeps):
            self.integrate(dt / substeps)
        self.finish(dt)

    def plan(self, dt: float, robot: np.ndarray | None = None) -> None:
        """Evaluate the social force for the coming ``dt`` seconds (step 1 of ``step``)."""
        if self.n == 0:
            self._force = []
            return
        self._update_waypoints()
        dv = self.desired_velocity()
        others = mask = None
        if robot is not None:
            others = np.asarray(robot, dtype=np.float64).reshape(1, -1)[:, :3]
            mask = None if self.sees_robot.all() else self.sees_robot[:, None]
        static = static_geometry(self.pos, self.radius, self.segments, self.circles)
        acc = social_force(self.pos, self.vel, self.radius, dv, self.cfg, self.segments, self.circles,
                           others, static, mask)
        # contacts act like a solver would: an impulse removes the closing velocity now ...
        vel0 = pedestrian_constraint(self.pos, self.vel, self.radius, dt)
        vel0 = wall_constraint(vel0, *static, dt)
        for i in np.flatnonzero((vel0 != self.vel).any(axis=1)):
            self.bodies[i].velocity = (float(vel0[i, 0]), float(vel0[i, 1]))
        self.vel = vel0
        # ... and the force lands on a capped, wall-respecting velocity after dt
        v_new = self.vel + acc * dt
        sp = np.sqrt((v_new * v_new).sum(-1))
        v_new *= np.minimum(1.0, self._vmax / np.maximum(sp, 1e-12))[:, None]
        v_new = pedestrian_constraint(self.pos, v_new, self.radius, dt)
        v_new = wall_constraint(v_new, *static, dt)
        self._force = ((v_new - self.vel) * (self.cfg.mass / dt)).tolist()

    def integrate(self, h: float) -> None:
        """One pymunk substep of ``h`` seconds under the planned forces (step 2, repeated)."""
        for body, f in zip(self.bodies, self._force):
            body.force = f
        self.space.step(h)

    def finish(self, dt: float) -> None:
        """Read the bodies' state back and advance the clock (step 3)."""
        if self.n:
            self.pos = np.array([b.position for b in self.bodies], dtype=np.float64)
            self.vel = np.array([b.velocity for b in self.bodies], dtype=np.float64)
        self.time += dt

    # -- views -------------------------------------------------------------------------
    def states(self) -> np.ndarray:
        """(N, 5) world states (x, y, vx, vy, radius) in m and m/s."""
        return np.concatenate([self.pos, self.vel, self.radius[:, None]], axis=1)

    def circles_array(self) -> np.ndarray:
        """(N, 3) circles (x, y, radius) for ray casting."""
        return np.concatenate([self.pos, self.radius[:, None]], axis=1)

    def headings(self) -> np.ndarray:
        """(N,) walking direction (rad): velocity direction, or toward the waypoint when standing."""
        target = self.routes[np.arange(self.n), self.wp_index]
        d = np.where((np.abs(self.vel).sum(-1) > 1e-3)[:, None], self.vel, target - self.pos)
        return np.arctan2(d[:, 1], d[:, 0])


def _empty_space() -> pymunk.Space:
    space = pymunk.Space()
    space.gravity = (0.0, 0.0)
    return space
