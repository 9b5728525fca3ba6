"""Loopy belief propagation: exactness on trees, numerical robustness, schedules, leaf compilation,
warm starts, and the result object."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semgraph.chaingraph import (
    BeliefPropagation,
    FactorGraph,
    InconsistentEvidenceError,
    NonConvergenceWarning,
    infer,
    loopy_bp,
)

SCHEDULES = ("parallel", "sequential", "residual")


# ----------------------------------------------------------------------------- brute force reference
def brute_force(g: FactorGraph, mode: str = "sum"):
    """Marginals (or max-marginals), log Z and the MAP assignment from the full joint table."""
    names = g.variable_names
    cards = [g.variable(n).cardinality for n in names]
    joint = np.ones(cards)
    for _, f in g.iter_factors():
        axes = [names.index(n) for n in f.variable_names]
        order = np.argsort(axes)
        t = np.transpose(f.table, order)
        shape = [1] * len(cards)
        for a in axes:
            shape[a] = cards[a]
        joint = joint * t.reshape(shape)
    for i, n in enumerate(names):
        u = g.unary_evidence(n)
        if u is not None:
            shape = [1] * len(cards)
            shape[i] = cards[i]
            joint = joint * u.reshape(shape)
    z = joint.sum()
    out = {}
    for i, n in enumerate(names):
        axes = tuple(j for j in range(len(cards)) if j != i)
        m = joint.sum(axis=axes) if mode == "sum" else joint.max(axis=axes)
        out[n] = m / m.sum()
    mapping = dict(zip(names, np.unravel_index(int(np.argmax(joint)), cards)))
    return out, float(np.log(z)), {k: int(v) for k, v in mapping.items()}


def random_tree(rng: np.random.Generator, n: int, max_card: int = 4, zeros: bool = False) -> FactorGraph:
    g = FactorGraph()
    for i in range(n):
        g.add_variable(f"v{i}", int(rng.integers(2, max_card + 1)))
    for i in range(1, n):
        j = int(rng.integers(0, i))
        a, b = g.variable(f"v{j}"), g.variable(f"v{i}")
        t = rng.random((a.cardinality, b.cardinality)) + 0.05
        if zeros:
            t[rng.random(t.shape) < 0.25] = 0.0
            t[0, :] += 0.1  # keep every row/column feasible
            t[:, 0] += 0.1
        g.add_factor([a, b], t)
    for i in range(n):
        if rng.random() < 0.5:
            v = g.variable(f"v{i}")
            g.add_factor([v], rng.random(v.cardinality) + 0.01)
    return g


def random_loopy(rng: np.random.Generator, n: int, extra: int, card: int = 3, coupling: float = 1.0) -> FactorGraph:
    g = random_tree(rng, n, card)
    for _ in range(extra):
        i, j = rng.choice(n, size=2, replace=False)
        a, b = g.variable(f"v{i}"), g.variable(f"v{j}")
        g.add_factor([a, b], np.exp(coupling * rng.normal(size=(a.cardinality, b.cardinality))))
    return g


def max_err(res, ref) -> float:
    return max(float(np.max(np.abs(np.asarray(res.marginals[k]) - ref[k]))) for k in ref)


# ----------------------------------------------------------------------------- exactness on trees
@pytest.mark.parametrize("schedule", SCHEDULES)
@pytest.mark.parametrize("leaves", [True, False])
def test_bp_is_exact_on_trees(schedule, leaves):
    rng = np.random.default_rng(7)
    for trial in range(4):
        g = random_tree(rng, 7, zeros=trial % 2 == 1)
        g.set_likelihood("v3", rng.random(g.variable("v3").cardinality) + 0.1)
        g.set_evidence("v5", 1)
        ref, logz, _ = brute_force(g)
        res = loopy_bp(g, schedule=schedule, leaf_compilation=leaves)
        assert res.converged
        assert max_err(res, ref) < 1e-9
        assert res.log_z == pytest.approx(logz, abs=1e-8)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), n=st.integers(1, 8), zeros=st.booleans())
def test_bp_equals_brute_force_on_random_trees(seed, n, zeros):
    rng = np.random.default_rng(seed)
    g = random_tree(rng, n, zeros=zeros)
    ref, logz, _ = brute_force(g)
    res = loopy_bp(g)
    assert max_err(res, ref) < 1e-9
    assert res.log_z == pytest.approx(logz, abs=1e-8)
    for name in g.variable_names:
        p = np.asarray(res.marginals[name])
        assert np.all(np.isfinite(p)) and np.all(p >= 0) and p.sum() == pytest.approx(1.0)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(3, 8), extra=st.integers(1, 6),
       schedule=st.sampled_from(SCHEDULES), damping=st.sampled_from([0.0, 0.3]))
def test_loopy_marginals_normalised_and_finite(seed, n, extra, schedule, damping):
    rng = np.random.default_rng(seed)
    g = random_loopy(rng, n, extra)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonConvergenceWarning)
        res = loopy_bp(g, schedule=schedule, damping=damping, max_iter=300)
    for name in g.variable_names:
        p = np.asarray(res.marginals[name])
        assert np.all(np.isfinite(p)) and p.sum() == pytest.approx(1.0)
    assert np.isfinite(res.log_z)
    for _fid, b in res.factor_beliefs.items():
        assert np.all(np.isfinite(b)) and b.sum() == pytest.approx(1.0)


def test_schedules_reach_the_same_fixed_point_on_weak_couplings():
    rng = np.random.default_rng(3)
    g = random_loopy(rng, 12, 10, coupling=0.3)
    results = [loopy_bp(g, schedule=s) for s in SCHEDULES]
    assert all(r.converged for r in results)
    for r in results[1:]:
        assert r.max_abs_difference(results[0]) < 1e-7


def test_factor_beliefs_are_consistent_with_variable_marginals():
    rng = np.random.default_rng(11)
    g = random_loopy(rng, 8, 5, coupling=0.5)
    res = loopy_bp(g, tol=1e-12)
    for fid, f in g.iter_factors():
        b = res.factor_beliefs[fid]
        assert b.shape == f.table.shape
        for axis, var in enumerate(f.scope):
            other = tuple(a for a in range(b.ndim) if a != axis)
            np.testing.assert_allclose(b.sum(axis=other), res.marginals[var.name], atol=1e-9)


# ----------------------------------------------------------------------------- max-product
def test_max_product_map_on_tree_equals_brute_force():
    rng = np.random.default_rng(5)
    for _ in range(5):
        g = random_tree(rng, 7)
        ref, _, mapping = brute_force(g, mode="max")
        res = loopy_bp(g, mode="max")
        assert max_err(res, ref) < 1e-9
        assert dict(res.map_assignment) == mapping
        assert np.isnan(res.log_z)


# ----------------------------------------------------------------------------- numerical robustness
def test_long_chain_many_states_no_underflow():
    """GTSAM #1448 / pgmpy #1571: long chains underflow in the linear domain."""
    rng = np.random.default_rng(0)
    g = FactorGraph()
    n, k = 1500, 40
    prev = g.add_variable("c0", k)
    g.add_factor([prev], rng.random(k))
    for i in range(1, n):
        v = g.add_variable(f"c{i}", k)
        g.add_factor([prev, v], rng.random((k, k)) * 1e-3)  # tiny entries: products underflow at once
        prev = v
    g.set_evidence(f"c{n - 1}", 3)
    res = loopy_bp(g)
    assert res.converged
    flat = np.concatenate([np.asarray(res.marginals[f"c{i}"]) for i in range(n)])
    assert np.all(np.isfinite(flat))
    assert np.isfinite(res.log_z) and res.log_z < -5000  # about n * log(k * 1e-3 * 0.5) = -5868
    exact = infer(g, method="exact")
    assert res.max_abs_difference(exact) < 1e-9
    assert res.log_z == pytest.approx(exact.log_z, rel=1e-10)


def test_many_labels_loop_no_nan():
    """OpenGM #500: ~350 labels."""
    rng = np.random.default_rng(1)
    g = FactorGraph()
    k = 350
    vs = [g.add_variable(f"p{i}", k) for i in range(4)]
    for i in range(4):
        t = np.exp(-0.05 * (np.arange(k)[:, None] - np.arange(k)[None, :]) ** 2)
        g.add_factor([vs[i], vs[(i + 1) % 4]], t)
        g.add_factor([vs[i]], rng.random(k) ** 8)
    res = loopy_bp(g, max_iter=500)
    for v in vs:
        p = np.asarray(res.marginals[v.name])
        assert np.all(np.isfinite(p)) and p.sum() == pytest.approx(1.0)


def test_zero_entries_and_hard_constraints():
    g = FactorGraph()
    a = g.add_variable("a", 3)
    b = g.add_variable("b", 3)
    c = g.add_variable("c", 3)
    eq = np.eye(3)  # a == b == c (a chain of equality constraints)
    g.add_factor([a, b], eq)
    g.add_factor([b, c], eq)
    g.add_factor([a], [0.0, 0.3, 0.7])
    res = loopy_bp(g)
    for n in "abc":
        np.testing.assert_allclose(res.marginals[n], [0.0, 0.3, 0.7], atol=1e-12)
    # in a loop of equalities BP counts the prior once per turn and converges to the mode: the
    # known behaviour of loopy BP on deterministic loops (still finite and normalised)
    g.add_factor([c, a], eq)
    res = loopy_bp(g)
    np.testing.assert_allclose(res.marginals["a"], [0.0, 0.0, 1.0], atol=1e-6)
    g.set_evidence("c", 2)
    res = loopy_bp(g)
    np.testing.assert_allclose(res.marginals["a"], [0, 0, 1], atol=1e-12)


def test_contradictory_evidence_raises_clear_error():
    g = FactorGraph()
    a = g.add_variable("a", 2)
    b = g.add_variable("b", 2)
    g.add_factor([a, b], np.eye(2))
    g.add_factor([b, g.add_variable("c", 2)], np.eye(2))
    g.set_evidence("a", 0)
    g.set_evidence("c", 1)
    with pytest.raises(InconsistentEvidenceError):
        loopy_bp(g)


# ----------------------------------------------------------------------------- convergence reporting
def frustrated_graph(n: int = 6, seed: int = 0) -> FactorGraph:
    """A strongly coupled binary spin glass on an n x n grid: parallel BP oscillates on it."""
    rng = np.random.default_rng(seed)
    g = FactorGraph()
    vs = [[g.add_variable(f"s{i}_{j}", 2) for j in range(n)] for i in range(n)]
    for i in range(n):
        for j in range(n):
            for di, dj in ((0, 1), (1, 0)):
                if i + di < n and j + dj < n:
                    coupling = 2.5 * rng.normal()
                    g.add_factor([vs[i][j], vs[i + di][j + dj]],
                                 np.exp(coupling * np.array([[1.0, -1.0], [-1.0, 1.0]])))
            h = 0.5 * rng.normal()
            g.add_factor([vs[i][j]], np.exp([h, -h]))
    return g


def test_non_convergence_is_reported_and_warned():
    g = frustrated_graph()
    with pytest.warns(NonConvergenceWarning, match="did not converge"):
        res = loopy_bp(g, max_iter=3)
    assert not res.converged and res.iterations == 3 and res.residual > 1e-9
    assert res.details["stop_reason"] == "max_iter"


def test_time_limit_stops_the_run():
    g = frustrated_graph()
    with pytest.warns(NonConvergenceWarning):
        res = loopy_bp(g, max_iter=10**9, time_limit=0.05, damping=0.0)
    assert not res.converged and res.details["stop_reason"] == "time_limit"
    assert res.seconds < 2.0


def test_damping_helps_on_a_frustrated_graph():
    g = frustrated_graph(4, seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonConvergenceWarning)
        plain = loopy_bp(g, max_iter=400)
        damped = loopy_bp(g, max_iter=4000, damping=0.5, schedule="sequential")
    assert damped.converged or damped.residual < plain.residual


def test_invalid_options_raise():
    g = random_tree(np.random.default_rng(0), 3)
    with pytest.raises(ValueError, match="schedule"):
        loopy_bp(g, schedule="random")
    with pytest.raises(ValueError, match="damping"):
        loopy_bp(g, damping=1.0)
    with pytest.raises(ValueError, match="mode"):
        loopy_bp(g, mode="marginal")


# ----------------------------------------------------------------------------- leaves & warm start
def conceptual_like(rng: np.random.Generator, rooms: int = 12, places: int = 3) -> FactorGraph:
    """Room categories in a loopy topology, property leaves with soft evidence (as in Fig. 4)."""
    g = FactorGraph()
    cats = [g.add_variable(f"room{r}.category", 5) for r in range(rooms)]
    conn = rng.random((5, 5)) + np.eye(5)
    conn = conn + conn.T
    for r in range(rooms):
        g.add_factor([cats[r], cats[(r + 1) % rooms]], conn)
        if r % 3 == 0 and rooms > 6:
            g.add_factor([cats[r], cats[(r + rooms // 2) % rooms]], conn)
        g.add_factor([cats[r]], rng.random(5) + 0.1)
        for p in range(places):
            for prop, k in (("shape", 3), ("appearance", 7)):
                v = g.add_variable(f"room{r}.place{p}.{prop}", k)
                g.add_factor([cats[r], v], rng.dirichlet(np.ones(k), size=5))
                g.set_likelihood(v.name, rng.dirichlet(np.ones(k)))
    return g


def test_leaf_compilation_equals_plain_bp():
    g = conceptual_like(np.random.default_rng(2))
    plain = loopy_bp(g, leaf_compilation=False, tol=1e-12)
    leafy = loopy_bp(g, leaf_compilation=True, tol=1e-12)
    assert leafy.details["leaf_factors"] > 0 and plain.details["leaf_factors"] == 0
    assert leafy.max_abs_difference(plain) < 1e-9
    assert leafy.log_z == pytest.approx(plain.log_z, abs=1e-8)
    for fid in g.factor_ids:
        np.testing.assert_allclose(leafy.factor_beliefs[fid], plain.factor_beliefs[fid], atol=1e-8)


@pytest.mark.parametrize("leaves", [True, False])
def test_warm_start_after_evidence_converges_faster(leaves):
    rng = np.random.default_rng(4)
    g = conceptual_like(rng, rooms=30)
    engine = BeliefPropagation(g, leaf_compilation=leaves)
    cold = engine.run()
    g.set_likelihood("room7.place1.shape", [0.8, 0.1, 0.1])
    warm = engine.run()
    fresh = loopy_bp(g, leaf_compilation=leaves)
    assert warm.converged and fresh.converged
    assert warm.iterations < fresh.iterations
    assert warm.max_abs_difference(fresh) < 1e-7
    assert cold.max_abs_difference(fresh) > 1e-6  # the evidence did change something


def test_warm_start_after_adding_factor_and_variable():
    rng = np.random.default_rng(6)
    g = conceptual_like(rng, rooms=20)
    engine = BeliefPropagation(g)
    engine.run()
    v = g.add_variable("room3.place9.shape", 3)
    g.add_factor([g.variable("room3.category"), v], rng.dirichlet(np.ones(3), size=5))
    g.set_likelihood(v.name, [0.1, 0.1, 0.8])
    g.add_factor([g.variable("room2.category"), g.variable("room9.category")], rng.random((5, 5)) + 0.5)
    warm = engine.run()
    fresh = loopy_bp(g)
    assert warm.max_abs_difference(fresh) < 1e-7
    assert warm.iterations < fresh.iterations
    # removing a factor and a variable works as well
    fid = g.factors_of("room3.place9.shape")[0]
    g.remove_factor(fid)
    g.remove_variable("room3.place9.shape")
    again = engine.run()
    assert "room3.place9.shape" not in again.marginals
    assert again.max_abs_difference(loopy_bp(g)) < 1e-7


def test_changing_a_table_in_place_warm_starts():
    rng = np.random.default_rng(8)
    g = conceptual_like(rng, rooms=15)
    engine = BeliefPropagation(g)
    engine.run()
    fid = g.factors_of("room4.category")[0]
    g.replace_factor_table(fid, rng.random(g.factor(fid).table.shape) + 0.2)
    warm = engine.run()
    assert warm.max_abs_difference(loopy_bp(g)) < 1e-7


def test_clamping_via_evidence_in_warm_engine():
    g = conceptual_like(np.random.default_rng(9), rooms=10)
    engine = BeliefPropagation(g)
    engine.run()
    g.set_evidence("room0.category", 2)
    res = engine.run()
    np.testing.assert_allclose(res.marginals["room0.category"], np.eye(5)[2])
    g.clear_evidence("room0.category")
    res2 = engine.run()
    assert res2.max_abs_difference(loopy_bp(g)) < 1e-7


def test_result_containers_behave_like_mappings():
    g = conceptual_like(np.random.default_rng(10), rooms=6)
    res = loopy_bp(g)
    assert set(res.marginals) == set(g.variable_names)
    assert len(res.map_assignment) == g.num_variables
    m = dict(res.marginals)
    assert all(abs(float(np.sum(p)) - 1) < 1e-12 for p in m.values())
    assert "InferenceResult" in repr(res)


def test_infer_auto_picks_exact_on_small_graphs_and_bp_otherwise():
    g = conceptual_like(np.random.default_rng(12), rooms=5)
    assert infer(g).method == "exact"
    assert infer(g, method="bp").method == "bp"
    with pytest.raises(ValueError, match="method"):
        infer(g, method="magic")


def test_rerun_after_non_convergence_keeps_iterating():
    """A run that stopped without converging must not be reported converged by a re-run with no
    evidence change (the warm start would otherwise find nothing to update)."""
    g = frustrated_graph()
    engine = BeliefPropagation(g)
    with pytest.warns(NonConvergenceWarning):
        first = engine.run(max_iter=5)
    assert not first.converged
    with pytest.warns(NonConvergenceWarning):
        second = engine.run(max_iter=5)
    assert second.iterations == 5 and not second.converged
