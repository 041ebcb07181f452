"""Approximate topology grouping of candidate paths by ray casting (Sec. V-B).

From each of a uniformly sampled subset O_s of the occupied cells of o_t, two rays are cast
in opposite directions parallel to the goal line. For a pair of paths, the cell separates
the pair when the two rays *first* encounter different paths of the pair (the paths pass on
opposite sides of that occupied region). Paths that no sampled cell separates share an
approximate topology class.

The pairwise relation is not transitive, so classes are formed greedily in the given order
(shortest path first): a path joins the first class whose representative it is not
separated from, else it opens a new class and becomes its representative.
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "path_masks",
    "sample_occupied_cells",
    "cast_rays",
    "separation_matrix",
    "group_by_topology",
]


def path_masks(paths: list[np.ndarray], size: int) -> np.ndarray:
    """Rasterise int cell paths into ``(P, size*size + 1)`` bool masks (last column: outside).

    Diagonal steps also mark both corner cells, so each path is a 4-connected barrier that a
    ray cannot slip through between two diagonal neighbours.
    """
    masks = np.zeros((len(paths), size * size + 1), dtype=bool)
    for p, cells in enumerate(paths):
        c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        masks[p, c[:, 0] * size + c[:, 1]] = True
        if len(c) > 1:
            a, b = c[:-1], c[1:]
            diag = (a[:, 0] != b[:, 0]) & (a[:, 1] != b[:, 1])
            if diag.any():
                a, b = a[diag], b[diag]
                masks[p, b[:, 0] * size + a[:, 1]] = True
                masks[p, a[:, 0] * size + b[:, 1]] = True
    return masks


def sample_occupied_cells(occupied: np.ndarray, n_samples: int, rng: np.random.Generator) -> np.ndarray:
    """Uniformly sample ``min(n_samples, |O|)`` occupied cells without replacement: (K, 2) int."""
    occ = np.argwhere(np.asarray(occupied, dtype=bool))
    if len(occ) <= n_samples:
        return occ
    return occ[np.sort(rng.choice(len(occ), size=n_samples, replace=False))]


def cast_rays(
    masks: np.ndarray, cells: np.ndarray, normal: np.ndarray, size: int, step: float = 0.25
) -> tuple[np.ndarray, np.ndarray]:
    """Distance (in cells) at which the +normal / -normal ray from each cell first hits each path.

    ``masks`` from :func:`path_masks`, ``cells`` (K, 2), ``normal`` the goal line's unit axis
    in the robot frame (x -> rows, y -> columns). Returns ``(t_plus, t_minus)`` of shape
    (K, P), ``inf`` where the ray leaves the grid without meeting the path. Rays are sampled
    every ``step`` cells (0.25 so that no crossing of a 4-connected path is missed).
    """
    cells = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    k, p = len(cells), masks.shape[0]
    if k == 0 or p == 0:
        return np.full((k, p), np.inf), np.full((k, p), np.inf)
    n_steps = int(np.ceil(size * np.sqrt(2.0) / step))
    t = (np.arange(n_steps) + 1) * step
    out = []
    for sign in (1.0, -1.0):
        pos = cells[:, None, :] + 0.5 + sign * t[None, :, None] * np.asarray(normal)[None, None, :]
        ij = np.floor(pos).astype(np.int64)
        inb = (ij[..., 0] >= 0) & (ij[..., 0] < size) & (ij[..., 1] >= 0) & (ij[..., 1] < size)
        flat = np.where(inb, ij[..., 0] * size + ij[..., 1], size * size)  # (K, S)
        hits = masks[:, flat]  # (P, K, S)
        first = hits.argmax(axis=2)
        any_hit = hits.any(axis=2)
        out.append(np.where(any_hit, t[first], np.inf).T)  # (K, P)
    return out[0], out[1]


def separation_matrix(t_plus: np.ndarray, t_minus: np.ndarray) -> np.ndarray:
    """(P, P) bool: some sampled cell's two rays first meet different paths of the pair."""
    if t_plus.shape[0] == 0:
        p = t_plus.shape[1]
        return np.zeros((p, p), dtype=bool)
    a_first_plus = t_plus[:, :, None] < t_plus[:, None, :]  # (K, a, b): + ray meets a before b
    b_first_minus = t_minus[:, None, :] < t_minus[:, :, None]  # - ray meets b before a
    sep = (a_first_plus & b_first_minus).any(axis=0)
    return sep | sep.T


def group_by_topology(separated: np.ndarray, order: np.ndarray | None = None) -> tuple[np.ndarray, list[int]]:
    """Greedy approximate topology classes from a separation matrix.

    Returns ``(labels (P,), representatives)``: ``labels[p]`` is the class of path ``p`` and
    ``representatives[c]`` the index of the class's first path in ``order``.
    """
    p = separated.shape[0]
    order = np.arange(p) if order is None else np.asarray(order)
    labels = np.full(p, -1, dtype=np.int64)
    reps: list[int] = []
    for idx in order:
        for c, r in enumerate(reps):
            if not separated[idx, r]:
                labels[idx] = c
                break
        else:
            labels[idx] = len(reps)
            reps.append(int(idx))
    return labels, reps
