"""The crowd simulator: pymunk world, differential-drive robot, social-force or pedsim pedestrians, LiDAR.

Never imports ``envs`` (data flows one way: ``envs`` uses ``forte_gym.sim``).
"""
from __future__ import annotations

from forte_gym.sim.config import SocialForceConfig
from forte_gym.sim.controllers import GoalSeekingController, GoalSeekingParams
from forte_gym.sim.crowd import (
    CROWD_MODELS,
    ROBOT_INTERACTIONS,
    Crowd,
    PedestrianSpec,
    make_crowd,
    social_force,
)
from forte_gym.sim.lidar import Lidar, beam_angles
from forte_gym.sim.pedsim import PedsimConfig, PedsimCrowd
from forte_gym.sim.render import TopDownRenderer
from forte_gym.sim.robot import DiffDriveRobot
from forte_gym.sim.world import StaticWorld

__all__ = [
    "CROWD_MODELS", "ROBOT_INTERACTIONS", "Crowd", "DiffDriveRobot", "GoalSeekingController", "GoalSeekingParams", "Lidar",
    "PedestrianSpec", "PedsimConfig", "PedsimCrowd", "SocialForceConfig", "StaticWorld",
    "TopDownRenderer", "beam_angles", "make_crowd", "social_force",
]
