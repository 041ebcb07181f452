"""Prediction metrics: IoU, SSIM, NMI per step."""
from __future__ import annotations

import numpy as np
import pytest

from forte_gym.metrics import MetricAccumulator, iou, nmi, per_step_metrics, ssim


@pytest.fixture
def maps(rng):
    return (rng.random((10, 64, 64)) > 0.9).astype(np.float32)


def test_identical_maps_iou_one_ssim_one_nmi_two(maps):
    r = per_step_metrics(maps, maps)
    np.testing.assert_allclose(r["iou"], 1.0)
    np.testing.assert_allclose(r["ssim"], 1.0)
    np.testing.assert_allclose(r["nmi"], 2.0)


def test_disjoint_maps_iou_zero():
    a = np.zeros((64, 64), np.float32)
    b = np.zeros((64, 64), np.float32)
    a[:32] = 1
    b[32:] = 1
    assert iou(a, b) == 0.0
    assert ssim(a, b) < 0.1


def test_iou_known_answer_and_threshold():
    g = np.zeros((64, 64))
    g[0, :4] = 1
    p = np.zeros((64, 64))
    p[0, 2:6] = 0.6
    assert iou(p, g) == pytest.approx(2 / 6)
    assert iou(p, g, threshold=0.7) == 0.0
    assert iou(np.zeros((64, 64)), np.zeros((64, 64))) == 1.0  # empty vs empty agree


def test_constant_maps_are_handled():
    z, o = np.zeros((64, 64)), np.ones((64, 64))
    assert nmi(z, z) == 2.0 and nmi(z, o) == 1.0
    assert np.isfinite(ssim(z, z)) and ssim(z, z) == pytest.approx(1.0)
    m = np.zeros((64, 64))
    m[10:20, 10:20] = 1
    assert nmi(z, m) == pytest.approx(1.0)  # one constant map: no shared information


def test_accumulator_means_over_windows(maps):
    acc = MetricAccumulator(tau=10)
    acc.update(maps, maps)
    acc.update(np.zeros_like(maps), maps)
    s = acc.summary()
    np.testing.assert_allclose(s["iou"]["mean"], 0.5)
    np.testing.assert_allclose(s["iou"]["std"], 0.5)
    assert s["iou"]["overall"] == pytest.approx(0.5) and acc.count == 2
    with pytest.raises(ValueError):
        per_step_metrics(maps[:3], maps)
    with pytest.raises(ValueError):
        MetricAccumulator().summary()
