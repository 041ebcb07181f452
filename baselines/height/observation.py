"""HEIGHT's observation from a Forte env observation: robot node, detected humans, obstacle scan.

HEIGHT (Liu et al., CrowdNav_HEIGHT) feeds its network three inputs:

- the **robot node**: here ``(v, omega, g_x, g_y, |g|)``: the reached velocity (m/s, rad/s),
  the goal in the robot frame (m) and its distance (m);
- the **detected humans** (the "spatial edges"): robot-frame relative position and velocity
  ``(p_x, p_y, v_x, v_y)`` (m, m/s) of the pedestrians the LiDAR hits this step, nearest first,
  padded to ``max_humans`` rows with a 0/1 validity mask;
- the **obstacles**: a LiDAR scan of the static geometry only, downsampled to ``n_rays`` rays.

HEIGHT's LiDAR point cloud excludes humans (``lidar_pc_include_humans = False``: its simulator
moves the human cylinders away and re-casts). The same privilege here is a static-only cast at
the robot's true pose (``obstacles="static"``, the default: it needs the env's static geometry,
``env.unwrapped.static_segments`` / ``static_circles`` / ``lidar`` / ``robot_pose``). With
``obstacles="raw"`` the env's own scan (humans included, with noise) is used instead and no
privileged information is read. Scans are downsampled by the minimum over blocks of
``n_beams // n_rays`` adjacent beams (the nearest return wins) and clipped to ``max_range``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from forte_gym.config import ConfigError

OBSTACLE_SOURCES = ("static", "raw")
ROBOT_NODE_FIELDS = ("v", "omega", "goal_x", "goal_y", "goal_dist")  # m/s, rad/s, m, m, m


@dataclass(frozen=True)
class HeightObsConfig:
    """How the HEIGHT observation is built (saved beside the shipped weights)."""

    n_rays: int = 180  # obstacle rays after downsampling (HEIGHT: 360 deg at 2 deg)
    max_range: float = 10.0  # m, obstacle ranges are clipped to this
    obstacles: str = "static"  # "static" (HEIGHT: humans excluded, privileged cast) or "raw"

    def __post_init__(self) -> None:
        if self.obstacles not in OBSTACLE_SOURCES:
            raise ConfigError(f"HeightObsConfig.obstacles must be one of {OBSTACLE_SOURCES}, got {self.obstacles!r}")
        if int(self.n_rays) != self.n_rays or self.n_rays < 1:
            raise ConfigError(f"HeightObsConfig.n_rays must be a positive int, got {self.n_rays!r}")
        if not self.max_range > 0:
            raise ConfigError(f"HeightObsConfig.max_range must be > 0 m, got {self.max_range!r}")


def height_observation_space(max_humans: int, cfg: HeightObsConfig = HeightObsConfig()) -> spaces.Dict:
    """The Dict space of :func:`height_observation` (all float32)."""
    f = np.float32
    return spaces.Dict({
        "robot_node": spaces.Box(-np.inf, np.inf, (len(ROBOT_NODE_FIELDS),), f),
        "humans": spaces.Box(-np.inf, np.inf, (max_humans, 4), f),
        "humans_mask": spaces.Box(0.0, 1.0, (max_humans,), f),
        "obstacles": spaces.Box(0.0, cfg.max_range, (cfg.n_rays,), f),
    })


def downsample_scan(ranges: np.ndarray, n_rays: int, max_range: float) -> np.ndarray:
    """(..., n_beams) ranges (m) -> (..., n_rays) float32: the minimum over blocks of
    ``n_beams // n_rays`` adjacent beams (trailing beams beyond a whole block are dropped),
    clipped to [0, max_range]."""
    r = np.asarray(ranges, dtype=np.float32)
    block = r.shape[-1] // n_rays
    if block < 1:
        raise ValueError(f"cannot downsample {r.shape[-1]} beams to {n_rays} rays")
    r = r[..., : block * n_rays].reshape(*r.shape[:-1], n_rays, block).min(axis=-1)
    return np.clip(r, 0.0, max_range).astype(np.float32)


def static_scan(env: gym.Env) -> np.ndarray:
    """(n_beams,) float32 noise-free ranges (m) of the static geometry only (walls, door frames,
    pillars), cast at the robot's true pose: HEIGHT's human-free LiDAR (privileged)."""
    u = env.unwrapped
    ranges, _ = u.lidar.cast(u.robot_pose, u.static_segments, u.static_circles)
    return ranges


def robot_node(velocity: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """(..., 5) float32 robot node ``(v, omega, g_x, g_y, |g|)`` from (..., 2) reached velocity
    (m/s, rad/s) and (..., 2) robot-frame goal (m)."""
    velocity, goal = np.asarray(velocity, np.float32), np.asarray(goal, np.float32)
    dist = np.linalg.norm(goal, axis=-1, keepdims=True)
    return np.concatenate([velocity, goal, dist], axis=-1).astype(np.float32)


def detected_humans(humans: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """HEIGHT's spatial edges from the env's ``humans`` (..., N, 5) robot-frame (x, y, vx, vy, r)
    and ``humans_mask`` (..., N): ((..., N, 4) float32 (p_x, p_y, v_x, v_y), padding rows zeroed;
    (..., N) float32 mask)."""
    m = np.asarray(mask).astype(np.float32)
    h = np.asarray(humans, dtype=np.float32)[..., :4] * m[..., None]
    return h.astype(np.float32), m


def height_observation(obs: dict[str, np.ndarray], obstacle_ranges: np.ndarray,
                       cfg: HeightObsConfig = HeightObsConfig()) -> dict[str, np.ndarray]:
    """HEIGHT's Dict observation from a Forte observation (single or batched) and the obstacle
    ranges (..., n_beams) in m (the static-only scan, or ``obs["scan"]`` for ``"raw"``)."""
    humans, mask = detected_humans(obs["humans"], obs["humans_mask"])
    return {
        "robot_node": robot_node(obs["velocity"], obs["goal"]),
        "humans": humans,
        "humans_mask": mask,
        "obstacles": downsample_scan(obstacle_ranges, cfg.n_rays, cfg.max_range),
    }


class HeightObservation(gym.ObservationWrapper):
    """A Forte env seen through HEIGHT's observation (:func:`height_observation`).

    ## Observation Space
    ``Dict``: ``robot_node`` (5,) ``(v, omega, g_x, g_y, |g|)``; ``humans`` (max_humans, 4)
    robot-frame ``(p_x, p_y, v_x, v_y)`` of detected pedestrians; ``humans_mask``
    (max_humans,) 0/1; ``obstacles`` (n_rays,) ranges in m of the static geometry only
    (``obstacles="static"``, HEIGHT's privileged human-free LiDAR) or of the raw scan.
    """

    def __init__(self, env: gym.Env, cfg: HeightObsConfig = HeightObsConfig()) -> None:
        super().__init__(env)
        self.cfg = cfg
        n = env.observation_space["humans"].shape[0]
        self.observation_space = height_observation_space(n, cfg)

    def observation(self, observation: dict[str, Any]) -> dict[str, np.ndarray]:
        ranges = static_scan(self.env) if self.cfg.obstacles == "static" else observation["scan"]
        return height_observation(observation, ranges, self.cfg)
