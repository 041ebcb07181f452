"""Typed, frozen configuration of the crowd model (the robot and LiDAR specs live in ``forte_gym.spec``)."""
from __future__ import annotations

from dataclasses import dataclass, fields

from forte_gym.config import ConfigError
from forte_gym.spec import check_number


@dataclass(frozen=True)
class SocialForceConfig:
    """Helbing-Molnar social-force parameters (accelerations per unit mass)."""

    relaxation_time: float = 0.5  # s, tau of the goal-attraction term
    ped_strength: float = 8.0  # m/s^2, A of pedestrian-pedestrian repulsion
    ped_range: float = 0.4  # m, B of pedestrian-pedestrian repulsion
    side_bias: float = 0.3  # fraction of the frontal repulsion turned into a rightward sidestep
    anisotropy: float = 0.35  # lambda in [0, 1]: weight of interactions behind a pedestrian
    wall_strength: float = 5.0  # m/s^2, A of wall/pillar repulsion
    wall_range: float = 0.1  # m, B of wall/pillar repulsion
    interaction_cutoff: float = 3.0  # m, centre distance beyond which people ignore each other
    max_speed_factor: float = 1.3  # speed is capped at factor * preferred speed
    max_accel: float = 5.0  # m/s^2, cap on the total acceleration
    waypoint_radius: float = 0.4  # m, a waypoint counts as reached within this distance
    mass: float = 70.0  # kg, pymunk body mass (forces are mass * acceleration)

    def __post_init__(self) -> None:
        for f in fields(self):
            pos = f.name not in ("ped_strength", "wall_strength", "side_bias", "anisotropy")
            v = check_number("SocialForceConfig", f.name, getattr(self, f.name), positive=pos, nonnegative=True)
            object.__setattr__(self, f.name, v)
        for name in ("side_bias", "anisotropy"):
            if getattr(self, name) > 1.0:
                raise ConfigError(f"SocialForceConfig.{name} must be in [0, 1], got {getattr(self, name)}")
