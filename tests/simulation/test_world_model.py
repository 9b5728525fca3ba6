"""The independent world model (semgraph.simulation.world_model) and the ontology tables learned from it."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_simulation import _plan

from semgraph.messages import GroundTruth
from semgraph.ontology import load_ontology
from semgraph.ontology.learning import COLD_TO_OFFICE, RoomObservation, learn_appearance_objects
from semgraph.simulation import SimulatedRobot, floorplan_tour, world_from_floorplan
from semgraph.simulation.world_model import WorldModelError, apply_world_model, load_world_model

CODES = {"C": "CR", "O": "2PO", "K": "KT"}


def _cold_coded_world(onto, seed=3):
    """The synthetic corridor / office / kitchen floor with COLD room codes."""
    w = world_from_floorplan(_plan(), onto, seed=seed, place_objects=False)
    w.rooms = {rid: dataclasses.replace(r, code=CODES[rid], appearance=None) for rid, r in w.rooms.items()}
    return w


@pytest.fixture(scope="module")
def model():
    return load_world_model("office_world")


def test_shipped_world_model_covers_every_cold_code_and_has_provenance(model):
    from semgraph.datasets.cold import CODE_NAMES

    assert set(CODE_NAMES) <= set(model.room_types) | set(model.not_rooms)
    assert model.provenance["not_derived_from"] and model.provenance["sources"]
    assert "parameter" in model.classifier_source.lower()
    onto = load_ontology("office")
    assert sorted(model.appearances) == sorted(onto.property_values("appearance"))
    assert set(model.objects) == set(onto.object_names)
    for rt in model.room_types.values():
        assert abs(sum(rt.looks.values()) - 1) < 1e-9
        for pmf in rt.objects.values():
            assert abs(pmf.sum() - 1) < 1e-9 and (pmf >= 0).all()


def test_shipped_world_is_not_the_ontology(model):
    """The world's looks are not the ontology's appearance rows and its counts are not Poisson with its rates."""
    onto = load_ontology("office")
    vals = onto.property_values("appearance")
    table = onto.property_table("appearance")
    differs = 0
    for code, cat in COLD_TO_OFFICE.items():
        look = np.array([model.room_types[code].looks.get(v, 0.0) for v in vals])
        row = np.asarray(table[onto.category_index(cat)], dtype=float)
        differs += not np.allclose(look, row / row.sum(), atol=0.02)
    assert differs == len(COLD_TO_OFFICE)
    # a single office: the world holds 0.05 / 0.75 / 0.2 computers, the ontology Poisson(1) (0.37 / 0.37 / 0.18 ...)
    pmf = model.room_types["1PO"].objects["computer"]
    assert pmf[1] == pytest.approx(0.75) and onto.object_rate("computer")[onto.category_index("single_office")] == 1.0


def test_world_draws_do_not_depend_on_the_ontology_tables(model):
    """Two ontologies with different appearance and object tables give the same independent world."""
    a = load_ontology("office")
    b = copy.deepcopy(a)
    spec = b.properties["appearance"]
    rows = {c: dict(reversed(list(r.items()))) for c, r in spec.given_category.items()}
    rows = {c: {k: v for k, v in zip(r.keys(), list(spec.given_category[c].values()))} for c, r in rows.items()}
    b.properties["appearance"] = dataclasses.replace(spec, given_category=rows)
    from semgraph.ontology.schema import ObjectRate

    for o in b.objects.values():
        o.given_category = {c: ObjectRate(lam=5.0) for c in b.category_names}
    b.clear_cache()
    assert not np.allclose(a.property_table("appearance"), b.property_table("appearance"))
    wa = apply_world_model(_cold_coded_world(a), model, seed=11)
    wb = apply_world_model(_cold_coded_world(b), model, seed=11)
    assert {r: x.appearance for r, x in wa.rooms.items()} == {r: x.appearance for r, x in wb.rooms.items()}
    assert [(o.object_class, o.room_id) for o in wa.objects] == [(o.object_class, o.room_id) for o in wb.objects]
    assert wa.world_model is model and wa.detection_rates == model.detector


def test_count_draws_follow_the_pmf(model):
    rng = np.random.default_rng(0)
    draws = np.array([model.sample_counts("2PO", rng)["computer"] for _ in range(4000)])
    pmf = model.room_types["2PO"].objects["computer"]
    freq = np.bincount(draws, minlength=len(pmf)) / len(draws)
    np.testing.assert_allclose(freq, pmf, atol=0.025)
    assert set(model.sample_counts("2PO", rng)) == set(model.objects)
    assert model.sample_counts("DW", rng) == {o: 0 for o in model.objects} and model.sample_look("DW", rng) is None


def test_unknown_room_code_fails_naming_it(model):
    w = _cold_coded_world(load_ontology("office"))
    w.rooms["K"] = dataclasses.replace(w.rooms["K"], code="XYZ")
    with pytest.raises(WorldModelError, match="'XYZ'.*office_world"):
        apply_world_model(w, model, seed=0)


def test_robot_uses_the_world_detector_rates(model):
    onto = load_ontology("office")
    w = apply_world_model(_cold_coded_world(onto), model, seed=2)
    assert any(o.object_class == "cereal_box" for o in w.objects) or any(o.object_class == "computer" for o in w.objects)
    w.detection_rates = {o: 0.0 for o in model.objects}
    robot = SimulatedRobot(w, floorplan_tour(w, start="C"), seed=0)
    ids = [i for m in robot.run() if isinstance(m, GroundTruth) for i in m.detected_object_ids]
    assert all(i is None for i in ids)  # only false alarms remain


def _write(tmp_path, text):
    p = tmp_path / "w.yaml"
    p.write_text(text)
    return p


_GOOD = """format: semgraph-world-1
name: t
provenance: {author: test}
classifier: {appearance_rate: 0.8, source: parameter}
appearances: [a, b]
objects: [x]
detector: {x: 0.5}
not_rooms: {DW: doorway}
room_types:
  R1: {looks: {a: 0.7, b: 0.3}, objects: {x: {0: 0.5, 2: 0.5}}}
"""


def test_bad_world_files_name_the_file_and_key(tmp_path):
    m = load_world_model(_write(tmp_path, _GOOD))
    assert m.room_types["R1"].objects["x"].tolist() == [0.5, 0.0, 0.5]
    cases = {
        "{a: 0.7, b: 0.3}": ("{a: 0.7, b: 0.4}", "room_types.R1.looks: probabilities sum to 1.1"),
        "{x: 0.5}\n": ("{}\n", "detector has no rate for \\['x'\\]"),
        "format: semgraph-world-1": ("format: other", "format must be"),
        "looks: {a: 0.7, b: 0.3}": ("looks: {a: 0.7, c: 0.3}", "R1.looks: \\['c'\\] not among"),
        "{0: 0.5, 2: 0.5}": ("{-1: 0.5, 2: 0.5}", "R1.objects.x.-1: counts must be >= 0"),
    }
    for old, (new, msg) in cases.items():
        p = _write(tmp_path, _GOOD.replace(old, new))
        with pytest.raises(WorldModelError, match=msg) as e:
            load_world_model(p)
        assert str(p) in str(e.value)
    with pytest.raises(WorldModelError, match="not found.*shipped: .*office_world"):
        load_world_model("no_such_world")


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(1, 50), min_size=1, max_size=6))
def test_any_valid_pmf_loads_and_draws_inside_its_support(tmp_path_factory, weights):
    w = np.array(weights, dtype=float)
    p = w / w.sum()
    pmf = "{" + ", ".join(f"{k}: {v!r}" for k, v in enumerate(p.tolist())) + "}"
    path = tmp_path_factory.mktemp("h") / "w.yaml"
    path.write_text(_GOOD.replace("{0: 0.5, 2: 0.5}", pmf))
    m = load_world_model(path)
    np.testing.assert_allclose(m.room_types["R1"].objects["x"], p, atol=1e-9)
    rng = np.random.default_rng(0)
    assert all(0 <= m.sample_counts("R1", rng)["x"] < len(p) for _ in range(20))
    assert m.room_types["R1"].mean_count("x") == pytest.approx(float(np.dot(np.arange(len(p)), p)))


def test_learned_tables_are_the_conjugate_updates():
    base = load_ontology("office")
    rooms = [RoomObservation("single_office", "office", {"computer": 1, "book": 2}),
             RoomObservation("single_office", "meeting_room", {"computer": 2}),
             RoomObservation("kitchen", "kitchen", {"cereal_box": 3})]
    onto = learn_appearance_objects(base, rooms, alpha=2.0)
    i = base.category_index("single_office")
    lam0 = base.object_rate("computer")[i]
    assert onto.object_rate("computer")[i] == pytest.approx((3 + 2 * lam0) / 4, rel=1e-5)
    k = base.category_index("kitchen")
    assert onto.object_rate("cereal_box")[k] == pytest.approx((3 + 2 * base.object_rate("cereal_box")[k]) / 3, rel=1e-5)
    row0 = np.asarray(base.property_table("appearance")[i], dtype=float)
    row0 = row0 / row0.sum()
    vals = base.property_values("appearance")
    expect = 2 * row0
    expect[vals.index("office")] += 1
    expect[vals.index("meeting_room")] += 1
    np.testing.assert_allclose(onto.property_table("appearance")[i], expect / 4, atol=1e-5)
    # a category without training rooms keeps the base values
    j = base.category_index("computer_lab")
    np.testing.assert_allclose(onto.property_table("appearance")[j], base.property_table("appearance")[j])
    assert onto.object_rate("computer")[j] == base.object_rate("computer")[j]
    assert onto.provenance["appearance_objects"]["rooms_per_category"] == {"kitchen": 1, "single_office": 2}
