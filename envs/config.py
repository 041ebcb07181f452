"""``ForteEnvConfig``: every knob of a Forte env, validated at ``gymnasium.make``.

Sub-systems are nested configs (``robot``: :class:`~forte_gym.spec.RobotSpec`, ``lidar``:
:class:`~forte_gym.spec.SensorSpec`, ``social_force``:
:class:`~forte_gym.sim.config.SocialForceConfig`, ``pedsim``:
:class:`~forte_gym.sim.pedsim.PedsimConfig`), each given as an instance or as a dict of
its fields; the env-level knobs (crowd, geometry, episode, rewards) are flat. Every numeric
field is checked (finite, sign, integer where it is a count) and a bad one raises
``ConfigError`` naming it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from forte_gym.config import ConfigError, from_kwargs
from forte_gym.sim.config import SocialForceConfig
from forte_gym.sim.crowd import CROWD_MODELS, ROBOT_INTERACTIONS
from forte_gym.sim.pedsim import PedsimConfig
from forte_gym.spec import (
    DEFAULT_ROBOT,
    DEFAULT_SENSOR,
    RobotSpec,
    SensorSpec,
    check_number,
    coerce_spec,
)

# kwargs of the flat layout before the specs were nested (a clear error instead of "unknown key")
MOVED_KEYS = {
    "robot_radius": "robot={'radius': ...}", "v_min": "robot={'v_min': ...}", "v_max": "robot={'v_max': ...}",
    "omega_max": "robot={'omega_max': ...}", "acc_v": "robot={'acc_v': ...}",
    "acc_omega": "robot={'acc_omega': ...}", "lidar_beams": "lidar={'n_beams': ...}",
    "lidar_fov_deg": "lidar={'fov_deg': ...}", "lidar_max_range": "lidar={'max_range': ...}",
    "lidar_noise_std": "lidar={'noise_std': ...}",
}
# kwargs that were replaced by others (a clear error saying what to pass instead)
REPLACED_KEYS = {
    "pedestrians_see_robot": "robot_interaction='visible' (was True) or 'invisible' (was False, the default); "
                             "crowd_model='social_force' (the default) or 'pedsim' picks the crowd model",
}


@dataclass(frozen=True)
class ForteEnvConfig:
    """Every knob of a Forte env, settable through ``gymnasium.make(id, **kwargs)``.

    ``None`` means "the scenario's default". Unknown keys raise ``ConfigError``; so do
    non-finite numbers, wrong signs and non-integer counts. Nested specs take an instance or a
    dict, e.g. ``gymnasium.make(id, robot={"v_max": 0.3}, lidar={"fov_deg": 180})``.

    Time limit: the env truncates itself after ``time_limit`` seconds (its scenario's unless
    given) with outcome ``"timeout"``; ``gymnasium.make(id, time_limit=120.0)`` lengthens an
    episode. ``gymnasium.make(id, max_episode_steps=N)`` adds gymnasium's ``TimeLimit``; its
    truncation before the env's own limit has ``info["outcome"] is None``.

    Crowd: ``crowd_model`` picks the model that moves the pedestrians (``"social_force"``,
    ``"pedsim"``: a port of libpedsim with its own ``pedsim`` config), ``robot_interaction``
    whether they react to the robot (``"invisible"``, ``"visible"``, ``"partial"`` with
    ``reaction_probability``); see ``docs/crowd.md``. ``pedestrians_see_robot`` is gone: passing
    it raises a ``ConfigError`` naming its replacement.
    """

    # crowd
    n_pedestrians: int | None = None  # count; scenario default if None
    ped_speed_range: tuple[float, float] | None = None  # m/s, preferred speeds drawn uniformly
    ped_radius_range: tuple[float, float] = (0.2, 0.3)  # m
    crowd_model: str = "social_force"  # "social_force" (Helbing-Molnar, this package) or "pedsim" (libpedsim port)
    # how the crowd treats the robot: "invisible" (ignore it, CrowdNav), "visible" (an agent of
    # the crowd model, the paper/pedsim), "partial" (each pedestrian sees it with
    # reaction_probability, drawn per episode, HEIGHT)
    robot_interaction: str = "invisible"
    robot_distance_scale: float = 2.0  # pedsim: the robot's position difference is divided by this (TempleRAIL)
    reaction_probability: float = 0.2  # "partial": probability that a pedestrian sees the robot (HEIGHT visible_prob)
    social_force: SocialForceConfig = field(default_factory=SocialForceConfig)
    pedsim: PedsimConfig = field(default_factory=PedsimConfig)
    # geometry
    corridor_width: float | None = None  # m, the scenario's main passage (corridor or doorway) width
    time_limit: float | None = None  # s, truncation time (scenario default if None)
    goal_tolerance: float = 0.3  # m, success when the robot centre is this close to the goal
    # robot and sensing
    robot: RobotSpec = DEFAULT_ROBOT
    lidar: SensorSpec = DEFAULT_SENSOR
    odom_noise_std: float = 0.0  # fractional odometry drift: std of error per m (and per rad) moved
    max_humans: int = 24  # rows of the `humans` observation
    # simulation
    physics_substeps: int = 2  # pymunk substeps per 0.1 s env step
    # reward weights (reward = sum of weight * raw term)
    reward_success: float = 10.0  # per success (raw term 1)
    reward_collision: float = -10.0  # per collision (raw term 1)
    reward_progress: float = 1.0  # per m of decrease in distance to goal (potential-based)
    reward_discomfort: float = -2.0  # per m of intrusion into the comfort distance of a pedestrian
    reward_time: float = -0.01  # per step
    comfort_distance: float = 0.3  # m, surface-to-surface distance below which discomfort accrues

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        put("robot", coerce_spec(RobotSpec, self.robot, "robot"))
        put("lidar", coerce_spec(SensorSpec, self.lidar, "lidar"))
        put("social_force", coerce_spec(SocialForceConfig, self.social_force, "social_force"))
        put("pedsim", coerce_spec(PedsimConfig, self.pedsim, "pedsim"))
        for name, options in (("crowd_model", CROWD_MODELS), ("robot_interaction", ROBOT_INTERACTIONS)):
            if getattr(self, name) not in options:
                raise ConfigError(f"{name} must be one of {options}, got {getattr(self, name)!r}")
        put("robot_distance_scale", check_number("", "robot_distance_scale", self.robot_distance_scale, positive=True))
        put("reaction_probability", check_number("", "reaction_probability", self.reaction_probability,
                                                 nonnegative=True))
        if self.reaction_probability > 1.0:
            raise ConfigError(f"reaction_probability must be in [0, 1], got {self.reaction_probability}")
        for name in ("ped_speed_range", "ped_radius_range"):
            v = getattr(self, name)
            if v is not None:
                if not isinstance(v, (tuple, list)) or len(v) != 2:
                    raise ConfigError(f"{name} must be (low, high), got {v!r}")
                v = tuple(check_number("", f"{name}[{k}]", x, positive=True) for k, x in enumerate(v))
                if v[0] > v[1]:
                    raise ConfigError(f"{name} must be (low, high) with 0 < low <= high, got {v}")
                put(name, v)
        counts = {"n_pedestrians": 0, "max_humans": 0, "physics_substeps": 1}
        for name, lo in counts.items():
            if getattr(self, name) is not None:
                put(name, check_number("", name, getattr(self, name), integer=True, minimum=lo))
        for name in ("corridor_width", "time_limit", "goal_tolerance"):
            if getattr(self, name) is not None:
                put(name, check_number("", name, getattr(self, name), positive=True))
        for name in ("odom_noise_std", "comfort_distance"):
            put(name, check_number("", name, getattr(self, name), nonnegative=True))
        for name in ("reward_success", "reward_collision", "reward_progress", "reward_discomfort", "reward_time"):
            put(name, check_number("", name, getattr(self, name)))

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> ForteEnvConfig:
        moved = sorted(set(kwargs) & set(MOVED_KEYS))
        if moved:
            raise ConfigError("the robot and LiDAR settings are nested specs now: "
                              + ", ".join(f"{k} -> {MOVED_KEYS[k]}" for k in moved))
        replaced = sorted(set(kwargs) & set(REPLACED_KEYS))
        if replaced:
            raise ConfigError("; ".join(f"{k} was replaced: pass {REPLACED_KEYS[k]}" for k in replaced))
        return from_kwargs(cls, **kwargs)
