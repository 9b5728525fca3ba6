"""Semantic navigation goals: "go to the kitchen" over synthetic conceptual maps."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from semgraph.conceptual import ConceptualMap, QueryError
from semgraph.navigation import (
    NavigationError,
    UnreachableGoalError,
    build_place_graph,
    placeholder_probability,
    room_goal_place,
    semantic_goal,
)


def _office_floor(kitchen: bool = True) -> ConceptualMap:
    """A hallway (h1, h2, h3) with two offices and (optionally) a kitchen-looking room."""
    cmap = ConceptualMap("office")
    cmap.add_room("hall", places=["h1", "h2", "h3"])
    for p in ("h1", "h2", "h3"):
        cmap.set_place_property(p, "appearance", "hallway")
        cmap.set_place_property(p, "shape", "elongated")
    cmap.add_room("off1", places=["o1", "o2"])
    cmap.add_room("off2", places=["o3"])
    for p in ("o1", "o2", "o3"):
        cmap.set_place_property(p, "appearance", "office")
    cmap.observe_objects("off1", "computer", 1)
    rooms = ["off1", "off2"]
    if kitchen:
        cmap.add_room("kit", places=["k1", "k2"])
        for p in ("k1", "k2"):
            cmap.set_place_property(p, "appearance", "kitchen")
        rooms.append("kit")
    for r in rooms:
        cmap.connect_rooms("hall", r)
    return cmap


def test_kitchen_looking_room_is_the_goal():
    cmap = _office_floor()
    g = semantic_goal(cmap, "kitchen", start="h1")
    assert (g.kind, g.id) == ("room", "kit")
    assert g.categories == ("kitchen",)
    assert g.probability == pytest.approx(cmap.category("kit")["kitchen"])
    assert g.probability > 0.5 and g.confident
    assert g.goal_place in ("k1", "k2")
    assert g.path[0] == "h1" and g.path[-1] == g.goal_place
    # alternatives are ranked by probability and contain every room
    probs = [c.probability for c in g.alternatives]
    assert probs == sorted(probs, reverse=True)
    assert {c.id for c in g.alternatives if c.kind == "room"} == set(cmap.rooms)


def test_synonym_and_abstract_category():
    cmap = _office_floor()
    assert semantic_goal(cmap, "kitchenette").id == "kit"
    g = semantic_goal(cmap, "office")
    assert set(g.categories) == {"single_office", "double_office", "professors_office"}
    assert g.id in ("off1", "off2")
    expect = sum(cmap.category(g.id)[c] for c in g.categories)
    assert g.probability == pytest.approx(expect)
    # the abstract class is at least as likely as its most likely member
    assert g.probability >= max(cmap.category(g.id)[c] for c in g.categories) - 1e-12


def test_placeholder_in_hallway_when_no_room_is_a_kitchen():
    cmap = _office_floor(kitchen=False)
    cmap.set_placeholder("ph1", "hall", doorway=0.9, associated_space=10.0)
    g = semantic_goal(cmap, "kitchen", start="h2")
    assert (g.kind, g.id) == ("placeholder", "ph1")
    assert g.probability == pytest.approx(cmap.placeholder_categories("ph1")["kitchen"])
    assert "placeholder" in g.reason or "likely enough" in g.reason
    assert g.path[-1] == "ph1"
    # without placeholders the best room is returned but flagged as not confident
    r = semantic_goal(cmap, "kitchen", include_placeholders=False)
    assert r.kind == "room" and not r.confident


def test_min_probability_prefers_exploring():
    cmap = _office_floor()
    cmap.set_placeholder("ph1", "hall", doorway=0.9, associated_space=10.0)
    room = semantic_goal(cmap, "kitchen", min_probability=0.0)
    assert room.kind == "room"
    ph_p = placeholder_probability(cmap, "ph1", ["kitchen"])
    assert room.probability > ph_p  # so the room wins on probability ...
    explore = semantic_goal(cmap, "kitchen", min_probability=1.0)
    assert explore.kind == "placeholder"  # ... unless it is not likely enough
    assert "likely enough" in explore.reason


def test_placeholder_probability_sets():
    cmap = _office_floor(kitchen=False)
    cmap.set_placeholder("ph1", "hall", doorway=0.7, associated_space=8.0)
    single = cmap.placeholder_categories("ph1")
    for c in ("kitchen", "bathroom", "single_office"):
        assert placeholder_probability(cmap, "ph1", [c]) == pytest.approx(single[c], abs=1e-12)
    offices = ["single_office", "double_office", "professors_office"]
    p_set = placeholder_probability(cmap, "ph1", offices)
    assert max(single[c] for c in offices) <= p_set + 1e-12
    assert p_set <= sum(single[c] for c in offices) + 1e-12
    # every category: the placeholder leads to some room with probability p(r)
    assert placeholder_probability(cmap, "ph1", cmap.categories) == pytest.approx(cmap.placeholder_room_probability("ph1"))


def test_weighted_path_on_small_graph():
    cmap = ConceptualMap("office")
    cmap.add_room("a", places=["s", "m1", "m2"])
    cmap.add_room("b", places=["g"])
    cmap.set_place_property("g", "appearance", "kitchen")
    graph = nx.Graph()
    # s -> g directly is 1 hop but 10 m; s -> m1 -> m2 -> g is 3 hops but ~3 m
    pos = {"s": (0.0, 0.0), "m1": (1.0, 0.0), "m2": (2.0, 0.0), "g": (3.0, 0.0)}
    graph.add_edge("s", "g", length=10.0)
    graph.add_edges_from([("s", "m1"), ("m1", "m2"), ("m2", "g")])
    g = semantic_goal(cmap, "kitchen", place_graph=graph, start="s", positions=pos)
    assert g.id == "b" and g.goal_place == "g"
    assert g.path == ["s", "m1", "m2", "g"]
    assert g.path_length == pytest.approx(3.0) and g.length_unit == "m"
    assert g.goal_position == (3.0, 0.0)
    # without positions the edges without a length count one hop each: the direct edge wins
    hop = semantic_goal(cmap, "kitchen", place_graph=nx.Graph([("s", "g"), ("s", "m1"), ("m1", "m2"), ("m2", "g")]),
                        start="s")
    assert hop.path == ["s", "g"] and hop.path_length == 1 and hop.length_unit == "hops"


def test_integer_graph_nodes_and_pos_attributes():
    cmap = ConceptualMap("office")
    cmap.add_room("a", places=["0", "1"])
    cmap.add_room("b", places=["2"])
    cmap.set_place_property("2", "appearance", "kitchen")
    graph = nx.Graph()
    for n, xy in enumerate([(0, 0), (0, 3), (4, 3)]):
        graph.add_node(n, pos=xy)
    graph.add_edges_from([(0, 1), (1, 2)])
    g = semantic_goal(cmap, "kitchen", place_graph=graph, start="0")
    assert g.path == [0, 1, 2] and g.path_length == pytest.approx(7.0)


def test_unreachable_rooms_are_skipped_then_error():
    cmap = _office_floor()
    graph = build_place_graph(cmap)
    graph.remove_edges_from([e for e in list(graph.edges) if "k1" in e or "k2" in e])
    graph.add_edge("k1", "k2")
    g = semantic_goal(cmap, "kitchen", place_graph=graph, start="h1")
    assert g.id != "kit"
    assert "unreachable" in g.reason and "kit" in g.reason
    kit = next(c for c in g.alternatives if c.id == "kit")
    assert not kit.reachable
    island = nx.Graph([("h1", "h2")])
    island.add_nodes_from(["x", "o1", "o3", "k1"])  # start x: a place outside every room, no edges
    with pytest.raises(UnreachableGoalError, match="kit"):
        semantic_goal(cmap, "kitchen", place_graph=island, start="x")


def test_errors():
    cmap = _office_floor()
    with pytest.raises(QueryError, match="kitchen"):
        semantic_goal(cmap, "kitchn")
    with pytest.raises(NavigationError, match="no rooms"):
        semantic_goal(ConceptualMap("office"), "kitchen")
    with pytest.raises(NavigationError, match="start place"):
        semantic_goal(cmap, "kitchen", start="nowhere")
    with pytest.raises(NavigationError, match="min_probability"):
        semantic_goal(cmap, "kitchen", min_probability=1.5)


def test_start_may_be_a_room():
    cmap = _office_floor()
    g = semantic_goal(cmap, "kitchen", start="off2")
    assert g.start == "o3" and g.path[0] == "o3"


def test_default_place_graph_structure():
    cmap = _office_floor()
    cmap.set_placeholder("ph1", "off2", doorway=0.5, associated_space=3.0)
    g = build_place_graph(cmap)
    assert g.has_edge("h1", "h2") and g.has_edge("h2", "h3") and g.has_edge("h1", "h3")  # complete room
    assert g.has_edge("o1", "o2") and g.has_edge("k1", "k2")
    # rooms linked through their representative places (first place without positions)
    assert g.has_edge("h1", "o1") and g.has_edge("h1", "o3") and g.has_edge("h1", "k1")
    assert g.nodes["ph1"]["kind"] == "placeholder" and g.has_edge("o3", "ph1")
    assert nx.is_connected(g)
    assert not g.has_edge("o1", "k1")  # off1 and kit are not connected rooms


def test_room_goal_place_is_closest_to_centroid():
    cmap = ConceptualMap("office")
    cmap.add_room("r", places=["a", "b", "c", "d"])
    pos = {"a": (0.0, 0.0), "b": (4.0, 0.0), "c": (2.1, 0.2), "d": (0.0, 4.0)}
    g = build_place_graph(cmap, positions=pos)
    assert room_goal_place(g, cmap, "r", pos) == "c"
    assert g.nodes["c"]["pos"] == pos["c"]
    # without positions in a chain a - b - c: the most central place
    chain = nx.Graph([("a", "b"), ("b", "c"), ("c", "d")])
    assert room_goal_place(chain, cmap, "r") == "b"


def test_as_dict_is_json_ready():
    import json

    cmap = _office_floor()
    d = semantic_goal(cmap, "kitchen", start="h1").as_dict()
    text = json.dumps(d)
    assert '"kind": "room"' in text and d["alternatives"][0]["id"] == "kit"
    assert np.isclose(d["probability"], cmap.category("kit")["kitchen"])


def test_topological_map_from_the_topology_layer():
    from semgraph.topology.places import TopologicalMap

    tmap = TopologicalMap()
    poses = {0: np.array([0.0, 0.0, 0.0]), 1: np.array([1.0, 0.0, 0.0]), 2: np.array([2.0, 1.0, 0.0])}
    ids = [tmap.add_place(k).id for k in poses]
    tmap.add_path(ids[0], ids[1])
    tmap.add_path(ids[1], ids[2])
    ph = tmap.add_placeholder(ids[2], np.array([1.0, 0.0]))
    cmap = ConceptualMap("office")
    cmap.add_room("a", places=[str(ids[0]), str(ids[1])])
    cmap.add_room("b", places=[str(ids[2])])
    cmap.set_place_property(str(ids[2]), "appearance", "kitchen")
    cmap.set_placeholder(str(ph.id), "b", doorway=0.9, associated_space=10.0)
    g = semantic_goal(cmap, "kitchen", place_graph=tmap, start=str(ids[0]), positions=tmap.positions(poses))
    assert g.id == "b" and g.path == ids
    assert g.path_length == pytest.approx(1.0 + np.sqrt(2.0)) and g.length_unit == "m"
    phc = next(c for c in g.alternatives if c.kind == "placeholder")
    assert phc.goal_place == ph.id and phc.path_length == pytest.approx(2.0 + np.sqrt(2.0))
