"""Scene semantic grid: field-of-view masks, recursive Bayesian log-odds update, neighbourhood fill-in."""

from __future__ import annotations

import numpy as np
import pytest

from semgraph.properties.scene_grid import SceneGrid, SceneGridError

CLASSES = ["corridor", "office", "kitchen"]


def grid(**kw):
    return SceneGrid((100, 100), 0.1, (0.0, 0.0), CLASSES, **kw)


def test_view_mask_geometry():
    g = grid()
    m = g.view_mask((5.0, 5.0, 0.0))  # camera looking along +x
    rows, cols = np.nonzero(m)
    xy = g.cell_centres(rows, cols)
    d = np.hypot(xy[:, 0] - 5, xy[:, 1] - 5)
    ang = np.arctan2(xy[:, 1] - 5, xy[:, 0] - 5)
    assert d.min() >= 0.5 and d.max() <= 4.0
    assert np.abs(ang).max() <= np.deg2rad(35.0)
    # about the area of the annular sector: (70/360) * pi * (4^2 - 0.5^2) / 0.01 cells
    expected = 70 / 360 * np.pi * (16 - 0.25) / 0.01
    assert abs(m.sum() - expected) / expected < 0.05
    # looking along +y: all cells above the camera
    m2 = g.view_mask((5.0, 5.0, np.pi / 2))
    assert np.all(g.cell_centres(*np.nonzero(m2))[:, 1] > 5.0)
    # a wall 2 m ahead (laser ranges 2 m) hides the cells behind it
    angles = np.deg2rad(np.arange(-45, 45, 1.0))
    m3 = g.view_mask((5.0, 5.0, 0.0), scan=(np.full(angles.shape, 2.0), angles))
    d3 = np.hypot(*(g.cell_centres(*np.nonzero(m3)) - 5.0).T)
    assert d3.max() <= 2.06 and m3.sum() < m.sum() / 3
    # view partly outside the grid is clipped, fully outside is empty
    assert g.view_mask((0.2, 0.2, np.pi)).sum() == 0
    with pytest.raises(SceneGridError, match="pose"):
        g.view_mask((np.nan, 0, 0))


def test_bayes_update_matches_eq9():
    g = grid()
    p1 = np.array([0.6, 0.3, 0.1])
    p2 = np.array([0.7, 0.2, 0.1])
    mask = np.zeros(g.shape, bool)
    mask[10, 10] = True
    g.update_cells(mask, p1)
    g.update_cells(mask, p2)
    prior = 1 / 3
    # Eq. 9 of the camera-and-laser paper, applied twice
    def eq9(prev, obs):
        return 1.0 / (1.0 + (1 - obs) / obs * (1 - prev) / prev * prior / (1 - prior))

    binary = eq9(eq9(np.full(3, prior), p1), p2)
    np.testing.assert_allclose(g.probabilities()[10, 10], binary / binary.sum(), atol=1e-9)
    assert g.labels()[10, 10] == 0 and g.labels()[0, 0] == -1
    np.testing.assert_allclose(g.probabilities()[0, 0], np.full(3, 1 / 3))


def test_repeated_observations_converge_and_can_flip():
    g = grid(l_max=5.0)
    pose = (5.0, 5.0, 0.0)
    for _ in range(10):
        g.update(pose, [0.2, 0.7, 0.1])
    m = g.view_mask(pose)
    assert np.all(g.labels()[m] == 1) and g.confidence()[m].min() > 0.9
    for _ in range(15):
        g.update(pose, [0.8, 0.1, 0.1])  # clamped log-odds let the cell change its mind
    assert np.all(g.labels()[m] == 0)
    with pytest.raises(SceneGridError, match="sum to 1"):
        g.update(pose, [0.5, 0.5, 0.5])
    with pytest.raises(SceneGridError, match="3 finite"):
        g.update(pose, [0.5, 0.5])


def test_fill_in_propagates_from_confident_neighbours():
    g = SceneGrid((40, 40), 0.1, (0.0, 0.0), CLASSES)
    left = np.zeros(g.shape, bool)
    left[:, :15] = True
    right = np.zeros(g.shape, bool)
    right[:, 25:] = True
    for _ in range(3):
        g.update_cells(left, [0.8, 0.1, 0.1])
        g.update_cells(right, [0.1, 0.1, 0.8])
    weak = np.zeros(g.shape, bool)
    weak[:, 35:] = True
    g.update_cells(weak, [0.34, 0.33, 0.33])
    P, filled = g.fill_in(min_confidence=0.6, radius=2)
    lab = np.argmax(P, axis=-1)
    assert filled[:, 15:25].all()  # the unobserved gap is filled
    assert np.all(lab[:, 15:18] == 0) and np.all(lab[:, 22:25] == 2)
    assert not filled[:, :15].any()
    # the weakly observed cells were already confident kitchen (earlier updates), so untouched
    assert np.all(lab[:, 25:] == 2)
    # a mask limits which cells may be filled
    allowed = np.zeros(g.shape, bool)
    allowed[:, 15:20] = True
    _, f2 = g.fill_in(mask=allowed)
    assert f2[:, 15:20].all() and not f2[:, 20:25].any()


def test_from_occupancy_grid_geometry_and_bad_input():
    class FakeGrid:
        shape = (20, 30)
        resolution = 0.05
        origin = (-1.0, -2.0, 0.0)

    g = SceneGrid.from_occupancy_grid(FakeGrid(), CLASSES)
    assert g.shape == (20, 30) and g.origin == (-1.0, -2.0)
    np.testing.assert_allclose(g.cell_centres(np.array(0), np.array(0)), [-0.975, -1.975])
    with pytest.raises(SceneGridError, match="shape"):
        SceneGrid((0, 5), 0.1, (0, 0), CLASSES)
    with pytest.raises(SceneGridError, match="distinct"):
        SceneGrid((5, 5), 0.1, (0, 0), ["a", "a"])
    with pytest.raises(SceneGridError, match="prior"):
        SceneGrid((5, 5), 0.1, (0, 0), CLASSES, prior=[1.0, 0.0, 0.0])


def test_geometry_agrees_with_occupancy_grid():
    occ_mod = pytest.importorskip("semgraph.slam.occupancy_grid")
    occ = occ_mod.OccupancyGrid(np.zeros((30, 40)), 0.05, (-1.0, 2.0, 0.0))
    g = SceneGrid.from_occupancy_grid(occ, CLASSES)
    pts = np.array([[-0.99, 2.01], [0.73, 3.2]])
    np.testing.assert_array_equal(g.world_to_cell(pts), occ.world_to_cell(pts))
    rc = np.array([[3, 7], [29, 39]])
    np.testing.assert_allclose(g.cell_centres(rc[:, 0], rc[:, 1]), occ.cell_to_world(rc))
