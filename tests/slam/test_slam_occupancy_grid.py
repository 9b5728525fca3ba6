"""OccupancyGrid conventions, ROS value conversion and the ray-casting inverse sensor model."""

from __future__ import annotations

import numpy as np
import pytest

from semgraph.slam.occupancy_grid import OccupancyGrid, log_odds_to_prob, prob_to_log_odds
from semgraph.slam.scan_update import (
    InverseSensorModel,
    grid_for_scans,
    integrate_scan,
    integrate_scans,
    scan_endpoints,
)


def test_geometry_conventions_row_is_y_col_is_x():
    g = OccupancyGrid.empty(2.0, 1.0, 0.1, (-1.0, -0.5, 0.0))
    assert g.shape == (10, 20)
    # lower-left corner of cell (0, 0) is the origin; upper-right interior point is the last cell
    rc = g.world_to_cell([[-1.0, -0.5], [0.95, 0.45], [0.05, -0.45]])
    np.testing.assert_array_equal(rc, [[0, 0], [9, 19], [0, 10]])
    np.testing.assert_allclose(g.cell_to_world([[0, 0], [9, 19]]), [[-0.95, -0.45], [0.95, 0.45]])
    # round trip of cell centres
    cells = np.array([[r, c] for r in range(10) for c in range(20)])
    np.testing.assert_array_equal(g.world_to_cell(g.cell_to_world(cells)), cells)
    assert g.extent() == pytest.approx((-1.0, 1.0, -0.5, 0.5))
    np.testing.assert_array_equal(g.in_bounds([[0, 0], [10, 0], [-1, 3], [9, 19]]), [True, False, False, True])


def test_invalid_grids_raise():
    with pytest.raises(ValueError, match="yaw"):
        OccupancyGrid(np.zeros((2, 2)), 0.1, (0, 0, 0.3))
    with pytest.raises(ValueError, match="resolution"):
        OccupancyGrid(np.zeros((2, 2)), 0.0)
    with pytest.raises(ValueError, match="2-D"):
        OccupancyGrid(np.zeros(4), 0.1)
    with pytest.raises(ValueError, match="NaN"):
        OccupancyGrid(np.full((2, 2), np.nan), 0.1)


def test_probability_masks_and_ros_values():
    lo = np.array([[0.0, 3.0], [-2.0, 0.1]])
    g = OccupancyGrid(lo, 0.05)
    np.testing.assert_allclose(g.probabilities(), 1 / (1 + np.exp(-lo)))
    np.testing.assert_array_equal(g.unknown_mask(), [[True, False], [False, False]])
    np.testing.assert_array_equal(g.occupied_mask(), [[False, True], [False, False]])
    np.testing.assert_array_equal(g.free_mask(), [[False, False], [True, False]])
    ros = g.to_ros()
    assert ros.dtype == np.int8
    np.testing.assert_array_equal(ros, [[-1, 95], [12, 52]])
    back = OccupancyGrid.from_ros(ros, 0.05)
    np.testing.assert_array_equal(back.to_ros(), ros)
    np.testing.assert_array_equal(back.unknown_mask(), g.unknown_mask())
    # flat message data + width; 50 stays "observed"
    flat = OccupancyGrid.from_ros(np.array([50, -1, 0, 100]), 0.1, width=2)
    assert flat.shape == (2, 2)
    assert not flat.unknown_mask()[0, 0] and flat.unknown_mask()[0, 1]
    with pytest.raises(ValueError, match="row 0, col 1"):
        OccupancyGrid.from_ros(np.array([[0, 101]]), 0.1)
    with pytest.raises(ValueError, match="width"):
        OccupancyGrid.from_ros(np.array([0, 1, 2]), 0.1, width=2)


def test_log_odds_helpers():
    p = np.array([0.1, 0.5, 0.97])
    np.testing.assert_allclose(log_odds_to_prob(prob_to_log_odds(p)), p)
    with pytest.raises(ValueError):
        prob_to_log_odds(1.0)


def _box_scan(pose, half=2.0, n=360):
    """Exact ranges from ``pose`` to the walls of the square [-half, half]^2 (beam angles in the robot frame)."""
    angles = np.linspace(-np.pi, np.pi, n, endpoint=False)
    phi = pose[2] + angles
    c, s = np.cos(phi), np.sin(phi)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (half - pose[0]) / c, np.where(c < 0, (-half - pose[0]) / c, np.inf))
        ty = np.where(s > 0, (half - pose[1]) / s, np.where(s < 0, (-half - pose[1]) / s, np.inf))
    return np.minimum(tx, ty), angles


def test_single_beam_free_then_occupied():
    g = OccupancyGrid.empty(5.0, 1.0, 0.1, (0.0, 0.0, 0.0))
    model = InverseSensorModel(l_occ=0.9, l_free=-0.4, max_range=10.0, min_range=0.0)
    integrate_scan(g, (0.05, 0.55, 0.0), [3.0], [0.0], model)
    row = g.log_odds[5]
    hit = g.world_to_cell([[3.05, 0.55]])[0, 1]
    assert row[hit] == pytest.approx(0.9)
    # cells from the sensor to free_stop (1 cell) before the hit are free, once
    np.testing.assert_allclose(row[: hit - 1], -0.4)
    assert row[hit - 1] == 0.0 and np.all(row[hit + 1 :] == 0.0)
    assert np.all(np.delete(g.log_odds, 5, axis=0) == 0.0)
    # a no-return beam clears up to max_clear_range and marks nothing occupied
    g2 = OccupancyGrid.empty(5.0, 1.0, 0.1)
    integrate_scan(g2, (0.05, 0.55, 0.0), [np.inf], [0.0], InverseSensorModel(max_range=10.0, max_clear_range=2.0))
    assert g2.occupied_mask().sum() == 0
    assert g2.free_mask().sum() == 0  # one -0.4 update is P=0.40, not below free_thresh
    # the ray from x = 0.05 m clears to x = 2.05 m: cells 0..20 of row 5
    np.testing.assert_array_equal(np.argwhere(g2.log_odds < 0), [[5, c] for c in range(21)])


def test_clamping_and_repeated_scans():
    g = OccupancyGrid.empty(5.0, 1.0, 0.1)
    model = InverseSensorModel(max_range=10.0)
    for _ in range(20):
        integrate_scan(g, (0.05, 0.55, 0.0), [3.0], [0.0], model)
    assert g.log_odds.max() == pytest.approx(g.log_odds_max)
    assert g.log_odds.min() == pytest.approx(g.log_odds_min)


def test_box_room_map_is_recovered():
    """Scans of a 4 m square room from a few poses: the walls are occupied, the inside free."""
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 1.0], [-1.2, -0.8, 2.5], [0.5, -1.0, -0.7]])
    scans = [_box_scan(p) for p in poses]
    ranges = [s[0] for s in scans]
    angles = scans[0][1]
    model = InverseSensorModel(max_range=20.0)
    g = grid_for_scans(poses, ranges, angles, 0.05, model, margin=0.5)
    integrate_scans(g, poses, ranges, angles, model)
    occ = g.occupied_mask()
    # every occupied cell centre lies within 1.5 cells of a wall
    centres = g.cell_to_world(np.argwhere(occ))
    dist_to_wall = 2.0 - np.abs(centres).max(axis=1)
    assert np.all(np.abs(dist_to_wall) < 1.5 * g.resolution)
    # nearly every endpoint falls on an occupied cell
    ends = np.concatenate([scan_endpoints(p, r, angles) for p, r in zip(poses, ranges)])
    rc = g.world_to_cell(ends)
    ok = g.in_bounds(rc)
    assert occ[rc[ok, 0], rc[ok, 1]].mean() > 0.95
    # the room interior (0.3 m away from the walls) is free, outside unknown
    inner = np.argwhere(np.ones(g.shape, bool))
    xy = g.cell_to_world(inner)
    interior = np.abs(xy).max(axis=1) < 1.7
    outside = np.abs(xy).max(axis=1) > 2.2
    assert g.free_mask().reshape(-1)[interior].mean() > 0.95
    assert g.unknown_mask().reshape(-1)[outside].all()


def test_scan_validation():
    g = OccupancyGrid.empty(1.0, 1.0, 0.1)
    with pytest.raises(ValueError, match="same length"):
        integrate_scan(g, (0, 0, 0), [1.0, 2.0], [0.0])
    with pytest.raises(ValueError, match="pose"):
        integrate_scan(g, (0, 0), [1.0], [0.0])
    with pytest.raises(ValueError, match="l_free"):
        InverseSensorModel(l_free=0.1)
    with pytest.raises(ValueError, match="poses"):
        integrate_scans(g, [(0, 0, 0)], [], np.zeros(1))
