"""ConceptualMap: structure edits with warm-started inference (checked against freshly built maps),
significant-change events, belief history, objects, assertions, placeholders, what-if copies,
explanations, the home ontology and a randomised numerical invariant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semgraph.conceptual import (
    ConceptualMap,
    Distribution,
    EvidenceRow,
    Explanation,
    HistoryEvent,
    QueryError,
    map_from_dict,
)

TOL = 1e-6


# ----------------------------------------------------------------------------- helpers
def fresh(cmap: ConceptualMap) -> ConceptualMap:
    """A map built from scratch (cold start) with the same content as ``cmap``."""
    out = map_from_dict(cmap.to_dict(beliefs=False, history=False))
    out.exact_max_rooms = cmap.exact_max_rooms  # a run-time setting, not part of the map file
    return out


def assert_same_beliefs(a: ConceptualMap, b: ConceptualMap, tol: float = TOL) -> None:
    assert set(a.rooms) == set(b.rooms)
    for r in a.rooms:
        np.testing.assert_allclose(a.category(r).probabilities, b.category(r).probabilities, atol=tol, err_msg=r)
        for k in a.properties:
            np.testing.assert_allclose(a.room_property(r, k).probabilities, b.room_property(r, k).probabilities,
                                       atol=tol, err_msg=f"{r}.{k}")
        for o in a.objects:
            np.testing.assert_allclose(a.object_count(r, o).probabilities, b.object_count(r, o).probabilities,
                                       atol=tol, err_msg=f"{r}.{o}")


def check_warm(cmap: ConceptualMap) -> None:
    """Warm-started beliefs of ``cmap`` equal the cold-start beliefs of a fresh copy."""
    cmap.infer()
    if cmap.rooms:
        assert_same_beliefs(cmap, fresh(cmap))


def add_observed_room(cmap, room, places, *, shape="square", size="medium", appearance="office"):
    cmap.add_room(room, places=places)
    for p in places:
        cmap.set_place_property(p, "shape", {shape: 0.8, "rectangular": 0.2} if shape != "rectangular" else {shape: 1})
        cmap.set_place_property(p, "size", size)
        cmap.set_place_property(p, "appearance", {appearance: 0.7, "meeting_room": 0.3})


@pytest.fixture
def loop_map() -> ConceptualMap:
    """Four rooms with a cycle (hall - a - b - hall) and a dangling kitchen."""
    cmap = ConceptualMap("office")
    add_observed_room(cmap, "hall", ["h1", "h2"], shape="elongated", size="large", appearance="hallway")
    add_observed_room(cmap, "a", ["a1", "a2"], shape="rectangular")
    add_observed_room(cmap, "b", ["b1"])
    add_observed_room(cmap, "k", ["k1"], appearance="kitchen", size="small")
    for x, y in (("hall", "a"), ("a", "b"), ("b", "hall"), ("hall", "k")):
        cmap.connect_rooms(x, y)
    cmap.observe_objects("k", "cereal_box", 1)
    cmap.infer()
    return cmap


# ----------------------------------------------------------------------------- structure
def test_add_room_makes_category_property_and_count_variables():
    cmap = ConceptualMap("office")
    cmap.add_room("r1", places=["p1", "p2"])
    assert cmap.category_var("r1") in cmap.graph
    for k in cmap.properties:
        assert cmap.room_property_var("r1", k) in cmap.graph
    for o in cmap.objects:
        assert cmap.count_var("r1", o) in cmap.graph
    assert cmap.rooms["r1"].places == ["p1", "p2"] and cmap.places["p1"].room == "r1"
    # no evidence: the posterior is the ontology's prior
    np.testing.assert_allclose(cmap.category("r1").probabilities, cmap.ontology.category_prior(), atol=1e-9)
    with pytest.raises(ValueError, match="already exists"):
        cmap.add_room("r1")
    with pytest.raises(ValueError, match="already exists"):
        cmap.add_place("p1")
    assert "2 places" in repr(cmap) and "1 rooms" in repr(cmap)


def test_every_structure_edit_gives_the_beliefs_of_a_fresh_map(loop_map):
    cmap = loop_map
    check_warm(cmap)
    cmap.add_room("c", places=["c1"])
    cmap.set_place_property("c1", "appearance", {"bathroom": 0.9, "office": 0.1})
    cmap.connect_rooms("c", "hall")
    check_warm(cmap)
    cmap.add_place("a3", "a")
    cmap.set_place_property("a3", "size", {"large": 1.0})
    check_warm(cmap)
    cmap.move_place("a3", "b")
    check_warm(cmap)
    cmap.remove_place("a1")
    assert "a1" not in cmap.places and "a1" not in cmap.rooms["a"].places
    check_warm(cmap)
    cmap.disconnect_rooms("a", "b")
    check_warm(cmap)
    cmap.merge_rooms("a", "b")
    check_warm(cmap)
    cmap.split_room("a", "b2", ["a3"])
    check_warm(cmap)
    cmap.remove_room("c")
    check_warm(cmap)
    cmap.clear_place_property("h1", "shape")
    check_warm(cmap)
    cmap.observe_objects("hall", "computer", 0)
    cmap.assert_category("b2", "kitchenette")
    check_warm(cmap)
    aid = cmap.assert_objects("a", "computer", 2)
    cmap.assert_property("a", "size", "small")
    check_warm(cmap)
    cmap.retract_assertion(aid)
    cmap.forget_objects("k", "cereal_box")
    check_warm(cmap)


def test_move_place_to_no_room_and_back_restores_the_beliefs(loop_map):
    before = loop_map.category("a").probabilities.copy()
    loop_map.move_place("a1", None)
    assert loop_map.places["a1"].room is None and "a1" not in loop_map.rooms["a"].places
    check_warm(loop_map)
    loop_map.move_place("a1", "a")
    np.testing.assert_allclose(loop_map.category("a").probabilities, before, atol=TOL)
    loop_map.move_place("a1", "a")  # no-op
    with pytest.raises(QueryError, match="did you mean 'hall'"):
        loop_map.move_place("a1", "hal")
    with pytest.raises(QueryError, match="no place"):
        loop_map.move_place("nowhere", "a")
    with pytest.raises(QueryError, match="no place"):
        loop_map.remove_place("nowhere")


def test_remove_room_keeps_its_places_and_drops_everything_attached(loop_map):
    cmap = loop_map
    cmap.assert_category("k", "kitchen")
    cmap.set_placeholder("phk", "k", 0.5, 1.0)
    cmap.remove_room("k")
    assert "k" not in cmap.rooms
    assert cmap.places["k1"].room is None
    assert not any("k" in c for c in cmap.connections)
    assert not cmap.object_observations and not cmap.assertions and not cmap.placeholders
    assert cmap.category_var("k") not in cmap.graph
    check_warm(cmap)
    with pytest.raises(QueryError, match="no room 'k'"):
        cmap.category("k")


def test_connect_and_disconnect(loop_map):
    cmap = loop_map
    assert cmap.neighbours("hall") == ["a", "b", "k"]
    n = len(cmap.connections)
    cmap.connect_rooms("a", "hall")  # already connected: no-op
    assert len(cmap.connections) == n
    with pytest.raises(ValueError, match="itself"):
        cmap.connect_rooms("a", "a")
    with pytest.raises(QueryError, match="not connected"):
        cmap.disconnect_rooms("a", "k")
    with pytest.raises(QueryError, match="no room"):
        cmap.connect_rooms("a", "zzz")
    cmap.disconnect_rooms("hall", "k")
    assert cmap.neighbours("k") == []


def test_merge_rooms_moves_places_links_observations_assertions_and_placeholders(loop_map):
    cmap = loop_map
    cmap.observe_objects("b", "computer", 1)
    cmap.observe_objects("a", "computer", 2)
    aid = cmap.assert_property("b", "size", "large")
    cmap.set_placeholder("phb", "b", 0.7, 3.0)
    cmap.add_room("d", places=["d1"])
    cmap.connect_rooms("b", "d")
    cmap.merge_rooms("a", "b")
    assert "b" not in cmap.rooms
    assert cmap.rooms["a"].places == ["a1", "a2", "b1"]
    assert cmap.neighbours("a") == ["d", "hall"]
    assert cmap.object_observations[("a", "computer")].detected == 3  # detections add up
    assert cmap.assertions[aid].room == "a"
    assert cmap.placeholders["phb"].room == "a"
    check_warm(cmap)
    with pytest.raises(QueryError):
        cmap.merge_rooms("a", "nope")
    with pytest.raises(ValueError, match="itself"):
        cmap.merge_rooms("a", "a")
    assert "a" in cmap.rooms and cmap.rooms["a"].places == ["a1", "a2", "b1"]


def test_split_room_creates_a_connected_room(loop_map):
    cmap = loop_map
    cmap.split_room("a", "a_east", ["a2"])
    assert cmap.rooms["a"].places == ["a1"] and cmap.rooms["a_east"].places == ["a2"]
    assert "a" in cmap.neighbours("a_east")
    check_warm(cmap)
    with pytest.raises(QueryError, match="not in room"):
        cmap.split_room("a", "a_west", ["h1"])
    assert "a_west" not in cmap.rooms


# ----------------------------------------------------------------------------- significant change
def test_small_property_changes_are_not_significant(loop_map):
    cmap = loop_map
    cmap.change_threshold = 0.05
    res = cmap.infer()
    n_hist = len(cmap.history)
    old = cmap.places["a1"].properties["size"].copy()
    small = old.copy()
    small[0] += 0.02
    assert cmap.set_place_property("a1", "size", small) is False
    np.testing.assert_array_equal(cmap.places["a1"].properties["size"], old)
    assert not cmap.needs_inference
    assert cmap.infer() is res  # cached, no inference
    assert len(cmap.history) == n_hist
    # forced updates go in even when small
    assert cmap.set_place_property("a1", "size", small, force=True) is True
    assert cmap.needs_inference
    cmap.infer()
    assert len(cmap.history) == n_hist + 1
    big = np.array([0.8, 0.1, 0.1])
    assert cmap.set_place_property("a1", "size", big) is True
    cmap.infer()
    assert len(cmap.history) == n_hist + 2
    assert "size of place a1 changed" in cmap.history[-1].trigger


def test_history_records_every_room_on_every_inference_event(loop_map):
    cmap = loop_map
    n = len(cmap.history)
    for _ in range(3):
        cmap.category("a")
        cmap.object_predictions()
    assert len(cmap.history) == n  # queries alone trigger nothing
    cmap.infer(force=True)
    assert len(cmap.history) == n + 1 and cmap.history[-1].trigger == "forced"
    cmap.observe_objects("a", "computer", 1)
    cmap.infer(record=False)
    assert len(cmap.history) == n + 1
    cmap.observe_objects("a", "computer", 2)
    cmap.category("a")
    ev = cmap.history[-1]
    assert isinstance(ev, HistoryEvent) and ev.index == len(cmap.history) - 1
    assert [e.index for e in cmap.history] == list(range(len(cmap.history)))
    assert set(ev.rooms) == set(cmap.rooms)
    for r, b in ev.rooms.items():
        assert set(b) == {"category", "properties", "objects"}
        assert set(b["category"]) == set(cmap.categories)
        assert math.isclose(sum(b["category"].values()), 1.0, abs_tol=1e-9)
        assert set(b["properties"]) == set(cmap.properties)
        assert set(b["objects"]) == set(cmap.objects)
        # compact history: each room as last recorded, within history_tolerance of its belief now
        assert b["category"] == pytest.approx(cmap.category(r).as_dict(), abs=cmap.history_tolerance)
    assert ev.rooms["a"]["objects"]["computer"] == pytest.approx(cmap.object_presence("a", "computer"), abs=1e-3)
    # the history shows the evolution: the computer observation moved room a's belief
    assert cmap.history[-1].rooms["a"]["objects"]["computer"] > cmap.history[0].rooms["a"]["objects"]["computer"]


def test_empty_map_infers_nothing():
    cmap = ConceptualMap("office")
    assert cmap.infer() is None and cmap.snapshot() == {} and cmap.map_labels() == {}
    assert cmap.history == []


# ----------------------------------------------------------------------------- observations
def test_place_property_input_forms_and_errors():
    cmap = ConceptualMap("office")
    cmap.add_room("r", places=["p"])
    cmap.set_place_property("p", "size", [1, 2, 1])  # list in value order, normalised
    np.testing.assert_allclose(cmap.places["p"].properties["size"], [0.25, 0.5, 0.25])
    cmap.set_place_property("p", "Shape", "square")  # one value: 0.9 on it
    np.testing.assert_allclose(cmap.places["p"].properties["shape"], [0.05, 0.05, 0.9])
    assert cmap.place_property("p", "shape").map() == "square"
    with pytest.raises(QueryError, match="did you mean 'medium'"):
        cmap.set_place_property("p", "size", {"medum": 1.0})
    with pytest.raises(QueryError, match="3 values"):
        cmap.set_place_property("p", "size", [1, 0])
    with pytest.raises(QueryError, match="non-negative"):
        cmap.set_place_property("p", "size", [1, -1, 0])
    with pytest.raises(QueryError, match="non-negative"):
        cmap.set_place_property("p", "size", [0, 0, 0])
    with pytest.raises(QueryError, match="did you mean 'size'"):
        cmap.set_place_property("p", "sise", [1, 0, 0])
    with pytest.raises(QueryError, match="no 'appearance' observation"):
        cmap.place_property("p", "appearance")
    with pytest.raises(QueryError, match="no 'appearance' observation"):
        cmap.clear_place_property("p", "appearance")


def test_properties_of_a_roomless_place_do_not_touch_any_room():
    cmap = ConceptualMap("office")
    cmap.add_room("r")
    cmap.add_place("loose")
    cmap.set_place_property("loose", "appearance", {"kitchen": 1.0})
    np.testing.assert_allclose(cmap.category("r").probabilities, cmap.ontology.category_prior(), atol=1e-9)
    cmap.move_place("loose", "r")
    assert cmap.category("r").map() == "kitchen"


def test_object_observations_move_presence_and_category():
    cmap = ConceptualMap("office")
    for r in ("none", "unseen", "seen"):
        cmap.add_room(r, places=[f"{r}.p"])
        cmap.set_place_property(f"{r}.p", "appearance", {"kitchen": 0.5, "office": 0.5})
    cmap.observe_objects("unseen", "cereal box", 0)  # synonym-free label with a space
    cmap.observe_objects("seen", "cereal", 2)  # synonym
    p = {r: cmap.object_presence(r, "cereal_box") for r in cmap.rooms}
    assert p["unseen"] < p["none"] < p["seen"]
    assert p["seen"] > 2 * p["none"]  # detector tp = tn = 0.8: two detections are strong, not certain, evidence
    assert cmap.expected_count("seen", "cereal_box") > cmap.expected_count("none", "cereal_box")
    assert cmap.category("seen")["kitchen"] > cmap.category("none")["kitchen"] > cmap.category("unseen")["kitchen"]
    assert cmap.object_observations[("seen", "cereal_box")].detected == 2
    # a new observation replaces the old one; forgetting restores the unobserved belief
    cmap.observe_objects("seen", "cereal_box", 0)
    assert cmap.object_presence("seen", "cereal_box") == pytest.approx(p["unseen"], abs=TOL)
    cmap.forget_objects("seen", "cereal_box")
    assert cmap.object_presence("seen", "cereal_box") == pytest.approx(p["none"], abs=TOL)
    cmap.forget_objects("seen", "cereal_box")  # nothing to forget: no-op
    with pytest.raises(QueryError, match="no room"):
        cmap.forget_objects("sen", "cereal_box")
    with pytest.raises(QueryError, match="did you mean 'computer'"):
        cmap.observe_objects("seen", "compuer", 1)
    with pytest.raises(QueryError, match=">= 0"):
        cmap.observe_objects("seen", "computer", -1)
    dist = cmap.object_count("none", "computer")
    assert dist.states[-1] == f"{cmap.max_count}+" and len(dist) == cmap.max_count + 1


def test_object_predictions_cover_every_room_and_class(loop_map):
    preds = loop_map.object_predictions()
    assert set(preds) == set(loop_map.rooms)
    for r, objs in preds.items():
        assert set(objs) == set(loop_map.objects)
        for o, v in objs.items():
            assert 0.0 <= v["p_present"] <= 1.0 and v["expected_count"] >= 0.0
            assert v["p_present"] == pytest.approx(loop_map.object_presence(r, o))
            assert v["expected_count"] == pytest.approx(loop_map.expected_count(r, o))
            # E[N] >= P(N >= 1) for a count variable
            assert v["expected_count"] >= v["p_present"] - 1e-12


def test_object_subset_and_settings_validation():
    cmap = ConceptualMap("office", objects=["computer", "robot"], max_count=4)
    cmap.add_room("r")
    assert cmap.objects == ["computer", "robot"]
    assert len(cmap.object_count("r", "computer")) == 5
    with pytest.raises(QueryError, match="no object"):
        cmap.object_presence("r", "book")  # in the ontology, but not modelled in this map
    with pytest.raises(ValueError, match="max_count"):
        ConceptualMap("office", max_count=0)
    with pytest.raises(KeyError):
        ConceptualMap("office", objects=["unicorn"])


# ----------------------------------------------------------------------------- assertions
def test_the_three_assertion_kinds_and_retraction():
    cmap = ConceptualMap("office")
    add_observed_room(cmap, "r", ["p1", "p2"])
    base = cmap.category("r")
    a1 = cmap.assert_category("r", "kitchenette")  # synonym of kitchen
    assert cmap.assertions[a1].kind == "category"
    assert cmap.category("r")["kitchen"] > base["kitchen"]
    cmap.retract_assertion(a1)
    np.testing.assert_allclose(cmap.category("r").probabilities, base.probabilities, atol=TOL)
    a2 = cmap.assert_objects("r", "computer", "absent")
    assert cmap.object_presence("r", "computer") < 0.5
    a3 = cmap.assert_property("r", "size", "large")
    assert cmap.room_property("r", "size")["large"] > 0.5
    assert len({a1, a2, a3}) == 3 and set(cmap.assertions) == {a2, a3}
    assert cmap.assertions[a3].target == "size" and cmap.assertions[a2].target == "computer"
    cmap.retract_assertion(a2)
    cmap.retract_assertion(a3)
    np.testing.assert_allclose(cmap.category("r").probabilities, base.probabilities, atol=TOL)
    # an abstract class: all offices gain
    cmap.assert_category("r", "office")
    offices = ("single_office", "double_office", "professors_office")
    assert sum(cmap.category("r")[c] for c in offices) > sum(base[c] for c in offices)
    with pytest.raises(QueryError, match="did you mean 'kitchen'"):
        cmap.assert_category("r", "kitchn")
    with pytest.raises(ValueError):
        cmap.assert_objects("r", "computer", "lots")
    with pytest.raises(ValueError):
        cmap.assert_objects("r", "computer", -2)
    with pytest.raises(KeyError):
        cmap.assert_property("r", "size", "gigantic")
    with pytest.raises(QueryError, match="no assertion"):
        cmap.retract_assertion("assertion99")


def test_count_assertion_forms():
    cmap = ConceptualMap("office")
    for r in ("ref", "books", "staplers", "robots", "no_tp"):
        cmap.add_room(r)
    cmap.assert_objects("books", "book", "present")
    cmap.assert_objects("staplers", "stapler", 3)
    cmap.assert_objects("robots", "robot", "2")
    cmap.assert_objects("no_tp", "toilet_paper", "absent")
    assert cmap.object_presence("books", "book") > 0.5 > cmap.object_presence("ref", "book")
    assert cmap.object_presence("no_tp", "toilet_paper") < cmap.object_presence("ref", "toilet_paper")
    assert cmap.object_count("staplers", "stapler").map() == "3"
    assert cmap.object_count("robots", "robot").map() == "2"


# ----------------------------------------------------------------------------- placeholders
def test_placeholder_probabilities():
    cmap = ConceptualMap("office", placeholder_space_scale=4.0)
    add_observed_room(cmap, "hall", ["h"], shape="elongated", appearance="hallway")
    cmap.set_placeholder("ph", "hall", doorway=0.3, associated_space=2.0)
    p_ph = 1 - math.exp(-2.0 / 4.0)
    assert cmap.placeholder_room_probability("ph") == pytest.approx(p_ph * 0.7 + 0.3)
    leads = cmap.placeholder_categories("ph")
    p_r = cmap.placeholder_room_probability("ph")
    assert set(leads) == set(cmap.categories)
    assert all(0.0 <= v <= p_r + 1e-12 for v in leads.values())
    # the categories are not exclusive (two new rooms of different kinds): p(r) <= sum <= 1.5 p(r)
    assert p_r - 1e-9 <= sum(leads.values()) <= 1.5 * p_r + 1e-9
    # update in place; zero case
    cmap.set_placeholder("ph", "hall", doorway=0.0, associated_space=0.0)
    assert len(cmap.placeholders) == 1
    assert cmap.placeholder_room_probability("ph") == 0.0
    assert all(v == 0.0 for v in cmap.placeholder_categories("ph").values())
    cmap.set_placeholder("ph", "hall", doorway=1.0, associated_space=0.0)
    assert cmap.placeholder_room_probability("ph") == 1.0
    with pytest.raises(ValueError, match="doorway"):
        cmap.set_placeholder("bad", "hall", doorway=1.5, associated_space=0.0)
    with pytest.raises(ValueError, match="associated space"):
        cmap.set_placeholder("bad", "hall", doorway=0.5, associated_space=-1.0)
    with pytest.raises(QueryError, match="no room"):
        cmap.set_placeholder("bad", "hal", doorway=0.5, associated_space=1.0)
    assert "bad" not in cmap.placeholders
    cmap.remove_placeholder("ph")
    with pytest.raises(QueryError, match="no placeholder"):
        cmap.placeholder_categories("ph")
    with pytest.raises(QueryError, match="no placeholder"):
        cmap.remove_placeholder("ph")


def test_placeholder_predictions_follow_the_room_belief():
    cmap = ConceptualMap("office")
    cmap.add_room("r", places=["p"])
    cmap.set_place_property("p", "appearance", {"hallway": 1.0})
    cmap.set_placeholder("ph", "r", doorway=1.0, associated_space=0.0)
    from_hall = cmap.placeholder_categories("ph")
    cmap.set_place_property("p", "appearance", {"bathroom": 1.0})
    from_bath = cmap.placeholder_categories("ph")
    assert from_hall != from_bath
    # behind a hallway an office is more likely than behind a bathroom
    assert from_hall["single_office"] > from_bath["single_office"]


# ----------------------------------------------------------------------------- what-if, explain
def test_what_if_leaves_the_map_unchanged(loop_map):
    cmap = loop_map
    before = cmap.to_dict(history=False)
    n_hist = len(cmap.history)
    other = cmap.what_if({"a": "kitchen", "b.computer": 3, "hall.size": "small"})
    assert other.category("a")["kitchen"] == pytest.approx(1.0)
    assert other.object_count("b", "computer").map() == "3"
    assert other.room_property("hall", "size")["small"] == pytest.approx(1.0)
    assert other.category("hall").as_dict() != cmap.category("hall").as_dict()
    assert cmap.to_dict(history=False) == before and len(cmap.history) == n_hist
    assert not cmap.needs_inference
    # the copy is a map of its own: editing it leaves the original alone
    other.add_room("new", places=["n1"])
    other.connect_rooms("new", "a")
    other.observe_objects("a", "robot", 2)
    other.assert_category("b", "bathroom")
    other.set_placeholder("phx", "a", 0.5, 1.0)
    other.move_place("a1", "new")
    other.set_place_property("a2", "size", {"small": 1.0})
    other.category("new")
    assert cmap.to_dict(history=False) == before and len(cmap.history) == n_hist
    check_warm(cmap)
    with pytest.raises(QueryError, match="did you mean 'kitchen'"):
        cmap.what_if({"a": "kitchn"})
    with pytest.raises(QueryError, match="object or property"):
        cmap.what_if({"a.compuuter": 1})
    with pytest.raises(QueryError, match=">= 0"):
        cmap.what_if({"a.computer": -1})
    with pytest.raises(QueryError, match="did you mean 'hall'"):
        cmap.what_if({"halll": "kitchen"})


def test_explain_has_a_row_per_evidence_source_with_sensible_signs(loop_map):
    cmap = loop_map
    cmap.assert_category("k", "kitchenette")
    cmap.observe_objects("k", "toilet_paper", 0)
    cmap.assert_property("k", "size", "small")
    exp = cmap.explain("k")
    assert isinstance(exp, Explanation) and exp.room == "k"
    assert exp.map_category == "kitchen" and exp.runner_up != "kitchen"
    sources = {r.source for r in exp.rows}
    kinds = [r.kind for r in exp.rows]
    assert "category prior" in sources
    for prop in ("shape", "size", "appearance"):
        assert f"{prop} of k1" in sources
    assert "cereal_box: 1 seen" in sources and "toilet_paper: 0 seen" in sources
    assert "room size (asserted)" in sources
    assert any(r.kind == "assertion" and "kitchenette" in r.source for r in exp.rows)
    assert "neighbour hall" in sources
    assert kinds.count("connectivity") == len(cmap.neighbours("k"))
    rows = {r.source: r for r in exp.rows}
    for r in exp.rows:
        assert isinstance(r, EvidenceRow)
        assert sum(r.likelihood.values()) == pytest.approx(1.0)
        lik = r.likelihood
        assert r.llr == pytest.approx(math.log(lik[exp.map_category]) - math.log(lik[exp.runner_up]))
    # kitchen-like appearance, a cereal box and "kitchenette" all support the winner
    assert rows["appearance of k1"].llr > 0
    assert rows["cereal_box: 1 seen"].llr > 0
    assert rows["appearance of k1"].strongest()[0] == "kitchen"
    assert next(r for r in exp.rows if r.kind == "assertion").llr > 0
    # the LLRs add up: log posterior ratio = sum of the sources' LLRs (tree-shaped evidence + BP)
    total = sum(r.llr for r in exp.rows)
    post = exp.posterior
    assert total == pytest.approx(math.log(post[exp.map_category] / post[exp.runner_up]), abs=1e-6)
    text = exp.table()
    assert text.splitlines()[0].startswith("room k: kitchen")
    assert "neighbour hall" in text
    d = exp.as_dict()
    assert d["map"] == "kitchen" and len(d["sources"]) == len(exp.rows)
    with pytest.raises(QueryError, match="no room"):
        cmap.explain("kk")


def test_explain_rows_against_the_winner_are_negative():
    cmap = ConceptualMap("office")
    cmap.add_room("o", places=["p"])
    cmap.set_place_property("p", "appearance", {"lab": 1.0})
    cmap.observe_objects("o", "robot", 2)
    cmap.observe_objects("o", "computer", 6)  # many computers argue for a computer lab
    exp = cmap.explain("o")
    rows = {r.source: r for r in exp.rows}
    assert (exp.map_category, exp.runner_up) == ("robot_lab", "computer_lab")
    assert rows["robot: 2 seen"].llr > 0
    assert rows["computer: 6 seen"].llr < 0
    assert rows["computer: 6 seen"].strongest()[0] == "computer_lab"
    # a source that does not separate the two (same lab appearance row) has LLR 0
    assert rows["appearance of p"].llr == pytest.approx(0.0, abs=1e-9)


# ----------------------------------------------------------------------------- names
def test_name_resolution():
    cmap = ConceptualMap("office")
    assert cmap.resolve_category("Professor's office") == "professors_office"
    assert cmap.resolve_category("corridor") == "hallway"
    with pytest.raises(QueryError, match="categories"):
        cmap.resolve_category("office")  # abstract: several categories
    with pytest.raises(QueryError, match="did you mean 'kitchen'"):
        cmap.resolve_category("kitchn")
    assert cmap.resolve_object("PC") == "computer"
    with pytest.raises(QueryError, match="did you mean 'stapler'"):
        cmap.resolve_object("stapl")


# ----------------------------------------------------------------------------- home ontology
def test_home_ontology_map():
    cmap = ConceptualMap("home")
    assert "living_room" in cmap.categories and "refrigerator" in cmap.objects
    cmap.add_room("k", places=["k1"])
    cmap.add_room("b", places=["b1"])
    cmap.connect_rooms("k", "b")
    cmap.set_place_property("k1", "size", {"medium": 1.0})
    cmap.observe_objects("k", "refrigerator", 1)
    cmap.observe_objects("k", "oven", 1)
    cmap.observe_objects("b", "bed", 1)
    cmap.observe_objects("b", "pillow", 2)
    labels = cmap.map_labels()
    assert labels == {"k": "kitchen", "b": "bedroom"}
    assert cmap.query("P(toaster in k)") > cmap.query("P(toaster in b)")
    assert cmap.query("P(bedroom | b)") == pytest.approx(cmap.category("b")["bedroom"])
    check_warm(cmap)


# ----------------------------------------------------------------------------- random maps
@st.composite
def random_maps(draw):
    n_rooms = draw(st.integers(1, 5))
    seed = draw(st.integers(0, 2**31 - 1))
    return n_rooms, seed


def build_random(n_rooms: int, seed: int) -> ConceptualMap:
    rng = np.random.default_rng(seed)
    cmap = ConceptualMap("office", max_count=6)
    for r in range(n_rooms):
        places = [f"r{r}p{i}" for i in range(rng.integers(0, 3))]
        cmap.add_room(f"r{r}", places=places)
        for p in places:
            for k in ("shape", "size", "appearance"):
                if rng.random() < 0.7:
                    n = len(cmap.ontology.property_values(k))
                    vec = rng.dirichlet(np.full(n, 0.3))
                    vec[rng.integers(n)] += 1e-3  # never all zero
                    cmap.set_place_property(p, k, vec)
    for r in range(1, n_rooms):
        cmap.connect_rooms(f"r{r}", f"r{rng.integers(r)}")
    if n_rooms > 2 and rng.random() < 0.5:
        cmap.connect_rooms("r0", f"r{n_rooms - 1}") if f"r{n_rooms - 1}" not in cmap.neighbours("r0") else None
    for r in range(n_rooms):
        if rng.random() < 0.5:
            cmap.observe_objects(f"r{r}", cmap.objects[rng.integers(len(cmap.objects))], int(rng.integers(0, 4)))
        if rng.random() < 0.3:
            cmap.assert_category(f"r{r}", cmap.categories[rng.integers(len(cmap.categories))])
        if rng.random() < 0.3:
            cmap.set_placeholder(f"ph{r}", f"r{r}", float(rng.random()), float(rng.random() * 10))
    return cmap


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_maps())
def test_random_maps_give_normalised_finite_beliefs(spec):
    cmap = build_random(*spec)
    for r in cmap.rooms:
        for dist in [cmap.category(r), *(cmap.room_property(r, k) for k in cmap.properties),
                     *(cmap.object_count(r, o) for o in cmap.objects)]:
            p = dist.probabilities
            assert np.all(np.isfinite(p)) and np.all(p >= 0)
            assert p.sum() == pytest.approx(1.0, abs=1e-9)
            assert 0.0 <= dist.entropy() <= math.log(len(p)) + 1e-9
        for o in cmap.objects:
            assert 0.0 <= cmap.object_presence(r, o) <= 1.0
    for h in cmap.placeholders:
        p_r = cmap.placeholder_room_probability(h)
        leads = cmap.placeholder_categories(h)
        assert 0.0 <= p_r <= 1.0
        assert all(0.0 <= v <= p_r + 1e-12 for v in leads.values())
        assert sum(leads.values()) <= 1.5 * p_r + 1e-9


def test_distribution_type_of_answers(loop_map):
    d = loop_map.category("k")
    assert isinstance(d, Distribution) and d.variable == "k.category"
    assert d.states == tuple(loop_map.categories) == tuple(d.keys())


def test_state_records_and_variable_names(loop_map):
    from semgraph.conceptual import Assertion, ObjectObservation, Place, Placeholder, Room
    from semgraph.conceptual.mapfile import map_to_dict

    cmap = loop_map
    aid = cmap.assert_property("a", "size", "large")
    cmap.set_placeholder("ph", "hall", 0.5, 1.0)
    assert isinstance(cmap.rooms["a"], Room) and cmap.rooms["a"] == Room("a", ["a1", "a2"])
    assert isinstance(cmap.places["a1"], Place) and set(cmap.places["a1"].properties) == {"shape", "size",
                                                                                          "appearance"}
    assert cmap.object_observations[("k", "cereal_box")] == ObjectObservation("k", "cereal_box", 1)
    assert cmap.assertions[aid] == Assertion(aid, "a", "property", "large", "size")
    assert cmap.placeholders["ph"] == Placeholder("ph", "hall", 0.5, 1.0)
    assert cmap.place_var("a1", "size") == "a1.size" and cmap.place_var("a1", "size") in cmap.graph
    assert cmap.count_var("a", "book") == "a.count.book" and cmap.room_property_var("a", "size") == "a.property.size"
    assert map_to_dict(cmap, beliefs=False) == cmap.to_dict(beliefs=False)


def random_edit(cmap: ConceptualMap, rng: np.random.Generator, step: int) -> None:
    """One random structure or observation edit (always valid)."""
    rooms = sorted(cmap.rooms)
    kind = rng.integers(10) if rooms else 0

    def pick(seq):
        return seq[int(rng.integers(len(seq)))]

    if kind == 0 or len(rooms) < 2:
        room = f"n{step}"
        cmap.add_room(room, places=[f"{room}.p"])
        cmap.set_place_property(f"{room}.p", "appearance", rng.dirichlet(np.ones(7)) + 1e-3)
        if rooms:
            cmap.connect_rooms(room, pick(rooms))
    elif kind == 1:
        a, b = rng.choice(len(rooms), 2, replace=False)
        cmap.connect_rooms(rooms[a], rooms[b])
    elif kind == 2 and cmap.connections:
        cmap.disconnect_rooms(*sorted(pick(sorted(sorted(c) for c in cmap.connections))))
    elif kind == 3 and cmap.places:
        cmap.set_place_property(pick(sorted(cmap.places)), pick(["shape", "size"]), rng.dirichlet(np.ones(3)) + 1e-3)
    elif kind == 4 and cmap.places:
        cmap.move_place(pick(sorted(cmap.places)), pick([*rooms, None]))
    elif kind == 5:
        a, b = rng.choice(len(rooms), 2, replace=False)
        cmap.merge_rooms(rooms[a], rooms[b])
    elif kind == 6:
        room = pick(rooms)
        places = cmap.rooms[room].places
        cmap.split_room(room, f"s{step}", places[: len(places) // 2])
    elif kind == 7 and len(rooms) > 2:
        cmap.remove_room(pick(rooms))
    elif kind == 8:
        cmap.observe_objects(pick(rooms), pick(cmap.objects), int(rng.integers(0, 3)))
    elif kind == 9:
        if cmap.assertions and rng.random() < 0.4:
            cmap.retract_assertion(pick(sorted(cmap.assertions)))
        else:
            cmap.assert_category(pick(rooms), pick(cmap.categories))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1))
def test_random_edit_sequences_warm_start_like_a_fresh_build(seed):
    rng = np.random.default_rng(seed)
    cmap = ConceptualMap("office", max_count=4)
    for step in range(14):
        random_edit(cmap, rng, step)
        if step % 3 == 2:
            cmap.infer()  # warm start from the state of the previous edits
    check_warm(cmap)


def oscillating_map(bp_options=None) -> ConceptualMap:
    """Seed 148 of the random edits: 5 rooms, 7 links, where undamped parallel BP oscillates."""
    rng = np.random.default_rng(148)
    cmap = ConceptualMap("office", max_count=4, bp_options=bp_options)
    cmap.exact_max_rooms = 0  # BP's own fallback is under test (small loopy maps are otherwise solved exactly)
    for step in range(20):
        random_edit(cmap, rng, step)
        if step % 2 == 1:
            cmap.infer()
    return cmap


def test_inference_falls_back_to_damping_when_plain_bp_oscillates():
    import warnings

    from semgraph.chaingraph import NonConvergenceWarning

    with pytest.warns(NonConvergenceWarning):  # the plain schedule, asked for explicitly, oscillates
        plain = oscillating_map({"schedule": "parallel"})
    assert not plain.infer().converged  # the cached result of the last (oscillating) run
    with warnings.catch_warnings():
        warnings.simplefilter("error", NonConvergenceWarning)
        cmap = oscillating_map()  # default options: damped restart, converges
        res = cmap.infer(force=True)
        assert res.converged
        check_warm(cmap)
    damped = oscillating_map({"damping": 0.5})
    assert_same_beliefs(cmap, damped)
