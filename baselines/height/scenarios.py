"""The training and evaluation worlds: a randomized mix of the registered scenarios.

:class:`ScenarioMix` is a Gymnasium env that, on every ``reset``, draws one registered Forte
scenario and a variant of it (:func:`sample_variant`: pedestrian count, speed range and main
passage width, within what the env's config validation accepts), builds it with
``gymnasium.make`` and resets it with a seed drawn from the mix's own ``np_random``. Training
seeds are drawn from ``TRAIN_SEEDS`` = [1 000 000, 2^31), so every seed below 1 000 000 is
held out: the evaluation callback uses ``EVAL_SEEDS`` (1000 + k) and the navigation table
``eval-nav`` seeds 0-19. With ``episodes=[(env_id, kwargs, seed), ...]`` the mix instead
plays that fixed list in order (``rewind()`` starts it over), for repeatable evaluation.

The mix forwards what the HEIGHT wrappers read from ``env.unwrapped`` (``robot_spec``,
``dt``, ``robot_pose``, ``static_segments``, ``static_circles``, ``lidar``) to the current
scenario's env.
"""
from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym
import numpy as np

from forte_gym.config import ConfigError
from forte_gym.registration import ENV_IDS, register_envs

TRAIN_SEEDS = (1_000_000, 2**31 - 1)  # [low, high) of training episode seeds
EVAL_SEED0 = 1000  # first seed of the evaluation callback's episodes
P_DEFAULT = 0.35  # share of training episodes on a scenario's default configuration
COUNT_DELTA = (-3, 4)  # pedestrians added to the scenario's default count, drawn in [lo, hi]
SPEED_SCALE = (0.7, 1.15)  # factor on the scenario's speed range
WIDTH_SCALE = (0.85, 1.25)  # factor on the scenario's main passage width


def scenario_defaults(env_id: str) -> dict[str, Any]:
    """The default pedestrian count, speed range (m/s) and width (m) of a registered env."""
    register_envs()
    module, name = gym.spec(env_id).entry_point.split(":")
    s = getattr(importlib.import_module(module), name).scenario_cls
    return {"n_pedestrians": s.n_pedestrians, "ped_speed_range": s.speed_range, "corridor_width": s.width}


def sample_variant(rng: np.random.Generator, env_id: str, max_humans: int = 24,
                   p_default: float = P_DEFAULT) -> dict[str, Any]:
    """``gymnasium.make`` kwargs of a random variant of ``env_id`` ({} = the default)."""
    if rng.random() < p_default:
        return {}
    d = scenario_defaults(env_id)
    n = int(np.clip(d["n_pedestrians"] + rng.integers(COUNT_DELTA[0], COUNT_DELTA[1] + 1), 1, max_humans))
    k = float(rng.uniform(*SPEED_SCALE))
    lo, hi = d["ped_speed_range"]
    return {"n_pedestrians": n, "ped_speed_range": (round(lo * k, 3), round(hi * k, 3)),
            "corridor_width": round(float(d["corridor_width"] * rng.uniform(*WIDTH_SCALE)), 3)}


def make_variant(env_id: str, kwargs: dict[str, Any]) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)``; a width the scenario rejects falls back to its default."""
    register_envs()
    try:
        return gym.make(env_id, **kwargs)
    except ConfigError:
        return gym.make(env_id, **{k: v for k, v in kwargs.items() if k != "corridor_width"})


def eval_episodes(n_per_env: int = 2, env_ids: tuple[str, ...] = ENV_IDS,
                  seed0: int = EVAL_SEED0) -> list[tuple[str, dict[str, Any], int]]:
    """The evaluation callback's held-out episodes: every env id at its default configuration,
    ``n_per_env`` seeds each (seed0, seed0 + 1, ...)."""
    return [(eid, {}, seed0 + k) for k in range(n_per_env) for eid in env_ids]


class ScenarioMix(gym.Env):
    """A randomized mix of the registered Forte scenarios (see the module docstring).

    Observation and action spaces are those of the Forte envs (all ids share them).
    ``info["env_id"]`` and ``info["variant"]`` name the episode's scenario and kwargs.
    """

    metadata = {"render_modes": []}

    def __init__(self, env_ids: tuple[str, ...] = ENV_IDS,
                 episodes: list[tuple[str, dict[str, Any], int]] | None = None,
                 max_humans: int = 24) -> None:
        self.env_ids = tuple(env_ids)
        self.episodes = list(episodes) if episodes is not None else None
        self.max_humans = max_humans
        self._next = 0
        first = self.episodes[0][0] if self.episodes else self.env_ids[0]
        self.current: gym.Env = make_variant(first, {})
        self.observation_space = self.current.observation_space
        self.action_space = self.current.action_space

    def rewind(self) -> None:
        """Play the fixed episode list from its start again."""
        self._next = 0

    def _draw(self) -> tuple[str, dict[str, Any], int]:
        if self.episodes is not None:
            ep = self.episodes[self._next % len(self.episodes)]
            self._next += 1
            return ep
        r = self.np_random
        env_id = self.env_ids[int(r.integers(len(self.env_ids)))]
        return env_id, sample_variant(r, env_id, self.max_humans), int(r.integers(*TRAIN_SEEDS))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        env_id, kwargs, ep_seed = self._draw()
        self.current.close()
        self.current = make_variant(env_id, kwargs)
        obs, info = self.current.reset(seed=ep_seed)
        info.update(env_id=env_id, variant=kwargs, episode_seed=ep_seed)
        return obs, info

    def step(self, action: Any):
        return self.current.step(action)

    def close(self) -> None:
        self.current.close()

    # -- what the HEIGHT wrappers read from env.unwrapped ----------------------------------
    @property
    def _u(self) -> Any:
        return self.current.unwrapped

    @property
    def robot_spec(self):
        return self._u.robot_spec

    @property
    def dt(self) -> float:
        return self._u.dt

    @property
    def robot_pose(self) -> np.ndarray:
        return self._u.robot_pose

    @property
    def static_segments(self) -> np.ndarray:
        return self._u.static_segments

    @property
    def static_circles(self) -> np.ndarray:
        return self._u.static_circles

    @property
    def lidar(self):
        return self._u.lidar
