"""The privileged kinodynamic planner: the physical limit of navigation in the invisible crowd.

``make_policy("privileged")`` (registered in ``policies.methods.METHODS``) is an upper bound, never a
baseline: at the first step of an episode it reads the simulator's true state (the robot's
pose and reached velocity, a clone of the crowd, the static world), plans the whole
trajectory to the goal over the crowd's true future, and then replays that command sequence
open loop. In the default crowd the pedestrians ignore the robot, so their future does not
depend on what the robot does and the plan is exact: its replay in the env meets the same
pedestrians at the same substeps.

The search (docs/privileged.md has the details and the figures):

* state (x, y, theta, v, omega, k): pose, reached velocity, env step k after the plan's start;
* motion primitive: one command (v_cmd, omega_cmd) held for one 0.1 s env step, integrated
  through the robot's own velocity smoother and unicycle arc at every physics substep (the
  same float operations as ``forte_gym.sim.robot.DiffDriveRobot.step``, so the planned
  positions are bit-identical to the replay's); commands are the reachable window
  {v - acc_v dt, v, v + acc_v dt} x {omega - acc_omega dt, omega, omega + acc_omega dt} clipped
  to the limits (9 commands; waiting and reversing included), rounded to float32 so a float32
  action gives the same motion;
* collision: at every physics substep (where the env tests contacts), the robot disk
  (radius + ``margin``) against each pedestrian disk at that substep (positions from a clone
  of the crowd stepped exactly as the env steps it) and against the static segments and
  circles; success as the env counts it (within ``goal_tolerance`` at the end of a step);
* weighted A* on time: g = k dt, h = the least time to cover the static shortest-path
  distance to the goal (a 16-connected geodesic over a 5 cm grid of the walls inflated by the
  robot, bilinear) from the current speed at the acceleration limit; f = g + weight h (2);
  duplicates pruned on a (k, x, y, theta, v, omega) lattice (5 cm, 5 deg, the velocity
  levels); 32 open states expanded per vectorized step; 100 000 expansions at most;
* fallback when A* spends its expansion budget: a time-layered beam search (at each step
  ``width`` distinct states, taken round robin over 0.25 m squares by least h, so states that
  wait stay beside those that rush ahead), widths 256, 1024, 4096;
* every found plan is replayed once through a twin of the env's step (the crowd clone, the
  robot class and pymunk's contact test) before it is reported as solvable.

``last_plan`` (a :class:`PlanResult`) says per episode ``status``: ``"solvable"`` (a verified
collision-free plan), ``"unsolvable"`` (a certificate: the goal is not connected to the start
in the static free space, the start overlaps an obstacle, or the A* search exhausted every
state of its lattice within the time limit; see ``reason`` and ``certified``) or ``"unknown"``
(the budgets ran out). Without a plan the policy drives the longest collision-free partial
plan that ends closest to the goal, then holds (0, 0).

Reactive crowds: the plan is exact only when the crowd ignores the robot. ``attach_env``
refuses (``ValueError``) an env whose pedestrians react to the robot
(``robot_interaction`` other than ``"invisible"``).
"""
from __future__ import annotations

import dataclasses
import heapq
import math
import time
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from forte_gym.config import ConfigError, from_kwargs

__all__ = ["PrivilegedConfig", "PlanResult", "PrivilegedPlanner", "make_privileged", "plan_episode",
           "replay_plan", "STATUSES"]

STATUSES = ("solvable", "unsolvable", "unknown")
_EPS = 1e-9  # m, numerical slack of the collision and goal tests (the env's tests are strict)


@dataclass(frozen=True)
class PrivilegedConfig:
    """Knobs of the privileged planner (units on each field).

    ``margin`` inflates the robot radius in every collision test (m; 0 = the physical limit).
    ``weight`` is the A* heuristic weight (1 = plain A*, larger = greedier and faster).
    ``max_expansions`` caps A*'s node expansions (``astar_batch`` open states are expanded
    per vectorized step), ``beam_widths`` are the beam fallback's widths tried in order (a
    ``beam_greedy`` share of each layer is its best states, the rest is taken round robin over
    ``beam_cell`` m squares), ``time_budget_s`` caps the wall-clock time of one plan (all
    stages), after which the status is ``"unknown"``. ``xy_res`` (m), ``heading_bins`` and
    the velocity lattice define which states count as duplicates; ``grid_res`` (m) is the
    heuristic's grid. ``n_v`` / ``n_omega`` are the commands per axis of the reachable
    window (3 x 3 = 9). ``horizon_s``: the planning horizon (None: what is left of the env's
    time limit). ``verify``: replay every found plan through a twin of the env's step.
    """

    margin: float = 0.0
    weight: float = 2.0
    max_expansions: int = 100000
    astar_batch: int = 32
    beam_widths: tuple[int, ...] = (256, 1024, 4096)
    beam_cell: float = 0.25
    beam_greedy: float = 0.0
    time_budget_s: float = 120.0
    xy_res: float = 0.05
    heading_bins: int = 72
    grid_res: float = 0.05
    n_v: int = 3
    n_omega: int = 3
    horizon_s: float | None = None
    verify: bool = True

    def __post_init__(self) -> None:
        for name in ("margin",):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ConfigError(f"PrivilegedConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.beam_greedy <= 1.0:
            raise ConfigError(f"PrivilegedConfig.beam_greedy must be in [0, 1], got {self.beam_greedy!r}")
        for name in ("weight", "time_budget_s", "xy_res", "grid_res", "beam_cell"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ConfigError(f"PrivilegedConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("max_expansions", "astar_batch", "heading_bins", "n_v", "n_omega"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise ConfigError(f"PrivilegedConfig.{name} must be a positive integer, got {getattr(self, name)!r}")
        object.__setattr__(self, "beam_widths", tuple(int(b) for b in self.beam_widths))
        if any(b < 1 for b in self.beam_widths):
            raise ConfigError(f"PrivilegedConfig.beam_widths must be positive, got {self.beam_widths!r}")
        if self.horizon_s is not None and not self.horizon_s > 0:
            raise ConfigError(f"PrivilegedConfig.horizon_s must be > 0 or None, got {self.horizon_s!r}")


@dataclass
class PlanResult:
    """One plan. ``commands`` (K, 2) float64 (v, omega) per env step from the plan's start;
    ``states`` (K + 1, 5) the planned (x, y, theta, v, omega) at the end of each step (row 0:
    the start); ``planned_ttg`` s from the plan's start to the step where the goal is reached
    (None unless solvable); ``sim_time_start`` s, the env time the plan starts at."""

    status: str
    reason: str
    commands: np.ndarray
    states: np.ndarray
    planned_ttg: float | None = None
    expansions: int = 0
    plan_time_s: float = 0.0
    stage: str = ""
    certified: bool = False
    verified: bool | None = None
    sim_time_start: float = 0.0
    horizon_steps: int = 0
    stages: list[dict[str, Any]] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """A JSON-friendly dict without the arrays."""
        d = {k: v for k, v in dataclasses.asdict(self).items() if k not in ("commands", "states")}
        d["n_commands"] = len(self.commands)
        return d


# -- the env's world, read once per plan ---------------------------------------------------

def _crowd_reacts(u: Any) -> str | None:
    """Why the env's crowd reacts to the robot (None when it ignores it)."""
    cfg = u.config
    mode = getattr(cfg, "robot_interaction", "invisible")
    if mode not in (None, "invisible"):
        return f"robot_interaction={mode!r}"
    return None


def _remaining_steps(env: Any) -> int:
    """Env steps left before truncation: the env's time limit, or a shorter TimeLimit wrapper."""
    u = env.unwrapped
    left = int(u.max_steps) - int(round(u.sim_time / u.dt))
    e = env
    while e is not u and e is not None:
        if hasattr(e, "_max_episode_steps") and hasattr(e, "_elapsed_steps"):
            left = min(left, int(e._max_episode_steps) - int(e._elapsed_steps or 0))
        e = getattr(e, "env", None)
    return max(left, 0)


class _CrowdFuture:
    """Pedestrian positions at every physics substep of the future, from a clone of the crowd
    stepped as ``ForteEnv.step`` steps it (plan, substep integrations, finish), extended lazily."""

    def __init__(self, crowd: Any, dt: float, substeps: int) -> None:
        self.clone = crowd.clone()
        self.dt, self.S, self.h = dt, substeps, dt / substeps
        self.radius = crowd.radius.copy()
        self.n = crowd.n
        self.pos = np.zeros((0, self.n, 2))  # (steps * S, N, 2)

    def upto(self, k: int) -> np.ndarray:
        """Positions for steps 0 .. k-1 (k * S substep rows)."""
        need = k * self.S
        if len(self.pos) < need:
            rows = []
            c = self.clone
            for _ in range(len(self.pos) // self.S, k):
                c.plan(self.dt, None)
                for _ in range(self.S):
                    c.integrate(self.h)
                    rows.append([tuple(b.position) for b in c.bodies] if self.n else [])
                c.finish(self.dt)
            new = np.asarray(rows, dtype=np.float64).reshape(-1, self.n, 2)
            self.pos = np.concatenate([self.pos, new]) if len(self.pos) else new
        return self.pos


class _World:
    """Static geometry, heuristic grid and collision tests for one plan."""

    def __init__(self, u: Any, cfg: PrivilegedConfig) -> None:
        spec = u.robot_spec
        self.cfg = cfg
        self.r = float(spec.radius) + cfg.margin
        self.segs = np.asarray(u.static_segments, dtype=np.float64).reshape(-1, 4)
        self.circ = np.asarray(u.static_circles, dtype=np.float64).reshape(-1, 3)
        self.goal = np.asarray(u.goal_world, dtype=np.float64)
        self.tol = float(u.config.goal_tolerance)
        self.v_max, self.acc = float(spec.v_max), float(spec.acc_v)
        self.max_step = max(abs(spec.v_min), spec.v_max) * u.dt / u.config.physics_substeps
        self._grid(u)

    def clearance(self, pts: np.ndarray) -> np.ndarray:
        """(M,) distance (m) from points (M, 2) to the nearest static surface (inf: none)."""
        out = np.full(len(pts), np.inf)
        if len(self.segs):
            a = self.segs[None, :, :2]
            e = self.segs[None, :, 2:] - a
            ee = np.maximum((e * e).sum(-1), 1e-12)
            t = np.clip(((pts[:, None, :] - a) * e).sum(-1) / ee, 0.0, 1.0)
            q = a + t[..., None] * e - pts[:, None, :]
            out = np.sqrt((q * q).sum(-1)).min(axis=1)
        if len(self.circ):
            w = pts[:, None, :] - self.circ[None, :, :2]
            out = np.minimum(out, (np.sqrt((w * w).sum(-1)) - self.circ[None, :, 2]).min(axis=1))
        return out

    def collision_free(self, pts: np.ndarray) -> np.ndarray:
        """(M,) whether the robot disk (radius + margin) at points (M, 2) clears every static
        shape: the grid's clearance at the nearest cell centre minus the distance to it is a
        lower bound (1-Lipschitz); the exact distance only where that bound is not enough."""
        g = self.cfg.grid_res
        ix = np.clip(np.rint((pts[:, 0] - self.lo[0]) / g).astype(np.int64), 0, self.nx - 1)
        iy = np.clip(np.rint((pts[:, 1] - self.lo[1]) / g).astype(np.int64), 0, self.ny - 1)
        off = np.hypot(pts[:, 0] - (self.lo[0] + g * ix), pts[:, 1] - (self.lo[1] + g * iy))
        ok = self._clear_grid[iy, ix] - off > self.r + _EPS
        unsure = np.flatnonzero(~ok)
        if len(unsure):
            ok[unsure] = self.clearance(pts[unsure]) > self.r + _EPS
        return ok

    def _grid(self, u: Any) -> None:
        """Geodesic distance to the goal region over the statically free cells (permissive)."""
        from scipy import ndimage
        g = self.cfg.grid_res
        b = u.world.bounds
        pts_all = np.concatenate([self.segs[:, :2], self.segs[:, 2:], self.circ[:, :2],
                                  np.asarray(u.robot_pose[:2])[None], self.goal[None]])
        lo = np.minimum(np.array(b[:2]), pts_all.min(axis=0)) - 1.0
        hi = np.maximum(np.array(b[2:]), pts_all.max(axis=0)) + 1.0
        nx, ny = int(math.ceil((hi[0] - lo[0]) / g)) + 1, int(math.ceil((hi[1] - lo[1]) / g)) + 1
        self.lo, self.nx, self.ny = lo, nx, ny
        xs, ys = lo[0] + g * np.arange(nx), lo[1] + g * np.arange(ny)
        cx, cy = np.meshgrid(xs, ys)  # (ny, nx)
        centers = np.stack([cx.ravel(), cy.ravel()], axis=1)
        clear = np.concatenate([self.clearance(c) for c in np.array_split(centers, max(1, len(centers) // 4096))])
        # permissive: a cell is free if a robot centre inside it (or between two substep
        # positions through it) could be collision-free, so "unreachable" is a certificate
        slack = g * math.sqrt(0.5) + 0.5 * self.max_step + 1e-6
        free = (clear >= self.r - slack).reshape(ny, nx)
        self._clear_grid = clear.reshape(ny, nx)
        dgoal = np.sqrt(((centers - self.goal) ** 2).sum(-1)).reshape(ny, nx)
        goal_mask = free & (dgoal <= self.tol + g * math.sqrt(0.5) + 1e-9)
        # the certificate: 8-connected components of the permissive free cells
        labels, _ = ndimage.label(free, structure=np.ones((3, 3), dtype=int))
        self._labels, self._goal_labels = labels, set(np.unique(labels[goal_mask]).tolist()) - {0}
        # the heuristic: 16-connected geodesic distance (within 3 % of the Euclidean length)
        self.dist = np.full((ny, nx), np.inf)
        if goal_mask.any():
            self.dist = _geodesic_field(free, goal_mask) * g
        self._offset = g * math.sqrt(0.5)
        # bilinear lookups: unreachable corners get a large finite value (the node itself is
        # tested exactly; the nearest cell says whether it is reachable at all)
        self._dist_f = np.where(np.isfinite(self.dist), self.dist, 1e3)

    def statically_connected(self, x: float, y: float) -> bool:
        """Whether the permissive free cell of (x, y) is 8-connected to the goal region."""
        g = self.cfg.grid_res
        ix, iy = int(round((x - self.lo[0]) / g)), int(round((y - self.lo[1]) / g))
        if not (0 <= ix < self.nx and 0 <= iy < self.ny):
            return True  # outside the grid: no certificate
        return int(self._labels[iy, ix]) in self._goal_labels

    def geodesic(self, xy: np.ndarray) -> np.ndarray:
        """(M,) static shortest-path distance (m) from points (M, 2) to the goal region
        (bilinear in the grid, slightly underestimated; inf where no free path is known)."""
        g = self.cfg.grid_res
        fx = (xy[:, 0] - self.lo[0]) / g
        fy = (xy[:, 1] - self.lo[1]) / g
        inside = (fx >= 0) & (fx <= self.nx - 1) & (fy >= 0) & (fy <= self.ny - 1)
        ix0 = np.clip(np.floor(fx).astype(np.int64), 0, self.nx - 2)
        iy0 = np.clip(np.floor(fy).astype(np.int64), 0, self.ny - 2)
        ax, ay = np.clip(fx - ix0, 0.0, 1.0), np.clip(fy - iy0, 0.0, 1.0)
        D = self._dist_f
        d = ((1 - ay) * ((1 - ax) * D[iy0, ix0] + ax * D[iy0, ix0 + 1])
             + ay * ((1 - ax) * D[iy0 + 1, ix0] + ax * D[iy0 + 1, ix0 + 1]))
        near = self.dist[np.clip(np.rint(fy).astype(np.int64), 0, self.ny - 1),
                         np.clip(np.rint(fx).astype(np.int64), 0, self.nx - 1)]
        d = np.where(np.isfinite(near), np.maximum(d - self._offset, 0.0), np.inf)
        euclid = np.maximum(np.hypot(xy[:, 0] - self.goal[0], xy[:, 1] - self.goal[1]) - self.tol, 0.0)
        return np.where(inside, d, euclid)

    def time_to_go(self, xy: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(M,) least time (s) to cover the geodesic distance from speed v under the limits."""
        d = self.geodesic(xy)
        v0 = np.clip(v, 0.0, self.v_max)
        d_acc = (self.v_max ** 2 - v0 ** 2) / (2.0 * self.acc)
        with np.errstate(invalid="ignore"):
            cruise = (self.v_max - v0) / self.acc + (d - d_acc) / self.v_max
            ramp = (np.sqrt(v0 * v0 + 2.0 * self.acc * np.minimum(d, 1e6)) - v0) / self.acc
        t = np.where(d >= d_acc, cruise, ramp)
        return np.where(np.isfinite(d), np.maximum(t, 0.0), np.inf)


def _geodesic_field(free: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """Shortest 16-connected path length (in cells, Euclidean edge lengths) from the
    ``sources`` cells to every ``free`` cell of a (ny, nx) grid; inf where unreachable."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    ny, nx = free.shape
    idx = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, wts = [], [], []
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            if (dy, dx) == (0, 0) or math.gcd(abs(dy), abs(dx)) != 1:
                continue
            ys0, ys1 = max(0, -dy), min(ny, ny - dy)
            xs0, xs1 = max(0, -dx), min(nx, nx - dx)
            a = free[ys0:ys1, xs0:xs1]
            b = free[ys0 + dy:ys1 + dy, xs0 + dx:xs1 + dx]
            if abs(dy) == 2 or abs(dx) == 2:  # a knight move also needs the two cells it passes
                a = a & free[ys0 + (dy // 2 if abs(dy) == 2 else 0):ys1 + (dy // 2 if abs(dy) == 2 else 0),
                             xs0 + (dx // 2 if abs(dx) == 2 else 0):xs1 + (dx // 2 if abs(dx) == 2 else 0)]
            ok = a & b
            rows.append(idx[ys0:ys1, xs0:xs1][ok])
            cols.append(idx[ys0 + dy:ys1 + dy, xs0 + dx:xs1 + dx][ok])
            wts.append(np.full(int(ok.sum()), math.hypot(dy, dx)))
    n = ny * nx
    graph = coo_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
    d = dijkstra(graph, directed=False, indices=idx[sources], min_only=True)
    return d.reshape(ny, nx)


# -- robot motion (the float operations of DiffDriveRobot.step, vectorized) ------------------

class _Motion:
    """The command window and the one-step integration of the env's robot.

    ``expand`` applies every command of the reachable window to every state at once, with the
    float operations of ``DiffDriveRobot.step`` in the same order (numpy's sin/cos/remainder
    and IEEE arithmetic give the env's values bit for bit), at every physics substep."""

    def __init__(self, spec: Any, dt: float, substeps: int, cfg: PrivilegedConfig) -> None:
        self.spec, self.S = spec, substeps
        self.h = dt / substeps
        self.dv, self.dw = spec.acc_v * self.h, spec.acc_omega * self.h
        self.step_v, self.step_w = spec.acc_v * dt, spec.acc_omega * dt
        # offsets in the order ties prefer: faster first, straighter first
        fv = np.linspace(-1.0, 1.0, cfg.n_v) if cfg.n_v > 1 else np.zeros(1)
        fw = np.linspace(-1.0, 1.0, cfg.n_omega) if cfg.n_omega > 1 else np.zeros(1)
        self.fv = fv[np.argsort(-fv, kind="stable")]
        self.fw = fw[np.lexsort((-fw, np.abs(fw)))]
        self.C = len(self.fv) * len(self.fw)

    def expand(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """States X (M, 5) -> children (M C, 5), commands (M C, 2) float32-exact, parent
        indices (M C,), substep positions (M C, S, 2)."""
        s = self.spec
        M = len(X)
        V = np.clip(X[:, 3:4] + self.fv[None] * self.step_v, s.v_min, s.v_max).astype(np.float32).astype(np.float64)
        W = np.clip(X[:, 4:5] + self.fw[None] * self.step_w, -s.omega_max, s.omega_max).astype(np.float32)
        W = W.astype(np.float64)
        nv, nw = V.shape[1], W.shape[1]
        vc = np.repeat(V, nw, axis=1).ravel()
        wc = np.tile(W, (1, nv)).ravel()
        par = np.repeat(np.arange(M), nv * nw)
        x, y, th, v, w = (X[par, j].copy() for j in range(5))
        h, pi = self.h, math.pi
        pts = np.empty((len(par), self.S, 2))
        for k in range(self.S):
            v = np.minimum(np.maximum(vc, v - self.dv), v + self.dv)
            w = np.minimum(np.maximum(wc, w - self.dw), w + self.dw)
            straight = np.abs(w) < 1e-9
            th2 = th + w * h
            with np.errstate(divide="ignore", invalid="ignore"):
                r = v / w
                x = np.where(straight, x + v * h * np.cos(th), x + r * (np.sin(th2) - np.sin(th)))
                y = np.where(straight, y + v * h * np.sin(th), y - r * (np.cos(th2) - np.cos(th)))
            th = np.where(straight, th, th2)
            th = np.remainder(th + pi, 2.0 * pi) - pi
            pts[:, k, 0], pts[:, k, 1] = x, y
        return np.stack([x, y, th, v, w], axis=1), np.stack([vc, wc], axis=1), par, pts


# -- the search ------------------------------------------------------------------------------

class _Search:
    """Weighted A* and the beam fallback over one episode's true future."""

    def __init__(self, u: Any, cfg: PrivilegedConfig, horizon: int, crowd_future: _CrowdFuture,
                 world: _World, t_start: float) -> None:
        self.cfg, self.u, self.K = cfg, u, horizon
        self.future, self.world = crowd_future, world
        self.motion = _Motion(u.robot_spec, u.dt, u.config.physics_substeps, cfg)
        self.S = self.motion.S
        self.dt = float(u.dt)
        self.rr2 = (world.r + np.asarray(crowd_future.radius) + _EPS) ** 2  # (N,)
        self.deadline = t_start + cfg.time_budget_s
        self.goal = world.goal
        self.tol2 = (world.tol - _EPS) ** 2
        self.th_res = 2.0 * math.pi / cfg.heading_bins
        self.v_res = max(self.motion.step_v / 4.0, 1e-6)
        self.w_res = max(self.motion.step_w / 4.0, 1e-6)
        self.expansions = 0
        # (h, -k, () -> [(state, command), ...]): the partial plan ending closest to the goal
        self.best: tuple[float, int, Any] | None = None

    def children(self, X: np.ndarray, k: int | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The collision-free children of states X (M, 5) at env step k (an int, or (M,) ints:
        each state's own step; the children's substeps lie between steps k and k + 1):
        (states, commands, parent indices, reached-goal mask)."""
        Y, U, par, P = self.motion.expand(X)
        n = len(Y)
        ok = self.world.collision_free(P.reshape(-1, 2)).reshape(n, self.S).all(axis=1)
        if self.future.n:
            if np.ndim(k) == 0:
                peds = self.future.upto(int(k) + 1)[int(k) * self.S:(int(k) + 1) * self.S][None]  # (1, S, N, 2)
            else:
                kc = np.asarray(k)[par]
                rows = kc[:, None] * self.S + np.arange(self.S)[None]
                peds = self.future.upto(int(kc.max()) + 1)[rows]  # (n, S, N, 2)
            d = P[:, :, None, :] - peds
            ok &= ((d * d).sum(-1) > self.rr2).all(axis=(1, 2))
        Y, U, par = Y[ok], U[ok], par[ok]
        g = Y[:, :2] - self.goal
        return Y, U, par, (g * g).sum(-1) <= self.tol2

    def keys(self, Y: np.ndarray) -> np.ndarray:
        """(M, 5) int64 duplicate-detection cells of states Y (x, y, heading, v, omega)."""
        r = self.cfg.xy_res
        return np.stack([np.floor(Y[:, 0] / r), np.floor(Y[:, 1] / r),
                         np.floor((Y[:, 2] + math.pi) / self.th_res) % self.cfg.heading_bins,
                         np.rint(Y[:, 3] / self.v_res), np.rint(Y[:, 4] / self.w_res)], axis=1).astype(np.int64)

    def packed_keys(self, Y: np.ndarray, k: np.ndarray) -> list[int]:
        """The (k, cell) duplicate keys of states Y at steps k packed into one int each."""
        c = self.keys(Y)
        c = c + np.array([2048, 2048, 0, 128, 128])
        c &= np.array([4095, 4095, 255, 255, 255])
        packed = ((((((np.asarray(k, np.int64) & 4095) << 12 | c[:, 0]) << 12 | c[:, 1]) << 8 | c[:, 2]) << 8
                   | c[:, 3]) << 8) | c[:, 4]
        return packed.tolist()

    def astar(self, root: np.ndarray) -> tuple[str, list | None]:
        """Weighted A* on time, expanding the ``astar_batch`` best open states at a time (one
        vectorized expansion; nearly best-first). ('found' | 'exhausted' | 'budget', path:
        [(state, command), ...] from the first step)."""
        cfg, wgt = self.cfg, self.cfg.weight
        states, parent, cmd = [root], [-1], [None]

        def path(i: int) -> list:
            out = []
            while parent[i] >= 0:
                out.append((states[i], cmd[i]))
                i = parent[i]
            return out[::-1]

        h0 = float(self.world.time_to_go(root[None, :2], root[None, 3])[0])
        self.best = (h0, 0, list)
        heap = [(wgt * h0, 0, 0)]
        seen = set(self.packed_keys(root[None], np.zeros(1, np.int64)))
        while heap:
            if self.expansions >= cfg.max_expansions or time.perf_counter() > self.deadline:
                return "budget", None
            batch: list[tuple[int, int]] = []
            while heap and len(batch) < cfg.astar_batch:
                _, negk, i = heapq.heappop(heap)
                if -negk < self.K:
                    batch.append((i, -negk))
            if not batch:
                break
            self.expansions += len(batch)
            ids = np.array([i for i, _ in batch])
            ks = np.array([k for _, k in batch])
            Y, U, par, goal = self.children(np.stack([states[i] for i in ids]), ks)
            if goal.any():
                g = np.flatnonzero(goal)
                j = int(g[np.argmin(ks[par[g]])])  # the earliest arrival (argmin: first of ties)
                return "found", path(int(ids[par[j]])) + [(Y[j], U[j])]
            if not len(Y):
                continue
            H = self.world.time_to_go(Y[:, :2], Y[:, 3])
            kc = ks[par] + 1
            F = (kc * self.dt + wgt * H).tolist()
            Hl, kl, pl = H.tolist(), kc.tolist(), ids[par].tolist()
            for j, key in enumerate(self.packed_keys(Y, kc)):
                if key in seen or not Hl[j] < math.inf:
                    continue
                seen.add(key)
                states.append(Y[j])
                parent.append(pl[j])
                cmd.append(U[j])
                n = len(states) - 1
                if (Hl[j], -kl[j]) < self.best[:2]:
                    self.best = (Hl[j], -kl[j], partial(path, n))
                heapq.heappush(heap, (F[j], -kl[j], n))
        return "exhausted", None

    def beam(self, root: np.ndarray, width: int) -> tuple[str, list | None]:
        """Time-layered beam search: at each step keep the ``width`` distinct states of least
        time-to-go: a ``beam_greedy`` share of the best ones, the rest taken round robin over
        ``beam_cell`` squares (the best state of every square, then the second best, ...), so
        states that wait or step aside stay in the beam beside those that rush ahead. ('found' | 'dead' | 'budget', path)."""
        cfg = self.cfg
        X = root[None]
        layers: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (states, commands, parents)

        def path(j: int, upto: int) -> list:
            out = []
            for L in range(upto, -1, -1):
                Y, U, par = layers[L]
                out.append((Y[j], U[j]))
                j = int(par[j])
            return out[::-1]

        for k in range(self.K):
            if time.perf_counter() > self.deadline:
                return "budget", None
            self.expansions += len(X)
            Y, U, par, goal = self.children(X, k)
            if goal.any():
                layers.append((Y, U, par))
                return "found", path(int(np.flatnonzero(goal)[0]), k)
            if not len(Y):
                return "dead", None
            H = self.world.time_to_go(Y[:, :2], Y[:, 3])
            order = np.lexsort((np.arange(len(Y)), H))
            order = order[np.isfinite(H[order])]
            if not len(order):
                return "dead", None
            _, first = np.unique(np.asarray(self.packed_keys(Y[order], np.zeros(len(order), np.int64))),
                                 return_index=True)
            order = order[np.sort(first)]  # distinct cells, best first
            cell = np.floor(Y[order, :2] / cfg.beam_cell).astype(np.int64)
            _, inv = np.unique(cell[:, 0] * 1_000_003 + cell[:, 1], return_inverse=True)
            inv = inv.ravel()
            srt = np.argsort(inv, kind="stable")
            rank = np.empty(len(inv), np.int64)
            starts = np.r_[0, np.flatnonzero(np.diff(inv[srt])) + 1]
            counts = np.diff(np.r_[starts, len(inv)])
            rank[srt] = np.arange(len(inv)) - np.repeat(starts, counts)
            # half the beam: the best states; the other half round robin over the cells (the
            # best of every cell, then the second best, ...)
            n_best = int(width * cfg.beam_greedy)
            rr = order[n_best:][np.lexsort((np.arange(len(order) - n_best), rank[n_best:]))]
            order = np.concatenate([order[:n_best], rr])[:width]
            layers.append((Y[order], U[order], par[order]))
            X = Y[order]
            if (H[order[0]], -(k + 1)) < self.best[:2]:
                self.best = (float(H[order[0]]), -(k + 1), partial(path, 0, k))
        return "dead", None


def _as_arrays(path: list | None, root: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    path = path or []
    cmds = np.asarray([c for _, c in path], dtype=np.float64).reshape(-1, 2)
    states = np.asarray([root, *[s for s, _ in path]], dtype=np.float64).reshape(-1, 5)
    return cmds, states


def replay_plan(env: Any, commands: np.ndarray, crowd: Any = None, margin: float = 0.0) -> dict[str, Any]:
    """Replay ``commands`` from the env's current state through a twin of ``ForteEnv.step``
    (a crowd clone in its own pymunk space with the static shapes, the robot class, pymunk's
    contact test at every substep, the success test at every step); the env is not disturbed.
    ``margin`` > 0 also counts a robot disk inflated by it touching a pedestrian as a collision.
    Returns {"outcome": "success" | "collision_pedestrian" | "collision_static" | "incomplete",
    "steps": n, "min_gap": least pedestrian surface gap (m)}."""
    from forte_gym.sim.robot import DiffDriveRobot

    u = env.unwrapped
    c = (u.crowd if crowd is None else crowd).clone()
    u.world.add_to_space(c.space)
    robot = DiffDriveRobot(u.robot_spec)
    robot.reset(u.robot.pose)
    robot.velocity = u.robot.velocity.copy()
    S = u.config.physics_substeps
    h = u.dt / S
    r = float(u.robot_spec.radius)
    min_gap = math.inf
    for n, (vc, wc) in enumerate(np.asarray(commands, dtype=np.float64).reshape(-1, 2), start=1):
        vc, wc = robot.clip_command(float(vc), float(wc))
        c.plan(u.dt, None)
        for _ in range(S):
            c.integrate(h)
            robot.step(vc, wc, h)
            static, ped = robot.contacts(c.space)
            if c.n:
                pos = np.array([b.position for b in c.bodies])
                gap = float((np.sqrt(((pos - robot.pose[:2]) ** 2).sum(-1)) - c.radius).min() - r)
                min_gap = min(min_gap, gap)
                ped |= gap < margin
            if ped:
                return {"outcome": "collision_pedestrian", "steps": n, "min_gap": min_gap}
            if static:
                return {"outcome": "collision_static", "steps": n, "min_gap": min_gap}
        c.finish(u.dt)
        if float(np.linalg.norm(u.goal_world - robot.pose[:2])) <= u.config.goal_tolerance:
            return {"outcome": "success", "steps": n, "min_gap": min_gap}
    return {"outcome": "incomplete", "steps": len(commands), "min_gap": min_gap}


def _start_certificate(u: Any, world: _World, root: np.ndarray, cfg: PrivilegedConfig) -> str | None:
    """Why no plan from state ``root`` can exist, certified before any search (the start overlaps
    a static obstacle or a pedestrian by more than one substep can separate them, or the goal is
    not connected to the start in the static free space), or None."""
    radius = float(u.robot_spec.radius)
    start_clear = float(world.clearance(root[None, :2])[0]) - radius
    reach = 2.0 * world.max_step  # more than the first substep can move the robot
    if start_clear < -reach:
        return "the start overlaps a static obstacle by more than the robot can move in one substep"
    if u.crowd.n:
        c = u.crowd
        gap = np.sqrt(((c.pos - root[:2]) ** 2).sum(-1)) - c.radius - radius
        # what a pedestrian can move in the first substep (its speed is capped at _vmax)
        v_ped = np.maximum(np.sqrt((c.vel ** 2).sum(-1)), getattr(c, "_vmax", 2.0 * c.pref_speed))
        if np.any(gap < -(reach + 2.0 * v_ped * u.dt / u.config.physics_substeps)):
            return "the start overlaps a pedestrian by more than the robot and the pedestrian can separate in one substep"
    if not world.statically_connected(root[0], root[1]):
        return ("the goal is not connected to the start in the static free space "
                f"(robot radius {radius} m + margin {cfg.margin} m)")
    return None


def plan_episode(env: Any, config: PrivilegedConfig | None = None) -> PlanResult:
    """Plan from the env's current state to its goal over the crowd's true future (see the
    module docstring). Raises ``ValueError`` when the crowd reacts to the robot."""
    cfg = config or PrivilegedConfig()
    t0 = time.perf_counter()
    u = env.unwrapped
    if u.crowd is None:
        raise RuntimeError("plan_episode needs a reset env")
    why = _crowd_reacts(u)
    if why is not None:
        raise ValueError(f"the privileged planner is exact only when pedestrians ignore the robot; this env has "
                         f"{why} (its future depends on the robot's actions, so a plan over one fixed future "
                         f"is not a physical limit). Use the default invisible crowd.")
    K = _remaining_steps(env)
    if cfg.horizon_s is not None:
        K = min(K, int(round(cfg.horizon_s / u.dt)))
    root = np.array([*u.robot.pose, *u.robot.velocity], dtype=np.float64)
    base = {"sim_time_start": float(u.sim_time), "horizon_steps": K}
    world = _World(u, cfg)
    stages: list[dict[str, Any]] = []

    def done(status: str, reason: str, path: list | None = None, certified: bool = False, stage: str = "",
             search: _Search | None = None) -> PlanResult:
        cmds, states = _as_arrays(path, root)
        res = PlanResult(status, reason, cmds, states, expansions=search.expansions if search else 0,
                         stage=stage, certified=certified, stages=stages, **base)
        if status == "solvable":
            res.planned_ttg = round(len(cmds) * float(u.dt), 6)
        res.plan_time_s = time.perf_counter() - t0
        return res

    why_not = _start_certificate(u, world, root, cfg)  # certificates before any search
    if why_not is not None:
        return done("unsolvable", why_not, certified=True)
    if K == 0:
        return done("unknown", "no steps left before the time limit")

    future = _CrowdFuture(u.crowd, u.dt, u.config.physics_substeps)
    search = _Search(u, cfg, K, future, world, t0)
    ts = time.perf_counter()
    outcome, path = search.astar(root)
    stages.append({"stage": "astar", "result": outcome, "expansions": search.expansions,
                   "time_s": round(time.perf_counter() - ts, 4)})
    stage = "astar"
    if outcome == "exhausted":
        return done("unsolvable", f"A* exhausted every state of its lattice within {K} steps (no collision-free "
                    "trajectory at the lattice's resolution)", search.best[2](), stage="astar", search=search)
    if outcome == "budget":
        for width in cfg.beam_widths:
            ts, e0 = time.perf_counter(), search.expansions
            outcome, path = search.beam(root, width)
            stages.append({"stage": f"beam{width}", "result": outcome, "expansions": search.expansions - e0,
                           "time_s": round(time.perf_counter() - ts, 4)})
            stage = f"beam{width}"
            if outcome in ("found", "budget"):
                break
    if outcome != "found":
        why_unknown = ("the time budget ran out" if outcome == "budget" else
                       f"A* spent its {cfg.max_expansions} expansions and no beam reached the goal")
        return done("unknown", why_unknown, search.best[2](), stage=stage, search=search)
    res = done("solvable", f"found by {stage}", path, stage=stage, search=search)
    if cfg.verify:
        rep = replay_plan(env, res.commands, margin=cfg.margin)
        res.verified = rep["outcome"] == "success" and rep["steps"] == len(res.commands)
        if not res.verified:  # should not happen: the search uses the env's own operations
            res.status, res.reason, res.planned_ttg = "unknown", f"the plan did not replay: {rep}", None
        res.plan_time_s = time.perf_counter() - t0
    return res


class PrivilegedPlanner:
    """SB3-style policy: plan once per episode over the true future, then replay the commands.

    ``attach_env(env)`` is required (the plan reads the simulator). Attributes the benchmark
    reads: ``timings`` (one dict per plan, seconds, in ``guidance`` and ``total``),
    ``config``; and ``last_plan`` (:class:`PlanResult`), ``plans`` (one summary per episode).
    """

    predictor_name = None

    def __init__(self, config: PrivilegedConfig) -> None:
        self.config = config
        self.env: Any = None
        self.last_plan: PlanResult | None = None
        self.plans: list[dict[str, Any]] = []
        self.timings: list[dict[str, float]] = []
        self._crowd: Any = None  # the crowd object the plan was made for (a new one each reset)

    def attach_env(self, env: Any) -> None:
        why = _crowd_reacts(env.unwrapped)
        if why is not None:
            raise ValueError(f"make_policy('privileged') refuses an env whose pedestrians react to the robot ({why}): "
                             "its plan over one fixed future would not be exact. See docs/privileged.md.")
        self.env = env

    def reset(self) -> None:
        self.last_plan, self._crowd = None, None

    def _plan(self) -> None:
        u = self.env.unwrapped
        self.last_plan = plan_episode(self.env, self.config)
        self._crowd = u.crowd
        self.plans.append(self.last_plan.summary())
        t = self.last_plan.plan_time_s
        self.timings.append({"guidance": t, "total": t})

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        if self.env is None:
            raise RuntimeError("the privileged planner reads the simulator: call attach_env(env) first")
        n = len(np.asarray(observation["pose"])) if isinstance(observation, dict) else 1
        if n != 1:
            raise ValueError(f"the privileged planner drives the one env it is attached to; got a batch of {n}")
        u = self.env.unwrapped
        new = episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0])
        if new or self.last_plan is None or self._crowd is not u.crowd:
            self._plan()
        p = self.last_plan
        i = int(round((u.sim_time - p.sim_time_start) / u.dt))
        a = p.commands[i] if 0 <= i < len(p.commands) else np.zeros(2)
        return np.asarray(a, dtype=np.float32).reshape(1, 2), state

    def draw_overlay(self, frame: np.ndarray, world_to_px) -> None:
        """The planned path (green) into ``frame`` in place."""
        if self.last_plan is None or len(self.last_plan.states) < 2:
            return
        from skimage.draw import line

        px = np.asarray(world_to_px(self.last_plan.states[:, :2]))
        h, w = frame.shape[:2]
        for (c0, r0), (c1, r1) in zip(px[:-1], px[1:]):
            rr, cc = line(int(r0), int(c0), int(r1), int(c1))
            ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            frame[rr[ok], cc[ok]] = (0, 160, 0)


def make_privileged(**options: Any) -> PrivilegedPlanner:
    """``make_policy("privileged", **options)``: options are :class:`PrivilegedConfig` fields."""
    return PrivilegedPlanner(from_kwargs(PrivilegedConfig, **options))
