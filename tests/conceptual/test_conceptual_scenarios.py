"""Acceptance scenarios of the conceptual map (Pronobis & Jensfelt 2012, Sec. VIII) with the bundled
office ontology, through the public API."""

from __future__ import annotations

import numpy as np
import pytest

from semgraph.conceptual import ConceptualMap

OFFICES = ("single_office", "double_office", "professors_office")


def office_room(cmap: ConceptualMap, room: str, places=("a", "b"), size="medium", shape="square",
                appearance="office") -> None:
    cmap.add_room(room, places=[f"{room}.{p}" for p in places])
    for p in places:
        pid = f"{room}.{p}"
        cmap.set_place_property(pid, "size", {size: 1.0})
        cmap.set_place_property(pid, "shape", {shape: 1.0})
        cmap.set_place_property(pid, "appearance", {appearance: 1.0})


def test_medium_square_office_is_double_office_until_told_it_has_one_computer():
    cmap = ConceptualMap("office")
    office_room(cmap, "room3")
    before = cmap.category("room3")
    assert before.map() == "double_office"
    cmap.assert_objects("room3", "computer", 1)
    after = cmap.category("room3")
    assert after.map() == "professors_office"
    assert after["professors_office"] > before["professors_office"]
    assert cmap.query("P(professor's office | room3)") == pytest.approx(after["professors_office"])


def test_lab_appearance_with_an_observed_robot_is_a_robot_lab():
    cmap = ConceptualMap("office")
    cmap.add_room("lab1", places=["p"])
    cmap.set_place_property("p", "appearance", {"lab": 1.0})
    cmap.observe_objects("lab1", "robot", 1)
    assert cmap.category("lab1").map() == "robot_lab"


def test_hallway_neighbours_stay_offices_through_connectivity_alone():
    cmap = ConceptualMap("office")
    cmap.add_room("hall", places=["h1", "h2"])
    for p in ("h1", "h2"):
        cmap.set_place_property(p, "shape", {"elongated": 1.0})
        cmap.set_place_property(p, "appearance", {"hallway": 1.0})
    for i in range(4):  # single offices: medium, rectangular, office-like
        office_room(cmap, f"office{i}", size="medium", shape="rectangular")
        cmap.connect_rooms("hall", f"office{i}")
    assert cmap.category("hall").map() == "hallway"
    assert all(cmap.category(f"office{i}").map() == "single_office" for i in range(4))
    for p in ("office0.a", "office0.b"):
        cmap.clear_place_property(p, "appearance")
    d = cmap.category("office0")
    p_office = sum(d[c] for c in OFFICES)
    assert d.map() in OFFICES
    assert p_office > 0.5
    # without the hallway it is only the prior
    cmap.disconnect_rooms("hall", "office0")
    d2 = cmap.category("office0")
    assert sum(d2[c] for c in OFFICES) < p_office


def test_unobserved_objects_are_predicted_and_follow_the_category_belief():
    cmap = ConceptualMap("office")
    cmap.add_room("k", places=["k1"])
    cmap.set_place_property("k1", "appearance", {"kitchen": 1.0})
    office_room(cmap, "o")
    p_kitchen = cmap.query("P(cereal_box in k)")
    p_office = cmap.query("P(cereal_box in o)")
    assert p_kitchen > 0.5 > p_office
    preds = cmap.object_predictions()
    assert set(preds) == {"k", "o"} and set(preds["k"]) == set(cmap.objects)
    assert preds["k"]["cereal_box"]["p_present"] == pytest.approx(p_kitchen)
    assert cmap.expected_count("o", "computer") > cmap.expected_count("k", "computer")
    # the kitchen belief weakens -> the cereal-box prediction drops
    cmap.set_place_property("k1", "appearance", {"kitchen": 0.3, "office": 0.7})
    assert cmap.query("P(cereal_box in k)") < p_kitchen


def test_placeholder_in_hallway_predicts_offices_rather_than_bathrooms():
    cmap = ConceptualMap("office")
    cmap.add_room("hall", places=["h1"])
    cmap.set_place_property("h1", "appearance", {"hallway": 1.0})
    cmap.set_place_property("h1", "shape", {"elongated": 1.0})
    cmap.set_placeholder("ph1", "hall", doorway=0.9, associated_space=4.0)
    leads = cmap.placeholder_categories("ph1")
    p_office = sum(leads[c] for c in OFFICES)
    assert p_office > leads["bathroom"]
    assert cmap.query("P(ph1 leads_to single_office)") == pytest.approx(leads["single_office"])
    assert cmap.placeholder_room_probability("ph1") == pytest.approx(0.9 + 0.1 * (1 - np.exp(-4.0 / 5.0)))
    cmap.set_placeholder("ph2", "hall", doorway=0.0, associated_space=0.0)
    assert cmap.placeholder_room_probability("ph2") == 0.0
    assert all(v == 0.0 for v in cmap.placeholder_categories("ph2").values())
