"""The pedsim crowd model: a numpy port of libpedsim's agent dynamics.

libpedsim (``3rdparty/libpedsim/src/ped_agent.cpp`` of ``srl-freiburg/pedsim_ros``, with the
settings of TempleRAIL's ``pedsim_ros_with_gazebo`` fork, branch ``drl_vo``, used by DRL-VO and
by the FORTE paper's simulation) moves each agent with

    a = f_desired * desiredForce + f_social * socialForce + f_obstacle * obstacleForce
    v <- v + h a;  |v| capped at vmax;  p <- p + h v

* ``desiredForce`` = (e vmax - v) / tau toward the current waypoint (e its unit direction),
  or -v / tau when the agent has no destination (before it departs, after its last waypoint).
* ``socialForce`` (Moussaid, Helbing et al. 2009): for each neighbour j,
  d = p_j - p_i (divided by ``robot_distance_scale`` when j is the robot), t = lambda (v_i - v_j)
  + d / |d|, B = gamma |t|, theta = angle from t to d in (-pi, pi],
  f = -exp(-|d| / B - (n' B theta)^2) t^ - sign(theta) exp(-|d| / B - (n B theta)^2) left(t^),
  with t^ = t / |t| and left(x, y) = (-y, x). Centre distances, no radii (as in libpedsim).
* ``obstacleForce``: only the closest wall or pillar, exp(-(gap) / sigma) along the normal
  from its closest point to the agent, gap = distance minus the agent's radius.

What this port chooses where libpedsim leaves a choice (all in :class:`PedsimConfig`):
the agent radius in the obstacle gap is each pedestrian's own radius (libpedsim: 0.35 m for
all); neighbours are those within ``neighborhood_range`` (10 m) centre distance (libpedsim's
quadtree returns the agents of the leaves that touch that circle, a superset); the time step
is the env's physics substep (0.05 s by default; pedsim_ros runs at 25 Hz, 0.04 s); the
pedsim_simulator extras outside libpedsim (group, random and along-wall forces) are left out.
``contact_constraints`` (on by default) adds this package's speculative non-penetration of
walls and of pedestrian pairs (:func:`forte_gym.sim.agents.wall_constraint`), which libpedsim
does not have (its agents are points that may overlap); it only acts within a contact skin.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
import pymunk

from forte_gym.config import ConfigError
from forte_gym.sim.agents import (
    Crowd,
    PedestrianSpec,
    pedestrian_constraint,
    static_geometry,
    wall_constraint,
)
from forte_gym.spec import check_number


@dataclass(frozen=True)
class PedsimConfig:
    """libpedsim's parameters (TempleRAIL drl_vo settings) and the port's own choices."""

    force_desired: float = 1.0  # forceFactorDesired
    force_social: float = 5.1  # forceFactorSocial: pedsim_simulator's own Config default (TempleRAIL keeps it); libpedsim's 2.1
    force_obstacle: float = 10.0  # forceFactorObstacle (pedsim_simulator Config)
    sigma_obstacle: float = 0.2  # m, forceSigmaObstacle (pedsim_simulator Config)
    relaxation_time: float = 0.5  # s, tau of desiredForce
    lambda_importance: float = 2.0  # lambda: weight of the velocity difference in t_ij (Moussaid 2009)
    gamma: float = 0.35  # B = gamma |t_ij| (Moussaid 2009)
    n: float = 2.0  # angular decay of the sideways (angle) term (Moussaid 2009)
    n_prime: float = 3.0  # angular decay of the velocity (deceleration) term (Moussaid 2009)
    neighborhood_range: float = 10.0  # m, neighbours considered (libpedsim computeForces)
    # desired speeds (libpedsim draws vmax ~ N(1.34, 0.26) m/s per agent); used where a scenario
    # draws a speed from its speed range, clipped to mean +- 3 std; None keeps the scenario's draws
    desired_speed: tuple[float, float] | None = (1.34, 0.26)  # (mean, std) m/s
    contact_constraints: bool = True  # this package's non-penetration (not libpedsim; see module doc)
    waypoint_radius: float = 0.4  # m, a waypoint counts as reached within this distance (scenario routes)
    mass: float = 70.0  # kg, pymunk body mass (bodies are moved by velocity; mass has no effect)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "contact_constraints":
                if not isinstance(v, bool):
                    raise ConfigError(f"PedsimConfig.contact_constraints must be a bool, got {v!r}")
            elif f.name == "desired_speed":
                if v is None:
                    continue
                if not isinstance(v, (tuple, list)) or len(v) != 2:
                    raise ConfigError(f"PedsimConfig.desired_speed must be (mean, std) or None, got {v!r}")
                mean = check_number("PedsimConfig", "desired_speed[0]", v[0], positive=True)
                std = check_number("PedsimConfig", "desired_speed[1]", v[1], nonnegative=True)
                if mean - 3.0 * std <= 0.0:
                    raise ConfigError(f"PedsimConfig.desired_speed needs mean - 3 std > 0, got {v!r}")
                object.__setattr__(self, f.name, (mean, std))
            else:
                pos = f.name in ("sigma_obstacle", "relaxation_time", "gamma", "neighborhood_range",
                                 "waypoint_radius", "mass")
                object.__setattr__(self, f.name, check_number("PedsimConfig", f.name, v, positive=pos,
                                                              nonnegative=True))

    def speed_bounds(self) -> tuple[float, float]:
        """(low, high) m/s: the clip of the desired-speed draw (mean -+ 3 std)."""
        assert self.desired_speed is not None
        m, s = self.desired_speed
        return m - 3.0 * s, m + 3.0 * s


def desired_force(pos: np.ndarray, vel: np.ndarray, target: np.ndarray, vmax: np.ndarray,
                  active: np.ndarray, relaxation_time: float) -> np.ndarray:
    """libpedsim ``desiredForce`` (N, 2): (e vmax - v) / tau toward ``target``, -v / tau where
    not ``active`` (no destination)."""
    d = target - pos
    dist = np.sqrt((d * d).sum(-1))
    e = np.where((dist > 0.0)[:, None], d / np.where(dist > 0.0, dist, 1.0)[:, None], 0.0)
    goal = e * (vmax * active)[:, None]
    return (goal - vel) / relaxation_time


def social_force(pos: np.ndarray, vel: np.ndarray, cfg: PedsimConfig, others: np.ndarray | None = None,
                 others_mask: np.ndarray | None = None, robot_distance_scale: float = 1.0) -> np.ndarray:
    """libpedsim ``socialForce`` (N, 2), before the ``force_social`` factor.

    Args:
        pos, vel: (N, 2) agents moved by the model (each is a neighbour of the others).
        others: optional (M, 4) extra agents (x, y, vx, vy) that are neighbours but are not
            moved here (the robot, type ROBOT: its position difference is divided by
            ``robot_distance_scale``).
        others_mask: optional (N, M) bool, which agent reacts to which extra agent.
    """
    n = len(pos)
    src_p, src_v, scale = pos, vel, np.ones(n)
    if others is not None and len(others):
        src_p = np.concatenate([pos, others[:, :2]])
        src_v = np.concatenate([vel, others[:, 2:4]])
        scale = np.concatenate([scale, np.full(len(others), float(robot_distance_scale))])
    raw = src_p[None, :, :] - pos[:, None, :]  # (N, N+M, 2), from agent i to neighbour j
    centre = np.sqrt((raw * raw).sum(-1))
    use = centre <= cfg.neighborhood_range
    use[np.arange(n), np.arange(n)] = False  # no self interaction
    if others_mask is not None:
        use[:, n:] &= others_mask
    diff = raw / scale[None, :, None]
    dist = np.sqrt((diff * diff).sum(-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        ddir = np.where((dist > 0.0)[..., None], diff / dist[..., None], 0.0)  # Tvector::normalized
        t = cfg.lambda_importance * (vel[:, None, :] - src_v[None, :, :]) + ddir
        length = np.sqrt((t * t).sum(-1))
        use &= length > 0.0
        tdir = t / np.where(use, length, 1.0)[..., None]
        theta = np.arctan2(ddir[..., 1], ddir[..., 0]) - np.arctan2(tdir[..., 1], tdir[..., 0])
        theta = np.where(theta > math.pi, theta - 2.0 * math.pi, theta)  # Tangle::normalize
        theta = np.where(theta <= -math.pi, theta + 2.0 * math.pi, theta)
        b = cfg.gamma * length
        ratio = dist / np.where(use, b, 1.0)
        f_vel = -np.exp(-ratio - (cfg.n_prime * b * theta) ** 2)
        f_ang = -np.sign(theta) * np.exp(-ratio - (cfg.n * b * theta) ** 2)
    left = np.stack([-tdir[..., 1], tdir[..., 0]], axis=-1)
    f = f_vel[..., None] * tdir + f_ang[..., None] * left
    return np.where(use[..., None], f, 0.0).sum(1)


def obstacle_force(normals: np.ndarray, gaps: np.ndarray, sigma: float) -> np.ndarray:
    """libpedsim ``obstacleForce`` (N, 2), before the ``force_obstacle`` factor: only the
    closest static surface, exp(-gap / sigma) along its outward normal (``static_geometry``)."""
    n = len(gaps)
    if gaps.shape[1] == 0:
        return np.zeros((n, 2))
    k = np.argmin(gaps, axis=1)
    rows = np.arange(n)
    return np.exp(-gaps[rows, k] / sigma)[:, None] * normals[rows, k]


class PedsimCrowd(Crowd):
    """The pedestrians moved by the pedsim model (same routes, bodies and views as ``Crowd``).

    One libpedsim step per pymunk substep: ``plan(dt, robot)`` updates the waypoints and
    holds the robot agent for the control step, each ``integrate(h)`` computes the forces
    from the current state, updates the velocity (capped at the desired speed) and lets
    pymunk move the bodies by ``h v`` (their velocity is set, no force), as ``Tagent::move``.

    Args:
        robot_distance_scale: the robot's position difference is divided by this
            (TempleRAIL: ``robotPosDiffScalingFactor = 2``).
        Others as ``Crowd``; ``cfg`` is a :class:`PedsimConfig`.
    """

    def __init__(self, specs: Sequence[PedestrianSpec], space: pymunk.Space | None = None,
                 cfg: PedsimConfig | None = None, segments: np.ndarray | None = None,
                 circles: np.ndarray | None = None, sees_robot: np.ndarray | None = None,
                 robot_distance_scale: float = 2.0) -> None:
        self.robot_distance_scale = float(robot_distance_scale)
        self._robot = None
        super().__init__(specs, space, cfg or PedsimConfig(), segments, circles, sees_robot)

    def _speed_cap(self) -> np.ndarray:
        return self.pref_speed.copy()  # vmax: never faster than the desired speed

    def clone(self) -> PedsimCrowd:
        c = super().clone()
        c.robot_distance_scale, c._robot = self.robot_distance_scale, self._robot
        return c

    def plan(self, dt: float, robot: np.ndarray | None = None) -> None:
        """Update the waypoints and hold ``robot`` (x, y, radius, vx, vy) for this control step."""
        if self.n:
            self._update_waypoints()
        self._robot = None if robot is None else np.asarray(robot, dtype=np.float64).reshape(1, -1)

    def accelerations(self) -> np.ndarray:
        """(N, 2) libpedsim acceleration at the current state (with the held robot agent)."""
        cfg = self.cfg
        target = self.routes[self._rows, self.wp_index]
        active = (self.time >= self.depart_time) & ~self.finished
        acc = cfg.force_desired * desired_force(self.pos, self.vel, target, self.pref_speed, active,
                                                cfg.relaxation_time)
        if cfg.force_social > 0:
            others = mask = None
            if self._robot is not None:
                others = self._robot[:, [0, 1, 3, 4]]
                mask = None if self.sees_robot.all() else self.sees_robot[:, None]
            acc = acc + cfg.force_social * social_force(self.pos, self.vel, cfg, others, mask,
                                                        self.robot_distance_scale)
        if cfg.force_obstacle > 0:
            normals, gaps = static_geometry(self.pos, self.radius, self.segments, self.circles)
            acc = acc + cfg.force_obstacle * obstacle_force(normals, gaps, cfg.sigma_obstacle)
        return acc

    def integrate(self, h: float) -> None:
        """One libpedsim step of ``h`` seconds: v += h a, cap at vmax, p += h v."""
        if self.n:
            v = self.vel + h * self.accelerations()
            sp = np.sqrt((v * v).sum(-1))
            v = np.where((sp > self._vmax)[:, None], v / np.maximum(sp, 1e-300)[:, None] * self._vmax[:, None], v)
            if self.cfg.contact_constraints:
                v = pedestrian_constraint(self.pos, v, self.radius, h)
                v = wall_constraint(v, *static_geometry(self.pos, self.radius, self.segments, self.circles), h)
            for body, vi in zip(self.bodies, v.tolist()):
                body.velocity = vi
                body.force = (0.0, 0.0)
        self.space.step(h)
        if self.n:
            self.pos = np.array([b.position for b in self.bodies], dtype=np.float64)
            self.vel = np.array([b.velocity for b in self.bodies], dtype=np.float64)
