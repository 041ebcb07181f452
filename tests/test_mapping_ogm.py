"""Scan -> OGM: known-answer geometry."""
from __future__ import annotations

import numpy as np
import pytest

from forte_gym.data.synthetic import cast_scan
from forte_gym.mapping import (
    DEFAULT_GRID,
    default_angles,
    points_to_ogm,
    scan_to_points,
    scans_to_ogm,
)


def test_default_angles_are_the_dataset_convention():
    a = default_angles(1080)
    assert a.shape == (1080,)
    assert a[0] == pytest.approx(np.deg2rad(-135)) and a[-1] == pytest.approx(np.deg2rad(135))


@pytest.mark.parametrize("x, y, cell", [(0.05, 0.0, (0, 32)), (1.234, -0.55, (12, 26)), (6.35, 3.15, (63, 63)),
                                        (0.0, -3.2, (0, 0)), (2.0, 1.0, (20, 42))])
def test_point_lands_in_expected_cell(x, y, cell):
    g = points_to_ogm(np.array([[[x, y]]]))[0]
    assert g.sum() == 1 and g[cell] == 1


def test_points_outside_grid_and_nan_are_dropped():
    pts = np.array([[[-0.01, 0.0], [6.4, 0.0], [1.0, 3.2], [np.nan, np.nan], [1.0, -3.21]]])
    assert points_to_ogm(pts).sum() == 0


def test_single_beam_endpoint_cell():
    # one beam straight ahead (angle 0) of range 2.05 m -> cell (20, 32)
    scan = np.full(1081, 20.0)  # odd count so the middle beam is exactly at 0 rad
    scan[540] = 2.05
    assert default_angles(1081)[540] == pytest.approx(0.0, abs=1e-12)
    g = scans_to_ogm(scan)
    assert g.shape == (64, 64) and g.sum() == 1 and g[20, 32] == 1


def test_wall_at_two_metres_gives_two_metre_beam_and_a_row_of_cells():
    wall = np.array([[2.0, -5.0, 2.0, 5.0]])  # x = 2 m in the robot frame (robot at origin, yaw 0)
    scan = cast_scan(np.zeros(3), segments=wall)
    ang = default_angles(1080)
    front = np.abs(ang) < np.deg2rad(0.2)
    np.testing.assert_allclose(scan[front], 2.0 / np.cos(ang[front]), rtol=1e-5)
    g = scans_to_ogm(scan[None])[0]
    occupied = np.argwhere(g > 0)
    assert set(occupied[:, 0]) <= {19, 20}  # x = 2.0 exactly sits on the row boundary (float round-off)
    assert set(range(0, 64)) == set(occupied[:, 1])  # the wall spans every column


def test_no_return_invalid_and_batch_shapes():
    scans = np.full((3, 1080), 20.0, dtype=np.float32)
    scans[1, 100] = np.nan
    scans[1, 200] = np.inf
    scans[1, 300] = 0.0
    scans[2, 540] = 1.0
    pts = scan_to_points(scans)
    assert pts.shape == (3, 1080, 2)
    assert np.isnan(pts[0]).all() and np.isnan(pts[1]).all()
    g = scans_to_ogm(scans)
    assert g.shape == (3, 64, 64) and g.dtype == np.float32
    assert g[0].sum() == 0 and g[1].sum() == 0 and g[2].sum() == 1
    assert set(np.unique(g)) <= {0.0, 1.0}


def test_custom_angles():
    ang = np.array([0.0, np.pi / 2])
    pts = scan_to_points(np.array([[1.0, 2.0]]), angles=ang)
    np.testing.assert_allclose(pts[0], [[1.0, 0.0], [0.0, 2.0]], atol=1e-12)
    with pytest.raises(ValueError):
        scan_to_points(np.ones((1, 3)), angles=ang)


def test_grid_spec_robot_cell():
    assert tuple(DEFAULT_GRID.robot_cell) == (0, 32)
