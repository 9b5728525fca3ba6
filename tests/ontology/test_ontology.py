"""Ontology schema, loader, validation and accessors (semgraph.ontology)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml

from semgraph.ontology import (
    Ontology,
    OntologyError,
    UnknownNameError,
    available_ontologies,
    dump_ontology,
    load_ontology,
    normalize_name,
    ontology_from_dict,
    ontology_path,
    ontology_to_dict,
    save_ontology,
    validate_ontology,
)

TINY = {
    "schema_version": 1,
    "name": "tiny",
    "categories": {
        "kitchen": {"synonyms": ["kitchenette"], "is_a": ["room"], "prior": 0.25},
        "single_office": {"label": "single office", "is_a": ["office"], "prior": 0.25},
        "double_office": {"is_a": ["office"], "prior": 0.25},
        "hallway": {"synonyms": ["corridor"], "prior": 0.25},
    },
    "abstract_categories": {"room": None, "office": {"is_a": ["room"], "synonyms": ["study"]}},
    "properties": {
        "shape": {
            "values": ["elongated", "square"],
            "default": {"elongated": 0.5, "square": 0.5},
            "given_category": {
                "hallway": {"elongated": 0.9, "square": 0.1},
                "office": {"elongated": 0.2, "square": 0.8},
                "double_office": {"elongated": 0.3, "square": 0.7},
            },
        }
    },
    "object_defaults": {"default": {"p": 0.1}, "detector": {"true_positive": 0.8, "true_negative": 0.9}},
    "objects": {
        "computer": {
            "synonyms": ["pc"],
            "given_category": {"office": {"lambda": 1.0}, "double_office": {"lambda": 2.0}, "kitchen": {"p": 0.5}},
            "detector": {"true_positive": 0.95, "true_negative": 0.7},
        },
        "cereal_box": {"label": "cereal box", "default": {"p": 0.05}, "given_category": {"kitchen": {"p": 0.7}}},
    },
    "connectivity": {"default": 0.1, "given_category": {"hallway": {"kitchen": 1.0, "single_office": 0.5, "hallway": 0.25}}},
    "assertions": {"match": 0.8},
}


@pytest.fixture
def tiny():
    return ontology_from_dict(copy.deepcopy(TINY))


# ---------------------------------------------------------------------------------------------- accessors


def test_names_and_order(tiny):
    assert tiny.category_names == ["kitchen", "single_office", "double_office", "hallway"]
    assert tiny.n_categories == 4
    assert tiny.property_names == ["shape"] and tiny.object_names == ["computer", "cereal_box"]
    assert tiny.category_index("Single Office") == 1
    assert normalize_name("Professor's  office") == "professors_office"
    assert tiny.resolve_category("kitchenette") == ["kitchen"]
    assert tiny.resolve_category("study") == ["single_office", "double_office"]
    assert tiny.resolve_category("room") == ["kitchen", "single_office", "double_office"]
    assert tiny.ancestors("double_office") == ["office", "room"]
    assert tiny.descendants("office") == ["single_office", "double_office"]
    with pytest.raises(UnknownNameError, match="no category 'kitchn' -- did you mean 'kitchen'") as info:
        tiny.resolve_category("kitchn")
    assert isinstance(info.value, KeyError) and isinstance(info.value, ValueError)
    with pytest.raises(OntologyError, match="names 2 categories"):
        tiny.category_index("office")


def test_property_table_uses_taxonomy(tiny):
    t = tiny.property_table("shape")
    assert t.shape == (4, 2)
    np.testing.assert_allclose(t, [[0.5, 0.5], [0.2, 0.8], [0.3, 0.7], [0.9, 0.1]])
    np.testing.assert_allclose(t.sum(axis=1), 1.0)
    assert tiny.property_values("shape") == ["elongated", "square"]
    assert tiny.value_index("shape", "Square") == 1
    np.testing.assert_allclose(tiny.property_default("shape"), [0.5, 0.5])
    t[0, 0] = 99.0  # a copy: the cached table is not changed
    assert tiny.property_table("shape")[0, 0] == 0.5
    with pytest.raises(UnknownNameError, match="no property 'shap'"):
        tiny.property_table("shap")
    with pytest.raises(UnknownNameError, match="value of property 'shape'"):
        tiny.value_index("shape", "round")


def test_connectivity_symmetric_default(tiny):
    m = tiny.connectivity_matrix()
    assert m.shape == (4, 4)
    np.testing.assert_array_equal(m, m.T)
    assert m[3, 0] == m[0, 3] == 1.0 and m[3, 1] == 0.5 and m[3, 3] == 0.25
    assert m[0, 1] == 0.1 and m[1, 2] == 0.1


def test_objects(tiny):
    lam = tiny.object_rate("computer")
    np.testing.assert_allclose(lam, [-math.log(0.5), 1.0, 2.0, -math.log(0.9)])
    np.testing.assert_allclose(tiny.object_probability("PC"), 1 - np.exp(-lam))
    np.testing.assert_allclose(tiny.object_probability("cereal box"), [0.7, 0.05, 0.05, 0.05])
    d = tiny.detector("computer")
    assert (d.true_positive, d.true_negative) == (0.95, 0.7)
    assert d.false_positive == pytest.approx(0.3) and d.false_negative == pytest.approx(0.05)
    d2 = tiny.detector("cereal_box")
    assert (d2.true_positive, d2.true_negative) == (0.8, 0.9)
    assert tiny.resolve_object("pc") == "computer"
    with pytest.raises(UnknownNameError, match="did you mean 'computer'"):
        tiny.object_rate("computr")


def test_assertions_and_prior(tiny):
    a = tiny.assertion_likelihood("kitchenette")
    np.testing.assert_allclose(a, [0.8, 0.2 / 3, 0.2 / 3, 0.2 / 3])
    b = tiny.assertion_likelihood("office")
    np.testing.assert_allclose(b, [0.1, 0.4, 0.4, 0.1])
    assert a.sum() == pytest.approx(1.0) and b.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(tiny.value_assertion_likelihood("shape", "square"), [0.2, 0.8])
    np.testing.assert_allclose(tiny.category_prior(), 0.25)
    data = copy.deepcopy(TINY)
    data["assertions"]["match"] = 0.6
    for c in data["categories"].values():
        c.pop("prior")
    o = ontology_from_dict(data)
    np.testing.assert_allclose(o.assertion_likelihood("hallway"), [0.4 / 3, 0.4 / 3, 0.4 / 3, 0.6])
    np.testing.assert_allclose(o.category_prior(), 0.25)


def test_minimal_ontology_defaults():
    o = ontology_from_dict({"name": "m", "categories": {"a": None, "b": {}}})
    np.testing.assert_array_equal(o.connectivity_matrix(), np.ones((2, 2)))
    np.testing.assert_allclose(o.assertion_likelihood("a"), [0.8, 0.2])
    assert o.to_dict() == {"schema_version": 1, "name": "m", "categories": {"a": None, "b": None}}


# ---------------------------------------------------------------------------------------------- round trip


def test_round_trip_dict_and_file(tiny, tmp_path):
    d = ontology_to_dict(tiny)
    assert d == TINY | {"abstract_categories": {"room": None, "office": {"is_a": ["room"], "synonyms": ["study"]}}}
    p = save_ontology(tiny, tmp_path / "tiny.yaml")
    again = load_ontology(p)
    assert again == tiny
    assert yaml.safe_load(p.read_text()) == ontology_to_dict(tiny)
    p2 = save_ontology(again, tmp_path / "tiny2.yaml")
    assert p2.read_text() == p.read_text()


@pytest.mark.parametrize("name", ["office", "home"])
def test_bundled_round_trip(name, tmp_path):
    path = ontology_path(name)
    onto = load_ontology(name)
    # saving a loaded bundled file reproduces its data exactly
    assert ontology_to_dict(onto) == yaml.safe_load(path.read_text())
    out = save_ontology(onto, tmp_path / f"{name}.yaml")
    assert load_ontology(out) == onto
    assert yaml.safe_load(out.read_text()) == yaml.safe_load(path.read_text())
    assert name in available_ontologies()




def test_office_contents():
    o = load_ontology("office")
    assert o.category_names == [
        "anteroom", "bathroom", "computer_lab", "robot_lab", "conference_hall", "hallway", "kitchen",
        "meeting_room", "double_office", "single_office", "professors_office",
    ]
    assert len(o.property_values("shape")) == 3 and len(o.property_values("size")) == 3
    assert len(o.property_values("appearance")) == 7 and o.property_values("doorway") == ["doorway", "no_doorway"]
    assert sorted(o.objects) == ["book", "cereal_box", "computer", "robot", "stapler", "toilet_paper"]
    for p in o.properties:
        np.testing.assert_allclose(o.property_table(p).sum(axis=1), 1.0)
    assert o.resolve_category("Professor's office") == ["professors_office"]
    assert o.resolve_category("kitchenette") == ["kitchen"]
    assert o.resolve_category("office") == ["double_office", "single_office", "professors_office"]
    k = o.category_names.index("kitchen")
    assert o.object_probability("cereal box").argmax() == k
    assert o.object_rate("robot").argmax() == o.category_names.index("robot_lab")
    assert o.object_probability("toilet paper").argmax() == o.category_names.index("bathroom")
    assert o.provenance["sources"]["cogx_semmap"]["commit"].startswith("885e1424")
    h = load_ontology("home")
    assert h.category_names == ["office", "kitchen", "living_room", "garage", "hallway", "utility_closet", "bedroom", "bathroom"]
    assert h.object_probability("fridge").argmax() == h.category_names.index("kitchen")
    assert h.object_probability("car").argmax() == h.category_names.index("garage")
    assert h.object_probability("toilet").argmax() == h.category_names.index("bathroom")


# ---------------------------------------------------------------------------------------------- validation


def _mutated(fn):
    d = copy.deepcopy(TINY)
    fn(d)
    return d


BAD = [
    ("row sum", lambda d: d["properties"]["shape"]["given_category"]["hallway"].update(elongated=0.83),
     r"properties\.shape\.given_category\.hallway: probabilities sum to 0\.93, expected 1"),
    ("negative", lambda d: d["properties"]["shape"]["default"].update(elongated=-0.5, square=1.5),
     r"properties\.shape\.default\.elongated: negative probability -0\.5"),
    ("unknown category in row", lambda d: d["properties"]["shape"]["given_category"].update(kitchn={"elongated": 1, "square": 0}),
     r"properties\.shape\.given_category\.kitchn: unknown category 'kitchn'"),
    ("unknown value", lambda d: d["properties"]["shape"]["given_category"]["hallway"].update(round=0.0),
     r"given_category\.hallway\.round: unknown value 'round'"),
    ("missing value", lambda d: d["properties"]["shape"]["given_category"]["hallway"].pop("square"),
     r"given_category\.hallway: missing probabilities for square"),
    ("missing default table", lambda d: d["properties"]["shape"].pop("default"),
     r"properties\.shape: missing required key 'default'"),
    ("missing categories", lambda d: d.pop("categories"), r"missing required key 'categories'"),
    ("unknown top key", lambda d: d.update(propertys={}), r"propertys: unknown key 'propertys'"),
    ("unknown category key", lambda d: d["categories"]["kitchen"].update(synonym=["x"]),
     r"categories\.kitchen\.synonym: unknown key 'synonym'"),
    ("wrong type synonyms", lambda d: d["categories"]["kitchen"].update(synonyms="kitchenette"),
     r"categories\.kitchen\.synonyms: expected a list of strings"),
    ("wrong type number", lambda d: d["connectivity"].update(default="high"), r"connectivity\.default: potential must be a number"),
    ("wrong type mapping", lambda d: d.update(properties=["shape"]), r"properties: expected a mapping, got list"),
    ("p and lambda", lambda d: d["objects"]["computer"]["given_category"]["kitchen"].update({"lambda": 1.0}),
     r"objects\.computer\.given_category\.kitchen: give exactly one of 'p'"),
    ("p = 1", lambda d: d["objects"]["cereal_box"]["given_category"].update(kitchen={"p": 1.0}), r"must be < 1"),
    ("negative lambda", lambda d: d["objects"]["computer"]["given_category"].update(office={"lambda": -2}),
     r"given_category\.office\.lambda: negative rate -2"),
    ("detector > 1", lambda d: d["objects"]["computer"]["detector"].update(true_positive=1.5),
     r"objects\.computer\.detector\.true_positive: probability 1\.5 above 1"),
    ("no default", lambda d: d.pop("object_defaults") and d["objects"]["computer"].pop("detector"),
     r"objects\.computer: missing 'default'"),
    ("unknown is_a", lambda d: d["categories"]["hallway"].update(is_a=["corridors"]),
     r"categories\.hallway\.is_a\.0: is_a names unknown category 'corridors'"),
    ("concrete parent", lambda d: d["categories"]["double_office"].update(is_a=["single_office"]), r"must be abstract"),
    ("cycle", lambda d: d["abstract_categories"].update(room={"is_a": ["office"]}), r"is_a cycle"),
    ("ambiguous synonym", lambda d: d["categories"]["hallway"].update(synonyms=["kitchenette"]),
     r"name 'kitchenette' is already used by 'kitchen'"),
    ("asymmetric potentials", lambda d: d["connectivity"]["given_category"].update(kitchen={"hallway": 0.3}),
     r"connectivity\.given_category\.kitchen\.hallway: potential 0\.3 disagrees"),
    ("unknown category in connectivity", lambda d: d["connectivity"]["given_category"]["hallway"].update(lab=1.0),
     r"connectivity\.given_category\.hallway\.lab: unknown category 'lab'"),
    ("partial priors", lambda d: d["categories"]["kitchen"].pop("prior"), r"priors are given for some categories but not for kitchen"),
    ("priors sum", lambda d: d["categories"]["kitchen"].update(prior=0.5), r"category priors sum to 1\.25"),
    ("assertion match", lambda d: d["assertions"].update(match=1.2), r"assertions\.match: probability 1\.2 above 1"),
    ("bool as number", lambda d: d["assertions"].update(match=True), r"assertions\.match: probability must be a number"),
    ("schema version", lambda d: d.update(schema_version=2), r"unsupported schema version 2"),
    ("one value", lambda d: d["properties"].update(flat={"values": ["x"], "default": {"x": 1.0}}), r"at least 2 values"),
    ("no categories", lambda d: d.update(categories={}), r"at least one category"),
    ("yaml boolean value", lambda d: d["properties"].update(door={"values": [True, False], "default": {}}),
     r"properties\.door\.values\.0: expected a string, got True \(quote yes / no"),
    ("non-string key", lambda d: d["categories"].update({1: None}), r"categories: keys must be strings"),
]


@pytest.mark.parametrize("label, mutate, message", BAD, ids=[b[0] for b in BAD])
def test_malformed(label, mutate, message):
    with pytest.raises(OntologyError, match=message):
        ontology_from_dict(_mutated(mutate))


def test_error_names_file_line_and_key(tmp_path):
    d = _mutated(lambda d: d["properties"]["shape"]["given_category"]["hallway"].update(elongated=0.83))
    p = tmp_path / "broken.yaml"
    p.write_text(dump_ontology(d))
    lines = p.read_text().splitlines()
    expected_line = next(i for i, l in enumerate(lines, 1) if l.strip().startswith("hallway: {elongated: 0.83"))
    with pytest.raises(OntologyError) as info:
        load_ontology(p)
    err = info.value
    assert err.path == "broken.yaml" and err.line == expected_line
    assert err.key_path == ("properties", "shape", "given_category", "hallway")
    assert str(err).startswith(f"broken.yaml:{expected_line}: properties.shape.given_category.hallway: probabilities sum to 0.93")


def test_yaml_syntax_and_missing_file(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("name: x\ncategories: {a: [\n")
    with pytest.raises(OntologyError, match=r"bad.yaml:\d+: invalid YAML"):
        load_ontology(p)
    with pytest.raises(FileNotFoundError, match="available: .*office"):
        load_ontology("offfice")
    p.write_text("- just\n- a list\n")
    with pytest.raises(OntologyError, match=r"bad.yaml:1: expected a mapping, got list"):
        load_ontology(p)


def test_validate_and_equality(tiny):
    assert validate_ontology(tiny) is tiny
    other = ontology_from_dict(copy.deepcopy(TINY))
    assert other == tiny
    other.connectivity.default = -1.0
    with pytest.raises(OntologyError, match="connectivity.default: negative potential"):
        validate_ontology(other)
    assert other != tiny
    assert isinstance(tiny, Ontology)


def test_clear_cache_after_edit(tiny):
    assert tiny.property_table("shape")[3, 0] == pytest.approx(0.9)
    tiny.properties["shape"].given_category["hallway"] = {"elongated": 0.7, "square": 0.3}
    assert tiny.property_table("shape")[3, 0] == pytest.approx(0.9)  # cached
    tiny.clear_cache()
    assert tiny.property_table("shape")[3, 0] == pytest.approx(0.7)
    assert "elongated: 0.7" in dump_ontology(tiny)
