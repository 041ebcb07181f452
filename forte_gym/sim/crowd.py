"""The crowd models by name: :func:`make_crowd` builds the social-force crowd
(:class:`forte_gym.sim.agents.Crowd`) or the pedsim one (:class:`forte_gym.sim.pedsim.PedsimCrowd`).

The pedestrians' specs, the shared contact constraints and the social-force model live in
:mod:`forte_gym.sim.agents`, the pedsim model in :mod:`forte_gym.sim.pedsim` (both below this
module); their public names are re-exported here.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pymunk

from forte_gym.sim.agents import (
    ROUTE_MODES,
    Crowd,
    PedestrianSpec,
    pedestrian_constraint,
    social_force,
    static_geometry,
    wall_constraint,
)
from forte_gym.sim.pedsim import PedsimCrowd

__all__ = ["CROWD_MODELS", "ROBOT_INTERACTIONS", "ROUTE_MODES", "Crowd", "PedestrianSpec", "PedsimCrowd",
           "make_crowd", "pedestrian_constraint", "social_force", "static_geometry", "wall_constraint"]

CROWD_MODELS = ("social_force", "pedsim")
# how the crowd treats the robot (the env's robot_interaction): ignores it, sees it as an agent
# of the crowd model, or a per-episode random subset of pedestrians sees it
ROBOT_INTERACTIONS = ("invisible", "visible", "partial")


def make_crowd(model: str, specs: Sequence[PedestrianSpec], space: pymunk.Space | None = None,
               cfg=None, segments: np.ndarray | None = None, circles: np.ndarray | None = None,
               sees_robot: np.ndarray | None = None, robot_distance_scale: float = 2.0) -> Crowd:
    """The crowd of ``model``: ``"social_force"`` (:class:`Crowd`, ``cfg`` a SocialForceConfig)
    or ``"pedsim"`` (:class:`forte_gym.sim.pedsim.PedsimCrowd`, ``cfg`` a PedsimConfig, the
    robot's position difference divided by ``robot_distance_scale``)."""
    if model == "social_force":
        return Crowd(specs, space, cfg, segments, circles, sees_robot)
    if model == "pedsim":
        return PedsimCrowd(specs, space, cfg, segments, circles, sees_robot, robot_distance_scale)
    raise ValueError(f"crowd model must be one of {CROWD_MODELS}, got {model!r}")
