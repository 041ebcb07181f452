"""The scenario base class: what a scene defines (static world, routes, start, goal, time limit).

Scenario classes (``envs/corridor.py``, ``envs/scenarios.py``) only build the static world
and sample the pedestrians' routes; ``envs/base.py``'s ``ForteEnv`` runs everything else.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from forte_gym.sim.crowd import PedestrianSpec
from forte_gym.sim.world import StaticWorld

WALL_CLEARANCE = 0.05  # m, the least gap a body passing a wall keeps on each side


@dataclass(frozen=True)
class ScenarioParams:
    """What a scenario needs from the config to build its world and crowd."""

    n_pedestrians: int
    speed_range: tuple[float, float]  # m/s
    radius_range: tuple[float, float]  # m
    width: float  # m
    robot_radius: float = 0.18  # m (from the env's RobotSpec)
    # (mean, std, low, high) m/s: draw speeds from a clipped normal instead of U[speed_range]
    # (the pedsim crowd model's N(1.34, 0.26)); None keeps the uniform draws
    speed_normal: tuple[float, float, float, float] | None = None


class Scenario:
    """A scene: static world, pedestrian routes, fixed robot start and goal, time limit.

    Subclasses set the class attributes and implement ``build_world`` and
    ``sample_pedestrians`` (drawing only from the ``rng`` passed in); ``min_width`` says how
    narrow the main passage (``width``, the ``corridor_width`` kwarg) may be made.
    """

    name: ClassVar[str] = "scenario"
    robot_start: ClassVar[tuple[float, float, float]] = (0.0, 0.0, 0.0)  # m, m, rad
    goal: ClassVar[tuple[float, float]] = (5.0, 0.0)  # m
    n_pedestrians: ClassVar[int] = 0
    speed_range: ClassVar[tuple[float, float]] = (0.8, 1.3)  # m/s
    width: ClassVar[float] = 3.0  # m
    time_limit: ClassVar[float] = 60.0  # s

    def min_width(self, p: ScenarioParams) -> tuple[float, str]:
        """(narrowest passage width in m, why): the robot and the widest pedestrian must each fit
        through with ``WALL_CLEARANCE`` on both sides. Subclasses add what their routes need."""
        body = max(p.robot_radius, p.radius_range[1])
        return 2.0 * (body + WALL_CLEARANCE), (
            f"the robot (radius {p.robot_radius} m) and pedestrians (radius up to {p.radius_range[1]} m) "
            f"need {WALL_CLEARANCE} m from each wall")

    def build_world(self, p: ScenarioParams) -> StaticWorld:
        raise NotImplementedError

    def sample_pedestrians(self, rng: np.random.Generator, p: ScenarioParams) -> list[PedestrianSpec]:
        raise NotImplementedError


def draw_speed(rng: np.random.Generator, p: ScenarioParams) -> float:
    """A pedestrian's preferred speed (m/s): U[speed_range], or the clipped normal of
    ``p.speed_normal`` when set. Scenarios call this wherever they draw from ``speed_range``."""
    if p.speed_normal is None:
        return float(rng.uniform(*p.speed_range))
    mean, std, lo, hi = p.speed_normal
    return float(np.clip(rng.normal(mean, std), lo, hi))


def lane_min_width(base: tuple[float, str], margin: float, body: float, what: str) -> tuple[float, str]:
    """The wider of ``base`` and lanes ``|y| <= width/2 - margin`` holding a body (m) of
    diameter ``2 body`` between them (``what`` names the lanes in the reason)."""
    w = 2.0 * (margin + body)
    return max(base, (w, f"{what} |y| <= width/2 - {margin} m must leave room for a "
                         f"{2 * body:.2f} m wide pedestrian"), key=lambda t: t[0])
