"""Scan alignment to prediction frames (paper Sec. IV-A).

FORTE estimates only the one-step-ahead frame F^_{t+1} from the last pose and velocity with
a constant-velocity (unicycle, exact arc) model and expresses every past scan in it.
SCOPE-style methods estimate every future frame F^_{t+k}, k = 1..tau, and align the past
scans to each of them; for them the frames follow TempleRAIL's published code
(``LocalMap.origin_pose_prediction``): a straight line along the current heading,
x + v k dt cos(theta), y + v k dt sin(theta), theta + omega k dt (:func:`straight_line_poses`),
not the arc. Poses are world/odometry (x, y, yaw); scans are ranges in m.
"""
from __future__ import annotations

import numpy as np

from forte_gym.geometry import se2_relative, transform_points, wrap_angle
from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.mapping.ogm import MAX_RANGE, points_to_ogm, scan_to_points
from forte_gym.spec import CONTROL_DT


def constant_velocity_poses(pose: np.ndarray, v: float, omega: float, times: np.ndarray) -> np.ndarray:
    """Vectorized constant-velocity unicycle prediction: poses (K, 3) after each time in ``times`` (s)."""
    x, y, yaw = (float(p) for p in np.asarray(pose, dtype=np.float64))
    t = np.asarray(times, dtype=np.float64)
    if abs(omega) < 1e-9:
        return np.stack(
            [x + v * t * np.cos(yaw), y + v * t * np.sin(yaw), np.full_like(t, wrap_angle(yaw))], -1
        )
    r = v / omega
    yaw2 = yaw + omega * t
    return np.stack(
        [x + r * (np.sin(yaw2) - np.sin(yaw)), y - r * (np.cos(yaw2) - np.cos(yaw)), wrap_angle(yaw2)],
        -1,
    )


def straight_line_poses(pose: np.ndarray, v: float, omega: float, times: np.ndarray) -> np.ndarray:
    """SCOPE's constant-velocity frames (TempleRAIL ``origin_pose_prediction``): poses (K, 3) after
    each time in ``times`` (s), moved v t along the current heading and turned omega t:
    (x + v t cos(yaw), y + v t sin(yaw), yaw + omega t) (yaw wrapped to [-pi, pi))."""
    x, y, yaw = (float(p) for p in np.asarray(pose, dtype=np.float64))
    t = np.asarray(times, dtype=np.float64)
    return np.stack([x + v * t * np.cos(yaw), y + v * t * np.sin(yaw), wrap_angle(yaw + omega * t)], -1)


def forte_prediction_frame(poses: np.ndarray, velocities: np.ndarray, dt: float = CONTROL_DT) -> np.ndarray:
    """World pose (3,) of F^_{t+1}: the last pose advanced dt s at the last measured (v, omega)."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    vel = np.asarray(velocities, dtype=np.float64).reshape(-1, 2)
    return constant_velocity_poses(poses[-1], vel[-1, 0], vel[-1, 1], np.array([dt]))[0]


def scope_prediction_frames(
    poses: np.ndarray, velocities: np.ndarray, tau: int = 10, dt: float = CONTROL_DT
) -> np.ndarray:
    """World poses (tau, 3) of F^_{t+k}, k = 1..tau, from the last pose/velocity, as SCOPE's
    published code predicts them: a straight line along the last heading (:func:`straight_line_poses`)."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    vel = np.asarray(velocities, dtype=np.float64).reshape(-1, 2)
    return straight_line_poses(poses[-1], vel[-1, 0], vel[-1, 1], dt * np.arange(1, tau + 1))


def align_points(points: np.ndarray, poses: np.ndarray, frame_pose: np.ndarray) -> np.ndarray:
    """Robot-frame points (T, n, 2) observed at world poses (T, 3) -> points in ``frame_pose``.

    ``frame_pose`` may be (3,) or batched (K, 1, 3)-broadcastable against poses, e.g. (K, 1, 3)
    for K target frames, giving (K, T, n, 2). NaN points stay NaN.
    """
    rel = se2_relative(np.asarray(frame_pose, dtype=np.float64), np.asarray(poses, dtype=np.float64))
    return transform_points(rel, points)


def align_scans(
    scans: np.ndarray,
    poses: np.ndarray,
    frame_pose: np.ndarray,
    grid: GridSpec = DEFAULT_GRID,
    angles: np.ndarray | None = None,
    max_range: float = MAX_RANGE,
) -> np.ndarray:
    """Binary OGMs (T, H, W) float32 of each scan's endpoints expressed in ``frame_pose`` (world (3,))."""
    pts = scan_to_points(np.asarray(scans).reshape(-1, np.shape(scans)[-1]), angles, max_range)
    return points_to_ogm(align_points(pts, np.asarray(poses).reshape(-1, 3), frame_pose), grid)


def align_scans_multi(
    scans: np.ndarray,
    poses: np.ndarray,
    frame_poses: np.ndarray,
    grid: GridSpec = DEFAULT_GRID,
    angles: np.ndarray | None = None,
    max_range: float = MAX_RANGE,
) -> np.ndarray:
    """SCOPE-style alignment: scans (T, n) at poses (T, 3) into each of K frames (K, 3) -> (K, T, H, W)."""
    pts = scan_to_points(np.asarray(scans).reshape(-1, np.shape(scans)[-1]), angles, max_range)
    frames = np.asarray(frame_poses, dtype=np.float64).reshape(-1, 1, 3)
    return points_to_ogm(align_points(pts[None], np.asarray(poses).reshape(1, -1, 3), frames), grid)
