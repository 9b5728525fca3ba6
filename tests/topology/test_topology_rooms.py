"""Room formation: doorway places split the place graph; stable ids and events on belief changes."""

from __future__ import annotations

import networkx as nx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.topology.rooms import (
    PlacesMoved,
    PlacesRemoved,
    RoomCreated,
    RoomRemoved,
    RoomsMerged,
    RoomSplit,
    RoomTracker,
    apply_events,
    form_rooms,
    match_components,
)


def two_rooms_graph():
    """Room A = 0-1-2-3 (a square), door 4, room B = 5-6-7 (a path); 3-4-5."""
    g = nx.Graph()
    g.add_edges_from([(0, 1), (1, 2), (2, 3), (3, 0), (3, 4), (4, 5), (5, 6), (6, 7)])
    return g


def test_two_rooms_joined_by_a_door():
    g = two_rooms_graph()
    rm = form_rooms(g, {4: 0.9, 0: 0.1})
    rooms = sorted(sorted(r.places) for r in rm.rooms.values())
    assert rooms == [[0, 1, 2, 3], [5, 6, 7]]
    assert rm.doorway_places == {4}
    # The doorway place is attached to both rooms, and each room lists it.
    assert rm.doorway_rooms[4] == frozenset(rm.rooms)
    assert all(r.doorways == {4} for r in rm.rooms.values())
    assert 4 not in rm.assignment()


def test_no_doorway_one_room_and_threshold():
    g = two_rooms_graph()
    assert len(form_rooms(g, {4: 0.49}).rooms) == 1
    assert len(form_rooms(g, {4: 0.49}, threshold=0.4).rooms) == 2


def test_placeholder_room_via_source_place():
    from semgraph.topology.places import TopologicalMap

    tm = TopologicalMap()
    a = tm.add_place(0).id
    b = tm.add_place(1).id
    tm.add_path(a, b)
    ph = tm.add_placeholder(b, [0.5, 0.0]).id
    rm = form_rooms(tm.place_graph(), {})
    assert rm.room_of(ph, tm.graph) == rm.room_of(b) is not None
    # Passing the full graph (with the placeholder) gives the same rooms: placeholders are skipped.
    assert form_rooms(tm.graph, {}).assignment() == rm.assignment()


def test_belief_flip_merge_then_split_keeps_ids():
    g = two_rooms_graph()
    tr = RoomTracker()
    ev = tr.update(g, {4: 0.9})
    assert [type(e) for e in ev] == [RoomCreated, RoomCreated]
    ids = {frozenset(r.places): r.id for r in tr.room_map.rooms.values()}
    id_a, id_b = ids[frozenset({0, 1, 2, 3})], ids[frozenset({5, 6, 7})]

    # The door detector changes its mind: no door at 4 -> the rooms merge into the bigger one (A).
    ev = tr.update(g, {4: 0.2})
    assert set(tr.room_map.rooms) == {id_a}
    assert tr.room_map.rooms[id_a].places == frozenset(range(8))
    assert RoomsMerged(id_a, (id_b,)) in ev
    assert RoomRemoved(id_b, merged_into=id_a) in ev
    moved = [e for e in ev if isinstance(e, PlacesMoved)]
    assert len(moved) == 1 and moved[0].places == {4, 5, 6, 7} and moved[0].from_rooms == {id_b, None}

    # Door again: A keeps its id (it keeps most of its places), B' is a new id (ids are never reused).
    ev = tr.update(g, {4: 0.95})
    new = {frozenset(r.places): r.id for r in tr.room_map.rooms.values()}
    assert new[frozenset({0, 1, 2, 3})] == id_a
    id_c = new[frozenset({5, 6, 7})]
    assert id_c not in (id_a, id_b)
    assert RoomCreated(id_c, frozenset({5, 6, 7})) in ev
    assert PlacesRemoved(id_a, frozenset({4})) in ev
    assert RoomSplit(id_a, tuple(sorted((id_a, id_c)))) in ev


def test_growing_room_keeps_id_and_reports_added_places():
    g = nx.path_graph(3)
    tr = RoomTracker()
    tr.update(g, {})
    (rid,) = tr.room_map.rooms
    g.add_edge(2, 3)
    ev = tr.update(g, {})
    assert ev == [PlacesMoved(rid, frozenset({3}), frozenset({None}))]


def test_match_components_majority_rule():
    prev = {0: frozenset({1, 2, 3, 4}), 1: frozenset({5, 6})}
    # Room 0 keeps half of its places in each part: it keeps its id in the first (tie rule).
    comps = [frozenset({1, 2}), frozenset({3, 4, 5, 6})]
    assert match_components(prev, comps) == {0: 0, 1: 1}
    # Room 0 shattered: no part holds half of it -> its id is not kept anywhere.
    prev = {0: frozenset({1, 2, 3, 4, 5}), 1: frozenset({6, 7})}
    comps = [frozenset({1, 2}), frozenset({3, 4}), frozenset({5, 6, 7})]
    assert match_components(prev, comps) == {2: 1}
    # Both rooms' majorities land in the same component: the larger overlap wins.
    comps = [frozenset({1, 2, 3, 4, 5, 6})]
    assert match_components(prev, comps) == {0: 0}


def test_apply_events_rejects_inconsistent_removal():
    with pytest.raises(ValueError, match="still belong"):
        apply_events({1: 7}, [RoomRemoved(7)])


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(2, 12),
    edges=st.lists(st.tuples(st.integers(0, 11), st.integers(0, 11)), max_size=30),
    beliefs=st.lists(st.lists(st.floats(0, 1), min_size=12, max_size=12), min_size=1, max_size=5),
)
def test_events_replay_to_the_tracker_state(n, edges, beliefs):
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from((a % n, b % n) for a, b in edges if a % n != b % n)
    tr = RoomTracker()
    state: dict[int, int] = {}
    seen_ids: set[int] = set()
    for bel in beliefs:
        ev = tr.update(g, dict(enumerate(bel[:n])))
        state = apply_events(state, ev)
        assert state == tr.room_map.assignment()
        created = {e.room_id for e in ev if isinstance(e, RoomCreated)}
        assert not created & seen_ids  # fresh ids are never reused
        seen_ids |= set(tr.room_map.rooms)
        for room in tr.room_map.rooms.values():
            assert room.places and not room.places & tr.room_map.doorway_places


def test_paths_bypassing_a_doorway_place_are_ignored():
    import numpy as np

    from semgraph.topology.rooms import doorway_respecting_graph

    # Corridor place 0 and room place 2 see each other through the door place 1 (a visibility path).
    g = nx.Graph([(0, 1), (1, 2), (0, 2), (2, 3)])
    pos = {0: np.array([0.0, 0.0]), 1: np.array([1.0, 0.1]), 2: np.array([2.0, 0.0]), 3: np.array([3.0, 0.0])}
    assert len(form_rooms(g, {1: 0.9}).rooms) == 1                 # the bypass joins the two sides
    assert len(form_rooms(g, {1: 0.9}, positions=pos).rooms) == 2
    h = doorway_respecting_graph(g, pos, [1])
    assert not h.has_edge(0, 2) and h.has_edge(0, 1) and h.has_edge(2, 3)
    tr = RoomTracker()
    tr.update(g, {1: 0.9}, positions=pos)
    assert len(tr.room_map.rooms) == 2


def test_a_corridor_stays_one_room_past_the_doors_of_the_offices_it_entered():
    """The floor-6 pattern: the robot walks a corridor (places 0..4, 1 m apart), turns into two
    offices through their doors (door places 10, 20 at the corridor wall, 0.55 m beside the corridor
    line) and comes back out.  The corridor steps beside the doors do not pass them: the corridor is one
    room and each office its own (with the former 0.6 m radius the corridor fell into pieces)."""
    import numpy as np

    pos = {i: np.array([float(i), 0.0]) for i in range(5)}
    pos.update({10: np.array([1.3, 0.55]), 11: np.array([1.3, 1.5]), 20: np.array([3.3, 0.55]), 21: np.array([3.3, 1.5])})
    g = nx.Graph([(0, 1), (1, 2), (2, 3), (3, 4), (1, 10), (10, 11), (10, 2), (3, 20), (20, 21), (20, 4)])
    doors = {10: 0.9, 20: 0.9}
    rooms = sorted(sorted(r.places) for r in form_rooms(g, doors, positions=pos, separating=True).rooms.values())
    assert rooms == [[0, 1, 2, 3, 4], [11], [21]]
    assert len(form_rooms(g, doors, positions=pos, separating=True, door_radius=0.6).rooms) > 3
    # a corridor step whose END is 0.42 m from the door place (the door beyond it, not beside it) is kept
    g1 = nx.Graph([(0, 1), (1, 10), (10, 11)])
    pos1 = {0: np.array([0.0, 0.0]), 1: np.array([1.0, 0.0]), 10: np.array([1.3, 0.3]), 11: np.array([1.5, 1.2])}
    rooms1 = sorted(sorted(r.places) for r in form_rooms(g1, {10: 0.9}, positions=pos1, separating=True).rooms.values())
    assert rooms1 == [[0, 1], [11]]
    # a step that really passes beside a door place (its foot inside the step, 0.3 m off) is still dropped
    g2 = nx.Graph([(0, 1), (1, 2)])
    pos2 = {0: np.array([0.0, 0.0]), 1: np.array([2.0, 0.0]), 2: np.array([3.0, 0.0]), 9: np.array([1.0, 0.3])}
    g2.add_node(9)
    assert len(form_rooms(g2, {9: 0.9}, positions=pos2).rooms) == 2


# ---------------------------------------------------------------------------- doors and separation
def _chain_graph(n: int) -> nx.Graph:
    g = nx.Graph()
    g.add_edges_from((i, i + 1) for i in range(n - 1))
    return g


def test_a_multi_place_door_connects_the_rooms_on_both_sides():
    from semgraph.topology.rooms import door_chains, form_rooms

    # room A 0-1-2, a door of three doorway places 3-4-5, room B 6-7: no doorway place touches both rooms
    g = _chain_graph(8)
    probs = {3: 0.9, 4: 0.95, 5: 0.8}
    rm = form_rooms(g, probs)
    assert sorted(sorted(r.places) for r in rm.rooms.values()) == [[0, 1, 2], [6, 7]]
    assert all(len(rs) <= 1 for rs in rm.doorway_rooms.values())  # the old single-place rule finds no link
    assert door_chains(g, probs) == [frozenset({3, 4, 5})]
    assert rm.doors == {frozenset({3, 4, 5}): frozenset({0, 1})}
    assert rm.connected_pairs() == {frozenset({0, 1})}


def _separating_by_removal(graph, doorways):
    """Brute force: a chain separates when removing it alone leaves its neighbours in >= 2 components."""
    from semgraph.topology.rooms import door_chains

    keep = set()
    for chain in door_chains(graph, doorways):
        nbrs = {n for d in chain for n in graph.neighbors(d) if n not in chain}
        rest = graph.subgraph([n for n in graph.nodes if n not in chain])
        comp = {n: k for k, c in enumerate(nx.connected_components(rest)) for n in c}
        if len({comp[n] for n in nbrs}) >= 2:
            keep.update(chain)
    return frozenset(keep)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 30), st.floats(0.02, 0.3), st.sets(st.integers(0, 29), max_size=12), st.integers(0, 10**6))
def test_separating_doorways_match_removing_each_chain(n, p, doorways, seed):
    from semgraph.topology.rooms import separating_doorways

    g = nx.gnp_random_graph(n, p, seed=seed)
    g.add_edges_from((i, i + 1) for i in range(0, n - 1, 2))  # some chains, some bridges
    assert separating_doorways(g, doorways) == _separating_by_removal(g, doorways)


def test_only_separating_doorways_split_rooms():
    from semgraph.topology.rooms import form_rooms, separating_doorways

    loop = nx.cycle_graph(8)  # a corridor loop: a false doorway in it can be walked around
    assert separating_doorways(loop, {2, 3}) == frozenset()
    rm = form_rooms(loop, {2: 0.9, 3: 0.9}, separating=True)
    assert len(rm.rooms) == 1 and not rm.doorway_places and not rm.connected_pairs()
    assert len(form_rooms(loop, {2: 0.9, 3: 0.9}).rooms) == 1  # without the rule the loop stays whole too,
    dead_end = _chain_graph(4)  # but a doorway at a dead end becomes its own "room boundary" otherwise
    assert separating_doorways(dead_end, {3}) == frozenset()
    assert form_rooms(dead_end, {3: 0.9}, separating=True).rooms[0].places == frozenset(range(4))
    assert 3 not in form_rooms(dead_end, {3: 0.9}).rooms[0].places
    # a real door (an office off the loop) still separates
    g = loop.copy()
    g.add_edges_from([(0, 10), (10, 11), (11, 12)])
    rm = form_rooms(g, {2: 0.9, 10: 0.9}, separating=True)
    assert rm.doorway_places == frozenset({10})
    assert sorted(sorted(r.places) for r in rm.rooms.values()) == [[0, 1, 2, 3, 4, 5, 6, 7], [11, 12]]
    assert rm.connected_pairs() == {frozenset(rm.rooms)}


def test_mapper_links_rooms_across_a_multi_place_door():
    import numpy as np

    from semgraph.mapper import SemanticMapper

    mapper = SemanticMapper()
    tmap = mapper.tracker.tmap
    xs = [0.0, 1.0, 2.0, 2.6, 3.2, 3.8, 4.8, 5.8]
    ids = []
    for k, x in enumerate(xs):
        mapper._dr[k] = np.array([x, 0.0, 0.0])
        ids.append(tmap.add_place(k, 0.9 if 3 <= k <= 5 else 0.0).id)
    for a, b in zip(ids, ids[1:]):
        tmap.add_path(a, b)
    mapper._update_rooms()
    assert len(mapper.cmap.rooms) == 2
    assert mapper.cmap.connections == {frozenset(mapper.cmap.rooms)}


def test_a_chain_of_doorway_places_between_two_rooms_links_them_once():
    # room A: 0-1, door chain 2-3-4, room B: 5-6
    g = nx.path_graph(7)
    rm = form_rooms(g, {2: 0.9, 3: 0.9, 4: 0.9})
    assert len(rm.rooms) == 2 and len(rm.connected_pairs()) == 1


def test_doors_run_together_join_rooms_along_the_chain_not_every_pair():
    """A lobby chain 10-11-12-13-14 of doorway places with rooms hanging off 10, 12 and 14 (three
    doors whose places run together): the rooms at the two ends are not neighbours of each other."""
    g = nx.path_graph([10, 11, 12, 13, 14])
    g.add_edges_from([(10, 0), (0, 1), (12, 20), (20, 21), (14, 30), (30, 31)])
    rm = form_rooms(g, {d: 0.9 for d in (10, 11, 12, 13, 14)})
    room_of = rm.assignment()
    a, b, c = room_of[0], room_of[20], room_of[30]
    assert rm.connected_pairs() == {frozenset((a, b)), frozenset((b, c))}
