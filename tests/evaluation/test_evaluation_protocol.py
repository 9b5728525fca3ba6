"""Tests of the paper's evaluation protocol (semgraph.evaluation.protocol) and the run / eval commands."""

from __future__ import annotations

import json

import numpy as np
import pytest

from semgraph.cli import build_parser, main
from semgraph.conceptual import ConceptualMap
from semgraph.evaluation import protocol as ep


# ------------------------------------------------------------------------------------------ synthetic maps
def _toy_map(ontology="office", **settings) -> ConceptualMap:
    cmap = ConceptualMap(ontology, **settings)
    cmap.add_room("room1", places=["p1", "p2"])
    cmap.add_room("room2", places=["p3"])
    cmap.add_room("room3", places=["p4"])
    cmap.set_place_property("p1", "appearance", {"office": 0.8, "hallway": 0.2})
    cmap.set_place_property("p2", "shape", {"rectangular": 0.7, "square": 0.3})
    cmap.set_place_property("p3", "appearance", {"hallway": 0.9, "office": 0.1})
    cmap.set_place_property("p4", "appearance", {"kitchen": 0.6, "office": 0.4})
    cmap.connect_rooms("room1", "room2")
    cmap.connect_rooms("room2", "room3")
    cmap.observe_objects("room1", "computer", 1)
    cmap.observe_objects("room1", "book", 2)
    cmap.observe_objects("room3", "cereal_box", 1)
    cmap.observe_objects("room3", "toilet_paper", 0)
    cmap.assert_category("room2", "hallway")
    cmap.infer()
    return cmap


def _cat(cmap, rooms=("room1", "room2", "room3")):
    cmap.infer()
    return np.array([cmap.category(r).probabilities for r in rooms])


def test_rebuild_map_with_everything_reproduces_the_posteriors():
    cmap = _toy_map()
    new = ep.rebuild_map(cmap)
    assert set(new.rooms) == set(cmap.rooms) and new.connections == cmap.connections
    assert len(new.assertions) == 1 and len(new.object_observations) == 4
    np.testing.assert_allclose(_cat(new), _cat(cmap), atol=1e-6)


def test_rebuild_without_connectivity_makes_rooms_independent():
    cmap = _toy_map()
    new = ep.rebuild_map(cmap, connectivity=False)
    assert not new.connections
    assert not np.allclose(_cat(new), _cat(cmap), atol=1e-4)
    # room3 alone: the same as a map holding only room3 and its evidence
    solo = ConceptualMap("office")
    solo.add_room("room3", places=["p4"])
    solo.set_place_property("p4", "appearance", {"kitchen": 0.6, "office": 0.4})
    solo.observe_objects("room3", "cereal_box", 1)
    solo.observe_objects("room3", "toilet_paper", 0)
    np.testing.assert_allclose(_cat(new, ["room3"]), _cat(solo, ["room3"]), atol=1e-6)


def test_rebuild_drops_appearance_and_objects_on_request():
    cmap = _toy_map()
    no_app = ep.rebuild_map(cmap, properties=["shape", "size"])
    assert all("appearance" not in pl.properties for pl in no_app.places.values())
    assert no_app.places["p2"].properties.keys() == {"shape"}
    no_obj = ep.rebuild_map(cmap, objects=False)
    assert not no_obj.object_observations
    some = ep.rebuild_map(cmap, skip_objects_of=["room1"])
    assert {r for r, _ in some.object_observations} == {"room3"}


def test_ablation_probabilities_cover_every_variant_with_distributions():
    cmap = _toy_map()
    probs = ep.ablation_probabilities(cmap, ["room1", "room3"])
    # no fused room factors, no room category factors given
    cat_variants = {v for v in ep.ABLATIONS if v.startswith("room_category")}
    n_product = sum(pool == "product" for _, _, pool in ep.CATEGORY_MODEL_VARIANTS)
    assert len(cat_variants) == len(ep.CATEGORY_MODEL_VARIANTS) + 2 * n_product
    conn_variants = {f"connectivity_{k}" for k in ep.CONNECTIVITY_VARIANTS}
    assert conn_variants <= set(ep.ABLATIONS)
    assert set(probs) == set(ep.ABLATIONS) - {"fused_geometry"} - cat_variants - conn_variants
    size = {"small": 0.1, "medium": 0.1, "large": 0.8}
    kitchen = {c: 5.0 if c == "kitchen" else 1.0 for c in cmap.categories}
    cat_models = {ep.category_model_name(k, readings=r, scatter=sc, pooling=pool): {"room1": kitchen}
                  for k, sc, pool in ep.CATEGORY_MODEL_VARIANTS for r in (True, False)}
    with_fused = ep.ablation_probabilities(cmap, ["room1", "room3"], room_geometry={"fused": {"room1": {"size": size}}},
                                           place_geometry={"p2": {"shape": {"rectangular": 0.7, "square": 0.3}}},
                                           room_categories=cat_models,
                                           connectivity_ontologies={k: cmap.ontology for k in ep.CONNECTIVITY_VARIANTS})
    assert set(with_fused) == set(ep.ABLATIONS)
    # the room category variant: the category factor instead of every shape / size reading and room factor
    no_geo = ep.rebuild_map(cmap, place_properties=["appearance"], room_geometry=False)
    no_geo.set_room_category_evidence("room1", kitchen)
    name = ep.category_ablation_name(4, readings=True)
    np.testing.assert_allclose(with_fused[name], _cat(no_geo, ["room1", "room3"]), atol=1e-9)
    assert with_fused[name][0][cmap.categories.index("kitchen")] > probs["full"][0][cmap.categories.index("kitchen")]
    # the extent-only one keeps the places' shape readings
    with_places = ep.rebuild_map(cmap, place_properties=["appearance"], room_geometry=False,
                                 add_place_properties={"p2": {"shape": {"rectangular": 0.7, "square": 0.3}}})
    with_places.set_room_category_evidence("room1", kitchen)
    np.testing.assert_allclose(with_fused[ep.category_ablation_name(4, readings=False)],
                               _cat(with_places, ["room1", "room3"]), atol=1e-9)
    # the extent-only one without any shape reading is the readings variant's map with the other factor
    np.testing.assert_allclose(with_fused["room_category_extent_only_k4"], _cat(no_geo, ["room1", "room3"]), atol=1e-9)
    np.testing.assert_allclose(with_fused["fused_geometry"],
                               _cat(ep.rebuild_map(cmap, place_properties=["appearance"],
                                                   replace_room_geometry={"room1": {"size": size}}),
                                    ["room1", "room3"]), atol=1e-9)
    for v, P in probs.items():
        assert P.shape == (2, len(cmap.categories)), v
        np.testing.assert_allclose(P.sum(axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(probs["prior"][0], probs["prior"][1])
    np.testing.assert_allclose(probs["full"], _cat(cmap, ["room1", "room3"]), atol=1e-9)


def test_connectivity_variant_ablation_is_the_map_under_that_connectivity():
    from semgraph.ontology.learning import CooccurrenceCounts, learn_connectivity, with_connectivity

    cmap = _toy_map()
    cats = cmap.categories
    N = np.zeros((len(cats), len(cats)))
    h, k = cats.index("hallway"), cats.index("kitchen")
    N[h, k] = N[k, h] = 20.0                      # kitchens open on corridors, nothing else was seen
    counts = CooccurrenceCounts(list(cats), N, {}, np.ones(len(cats)), {}, 1, 0)
    onto = with_connectivity(cmap.ontology, learn_connectivity(counts, alpha=0.1), {"model": "pmi", "alpha": 0.1})
    assert onto.provenance["connectivity"]["alpha"] == 0.1 and cmap.ontology.connectivity != onto.connectivity
    probs = ep.ablation_probabilities(cmap, ["room3"], connectivity_ontologies={"kitchens": onto})
    # built independently: the same rooms and evidence on that ontology, links on
    ref = _toy_map(onto, connectivity_factors=True)
    np.testing.assert_allclose(probs["connectivity_kitchens"], _cat(ref, ["room3"]), atol=1e-6)
    assert probs["connectivity_kitchens"][0][k] > probs["full"][0][k]   # next to the asserted hallway


def test_base_detector_ablation_is_the_map_under_the_base_ontologys_detectors():
    from semgraph.ontology import load_ontology
    from semgraph.ontology.learning import DetectionRecord, learn_detectors

    base = load_ontology("office")
    # a detector that never raises false alarms and finds everything: one seen computer is strong evidence
    learned = learn_detectors(base, [DetectionRecord("computer", 1, 1)] * 200 + [DetectionRecord("computer", 0, 0)] * 200)
    assert learned.detector("computer").true_negative > 0.95
    cmap = ConceptualMap(learned)
    cmap.add_room("room1", places=["p1"])
    cmap.observe_objects("room1", "computer", 1)
    probs = ep.ablation_probabilities(cmap, ["room1"])
    ref = ConceptualMap(base)  # built independently with the CogX detectors
    ref.add_room("room1", places=["p1"])
    ref.observe_objects("room1", "computer", 1)
    np.testing.assert_allclose(probs["base_detector"], _cat(ref, ["room1"]), atol=1e-9)
    assert np.abs(probs["full"] - probs["base_detector"]).max() > 1e-3


def test_naive_bayes_uses_observations_and_ignores_unsearched_objects():
    from semgraph.evaluation.naive_bayes import BernoulliRoomClassifier

    cmap = _toy_map()
    P = ep.naive_bayes_proba(cmap, ["room1", "room2", "room3"])
    nb = BernoulliRoomClassifier.from_ontology(cmap.ontology, use_detector=True)
    order = [list(nb.classes_).index(c) for c in cmap.categories]
    x = np.full((1, len(nb.object_names_)), np.nan)
    x[0, nb.object_names_.index("cereal_box")] = 1.0
    x[0, nb.object_names_.index("toilet_paper")] = 0.0
    np.testing.assert_allclose(P[2], nb.predict_proba(x)[0, order], atol=1e-12)
    # room2 has no object observation: the posterior is the prior
    prior = np.asarray(cmap.ontology.category_prior(), dtype=float)
    np.testing.assert_allclose(P[1], prior / prior.sum(), atol=1e-9)
    k = cmap.categories.index("kitchen")
    assert P[2][k] > 2 * prior[k] / prior.sum()  # a cereal box raises P(kitchen)


def test_object_presence_holdout_hides_then_restores_the_observations():
    cmap = _toy_map()
    before = _cat(cmap)
    obs_before = dict(cmap.object_observations)
    rows = ep.object_presence_holdout(cmap, ["room1", "room3"], {"room1": {"computer": 1, "book": 2}, "room3": {"cereal_box": 1}})
    assert len(rows) == 2 * len(cmap.objects)
    r = {(x["room"], x["object"]): x for x in rows}
    assert r[("room1", "computer")]["present"] == 1 and r[("room1", "robot")]["present"] == 0
    assert r[("room1", "computer")]["observed"] and not r[("room1", "robot")]["observed"]
    # with its own observations hidden, P(computer in room1) is a prediction, not the observation
    held_out_p = r[("room1", "computer")]["p_map"]
    assert 0.0 < held_out_p < cmap.object_presence("room1", "computer")
    assert cmap.object_observations == obs_before
    np.testing.assert_allclose(_cat(cmap), before, atol=1e-6)


# ------------------------------------------------------------------------------------------ aggregation
def _fake_result(seq, classes, rows, probes=(), pairs=()):
    return {
        "building": "Stockholm", "sequence": seq, "classes": classes,
        "map_summary": {"rooms": len(rows)}, "true_rooms_visited": len(rows),
        "rooms": [{"room": f"room{i}", "true_room": f"T{i}", "true_category": t, "places": 2,
                   "proba": {v: p for v in ep.ABLATIONS}} for i, (t, p) in enumerate(rows)],
        "true_rooms": [{"true_room": f"T{i}", "true_category": t, "mapped_room": f"room{i}",
                        "map": classes[int(np.argmax(p))], "p_true": p[classes.index(t)]} for i, (t, p) in enumerate(rows)],
        "accuracy_over_events": {"accuracy": [None, 0.0, 0.5, 1.0], "n_rooms": [0, 1, 2, 2]},
        "object_presence": list(pairs), "placeholder_probes": list(probes),
        "speed": {"steps": 10, "inference_events": 3, "inference_ms_mean": 1.0, "inference_ms_median": 1.0,
                  "inference_ms_p95": 2.0, "inference_ms_max": 3.0, "run_s": 1.0, "peak_rss_mb": 100.0},
    }


def test_aggregate_pools_rooms_parts_presence_and_placeholders():
    classes = ["a", "b"]
    pairs = [{"room": "r", "object": "o", "present": 1, "p_map": 0.9, "p_prior": 0.5},
             {"room": "s", "object": "o", "present": 0, "p_map": 0.2, "p_prior": 0.5}]
    probes = [{"true_category": "b", "categories": {"a": 0.3, "b": 0.7}},
              {"true_category": "a", "categories": None}]
    r1 = _fake_result("floor6_cloudy_a1", classes, [("a", [0.9, 0.1]), ("b", [0.6, 0.4])], probes, pairs)
    r2 = _fake_result("floor6_cloudy_b", classes, [("b", [0.2, 0.8])])
    agg = ep.aggregate([r1, r2], prior=np.array([0.75, 0.25]))
    assert agg["rooms_scored"] == 3
    assert agg["variants"]["full"]["accuracy"] == pytest.approx(2 / 3)
    assert agg["parts"]["A"]["true_rooms_correct"] == 1 and agg["parts"]["B"]["true_rooms_correct"] == 1
    assert agg["parts"]["B"]["sequences_all_true_rooms_correct"] == 1
    assert agg["object_presence"]["auroc_map"] == 1.0 and agg["object_presence"]["auroc_prior"] == 0.5
    ph = agg["placeholders"]
    assert ph["probes"] == 2 and ph["with_placeholder"] == 1
    assert ph["accuracy_map"] == 1.0 and ph["accuracy_prior"] == 0.0
    assert agg["accuracy_over_time"]["mean_accuracy"][-1] == 1.0
    md = ep.report_markdown({"tests": {"toy": agg}})
    assert "| full | 66.7 % |" in md and "floor6_cloudy_b" in md
    # paired against the full model, clustered by true room (T0 is seen in both runs: 2 clusters)
    r2["rooms"][0]["proba"]["prior"] = [0.5, 0.5]
    agg = ep.aggregate([r1, r2], prior=np.array([0.75, 0.25]))
    vs = agg["variants"]["prior"]["log_loss_vs_full"]
    assert vs["clusters"] == 2 and vs["n"] == 3
    assert vs["difference"] == pytest.approx((np.log(0.8) - np.log(0.5)) / 3)
    assert agg["variants"]["full"]["log_loss_vs_full"]["difference"] == 0.0
    assert "(2 true rooms)" in ep.report_markdown({"tests": {"toy": agg}})


def test_aggregate_rejects_results_without_rooms():
    with pytest.raises(ep.ProtocolError, match="no sequence"):
        ep.aggregate([{"rooms": []}])


def test_part_and_curve_resampling():
    assert ep.aggregation._part("floor6_night_a2") == "A" and ep.aggregation._part("floor6_base_sunny_b") == "B"
    assert ep.aggregation._part("seq3_cloudy1", "Saarbrucken") == "seq3"
    assert ep.aggregation._resample_curve([None, 0.5, 1.0], 3) == [None, 0.5, 1.0]
    assert ep.aggregation._resample_curve([], 2) == [None, None]


def test_typical_appearances_use_the_category_row_argmax():
    from semgraph.evaluation.runs import DEMO_FLOORPLAN
    from semgraph.ontology.learning import FLOORPLAN_TO_OFFICE
    from semgraph.simulation import world_from_floorplan

    world = world_from_floorplan(DEMO_FLOORPLAN, "office", category_map=FLOORPLAN_TO_OFFICE, place_objects=False)
    onto = world.ontology
    world = ep.typical_appearances(world, onto)
    values = onto.property_values("appearance")
    table = onto.property_table("appearance")
    cats = [r for r in world.rooms.values() if r.category is not None]
    assert cats
    for r in cats:
        assert r.appearance == values[int(np.argmax(table[onto.category_index(r.category)]))]


# ------------------------------------------------------------------------------------------ CLI parsing
def test_cli_parses_run_and_eval():
    p = build_parser()
    a = p.parse_args(["run", "--world", "cold", "--building", "Stockholm", "--sequence", "floor6_cloudy_b",
                      "--seed", "3", "--max-steps", "50", "-o", "x"])
    assert (a.world, a.building, a.sequence, a.seed, a.max_steps, a.out) == ("cold", "Stockholm", "floor6_cloudy_b", 3, 50, "x")
    assert a.func.__module__ == "semgraph.commands.run"
    b = p.parse_args(["eval", "--quick", "--workers", "2", "--ray", "auto", "-o", "res"])
    assert (b.quick, b.workers, b.ray, b.out) == (True, 2, "auto", "res")
    assert b.func.__module__ == "semgraph.commands.evaluate"
    with pytest.raises(SystemExit):
        p.parse_args(["run", "--world", "mars"])


def test_cli_rejects_bad_numbers(capsys, tmp_path):
    assert main(["eval", "--workers", "0", "-o", str(tmp_path)]) == 2
    assert "--workers" in capsys.readouterr().err
    assert main(["run", "--max-steps", "0", "-o", str(tmp_path)]) == 2
    assert "--max-steps" in capsys.readouterr().err
    assert main(["run", "--assertions", "1.5", "-o", str(tmp_path)]) == 2


# ------------------------------------------------------------------------------------------ real data
@pytest.fixture(scope="module")
def tiny_models(tmp_path_factory):
    from semgraph.config import data_root

    root = data_root()
    if root is None or not (root / "cold").is_dir():
        pytest.skip("shared COLD data not found; real-data test skipped")
    return ep.train_protocol_models(max_places_per_sequence=3)


@pytest.mark.realdata
def test_protocol_models_are_learned_on_the_training_floors(tiny_models):
    m = tiny_models
    assert m.info["floors"] == ["floor4", "floor5", "floor7"] and m.info["train_sequences"] == 24
    assert set(m.laser_models) == {"shape", "size"}
    assert m.doorway_model is not None and m.info["doorway_model"]["doorways"] > 0
    assert m.info["connectivity"]["model"] == "pmi" and m.info["connectivity"]["alpha"] > 0
    assert m.ontology.provenance["connectivity"]["alpha"] == m.info["connectivity"]["alpha"]
    assert m.ontology.name == "office_cold457"
    assert "appearance" in m.ontology.property_names and m.ontology.object_names  # kept from office
    assert m.ontology.provenance["base"] == "office"
    # detector models learned from the training runs' object searches (or the reason they are not)
    if m.info["detectors"]["model"] == "learned":
        learned = m.ontology.provenance["detectors"]["per_class"]
        assert learned and all(v["searches"] > 0 for v in learned.values())
        assert all(m.ontology.detector(o).true_positive == v["fitted"][0] for o, v in learned.items())
    else:
        assert m.info["detectors"]["reason"]


@pytest.mark.realdata
def test_one_short_floor6_sequence_end_to_end(tiny_models):
    result = ep.evaluate_sequence({"building": "Stockholm", "sequence": "floor6_cloudy_a1", "models": tiny_models,
                                   "max_steps": 60})
    assert result["speed"]["steps"] == 60 and result["speed"]["inference_events"] > 0
    assert result["speed"]["inference_ms_mean"] > 0 and result["speed"]["peak_rss_mb"] > 10
    assert result["rooms"], "the first 60 steps of floor6_cloudy_a1 cross categorised rooms"
    for row in result["rooms"]:
        assert row["true_room"].startswith("6-") and row["true_category"] in result["classes"]
        # the fused variant needs fused room models (the tiny training cannot cross-fit: too few doorways)
        missing = (set() if tiny_models.fused_geometry_models else {"fused_geometry"}) | {
            ep.category_ablation_name(k, readings=r, scatter=sc, pooling=pool) for k, sc, pool in ep.CATEGORY_MODEL_VARIANTS
            for r in (True, False)
            if ep.category_model_name(k, readings=r, scatter=sc, pooling=pool) not in tiny_models.room_category_models} | {
            ep.category_extent_only_ablation_name(k, sc) for k, sc, _ in ep.CATEGORY_MODEL_VARIANTS
            if ep.category_model_name(k, readings=False, scatter=sc) not in tiny_models.room_category_models}
        assert set(row["proba"]) == set(ep.ABLATIONS) - missing
    assert len(result["object_presence"]) == len(result["rooms"]) * 6
    json.dumps(result)  # JSON-ready
    agg = ep.aggregate([result], prior=tiny_models.ontology.category_prior())
    # the pooled accuracy is the fraction of rows whose arg-max full-model probability is the truth
    right = [int(np.argmax(r["proba"]["full"]) == result["classes"].index(r["true_category"])) for r in result["rooms"]]
    assert agg["variants"]["full"]["accuracy"] == pytest.approx(np.mean(right))
    assert agg["rooms_scored"] == len(result["rooms"])


@pytest.mark.realdata
def test_unknown_sequence_is_a_clear_error(tiny_models):
    with pytest.raises(ep.ProtocolError, match="floor9"):
        ep.run_sequence("Stockholm", "floor9_x", tiny_models, max_steps=5)


@pytest.mark.realdata
@pytest.mark.slow
def test_eval_quick_writes_tables_and_figures(shared_data, tmp_path, monkeypatch):
    monkeypatch.setenv("SEMGRAPH_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "res"
    assert main(["eval", "--quick", "--workers", "1", "--quiet", "-o", str(out)]) == 0
    rep = json.loads((out / "paper_eval_quick.json").read_text())
    assert list(rep["tests"]) == ["Stockholm floor 6"] and rep["quick"] is True
    assert rep["command"] == "semgraph eval --quick --workers 1"      # the command that reproduces the file
    assert rep["tests"]["Stockholm floor 6"]["sequences"] == 1
    assert (out / "paper_eval_quick.md").read_text().startswith("# Paper evaluation protocol")
    for name in ("paper_eval_quick_summary.png", "paper_eval_quick_floor6_cloudy_a1_semantic_map.png",
                 "paper_eval_quick_floor6_cloudy_a1_belief_evolution.png"):
        assert (out / name).stat().st_size > 1000, name


@pytest.mark.realdata
def test_eval_passes_workers_and_ray_address_to_run_batch(shared_data, tmp_path, monkeypatch):
    from semgraph.evaluation import batch
    from semgraph.ontology import load_ontology

    seen = {}

    def fake_run_batch(fn, jobs, workers=None, ray_address=None, progress=True, **kw):
        seen.update(fn=fn, jobs=list(jobs), workers=workers, ray=ray_address)
        return []

    monkeypatch.setattr(batch, "run_batch", fake_run_batch)
    monkeypatch.setattr(ep.suite, "load_or_train_models",
                        lambda **kw: ep.ProtocolModels(load_ontology("office"), {}, {"n_beams": 180, "max_range_m": 10.0}))
    assert main(["eval", "--workers", "2", "--ray", "ray://head:10001", "--quiet", "-o", str(tmp_path)]) == 2
    assert seen["fn"] is ep.evaluate_sequence and seen["workers"] == 2 and seen["ray"] == "ray://head:10001"
    tests = [j["test"] for j in seen["jobs"]]
    assert tests.count("Stockholm floor 6") == 18 == tests.count(ep.MATCHED_TEST)
    assert {j["world"] for j in seen["jobs"] if j["test"] != ep.MATCHED_TEST} == {"independent"}
    assert tests.count("Saarbrücken (trained on Stockholm)") == 8
    assert sum("figures_dir" in j for j in seen["jobs"]) == 1


def test_ceiling_posteriors_against_a_direct_computation():
    import math
    from types import SimpleNamespace

    from semgraph.ontology import load_ontology
    from semgraph.ontology.learning import shape_of, size_of

    onto = load_ontology("office")
    square = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], dtype=float)
    rooms = {"a": SimpleNamespace(polygon=square, appearance=None, category="single_office"),
             "b": SimpleNamespace(polygon=square * 2, appearance="office", category="double_office")}
    counts = {"a": {"computer": 1}, "b": {"computer": 2, "book": 3}}
    world = SimpleNamespace(rooms=rooms, object_counts=lambda r: counts[r])
    P = ep.ceiling_posteriors(world, onto, ["a", "b"], appearance="sampled")
    cats = onto.category_names
    for i, r in enumerate(["a", "b"]):
        w = []
        for k, _c in enumerate(cats):
            v = onto.category_prior()[k]
            for o in onto.object_names:
                lam, n = onto.object_rate(o)[k], counts[r].get(o, 0)
                v *= math.exp(-lam) * lam ** n / math.factorial(n)
            if rooms[r].appearance:
                v *= onto.property_table("appearance")[k, onto.value_index("appearance", rooms[r].appearance)]
            v *= onto.property_table("shape")[k, onto.value_index("shape", shape_of(rooms[r].polygon))]
            v *= onto.property_table("size")[k, onto.value_index("size", size_of(rooms[r].polygon))]
            w.append(v)
        np.testing.assert_allclose(P[i], np.array(w) / sum(w), rtol=1e-9, atol=1e-15)
    # the typical world: the appearance value rules out every category whose typical value differs
    T = ep.ceiling_posteriors(world, onto, ["b"], appearance="typical")[0]
    typical = np.argmax(onto.property_table("appearance"), axis=1)
    off = typical != onto.value_index("appearance", "office")
    assert np.all(T[off] == 0.0) and T.sum() == pytest.approx(1.0)


@pytest.mark.slow
@pytest.mark.realdata
def test_accuracy_floor_on_a_fixed_short_sequence(tiny_models):
    """Accuracy floor of the whole pipeline (learned doorway model, doors as chains, evidence once) on
    the first 300 steps of floor6_cloudy_b with tiny training sets: it fails when room formation or
    the evidence model regresses (e.g. per-place outputs overwritten, doors cutting the corridor)."""
    result = ep.evaluate_sequence({"building": "Stockholm", "sequence": "floor6_cloudy_b", "models": tiny_models,
                                   "max_steps": 300, "probe_placeholders": False, "object_holdout": False})
    agg = ep.aggregate([result], prior=tiny_models.ontology.category_prior())
    rl = agg["room_level"]
    assert rl["visited_true_rooms"] >= 3
    # floor at the level measured with these tiny training sets (1 of 3 visited true rooms: the meeting
    # room merges into the corridor); raise it when the pipeline improves
    assert rl["visited_true_room_accuracy"] >= 0.33, result["visited_true_rooms"]


def test_room_geometry_source_defaults_to_what_the_models_have():
    from types import SimpleNamespace

    from semgraph.evaluation.protocol.settings import DEFAULT_ROOM_GEOMETRY, room_geometry_source

    with_fused = SimpleNamespace(fused_geometry_models={"size": object()})
    without = SimpleNamespace(fused_geometry_models={})
    with_all = SimpleNamespace(fused_geometry_models={"size": object()},
                               room_category_models={ep.category_model_name(4, readings=True): object()})
    assert room_geometry_source(with_all) == DEFAULT_ROOM_GEOMETRY == "room_category"
    assert room_geometry_source(with_fused) == "fused"              # no room category model: the next one
    assert room_geometry_source(without) == "extent_and_places"
    assert room_geometry_source(with_fused, "extent_and_places") == "extent_and_places"
    with pytest.raises(ep.ProtocolError, match="needs fused"):
        room_geometry_source(without, "fused")
    with pytest.raises(ep.ProtocolError, match="must be one of"):
        room_geometry_source(with_fused, "rectangle")


def test_room_category_sources_need_their_model_and_give_it_to_the_mapper():
    from types import SimpleNamespace

    from semgraph.evaluation.protocol.settings import (
        DEFAULT_CATEGORY_SHRINKAGE,
        room_geometry_source,
        source_category_model,
    )

    with_readings, extent_only = object(), object()
    models = SimpleNamespace(fused_geometry_models={}, room_category_models={
        ep.category_model_name(DEFAULT_CATEGORY_SHRINKAGE, readings=True): with_readings,
        ep.category_model_name(DEFAULT_CATEGORY_SHRINKAGE, readings=False): extent_only})
    assert room_geometry_source(models, "room_category") == "room_category"
    assert source_category_model(models, "room_category") is with_readings
    assert source_category_model(models, "room_category_extent_and_places") is extent_only
    assert source_category_model(models, "fused") is None
    bare = SimpleNamespace(fused_geometry_models={}, room_category_models={})
    with pytest.raises(ep.ProtocolError, match="needs a room category model with readings"):
        room_geometry_source(bare, "room_category")
    with pytest.raises(ep.ProtocolError, match="needs a room category model"):
        room_geometry_source(bare, "room_category_extent_and_places")


def test_laser_stretch_must_be_at_least_one(capsys, tmp_path):
    with pytest.raises(ep.ProtocolError, match="laser_stretch"):
        ep.train_protocol_models(laser_stretch=0.5)
    assert main(["eval", "--laser-stretch", "0.9", "-o", str(tmp_path)]) == 2
    assert "--laser-stretch" in capsys.readouterr().err


def test_laser_floorplans_names_a_floor_plan_type(capsys, tmp_path):
    with pytest.raises(ep.ProtocolError, match="laser_floorplans must be one of"):
        ep.train_protocol_models(laser_floorplans="HOSPITAL")
    with pytest.raises(SystemExit) as exc:             # refused by the parser, before any training
        main(["eval", "--laser-floorplans", "HOSPITAL", "-o", str(tmp_path)])
    assert exc.value.code == 2
    assert "--laser-floorplans: invalid choice: 'HOSPITAL'" in capsys.readouterr().err


def test_run_and_eval_take_the_same_floor_plan_option():
    for cmd in ("run", "eval"):
        assert build_parser().parse_args([cmd, "--laser-floorplans", "OFFICE"]).laser_floorplans == "OFFICE"
        assert build_parser().parse_args([cmd, "--laser-floorplans", "none"]).laser_floorplans == "none"
        assert build_parser().parse_args([cmd]).laser_floorplans == "auto"


def test_auto_floor_plans_fall_back_to_cold_scans_when_the_data_root_has_none(tmp_path, monkeypatch):
    """The default trains on the OFFICE floor plans when the data root holds them; without them it says so in
    the models' info instead of failing; "none" turns them off; an explicit type must exist."""
    from semgraph.evaluation.protocol.models import _laser_floorplan_type

    (tmp_path / "floorplans" / "OFFICE").mkdir(parents=True)
    monkeypatch.setenv("SEMGRAPH_DATA", str(tmp_path))
    kind, info = _laser_floorplan_type("auto")
    assert kind is None and "no OFFICE floor plans under the data root" in info["skipped"]
    (tmp_path / "floorplans" / "OFFICE" / "a.xml").write_text("<building/>")
    assert _laser_floorplan_type("auto") == ("OFFICE", None)
    assert _laser_floorplan_type("none") == (None, None) and _laser_floorplan_type(None) == (None, None)
    assert _laser_floorplan_type("school") == ("SCHOOL", None)
    assert ep.LASER_FLOORPLANS[0] == "auto"
    with pytest.raises(ep.ProtocolError, match="laser_floorplans='SCHOOL': "):   # asked for, not there
        from semgraph.evaluation.protocol.models import _floorplan_training_rows
        _floorplan_training_rows("SCHOOL", {}, 180, 10.0, 0)


@pytest.mark.realdata
def test_floorplan_training_rows_follow_the_selected_classes(data_path):
    """The floor-plan rows of the protocol's laser training carry the training floors' (selected) classes, one
    room group per space, and the info names what they are."""
    from semgraph.datasets.floorplans import load_floorplans
    from semgraph.evaluation.protocol.models import PAPER_CLASSES, _floorplan_training_rows
    from semgraph.ontology.geometry_classes import outline_labels

    data_path("floorplans", "OFFICE")
    classes = {"shape": PAPER_CLASSES["shape"], "size": PAPER_CLASSES["size"]}
    (x, labels, groups), info = _floorplan_training_rows("OFFICE", classes, 180, 10.0, seed=0)
    assert x.shape[0] == len(labels["shape"]) == len(groups) == info["scans"] and info["plans"] == 15
    plans = {p.id: p for p in load_floorplans("OFFICE")}
    for g, shp, siz in list(zip(groups, labels["shape"], labels["size"]))[::97]:
        pid, sid = g.split("/")
        assert outline_labels(classes, plans[pid].spaces[sid].polygon) == {"shape": shp, "size": siz}
    assert "no furniture" in info["description"]


@pytest.mark.realdata
def test_stretched_training_copies_are_labelled_from_their_stretched_rooms(shared_data):
    from semgraph.datasets.cold_laser import cold_laser_samples
    from semgraph.evaluation.protocol import models as pm
    from semgraph.properties.scan_stretch import ScanStretch

    s = cold_laser_samples(["floor4_cloudy_a1"], building="Stockholm", max_places_per_sequence=6, rng=0)
    mask = s.has_room_label
    classes = {"size": pm.PAPER_CLASSES["size"]}
    x, labs, src = pm._stretched_training_copies(s, mask, "Stockholm", classes, ScanStretch(max_factor=1.5, copies=2), 0)
    assert x.shape[0] == 2 * int(mask.sum()) and np.all(mask[src]) and set(labs) == {"size"}
    assert np.all(np.isfinite(x))
    # a copy's label is the paper's size rule on its room's outline stretched by at most 1.5 per axis:
    # the longest edge stays within [long / 1.5, long * 1.5], so the label can move at most one class
    order = ("small", "medium", "large")
    for i, lab in zip(src, labs["size"]):
        assert abs(order.index(lab) - order.index(s.size[i])) <= 1


@pytest.mark.realdata
def test_shape_classes_selected_equivalent_offers_the_equivalent_ratio(shared_data):
    from semgraph.evaluation.protocol import models as pm
    from semgraph.ontology import load_ontology
    from semgraph.ontology.learning import COLD_TO_OFFICE, annotated_maps_from_cold

    floors = ("floor4", "floor5", "floor7")
    maps = annotated_maps_from_cold("Stockholm", floors=list(floors))
    cats = load_ontology("office").category_names
    default = pm._geometry_classes("Stockholm", floors, maps, shape="selected", size="selected", categories=cats)
    both = pm._geometry_classes("Stockholm", floors, maps, shape="selected-equivalent", size="selected", categories=cats)
    assert default["shape"].feature == "ratio"
    # on these floors the equivalent rectangle predicts the category better (measured 2026-12-25)
    assert both["shape"].feature == "equivalent_ratio" and both["size"] == default["size"]
    assert COLD_TO_OFFICE  # the category map the choice used
    with pytest.raises(ep.ProtocolError, match="shape_classes"):
        pm._geometry_classes("Stockholm", floors, maps, shape="equivalent", size="selected", categories=cats)
