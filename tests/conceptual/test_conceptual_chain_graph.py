"""The conceptual map's model is a chain graph: its factor graph is the chain graph's conversion, and the
posteriors it gives equal exact inference on the chain-graph factorisation (an independent computation)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from semgraph.chaingraph import ChainGraph, ChainGraphError, exact_infer
from semgraph.chaingraph.chain_graph import Conditional, Potential
from semgraph.chaingraph.live_chain_graph import LiveChainGraph
from semgraph.conceptual import ConceptualMap


def _small_map() -> ConceptualMap:
    m = ConceptualMap("office", max_count=4)
    m.add_room("r1", places=["p1", "p2"])
    m.add_room("r2", places=["p3"])
    m.add_room("r3", places=["p4"])
    m.connect_rooms("r1", "r2")
    m.connect_rooms("r2", "r3")
    m.set_place_property("p1", "shape", {"elongated": 0.8, "rectangular": 0.2})
    m.set_place_property("p2", "appearance", {"hallway": 0.6, "office": 0.4})
    m.set_place_property("p3", "size", {"small": 0.7, "medium": 0.3})
    m.set_place_property("p4", "appearance", {"kitchen": 0.9, "office": 0.1})
    m.observe_objects("r3", "cereal_box", 1)
    m.assert_category("r2", "office")
    return m


def _factor_set(graph):
    """Factors as comparable items: (scope names, rounded table bytes)."""
    return sorted((tuple(v.name for v in f.scope), np.round(f.table, 12).tobytes()) for _, f in graph.iter_factors())


def test_map_factor_graph_is_the_chain_graph_conversion():
    m = _small_map()
    assert isinstance(m.model, LiveChainGraph) and m.graph is m.model.factor_graph
    converted = ChainGraph.to_factor_graph(m.model)  # the base class's batch conversion, normalisers and all
    assert _factor_set(converted) == _factor_set(m.graph)
    # the structure the live rule relies on: room categories in parentless components, every other
    # variable the child of exactly one conditional
    comps = m.model.components()
    cats = {m.category_var(r) for r in m.rooms}
    for comp in comps:
        parents = m.model.parents_of_component(comp)
        if set(comp) & cats:
            assert set(comp) <= cats | {a for a in m.assertions} and not parents
        else:
            assert len(comp) == 1 and len(parents) == 1
    kinds = {type(t) for t in m.model._tables.values()}
    assert kinds == {Conditional, Potential}


def test_map_posteriors_equal_exact_inference_on_the_chain_graph():
    m = _small_map()
    m.infer()
    converted = ChainGraph.convert(m.model)
    fg = converted.graph
    for name, state in m.graph.evidence.items():
        fg.set_evidence(name, state)
    for name, lik in m.graph.likelihoods.items():
        fg.set_likelihood(name, lik)
    exact = exact_infer(fg)
    for r in m.rooms:  # a chain of rooms: BP is exact on this tree-structured model
        np.testing.assert_allclose(m.category(r).probabilities, exact.marginals[m.category_var(r)], atol=1e-8)


def test_posterior_by_brute_force_enumeration_of_the_chain_graph():
    """Two rooms, one property each: sum over all joint states of the chain-graph factorisation."""
    m = ConceptualMap("office")
    m.add_room("a", places=["pa"])
    m.add_room("b", places=["pb"])
    m.connect_rooms("a", "b")
    m.set_place_property("pa", "size", {"small": 0.9, "large": 0.1})
    m.set_place_property("pb", "shape", {"square": 0.7, "elongated": 0.3})
    onto = m.ontology
    prior = np.asarray(onto.category_prior(), dtype=float)
    conn = m._connectivity
    size = np.asarray(onto.property_table("size"), dtype=float)
    shape = np.asarray(onto.property_table("shape"), dtype=float)
    lik_size = m.graph.likelihoods[m.place_var("pa", "size")]
    lik_shape = m.graph.likelihoods[m.place_var("pb", "shape")]
    n = len(m.categories)
    joint = np.zeros((n, n))
    for ca, cb in itertools.product(range(n), range(n)):
        # room-level property and count variables sum out to 1 (their conditionals are normalised)
        joint[ca, cb] = prior[ca] * prior[cb] * conn[ca, cb] * (size[ca] @ lik_size) * (shape[cb] @ lik_shape)
    joint /= joint.sum()
    np.testing.assert_allclose(m.category("a").probabilities, joint.sum(axis=1), atol=1e-9)
    np.testing.assert_allclose(m.category("b").probabilities, joint.sum(axis=0), atol=1e-9)


def test_live_chain_graph_refuses_a_structure_that_would_need_a_normaliser():
    cg = LiveChainGraph()
    cg.add_variable("room", ["a", "b"])
    cg.add_variable("x", ["0", "1"])
    cg.add_conditional("x", ["room"], [[0.5, 0.5], [0.2, 0.8]])
    with pytest.raises(ChainGraphError, match="already has factors"):
        cg.add_conditional("x", ["room"], [[0.5, 0.5], [0.2, 0.8]])
    with pytest.raises(ChainGraphError, match="children of conditionals"):
        cg.add_potential(["x", "room"], np.ones((2, 2)))
    with pytest.raises(ChainGraphError, match="sum to 1"):
        cg.add_variable("y", ["0", "1"])
        cg.add_conditional("y", ["room"], [[0.5, 0.6], [0.2, 0.8]])
    fid = cg.factor_graph.factors_of("x")[0]
    cg.remove_factor(fid)
    cg.add_conditional("x", ["room"], [[0.1, 0.9], [0.2, 0.8]])  # a fresh child again
    assert len(cg.conditionals) == 1 and cg.factor_graph.num_factors == 1


def test_what_if_copies_the_model():
    m = _small_map()
    other = m.what_if({"r1": "hallway"})
    assert other.model is not m.model and other.graph is other.model.factor_graph
    other.add_room("r9")
    assert m.category_var("r9") not in m.graph and "r9" not in m.rooms


def _triangle(m: ConceptualMap) -> None:
    for r, p in (("a", "pa"), ("b", "pb"), ("c", "pc")):
        m.add_room(r, places=[p])
    m.connect_rooms("a", "b")
    m.connect_rooms("b", "c")
    m.connect_rooms("a", "c")
    m.set_place_property("pa", "appearance", {"kitchen": 0.9, "office": 0.1})
    m.set_place_property("pb", "size", {"small": 0.8, "large": 0.2})
    m.set_place_property("pc", "shape", {"elongated": 0.9, "square": 0.1})


def _exact_reference(m: ConceptualMap) -> dict[str, np.ndarray]:
    fg = ChainGraph.convert(m.model).graph
    for name, lik in m.graph.likelihoods.items():
        fg.set_likelihood(name, lik)
    for name, state in m.graph.evidence.items():
        fg.set_evidence(name, state)
    ex = exact_infer(fg)
    return {r: ex.marginals[m.category_var(r)] for r in m.rooms}


def test_small_loopy_map_gets_exact_posteriors_and_loopy_bp_alone_does_not():
    m = ConceptualMap("office")
    _triangle(m)
    res = m.infer()
    assert res.method == "exact" and res.details["bp"]["converged"]
    ref = _exact_reference(m)
    for r in m.rooms:
        np.testing.assert_allclose(m.category(r).probabilities, ref[r], atol=1e-10)
    # the same map on loopy BP alone: approximate (why the small-map rule exists)
    bp_only = ConceptualMap("office")
    bp_only.exact_max_rooms = 0
    _triangle(bp_only)
    assert bp_only.infer().method != "exact"
    err = max(np.abs(bp_only.category(r).probabilities - ref[r]).max() for r in "abc")
    assert err > 1e-3
    # a tree-shaped map keeps BP (exact there), also warm-started
    m.disconnect_rooms("a", "c")
    assert m.infer().method != "exact"
    ref = _exact_reference(m)
    for r in m.rooms:
        np.testing.assert_allclose(m.category(r).probabilities, ref[r], atol=1e-8)


def test_exact_marginals_of_every_variable_with_nested_assertions_equal_the_full_junction_tree():
    m = ConceptualMap("office", max_count=4)
    _triangle(m)
    m.observe_objects("a", "computer", 2)
    m.assert_objects("b", "computer", "present")     # child of a count variable (nested conditional)
    m.assert_property("c", "size", "large")          # child of a room-level property variable
    m.assert_category("a", "kitchen")
    res = m.infer()
    assert res.method == "exact"
    full = exact_infer(m.graph)  # the junction tree of the whole factor graph: an independent computation
    for name in m.graph.variable_names:
        np.testing.assert_allclose(m._result.marginals[name], full.marginals[name], atol=1e-10, err_msg=name)
