"""Frames and scan alignment (paper Sec. IV-A)."""
from __future__ import annotations

import numpy as np
import pytest

from forte_gym.data.synthetic import cast_scan, synthetic_episode
from forte_gym.geometry import constant_velocity_pose
from forte_gym.mapping import (
    align_scans,
    align_scans_multi,
    forte_prediction_frame,
    prepare_scope_inputs,
    scope_prediction_frames,
)
from forte_gym.prediction.base import History

WALLS = np.array([[3.0, -4.0, 3.0, 4.0], [-1.0, 1.5, 8.0, 1.5]])


def test_static_wall_from_two_poses_lands_in_same_cells():
    poses = np.array([[0.0, 0.0, 0.0], [0.8, -0.3, 0.35]])
    scans = np.stack([cast_scan(p, WALLS) for p in poses])
    frame = np.array([0.4, -0.1, 0.1])
    g = align_scans(scans, poses, frame)
    a, b = g[0] > 0, g[1] > 0
    assert a.sum() > 40 and b.sum() > 40
    both = a & b
    # cells seen from both poses coincide (up to the cell quantization at the border of a line)
    assert both.sum() / min(a.sum(), b.sum()) > 0.6
    # every occupied cell of one is within one cell of the other
    from scipy.ndimage import binary_dilation

    assert (a & ~binary_dilation(b, iterations=1)).sum() <= 0.1 * a.sum()
    assert (b & ~binary_dilation(a, iterations=1)).sum() <= 0.1 * b.sum()


def test_unaligned_scans_differ_but_aligned_coincide():
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    scans = np.stack([cast_scan(p, WALLS) for p in poses])
    own = align_scans(scans[1:], np.zeros((1, 3)), np.zeros(3))[0]  # as if not moved
    aligned = align_scans(scans[1:], poses[1:], poses[0])[0]
    ref = align_scans(scans[:1], poses[:1], poses[0])[0]
    assert (aligned * ref).sum() > 3 * (own * ref).sum()


def test_forte_frame_is_constant_velocity_step():
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 0.3]])
    vels = np.array([[0.1, 0.0], [0.5, 0.4]])
    f = forte_prediction_frame(poses, vels, dt=0.1)
    np.testing.assert_allclose(f, constant_velocity_pose(poses[-1], 0.5, 0.4, 0.1), atol=1e-12)
    f0 = forte_prediction_frame(poses, np.array([[0, 0], [0.5, 0.0]]), dt=0.1)
    np.testing.assert_allclose(f0, [1.0 + 0.05 * np.cos(0.3), 2.0 + 0.05 * np.sin(0.3), 0.3], atol=1e-12)


def test_scope_frame_k10_of_a_turning_robot_is_the_reference_straight_line():
    """TempleRAIL's origin_pose_prediction: x + v*0.1*T*cos(theta), y + v*0.1*T*sin(theta),
    theta + omega*0.1*T. Pose (0.5, -0.2, 1.0), v 0.45 m/s, omega 0.7 rad/s, T = 10:
    (0.5 + 0.45 cos 1, -0.2 + 0.45 sin 1, 1.7) = (0.743136, 0.178662, 1.7); the exact arc would
    end at x = 0.5 + (0.45 / 0.7)(sin 1.7 - sin 1) = 0.596553, 0.15 m away."""
    poses = np.array([[0.0, 0.0, 0.0], [0.5, -0.2, 1.0]])
    vels = np.array([[0.1, 0.0], [0.45, 0.7]])
    fr = scope_prediction_frames(poses, vels, tau=10, dt=0.1)
    assert fr.shape == (10, 3)
    np.testing.assert_allclose(fr[9], [0.743136, 0.178662, 1.7], atol=1e-6)
    np.testing.assert_allclose(fr[:, 2], 1.0 + 0.07 * np.arange(1, 11), atol=1e-12)
    assert abs(constant_velocity_pose(poses[-1], 0.45, 0.7, 1.0)[0] - 0.596553) < 1e-6  # FORTE's arc
    np.testing.assert_allclose(forte_prediction_frame(poses, vels)[:2], constant_velocity_pose(poses[-1], 0.45, 0.7, 0.1)[:2])


@pytest.mark.parametrize("omega", [0.0, -1.2])
def test_scope_frames_lie_on_the_current_heading(omega):
    poses = np.array([[0.5, -0.2, 1.0]])
    fr = scope_prediction_frames(poses, np.array([[0.45, omega]]), tau=10, dt=0.1)
    d = fr[:, :2] - poses[0, :2]
    np.testing.assert_allclose(d[:, 1] * np.cos(1.0) - d[:, 0] * np.sin(1.0), 0.0, atol=1e-12)  # no lateral offset
    np.testing.assert_allclose(np.hypot(d[:, 0], d[:, 1]), 0.045 * np.arange(1, 11), atol=1e-12)
    if omega == 0.0:
        np.testing.assert_allclose(fr[0], forte_prediction_frame(poses, np.array([[0.45, 0.0]])), atol=1e-12)


def test_scope_alignment_matches_per_frame_alignment():
    scans, poses, vels = synthetic_episode(np.random.default_rng(3), 10)
    h = History(scans, poses, vels)
    aligned, frames = prepare_scope_inputs(h)
    assert aligned.shape == (10, 10, 64, 64) and aligned.dtype == np.float32 and frames.shape == (10, 3)
    for k in (0, 4, 9):
        np.testing.assert_array_equal(aligned[k], align_scans(scans, poses, frames[k]))
    np.testing.assert_array_equal(align_scans_multi(scans, poses, frames[:2]), aligned[:2])
