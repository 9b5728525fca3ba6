"""Placeholders on frontiers: placement, associated space, doorway probability, refresh and promotion."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.topology.grid import GridView
from semgraph.topology.placeholders import (
    PlaceholderParams,
    associated_space,
    frontier_mask,
    refresh_placeholders,
    visible_free_cells,
)
from semgraph.topology.places import PlaceTracker

RES = 0.05


def door_to_unknown():
    """Known room x in [0, 5) m (walls around), a 0.9 m door at y = 5 m in the wall x = 4.9-5.1 m,
    everything beyond x = 5.1 m unknown."""
    free = np.zeros((200, 200), bool)
    occ = np.zeros_like(free)
    free[:, :102] = True
    occ[:2, :102] = occ[-2:, :102] = True
    occ[:, :2] = True
    occ[:91, 98:102] = True
    occ[109:, 98:102] = True
    free &= ~occ
    return GridView(free, occ, RES, (0.0, 0.0))


def open_frontier():
    """Known free x in [0, 3) m with walls at the bottom, top and left; unknown for x >= 3 m."""
    free = np.zeros((200, 200), bool)
    occ = np.zeros_like(free)
    free[:, :60] = True
    occ[:2, :60] = occ[-2:, :60] = True
    occ[:, :2] = True
    free &= ~occ
    return GridView(free, occ, RES, (0.0, 0.0))


def build(poses):
    tr = PlaceTracker(spacing=1.0)
    tr.observe_trajectory(sorted(poses), poses)
    return tr


def test_frontier_mask():
    v = open_frontier()
    f = frontier_mask(v)
    cols = np.unique(np.nonzero(f)[1])
    assert cols.tolist() == [59]


def test_placeholder_in_door_has_high_doorway_probability():
    v = door_to_unknown()
    poses = {0: np.array([1.0, 5.0, 0]), 1: np.array([2.5, 5.0, 0]), 2: np.array([4.0, 5.0, 0])}
    tr = build(poses)
    added, removed = refresh_placeholders(tr.tmap, poses, v)
    assert removed == [] and len(added) == 1
    ph = tr.tmap.placeholder(added[0])
    xy = tr.tmap.position(ph.id, poses)
    assert abs(xy[0] - 5.075) < 0.05 and abs(xy[1] - 5.0) < 0.5
    assert ph.source_place == tr.tmap.places()[-1].id       # anchored to the nearest place, at x = 4
    assert ph.doorway_probability > 0.8
    assert tr.tmap.graph.edges[ph.source_place, ph.id]["kind"] == "frontier"


def test_open_frontier_placeholders_spacing_and_space():
    v = open_frontier()
    poses = {0: np.array([1.0, 5.0, 0]), 1: np.array([2.0, 5.0, 0])}
    tr = build(poses)
    p = PlaceholderParams(max_distance=3.0, spacing=1.0)
    added, _ = refresh_placeholders(tr.tmap, poses, v, p)
    xy = np.array([tr.tmap.position(i, poses) for i in added])
    # The frontier is the line x = 2.975 m; within 3 m of the place at (2, 5): y in ~[2.2, 7.8].
    assert 4 <= len(added) <= 7
    assert np.allclose(xy[:, 0], 2.975, atol=0.03)
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.eye(len(xy)) * 9
    assert d.min() >= 1.0
    phs = [tr.tmap.placeholder(i) for i in added]
    assert all(ph.doorway_probability < 0.1 for ph in phs)
    # Placeholders far from the places see more unassigned free space.
    far = max(phs, key=lambda ph: abs(tr.tmap.position(ph.id, poses)[1] - 5.0))
    near = min(phs, key=lambda ph: abs(tr.tmap.position(ph.id, poses)[1] - 5.0))
    assert far.associated_space > near.associated_space >= 0.0
    # Refresh once the unknown part is explored: all placeholders disappear.
    known = GridView(~v.occupied, v.occupied, RES, (0, 0))
    added2, removed2 = refresh_placeholders(tr.tmap, poses, known, p)
    assert added2 == [] and sorted(removed2) == sorted(added)
    # A refresh with the same grid adds nothing new.
    refresh_placeholders(tr.tmap, poses, v, p)
    n = len(tr.tmap.placeholders())
    again, _ = refresh_placeholders(tr.tmap, poses, v, p)
    assert again == [] and len(tr.tmap.placeholders()) == n


def test_placeholders_added_later_keep_their_spacing_and_cover_the_frontier():
    """The greedy choice against an independent check: after the robot moves on, every new placeholder
    is >= spacing from every other one (old and new), and every frontier cell within reach of a place
    (and not too close to it) lies within spacing of some placeholder."""
    v = open_frontier()
    p = PlaceholderParams(max_distance=3.0, spacing=1.0)
    poses = {0: np.array([1.0, 5.0, 0]), 1: np.array([2.0, 5.0, 0])}
    tr = build(poses)
    first, _ = refresh_placeholders(tr.tmap, poses, v, p)
    poses = poses | {2: np.array([2.0, 6.0, 0]), 3: np.array([2.0, 7.0, 0]), 4: np.array([2.0, 8.0, 0])}
    tr.observe_trajectory([2, 3, 4], poses)
    added, removed = refresh_placeholders(tr.tmap, poses, v, p)
    assert added and not removed
    xy = {ph.id: tr.tmap.position(ph.id, poses) for ph in tr.tmap.placeholders()}
    for i in added:
        others = [xy[j] for j in xy if j != i]
        assert min(np.hypot(*(np.array(others) - xy[i]).T)) >= p.spacing
    frontier = v.cell_to_world(np.argwhere(frontier_mask(v, p.min_unknown_area, p.min_frontier_length)))
    places = tr.tmap.place_positions(poses)[1]
    d_place = np.linalg.norm(frontier[:, None] - places[None], axis=2).min(axis=1)
    reach = frontier[(d_place <= p.max_distance) & (d_place >= p.min_place_distance)]
    d_ph = np.linalg.norm(reach[:, None] - np.array(list(xy.values()))[None], axis=2).min(axis=1)
    assert len(reach) and d_ph.max() < p.spacing + 1e-9


def test_associated_space_counts_visible_unassigned_free_cells():
    free = np.ones((100, 100), bool)
    occ = np.zeros_like(free)
    v = GridView(free, occ, 0.1, (0.0, 0.0))
    # Everything within 2 m is visible: pi * 2^2 m^2, minus nothing (no places).
    a = associated_space(v, [5.0, 5.0], np.zeros((0, 2)), view_radius=2.0, assign_radius=1.0)
    assert a == pytest.approx(np.pi * 4, rel=0.05)
    # A place at the centre claims the disc of radius 1 m.
    b = associated_space(v, [5.0, 5.0], np.array([[5.0, 5.0]]), view_radius=2.0, assign_radius=1.0)
    assert b == pytest.approx(np.pi * 3, rel=0.06)
    # A wall hides the cells behind it.
    occ2 = np.zeros_like(free)
    occ2[:, 60] = True
    v2 = GridView(free & ~occ2, occ2, 0.1, (0.0, 0.0))
    cells = visible_free_cells(v2, [5.0, 5.0], 3.0)
    assert cells[:, 1].max() < 60


def test_visiting_a_placeholder_promotes_it():
    v = door_to_unknown()
    poses = {0: np.array([1.0, 5.0, 0]), 1: np.array([2.5, 5.0, 0]), 2: np.array([4.0, 5.0, 0])}
    tr = build(poses)
    (ph,) = refresh_placeholders(tr.tmap, poses, v)[0]
    poses[3] = np.array([5.1, 5.05, 0.0])
    pid = tr.observe(3, poses)
    assert pid == ph and tr.tmap.place(ph).pose_key == 3
    assert tr.tmap.place(ph).doorway_probability > 0.8     # inherits the placeholder's estimate


def test_from_occupancy_grid():
    from semgraph.slam.occupancy_grid import OccupancyGrid

    lo = np.zeros((4, 5))
    lo[0, :] = -2.0
    lo[1, 2] = 3.0
    g = OccupancyGrid(lo, 0.1, (1.0, 2.0, 0.0))
    v = GridView.from_occupancy_grid(g)
    assert v.free[0].all() and v.occupied[1, 2] and v.unknown[2:].all()
    assert np.allclose(v.cell_to_world([[1, 2]]), g.cell_to_world([[1, 2]]))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10**6), st.integers(2, 25), st.integers(2, 25), st.floats(0.0, 3.0), st.floats(0.0, 0.5))
def test_frontier_in_the_observed_window_equals_the_whole_grid(seed, margin_r, margin_c, min_area, min_length):
    """frontier_mask computes in the box of the observed cells (plus one cell); the whole-grid
    computation gives the same mask, with specks, frontier pieces and regions open to the outside."""
    from semgraph.topology.grid import GridView
    from semgraph.topology.placeholders import _frontier_window, frontier_mask

    rng = np.random.default_rng(seed)
    inner = rng.random((14, 17))
    free = np.zeros((14 + 2 * margin_r, 17 + 2 * margin_c), dtype=bool)
    occ = np.zeros_like(free)
    free[margin_r:-margin_r, margin_c:-margin_c] = inner < 0.55
    occ[margin_r:-margin_r, margin_c:-margin_c] = (inner >= 0.55) & (inner < 0.7)
    view = GridView(free, occ, resolution=0.1)
    whole = _frontier_window(view.free, view.unknown, view.resolution, min_area, min_length)
    np.testing.assert_array_equal(frontier_mask(view, min_area, min_length), whole)


def test_refresh_recomputes_exactly_the_placeholders_whose_inputs_changed(monkeypatch):
    """The cached properties equal a recomputation from scratch after the grid changed near some
    placeholders (and only those are recomputed)."""
    import copy

    from semgraph.topology import placeholders as mod

    v = open_frontier()
    poses = {0: np.array([1.0, 5.0, 0]), 1: np.array([2.0, 5.0, 0])}
    tr = build(poses)
    refresh_placeholders(tr.tmap, poses, v)
    assert all(ph.inputs is not None for ph in tr.tmap.placeholders())
    free, occ = v.free.copy(), v.occupied.copy()
    occ[150:154, 40:44] = True  # a box appears near the top placeholders only
    free &= ~occ
    v2 = GridView(free, occ, RES, (0.0, 0.0))
    calls = []
    real = mod.doorway_probability_at

    def counting(view, xy, params):
        calls.append(xy)
        return real(view, xy, params)

    monkeypatch.setattr(mod, "doorway_probability_at", counting)
    scratch = copy.deepcopy(tr.tmap)
    for ph in scratch.placeholders():
        ph.inputs = None
    refresh_placeholders(tr.tmap, poses, v2)
    n_cached = len(calls)
    refresh_placeholders(scratch, poses, v2)
    got = {ph.id: (ph.associated_space, ph.doorway_probability) for ph in tr.tmap.placeholders()}
    want = {ph.id: (ph.associated_space, ph.doorway_probability) for ph in scratch.placeholders()}
    assert got == want
    assert 0 < n_cached < len(scratch.placeholders())  # some, not all, were recomputed
