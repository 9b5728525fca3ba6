"""Exact inference (junction tree) and elimination orderings: brute force, pgmpy, UAI 2014 references."""

from __future__ import annotations

import contextlib
import math
import string
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semgraph.chaingraph.elimination import (
    AUTO_EXACT_MAX_TOTAL_ENTRIES,
    HEURISTICS,
    ExactCost,
    exact_cost,
    interaction_graph,
    junction_tree,
    min_fill_order,
)
from semgraph.chaingraph.exact import ExactInferenceTooLarge, exact_infer
from semgraph.chaingraph.factor_graph import FactorGraph
from semgraph.chaingraph.result import InconsistentEvidenceError


# ---------------------------------------------------------------------------------------------- helpers
def brute_joint(g: FactorGraph) -> np.ndarray:
    """Unnormalised joint over all variables (graph order) with hard and soft evidence, by einsum."""
    names = g.variable_names
    letters = {n: string.ascii_letters[i] for i, n in enumerate(names)}
    cards = [g.variable(n).cardinality for n in names]
    joint = np.ones(cards)
    out = "".join(letters[n] for n in names)
    for _, f in g.iter_factors():
        sub = "".join(letters[n] for n in f.variable_names)
        joint = np.einsum(f"{out},{sub}->{out}", joint, f.table)
    for n in names:
        u = g.unary_evidence(n)
        if u is not None:
            joint = np.einsum(f"{out},{letters[n]}->{out}", joint, u)
    return joint


def brute_marginals(g: FactorGraph, joint: np.ndarray) -> dict[str, np.ndarray]:
    names = g.variable_names
    out = {}
    for i, n in enumerate(names):
        m = joint.sum(axis=tuple(j for j in range(len(names)) if j != i))
        out[n] = m / m.sum()
    return out


def brute_factor_belief(g: FactorGraph, joint: np.ndarray, fid: int) -> np.ndarray:
    names = g.variable_names
    f = g.factor(fid)
    keep = [names.index(n) for n in f.variable_names]
    b = joint.sum(axis=tuple(j for j in range(len(names)) if j not in keep))
    # remaining axes are in graph order; bring them to the factor's order
    b = np.transpose(b, np.argsort(np.argsort(keep)))
    return b / b.sum()


@st.composite
def small_graphs(draw, max_vars=6, zeros=True, evidence=True):
    n = draw(st.integers(1, max_vars))
    cards = [draw(st.integers(1, 3)) for _ in range(n)]
    g = FactorGraph()
    for i, c in enumerate(cards):
        g.add_variable(f"v{i}", c)
    nf = draw(st.integers(0, 8))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    for _ in range(nf):
        k = draw(st.integers(1, min(3, n)))
        scope = draw(st.permutations(range(n)))[:k]
        t = rng.gamma(0.7, size=[cards[i] for i in scope])
        if zeros:
            t[rng.random(t.shape) < 0.2] = 0.0
        g.add_factor([f"v{i}" for i in scope], t)
    if evidence:
        for i in range(n):
            r = draw(st.integers(0, 5))
            if r == 0:
                g.set_evidence(f"v{i}", draw(st.integers(0, cards[i] - 1)))
            elif r == 1:
                g.set_likelihood(f"v{i}", rng.random(cards[i]) + 0.05)
    return g


# ---------------------------------------------------------------------------------------------- brute force
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_graphs())
def test_exact_matches_brute_force(g):
    joint = brute_joint(g)
    z = joint.sum()
    if z == 0:
        with pytest.raises(InconsistentEvidenceError):
            exact_infer(g)
        return
    res = exact_infer(g)
    assert res.method == "exact" and res.converged
    assert math.isclose(res.log_z, math.log(z), rel_tol=1e-9, abs_tol=1e-9)
    ref = brute_marginals(g, joint)
    for n, p in res.marginals.items():
        assert np.all(np.isfinite(p))
        assert p.sum() == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(p, ref[n], atol=1e-10)
    assert set(res.factor_beliefs) == set(g.factor_ids)
    for fid, b in res.factor_beliefs.items():
        assert b.shape == g.factor(fid).cardinalities
        np.testing.assert_allclose(b, brute_factor_belief(g, joint, fid), atol=1e-10)
    for n, s in g.evidence.items():
        assert res.marginals[n][s] == 1.0


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_graphs(max_vars=7), st.sampled_from([1, 2, 3, 5, 2**20]))
def test_streamed_exact_matches_brute_force(g, slab):
    """Streamed calibration (no clique tables; slabs down to one entry) against brute force."""
    joint = brute_joint(g)
    z = joint.sum()
    if z == 0:
        with pytest.raises(InconsistentEvidenceError), slab_size(slab):
            exact_infer(g, streamed=True)
        return
    with slab_size(slab):
        res = exact_infer(g, streamed=True)
    assert res.details["streamed"] is True
    assert math.isclose(res.log_z, math.log(z), rel_tol=1e-9, abs_tol=1e-9)
    ref = brute_marginals(g, joint)
    for n, p in res.marginals.items():
        assert np.all(np.isfinite(p)) and p.sum() == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(p, ref[n], atol=1e-10)
    for fid, b in res.factor_beliefs.items():
        np.testing.assert_allclose(b, brute_factor_belief(g, joint, fid), atol=1e-10)


@contextlib.contextmanager
def slab_size(n: int):
    """Set :data:`semgraph.chaingraph.exact_streamed.SLAB_ENTRIES` for one hypothesis example."""
    from semgraph.chaingraph import exact_streamed

    saved = exact_streamed.SLAB_ENTRIES
    exact_streamed.SLAB_ENTRIES = n
    try:
        yield
    finally:
        exact_streamed.SLAB_ENTRIES = saved


def test_streamed_long_peaked_chain_and_limits(monkeypatch):
    """Peaked tables (entries down to 1e-300 and zeros) on a long chain: streamed = stored; memory is
    the separators, so a junction tree far above ``max_total_entries`` still runs streamed, and the
    work limit refuses it clearly."""
    from semgraph.chaingraph import exact_streamed

    monkeypatch.setattr(exact_streamed, "SLAB_ENTRIES", 7)
    rng = np.random.default_rng(3)
    g = FactorGraph()
    for i in range(300):
        g.add_variable(f"x{i}", 4)
    for i in range(299):
        t = np.exp(-rng.uniform(0, 690, size=(4, 4)))
        t[rng.random((4, 4)) < 0.2] = 0.0
        t[0, 0] = 1.0
        g.add_factor([f"x{i}", f"x{i + 1}"], t)
    stored = exact_infer(g, streamed=False)
    auto = exact_infer(g, max_total_entries=4 * 299 * 2 + 4 * 7)  # below the stored tree (~6000)
    assert auto.details["streamed"] is True and stored.details["streamed"] is False
    assert auto.log_z == pytest.approx(stored.log_z, rel=1e-12)
    for n in g.variable_names:
        np.testing.assert_allclose(auto.marginals[n], stored.marginals[n], atol=1e-12)
    with pytest.raises(ExactInferenceTooLarge, match="max_work_entries"):
        exact_infer(g, max_work_entries=1000)
    with pytest.raises(ExactInferenceTooLarge, match="streamed separator"):
        exact_infer(g, streamed=True, max_total_entries=100)
    with pytest.raises(ValueError, match="mode='sum' only"):
        exact_infer(g, mode="max", streamed=True)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_graphs())
def test_exact_max_product_matches_brute_force(g):
    joint = brute_joint(g)
    if joint.sum() == 0:
        with pytest.raises(InconsistentEvidenceError):
            exact_infer(g, mode="max")
        return
    res = exact_infer(g, mode="max")
    names = g.variable_names
    assignment = tuple(res.map_assignment[n] for n in names)
    # the decoded assignment attains the maximum and is consistent with the evidence
    assert joint[assignment] == pytest.approx(joint.max(), rel=1e-9)
    assert res.details["log_max"] == pytest.approx(math.log(joint.max()), rel=1e-9, abs=1e-9)
    assert math.isnan(res.log_z)
    for i, n in enumerate(names):
        mm = joint.max(axis=tuple(j for j in range(len(names)) if j != i))
        np.testing.assert_allclose(res.marginals[n], mm / mm.sum(), atol=1e-10)
    for fid, b in res.factor_beliefs.items():
        keep = [names.index(n) for n in g.factor(fid).variable_names]
        mm = joint.max(axis=tuple(j for j in range(len(names)) if j not in keep))
        mm = np.transpose(mm, np.argsort(np.argsort(keep)))
        np.testing.assert_allclose(b, mm / mm.sum(), atol=1e-10)


@settings(max_examples=60, deadline=None)
@given(small_graphs(max_vars=7, evidence=False), st.sampled_from(HEURISTICS))
def test_junction_tree_running_intersection(g, heuristic):
    order = min_fill_order(g, heuristic=heuristic)
    assert sorted(order) == sorted(g.variable_names)
    jt = junction_tree(g, order)
    jt.check_running_intersection()
    # every factor's scope is inside one clique
    for _, f in g.iter_factors():
        assert any(set(f.variable_names) <= set(c) for c in jt.cliques)
    # the cliques are maximal
    for i, a in enumerate(jt.cliques):
        for j, b in enumerate(jt.cliques):
            assert i == j or not set(a) <= set(b)
    # Kruskal on the clique graph gives the same cliques and the same (maximum) separator weight
    jt2 = junction_tree(g, order, method="spanning")
    jt2.check_running_intersection()
    assert sorted(jt2.cliques) == sorted(jt.cliques)
    assert len(jt2.edges) == len(jt.edges)
    assert sum(len(jt2.separator(a, b)) for a, b in jt2.edges) == sum(len(jt.separator(a, b)) for a, b in jt.edges)
    # any heuristic gives the same exact answer
    joint = brute_joint(g)
    if joint.sum() > 0:
        res = exact_infer(g, order=order)
        assert res.log_z == pytest.approx(math.log(joint.sum()), rel=1e-9, abs=1e-9)


# ---------------------------------------------------------------------------------------------- orders, cost
def grid(n: int, m: int, seed: int = 0, card: int = 2) -> FactorGraph:
    rng = np.random.default_rng(seed)
    g = FactorGraph()
    for i in range(n):
        for j in range(m):
            g.add_variable(f"g{i}_{j}", card)
    for i in range(n):
        for j in range(m):
            g.add_factor([f"g{i}_{j}"], rng.random(card) + 0.1)
            if i + 1 < n:
                g.add_factor([f"g{i}_{j}", f"g{i + 1}_{j}"], rng.random((card, card)) + 0.1)
            if j + 1 < m:
                g.add_factor([f"g{i}_{j}", f"g{i}_{j + 1}"], rng.random((card, card)) + 0.1)
    return g


def chain(n: int, card: int, seed: int = 0, scale: float = 1.0) -> FactorGraph:
    rng = np.random.default_rng(seed)
    g = FactorGraph()
    for i in range(n):
        g.add_variable(f"c{i}", card)
    for i in range(n - 1):
        g.add_factor([f"c{i}", f"c{i + 1}"], scale * rng.random((card, card)))
    return g


def test_orders_and_cost_on_known_structures():
    # a tree has treewidth 1, a 5x5 grid treewidth 5 with min-fill (treewidth is min(n, m))
    c = chain(30, 3)
    cost = exact_cost(c)
    assert isinstance(cost, ExactCost)
    assert cost.treewidth == 1 and cost.max_clique_states == 9
    assert cost.total_table_entries == 29 * 9 + 28 * 3
    assert cost.feasible_for_auto
    g = grid(5, 5)
    for h in HEURISTICS:
        jt = junction_tree(g, heuristic=h)
        jt.check_running_intersection()
        assert jt.treewidth >= 5
    assert exact_cost(g).treewidth == 5
    # clamped variables leave the interaction graph: clamping a middle row cuts the grid
    for j in range(5):
        g.set_evidence(f"g2_{j}", 0)
    assert "g2_0" not in min_fill_order(g)
    assert len(min_fill_order(g)) == 20
    ig = interaction_graph(g)
    assert ig.number_of_nodes() == 20 and not ig.has_node("g2_3")
    assert exact_cost(g).treewidth == 2  # two 2x5 strips
    # deterministic
    assert min_fill_order(g) == min_fill_order(g.copy())
    assert AUTO_EXACT_MAX_TOTAL_ENTRIES == 10_000_000
    # early stop on a graph that is clearly too large: figures are lower bounds above the limit
    big = grid(12, 12, card=3)
    full = exact_cost(big)
    early = exact_cost(big, limit=10_000)
    assert full.complete and not early.complete and not early.feasible_for_auto
    assert 10_000 < early.max_clique_states <= full.max_clique_states
    assert exact_cost(c, limit=10_000) == cost


def test_bad_orders_and_modes_raise():
    g = chain(4, 2)
    with pytest.raises(ValueError, match="each of the 4 free variables"):
        junction_tree(g, ["c0", "c1"])
    with pytest.raises(ValueError, match="not free variables"):
        junction_tree(g, ["c0", "c1", "c2", "zz"])
    with pytest.raises(ValueError, match="unknown elimination heuristic"):
        min_fill_order(g, heuristic="random")
    with pytest.raises(ValueError, match="mode"):
        exact_infer(g, mode="mean")


# ---------------------------------------------------------------------------------------------- numerics
def _chain_logz_forward(g: FactorGraph, n: int) -> float:
    """Independent log-domain forward pass over the chain c0 - c1 - ... (scipy logsumexp)."""
    from scipy.special import logsumexp

    with np.errstate(divide="ignore"):
        alpha = np.zeros(g.variable("c0").cardinality)
        for fid in range(n - 1):
            lt = np.log(g.factor(fid).table)
            alpha = logsumexp(alpha[:, None] + lt, axis=0)
        return float(logsumexp(alpha))


def test_long_chain_no_underflow():
    # 3000 variables with pairwise entries ~1e-3: Z ~ 1e-6000 underflows any linear-domain method
    g = chain(3000, 4, seed=1, scale=1e-3)
    res = exact_infer(g)
    assert np.isfinite(res.log_z)
    assert res.log_z == pytest.approx(_chain_logz_forward(g, 3000), rel=1e-10)
    for p in res.marginals.values():
        assert np.all(np.isfinite(p)) and p.sum() == pytest.approx(1.0)


def test_many_states_with_zeros():
    # 350 labels (OpenGM #500-like), sparse tables with many zeros, evidence at one end
    rng = np.random.default_rng(3)
    n, k = 12, 350
    g = FactorGraph()
    for i in range(n):
        g.add_variable(f"c{i}", k)
    for i in range(n - 1):
        t = rng.random((k, k)) * 1e-200
        t[rng.random((k, k)) < 0.9] = 0.0
        np.fill_diagonal(t, 1e-250)
        g.add_factor([f"c{i}", f"c{i + 1}"], t)
    g.set_evidence("c0", 7)
    res = exact_infer(g)
    assert np.isfinite(res.log_z)
    assert res.log_z == pytest.approx(_chain_logz_forward(_clamped_chain(g, 7), n), rel=1e-10)
    for p in res.marginals.values():
        assert np.all(np.isfinite(p)) and p.sum() == pytest.approx(1.0)
    resm = exact_infer(g, mode="max")
    assert resm.map_assignment["c0"] == 7
    assert np.isfinite(resm.details["log_max"])


def _clamped_chain(g: FactorGraph, state: int) -> FactorGraph:
    """Copy of a chain graph where the first factor keeps only row ``state`` (evidence c0 = state)."""
    h = FactorGraph()
    for v in g.variables:
        h.add_variable(v)
    for fid, f in g.iter_factors():
        t = np.array(f.table)
        if fid == 0:
            mask = np.zeros_like(t)
            mask[state] = 1.0
            t = t * mask
        h.add_factor(f.scope, t)
    return h


def test_disconnected_components_and_isolated_variables():
    g = chain(5, 3, seed=2)
    g.add_variable("lonely", 4)
    g.add_variable("soft", 2)
    g.set_likelihood("soft", [1.0, 3.0])
    g.add_variable("clamped_alone", 3)
    g.set_evidence("clamped_alone", 2)
    g.add_factor([g.add_variable("x", 2), g.add_variable("y", 2)], [[1, 2], [3, 4]])
    res = exact_infer(g)
    joint = brute_joint(g)
    assert res.log_z == pytest.approx(math.log(joint.sum()))
    np.testing.assert_allclose(res.marginals["lonely"], np.full(4, 0.25))
    np.testing.assert_allclose(res.marginals["soft"], [0.25, 0.75])
    np.testing.assert_allclose(res.marginals["clamped_alone"], [0, 0, 1])
    np.testing.assert_allclose(res.marginals["x"], [0.3, 0.7])
    assert res.details["num_cliques"] >= 6


def test_contradictory_evidence_raises():
    g = FactorGraph()
    g.add_variable("a", 2)
    g.add_variable("b", 2)
    g.add_factor(["a", "b"], [[1.0, 0.0], [0.0, 1.0]])  # a == b
    g.set_evidence("a", 0)
    g.set_evidence("b", 1)
    with pytest.raises(InconsistentEvidenceError, match="zero at the hard evidence"):
        exact_infer(g)
    g.clear_evidence()
    g.set_evidence("a", 0)
    g.set_likelihood("b", [0.0, 1.0])
    with pytest.raises(InconsistentEvidenceError, match="probability 0"):
        exact_infer(g)
    g.clear_evidence()
    g.set_likelihood("a", [0.0, 1.0])
    g.set_evidence("a", 0)
    with pytest.raises(InconsistentEvidenceError, match="likelihood is 0"):
        exact_infer(g)


def test_too_large_raises_before_allocating():
    g = grid(6, 6, card=10)  # treewidth 6: cliques of 10**7 entries
    with pytest.raises(ExactInferenceTooLarge, match="table entries") as err:
        exact_infer(g, max_table_entries=10**5)
    assert "treewidth" in str(err.value) and "clique" in str(err.value)
    with pytest.raises(ExactInferenceTooLarge, match="max_total_entries"):
        exact_infer(chain(50, 10), max_total_entries=100)
    assert issubclass(ExactInferenceTooLarge, ValueError)


# ---------------------------------------------------------------------------------------------- pgmpy
def _pgmpy_marginals(g: FactorGraph, evidence: dict[str, int]) -> dict[str, np.ndarray]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pgmpy.factors.discrete import DiscreteFactor as PF
        from pgmpy.inference import VariableElimination
        from pgmpy.models import DiscreteMarkovNetwork as MarkovNetwork

        mn = MarkovNetwork()
        mn.add_nodes_from(g.variable_names)
        for _, f in g.iter_factors():
            names = list(f.variable_names)
            for i in range(len(names)):
                for j in range(i + 1, len(names)):
                    mn.add_edge(names[i], names[j])
            mn.add_factors(PF(names, list(f.cardinalities), np.array(f.table).ravel()))
        ve = VariableElimination(mn)
        out = {}
        for n in g.variable_names:
            if n in evidence:
                continue
            q = ve.query([n], evidence=evidence or None, show_progress=False)
            vals = np.asarray(q.values, dtype=float)
            out[n] = vals / vals.sum()  # pgmpy leaves Markov-network queries unnormalised
        return out


@pytest.mark.parametrize("model", ["grid", "loop_evidence"])
def test_matches_pgmpy_variable_elimination(model):
    if model == "grid":
        g = grid(3, 3, seed=5, card=3)
        evidence = {}
    else:
        rng = np.random.default_rng(9)
        g = FactorGraph()
        for i in range(6):
            g.add_variable(f"n{i}", 2 + i % 2)
        for a, b in [(0, 1), (1, 2), (2, 3), (3, 0), (1, 4), (4, 5), (5, 2)]:
            shape = (g.variable(f"n{a}").cardinality, g.variable(f"n{b}").cardinality)
            g.add_factor([f"n{a}", f"n{b}"], rng.random(shape) + 0.05)
        g.add_factor(["n0", "n4", "n5"], rng.random((2, 2, 3)))
        evidence = {"n3": 1}
        g.set_evidence("n3", 1)
    ref = _pgmpy_marginals(g, evidence)
    res = exact_infer(g)
    for n, p in ref.items():
        np.testing.assert_allclose(res.marginals[n], p, atol=1e-10)


# ---------------------------------------------------------------------------------------------- UAI 2014
UAI_FAST_TOTAL_ENTRIES = 8_000_000  # keeps each instance under about a second


def _uai_instances():
    from semgraph.config import data_root

    root = data_root()
    folder = root / "uai2014" if root is not None else None
    if folder is None or not folder.is_dir():
        return ["(missing)"]
    return sorted(p.name[: -len(".uai")] for p in folder.glob("*.uai"))


@pytest.mark.realdata
@pytest.mark.parametrize("instance", _uai_instances())
def test_uai2014_exact_matches_reference(instance, data_path):
    from semgraph.chaingraph.formats import read_mar, read_uai, read_uai_evidence

    model = data_path("uai2014", f"{instance}.uai")
    g = read_uai(model)
    evid = model.with_name(model.name + ".evid")
    if evid.exists():
        for name, state in read_uai_evidence(evid, g).items():
            g.set_evidence(name, state)
    cost = exact_cost(g)
    if cost.total_table_entries > UAI_FAST_TOTAL_ENTRIES:
        pytest.skip(f"{instance}: exact needs {cost.total_table_entries:,} table entries (treewidth "
                    f"{cost.treewidth}), above the fast-test limit {UAI_FAST_TOTAL_ENTRIES:,}")
    ref = read_mar(model.with_name(model.name + ".MAR"), g)
    res = exact_infer(g, factor_beliefs=False)
    assert np.isfinite(res.log_z)
    err = max(float(np.max(np.abs(res.marginals[n] - ref[i]))) for i, n in enumerate(g.variable_names))
    assert err < 1e-4, f"{instance}: max marginal error {err:.2e}"


@pytest.mark.realdata
def test_libdai_testfast_exact_and_map_beliefs(data_path):
    """libDAI's reference beliefs (printed to 4 significant digits): EXACT for sum-product and
    JTREE_MINFILL_HUGIN_MAP (normalised max-marginals) for max-product."""
    from semgraph.chaingraph.formats import read_fg, read_libdai_out

    g = read_fg(data_path("libdai", "testfast.fg"))
    out = read_libdai_out(data_path("libdai", "testfast.out"))
    res = exact_infer(g)
    resm = exact_infer(g, mode="max")
    for alias, r in (("EXACT", res), ("JTREE_MINFILL_HUGIN_MAP", resm)):
        beliefs = out[alias]["beliefs"]
        assert set(beliefs) == set(g.variable_names)
        for n, p in beliefs.items():
            np.testing.assert_allclose(r.marginals[n], p, atol=1e-4, err_msg=f"{alias} {n}")
    # the decoded MAP attains the max-product value
    log_value = sum(math.log(f.value(resm.map_assignment)) for _, f in g.iter_factors())
    assert log_value == pytest.approx(resm.details["log_max"], rel=1e-12)
