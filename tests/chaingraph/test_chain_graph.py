"""Chain graphs: validation, components, and the factor-graph conversion vs a brute-force joint."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semgraph.chaingraph.chain_graph import ChainGraph, ChainGraphError
from semgraph.chaingraph.exact import exact_infer
from semgraph.chaingraph.result import InconsistentEvidenceError


# ---------------------------------------------------------------------------------------------- brute force
def brute_chain_joint(cg: ChainGraph) -> tuple[list[str], dict[tuple[int, ...], float]]:
    """p(x) for every assignment, straight from the definition (independent of the conversion code):
    components = connected components of the potentials' variables (union-find here), each
    contributing prod(phi) / Z(x_pa) with Z summed by enumeration, 0/0 = 0."""
    names = cg.variable_names
    cards = [cg.variable(n).cardinality for n in names]
    idx = {n: i for i, n in enumerate(names)}
    # union-find over undirected edges
    root = list(range(len(names)))

    def find(a):
        while root[a] != a:
            root[a] = root[root[a]]
            a = root[a]
        return a

    for pot in cg.potentials:
        for a, b in zip(pot.variables, pot.variables[1:]):
            root[find(idx[a])] = find(idx[b])
    comp_of = [find(i) for i in range(len(names))]
    comps = sorted({c for c in comp_of})
    tables = []  # (component, variable indices, table)
    for cond in cg.conditionals:
        tables.append((comp_of[idx[cond.child]], [idx[p] for p in cond.parents] + [idx[cond.child]], cond.table))
    for pot in cg.potentials:
        tables.append((comp_of[idx[pot.variables[0]]], [idx[v] for v in pot.variables], pot.table))

    def comp_product(c, x):
        out = 1.0
        for cc, vs, t in tables:
            if cc == c:
                out *= float(t[tuple(x[v] for v in vs)])
        return out

    members = {c: [i for i in range(len(names)) if comp_of[i] == c] for c in comps}
    joint = {}
    for x in itertools.product(*[range(k) for k in cards]):
        p = 1.0
        for c in comps:
            num = comp_product(c, x)
            if num == 0.0:
                p = 0.0
                break
            z = 0.0
            for y in itertools.product(*[range(cards[i]) for i in members[c]]):
                xx = list(x)
                for i, s in zip(members[c], y):
                    xx[i] = s
                z += comp_product(c, xx)
            p *= num / z
        joint[x] = p
    return names, joint


def fg_value(fg, names, x) -> float:
    out = 1.0
    for _, f in fg.iter_factors():
        out *= f.value({n: x[names.index(n)] for n in f.variable_names})
    return out


@st.composite
def random_chain_graphs(draw):
    n = draw(st.integers(1, 6))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    cards = [draw(st.integers(1, 3)) for _ in range(n)]
    labels = [draw(st.integers(0, n - 1)) for _ in range(n)]
    cg = ChainGraph()
    for i in range(n):
        cg.add_variable(f"v{i}", cards[i])
    zeros = draw(st.booleans())

    def table(shape):
        t = rng.gamma(0.8, size=shape) + 1e-3
        if zeros:
            t[rng.random(shape) < 0.25] = 0.0
        return t

    for lab in sorted(set(labels)):
        comp = [i for i in range(n) if labels[i] == lab]
        for a, b in itertools.pairwise(comp):  # spanning path of potentials
            cg.add_potential([f"v{a}", f"v{b}"], table((cards[a], cards[b])))
        if len(comp) >= 3 and draw(st.booleans()):
            trio = comp[:3]
            cg.add_potential([f"v{i}" for i in trio], table([cards[i] for i in trio]))
        if comp and draw(st.booleans()):
            cg.add_potential([f"v{comp[0]}"], table((cards[comp[0]],)))
    for i in range(n):
        earlier = [j for j in range(n) if labels[j] < labels[i]]
        for _ in range(draw(st.integers(0, 2))):
            k = draw(st.integers(0, min(2, len(earlier))))
            parents = draw(st.permutations(earlier))[:k] if earlier else []
            t = table([cards[p] for p in parents] + [cards[i]])
            t[..., 0] += (t.sum(axis=-1) == 0)  # every row needs some mass
            t = t / t.sum(axis=-1, keepdims=True)
            cg.add_conditional(f"v{i}", [f"v{p}" for p in parents], t)
    return cg


# ---------------------------------------------------------------------------------------------- property
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_chain_graphs(), st.integers(0, 3))
def test_conversion_matches_brute_force_joint(cg, evidence_kind):
    names, joint = brute_chain_joint(cg)
    total = sum(joint.values())
    try:
        conv = cg.convert()
    except ChainGraphError as e:
        assert "probability 0 everywhere" in str(e) and total == 0.0
        return
    fg = conv.graph
    assert fg.variable_names == names
    # every assignment: factor graph product == exp(log_constant) * chain-graph joint
    scale = math.exp(conv.log_constant)
    for x, p in joint.items():
        assert fg_value(fg, names, x) == pytest.approx(scale * p, rel=1e-9, abs=1e-12)
    assert total <= 1.0 + 1e-9
    # evidence is carried over; exact inference on the factor graph gives the chain-graph posterior
    rng = np.random.default_rng(len(names) * 7 + evidence_kind)
    weights = {x: p for x, p in joint.items()}
    if evidence_kind >= 2:
        v = names[0]
        s = int(rng.integers(cg.variable(v).cardinality))
        cg.set_evidence(v, s)
        weights = {x: (p if x[0] == s else 0.0) for x, p in weights.items()}
    if evidence_kind % 2 == 1:
        v = names[-1]
        lik = rng.random(cg.variable(v).cardinality) + 0.1
        cg.set_likelihood(v, lik)
        weights = {x: p * lik[x[-1]] for x, p in weights.items()}
    fg = cg.to_factor_graph()
    assert fg.evidence == cg.evidence and set(fg.likelihoods) == set(cg.likelihoods)
    z = sum(weights.values())
    if z == 0:
        with pytest.raises(InconsistentEvidenceError):
            exact_infer(fg)
        return
    res = exact_infer(fg)
    assert res.log_z - conv.log_constant == pytest.approx(math.log(z), rel=1e-9, abs=1e-9)
    for i, n in enumerate(names):
        m = np.zeros(cg.variable(n).cardinality)
        for x, w in weights.items():
            m[x[i]] += w
        np.testing.assert_allclose(res.marginals[n], m / z, atol=1e-10)


# ---------------------------------------------------------------------------------------------- examples
def room_example() -> ChainGraph:
    """Two rooms (undirected), each room's category -> shape property, plus a parented pair."""
    cg = ChainGraph()
    cats = ["kitchen", "office", "corridor"]
    for r in ("r1", "r2"):
        cg.add_variable(r, cats)
        cg.add_variable(f"{r}.shape", ["square", "elongated"])
    cg.add_potential(["r1", "r2"], [[2.0, 1.0, 1.0], [1.0, 3.0, 1.0], [1.0, 1.0, 4.0]])
    for r in ("r1", "r2"):
        cg.add_conditional(f"{r}.shape", [r], [[0.7, 0.3], [0.6, 0.4], [0.1, 0.9]])
    # a component {a, b} with parent r1: needs a normaliser
    cg.add_variable("a", 2)
    cg.add_variable("b", 2)
    cg.add_potential(["a", "b"], [[5.0, 1.0], [1.0, 5.0]])
    cg.add_conditional("a", ["r1"], [[0.9, 0.1], [0.5, 0.5], [0.2, 0.8]])
    return cg


def test_components_parents_and_normalizers():
    cg = room_example()
    comps = cg.components()
    assert comps[0] == ("r1", "r2")
    assert set(comps) == {("r1", "r2"), ("r1.shape",), ("r2.shape",), ("a", "b")}
    assert cg.parents_of_component(("a", "b")) == ("r1",)
    assert cg.parents_of_component(("r1", "r2")) == ()
    conv = cg.convert()
    # only {a, b} (parents and two factors) gets a normaliser; the shapes are single conditionals
    assert len(conv.normalizer_ids) == 1
    (ci, fid), = conv.normalizer_ids.items()
    assert conv.components[ci] == ("a", "b")
    assert conv.graph.factor(fid).variable_names == ("r1",)
    # constant: the parentless room potential sums to 15; Z_ab(r1) = sum_a p(a|r1) * 6 = 6 for every r1
    assert conv.log_constant == pytest.approx(math.log(15.0) + math.log(6.0), rel=1e-12)
    np.testing.assert_allclose(conv.graph.factor(fid).table, [1.0, 1.0, 1.0])
    res = exact_infer(conv.graph)
    assert res.log_z == pytest.approx(conv.log_constant, rel=1e-12)  # joint sums to 1
    # p(a | r1) must not be the raw conditional table: the undirected potential couples a and b
    names, joint = brute_chain_joint(cg)
    pa = np.zeros(2)
    for x, p in joint.items():
        pa[x[names.index("a")]] += p
    np.testing.assert_allclose(res.marginals["a"], pa, atol=1e-12)


def test_cpt_must_sum_to_one_naming_the_variable():
    cg = ChainGraph()
    cg.add_variable("room", 2)
    cg.add_variable("size", ["small", "large"])
    with pytest.raises(ChainGraphError, match=r"p\(size \| room\).*sums to 0\.9.*room"):
        cg.add_conditional("size", ["room"], [[0.5, 0.5], [0.4, 0.5]])
    with pytest.raises(ChainGraphError, match="shape"):
        cg.add_conditional("size", ["room"], [0.5, 0.5, 0.5])
    with pytest.raises(ChainGraphError, match="negative"):
        cg.add_conditional("size", ["room"], [[1.5, -0.5], [0.5, 0.5]])
    with pytest.raises(ChainGraphError, match="also listed as a parent"):
        cg.add_conditional("size", ["size"], np.eye(2))
    with pytest.raises(ChainGraphError, match="unknown variable 'nope'"):
        cg.add_conditional("size", ["nope"], np.eye(2))
    with pytest.raises(ChainGraphError, match="negative"):
        cg.add_potential(["room"], [1.0, -1.0])


def test_partially_directed_cycles_are_rejected():
    cg = ChainGraph()
    for n in "abc":
        cg.add_variable(n, 2)
    cg.add_potential(["a", "b"], np.ones((2, 2)))
    cg.add_conditional("b", ["a"], np.full((2, 2), 0.5))
    with pytest.raises(ChainGraphError, match="inside the chain component"):
        cg.to_factor_graph()
    cg = ChainGraph()
    for n in "abc":
        cg.add_variable(n, 2)
    cg.add_conditional("b", ["a"], np.full((2, 2), 0.5))
    cg.add_conditional("c", ["b"], np.full((2, 2), 0.5))
    cg.add_potential(["c", "a"], np.ones((2, 2)))  # a -> b -> c - a
    with pytest.raises(ChainGraphError, match="directed cycle"):
        cg.check()


def test_intractable_normalizer_is_refused():
    cg = ChainGraph()
    cg.add_variable("p", 4)
    names = [f"z{i}" for i in range(8)]
    for n in names:
        cg.add_variable(n, 4)
    for a, b, c in zip(names, names[1:], names[2:]):
        cg.add_potential([a, b, c], np.ones((4, 4, 4)))
    for n in names:
        cg.add_conditional(n, ["p"], np.full((4, 4), 0.25))
    conv = cg.convert()  # fine with the default limit
    assert len(conv.normalizer_ids) == 1
    with pytest.raises(ChainGraphError, match="intractable.*entries"):
        cg.convert(max_normalizer_entries=50)
    # a parentless component that is too large only loses its constant
    cg2 = ChainGraph()
    for n in names:
        cg2.add_variable(n, 4)
    for a, b, c in zip(names, names[1:], names[2:]):
        cg2.add_potential([a, b, c], np.ones((4, 4, 4)))
    conv2 = cg2.convert(max_normalizer_entries=50)
    assert math.isnan(conv2.log_constant)
    assert cg2.convert().log_constant == pytest.approx(8 * math.log(4))


def test_evidence_validation():
    cg = room_example()
    with pytest.raises(ChainGraphError, match="no state 'bathroom'"):
        cg.set_evidence("r1", "bathroom")
    with pytest.raises(ChainGraphError, match="likelihood for 'r1'"):
        cg.set_likelihood("r1", [1.0, 0.0])
    cg.set_evidence("r1", "office")
    cg.set_likelihood("r2.shape", [0.2, 0.8])
    fg = cg.to_factor_graph()
    assert fg.evidence == {"r1": 1}
    np.testing.assert_allclose(fg.likelihoods["r2.shape"], [0.2, 0.8])


def test_bayesian_network_special_case_matches_pgmpy():
    """A chain graph whose components are single variables is a Bayesian network: no normaliser, log
    constant 0, and the posterior with evidence equals pgmpy's VariableElimination."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pgmpy.factors.discrete import TabularCPD
        from pgmpy.inference import VariableElimination
        from pgmpy.models import DiscreteBayesianNetwork

    rng = np.random.default_rng(11)
    cards = {"a": 2, "b": 3, "c": 2, "d": 3, "e": 2}
    parents = {"a": [], "b": ["a"], "c": ["a", "b"], "d": ["b"], "e": ["c", "d"]}
    cg = ChainGraph()
    bn = DiscreteBayesianNetwork([(p, c) for c, ps in parents.items() for p in ps])
    for n, k in cards.items():
        cg.add_variable(n, k)
    for n, ps in parents.items():
        t = rng.random([cards[p] for p in ps] + [cards[n]]) + 0.05
        t /= t.sum(axis=-1, keepdims=True)
        cg.add_conditional(n, ps, t)
        values = t.reshape(-1, cards[n]).T  # (child, parent configurations; first parent slowest)
        bn.add_cpds(TabularCPD(n, cards[n], values, evidence=ps or None,
                               evidence_card=[cards[p] for p in ps] or None))
    conv = cg.convert()
    assert conv.normalizer_ids == {} and conv.log_constant == pytest.approx(0.0, abs=1e-12)
    cg.set_evidence("e", 1)
    cg.set_evidence("b", 0)
    res = exact_infer(cg.to_factor_graph())
    ve = VariableElimination(bn)
    for n in ("a", "c", "d"):
        q = ve.query([n], evidence={"e": 1, "b": 0}, show_progress=False)
        np.testing.assert_allclose(res.marginals[n], q.values, atol=1e-10)
    joint_eb = ve.query(["e", "b"], show_progress=False)
    p_evidence = joint_eb.values[tuple({"e": 1, "b": 0}[v] for v in joint_eb.variables)]
    assert res.log_z == pytest.approx(math.log(p_evidence), rel=1e-10)
