"""The trained HEIGHT-style agent as a planner-like policy: SB3's ``predict()`` on raw Forte
observations, loaded from shipped weights.

:class:`HeightPolicy` does what the training wrappers did, itself: the HEIGHT observation
(:func:`~baselines.height.observation.height_observation`, with the static-only scan cast from
the env given to ``attach_env``), the network, and, for the increment action space, the
integration of the chosen increment into the commanded (v, omega), one command per batch
index, zeroed where ``episode_start`` is true. Its actions are the env's own (v m/s,
omega rad/s), so ``eval-nav`` and ``evaluate_policy`` run it like any other method.

Weights: an SB3 PPO or sb3-contrib RecurrentPPO zip (``baselines/height/assets/height_ppo.zip``)
holding ``height_config.json`` (the :class:`HeightConfig`). The policy is rebuilt from that JSON
(``arch``: ``"feedforward"``, SB3's ``MultiInputActorCriticPolicy``, or ``"recurrent"``,
sb3-contrib's ``RecurrentMultiInputActorCriticPolicy``: the same HEIGHT extractor, then an
LSTM of ``lstm_hidden_size`` for the actor and one for the critic, then the heads) and the zip's
``policy.pth`` is read with ``torch.load(weights_only=True)``: nothing is unpickled. A zip
without ``arch`` in its JSON is a feed-forward one (written before the recurrent agent).
(``PPO.load`` / ``RecurrentPPO.load`` on the same zip resumes training.)

A recurrent agent keeps its LSTM state between ``predict`` calls, one per batch index: the
state passed in (SB3's ``evaluate_policy`` passes back the one returned), or else the one kept
from the previous call (``rollout`` / ``eval-nav`` pass none); it is zeroed where
``episode_start`` is true and by :meth:`HeightPolicy.reset`.
"""
from __future__ import annotations

import dataclasses
import io
import json
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.policies import BasePolicy, MultiInputActorCriticPolicy
from torch import nn

from baselines.height.actions import (
    ACTION_MODES,
    INCREMENTS,
    HeightIncrementActions,
    continuous_actions,
    integrate_increment,
)
from baselines.height.network import HeightExtractor
from baselines.height.observation import (
    HeightObsConfig,
    HeightObservation,
    height_observation,
    height_observation_space,
    static_scan,
)
from baselines.height.reward import HeightReward
from forte_gym.config import ConfigError
from forte_gym.spec import DEFAULT_ROBOT, RobotSpec
from policies.observation import check_finite

ASSETS = Path(__file__).resolve().parent / "assets"
DEFAULT_WEIGHTS = ASSETS / "height_ppo.zip"
CONFIG_NAME = "height_config.json"  # inside the zip
STAGES = ("prediction", "transform", "guidance", "local_planner", "total")  # eval-nav's timing keys
ARCHS = ("recurrent", "feedforward")


@dataclass(frozen=True)
class HeightConfig:
    """Everything that fixes the agent's interface and network (saved in the weights zip)."""

    obs: HeightObsConfig = field(default_factory=HeightObsConfig)
    action: str = "increments"  # "increments" (HEIGHT's 9) or "continuous" (RescaleAction box)
    max_humans: int = 24  # rows of the humans observation
    net_arch: tuple[int, ...] = (256, 256)  # actor and critic MLPs (tanh)
    extractor: dict[str, int] = field(default_factory=dict)  # HeightExtractor kwargs
    log_std_init: float = 0.0  # continuous actions: initial log std of the Gaussian (SB3's default 0)
    # "feedforward" (SB3 PPO; node embedding straight into the heads) or "recurrent"
    # (sb3-contrib RecurrentPPO: an LSTM of lstm_hidden_size between the extractor and the heads,
    # HEIGHT's GRU 128). The default stays feed-forward so zips written before the field load as such.
    arch: str = "feedforward"
    lstm_hidden_size: int = 128  # recurrent only

    def __post_init__(self) -> None:
        if self.action not in ACTION_MODES:
            raise ConfigError(f"HeightConfig.action must be one of {ACTION_MODES}, got {self.action!r}")
        if self.arch not in ARCHS:
            raise ConfigError(f"HeightConfig.arch must be one of {ARCHS}, got {self.arch!r}")

    @property
    def recurrent(self) -> bool:
        return self.arch == "recurrent"

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["net_arch"] = list(self.net_arch)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HeightConfig:
        d = dict(d)
        unknown = sorted(set(d) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ConfigError(f"HeightConfig: unknown keys {unknown}")
        obs = HeightObsConfig(**d.pop("obs", {}))
        return cls(obs=obs, net_arch=tuple(d.pop("net_arch", (256, 256))), **d)


def wrap_height_env(env: gym.Env, cfg: HeightConfig = HeightConfig(), monitor: bool = True) -> gym.Env:
    """A Forte env (or :class:`~baselines.height.scenarios.ScenarioMix`) as the agent trains on
    it: HEIGHT's reward, observation and action space, then a ``Monitor``."""
    env = HeightObservation(HeightReward(env), cfg.obs)
    env = HeightIncrementActions(env) if cfg.action == "increments" else continuous_actions(env)
    return Monitor(env) if monitor else env


def height_policy_kwargs(cfg: HeightConfig) -> dict[str, Any]:
    """SB3 ``policy_kwargs``: the HEIGHT extractor and 256-256 tanh actor / critic."""
    arch = list(cfg.net_arch)
    kw = {"features_extractor_class": HeightExtractor, "features_extractor_kwargs": dict(cfg.extractor),
          "net_arch": {"pi": arch, "vf": arch}, "activation_fn": nn.Tanh}
    if cfg.action == "continuous":
        kw["log_std_init"] = cfg.log_std_init
    if cfg.recurrent:  # sb3-contrib: separate actor and critic LSTMs over the shared extractor
        kw.update(lstm_hidden_size=cfg.lstm_hidden_size, n_lstm_layers=1, shared_lstm=False, enable_critic_lstm=True)
    return kw


def policy_class(cfg: HeightConfig) -> type[BasePolicy]:
    """The SB3 policy class of ``cfg.arch``."""
    if cfg.recurrent:
        from sb3_contrib.common.recurrent.policies import RecurrentMultiInputActorCriticPolicy

        return RecurrentMultiInputActorCriticPolicy
    return MultiInputActorCriticPolicy


def build_actor_critic(cfg: HeightConfig) -> BasePolicy:
    """A freshly initialized actor-critic of ``cfg`` (CPU) on the agent's spaces."""
    obs_space, act_space = agent_spaces(cfg)
    return policy_class(cfg)(obs_space, act_space, lambda _: 0.0, **height_policy_kwargs(cfg))


def agent_spaces(cfg: HeightConfig, robot: RobotSpec = DEFAULT_ROBOT) -> tuple[spaces.Dict, spaces.Space]:
    """(observation space, action space) the network sees."""
    obs = height_observation_space(cfg.max_humans, cfg.obs)
    act = spaces.Discrete(len(INCREMENTS)) if cfg.action == "increments" else spaces.Box(-1.0, 1.0, (2,), np.float32)
    return obs, act


def write_height_config(zip_path: str | Path, cfg: HeightConfig) -> None:
    """Add (or replace) ``height_config.json`` in an SB3 zip."""
    zip_path = Path(zip_path)
    with zipfile.ZipFile(zip_path) as z:
        items = {n: z.read(n) for n in z.namelist() if n != CONFIG_NAME}
    with zipfile.ZipFile(zip_path, "w", zipfile.ZIP_DEFLATED) as z:
        for n, b in items.items():
            z.writestr(n, b)
        z.writestr(CONFIG_NAME, json.dumps(cfg.to_dict(), indent=2))


def strip_optimizer(zip_path: str | Path) -> None:
    """Drop the optimizer state (``policy.optimizer.pth``, two thirds of the bytes) from an agent
    zip: the shipped ``height`` method needs only ``policy.pth`` and the config (``--init-from``
    too; ``--resume`` needs a checkpoint, which keeps it)."""
    zip_path = Path(zip_path)
    with zipfile.ZipFile(zip_path) as z:
        items = {n: z.read(n) for n in z.namelist() if n != "policy.optimizer.pth"}
    with zipfile.ZipFile(zip_path, "w", zipfile.ZIP_DEFLATED) as z:
        for n, b in items.items():
            z.writestr(n, b)


def load_actor_critic(zip_path: str | Path) -> tuple[BasePolicy, HeightConfig]:
    """The SB3 actor-critic of an agent zip (eval mode, CPU) and its config, without unpickling."""
    zip_path = Path(zip_path)
    if not zip_path.is_file():
        raise FileNotFoundError(
            f"HEIGHT weights not found: {zip_path} (train them with `forte-gym train-height` and copy the "
            f"best model there, or pass weights=...)")
    with zipfile.ZipFile(zip_path) as z:
        names = z.namelist()
        if CONFIG_NAME not in names or "policy.pth" not in names:
            raise ValueError(f"{zip_path} is not a HEIGHT agent zip (needs {CONFIG_NAME} and policy.pth)")
        cfg = HeightConfig.from_dict(json.loads(z.read(CONFIG_NAME)))
        state = torch.load(io.BytesIO(z.read("policy.pth")), map_location="cpu", weights_only=True)
    net = build_actor_critic(cfg)
    net.load_state_dict(state)
    return net.eval(), cfg


class HeightPolicy:
    """The HEIGHT-style agent with SB3's ``predict()`` on raw Forte observations.

    ``attach_env(env)`` gives it the env(s) whose static geometry the human-free scan is cast
    from (a gym env, or a VecEnv with ``.envs``: index i uses ``envs[i]``) and the robot limits;
    needed for ``obstacles="static"`` agents (the default).
    """

    def __init__(self, net: BasePolicy, cfg: HeightConfig, robot: RobotSpec | None = None,
                 name: str = "height") -> None:
        self.net, self.config, self.name = net, cfg, name
        self.robot = robot or DEFAULT_ROBOT
        self._envs: list[gym.Env] = []
        self._command = np.zeros((0, 2))
        self._lstm_state: tuple[np.ndarray, ...] | None = None  # recurrent: (h, c), each (layers, B, H)
        self.timings: list[dict[str, float]] = []

    @classmethod
    def load(cls, weights: str | Path = DEFAULT_WEIGHTS, **kw: Any) -> HeightPolicy:
        net, cfg = load_actor_critic(weights)
        return cls(net, cfg, **kw)

    def attach_env(self, env: Any) -> HeightPolicy:
        envs = list(env.envs) if hasattr(env, "envs") else [env]
        self._envs = envs
        robot = getattr(envs[0].unwrapped, "robot_spec", None)
        if robot is not None:
            self.robot = robot
        return self

    def reset(self, index: int | None = None) -> None:
        """Zero the commanded velocity (and a recurrent agent's LSTM state) of one batch index (or all)."""
        if index is None:
            self._command[:] = 0.0
            self._lstm_state = None
        else:
            self._command[index] = 0.0
            if self._lstm_state is not None:
                for s in self._lstm_state:
                    s[:, index] = 0.0

    def obstacle_ranges(self, scans: np.ndarray) -> np.ndarray:
        """(B, n_beams) ranges the obstacle branch sees: the static-only casts of the attached envs,
        or the raw scans."""
        if self.config.obs.obstacles == "raw":
            return scans
        if len(self._envs) < len(scans):
            raise RuntimeError(f"HeightPolicy(obstacles='static') casts the human-free scan from the env: call "
                               f"attach_env(env) first (batch of {len(scans)}, {len(self._envs)} env(s) attached)")
        return np.stack([static_scan(self._envs[i]) for i in range(len(scans))])

    def to_env_action(self, raw: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """(B,) increment indices or (B, 2) box actions -> (B, 2) float32 (v m/s, omega rad/s)."""
        r = self.robot
        if self.config.action == "continuous":
            lo, hi = np.array([r.v_min, -r.omega_max]), np.array([r.v_max, r.omega_max])
            return (lo + (np.clip(raw, -1, 1) + 1.0) * 0.5 * (hi - lo)).astype(np.float32)
        b = len(raw)
        if len(self._command) != b:
            self._command = np.zeros((b, 2))
        self._command[starts] = 0.0
        self._command = integrate_increment(self._command, raw.reshape(b), r)
        return self._command.astype(np.float32)

    def predict(self, observation: dict[str, np.ndarray], state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """(B, 2) actions (v m/s, omega rad/s) for a batched Forte observation (an unbatched one,
        ``scan`` of shape (n_beams,), gives (2,)). A NaN or infinite ``velocity`` or ``goal`` is
        a ``ValueError`` naming the key."""
        t0 = time.perf_counter()
        obs = {k: np.asarray(v) for k, v in observation.items()}
        check_finite(obs, ("velocity", "goal"))  # the keys the agent reads besides the scan and the humans
        single = obs["scan"].ndim == 1
        if single:
            obs = {k: v[None] for k, v in obs.items()}
        b = obs["scan"].shape[0]
        starts = np.zeros(b, bool) if episode_start is None else np.asarray(episode_start, bool).reshape(b)
        agent_obs = height_observation(obs, self.obstacle_ranges(obs["scan"]), self.config.obs)
        with torch.no_grad():
            if self.config.recurrent:
                state_in = self._lstm_state if state is None else state
                if state_in is not None and np.shape(state_in[0])[1] != b:
                    state_in = None  # another batch size: start from zeros
                raw, state = self.net.predict(agent_obs, state=state_in, episode_start=starts,
                                              deterministic=deterministic)
                self._lstm_state = tuple(np.array(s, copy=True) for s in state)
            else:
                raw, _ = self.net.predict(agent_obs, deterministic=deterministic)
        actions = self.to_env_action(np.asarray(raw), starts)
        self.timings.append({"total": time.perf_counter() - t0})
        return (actions[0] if single else actions), state

    def timing_summary(self) -> dict[str, float]:
        """Median ms per stage (eval-nav's keys; the network is one ``total`` stage, the others 0)."""
        if not self.timings:
            return {s: float("nan") for s in STAGES}
        total = 1e3 * float(np.median([t["total"] for t in self.timings]))
        return {**{s: 0.0 for s in STAGES}, "total": total}

    def clear_timings(self) -> None:
        self.timings = []


def make_height(weights: str | Path | None = None, robot: RobotSpec | None = None, sensor: Any = None,
                dt: float | None = None, name: str = "height") -> HeightPolicy:
    """The ``height`` method: the shipped agent (or ``weights``), ready for ``attach_env``.

    ``robot`` / ``sensor`` / ``dt`` are accepted for ``make_policy``'s signature: the robot
    limits bound the increments (the attached env's win), the others are fixed by training.
    """
    return HeightPolicy.load(DEFAULT_WEIGHTS if weights is None else weights, robot=robot, name=name)
