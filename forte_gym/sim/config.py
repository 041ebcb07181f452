"""Typed, frozen configuration of the simulator parts (units on every physical field)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RobotConfig:
    """TurtleBot2-like differential-drive disk with a velocity smoother."""

    radius: float = 0.18  # m
    v_min: float = -0.2  # m/s (reverse)
    v_max: float = 0.5  # m/s
    omega_max: float = 1.5  # rad/s, symmetric bound |omega| <= omega_max
    acc_v: float = 1.0  # m/s^2, linear acceleration limit of the velocity smoother
    acc_omega: float = 3.0  # rad/s^2, angular acceleration limit of the velocity smoother

    def __post_init__(self) -> None:
        if not (self.v_min <= 0.0 <= self.v_max):
            raise ValueError(f"need v_min <= 0 <= v_max, got v_min={self.v_min}, v_max={self.v_max}")
        for name in ("radius", "omega_max", "acc_v", "acc_omega"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")

    # aliases some planners use
    @property
    def a_max(self) -> float:
        """Linear acceleration limit (m/s^2), alias of ``acc_v``."""
        return self.acc_v

    @property
    def alpha_max(self) -> float:
        """Angular acceleration limit (rad/s^2), alias of ``acc_omega``."""
        return self.acc_omega


@dataclass(frozen=True)
class LidarConfig:
    """2D LiDAR (OGM-Turtlebot2 compatible defaults)."""

    n_beams: int = 1080
    fov_deg: float = 270.0  # deg, beams span [-fov/2, +fov/2] in the robot frame
    max_range: float = 20.0  # m, no return reports max_range
    noise_std: float = 0.01  # m, Gaussian range noise (0 disables)

    def __post_init__(self) -> None:
        if self.n_beams < 2:
            raise ValueError(f"n_beams must be >= 2, got {self.n_beams}")
        if not (0.0 < self.fov_deg <= 360.0):
            raise ValueError(f"fov_deg must be in (0, 360], got {self.fov_deg}")
        if self.max_range <= 0 or self.noise_std < 0:
            raise ValueError("max_range must be > 0 and noise_std >= 0")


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
