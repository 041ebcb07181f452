"""The FORTE crowd-navigation environment: an orchestrator over ``forte_gym.sim``.

Its config is ``envs/config.py``, the scenario base ``envs/scenario_base.py``, the human window
``envs/viewer.py``. Scenario classes (``envs/corridor.py``, ``envs/scenarios.py``) only
build the static world, the pedestrians' routes and the robot's start and goal;
``ForteEnv.step`` runs the fixed
pipeline: validate action -> physics substeps (robot smoother + kinematics, crowd model,
pymunk contact test) -> observe -> reward terms -> terminated/truncated -> info.

The crowd has two orthogonal settings (``ForteEnvConfig``): ``crowd_model``
(``"social_force"``, ``"pedsim"``) and ``robot_interaction`` (``"invisible"``, ``"visible"``,
``"partial"``); see ``docs/crowd.md``.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pymunk
from gymnasium import spaces

from envs.config import ForteEnvConfig
from envs.scenario_base import Scenario, ScenarioParams
from envs.viewer import HumanWindow
from forte_gym.config import ConfigError
from forte_gym.geometry import se2_compose, se2_relative
from forte_gym.sim.crowd import Crowd, make_crowd
from forte_gym.sim.lidar import Lidar
from forte_gym.sim.render import Overlay, TopDownRenderer
from forte_gym.sim.robot import DiffDriveRobot
from forte_gym.spec import CONTROL_DT, RobotSpec, SensorSpec

# outcome strings (info["outcome"])
SUCCESS = "success"
COLLISION_PEDESTRIAN = "collision_pedestrian"
COLLISION_STATIC = "collision_static"
TIMEOUT = "timeout"
OUTCOMES = (SUCCESS, COLLISION_PEDESTRIAN, COLLISION_STATIC, TIMEOUT)

__all__ = ["ForteEnv", "ForteEnvConfig", "Scenario", "ScenarioParams", "OUTCOMES"]

class ForteEnv(gym.Env):
    """LiDAR crowd navigation with a differential-drive robot (the FORTE benchmark).

    ## Description
    A TurtleBot2-like robot (disk, 0.18 m) must reach a fixed goal through pedestrians moved
    by a crowd model (pymunk bodies) among walls, door frames and pillars. One env step
    is 0.1 s. The crowd model is ``crowd_model`` (``"social_force"``, default, or
    ``"pedsim"``, a port of libpedsim); whether pedestrians react to the robot is
    ``robot_interaction``: ``"invisible"`` (default: they do not), ``"visible"`` (the robot is
    an agent of the crowd model with its true velocity) or ``"partial"`` (each pedestrian
    sees it with probability ``reaction_probability``, drawn per episode from its seed).

    ## Observation Space
    ``Dict``: ``scan`` (n_beams,) float32 ranges in m (beams at ``linspace(-135, 135 deg)``,
    no return = max range, Gaussian noise 0.01 m); ``pose`` (3,) odometry pose (x, y, yaw) in
    the world frame (noise-free by default); ``velocity`` (2,) reached (v, omega);
    ``goal`` (2,) goal in the robot frame; ``humans`` (max_humans, 5) pedestrians detected
    this step (hit by at least one beam) as robot-frame (x, y, vx, vy, radius), velocities
    being the pedestrian's world velocity rotated into the robot frame, nearest first;
    ``humans_mask`` (max_humans,) int8, 1 for valid rows.

    ## Action Space
    ``Box(float32)`` (v, omega) in m/s and rad/s, bounds [v_min, v_max] x [-omega_max,
    omega_max] (default [-0.2, 0.5] x [-1.5, 1.5]). Out-of-bounds values are clipped; NaN or
    inf raise ``ValueError``. The reached velocity follows the command under the acceleration
    limits (1.0 m/s^2, 3.0 rad/s^2). For SB3, wrap with ``gymnasium.wrappers.RescaleAction``.

    ## Rewards
    Sum of weighted named terms, each reported in ``info["reward_terms"]``: ``success``
    (+10), ``collision`` (-10), ``progress`` (+1 per m of distance-to-goal decrease),
    ``discomfort`` (-2 per m inside 0.3 m of a pedestrian's surface), ``time`` (-0.01/step).

    ## Episode End
    ``terminated`` on success (distance to goal <= 0.3 m) or collision (pymunk contact of the
    robot with a pedestrian or a static shape); ``truncated`` at the scenario's time limit.
    ``info["outcome"]`` is one of ``"success"``, ``"collision_pedestrian"``,
    ``"collision_static"``, ``"timeout"``, or None while running.

    ## Registered Configurations
    ``ForteCorridor-v0``, ``ForteCrowdedCorridor-v0``, ``ForteScenario1-v0`` ...
    ``ForteScenario6-v0`` (see ``forte_gym.registration.ENV_IDS``); every field of
    ``ForteEnvConfig`` is a ``gymnasium.make`` kwarg.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": 10}
    scenario_cls: ClassVar[type[Scenario] | None] = None

    def __init__(self, render_mode: str | None = None, scenario: Scenario | None = None, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        if scenario is None:
            if self.scenario_cls is None:
                raise ValueError("ForteEnv needs a scenario (or use a registered subclass)")
            scenario = self.scenario_cls()
        self.scenario = scenario
        self.config = ForteEnvConfig.from_kwargs(**kwargs)
        c = self.config
        speed_normal = None
        if c.crowd_model == "pedsim" and c.ped_speed_range is None and c.pedsim.desired_speed is not None:
            speed_normal = (*c.pedsim.desired_speed, *c.pedsim.speed_bounds())
        self.params = ScenarioParams(
            n_pedestrians=scenario.n_pedestrians if c.n_pedestrians is None else c.n_pedestrians,
            speed_range=scenario.speed_range if c.ped_speed_range is None else c.ped_speed_range,
            radius_range=c.ped_radius_range,
            width=scenario.width if c.corridor_width is None else c.corridor_width,
            robot_radius=c.robot.radius,
            speed_normal=speed_normal,
        )
        if self.params.n_pedestrians > c.max_humans:
            raise ConfigError(f"n_pedestrians={self.params.n_pedestrians} exceeds max_humans={c.max_humans}")
        w_min, why = scenario.min_width(self.params)
        if self.params.width < w_min:
            raise ConfigError(f"corridor_width={self.params.width} m is narrower than {scenario.name}'s narrowest "
                              f"passage, {w_min:.2f} m: {why}")
        self.robot_spec: RobotSpec = c.robot
        self.sensor_spec: SensorSpec = c.lidar
        self.dt = CONTROL_DT
        self.time_limit = float(scenario.time_limit if c.time_limit is None else c.time_limit)
        self.max_steps = int(round(self.time_limit / self.dt))
        self.world = scenario.build_world(self.params)
        self.static_segments = self.world.segments  # (S, 4) for drawing/mapping
        self.static_circles = self.world.circles  # (P, 3)
        self.lidar = Lidar(self.sensor_spec)
        self.lidar_angles = self.lidar.angles
        self.robot = DiffDriveRobot(self.robot_spec)
        self.goal_world = np.asarray(scenario.goal, dtype=np.float64)
        self.start_pose = np.asarray(scenario.robot_start, dtype=np.float64)

        rc, lc, n = self.robot_spec, self.sensor_spec, c.max_humans
        self.action_space = spaces.Box(
            low=np.array([rc.v_min, -rc.omega_max], dtype=np.float32),
            high=np.array([rc.v_max, rc.omega_max], dtype=np.float32), dtype=np.float32)
        self.observation_space = spaces.Dict({
            "scan": spaces.Box(0.0, lc.max_range, (lc.n_beams,), np.float32),
            "pose": spaces.Box(-np.inf, np.inf, (3,), np.float32),
            "velocity": spaces.Box(np.array([rc.v_min, -rc.omega_max], np.float32),
                                   np.array([rc.v_max, rc.omega_max], np.float32), dtype=np.float32),
            "goal": spaces.Box(-np.inf, np.inf, (2,), np.float32),
            "humans": spaces.Box(-np.inf, np.inf, (n, 5), np.float32),
            "humans_mask": spaces.MultiBinary(n),
        })
        self._overlay: Overlay | None = None
        self._renderer: TopDownRenderer | None = None
        self._render_px_per_m = 40.0
        self._window = HumanWindow(self.metadata["render_fps"])
        self.crowd: Crowd | None = None
        self.space: pymunk.Space | None = None

    # -- public properties -------------------------------------------------------------
    @property
    def robot_pose(self) -> np.ndarray:
        """(3,) true world pose (x, y, yaw) of the robot."""
        return self.robot.pose.copy()

    @property
    def sim_time(self) -> float:
        return self._steps * self.dt

    # -- reset / step ------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        c = self.config
        # an independent stream for who sees the robot, derived from the episode's RNG state
        # without advancing it (so every other draw is the same in every interaction setting)
        reaction_rng = np.random.default_rng(np.random.SeedSequence(
            [int(v) for v in np.atleast_1d(self.np_random.bit_generator.state["state"]["state"])]
            + [0x5EE5]))
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.world.add_to_space(self.space)
        specs = self.scenario.sample_pedestrians(self.np_random, self.params)
        sees = np.ones(len(specs), dtype=bool)
        if c.robot_interaction == "invisible":
            sees[:] = False
        elif c.robot_interaction == "partial":
            sees = reaction_rng.random(len(specs)) < c.reaction_probability
        crowd_cfg = c.pedsim if c.crowd_model == "pedsim" else c.social_force
        self.crowd = make_crowd(c.crowd_model, specs, self.space, crowd_cfg, self.world.segments,
                                self.world.circles, sees, c.robot_distance_scale)
        self._last_command = (0.0, 0.0)
        self.routes = [np.array((s.start, *s.waypoints)) for s in specs]
        self.robot.reset(self.start_pose)
        self.odom_pose = self.start_pose.copy()
        self._steps = 0
        self._done = False
        self._prev_goal_dist = float(np.linalg.norm(self.goal_world - self.robot.pose[:2]))
        self._last_hit_time = np.full(len(specs), -np.inf)  # sim time a beam last hit each pedestrian
        obs = self._observe()
        info = self._info(outcome=None, min_dist=self._min_ped_distance(), terms=None)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        if self.crowd is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        if self._done:
            raise gym.error.ResetNeeded("the episode has ended (terminated or truncated); call reset() before step()")
        v_cmd, w_cmd = self._validate_action(action)
        c = self.config
        h = self.dt / c.physics_substeps
        hit_static = hit_ped = False
        pose_before = self.robot.pose
        self._last_command = (v_cmd, w_cmd)
        # pedestrians decide at the control rate; robot and bodies move together per substep
        self.crowd.plan(self.dt, self._robot_agent(self.robot))
        # (the robot stops at its first contact; the crowd always completes the step, so its
        # evolution never depends on the robot when it is invisible to the crowd)
        for _ in range(c.physics_substeps):
            self.crowd.integrate(h)
            if not (hit_static or hit_ped):
                self.robot.step(v_cmd, w_cmd, h)
                hit_static, hit_ped = self.robot.contacts(self.space)
        self.crowd.finish(self.dt)
        self._steps += 1
        self._update_odometry(pose_before, self.robot.pose)

        obs = self._observe()
        goal_dist = float(np.linalg.norm(self.goal_world - self.robot.pose[:2]))
        min_dist = self._min_ped_distance()
        outcome = None
        if hit_ped:
            outcome = COLLISION_PEDESTRIAN
        elif hit_static:
            outcome = COLLISION_STATIC
        elif goal_dist <= c.goal_tolerance:
            outcome = SUCCESS
        terminated = outcome is not None
        truncated = not terminated and self._steps >= self.max_steps
        if truncated:
            outcome = TIMEOUT
        self._done = terminated or truncated
        terms = {
            "success": c.reward_success * float(outcome == SUCCESS),
            "collision": c.reward_collision * float(outcome in (COLLISION_PEDESTRIAN, COLLISION_STATIC)),
            "progress": c.reward_progress * (self._prev_goal_dist - goal_dist),
            "discomfort": c.reward_discomfort * max(0.0, c.comfort_distance - min_dist),
            "time": c.reward_time,
        }
        self._prev_goal_dist = goal_dist
        reward = float(sum(terms.values()))
        info = self._info(outcome, min_dist, terms)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _robot_agent(self, robot: DiffDriveRobot) -> np.ndarray | None:
        """The robot as an agent of the crowd model, (x, y, radius, vx, vy) with its true
        world velocity, or None when no pedestrian sees it."""
        if not self.crowd.sees_robot.any():
            return None
        x, y, th = robot.pose
        v = float(robot.velocity[0])
        return np.array([x, y, self.robot_spec.radius, v * math.cos(th), v * math.sin(th)])

    def _validate_action(self, action) -> tuple[float, float]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,) = (v [m/s], omega [rad/s]), got shape {a.shape}")
        for k, name in enumerate(("v (linear velocity)", "omega (angular velocity)")):
            if not math.isfinite(a[k]):
                raise ValueError(f"action component {k} = {name} is {a[k]}; actions must be finite")
        return self.robot.clip_command(float(a[0]), float(a[1]))

    def _update_odometry(self, before: np.ndarray, after: np.ndarray) -> None:
        std = self.config.odom_noise_std
        if std <= 0:
            self.odom_pose = after.copy()
            return
        inc = se2_relative(before, after)
        scale = np.array([abs(inc[0]), abs(inc[0]), abs(inc[2])]) + 1e-12
        inc = inc + self.np_random.normal(0.0, std, 3) * scale
        self.odom_pose = se2_compose(self.odom_pose, inc)

    # -- sensing -----------------------------------------------------------------------
    def _cast(self, pose: np.ndarray, crowd: Crowd) -> tuple[np.ndarray, np.ndarray]:
        circles = crowd.circles_array()
        if len(self.world.circles):
            circles = np.concatenate([self.world.circles, circles])
        return self.lidar.cast(pose, self.world.segments, circles)

    def _observe(self) -> dict[str, np.ndarray]:
        pose = self.robot.pose
        ranges, hit = self._cast(pose, self.crowd)
        lc = self.sensor_spec
        if lc.noise_std > 0:
            noisy = ranges + self.np_random.normal(0.0, lc.noise_std, ranges.shape)
            ranges = np.where(ranges < lc.max_range, np.clip(noisy, 0.0, lc.max_range), ranges)
        self._last_scan = ranges
        n_max = self.config.max_humans
        humans = np.zeros((n_max, 5), np.float32)
        mask = np.zeros(n_max, np.int8)
        n_static = len(self.world.circles)
        if self.crowd.n:
            seen = np.bincount(hit[hit >= n_static] - n_static, minlength=self.crowd.n) > 0
            self._last_hit_time[seen] = self.sim_time
            idx = np.flatnonzero(seen)
            if len(idx):
                st = self.crowd.states()[idx]
                c, s = math.cos(pose[2]), math.sin(pose[2])
                rot = np.array([[c, s], [-s, c]])  # world -> robot frame rotation
                rel = (st[:, :2] - pose[:2]) @ rot.T
                vel = st[:, 2:4] @ rot.T
                order = np.argsort((rel * rel).sum(-1), kind="stable")
                k = len(idx)
                humans[:k, :2] = rel[order]
                humans[:k, 2:4] = vel[order]
                humans[:k, 4] = st[order, 4]
                mask[:k] = 1
        gx, gy = self.goal_world[0] - pose[0], self.goal_world[1] - pose[1]
        c, s = math.cos(pose[2]), math.sin(pose[2])
        goal = np.array([c * gx + s * gy, -s * gx + c * gy])
        return {
            "scan": ranges.astype(np.float32),
            "pose": self.odom_pose.astype(np.float32),
            "velocity": self.robot.velocity.astype(np.float32),
            "goal": goal.astype(np.float32),
            "humans": humans,
            "humans_mask": mask,
        }

    def _min_ped_distance(self) -> float:
        """Smallest surface-to-surface distance (m) from the robot to a pedestrian (inf if none)."""
        if self.crowd.n == 0:
            return math.inf
        d = np.sqrt(((self.crowd.pos - self.robot.pose[:2]) ** 2).sum(-1)) - self.crowd.radius
        return float(d.min() - self.robot_spec.radius)

    def _info(self, outcome: str | None, min_dist: float, terms: dict[str, float] | None) -> dict[str, Any]:
        info: dict[str, Any] = {
            "outcome": outcome,
            "sim_time": self.sim_time,
            "distance_to_goal": float(np.linalg.norm(self.goal_world - self.robot.pose[:2])),
            "min_dist_pedestrian": min_dist,
            "robot_pose": self.robot.pose.copy(),
            "privileged_humans": self.crowd.states(),
            "reward_terms": terms if terms is not None else {},
        }
        if outcome is not None:
            info["is_success"] = outcome == SUCCESS
        return info

    # -- privileged oracle API (never for a policy's own observations) -----------------
    def _future_crowd(self, k: int):
        if self.crowd is None:
            raise gym.error.ResetNeeded("call reset() before using the privileged API")
        clone = self.crowd.clone()
        if not clone.sees_robot.any():  # the crowd ignores the robot: the future is exact
            for _ in range(k):
                clone.step(self.dt, None, self.config.physics_substeps)
                yield clone
            return
        # a reacting crowd: roll it forward with a copy of the robot that keeps following its
        # last command (its velocity smoother and kinematics, no collisions), re-derived at
        # every call; exact as long as the robot repeats that command and touches nothing
        robot = DiffDriveRobot(self.robot_spec)
        robot.pose, robot.velocity = self.robot.pose.copy(), self.robot.velocity.copy()
        v_cmd, w_cmd = self._last_command
        n_sub = self.config.physics_substeps
        for _ in range(k):
            clone.plan(self.dt, self._robot_agent(robot))
            for _ in range(n_sub):
                clone.integrate(self.dt / n_sub)
                robot.step(v_cmd, w_cmd, self.dt / n_sub)
            clone.finish(self.dt)
            yield clone

    def privileged_future_humans(self, k: int) -> np.ndarray:
        """(k, N, 5) true future pedestrian states (x, y, vx, vy, radius), world frame, at steps
        t+1 ... t+k. Rolls a copy of the crowd; the episode is not disturbed. Exact when
        pedestrians do not react to the robot (``robot_interaction="invisible"``, or nobody
        drawn under ``"partial"``); when they do, the copy reacts to a copy of the robot that
        keeps following its last command (zero before the first step; acceleration limits,
        unicycle, no collisions): exact while the robot repeats that command, an
        approximation otherwise."""
        n = self.crowd.n if self.crowd is not None else 0
        out = np.zeros((k, n, 5))
        for j, c in enumerate(self._future_crowd(int(k))):
            out[j] = c.states()
        return out

    def privileged_future_scans(self, poses: np.ndarray) -> np.ndarray:
        """(k, n_beams) float32 noise-free scans: scan j cast from world pose ``poses[j]`` with
        the crowd advanced j+1 steps (a copy; the episode is not disturbed; a reacting crowd
        is advanced as in :meth:`privileged_future_humans`)."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        out = np.zeros((len(poses), self.sensor_spec.n_beams), np.float32)
        for j, c in enumerate(self._future_crowd(len(poses))):
            out[j] = self._cast(poses[j], c)[0]
        return out

    def privileged_seen_humans(self, memory_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The true pedestrian states now, (N, 5) world frame (as ``info["privileged_humans"]``),
        and which of them the sensor has seen, (N,) bool: hit by a beam of the current scan
        (``memory_s`` None) or of any scan of the last ``memory_s`` seconds (noise-free beams:
        the hit does not depend on the range noise)."""
        if self.crowd is None:
            raise gym.error.ResetNeeded("call reset() before using the privileged API")
        age = self.sim_time - self._last_hit_time
        limit = 0.0 if memory_s is None else float(memory_s)
        return self.crowd.states(), age <= limit + 1e-9

    def privileged_scans_of(self, poses: np.ndarray, disks: np.ndarray) -> np.ndarray:
        """(k, n_beams) float32 noise-free scans: scan j cast from world pose ``poses[j]`` among
        the walls, the pillars and the pedestrian disks ``disks[j]`` ((M, 3) x, y, radius in the
        world frame) instead of the crowd (what the sensor would see of a hypothesized crowd)."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        disks = np.asarray(disks, dtype=np.float64).reshape(len(poses), -1, 3)
        out = np.zeros((len(poses), self.sensor_spec.n_beams), np.float32)
        for j, (pose, d) in enumerate(zip(poses, disks)):
            circles = np.concatenate([self.world.circles, d]) if len(self.world.circles) else d
            out[j] = self.lidar.cast(pose, self.world.segments, circles)[0]
        return out

    # -- rendering ---------------------------------------------------------------------
    def set_render_overlay(self, fn: Callable[[np.ndarray, Callable[[np.ndarray], np.ndarray]], None] | None) -> None:
        """Register ``fn(frame, world_to_px)`` drawing into the (H, W, 3) uint8 frame in place
        (``world_to_px`` maps (N, 2) world metres to (N, 2) float pixel (col, row)); None clears."""
        self._overlay = fn

    def set_render_scale(self, px_per_m: float) -> None:
        """Pixels per metre of the rendered frames (default 40); the next frame uses it."""
        if not (np.isfinite(px_per_m) and px_per_m > 0):
            raise ValueError(f"px_per_m must be a positive number, got {px_per_m!r}")
        self._render_px_per_m = float(px_per_m)
        self._renderer = None

    def world_to_px(self, pts: np.ndarray) -> np.ndarray:
        return self._get_renderer().world_to_px(pts)

    def _get_renderer(self) -> TopDownRenderer:
        if self._renderer is None:
            self._renderer = TopDownRenderer(self.world, px_per_m=self._render_px_per_m)
        return self._renderer

    def render_frame(self, show_routes: bool = False) -> np.ndarray:
        """The current top-down frame (H, W, 3) uint8, whatever the render mode."""
        if self.crowd is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        pose = self.robot.pose
        pts = None
        if getattr(self, "_last_scan", None) is not None:
            r = self._last_scan
            ok = r < self.sensor_spec.max_range
            dx, dy = self.lidar.directions(pose[2])
            pts = np.stack([pose[0] + r[ok] * dx[ok], pose[1] + r[ok] * dy[ok]], axis=-1)
        return self._get_renderer().render(
            pose, self.robot_spec.radius, self.goal_world, self.crowd.states(), self.crowd.headings(),
            scan_points=pts, start=self.start_pose, routes=self.routes if show_routes else None,
            overlay=self._overlay)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; use render_mode='rgb_array' or 'human'")
            return None
        frame = self.render_frame()
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _show(self, frame: np.ndarray) -> None:
        self._window.show(frame)

    def close(self) -> None:
        self._window.close()
