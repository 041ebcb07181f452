"""Geometric LiDAR ray casting against segments and discs, for tests, benchmarks and fixtures.

Not a simulator (that is ``forte_gym.sim``): a small exact caster so mapping code can be
checked against known answers (a wall at 2 m gives a 2 m beam) without the environment.
"""
from __future__ import annotations

import numpy as np

from forte_gym.mapping.ogm import MAX_RANGE, default_angles


def cast_scan(
    pose: np.ndarray,
    segments: np.ndarray | None = None,
    discs: np.ndarray | None = None,
    angles: np.ndarray | None = None,
    max_range: float = MAX_RANGE,
) -> np.ndarray:
    """Ranges (n,) float32 from a sensor at world ``pose`` (x, y, yaw).

    segments: (S, 4) world segments (x0, y0, x1, y1); discs: (D, 3) world discs (x, y, radius).
    Beams that hit nothing within ``max_range`` return ``max_range`` (no return).
    """
    ang = default_angles(1080) if angles is None else np.asarray(angles, dtype=np.float64)
    x, y, yaw = (float(p) for p in pose)
    d = np.stack([np.cos(ang + yaw), np.sin(ang + yaw)], -1)  # (n, 2)
    best = np.full(len(ang), np.inf)
    if segments is not None and len(segments):
        seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        a = seg[:, :2] - np.array([x, y])  # (S, 2)
        e = seg[:, 2:] - seg[:, :2]  # (S, 2)
        den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (n, S)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (a[None, :, 0] * e[None, :, 1] - a[None, :, 1] * e[None, :, 0]) / den
            u = (a[None, :, 0] * d[:, None, 1] - a[None, :, 1] * d[:, None, 0]) / den
        ok = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
        best = np.minimum(best, np.where(ok, t, np.inf).min(axis=1))
    if discs is not None and len(discs):
        dc = np.asarray(discs, dtype=np.float64).reshape(-1, 3)
        oc = np.array([x, y])[None] - dc[:, :2]  # (D, 2)
        b = d @ oc.T  # (n, D)
        c = (oc**2).sum(-1)[None] - dc[None, :, 2] ** 2
        disc = b**2 - c
        with np.errstate(invalid="ignore"):
            t = -b - np.sqrt(disc)
        ok = (disc >= 0) & (t > 0)
        best = np.minimum(best, np.where(ok, t, np.inf).min(axis=1))
    return np.where(best < max_range, best, max_range).astype(np.float32)


def room_segments(w: float = 12.0, h: float = 8.0, x0: float = -2.0, y0: float = -4.0) -> np.ndarray:
    """Four walls of an axis-aligned rectangular room, (4, 4) segments."""
    x1, y1 = x0 + w, y0 + h
    return np.array([[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]], float)


def synthetic_episode(
    rng: np.random.Generator,
    n_frames: int = 60,
    n_peds: int = 4,
    dt: float = 0.1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A robot driving a random unicycle path in a room with a pillar and walking discs.

    Returns scans (N, 1080) float32, poses (N, 3) float64, velocities (N, 2) float64.
    """
    segs = np.concatenate([room_segments(), np.array([[4.0, -1.0, 4.0, 1.0]])])
    pose = np.array([0.0, rng.uniform(-1, 1), rng.uniform(-0.3, 0.3)])
    peds = np.column_stack([rng.uniform(1, 8, n_peds), rng.uniform(-3, 3, n_peds)])
    pvel = rng.uniform(-0.8, 0.8, (n_peds, 2))
    scans, poses, vels = [], [], []
    v, w = 0.4, 0.0
    for _ in range(n_frames):
        if rng.random() < 0.1:
            v, w = rng.uniform(0.0, 0.6), rng.uniform(-0.6, 0.6)
        discs = np.column_stack([peds, np.full(n_peds, 0.25)])
        scans.append(cast_scan(pose, segs, discs))
        poses.append(pose.copy())
        vels.append([v, w])
        pose = np.array([pose[0] + v * dt * np.cos(pose[2]), pose[1] + v * dt * np.sin(pose[2]), pose[2] + w * dt])
        peds = peds + pvel * dt
        bounce = (peds < [-1.5, -3.5]) | (peds > [9.5, 3.5])
        pvel = np.where(bounce, -pvel, pvel)
    return np.stack(scans), np.stack(poses), np.asarray(vels, dtype=np.float64)
