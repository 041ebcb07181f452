"""The plain reference guidance planner: A* to the goal on the flattened forecast.

This is the paper's "FORTE w/o TSR planner" ablation (Sec. VI-C): the forecast is flattened
over time (max over the layers, combined with o_t by max), thresholded, inflated by the
robot radius, and one A* runs from the robot to the goal; the local planner follows the
result. The goal is brought onto the grid: its bearing is clamped to ``max_goal_bearing``
(goals behind the robot), a goal beyond the grid is projected along the robot->goal ray to
the last cell inside, and a blocked target moves to the nearest free cell. When A* finds no
path, the path leads to the reachable cell closest to the target (status ``"fallback"``);
when nothing is reachable the path is the robot alone (``"no_path"``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from forte_gym.config import from_kwargs
from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.planning.forecast import planner_forecast
from forte_gym.planning.goal_line import reference_direction
from forte_gym.planning.grid_search import (
    astar,
    build_search_graph,
    dijkstra_from,
    extract_path,
    inflate_obstacles,
)
from forte_gym.spec import DEFAULT_ROBOT

__all__ = ["AStarParams", "AStarResult", "AStarReferencePlanner", "project_goal_to_grid"]


@dataclass(frozen=True)
class AStarParams:
    robot_radius: float = DEFAULT_ROBOT.radius  # m
    occupancy_threshold: float = 0.5  # o_t and flattened forecast cells >= this are occupied
    use_forecast: bool = True  # flatten the forecast into the map (False: A* on o_t alone)
    max_goal_bearing: float = 1.3962634  # rad (80 deg)
    path_clearance_weight: float = 1.0  # as in TSRParams
    path_clearance_range: float = 0.4  # m
    grid: GridSpec = DEFAULT_GRID

    @classmethod
    def from_kwargs(cls, **kwargs) -> AStarParams:
        return from_kwargs(cls, **kwargs)


@dataclass
class AStarResult:
    path: np.ndarray  # (n, 2) m, robot frame, p^0 = (0, 0)
    status: str  # ok | fallback | no_path
    target: np.ndarray  # (2,) int cell the search aimed at
    blocked: np.ndarray  # (H, W) bool inflated flattened map
    timings: dict[str, float] = field(default_factory=dict)


def project_goal_to_grid(goal: np.ndarray, grid: GridSpec, max_goal_bearing: float) -> np.ndarray:
    """The grid cell (2,) int standing in for a goal (robot frame, m) that may lie off the grid."""
    u, _, _ = reference_direction(goal, max_goal_bearing)
    dist = float(np.hypot(*np.asarray(goal, dtype=np.float64)[:2]))
    # longest t with t*u inside [x_min, x_max) x [y_min, y_max), less half a cell
    lim = []
    for k, (lo, hi) in enumerate(((grid.x_min, grid.x_max), (grid.y_min, grid.y_max))):
        if u[k] > 1e-12:
            lim.append(hi / u[k])
        elif u[k] < -1e-12:
            lim.append(lo / u[k])
    t = min([dist, *lim]) - 0.5 * grid.resolution
    cell = grid.point_to_cell(u * max(t, 0.0))
    return np.clip(cell, 0, grid.size - 1)


class AStarReferencePlanner:
    """A* on the flattened forecast; ``plan`` mirrors :meth:`TSRPlanner.plan`'s inputs."""

    def __init__(self, params: AStarParams | None = None) -> None:
        self.params = params or AStarParams()

    def reset(self) -> None:
        pass

    def plan(self, o_t: np.ndarray, forecast: np.ndarray | None, v_t: float, goal_robot_frame: np.ndarray,
             prev_path: np.ndarray | None = None) -> AStarResult:
        """``v_t`` and ``prev_path`` are accepted for interface symmetry and unused."""
        p, g = self.params, self.params.grid
        t0 = time.perf_counter()
        occ = np.asarray(o_t, dtype=np.float64)
        if p.use_forecast and forecast is not None:
            occ = np.maximum(occ, planner_forecast(forecast).max(axis=0))
        blocked, clearance = inflate_obstacles(occ >= p.occupancy_threshold, p.robot_radius, g.resolution)
        si, sj = g.robot_cell
        blocked[si, sj] = False
        free = ~blocked
        graph = build_search_graph(free, g.resolution, clearance, p.path_clearance_weight, p.path_clearance_range)
        start = int(si * g.size + sj)
        target = project_goal_to_grid(goal_robot_frame, g, p.max_goal_bearing)
        if blocked[target[0], target[1]]:
            _, idx = ndimage.distance_transform_edt(blocked, return_indices=True)
            target = np.array([idx[0][tuple(target)], idx[1][tuple(target)]])
        cells = astar(graph, start, int(target[0] * g.size + target[1]), g.size, g.resolution)
        status = "ok"
        if cells is None:
            dist, pred = dijkstra_from(graph, start)
            reach = np.flatnonzero(np.isfinite(dist))
            reach = reach[reach != start]
            if len(reach) == 0:
                return AStarResult(np.zeros((1, 2)), "no_path", target, blocked, {"total": time.perf_counter() - t0})
            d = np.hypot(reach // g.size - target[0], reach % g.size - target[1])
            cells = extract_path(pred, start, int(reach[np.argmin(d)]), g.size)
            status = "fallback"
        path = g.cell_to_point(cells)
        path[0] = 0.0
        return AStarResult(path, status, target, blocked, {"total": time.perf_counter() - t0})
