"""The semantic-map JSON file: round trips, hand-written files, malformed files, Spark-DSG export."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from semgraph.conceptual import ConceptualMap, MapFormatError, load_map, map_from_dict, save_map, to_spark_dsg
from semgraph.conceptual.mapfile import FORMAT, VERSION
from semgraph.ontology.loader import ontology_path

STORY = Path(__file__).resolve().parents[2] / "semgraph" / "data" / "maps" / "office_story.json"


def rich_map() -> ConceptualMap:
    """A map with every kind of content and a history of several inference events."""
    cmap = ConceptualMap("office", change_threshold=0.02, max_count=8)
    cmap.add_room("hall", places=["h1", "h2"])
    cmap.set_place_property("h1", "shape", {"elongated": 0.9, "square": 0.1})
    cmap.set_place_property("h2", "appearance", "hallway")
    cmap.add_room("r1", places=["p1"])
    cmap.set_place_property("p1", "size", [0.2, 0.7, 0.1])
    cmap.connect_rooms("hall", "r1")
    cmap.infer()
    cmap.add_room("r2", places=["p2"])
    cmap.set_place_property("p2", "appearance", {"kitchen": 0.6, "office": 0.4})
    cmap.connect_rooms("hall", "r2")
    cmap.add_place("loose")  # a place without a room
    cmap.set_place_property("loose", "size", {"large": 1.0})
    cmap.observe_objects("r2", "cereal_box", 0)
    cmap.observe_objects("r1", "computer", 2)
    a1 = cmap.assert_category("r2", "kitchenette")
    cmap.assert_objects("r1", "computer", 1)
    cmap.infer()
    cmap.retract_assertion(a1)  # ids are no longer consecutive
    cmap.assert_property("r1", "size", "large")
    cmap.assert_objects("r2", "cereal_box", "absent")
    cmap.set_placeholder("ph1", "hall", 0.8, 6.0)
    cmap.set_placeholder("ph2", "r2", 0.0, 0.0)
    cmap.infer()
    return cmap


def strip_beliefs(data: dict) -> dict:
    return {k: v for k, v in data.items() if k != "beliefs"}


def test_round_trip_is_lossless(tmp_path):
    cmap = rich_map()
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    cmap.save(a)
    loaded = ConceptualMap.load(a)
    save_map(loaded, b)
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    # everything but the beliefs is identical: topology, observations, assertion ids, settings, history
    assert json.dumps(strip_beliefs(da)) == json.dumps(strip_beliefs(db))
    assert [x["id"] for x in db["assertions"]] == list(cmap.assertions) == ["assertion2", "assertion3", "assertion4"]
    assert len(db["history"]) == len(cmap.history) == 3
    assert loaded.change_threshold == 0.02 and loaded.max_count == 8
    assert loaded.places["loose"].room is None
    # beliefs: the warm-started original and the cold-started copy agree
    for r in cmap.rooms:
        np.testing.assert_allclose(loaded.category(r).probabilities, cmap.category(r).probabilities, atol=1e-6)
        for cat, p in da["beliefs"]["rooms"][r]["category"].items():
            assert db["beliefs"]["rooms"][r]["category"][cat] == pytest.approx(p, abs=1e-6)
    assert db["beliefs"]["placeholders"]["ph1"]["p_room"] == pytest.approx(cmap.placeholder_room_probability("ph1"))
    # and a second round trip is byte-identical
    save_map(load_map(b), c)
    assert b.read_text() == c.read_text()
    # loading is not an inference event; later edits add to the restored history
    again = load_map(c)
    assert len(again.history) == 3
    again.observe_objects("r1", "robot", 1)
    again.infer()
    assert len(again.history) == 4 and again.history[-1].index == 3
    # new assertion ids do not clash with the restored ones
    assert again.assert_category("r1", "office") not in cmap.assertions


def test_to_dict_options():
    cmap = rich_map()
    d = cmap.to_dict(beliefs=False, history=False)
    assert "beliefs" not in d and "history" not in d
    assert d["format"] == FORMAT and d["version"] == VERSION and d["ontology"] == "office"
    full = cmap.to_dict()
    assert set(full["beliefs"]) == {"rooms", "expected_counts", "placeholders"}
    assert set(full["beliefs"]["expected_counts"]["r1"]) == set(cmap.objects)
    built = map_from_dict(d)
    np.testing.assert_allclose(built.category("r1").probabilities, cmap.category("r1").probabilities, atol=1e-6)


def test_minimal_hand_written_files_load(tmp_path):
    f = tmp_path / "min.json"
    f.write_text('{"rooms": [{"id": "r1"}, {"id": "r2", "places": ["a"]}]}')
    cmap = load_map(f)
    assert list(cmap.rooms) == ["r1", "r2"] and cmap.ontology.name == "office"
    np.testing.assert_allclose(cmap.category("r1").probabilities, cmap.ontology.category_prior(), atol=1e-9)
    # a place given only in "places" with its room; one-value and list property forms
    f.write_text(json.dumps({
        "format": "semgraph-map", "version": 1, "description": "hand-written",
        "rooms": [{"id": "k", "label": "the kitchen"}],
        "places": [{"id": "p", "room": "k", "properties": {"appearance": "kitchen", "size": [1, 0, 0]}}],
        "objects": [{"room": "k", "class": "cereal_box", "detected": 1}],
        "assertions": [{"room": "k", "object": "book"}],
    }))
    cmap = load_map(f)
    assert cmap.places["p"].room == "k" and cmap.category("k").map() == "kitchen"
    assert cmap.assertions["assertion1"].value == "present"  # default count of an object assertion
    assert cmap.change_threshold == 0.05  # default setting


def test_ontology_reference_relative_to_the_file_and_override(tmp_path):
    shutil.copy(ontology_path("home"), tmp_path / "my_home.yaml")
    f = tmp_path / "m.json"
    f.write_text(json.dumps({"ontology": "my_home.yaml", "rooms": [{"id": "r"}],
                             "objects": [{"room": "r", "class": "bed", "detected": 1}]}))
    cmap = load_map(f)
    assert "bedroom" in cmap.categories and cmap.category("r").map() == "bedroom"
    f.write_text(json.dumps({"ontology": "home", "rooms": [{"id": "r"}]}))
    assert "kitchen" in load_map(f, ontology="office").categories
    assert "robot_lab" in load_map(f, ontology="office").categories


def test_story_file():
    cmap = load_map(STORY)
    assert cmap.map_labels() == {"hall": "hallway", "room1": "single_office", "room2": "kitchen",
                                 "room3": "professors_office"}
    assert cmap.placeholder_room_probability("ph2") == 0.0


# ----------------------------------------------------------------------------- malformed files
def base() -> dict:
    return {
        "format": "semgraph-map", "version": 1, "ontology": "office",
        "rooms": [{"id": "r1", "places": ["p1"]}, {"id": "r2"}],
        "connections": [["r1", "r2"]],
        "places": [{"id": "p1", "properties": {"size": {"medium": 1.0}}}],
        "objects": [{"room": "r1", "class": "computer", "detected": 1}],
        "assertions": [{"room": "r1", "category": "kitchen"}],
        "placeholders": [{"id": "ph", "room": "r2", "doorway": 0.5, "associated_space": 2.0}],
    }


def edit(path_and_value):
    """Apply ``(keys..., value)`` to a copy of :func:`base`; value ``DEL`` deletes the key."""
    data = base()
    *keys, value = path_and_value
    obj = data
    for k in keys[:-1]:
        obj = obj[k]
    if value == "DEL":
        del obj[keys[-1]]
    else:
        obj[keys[-1]] = value
    return data


BAD = [
    # (description, edit, key path expected in the message, message fragment)
    ("wrong format tag", ("format", "other-map"), "format", "expected 'semgraph-map'"),
    ("newer version", ("version", 7), "version", "newer than this semgraph"),
    ("version not a number", ("version", "one"), "version", "positive integer"),
    ("missing rooms", ("rooms", "DEL"), "<top>", "missing key 'rooms'"),
    ("unknown top-level key", ("room", []), "<top>", "unknown key(s) ['room']"),
    ("rooms not a list", ("rooms", {"id": "r1"}), "rooms", "expected a list"),
    ("unknown key in a room", ("rooms", 1, "plaecs", []), "rooms[1]", "unknown key(s) ['plaecs']"),
    ("room without id", ("rooms", 1, "id", "DEL"), "rooms[1]", "missing key 'id'"),
    ("duplicate room id", ("rooms", 1, "id", "r1"), "rooms[1].id", "duplicate room id 'r1'"),
    ("place in two rooms", ("rooms", 1, "places", ["p1"]), "rooms[1].places[0]", "already in room 'r1'"),
    ("unknown room in connection", ("connections", 0, ["r1", "r3"]), "connections[0]", "no room 'r3'"),
    ("connection not a pair", ("connections", 0, ["r1"]), "connections[0]", "pair of room ids"),
    ("unknown room in object", ("objects", 0, "room", "r9"), "objects[0]", "no room 'r9'"),
    ("unknown object class", ("objects", 0, "class", "compuer"), "objects[0]", "did you mean 'computer'"),
    ("negative detected count", ("objects", 0, "detected", -2), "objects[0]", ">= 0"),
    ("fractional detected count", ("objects", 0, "detected", 1.5), "objects[0].detected", "whole number"),
    ("unknown room in assertion", ("assertions", 0, "room", "r7"), "assertions[0]", "no room 'r7'"),
    ("unknown category in assertion", ("assertions", 0, "category", "kitchn"), "assertions[0]",
     "did you mean 'kitchen'"),
    ("assertion without a kind", ("assertions", 0, "category", "DEL"), "assertions[0]", "needs 'category'"),
    ("bad asserted count", ("assertions", 0, {"room": "r1", "object": "book", "count": "lots"}), "assertions[0]",
     "count, 'present' or 'absent'"),
    ("two assertion kinds", ("assertions", 0, "object", "book"), "assertions[0]", "exactly one of"),
    ("object assertion with 'value'", ("assertions", 0, {"room": "r1", "object": "book", "value": 2}),
     "assertions[0].value", "'count'"),
    ("property assertion without value", ("assertions", 0, {"room": "r1", "property": "size"}), "assertions[0]",
     "needs a 'value'"),
    ("count without object", ("assertions", 0, {"room": "r1", "category": "kitchen", "count": 1}),
     "assertions[0].count", "'object' missing"),
    ("duplicate assertion id", ("assertions", [{"id": "x", "room": "r1", "category": "kitchen"},
                                               {"id": "x", "room": "r2", "category": "bathroom"}]),
     "assertions[1].id", "duplicate assertion id 'x' (also assertions[0])"),
    ("assertion id clashing with a variable", ("assertions", 0, "id", "r1.category"), "assertions[0].id",
     "clashes with a variable"),
    ("duplicate placeholder id", ("placeholders", [{"id": "ph", "room": "r1"}, {"id": "ph", "room": "r2"}]),
     "placeholders[1].id", "duplicate placeholder id 'ph'"),
    ("unknown room in placeholder", ("placeholders", 0, "room", "r5"), "placeholders[0]", "no room 'r5'"),
    ("bad doorway probability", ("placeholders", 0, "doorway", 1.4), "placeholders[0]", "doorway probability"),
    ("negative associated space", ("placeholders", 0, "associated_space", -3), "placeholders[0]", "associated space"),
    ("bad property value name", ("places", 0, "properties", "size", {"medum": 1.0}), "places[0].properties.size",
     "did you mean 'medium'"),
    ("bad single property value", ("places", 0, "properties", "size", "hueg"), "places[0].properties.size",
     "no value of property 'size' 'hueg'"),
    ("unknown property", ("places", 0, "properties", "colour", "red"), "places[0].properties.colour",
     "no property 'colour'"),
    ("wrong-length property list", ("places", 0, "properties", "size", [1, 0]), "places[0].properties.size",
     "3 values"),
    ("non-numeric probability", ("places", 0, "properties", "size", {"medium": None}), "places[0].properties.size",
     "must be a number, got None"),
    ("duplicate place id", ("places", [{"id": "p1"}, {"id": "p1"}]), "places[1].id", "duplicate place id 'p1'"),
    ("place listed in another room", ("places", 0, "room", "r2"), "places[0].room", "listed in room 'r1'"),
    ("place in an unknown room", ("places", [{"id": "q", "room": "r4"}]), "places[0].room", "no room 'r4'"),
    ("negative probability", ("places", 0, "properties", "size", [0.5, -0.5, 1]), "places[0].properties.size",
     "non-negative"),
    ("unknown ontology", ("ontology", "no_such_ontology"), "ontology", "does not exist"),
    ("bad setting", ("settings", {"max_count": "many"}), "settings.max_count", "expected a number"),
    ("unknown setting", ("settings", {"speed": 1}), "settings", "unknown key(s) ['speed']"),
    ("bad history entry", ("history", [{"index": 0}]), "history[0]", "'rooms' (version 1"),
]


@pytest.mark.parametrize("desc, change, key, fragment", BAD, ids=[b[0] for b in BAD])
def test_malformed_files_name_the_file_and_key(tmp_path, desc, change, key, fragment):
    f = tmp_path / "bad_map.json"
    f.write_text(json.dumps(edit(change), indent=1))
    with pytest.raises(MapFormatError) as info:
        load_map(f)
    msg = str(info.value)
    assert msg.startswith(f"{f}: {key}: "), msg
    assert fragment in msg, msg


def test_bad_json_gives_the_line(tmp_path):
    f = tmp_path / "broken.json"
    f.write_text('{\n "rooms": [\n  {"id": "r1"},\n  {"id": "r2"\n ]\n}\n')
    with pytest.raises(MapFormatError, match=r"broken\.json:5: invalid JSON"):
        load_map(f)
    f.write_text("[1, 2]")
    with pytest.raises(MapFormatError, match=r"<top>: expected an object"):
        load_map(f)
    with pytest.raises(MapFormatError, match="cannot read"):
        load_map(tmp_path / "missing.json")


def test_base_file_is_valid(tmp_path):
    f = tmp_path / "ok.json"
    f.write_text(json.dumps(base()))
    cmap = load_map(f)
    assert len(cmap.rooms) == 2 and len(cmap.assertions) == 1 and len(cmap.placeholders) == 1


# ----------------------------------------------------------------------------- Spark-DSG export
def test_spark_dsg_export():
    cmap = rich_map()
    dsg = to_spark_dsg(cmap)
    json.dumps(dsg)  # serialisable
    assert [k["layer"] for k in dsg["layer_keys"]] == [2, 3, 4, 5]
    assert all(e["info"]["type"] == "EdgeAttributes" for e in dsg["edges"])
    nodes = {n["id"]: n for n in dsg["nodes"]}
    assert len(nodes) == len(dsg["nodes"])  # unique ids
    rooms = [n for n in dsg["nodes"] if n["layer"] == 4]
    places = [n for n in dsg["nodes"] if n["layer"] == 3]
    objects = [n for n in dsg["nodes"] if n["layer"] == 2]
    assert {n["attributes"]["name"] for n in rooms} == set(cmap.rooms)
    assert {n["attributes"]["name"] for n in places} == set(cmap.places)
    assert len(objects) == sum(o.detected for o in cmap.object_observations.values())
    for n in rooms:
        a = n["attributes"]
        probs = a["semantic_class_probabilities"]
        assert set(probs) == set(cmap.categories)
        assert sum(probs.values()) == pytest.approx(1.0)
        assert cmap.categories[a["semantic_label"]] == a["metadata"]["map_category"] == cmap.category(a["name"]).map()
        assert chr(n["id"] >> 56) == "R"
    assert all(chr(n["id"] >> 56) == "p" for n in places)
    assert all(chr(n["id"] >> 56) == "O" for n in objects)
    name = {nid: n["attributes"]["name"] for nid, n in nodes.items()}
    edges = {(name[e["source"]], name[e["target"]]) for e in dsg["edges"]}
    for e in dsg["edges"]:
        assert e["source"] in nodes and e["target"] in nodes
    for c in cmap.connections:
        a, b = sorted(c)
        assert (a, b) in edges
    for p, pl in cmap.places.items():
        assert ((pl.room, p) in edges) == (pl.room is not None)
    assert ("r1", "computer") in edges
    assert dsg["metadata"]["semantic_labels"]["rooms"] == cmap.categories


# ----------------------------------------------------------------------------- the format document
DOC = Path(__file__).resolve().parents[2] / "docs" / "semantic_map_format.md"


def test_the_examples_of_the_format_document_load(tmp_path):
    import re

    blocks = [b for b in re.findall(r"```json\n(.*?)```", DOC.read_text(), re.DOTALL) if '"rooms"' in b and
              not b.lstrip().startswith('"')]
    assert len(blocks) >= 2
    for i, block in enumerate(blocks):
        f = tmp_path / f"doc{i}.json"
        f.write_text(block)
        cmap = load_map(f)
        assert cmap.rooms and all(abs(sum(cmap.category(r).as_dict().values()) - 1) < 1e-9 for r in cmap.rooms)
    full = load_map(tmp_path / "doc1.json")
    assert "said-by-bob" in full.assertions and full.places["p9"].room == "room3"
    assert full.query("P(room2)").map() == "kitchen"
    for q in ("P(kitchen | room2)", "P(cereal box in room2)", "E(computer in room3)",
              "P(room3 = professors_office | room3.computer = 1)", "P(ph1 leads_to single office | hall = hallway)",
              "P(room3.size = large)", "P(room3.category)", "P(room3.computer)"):
        full.query(q)


def test_generated_assertion_ids_avoid_the_explicit_ones(tmp_path):
    f = tmp_path / "ids.json"
    f.write_text(json.dumps({"rooms": [{"id": "r"}], "assertions": [
        {"room": "r", "category": "kitchen"},
        {"id": "assertion1", "room": "r", "object": "book", "count": 2},
        {"room": "r", "property": "size", "value": "small"}]}))
    cmap = load_map(f)
    assert len(cmap.assertions) == 3
    assert cmap.assertions["assertion1"].kind == "object"
    kinds = {a.kind for a in cmap.assertions.values()}
    assert kinds == {"category", "object", "property"}
    # round trip keeps them
    save_map(cmap, tmp_path / "ids2.json")
    assert list(load_map(tmp_path / "ids2.json").assertions) == list(cmap.assertions)


def test_room_geometry_is_one_room_factor_and_round_trips(tmp_path):
    from semgraph.conceptual import ConceptualMap

    cmap = ConceptualMap("office")
    cmap.add_room("r1", places=["p1"])
    cmap.set_place_property("p1", "shape", [0.2, 0.3, 0.5])
    assert cmap.set_room_geometry("r1", "size", {"medium": 0.6, "large": 0.4})
    assert not cmap.set_room_geometry("r1", "size", {"medium": 0.6, "large": 0.4})  # same: no change
    cmap.set_room_geometry("r1", "size", {"medium": 0.3, "large": 0.7})  # replaced, not added
    assert list(cmap.graph.likelihoods[cmap.room_property_var("r1", "size")]) == [0.0, 0.3, 0.7]
    assert "size" not in cmap.places["p1"].properties
    cmap.infer()
    cmap.save(tmp_path / "m.json")
    back = ConceptualMap.load(tmp_path / "m.json")
    back.infer()
    assert list(back.rooms["r1"].geometry["size"]) == [0.0, 0.3, 0.7]
    assert back.category("r1").probabilities == pytest.approx(cmap.category("r1").probabilities, abs=1e-12)
