"""Grid transform (paper Sec. IV-C)."""
from __future__ import annotations

import numpy as np
import pytest

from forte_gym.geometry import se2_compose
from forte_gym.mapping import transform_grids


@pytest.fixture
def probs(rng):
    return rng.random((10, 64, 64), dtype=np.float32)


@pytest.mark.parametrize("frame", [np.zeros(3), np.array([3.0, -2.0, 1.2])])
def test_identity_pose_is_identity(probs, frame):
    out = transform_grids(probs, frame, frame)
    assert out.shape == (10, 64, 64) and out.dtype == np.float32
    np.testing.assert_allclose(out, probs, atol=1e-5)
    binary = (probs > 0.5).astype(np.float32)
    np.testing.assert_array_equal(transform_grids(binary, frame, frame), binary)


def test_translation_by_one_cell_shifts_by_one_cell(probs):
    b = (probs > 0.7).astype(np.float32)
    fwd = transform_grids(b, np.zeros(3), np.array([0.1, 0.0, 0.0]))  # dst 1 cell ahead
    np.testing.assert_array_equal(fwd[:, :-1], b[:, 1:])
    assert (fwd[:, -1] == 0).all()  # no overlap -> 0
    left = transform_grids(b, np.zeros(3), np.array([0.0, 0.1, 0.0]))  # dst 1 cell to the left
    np.testing.assert_array_equal(left[:, :, :-1], b[:, :, 1:])
    assert (left[:, :, -1] == 0).all()
    # in a rotated world frame the same relative shift gives the same result
    base = np.array([2.0, 1.0, 0.8])
    rot = transform_grids(b, base, se2_compose(base, np.array([0.1, 0.0, 0.0])))
    np.testing.assert_array_equal(rot, fwd)


def test_bilinear_in_logit_space():
    g = np.full((1, 64, 64), 0.5, dtype=np.float32)
    g[0, :, 40] = 0.9
    out = transform_grids(g, np.zeros(3), np.array([0.0, 0.05, 0.0]))  # half a cell to the left
    logit = np.log(0.9 / 0.1)
    assert out[0, 10, 39] == pytest.approx(1 / (1 + np.exp(-logit / 2)), abs=1e-5)  # 0.75, not 0.7
    assert out[0, 10, 20] == pytest.approx(0.5, abs=1e-6)


def test_outside_overlap_is_zero_and_rotation_round_trip(probs):
    src, dst = np.zeros(3), np.array([0.5, 0.3, 0.4])
    out = transform_grids(probs, src, dst)
    back = transform_grids(out, dst, src)
    assert (out == 0).sum() > 100  # part of the destination grid is not covered by the source
    # interior cells that survive both resamplings stay close (bilinear smoothing only)
    valid = back > 0
    assert valid.sum() > 0.4 * back.size
    assert np.median(np.abs(back - probs)[valid]) < 0.25
    far = transform_grids(probs, src, np.array([20.0, 0.0, 0.0]))
    assert (far == 0).all()


def test_per_step_frames_equal_shared_when_equal(probs):
    f = np.array([0.2, -0.1, 0.3])
    np.testing.assert_array_equal(transform_grids(probs, np.tile(f, (10, 1)), np.zeros(3)),
                                  transform_grids(probs, f, np.zeros(3)))
    steps = np.stack([np.array([0.1 * k, 0.0, 0.0]) for k in range(10)])
    out = transform_grids((probs > 0.5).astype(np.float32), steps, np.zeros(3))
    for k in range(10):  # a grid k cells ahead appears shifted k cells back
        np.testing.assert_array_equal(out[k, k:], (probs[k, : 64 - k] > 0.5))
    with pytest.raises(ValueError):
        transform_grids(probs, np.zeros((3, 3)), np.zeros(3))
    assert transform_grids(probs[0], f, f).shape == (64, 64)


def test_a_stack_of_sample_sequences_is_each_sequence_resampled(rng):
    """(N, K, H, W) samples sharing K per-step frames: each of the N sequences comes out as the
    (K, H, W) call gives it, and a one-cell shift moves every sample by one cell."""
    samples = rng.random((3, 4, 64, 64), dtype=np.float32)
    frames = np.stack([np.array([0.3 * k, -0.2, 0.1 * k]) for k in range(4)])
    dst = np.array([0.4, 0.1, -0.3])
    out = transform_grids(samples, frames, dst)
    assert out.shape == (3, 4, 64, 64) and out.dtype == np.float32
    for j in range(3):
        np.testing.assert_array_equal(out[j], transform_grids(samples[j], frames, dst))
    b = (samples > 0.7).astype(np.float32)
    fwd = transform_grids(b, np.zeros(3), np.array([0.1, 0.0, 0.0]))
    np.testing.assert_array_equal(fwd[:, :, :-1], b[:, :, 1:])
