"""SE(2) helpers shared by every part of forte-gym (the one place frames are handled).

Conventions (docs/design.md, "Frames"): world frame x right, y up, yaw CCW from +x; robot frame x forward,
y left. A pose is a float array ``(x, y, yaw)`` in metres and radians; batched poses have
shape ``(..., 3)``. ``T_a_b`` denotes the pose of frame b expressed in frame a.
"""
from __future__ import annotations

import numpy as np


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap angle(s) to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def se2_compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose composition a (+) b: the pose b (given in frame a) expressed in a's parent frame."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    yaw = wrap_angle(a[..., 2] + b[..., 2])
    return np.stack([x, y, yaw], axis=-1)


def se2_inverse(a: np.ndarray) -> np.ndarray:
    """Inverse pose: if a = T_w_r then the result is T_r_w."""
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -(c * a[..., 0] + s * a[..., 1])
    y = -(-s * a[..., 0] + c * a[..., 1])
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def se2_relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose of frame b expressed in frame a, both given in the same parent frame: a^-1 (+) b."""
    return se2_compose(se2_inverse(a), b)


def transform_points(pose: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Map points (..., 2) given in the frame ``pose`` into the pose's parent frame."""
    pose = np.asarray(pose, dtype=np.float64)
    pts = np.asarray(pts, dtype=np.float64)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    c = np.asarray(c)[..., None]
    s = np.asarray(s)[..., None]
    x = pose[..., 0, None] + c * pts[..., 0] - s * pts[..., 1]
    y = pose[..., 1, None] + s * pts[..., 0] + c * pts[..., 1]
    return np.stack([x, y], axis=-1)


def inverse_transform_points(pose: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Map points (..., N, 2) given in the parent frame into the frame ``pose`` (..., 3)."""
    return transform_points(se2_inverse(pose), pts)


def rotate_vectors(yaw: np.ndarray | float, vec: np.ndarray) -> np.ndarray:
    """Rotate 2D vectors (..., 2) by yaw (radians, CCW)."""
    vec = np.asarray(vec, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * vec[..., 0] - s * vec[..., 1], s * vec[..., 0] + c * vec[..., 1]], axis=-1)


def constant_velocity_pose(pose: np.ndarray, v: float, omega: float, dt: float) -> np.ndarray:
    """Predict the pose after ``dt`` seconds of a unicycle at constant (v, omega) (exact arc)."""
    x, y, yaw = (float(p) for p in pose)
    if abs(omega) < 1e-9:
        return np.array([x + v * dt * np.cos(yaw), y + v * dt * np.sin(yaw), yaw])
    r = v / omega
    yaw2 = yaw + omega * dt
    return np.array([
        x + r * (np.sin(yaw2) - np.sin(yaw)),
        y - r * (np.cos(yaw2) - np.cos(yaw)),
        float(wrap_angle(yaw2)),
    ])
