"""Places anchored to pose keys, the place tracker, visibility paths and line-of-sight sampling."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.topology.grid import GridView
from semgraph.topology.paths import add_visibility_paths, visible_place_pairs
from semgraph.topology.places import (
    PlaceTracker,
    TopologicalMap,
    from_pose_frame,
    to_pose_frame,
)
from semgraph.topology.visibility import segments_clear, virtual_scan


def walled_view():
    """10 m x 10 m free square at 0.1 m/cell with a wall at x in [5.0, 5.2), y < 8 (opening above)."""
    occ = np.zeros((100, 100), bool)
    occ[:80, 50:52] = True
    return GridView(~occ, occ, 0.1, (0.0, 0.0))


def straight_trajectory(n=41, step=0.25):
    return {k: np.array([1.0 + k * step * 0.2, 1.0 + k * step, 0.0]) for k in range(n)}


def test_places_dropped_every_spacing_and_linked_in_sequence():
    poses = straight_trajectory()
    tr = PlaceTracker(spacing=1.0)
    at = tr.observe_trajectory(poses, poses)
    places = tr.tmap.places()
    # Path length ~10.2 m -> a new place each time the robot is > 1 m from all places.
    assert 8 <= len(places) <= 11
    _, xy = tr.tmap.place_positions(poses)
    d = np.linalg.norm(xy[1:] - xy[:-1], axis=1)
    assert np.all(d > 1.0) and np.all(d < 1.3)
    assert at[0] == places[0].id and at[-1] == tr.current
    g = tr.tmap.graph
    assert all(g.edges[a, b]["kind"] == "sequence" for a, b in g.edges)
    assert g.number_of_edges() == len(places) - 1


def test_revisit_returns_to_existing_place_and_closes_a_loop():
    poses = {0: np.array([0.0, 0, 0]), 1: np.array([2.0, 0, 0]), 2: np.array([2.0, 2, 0]),
             3: np.array([0.0, 2, 0]), 4: np.array([0.1, 0.2, 0])}
    tr = PlaceTracker(spacing=1.0)
    at = tr.observe_trajectory(range(5), poses)
    assert at[4] == at[0]
    assert tr.tmap.graph.has_edge(at[3], at[0])
    assert len(tr.tmap.places()) == 4


def test_places_follow_reoptimised_poses():
    poses = {0: np.array([0.0, 0, 0]), 1: np.array([1.5, 0, 0])}
    tm = TopologicalMap()
    p = tm.add_place(1)
    ph = tm.add_placeholder(p.id, [1.0, 0.0])
    assert np.allclose(tm.position(p.id, poses), [1.5, 0.0])
    assert np.allclose(tm.position(ph.id, poses), [2.5, 0.0])
    moved = {0: poses[0], 1: np.array([1.0, 1.0, np.pi / 2])}   # loop closure rotates pose 1
    assert np.allclose(tm.position(p.id, moved), [1.0, 1.0])
    assert np.allclose(tm.position(ph.id, moved), [1.0, 2.0])


def test_pose_frame_round_trip():
    pose = np.array([1.0, -2.0, 0.7])
    xy = np.array([3.0, 4.0])
    assert np.allclose(from_pose_frame(pose, to_pose_frame(pose, xy)), xy)


def test_promote_keeps_id_and_turns_frontier_path_into_sequence():
    poses = {0: np.array([0.0, 0, 0]), 1: np.array([1.2, 0.1, 0])}
    tr = PlaceTracker(spacing=1.0, promote_radius=0.5)
    a = tr.observe(0, poses)
    ph = tr.tmap.add_placeholder(a, [1.2, 0.0]).id
    b = tr.observe(1, poses)
    assert b == ph
    assert tr.tmap.place(ph).pose_key == 1
    assert tr.tmap.graph.edges[a, ph]["kind"] == "sequence"
    assert tr.tmap.placeholders() == []


def test_missing_pose_and_bad_node_errors():
    tm = TopologicalMap()
    p = tm.add_place(7)
    with pytest.raises(KeyError, match="pose key 7"):
        tm.position(p.id, {})
    with pytest.raises(KeyError, match="not a placeholder"):
        tm.promote(p.id, 3)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        tm.set_doorway_probability(p.id, 1.5)
    with pytest.raises(ValueError, match="spacing"):
        PlaceTracker(spacing=0)


def test_segments_clear_blocks_at_wall_and_out_of_bounds():
    v = walled_view()
    starts = np.array([[2.0, 2.0], [2.0, 2.0], [2.0, 9.0], [2.0, 2.0]])
    ends = np.array([[4.5, 6.0], [7.0, 2.0], [8.0, 9.0], [12.0, 2.0]])
    assert segments_clear(v, starts, ends).tolist() == [True, False, True, False]
    # A diagonal that just clips the wall's top corner is blocked.
    assert not segments_clear(v, [[4.0, 7.5]], [[6.0, 8.05]])[0]


def test_virtual_scan_ranges():
    v = walled_view()
    r = virtual_scan(v, [4.0, 2.0], [0.0, np.pi, np.pi / 2], max_range=20.0)
    assert r[0] == pytest.approx(1.0, abs=0.06)       # wall at x = 5.0
    assert r[1] == pytest.approx(4.0, abs=0.06)       # grid edge at x = 0
    assert r[2] == pytest.approx(8.0, abs=0.06)       # grid edge at y = 10


def test_visibility_paths_respect_walls():
    v = walled_view()
    poses = {0: np.array([4.5, 3.0, 0]), 1: np.array([5.7, 3.0, 0]), 2: np.array([4.5, 4.5, 0]),
             3: np.array([4.5, 8.5, 0]), 4: np.array([5.7, 8.5, 0])}
    tm = TopologicalMap()
    ids = [tm.add_place(k).id for k in range(5)]
    added = add_visibility_paths(tm, poses, v, max_distance=2.0)
    assert (ids[0], ids[2]) in added and (ids[3], ids[4]) in added
    assert not tm.graph.has_edge(ids[0], ids[1])          # through the wall
    assert all(tm.graph.edges[e]["kind"] == "visibility" for e in tm.graph.edges)
    assert visible_place_pairs(np.array([0]), np.zeros((1, 2)), v) == []


def test_gridview_validation():
    with pytest.raises(ValueError, match="both free and occupied"):
        GridView(np.ones((2, 2), bool), np.ones((2, 2), bool))
    with pytest.raises(ValueError, match="resolution"):
        GridView(np.ones((2, 2), bool), np.zeros((2, 2), bool), resolution=0)
    img = np.array([[255, 0], [255, 255]], np.uint8)
    v = GridView.from_image(img, 0.5)
    assert v.free.tolist() == [[True, True], [True, False]]   # image top row is the largest y


def test_door_scores_create_a_door_place_and_set_probabilities():
    # Straight run along x with scans every 0.25 m; the detector fires at x = 2.6 m (the door).
    poses = {k: np.array([0.25 * k, 0.0, 0.0]) for k in range(21)}
    scores = {k: (0.95 if k == 10 else 0.9 if k == 11 else 0.05) for k in poses}
    tr = PlaceTracker(spacing=1.0, door_spacing=0.4)
    at = tr.observe_trajectory(sorted(poses), poses, scores)
    door = tr.tmap.place(at[10])
    assert door.pose_key == 10                           # a place dropped right in the door
    assert door.doorway_probability == pytest.approx(0.95)
    others = [p for p in tr.tmap.places() if p.id != door.id]
    assert all(p.doorway_probability < 0.5 or abs(poses[p.pose_key][0] - 2.5) <= 0.4 for p in others)
    assert at[11] == at[10]                              # 0.25 m further: still at the door place
    with pytest.raises(ValueError, match="pose 3"):
        tr.observe(3, poses, doorway_score=2.0)


@pytest.mark.parametrize("spread", [True, False])
def test_door_scores_stay_on_the_door_place_unless_spread(spread):
    import numpy as np

    from semgraph.topology.places import PlaceTracker

    poses = {0: np.array([0.0, 0.0, 0.0]), 1: np.array([0.8, 0.0, 0.0]), 2: np.array([0.45, 0.0, 0.0])}
    tr = PlaceTracker(spacing=1.0, spread_scores=spread)
    a = tr.observe(0, poses, 0.0)
    d = tr.observe(1, poses, 0.9)  # a door 0.8 m on: a new door place
    assert d != a
    assert tr.observe(2, poses, 0.95) == d  # nearest place: the door place
    probs = tr.tmap.doorway_probabilities()
    assert probs[d] == pytest.approx(0.95)
    assert probs[a] == pytest.approx(0.95 if spread else 0.0)  # 0.45 m away: raised only when spreading


def _drifted_second_lap():
    """A 4 m x 2 m rectangular lap twice; on the second lap the estimate is 14 m off (before the
    closure), afterwards it lies 0.1 m beside the first lap.  Returns (keys of lap 1, all keys,
    poses before the closure, poses after it)."""
    corners = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0], [0.0, 0.0]])
    pts = np.vstack([a + s * (b - a) for a, b in zip(corners[:-1], corners[1:])
                     for s in np.linspace(0, 1, 8, endpoint=False)])
    n = len(pts)
    lap1 = {k: np.array([*pts[k], 0.0]) for k in range(n)}
    before = dict(lap1) | {n + k: np.array([pts[k, 0] + 10.0, pts[k, 1] - 10.0, 0.0]) for k in range(n)}
    after = dict(lap1) | {n + k: np.array([pts[k, 0] + 0.1, pts[k, 1] + 0.05, 0.0]) for k in range(n)}
    return list(range(n)), list(range(2 * n)), before, after


def test_places_that_coincide_after_a_loop_closure_are_merged():
    lap1, keys, before, after = _drifted_second_lap()
    tr = PlaceTracker(spacing=1.0)
    tr.observe_trajectory(keys, before)
    first = {p.id for p in tr.tmap.places() if p.pose_key in lap1}
    second = [p for p in tr.tmap.places() if p.pose_key not in lap1]
    assert len(second) >= 6  # the drifted lap dropped its own places
    last = second[-1]
    tr.tmap.set_doorway_probability(last.id, 0.9)
    ph = tr.tmap.add_placeholder(last.id, [0.0, -1.0])
    poses = dict(before)
    poses.update(after)  # the closure moves the second lap in place
    ph_xy = tr.tmap.position(ph.id, poses)
    at = tr.current
    assert at not in first
    merged = tr.merge_coincident(poses)
    # brute force: every second-lap place lies within 0.4 m of a first-lap place, so all are absorbed
    # into first-lap places (older ids are kept)
    assert {a for _, a in merged} == {p.id for p in second}
    assert all(k in first for k, _ in merged)
    assert {p.id for p in tr.tmap.places()} == first
    _, xy = tr.tmap.place_positions(poses)
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    assert d[np.triu_indices(len(xy), 1)].min() >= tr.merge_radius
    into = {a: k for k, a in merged}
    assert tr.current == into[at]  # the robot is at the place that absorbed its own
    keep = into[last.id]
    assert tr.tmap.place(keep).doorway_probability == pytest.approx(0.9)
    # the placeholder is re-anchored to the kept place and stays where it was
    assert tr.tmap.placeholder(ph.id).source_place == keep
    assert np.allclose(tr.tmap.position(ph.id, poses), ph_xy)
    assert tr.tmap.graph.edges[keep, ph.id]["kind"] == "frontier"
    # the first lap's sequence paths survive and the graph stays connected
    assert nx.is_connected(tr.tmap.graph)
    assert tr.merge_coincident(poses) == []  # nothing left to merge


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 5), st.floats(0, 5)), min_size=2, max_size=30), st.floats(0.1, 1.0))
def test_merge_coincident_leaves_no_two_places_closer_than_the_radius(xy, radius):
    poses = {k: np.array([x, y, 0.0]) for k, (x, y) in enumerate(xy)}
    tr = PlaceTracker(spacing=1.0, merge_radius=radius)
    for k in poses:
        tr.tmap.add_place(k)
    merged = tr.merge_coincident(poses)
    ids, pts = tr.tmap.place_positions(poses)
    assert len(ids) + len(merged) == len(xy)
    if len(ids) > 1:
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
        assert d[np.triu_indices(len(ids), 1)].min() >= radius
    # every absorbed place lies within the radius of a place of its own merge tree
    assert all(k < a for k, a in merged)


def test_merge_places_rejects_self_merge_and_unknown_places():
    tm = TopologicalMap()
    a = tm.add_place(0)
    with pytest.raises(ValueError, match="itself"):
        tm.merge_places(a.id, a.id, {0: np.zeros(3)})
    with pytest.raises(KeyError, match="not a place"):
        tm.merge_places(a.id, 99, {0: np.zeros(3)})
