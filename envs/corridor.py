"""The two corridor scenes of the paper's real-world experiments (Fig. 6).

* ``ForteCorridor-v0`` (scenario (a)): a 3 m wide, 16 m long corridor; the robot drives 9.5 m
  along it while two pedestrians walk in opposite directions: one comes head-on from the far
  end, the other starts ahead of the robot, walks away to the far end and comes back.
* ``ForteCrowdedCorridor-v0`` (scenario (b)): the same corridor with 12 pedestrians moving in
  different directions (head-on, same direction and back, zig-zagging across).
"""
from __future__ import annotations

import numpy as np

from envs.base import ForteEnv
from envs.scenario_base import Scenario, ScenarioParams, draw_speed, lane_min_width
from envs.scene_tools import corridor_walls, sample_free_point
from forte_gym.sim.crowd import PedestrianSpec
from forte_gym.sim.world import StaticWorld

X_MIN, X_MAX = -2.0, 14.0  # m, corridor ends
REAR_X, FAR_X = -1.4, 13.4  # m, where pedestrians turn or stop
LANE_MARGIN = 0.5  # m, lanes are |y| <= width/2 - LANE_MARGIN


def _lane(rng: np.random.Generator, width: float, margin: float = LANE_MARGIN) -> float:
    return float(rng.uniform(-(width / 2 - margin), width / 2 - margin))


def _head_on(rng, p: ScenarioParams, taken, x_range, depart) -> PedestrianSpec:
    r = float(rng.uniform(*p.radius_range))
    x, y = sample_free_point(rng, x_range, (-(p.width / 2 - LANE_MARGIN), p.width / 2 - LANE_MARGIN), r, taken)
    y_end = float(np.clip(y + rng.uniform(-0.3, 0.3), -(p.width / 2 - LANE_MARGIN), p.width / 2 - LANE_MARGIN))
    return PedestrianSpec((x, y), ((REAR_X, y_end),), draw_speed(rng, p), r,
                          float(rng.uniform(*depart)), "once")


def _same_direction(rng, p: ScenarioParams, taken, x_range, depart) -> PedestrianSpec:
    r = float(rng.uniform(*p.radius_range))
    x, y = sample_free_point(rng, x_range, (-(p.width / 2 - LANE_MARGIN), p.width / 2 - LANE_MARGIN), r, taken)
    wps = ((FAR_X, _lane(rng, p.width)), (REAR_X, _lane(rng, p.width)))
    return PedestrianSpec((x, y), wps, draw_speed(rng, p), r, float(rng.uniform(*depart)), "once")


def _zigzag(rng, p: ScenarioParams, taken, x_range, depart) -> PedestrianSpec:
    r = float(rng.uniform(*p.radius_range))
    x, y = sample_free_point(rng, x_range, (-(p.width / 2 - LANE_MARGIN), p.width / 2 - LANE_MARGIN), r, taken)
    direction = 1.0 if rng.uniform() < 0.5 else -1.0
    side = 1.0 if y < 0 else -1.0
    wps, xk = [], x
    for _ in range(4):
        xk = float(np.clip(xk + direction * rng.uniform(2.0, 3.0), REAR_X, FAR_X))
        wps.append((xk, side * (p.width / 2 - 0.45)))
        side = -side
    lo, hi = p.speed_range
    speed = float(rng.uniform(lo, 0.5 * (lo + hi)))  # people crossing a corridor walk slower
    return PedestrianSpec((x, y), tuple(wps), speed, r, float(rng.uniform(*depart)), "pingpong")


class CorridorScenario(Scenario):
    """Scenario (a): two pedestrians walking in opposite directions in a 3 m corridor.

    Randomized per seed: the head-on pedestrian starts at x in [11.5, 13.5] m, departs at
    t in [0, 3] s; the other starts ahead of the robot at x in [2.5, 4] m, departs at t in
    [1, 5] s, walks to the far end and returns; lanes |y| <= width/2 - 0.5 m; speeds in
    ``speed_range``; radii in ``radius_range``.
    """

    name = "corridor"
    robot_start = (0.0, 0.0, 0.0)
    goal = (9.5, 0.0)
    n_pedestrians = 2
    speed_range = (0.9, 1.2)
    width = 3.0
    time_limit = 60.0

    def min_width(self, p: ScenarioParams) -> tuple[float, str]:
        return lane_min_width(super().min_width(p), LANE_MARGIN, p.radius_range[1], "the lanes")

    def build_world(self, p: ScenarioParams) -> StaticWorld:
        return StaticWorld(corridor_walls(X_MIN, X_MAX, p.width), bounds=(X_MIN, -p.width / 2, X_MAX, p.width / 2))

    def sample_pedestrians(self, rng: np.random.Generator, p: ScenarioParams) -> list[PedestrianSpec]:
        taken = [(*self.robot_start[:2], 1.0)]
        peds = []
        for i in range(p.n_pedestrians):
            if i % 2 == 0:
                peds.append(_head_on(rng, p, taken, (11.5, 13.5), (0.0, 3.0)))
            else:
                peds.append(_same_direction(rng, p, taken, (2.5, 4.0), (1.0, 5.0)))
        return peds


class CrowdedCorridorScenario(CorridorScenario):
    """Scenario (b): the same corridor with 12 pedestrians moving in different directions.

    Pedestrian i follows pattern i mod 4: head-on (starts at x in [3, 13.4] m), same
    direction then back (starts at x in [1.5, 10] m), head-on, zig-zag across the corridor
    (starts at x in [2, 12] m, walks its route back and forth at the slower half of the
    speed range). Departures in [0, 4] s.
    """

    name = "crowded_corridor"
    n_pedestrians = 12
    speed_range = (0.8, 1.3)

    def sample_pedestrians(self, rng: np.random.Generator, p: ScenarioParams) -> list[PedestrianSpec]:
        taken = [(*self.robot_start[:2], 1.2)]
        peds = []
        for i in range(p.n_pedestrians):
            kind = i % 4
            if kind in (0, 2):
                peds.append(_head_on(rng, p, taken, (3.0, FAR_X), (0.0, 4.0)))
            elif kind == 1:
                peds.append(_same_direction(rng, p, taken, (1.5, 10.0), (0.0, 4.0)))
            else:
                peds.append(_zigzag(rng, p, taken, (2.0, 12.0), (0.0, 4.0)))
        return peds


class ForteCorridorEnv(ForteEnv):
    __doc__ = ForteEnv.__doc__
    scenario_cls = CorridorScenario


class ForteCrowdedCorridorEnv(ForteEnv):
    __doc__ = ForteEnv.__doc__
    scenario_cls = CrowdedCorridorScenario
