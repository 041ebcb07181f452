"""Grid search on the robot-centric occupancy grid: inflation, 8-connected graph, Dijkstra, A*.

The grid convention is :mod:`forte_gym.mapping.grid` (row ``i`` forward, column ``j``
leftward, robot at row 0, column 32). A cell is free for the robot's *centre* when no
occupied cell centre lies closer than ``radius + resolution / 2`` (the half cell accounts for
the occupied cell's own extent). Diagonal moves may not cut an occupied corner.

The shortest paths to all local goals come from one Dijkstra from the robot
(``scipy.sparse.csgraph.dijkstra``), which yields the same paths the paper's per-goal A*
searches would, at once. :func:`astar` is kept for single-target queries (the w/o-TSR
reference planner and the extension of the previous guidance path).
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

__all__ = [
    "GridGraph",
    "grid_graph",
    "obstacle_clearance",
    "inflate_obstacles",
    "build_search_graph",
    "dijkstra_from",
    "extract_path",
    "astar",
]

# 8-neighbourhood (di, dj); the first four are axis moves.
_MOVES = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))


@dataclass(frozen=True)
class GridGraph:
    """Edge lists of the full 8-connected ``size x size`` grid, sorted by source cell."""

    size: int
    src: np.ndarray  # (E,) flat source cell
    dst: np.ndarray  # (E,) flat destination cell
    length: np.ndarray  # (E,) edge length in cells (1 or sqrt 2)
    corner_a: np.ndarray  # (E,) flat cell that a diagonal move must not cut (= dst for axis moves)
    corner_b: np.ndarray  # (E,) the other corner cell (= dst for axis moves)


@lru_cache(maxsize=8)
def grid_graph(size: int) -> GridGraph:
    """The (cached) edge structure of the 8-connected grid of ``size x size`` cells."""
    ii, jj = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    src, dst, length, ca, cb = [], [], [], [], []
    for di, dj in _MOVES:
        ti, tj = ii + di, jj + dj
        ok = (ti >= 0) & (ti < size) & (tj >= 0) & (tj < size)
        s = (ii * size + jj)[ok]
        d = (ti * size + tj)[ok]
        src.append(s)
        dst.append(d)
        length.append(np.full(s.shape, math.hypot(di, dj)))
        if di and dj:
            ca.append((ii[ok] + di) * size + jj[ok])
            cb.append(ii[ok] * size + jj[ok] + dj)
        else:
            ca.append(d)
            cb.append(d)
    src_a = np.concatenate(src)
    order = np.argsort(src_a, kind="stable")
    return GridGraph(
        size=size,
        src=src_a[order],
        dst=np.concatenate(dst)[order],
        length=np.concatenate(length)[order],
        corner_a=np.concatenate(ca)[order],
        corner_b=np.concatenate(cb)[order],
    )


def obstacle_clearance(occupied: np.ndarray, resolution: float) -> np.ndarray:
    """Distance (m) from every cell centre to the nearest occupied cell centre (inf if none)."""
    occupied = np.asarray(occupied, dtype=bool)
    if not occupied.any():
        return np.full(occupied.shape, np.inf)
    return ndimage.distance_transform_edt(~occupied) * resolution


def inflate_obstacles(
    occupied: np.ndarray, radius: float, resolution: float
) -> tuple[np.ndarray, np.ndarray]:
    """Inflate a boolean occupancy grid by the robot radius (m).

    Returns ``(blocked, clearance)``: ``blocked`` marks cells whose centre lies closer than
    ``radius + resolution / 2`` to an occupied cell centre, ``clearance`` is the distance (m)
    of :func:`obstacle_clearance`.
    """
    clearance = obstacle_clearance(occupied, resolution)
    return clearance < radius + 0.5 * resolution, clearance


def build_search_graph(
    free: np.ndarray,
    resolution: float,
    clearance: np.ndarray | None = None,
    clearance_weight: float = 0.0,
    clearance_range: float = 0.0,
) -> csr_matrix:
    """Directed CSR graph over the free cells of an ``(n, n)`` grid.

    Edge cost (m) = length * (1 + clearance_weight * max(0, 1 - c / clearance_range)) where
    ``c`` is the clearance of the destination cell, a Nav2-style inflation cost that keeps
    paths off the obstacles when there is room; with ``clearance_weight = 0`` it is the
    plain geometric length.
    """
    free = np.asarray(free, dtype=bool)
    n = free.shape[0]
    g = grid_graph(n)
    f = free.ravel()
    keep = f[g.src] & f[g.dst] & f[g.corner_a] & f[g.corner_b]
    src = g.src[keep]
    dst = g.dst[keep]
    w = g.length[keep] * resolution
    if clearance is not None and clearance_weight > 0.0 and clearance_range > 0.0:
        c = np.asarray(clearance, dtype=np.float64).ravel()[dst]
        w = w * (1.0 + clearance_weight * np.clip(1.0 - c / clearance_range, 0.0, 1.0))
    indptr = np.zeros(n * n + 1, dtype=np.int32)
    np.cumsum(np.bincount(src, minlength=n * n), out=indptr[1:])
    return csr_matrix((w, dst.astype(np.int32), indptr), shape=(n * n, n * n))


def dijkstra_from(graph: csr_matrix, start: int, limit: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """Single-source shortest paths from flat cell ``start``: ``(dist (N,), predecessors (N,))``.

    Unreachable cells have ``dist = inf`` and predecessor ``-9999`` (scipy's convention).
    """
    dist, pred = dijkstra(graph, directed=True, indices=int(start), return_predecessors=True, limit=limit)
    return dist, pred


def extract_path(pred: np.ndarray, start: int, target: int, size: int) -> np.ndarray | None:
    """Follow predecessors back from ``target``; ``(n, 2)`` int cells start..target or None."""
    if target == start:
        return np.array([[start // size, start % size]], dtype=np.int64)
    if pred[target] < 0:
        return None
    out = [target]
    node = target
    while node != start:
        node = int(pred[node])
        if node < 0:
            return None
        out.append(node)
    flat = np.array(out[::-1], dtype=np.int64)
    return np.stack([flat // size, flat % size], axis=1)


def astar(graph: csr_matrix, start: int, goal: int, size: int, resolution: float) -> np.ndarray | None:
    """A* on the CSR grid graph with the octile heuristic (admissible for costs >= length).

    Returns the ``(n, 2)`` int cell path start..goal, or None when ``goal`` is unreachable.
    """
    start, goal = int(start), int(goal)
    if start == goal:
        return np.array([[start // size, start % size]], dtype=np.int64)
    indptr, indices, data = graph.indptr, graph.indices, graph.data
    gi, gj = divmod(goal, size)
    diag = math.sqrt(2.0) - 2.0

    def h(node: int) -> float:
        di = abs(node // size - gi)
        dj = abs(node % size - gj)
        return resolution * (di + dj + diag * min(di, dj))

    g_cost = {start: 0.0}
    parent = {start: start}
    closed: set[int] = set()
    heap = [(h(start), 0.0, start)]
    while heap:
        _, gc, node = heapq.heappop(heap)
        if node in closed:
            continue
        if node == goal:
            break
        closed.add(node)
        for e in range(indptr[node], indptr[node + 1]):
            nb = int(indices[e])
            ng = gc + float(data[e])
            if ng < g_cost.get(nb, math.inf):
                g_cost[nb] = ng
                parent[nb] = node
                heapq.heappush(heap, (ng + h(nb), ng, nb))
    if goal not in parent:
        return None
    out = [goal]
    while out[-1] != start:
        out.append(parent[out[-1]])
    flat = np.array(out[::-1], dtype=np.int64)
    return np.stack([flat // size, flat % size], axis=1)
