"""SubmapGrid (occupancy grid composed from keyframe submaps) against brute-force ray casting."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from semgraph.slam.occupancy_grid import OccupancyGrid
from semgraph.slam.scan_update import _OBSERVED_ZERO, InverseSensorModel, integrate_scan
from semgraph.slam.submaps import SubmapGrid

MODEL = InverseSensorModel(max_range=6.0)
ANGLES = np.linspace(-np.pi, np.pi, 90, endpoint=False)


def _template():
    return OccupancyGrid.empty(30.0, 30.0, 0.1, (-15.0, -15.0, 0.0))


def _box_ranges(pose, half=(4.03, 2.47)):
    """Ranges of a 360-degree scan from ``pose`` inside the axis-aligned box ``|x| < 4.03, |y| < 2.47``
    (walls off the cell lattice; no-return beyond the model's max range)."""
    phi = pose[2] + ANGLES
    c, s = np.cos(phi), np.sin(phi)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (half[0] - pose[0]) / c, (-half[0] - pose[0]) / c)
        ty = np.where(s > 0, (half[1] - pose[1]) / s, (-half[1] - pose[1]) / s)
    r = np.minimum(np.abs(tx), np.abs(ty))
    return np.minimum(r, MODEL.max_range)


def _path(n=25):
    t = np.linspace(0.0, 1.0, n)
    return np.stack([-3.0 + 6.0 * t, 0.8 * np.sin(3 * t), 0.5 * t], axis=1)


def _brute_force(poses, scans, k):
    """The submap semantics by brute force: every block of ``k`` scans ray-cast sequentially into a
    fresh global grid at ``poses``; the blocks' log-odds summed, then clamped; unknown = seen by none."""
    total = np.zeros(_template().shape)
    seen = np.zeros(total.shape, dtype=bool)
    keys = sorted(scans)
    for b in range(0, len(keys), k):
        g = _template()
        for key in keys[b:b + k]:
            integrate_scan(g, poses[key], scans[key], ANGLES, MODEL)
        total += g.log_odds
        seen |= g.log_odds != 0.0
    out = np.clip(total, -2.0, 3.5)
    out[~seen] = 0.0
    out[seen & (out == 0.0)] = _OBSERVED_ZERO
    return out


def _classes(lo):
    return np.where(lo == 0.0, 0, np.where(lo < -1.4, 1, np.where(lo > 0.62, 2, 3)))


def _mapped(k=5):
    path = _path()
    poses = {i: p for i, p in enumerate(path)}
    scans = {i: _box_ranges(p) for i, p in poses.items()}
    sg = SubmapGrid(_template(), keyframes_per_submap=k)
    for i in sorted(poses):
        sg.add_scan(i, poses[i], scans[i], ANGLES, MODEL)
    return sg, poses, scans


def test_unmoved_poses_compose_to_the_brute_force_grid():
    sg, poses, scans = _mapped()
    grid = sg.compose(poses)
    assert len(sg.submaps) == 5
    np.testing.assert_array_equal(grid.log_odds, _brute_force(poses, scans, 5))
    assert sg.n_rebuilds == 0


def test_rigid_motion_re_places_submaps_without_ray_casting():
    sg, poses, scans = _mapped()
    sg.compose(poses)
    # every pose moved by the same rigid transform (rotation about (1, 0.5) plus a shift)
    th = 0.3
    c, s = np.cos(th), np.sin(th)
    moved = {}
    for k, p in poses.items():
        x, y = p[0] - 1.0, p[1] - 0.5
        moved[k] = np.array([1.0 + c * x - s * y + 0.37, 0.5 + s * x + c * y - 0.21, p[2] + th])
    grid = sg.compose(moved)
    assert sg.n_rebuilds == 0  # nothing bent inside a submap
    got, want = _classes(grid.log_odds), _classes(_brute_force(moved, scans, 5))
    # nearest-neighbour resampling vs. ray casting at the moved poses: free space agrees up to boundary
    # cells, every wall cell lies within one cell (diagonal) of a wall cell of the other map
    free_got, free_want = got == 1, want == 1
    assert (free_got & free_want).sum() / (free_got | free_want).sum() > 0.98
    walls_got, walls_want = np.argwhere(got == 2), np.argwhere(want == 2)
    assert len(walls_got) > 200 and len(walls_want) > 200
    assert cKDTree(walls_want).query(walls_got)[0].max() <= 1.5
    assert cKDTree(walls_got).query(walls_want)[0].max() <= 1.5


def test_a_bent_submap_is_re_ray_cast_at_the_current_poses():
    sg, poses, scans = _mapped()
    sg.compose(poses)
    bent = dict(poses)
    bent[7] = poses[7] + np.array([0.0, 0.4, 0.0])  # keyframe 7 (second submap) moves alone
    grid = sg.compose(bent)
    assert sg.n_rebuilds == 1
    want = _brute_force(bent, scans, 5)  # (the running sum subtracted the old submap: rounding only)
    np.testing.assert_array_equal(grid.log_odds == 0.0, want == 0.0)
    np.testing.assert_allclose(grid.log_odds, want, rtol=0, atol=1e-12)


def test_grid_is_read_in_place_and_only_changed_submaps_are_placed():
    sg, poses, scans = _mapped()
    g1 = sg.compose(poses)
    n = sg.n_placements
    g2 = sg.compose(poses)
    assert g2 is g1 and sg.n_placements == n  # nothing changed: nothing re-placed
    shifted = {k: p + (np.array([0.5, 0.0, 0.0]) if k >= 20 else 0.0) for k, p in poses.items()}
    sg.compose(shifted)
    assert sg.n_placements == n + 1  # only the last submap (keys 20..24) moved


def test_bad_settings_are_rejected():
    with pytest.raises(ValueError, match="keyframes_per_submap"):
        SubmapGrid(_template(), keyframes_per_submap=0)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 24), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.3, 0.3)),
                min_size=1, max_size=4))
def test_moving_poses_and_back_restores_the_grid(moves):
    """Whatever poses the grid was composed at in between, composing at the original poses again gives
    the original grid (the running sum's bookkeeping subtracts exactly what it added)."""
    sg, poses, scans = _mapped(k=4)
    before = sg.compose(poses).log_odds.copy()
    cur = dict(poses)
    for key, dx, dy, dth in moves:
        cur = dict(cur)
        cur[key] = cur[key] + np.array([dx, dy, dth])
        sg.compose(cur)
    after = sg.compose(poses).log_odds
    np.testing.assert_array_equal(after == 0.0, before == 0.0)
    np.testing.assert_allclose(after, before, atol=1e-9)


def test_budgeted_composition_works_off_the_backlog_newest_first_and_ends_equal():
    """compose(max_updates=1): one submap re-placed / re-ray-cast per call, the newest first,
    ``pending`` until the backlog is gone; then the grid equals a full composition of another
    SubmapGrid built from the same scans (an independent copy, composed in one call)."""
    sg, poses, scans = _mapped()
    sg.compose(poses)
    moved = {k: p + np.array([0.3, -0.2, 0.0]) for k, p in poses.items()}  # every submap moves
    bent = dict(moved)
    bent[7] = moved[7] + np.array([0.0, 0.4, 0.0])  # and the second one bends
    placed_before = [sub.placed_pose.copy() for sub in sg.submaps]
    n_rebuilds, n_placed = sg.n_rebuilds, sg.n_placements
    sg.compose(bent, max_updates=1)  # the bent submap is re-ray-cast first; nothing placed yet
    assert sg.pending and sg.n_rebuilds == n_rebuilds + 1 and sg.n_placements == n_placed
    sg.compose(bent, max_updates=1)
    changed = [i for i, sub in enumerate(sg.submaps) if not np.array_equal(sub.placed_pose, placed_before[i])]
    assert changed == [len(sg.submaps) - 1]  # then the newest submap
    calls = 2
    while sg.pending:
        sg.compose(bent, max_updates=1)
        calls += 1
        assert calls < 20
    assert calls >= len(sg.submaps)  # 5 placements + 1 re-ray-cast, one per call
    ref, _, _ = _mapped()
    ref.compose(poses)
    want = ref.compose(bent).log_odds
    np.testing.assert_array_equal(sg.grid.log_odds == 0.0, want == 0.0)
    np.testing.assert_allclose(sg.grid.log_odds, want, rtol=0, atol=1e-12)
    assert sg.compose(bent, max_updates=0) is sg.grid  # a zero budget changes nothing
