"""What-if views (ConceptualMap.given): warm-started from the map's messages, equal to exact
inference with the conditions as hard evidence, and never changing the map."""

from __future__ import annotations

import numpy as np
import pytest
from test_conceptual_map import add_observed_room

from semgraph.chaingraph import FactorError, exact_infer
from semgraph.chaingraph.fork import fork_engine
from semgraph.conceptual import ConceptualMap, QueryError


@pytest.fixture
def loop_map() -> ConceptualMap:
    cmap = ConceptualMap("office")
    cmap.exact_max_rooms = 0  # these tests are about BP's warm-started forks on a loopy map
    add_observed_room(cmap, "hall", ["h1", "h2"], shape="elongated", size="large", appearance="hallway")
    add_observed_room(cmap, "a", ["a1", "a2"], shape="rectangular")
    add_observed_room(cmap, "b", ["b1"])
    add_observed_room(cmap, "k", ["k1"], appearance="kitchen", size="small")
    for x, y in (("hall", "a"), ("a", "b"), ("b", "hall"), ("hall", "k")):
        cmap.connect_rooms(x, y)
    cmap.observe_objects("k", "cereal_box", 1)
    cmap.assert_objects("a", "computer", 2)
    cmap.infer()
    return cmap


CONDITIONS = [
    {"a": "kitchen"},
    {"b.computer": 3, "hall.size": "small"},
    {"k": "bathroom", "a.computer": 0},
    {"hall": "hallway", "b": "single_office", "k.cereal_box": 2},
]


@pytest.mark.parametrize("conditions", CONDITIONS)
def test_given_equals_exact_inference_with_the_conditions_as_evidence(loop_map, conditions):
    cmap = loop_map
    before = cmap.to_dict(history=False)
    n_hist = len(cmap.history)
    view = cmap.given(conditions)
    g = cmap.graph.copy()
    for var, state in cmap._resolve_conditions(conditions).items():
        g.set_evidence(var, state)
    exact = exact_infer(g)
    for r in cmap.rooms:
        np.testing.assert_allclose(view.category(r).probabilities, exact.marginals[cmap.category_var(r)], atol=1e-6)
        for o in ("computer", "cereal_box"):
            np.testing.assert_allclose(view.object_count(r, o).probabilities,
                                       exact.marginals[cmap.count_var(r, o)], atol=1e-6)
        np.testing.assert_allclose(view.room_property(r, "size").probabilities,
                                   exact.marginals[cmap.room_property_var(r, "size")], atol=1e-6)
    # the map is untouched: same content, history, evidence, beliefs and no pending inference
    assert cmap.to_dict(history=False) == before and len(cmap.history) == n_hist
    assert not cmap.needs_inference
    plain = exact_infer(cmap.graph)
    for r in cmap.rooms:
        np.testing.assert_allclose(cmap.category(r).probabilities, plain.marginals[cmap.category_var(r)], atol=1e-6)


def test_given_matches_the_editable_copy_and_warm_starts(loop_map):
    cmap = loop_map
    view = cmap.given({"a": "kitchen"})
    copy = cmap.what_if({"a": "kitchen"})
    for r in cmap.rooms:
        np.testing.assert_allclose(view.category(r).probabilities, copy.category(r).probabilities, atol=1e-7)
    assert "warm start" in view.infer().details["stop_reason"] or view.infer().iterations <= copy.infer().iterations


def test_a_view_is_read_only_and_the_fork_refuses_structure_edits(loop_map):
    view = loop_map.given({"a": "kitchen"})
    with pytest.raises(QueryError, match="read-only"):
        view.add_room("x")
    with pytest.raises(QueryError, match="read-only"):
        view.observe_objects("a", "computer", 1)
    assert "x" not in loop_map.rooms
    engine = fork_engine(loop_map.engine)
    with pytest.raises(FactorError, match="evidence only"):
        engine.graph.add_variable("zzz", 2)
    assert "zzz" not in loop_map.graph


def test_query_conditions_use_the_view(loop_map):
    cmap = loop_map
    p = cmap.query("P(b = single_office | a = kitchen, hall.size = small)")
    assert p == pytest.approx(cmap.given({"a": "kitchen", "hall.size": "small"}).category("b")["single_office"])
    with pytest.raises(QueryError, match="no rooms"):
        ConceptualMap("office").given({})


def test_given_on_a_small_loopy_map_is_exact():
    cmap = ConceptualMap("office")
    for r in ("x", "y", "z"):
        cmap.add_room(r, places=[f"{r}1"])
        cmap.set_place_property(f"{r}1", "appearance", {"kitchen": 0.5, "office": 0.5})
    for a, b in (("x", "y"), ("y", "z"), ("x", "z")):
        cmap.connect_rooms(a, b)
    view = cmap.given({"x": "kitchen"})
    assert view.infer().method == "exact"
    ref = cmap.what_if({"x": "kitchen"})
    plain = exact_infer(ref.graph)
    for r in ("y", "z"):
        np.testing.assert_allclose(view.category(r).probabilities, plain.marginals[cmap.category_var(r)], atol=1e-10)


def test_view_and_map_share_evidence_arrays_copy_on_write(loop_map):
    """The view shares the map's compiled evidence arrays until one of them writes: editing the map
    after making a view changes neither the view's answers nor (the other way) the map's."""
    cmap = loop_map
    view = cmap.given({"a": "kitchen", "hall.size": "small"})
    copy = cmap.what_if({"a": "kitchen", "hall.size": "small"})
    v_before = {r: view.category(r).probabilities.copy() for r in cmap.rooms}
    # the map's engine now writes the evidence of two places (leaf rows and unary segments)
    cmap.set_place_property("b1", "appearance", "kitchen")
    cmap.set_place_property("h1", "size", "small")
    cmap.infer()
    exact = exact_infer(cmap.graph)
    for r in cmap.rooms:
        np.testing.assert_allclose(cmap.category(r).probabilities, exact.marginals[cmap.category_var(r)], atol=1e-6)
    # the view still answers as the copy made before the edits (its own evidence, the old map's)
    fresh = cmap.given({"a": "kitchen"})
    for r in cmap.rooms:
        np.testing.assert_array_equal(view.category(r).probabilities, v_before[r])
        np.testing.assert_allclose(view.category(r).probabilities, copy.category(r).probabilities, atol=1e-7)
    g = cmap.graph.copy()
    g.set_evidence(cmap.category_var("a"), cmap.categories.index("kitchen"))
    ref = exact_infer(g)
    for r in cmap.rooms:
        np.testing.assert_allclose(fresh.category(r).probabilities, ref.marginals[cmap.category_var(r)], atol=1e-6)


def test_hard_evidence_refresh_equals_a_fresh_compile(loop_map):
    """Clamping a core variable (non-finite unary) re-assembles only its segment; the flat arrays
    equal those of a fresh compilation."""
    from semgraph.chaingraph.compiled import compile_graph

    engine = fork_engine(loop_map.engine)
    g = engine.graph
    for var, state in loop_map._resolve_conditions({"a": "kitchen", "k.cereal_box": 0, "hall.size": "small"}).items():
        g.set_evidence(var, state)
    cg = engine.compiled
    assert cg.refresh_evidence(g)
    fresh = compile_graph(g)
    np.testing.assert_array_equal(cg.var_offset, fresh.var_offset)
    np.testing.assert_allclose(cg.unary_log, fresh.unary_log, atol=1e-12)
    np.testing.assert_array_equal(np.isneginf(cg.unary_log), np.isneginf(fresh.unary_log))
    # the map's own arrays are unchanged (no -inf from the fork's clamps)
    np.testing.assert_allclose(loop_map.engine.compiled.unary_log, compile_graph(loop_map.graph).unary_log, atol=1e-12)
