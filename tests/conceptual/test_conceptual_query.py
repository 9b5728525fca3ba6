"""The textual query language (semgraph.conceptual.query) and the Distribution type."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from semgraph.chaingraph.distribution import did_you_mean
from semgraph.conceptual import ConceptualMap, Distribution, QueryError, evaluate_query
from semgraph.conceptual.query import answer_to_json, format_answer


@pytest.fixture(scope="module")
def smap() -> ConceptualMap:
    cmap = ConceptualMap("office")
    cmap.add_room("hall", places=["h1"])
    cmap.set_place_property("h1", "appearance", {"hallway": 1.0})
    cmap.set_place_property("h1", "shape", {"elongated": 1.0})
    cmap.add_room("room2", places=["k1"])
    cmap.set_place_property("k1", "appearance", {"kitchen": 1.0})
    cmap.set_place_property("k1", "size", {"small": 1.0})
    cmap.add_room("room3", places=["o1"])
    cmap.set_place_property("o1", "appearance", {"office": 1.0})
    cmap.set_place_property("o1", "size", {"medium": 1.0})
    cmap.connect_rooms("hall", "room2")
    cmap.connect_rooms("hall", "room3")
    cmap.observe_objects("room3", "computer", 1)
    cmap.set_placeholder("ph7", "hall", doorway=0.9, associated_space=3.0)
    cmap.infer()
    return cmap


# ----------------------------------------------------------------------------- Distribution
def test_distribution_accessors():
    d = Distribution(("a", "b", "c"), np.array([0.2, 0.5, 0.3]), "x.category")
    assert d.map() == "b" and d["c"] == pytest.approx(0.3) and len(d) == 3 and list(d) == ["a", "b", "c"]
    assert d.entropy() == pytest.approx(-(0.2 * math.log(0.2) + 0.5 * math.log(0.5) + 0.3 * math.log(0.3)))
    assert d.as_dict() == {"a": 0.2, "b": 0.5, "c": 0.3}
    assert d.top(2) == [("b", 0.5), ("c", 0.3)]
    assert "x.category" in repr(d) and "b: 0.500" in repr(d)
    with pytest.raises(QueryError, match="no value 'bb' — did you mean 'b'"):
        d["bb"]
    with pytest.raises(ValueError):
        d.probabilities[0] = 1.0  # read-only
    with pytest.raises(ValueError, match="2 values but 3"):
        Distribution(("a", "b"), np.ones(3) / 3)
    # ties: first value; a point mass has zero entropy
    assert Distribution(("a", "b"), np.array([0.5, 0.5])).map() == "a"
    assert Distribution(("a", "b"), np.array([1.0, 0.0])).entropy() == 0.0


def test_did_you_mean_lists_close_matches():
    err = did_you_mean("category", "kitchn", ["kitchen", "hallway", "bathroom"])
    assert isinstance(err, QueryError)
    assert "no category 'kitchn' — did you mean 'kitchen'?" in str(err)
    assert "known: bathroom, hallway, kitchen" in str(err)
    assert "did you mean" not in str(did_you_mean("room", "zzz", ["room1"]))


# ----------------------------------------------------------------------------- every query form
def test_category_given_room(smap):
    p = smap.query("P(kitchen | room2)")
    assert isinstance(p, float) and p == pytest.approx(smap.category("room2")["kitchen"])
    assert smap.query("  P( Kitchenette|room2 ) ") == pytest.approx(p)  # synonyms, case, spaces
    assert smap.query("P(professor's office | room3)") == pytest.approx(smap.category("room3")["professors_office"])
    assert evaluate_query(smap, "P(kitchen | room2)") == pytest.approx(p)


def test_room_distribution(smap):
    d = smap.query("P(room2)")
    assert isinstance(d, Distribution) and d.map() == "kitchen"
    assert d.as_dict() == smap.query("P(room2.category)").as_dict()
    assert smap.query("P(room2 = kitchen)") == pytest.approx(d["kitchen"])
    assert smap.query("P(room2.category = kitchen)") == pytest.approx(d["kitchen"])


def test_room_property_queries(smap):
    d = smap.query("P(room3.size)")
    assert isinstance(d, Distribution) and d.map() == "medium"
    assert smap.query("P(room3.size = medium)") == pytest.approx(d["medium"])
    assert smap.query("P(room3.Size = Medium)") == pytest.approx(d["medium"])


def test_object_queries(smap):
    p = smap.query("P(computer in room3)")
    assert p == pytest.approx(smap.object_presence("room3", "computer"))
    assert smap.query("P(cereal box in room2)") == pytest.approx(smap.object_presence("room2", "cereal_box"))
    assert smap.query("P(cereal_box in room2)") > smap.query("P(cereal_box in room3)")
    e = smap.query("E(computer in room3)")
    assert e == pytest.approx(smap.expected_count("room3", "computer"))
    counts = smap.query("P(room3.computer)")
    assert isinstance(counts, Distribution) and counts.variable == "room3.count.computer"
    assert smap.query("P(room3.computer = 1)") == pytest.approx(counts["1"])
    assert smap.query("P(room3.computer = 99)") == pytest.approx(counts[f"{smap.max_count}+"])


def test_placeholder_query(smap):
    leads = smap.placeholder_categories("ph7")
    assert smap.query("P(ph7 leads_to single_office)") == pytest.approx(leads["single_office"])
    assert smap.query("P(ph7 -> single office)") == pytest.approx(leads["single_office"])
    assert smap.query("P(ph7 leadsto corridor)") == pytest.approx(leads["hallway"])


def test_map_labels_query(smap):
    assert smap.query("MAP") == smap.map_labels() == smap.query("map()")
    assert smap.query("MAP")["room2"] == "kitchen"


def test_what_if_queries_leave_the_map_unchanged(smap):
    before = smap.to_dict(history=False)
    n_hist = len(smap.history)
    p0 = smap.query("P(room3 = professors_office)")
    p1 = smap.query("P(room3 = professors_office | room3.computer = 1)")
    p3 = smap.query("P(room3 = professors_office | room3.computer = 3)")
    assert p1 != p3 and p0 != p1
    # hard evidence on the neighbour moves the hall
    assert smap.query("P(hallway | hall)") != smap.query("P(hall = hallway | room2 = bathroom)")
    assert smap.query("P(room2 = kitchen | room2.size = large, room2.cereal_box = 0)") != pytest.approx(
        smap.query("P(room2 = kitchen)"), abs=1e-9)
    assert smap.query("P(cereal_box in room2 | room2 = kitchen)") > smap.query("P(cereal_box in room2)")
    assert smap.query("E(computer in room3 | room3 = computer_lab)") > smap.query("E(computer in room3)")
    d = smap.query("P(room3 | room3.size = large)")
    assert isinstance(d, Distribution)
    assert smap.query("P(room3.size = large | room3 = conference_hall)") > smap.query("P(room3.size = large)")
    assert smap.query("P(ph7 leads_to single_office | hall = bathroom)") != smap.query(
        "P(ph7 leads_to single_office)")
    assert smap.to_dict(history=False) == before
    assert len(smap.history) == n_hist
    assert smap.query("P(room3 = professors_office)") == p0


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize("query, message", [
    ("", "empty query"),
    ("   ", "empty query"),
    ("kitchen room2", "cannot parse"),
    ("Q(kitchen | room2)", "cannot parse"),
    ("P(kitchen | room2", "cannot parse"),
    ("P()", "nothing to ask"),
    ("P( | room2)", "nothing to ask"),
    ("P(kitchen | room2, room3)", "needs a value"),
    ("P(room2 | room3)", "needs a value"),
    ("E(room2)", "expected count"),
    ("P(a b c)", "cannot parse"),
    ("P(kitchn | room2)", "did you mean 'kitchen'"),
    ("P(kitchen | room9)", "no room 'room9' — did you mean 'room"),
    ("P(room9)", "no room 'room9'"),
    ("P(compuer in room3)", "did you mean 'computer'"),
    ("E(computer in rom3)", "did you mean 'room3'"),
    ("P(ph8 leads_to kitchen)", "did you mean 'ph7'"),
    ("P(ph7 leads_to kitchn)", "did you mean 'kitchen'"),
    ("P(room3.sise)", "did you mean 'size'"),
    ("P(room3.size = huge)", "no value of property 'size' 'huge'"),
    ("P(room3.size = medum)", "did you mean 'medium'"),
    ("P(room3.computer = many)", "whole number"),
    ("P(room3.computer = -1)", "whole number"),
    ("P(room3 = kitchn)", "did you mean 'kitchen'"),
    ("P(room3 = kitchen | room3.computer = lots)", "whole number"),
    ("P(room3 = kitchen | room3.compter = 1)", "object or property"),
    ("P(room3 = kitchen | room3 = kitchn)", "did you mean 'kitchen'"),
])
def test_malformed_queries_and_unknown_names(smap, query, message):
    with pytest.raises(QueryError, match=message.replace("(", "\\(").replace(")", "\\)")):
        smap.query(query)


# ----------------------------------------------------------------------------- rendering
def test_answer_rendering(smap):
    assert format_answer(0.123456789) == "0.123457"
    text = format_answer(smap.query("P(room2)"))
    assert text.splitlines()[0].split()[0] == "kitchen"  # sorted by probability
    assert len(text.splitlines()) == len(smap.categories)
    assert "room2" in format_answer(smap.query("MAP"))
    j = answer_to_json(smap.query("P(room2)"))
    assert j["map"] == "kitchen" and j["variable"] == "room2.category"
    assert sum(j["distribution"].values()) == pytest.approx(1.0) and j["entropy"] > 0
    assert answer_to_json(0.5) == {"value": 0.5}
    assert answer_to_json(smap.query("MAP"))["map_labels"]["room2"] == "kitchen"
    json.dumps(j)  # serialisable
