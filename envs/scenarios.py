"""The six simulation scenarios (in the spirit of the paper's Fig. 5).

Each class only builds the static world, samples the pedestrians' routes (from the env's
RNG) and fixes the robot's start and goal. Pedestrians ignore the robot by default, and
departure times are drawn around the moment a robot driving at its nominal speed would
meet them, so that difficulty comes from timing and geometry.
"""
from __future__ import annotations

import numpy as np

from envs.base import ForteEnv
from envs.scenario_base import WALL_CLEARANCE, Scenario, ScenarioParams, draw_speed, lane_min_width
from envs.scene_tools import corridor_walls, rectangle_segments, sample_free_point
from forte_gym.sim.crowd import PedestrianSpec
from forte_gym.sim.world import StaticWorld

NOMINAL_SPEED = 0.45  # m/s, the robot speed used to time pedestrian departures


def _radius(rng: np.random.Generator, p: ScenarioParams) -> float:
    return float(rng.uniform(*p.radius_range))


def _speed(rng: np.random.Generator, p: ScenarioParams) -> float:
    return draw_speed(rng, p)


def _timed_departure(arrive_at: float, path_length: float, speed: float) -> float:
    """Departure time (s, >= 0) that brings a pedestrian ``path_length`` m to a point at ``arrive_at``."""
    return max(0.0, arrive_at - path_length / speed)


class Scenario1(Scenario):
    """Perpendicular crossing in an open hall (14 m x 10 m).

    The robot drives 11 m along y = 0 while 6 pedestrians cross its path perpendicularly
    (alternating +y/-y) on lanes at x = 3.5, 5, 6.5, 8, 9.5, 11 m (+-0.4 m), walking back and
    forth between y = -4.2 and +4.2 m. Each one's departure is timed to reach y = 0 when a
    robot at 0.45 m/s would, shifted by U[-2.5, 2.5] s; lanes tilt by U[0, 1] m toward the
    robot's start (the far end of a lane lies at x0 - U[0, 1] m).

    (Changed from the first version, whose tilt U[-1, 1] m also let crossers drift along the
    robot's direction and reach it from the side-behind, outside the forward OGM that every
    method plans on.)
    """

    name = "scenario1_crossing_hall"
    robot_start = (1.5, 0.0, 0.0)
    goal = (12.5, 0.0)
    n_pedestrians = 6
    speed_range = (0.9, 1.3)
    width = 10.0  # m, hall width
    time_limit = 70.0
    wall_margin = 0.8  # m, the turning points lie this far from the walls

    def min_width(self, p: ScenarioParams) -> tuple[float, str]:
        # starts |y| in [h - 0.8, h], h = width/2 - 0.8, must lie off the robot's line
        w = 2.0 * (2 * self.wall_margin + p.radius_range[1] + p.robot_radius)
        return max(super().min_width(p), (w, "crossers must start off the robot's line (|y| >= width/2 - 1.6 m "
                                              "clear of both bodies)"), key=lambda t: t[0])

    def build_world(self, p: ScenarioParams) -> StaticWorld:
        h = p.width / 2
        return StaticWorld(rectangle_segments(0.0, -h, 14.0, h), bounds=(0.0, -h, 14.0, h))

    def sample_pedestrians(self, rng, p):
        h = p.width / 2 - self.wall_margin
        peds, lanes = [], np.linspace(3.5, 11.0, max(p.n_pedestrians, 1))
        for i in range(p.n_pedestrians):
            r, v = _radius(rng, p), _speed(rng, p)
            s = 1.0 if i % 2 == 0 else -1.0
            x0 = float(lanes[i] + rng.uniform(-0.4, 0.4))
            x1 = float(np.clip(x0 - rng.uniform(0.0, 1.0), 2.5, 12.0))  # tilt toward the robot
            y0 = -s * float(rng.uniform(h - self.wall_margin, h))
            t_meet = (0.5 * (x0 + x1) - self.robot_start[0]) / NOMINAL_SPEED + rng.uniform(-2.5, 2.5)
            peds.append(PedestrianSpec((x0, y0), ((x1, s * h), (x0, -s * h)), v, r,
                                       _timed_departure(t_meet, abs(y0), v), "pingpong"))
        return peds


class Scenario2(Scenario):
    """Head-on encounters in a 2.5 m corridor.

    The robot drives 7.5 m while 5 pedestrians come toward it from the far end on three lanes
    (y = -0.6, 0, +0.6 m, +-0.1 m; lane i mod 3), starting at x in [9, 11] m and departing in
    a staggered sequence (gaps U[1.5, 3] s). The robot must pick a side for each encounter.
    """

    name = "scenario2_head_on_corridor"
    robot_start = (0.0, 0.0, 0.0)
    goal = (7.5, 0.0)
    n_pedestrians = 5
    speed_range = (0.8, 1.2)
    width = 2.5
    time_limit = 60.0

    def min_width(self, p: ScenarioParams) -> tuple[float, str]:
        # outer lane at 0.24 width + 0.1 m jitter; its pedestrian must clear the wall
        w = (0.1 + p.radius_range[1] + WALL_CLEARANCE) / (0.5 - 0.6 / 2.5)
        return max(super().min_width(p), (w, "a pedestrian on an outer lane (y = +-0.24 width +- 0.1 m) must "
                                              "clear the wall"), key=lambda t: t[0])

    def build_world(self, p):
        return StaticWorld(corridor_walls(-1.5, 11.5, p.width), bounds=(-1.5, -p.width / 2, 11.5, p.width / 2))

    def sample_pedestrians(self, rng, p):
        peds, taken, t = [], [(0.0, 0.0, 1.0)], float(rng.uniform(0.0, 1.5))
        lane_y = np.array([-0.6, 0.0, 0.6]) * (p.width / 2.5)
        for i in range(p.n_pedestrians):
            r, v = _radius(rng, p), _speed(rng, p)
            y = float(lane_y[i % 3] + rng.uniform(-0.1, 0.1))
            x, _ = sample_free_point(rng, (9.0, 11.0), (y, y), r, taken)
            end = (float(rng.uniform(-1.1, -0.4)), float(rng.uniform(-1.0, 1.0)) * (p.width / 2 - 0.4))
            peds.append(PedestrianSpec((x, y), ((-0.2, y), end), v, r, t, "once"))
            t += float(rng.uniform(1.5, 3.0))
        return peds


class Scenario3(Scenario):
    """Crossing among static pillars (12 m x 9 m hall, 6 pillars of radius 0.35 m).

    Pillars stand at x = 3.5, 6, 8.5 m on both sides of the robot's line (y = +-1.6 m) and
    occlude people until they step into the open lane. 6 pedestrians cross diagonally through
    the gaps between pillars (x = 2.25, 4.75, 7.25, 9.75 m; the exit gap lies one pillar
    spacing *toward the robot's start* from the entry gap), walking back and forth;
    departures are timed to the robot (U[-2.5, 2.5] s).

    (Changed from the first version, where half of the crossers drifted diagonally *along*
    the robot's direction at about the robot's own speed, 0.6 m/s along x, and so closed in
    on it from the side-behind, outside the forward OGM (x >= 0) that every method in the
    benchmark plans on: unavoidable for any of them, so it measured nothing.)
    """

    name = "scenario3_pillars"
    robot_start = (1.0, 0.0, 0.0)
    goal = (11.0, 0.0)
    n_pedestrians = 6
    speed_range = (0.8, 1.2)
    width = 9.0  # m, hall width
    time_limit = 70.0
    pillar_x = (3.5, 6.0, 8.5)
    pillar_y = 1.6
    pillar_radius = 0.35
    wall_margin = 0.6  # m, the turning points lie this far from the walls

    def min_width(self, p: ScenarioParams) -> tuple[float, str]:
        # starts |y| in [h - 0.6, h], h = width/2 - 0.6, must lie beyond the pillars
        w = 2.0 * (2 * self.wall_margin + self.pillar_y + self.pillar_radius + p.radius_range[1])
        return max(super().min_width(p), (w, "crossers must start behind the pillars (|y| >= width/2 - 1.2 m "
                                              "beyond y = +-1.6 m plus both radii)"), key=lambda t: t[0])

    def build_world(self, p):
        h = p.width / 2
        pillars = [(x, s * self.pillar_y, self.pillar_radius) for x in self.pillar_x for s in (-1, 1)]
        return StaticWorld(rectangle_segments(0.0, -h, 12.0, h), pillars, bounds=(0.0, -h, 12.0, h))

    def sample_pedestrians(self, rng, p):
        gaps = np.array([2.25, 4.75, 7.25, 9.75])
        h = p.width / 2 - self.wall_margin
        peds = []
        for i in range(p.n_pedestrians):
            r, v = _radius(rng, p), _speed(rng, p)
            s = 1.0 if i % 2 == 0 else -1.0
            k = int(rng.integers(1, 4))
            g_in, g_out = gaps[k], gaps[k - 1]  # diagonal toward the robot (see the docstring)
            y_py = self.pillar_y
            start = (float(g_in + rng.uniform(-0.8, 0.8)), -s * float(rng.uniform(h - self.wall_margin, h)))
            jit = rng.uniform(-0.3, 0.3, 2)
            wps = ((float(g_in + jit[0]), -s * y_py), (float(g_out + jit[1]), s * y_py),
                   (float(g_out + rng.uniform(-0.8, 0.8)), s * h))
            x_meet = 0.5 * (g_in + g_out)
            t_meet = (x_meet - self.robot_start[0]) / NOMINAL_SPEED + rng.uniform(-2.5, 2.5)
            path = abs(start[1]) + 0.5 * abs(g_out - g_in)
            peds.append(PedestrianSpec(start, wps, v, r, _timed_departure(t_meet, path, v), "pingpong"))
        return peds


class Scenario4(Scenario):
    """Merging at a T-junction.

    A 3 m main corridor (x in [-1, 12] m) with a 2.5 m side corridor joining from +y at
    x in [5, 7.5] m. The robot drives 8 m along the main corridor past the junction. 5
    pedestrians come down the side corridor (hidden by its walls until they reach the
    junction), then turn either toward the robot (60%) or along the robot's direction
    (merging ahead of it); one more walks head-on along the main corridor. Junction arrival
    times are drawn in [4, 16] s.
    """

    name = "scenario4_t_junction"
    robot_start = (0.0, 0.0, 0.0)
    goal = (8.0, 0.0)
    n_pedestrians = 6
    speed_range = (0.8, 1.3)
    width = 3.0
    time_limit = 60.0
    side_x = (5.0, 7.5)
    side_len = 6.0

    def min_width(self, p: ScenarioParams) -> tuple[float, str]:
        return lane_min_width(super().min_width(p), 0.5, p.radius_range[1], "the lanes")

    def build_world(self, p):
        h, (a, b), top = p.width / 2, self.side_x, p.width / 2 + self.side_len
        segs = [(-1.0, -h, 12.0, -h), (12.0, -h, 12.0, h), (12.0, h, b, h), (b, h, b, top),
                (b, top, a, top), (a, top, a, h), (a, h, -1.0, h), (-1.0, h, -1.0, -h)]
        return StaticWorld(segs, bounds=(-1.0, -h, 12.0, top))

    def sample_pedestrians(self, rng, p):
        h, (a, b) = p.width / 2, self.side_x
        taken: list[tuple[float, float, float]] = []
        peds = []
        for i in range(p.n_pedestrians):
            r, v = _radius(rng, p), _speed(rng, p)
            if i == p.n_pedestrians - 1 and p.n_pedestrians > 1:  # one head-on along the corridor
                x, y = sample_free_point(rng, (10.0, 11.5), (-(h - 0.5), h - 0.5), r, taken)
                peds.append(PedestrianSpec((x, y), ((-0.6, y),), v, r, float(rng.uniform(0, 4)), "once"))
                continue
            x, y = sample_free_point(rng, (a + 0.5, b - 0.5), (h + 1.5, h + self.side_len - 0.5), r, taken)
            jx, jy = float(rng.uniform(a + 0.6, b - 0.6)), float(rng.uniform(-0.5, 0.5))
            y_end = float(rng.uniform(-(h - 0.5), h - 0.5))
            end = (-0.6, y_end) if rng.uniform() < 0.6 else (11.6, y_end)
            t_junction = float(rng.uniform(4.0, 16.0))
            path = float(np.hypot(x - jx, y - jy))
            peds.append(PedestrianSpec((x, y), ((jx, jy), end), v, r, _timed_departure(t_junction, path, v), "once"))
        return peds


class Scenario5(Scenario):
    """Bidirectional flow along the direction of travel (a 4 m x 21.5 m corridor).

    The robot drives 17.5 m. 12 pedestrians walk along the corridor: even-numbered ones come
    toward the robot (start x in [5, 20] m, departures in [0, 15] s, speeds in ``speed_range``),
    odd-numbered ones stroll away from it (start x in [2, 14] m, 0.6x the speed range, i.e.
    0.54-0.78 m/s by default), walk to the far end and come back. Moving with the receding
    flow and avoiding the oncoming one is what pays here.
    """

    name = "scenario5_bidirectional_flow"
    receding_factor = 0.6  # receding walkers' speed as a fraction of speed_range
    robot_start = (0.0, 0.0, 0.0)
    goal = (17.5, 0.0)
    n_pedestrians = 12
    speed_range = (0.9, 1.3)
    width = 4.0
    time_limit = 100.0

    def min_width(self, p: ScenarioParams) -> tuple[float, str]:
        return lane_min_width(super().min_width(p), 0.5, p.radius_range[1], "the lanes")

    def build_world(self, p):
        return StaticWorld(corridor_walls(-1.0, 20.5, p.width), bounds=(-1.0, -p.width / 2, 20.5, p.width / 2))

    def sample_pedestrians(self, rng, p):
        lane = p.width / 2 - 0.5
        taken = [(0.0, 0.0, 1.5)]
        peds = []
        for i in range(p.n_pedestrians):
            r = _radius(rng, p)
            if i % 2 == 0:
                v = _speed(rng, p)
                x, y = sample_free_point(rng, (5.0, 20.0), (-lane, lane), r, taken)
                wps = ((-0.7, float(rng.uniform(-lane, lane))),)
                peds.append(PedestrianSpec((x, y), wps, v, r, float(rng.uniform(0.0, 15.0)), "once"))
            else:
                v = self.receding_factor * draw_speed(rng, p)
                x, y = sample_free_point(rng, (2.0, 14.0), (-lane, lane), r, taken)
                wps = ((20.0, float(rng.uniform(-lane, lane))), (-0.7, float(rng.uniform(-lane, lane))))
                peds.append(PedestrianSpec((x, y), wps, v, r, float(rng.uniform(0.0, 3.0)), "once"))
        return peds


class Scenario6(Scenario):
    """A timing-sensitive doorway (13 m x 8 m hall split by a wall with a 1.2 m door at x = 6 m).

    The robot must cross the door to reach a goal 9 m away. 6 pedestrians queue in the far
    room along the door's axis (x = 7.6 + 0.9 k m, alternately 0.2-0.5 m left and right of
    it, so the robot sees them through the door; waiting people spread out somewhat under the
    social force before their turn, and they leave in queue order) and stream through it toward the robot's side one after the other,
    reaching the door at t = 6 + 1.7 k s (+-0.5 s); just past the door (0.4 m) they turn to
    the sides of the near room (alternating +y / -y), walking along the wall to a stop at
    x in [wall - 1.6, wall - 0.6] m, |y| in [2.5, 3.4] m. The last one is through the door at
    about 17-18.5 s. A robot that waits 1.5 m short of the door until t = 20 s and then drives
    straight through succeeds in 19 of seeds 0-19; one that drives straight on at once
    collides in all 20 (``_scripted_doorway`` in ``tests/test_env_episodes.py`` run over seeds
    0-19; the test checks both on seeds 0-3).

    (Changed twice. The first version fanned the stream out diagonally over the robot's
    start, so no waiting spot existed. The second hid the queue anywhere in the far room,
    behind the wall, so a pedestrian became visible only on stepping into the door, about
    1 m and 1 s from a robot waiting 1 m short of it: no method with a 1 s forecast and no
    reverse gear could react: FORTE with the oracle forecast succeeded 0/6 with pedestrians at
    0.5-0.9 m/s and 3/20 at the default speeds.)
    """

    name = "scenario6_doorway"
    robot_start = (1.5, 0.0, 0.0)
    goal = (10.5, 0.0)
    n_pedestrians = 6
    speed_range = (0.8, 1.2)
    width = 1.2  # m, door width
    time_limit = 80.0
    wall_x = 6.0
    wall_thickness = 0.2
    hall = (0.0, -4.0, 13.0, 4.0)
    queue_x0 = 7.6  # m, first place in the queue
    queue_gap = 0.9  # m, spacing of the queue along x (places alternate left / right of the axis)

    def build_world(self, p):
        x0, y0, x1, y1 = self.hall
        d, t = p.width / 2, self.wall_thickness / 2
        segs = rectangle_segments(x0, y0, x1, y1)
        segs += rectangle_segments(self.wall_x - t, y0, self.wall_x + t, -d)
        segs += rectangle_segments(self.wall_x - t, d, self.wall_x + t, y1)
        return StaticWorld(segs, bounds=self.hall)

    def sample_pedestrians(self, rng, p):
        peds, last_departure = [], -np.inf
        x_max = self.hall[2] - 0.4
        for k in range(p.n_pedestrians):
            r, v = _radius(rng, p), _speed(rng, p)
            x = min(self.queue_x0 + self.queue_gap * k + float(rng.uniform(-0.1, 0.1)), x_max)
            side = 1.0 if k % 2 == 0 else -1.0
            y = -side * float(rng.uniform(0.2, 0.5))
            before, after = (self.wall_x + 1.0, 0.0), (self.wall_x - 0.4, 0.0)
            end = (self.wall_x - float(rng.uniform(0.6, 1.6)), side * float(rng.uniform(2.5, 3.4)))
            t_door = 6.0 + 1.7 * k + float(rng.uniform(-0.5, 0.5))
            path = float(np.hypot(x - before[0], y - before[1])) + 1.0
            # leave in queue order, so nobody walks into a person still standing ahead
            depart = max(_timed_departure(t_door, path, v), last_departure + 0.6)
            last_departure = depart
            peds.append(PedestrianSpec((x, y), (before, after, end), v, r, depart, "once"))
        return peds


class DirectivityProbe(Scenario):
    """A probe for the directivity cost J_dir, not one of the paper's scenarios: a 5 m wide
    corridor split lengthwise by a wall (x in [3, 14] m, y = 0) into two 2.5 m lanes.

    The robot starts at x = 0 on the axis and must take one lane to a goal at x = 16.5 m. In one
    lane (the side drawn per seed, so no fixed side wins) 2 pedestrians walk toward the robot
    (start x in [10, 14] m, speeds in ``speed_range``, departures in [0, 4] s); in the other, 2
    stroll away from it, slower than the robot (start x in [4, 7.5] m, 0.3-0.42 m/s against its
    0.5 m/s). Both lanes hold occupancy ahead when the robot reaches the divider, so the
    arrival-time cost sees both; only the direction of the occupancy's motion tells them apart,
    which is what J_dir scores (paper Sec. V-C; our Scenario 5 mixes both flows in one corridor,
    where the choice is rather which side of one walker to pass). Ground truth for an episode
    is in the pedestrians' routes (odd ones recede; :func:`probe_lane_choice`).
    """

    name = "directivity_probe_two_lanes"
    robot_start = (0.0, 0.0, 0.0)
    goal = (16.5, 0.0)
    n_pedestrians = 4
    speed_range = (0.9, 1.3)
    width = 5.0
    time_limit = 60.0
    divider = (3.0, 14.0)  # m, x extent of the wall along y = 0
    receding_speed: tuple[float, float] | None = (0.30, 0.42)  # m/s, below the robot's 0.5 m/s (None: speed_range)

    def min_width(self, p: ScenarioParams) -> tuple[float, str]:
        return lane_min_width(super().min_width(p), 1.5, p.radius_range[1], "the two lanes")

    def build_world(self, p):
        segs = corridor_walls(-1.0, 18.0, p.width) + [(self.divider[0], 0.0, self.divider[1], 0.0)]
        return StaticWorld(segs, bounds=(-1.0, -p.width / 2, 18.0, p.width / 2))

    def sample_pedestrians(self, rng, p):
        oncoming = 1.0 if rng.random() < 0.5 else -1.0  # the side (sign of y) of the oncoming lane
        c = p.width / 4  # lane centre |y|
        peds, taken = [], [(0.0, 0.0, 1.5)]
        for i in range(p.n_pedestrians):
            r = _radius(rng, p)
            jitter = float(rng.uniform(-0.3, 0.3))
            if i % 2 == 0:  # toward the robot, out of the lane and on to the corridor's start
                y = oncoming * c + jitter
                x, _ = sample_free_point(rng, (10.0, 14.0), (y, y), r, taken)
                wps = ((self.divider[0] - 0.5, y), (-0.6, oncoming * 0.4))
                peds.append(PedestrianSpec((x, y), wps, _speed(rng, p), r, float(rng.uniform(0.0, 4.0)), "once"))
            else:  # away from it, slower than the robot
                y = -oncoming * c + jitter
                x, _ = sample_free_point(rng, (4.0, 7.5), (y, y), r, taken)
                v = draw_speed(rng, p) if self.receding_speed is None else float(rng.uniform(*self.receding_speed))
                peds.append(PedestrianSpec((x, y), ((17.0, y),), v, r, 0.0, "once"))
        return peds


class DirectivityProbeFast(DirectivityProbe):
    """The two-lane probe with the receding walkers as fast as the oncoming ones (``speed_range``,
    0.9-1.3 m/s): their future occupancy then also lies ahead of where they are now, on a path
    that avoids their present cells, so the arrival-time cost sees both lanes alike and only the
    direction of motion (J_dir) tells them apart."""

    name = "directivity_probe_two_lanes_fast"
    receding_speed = None


def probe_lane_choice(seed: int, xy: np.ndarray, env_kwargs: dict | None = None,
                      env_id: str = "ForteDirectivityProbe-v0") -> str:
    """Which lane a robot path ``xy`` (T, 2 world m) of the probe ``env_id``'s episode
    ``seed`` took: "receding", "oncoming" or "none" (it never got beside the divider's middle,
    x in [5, 12] m). The lanes are read from the episode's reset (odd pedestrians recede)."""
    import gymnasium as gym

    env = gym.make(env_id, **(env_kwargs or {}))
    env.reset(seed=int(seed))
    receding = float(np.sign(env.unwrapped.crowd.pos[1, 1]))
    env.close()
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    beside = (xy[:, 0] > 5.0) & (xy[:, 0] < 12.0)
    if not beside.any():
        return "none"
    return "receding" if np.sign(np.median(xy[beside, 1])) == receding else "oncoming"


def _env_class(name: str, scenario: type[Scenario]) -> type[ForteEnv]:
    return type(name, (ForteEnv,), {"scenario_cls": scenario, "__doc__": ForteEnv.__doc__,
                                     "__module__": __name__})


ForteScenario1Env = _env_class("ForteScenario1Env", Scenario1)
ForteScenario2Env = _env_class("ForteScenario2Env", Scenario2)
ForteScenario3Env = _env_class("ForteScenario3Env", Scenario3)
ForteScenario4Env = _env_class("ForteScenario4Env", Scenario4)
ForteScenario5Env = _env_class("ForteScenario5Env", Scenario5)
ForteScenario6Env = _env_class("ForteScenario6Env", Scenario6)
ForteDirectivityProbeEnv = _env_class("ForteDirectivityProbeEnv", DirectivityProbe)
ForteDirectivityProbeFastEnv = _env_class("ForteDirectivityProbeFastEnv", DirectivityProbeFast)
