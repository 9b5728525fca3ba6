"""Incremental compilation (semgraph.chaingraph.incremental): a graph grown by appended variables and
factors, run after every step with the same warm-started engine, gives the answers of a fresh
compilation and of exact inference; the extended arrays equal a fresh compilation's up to order."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from semgraph.chaingraph import BeliefPropagation, FactorGraph, NonConvergenceWarning, compile_graph, exact_infer
from semgraph.chaingraph.incremental import extend_compiled


def _table(rng, shape, zeros: bool = False) -> np.ndarray:
    t = rng.gamma(0.7, size=shape) + 1e-3
    if zeros:
        t[rng.random(shape) < 0.2] = 0.0
        t.flat[rng.integers(t.size)] = 1.0  # never all zero
    return t


def _grow(g: FactorGraph, rng, step: int, card_choices=(2, 3)) -> None:
    """One room-like step: a new hub variable with a prior, 1-3 leaf children with soft evidence,
    and links of the hub to 1-2 existing hubs (cycles appear from the second link on)."""
    hubs = [v for v in g.variable_names if v.startswith("h")]
    c = 3
    h = g.add_variable(f"h{step}", c)
    g.add_factor([h], rng.random(c) + 0.1)
    for other in rng.permutation(hubs)[: int(rng.integers(1, 3))] if hubs else []:
        # moderate couplings: loopy BP has one attracting fixed point, so warm and cold runs agree
        g.add_factor([h, g.variable(str(other))], 0.5 + rng.random((c, c)))
    for j in range(int(rng.integers(1, 4))):
        k = int(rng.choice(card_choices))
        leaf = g.add_variable(f"l{step}.{j}", k)
        # the leaf first or second in the factor's scope; a hub always has a leaf child, so it is
        # never the summed-out end of a link (a new factor on a summed-out leaf recompiles)
        order = [leaf, h] if hubs and rng.random() < 0.5 else [h, leaf]
        g.add_factor(order, _table(rng, tuple(v.cardinality for v in order)))
        if rng.random() < 0.6:
            g.set_likelihood(leaf.name, rng.random(k) + 0.05)
    if hubs and rng.random() < 0.3:  # evidence on an old variable changes too
        g.set_likelihood(str(rng.choice(hubs)), rng.random(c) + 0.05)


def _max_diff(a, b, names) -> float:
    return max(float(np.abs(np.asarray(a.marginals[n]) - np.asarray(b.marginals[n])).max()) for n in names)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), steps=st.integers(2, 9), schedule=st.sampled_from(["parallel", "residual"]))
@example(seed=1593, steps=6, schedule="parallel")  # with stronger links, cold flooding oscillated here
def test_property_grown_graph_equals_fresh_compile_and_exact(seed, steps, schedule):
    rng = np.random.default_rng(seed)
    g = FactorGraph()
    engine = BeliefPropagation(g)
    for step in range(steps):
        _grow(g, rng, step)
        res = engine.run(schedule=schedule, tol=1e-12, max_iter=20000)
        assert res.converged
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NonConvergenceWarning)
            fresh = BeliefPropagation(g).run(schedule=schedule, tol=1e-12, max_iter=20000)
        if not fresh.converged:  # cold undamped flooding can oscillate where the warm start converged
            fresh = BeliefPropagation(g).run(schedule="sequential", tol=1e-12, max_iter=20000)
        assert fresh.converged and _max_diff(res, fresh, g.variable_names) < 1e-8
        if step == 0 or step == steps - 1:
            exact = exact_infer(g)
            if engine.compiled.core_is_forest():
                assert _max_diff(res, exact, g.variable_names) < 1e-8
    assert engine.incremental_compiles == steps - 1  # every step after the first extended the arrays


def test_tree_grown_incrementally_is_exact():
    """A tree (each hub linked to one earlier hub): BP is exact, so every step equals exact inference."""
    rng = np.random.default_rng(3)
    g = FactorGraph()
    engine = BeliefPropagation(g)
    for step in range(12):
        h = g.add_variable(f"h{step}", 4)
        g.add_factor([h], rng.random(4) + 0.1)
        leaf = g.add_variable(f"x{step}", 5)
        if step:
            g.add_factor([leaf, h], _table(rng, (5, 4), zeros=True))
        else:  # (leaf, h0) with both of degree one would sum h0 out, and the next step recompile
            g.add_factor([h, leaf], _table(rng, (4, 5), zeros=True))
        g.set_likelihood(leaf.name, rng.random(5) + 0.01)
        if step:
            g.add_factor([g.variable(f"h{int(rng.integers(step))}"), h], _table(rng, (4, 4), zeros=True))
        res = engine.run(tol=1e-12)
        exact = exact_infer(g)
        assert res.converged and _max_diff(res, exact, g.variable_names) < 1e-9
    assert engine.incremental_compiles == 11


def test_extended_arrays_match_a_fresh_compile():
    rng = np.random.default_rng(7)
    g = FactorGraph()
    for step in range(5):
        _grow(g, rng, step)
    cg = compile_graph(g)
    for step in range(5, 40):
        _grow(g, rng, step)
        ext = extend_compiled(cg, g)
        assert ext is not None
        cg = ext
    fresh = compile_graph(g)
    assert cg.structure_version == fresh.structure_version == g.structure_version
    assert cg.names == fresh.names
    np.testing.assert_array_equal(cg.var_offset, fresh.var_offset)
    np.testing.assert_array_equal(cg.is_leaf, fresh.is_leaf)
    np.testing.assert_array_equal(cg.degree, fresh.degree)
    np.testing.assert_allclose(cg.unary_log, fresh.unary_log, rtol=1e-12, atol=1e-12)
    assert sorted(cg.factor_ids.tolist()) == sorted(fresh.factor_ids.tolist())
    assert sorted(f for lg in cg.leaves for f in lg.factor_ids.tolist()) == \
        sorted(f for lg in fresh.leaves for f in lg.factor_ids.tolist())
    # edges: the same (factor, variable) pairs
    pairs = lambda c: sorted(zip(c.factor_ids[c.edge_factor].tolist(), c.edge_var.tolist()))  # noqa: E731
    assert pairs(cg) == pairs(fresh)
    # groups of one signature were merged: O(log n) groups, not one per step
    assert len(cg.groups) <= 2 * int(np.log2(len(cg.factor_ids))) + 2
    assert cg.core_is_forest() == fresh.core_is_forest()
    core, fcore = cg.core_layout(), fresh.core_layout()
    assert sorted(core.vars.tolist()) == fcore.vars.tolist()


def test_growth_reuses_capacity_and_keeps_earlier_compilations_intact():
    """Appended arrays live in buffers with spare capacity (an edit copies only what it adds); the
    structure arrays of every earlier compilation never change (the evidence arrays are edited in
    place; results of earlier runs read theirs through the edit log, tested below)."""
    rng = np.random.default_rng(11)
    g = FactorGraph()
    for step in range(5):
        _grow(g, rng, step)
    cg = compile_graph(g)
    cg.core_layout()
    names = ("cards", "var_offset", "state_var", "factor_ids", "edge_var", "edge_factor", "edge_offset",
             "edge_state_var_state", "edge_state_edge", "degree", "is_leaf")
    history = []
    for step in range(5, 30):
        history.append((cg, {n: getattr(cg, n).copy() for n in names},
                        {n: getattr(cg.core_layout(), n).copy() for n in ("vars", "offset", "states", "state_var",
                                                                          "edge_state_core", "edge_core_var")}))
        _grow(g, rng, step)
        cg = extend_compiled(cg, g)
        assert cg is not None
    for old, arrays, core in history:
        for n, a in arrays.items():
            np.testing.assert_array_equal(getattr(old, n), a, err_msg=n)
        for n, a in core.items():
            np.testing.assert_array_equal(getattr(old.core_layout(), n), a, err_msg="core." + n)
    assert np.shares_memory(cg.edge_var, history[-1][0].edge_var)  # appended in place, not copied
    assert np.shares_memory(cg.var_offset, history[-1][0].var_offset)
    fresh = compile_graph(g)
    np.testing.assert_array_equal(cg.var_offset, fresh.var_offset)
    np.testing.assert_allclose(cg.unary_log, fresh.unary_log, rtol=1e-12, atol=1e-12)


def test_results_of_earlier_runs_keep_their_marginals_after_later_edits():
    """Evidence arrays are edited in place (no copy of the whole graph per update): a result read
    after later evidence edits, extensions and table changes gives the marginals (leaves too),
    factor beliefs and log Z it gave when it was new -- and the edit log forgets the records once
    no result needs them."""
    rng = np.random.default_rng(5)
    g = FactorGraph()
    for step in range(6):
        _grow(g, rng, step)
    engine = BeliefPropagation(g)
    kept = []
    for step in range(6, 16):
        res = engine.run(tol=1e-12)
        names = list(res.marginals)
        fresh = BeliefPropagation(g.copy()).run(tol=1e-12)  # a cold run on a fresh compilation
        kept.append((res, {n: np.array(fresh.marginals[n]) for n in names}, fresh.log_z))
        leaves = [n for n in names if n.startswith("l")]
        if step % 3 == 0:
            _grow(g, rng, step)  # extension
        for n in rng.choice(leaves, 3, replace=False):  # later evidence edits of leaves and hubs
            g.set_likelihood(str(n), rng.random(g.variable(str(n)).cardinality) + 0.05)
    # each result is compared with a cold run on a copy of the graph at its time, so a result that
    # read the current (edited) evidence would be off
    for res, cold, log_z in kept:
        assert max(float(np.abs(res.marginals[n] - p).max()) for n, p in cold.items()) < 1e-8
        assert res.log_z == pytest.approx(log_z, abs=1e-7)
    # the same result read twice and a fresh read agree exactly
    res0 = kept[0][0]
    np.testing.assert_array_equal(res0.marginals.flat, kept[0][0].marginals.flat)
    cg = engine.compiled
    assert cg._edits.records > 0
    del kept, res0, res
    import gc

    gc.collect()
    g.set_likelihood(leaves[0], [0.3] * g.variable(leaves[0]).cardinality)
    engine.run(tol=1e-12)
    g.set_likelihood(leaves[0], [0.5] * g.variable(leaves[0]).cardinality)
    engine.run(tol=1e-12)  # only the last result lives: the records before its mark are dropped
    assert engine.compiled._edits.records <= 4


def test_removal_or_a_new_factor_on_a_leaf_recompiles():
    g = FactorGraph()
    a = g.add_variable("a", 2)
    b = g.add_variable("b", 2)
    g.add_factor([a, b], [[1.0, 2.0], [3.0, 1.0]])
    cg = compile_graph(g)
    assert cg.is_leaf[cg.var_index["b"]]
    c = g.add_variable("c", 2)
    g.add_factor([b, c], [[1.0, 0.5], [0.5, 1.0]])
    assert extend_compiled(cg, g) is None  # the summed-out leaf b gains a factor
    cg = compile_graph(g)  # chain a - b - c: a and c are leaves, b is kept
    d = g.add_variable("d", 3)
    fid = g.add_factor([b, d], [[2.0, 1.0, 0.0], [1.0, 2.0, 1.0]])
    ext = extend_compiled(cg, g)
    assert ext is not None and ext.is_leaf[ext.var_index["d"]]
    g.remove_factor(fid)
    assert extend_compiled(ext, g) is None
    engine = BeliefPropagation(g)
    engine.run()
    g.add_factor([d, b], [[2.0, 1.0], [1.0, 2.0], [0.5, 0.0]])
    g.set_evidence("c", 1)
    res = engine.run(tol=1e-12)
    assert engine.incremental_compiles == 1
    assert _max_diff(res, exact_infer(g), g.variable_names) < 1e-12  # a tree: BP is exact


@pytest.mark.parametrize("schedule", ["parallel", "sequential", "residual"])
def test_connecting_two_old_variables_updates_their_messages(schedule):
    """A new factor between two variables that were already in the graph (no new variable whose unary
    changed): its factors must still be updated, or the run would claim convergence at once."""
    rng = np.random.default_rng(11)
    g = FactorGraph()
    vs = [g.add_variable(f"v{i}", 3) for i in range(6)]
    for v in vs:
        g.add_factor([v], rng.random(3) + 0.1)
    for i in range(5):
        g.add_factor([vs[i], vs[i + 1]], _table(rng, (3, 3)))
    engine = BeliefPropagation(g)
    engine.run(schedule=schedule, tol=1e-12)
    g.add_factor([vs[0], vs[5]], np.array([[5.0, 0.1, 0.1], [0.1, 5.0, 0.1], [0.1, 0.1, 5.0]]))
    res = engine.run(schedule=schedule, tol=1e-12)
    fresh = BeliefPropagation(g).run(schedule=schedule, tol=1e-12)
    assert res.converged and _max_diff(res, fresh, g.variable_names) < 1e-8


def test_a_tighter_tolerance_is_checked_not_assumed():
    """Nothing changed since a converged run, but the new run asks for a tighter tol: the answer is
    re-verified (and iterated) under the new tolerance instead of reported converged at once."""
    rng = np.random.default_rng(5)
    g = FactorGraph()
    vs = [g.add_variable(f"v{i}", 3) for i in range(5)]
    for v in vs:
        g.add_factor([v], rng.random(3) + 0.1)
    for i in range(5):
        g.add_factor([vs[i], vs[(i + 1) % 5]], _table(rng, (3, 3)))
    engine = BeliefPropagation(g)
    loose = engine.run(tol=1e-3)
    tight = engine.run(tol=1e-12, max_iter=10000)
    assert loose.converged and tight.converged
    assert tight.details["stop_reason"] != "converged (nothing changed since the last run)"
    ref = BeliefPropagation(g).run(tol=1e-12, max_iter=10000)
    assert _max_diff(tight, ref, g.variable_names) < 1e-9


def test_extended_kernel_arrays_equal_a_fresh_build():
    """The kernels' per-variable edge lists, extended by the appended edges (no re-sort), equal the
    lists built from scratch, step after step."""
    from semgraph.chaingraph.sequential_kernel import variable_edges

    rng = np.random.default_rng(8)
    g = FactorGraph()
    for step in range(4):
        _grow(g, rng, step)
    engine = BeliefPropagation(g)
    for step in range(4, 20):
        engine.run(tol=1e-10)
        _grow(g, rng, step)
        engine.run(tol=1e-10)
        cg = engine.compiled
        a = cg.sequential_arrays()
        v_ptr, v_edges = variable_edges(cg)
        np.testing.assert_array_equal(a["v_ptr"], v_ptr)
        np.testing.assert_array_equal(a["v_edges"], v_edges)
    assert engine.incremental_compiles >= 12


def test_warm_runs_refresh_only_changed_beliefs_and_equal_a_full_recomputation():
    """After a warm local update the engine recomputes the belief sums of the variables whose unary
    or messages changed only; they equal the full recomputation bit for bit, and the cached core
    probabilities equal freshly normalised ones."""
    rng = np.random.default_rng(3)
    g = FactorGraph()
    for step in range(40):
        _grow(g, rng, step)
    engine = BeliefPropagation(g)
    engine.run(tol=1e-12)
    leaves = [n for n in g.variable_names if n.startswith("l")]
    for n in rng.choice(leaves, 8, replace=False):
        g.set_likelihood(str(n), rng.random(g.variable(str(n)).cardinality) + 0.05)
        res = engine.run(tol=1e-12)
        assert res.converged and "warm start" in res.details["stop_reason"]
        st = engine.state
        partial_b, partial_p = st.B_fin.copy(), st.core_probabilities().copy()
        st.recompute_beliefs()
        np.testing.assert_array_equal(partial_b, st.B_fin)
        np.testing.assert_allclose(partial_p, st.core_probabilities(), rtol=0, atol=1e-15)
    cold = BeliefPropagation(g.copy()).run(tol=1e-12)
    assert _max_diff(res, cold, g.variable_names) < 1e-8
