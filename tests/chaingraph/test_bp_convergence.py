"""BP convergence you can trust: "converged" only after a full pass over every message changed none
by more than tol. Regression tests for the peaked chain (parallel and residual schedules), the
unsatisfiable loop, and property tests against exact inference (trees) and the BP equations (loops)."""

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
    SupportWarning,
    exact_infer,
    infer,
    loopy_bp,
)
from semgraph.chaingraph.bp import BPOptions, _sweep_parallel

SCHEDULES = ("parallel", "sequential", "residual")


def peaked_chain(n: int = 1000, k: int = 3, seed: int = 0, peak: float = 300.0) -> FactorGraph:
    """A chain with unary and pairwise tables exp(-peak * U(0, 1)): entries down to ~1e-130."""
    rng = np.random.default_rng(seed)
    g = FactorGraph()
    for i in range(n):
        g.add_variable(f"x{i}", k)
    for i in range(n):
        g.add_factor([f"x{i}"], np.exp(-peak * rng.random(k)))
    for i in range(n - 1):
        g.add_factor([f"x{i}", f"x{i + 1}"], np.exp(-peak * rng.random((k, k))))
    return g


def max_error(res, ref) -> float:
    return max(float(np.abs(np.asarray(res.marginals[n]) - ref.marginals[n]).max()) for n in ref.marginals)


@pytest.mark.parametrize("schedule", SCHEDULES)
@pytest.mark.parametrize("leaves", [True, False])
def test_peaked_chain_is_exact_for_every_schedule(schedule, leaves):
    """Regression: the parallel schedule was 1.0 off ("converged yes"), the residual schedule
    reported "final residual 1, converged yes" and was 1.0 off."""
    g = peaked_chain()
    ref = exact_infer(g)
    res = loopy_bp(g, schedule=schedule, leaf_compilation=leaves)
    assert res.converged
    assert res.residual < 1e-9
    assert max_error(res, ref) < 1e-8


def test_unsatisfiable_loop_is_not_reported_as_a_clean_answer():
    """Regression: x0 != x1 != x2 != x0 on binary variables has no solution; BP's uniform fixed point
    used to come with "converged" and log Z = 0."""
    g = FactorGraph()
    for i in range(3):
        g.add_variable(f"x{i}", 2)
    neq = np.array([[0.0, 1.0], [1.0, 0.0]])
    for i in range(3):
        g.add_factor([f"x{i}", f"x{(i + 1) % 3}"], neq)
    with pytest.warns(SupportWarning, match="zero probability"):
        res = loopy_bp(g)
    assert res.details["support"] == "unverified"
    assert np.isnan(res.log_z)
    with pytest.raises(InconsistentEvidenceError):
        exact_infer(g)
    with pytest.raises(InconsistentEvidenceError):
        infer(g)  # auto: exact is cheap and proves it


def test_satisfiable_deterministic_loop_verifies_support():
    g = FactorGraph()
    for i in range(4):
        g.add_variable(f"x{i}", 2)
    neq = np.array([[0.0, 1.0], [1.0, 0.0]])
    for i in range(4):
        g.add_factor([f"x{i}", f"x{(i + 1) % 4}"], neq)
    g.add_factor(["x0"], [0.3, 0.7])
    res = loopy_bp(g)
    assert res.details["support"] == "verified"  # BP's decoding is a witness of positive probability
    # (BP itself is overconfident on this deterministic loop; auto picks exact on a graph this small)
    np.testing.assert_allclose(infer(g).marginals["x2"], [0.3, 0.7], atol=1e-12)


def test_frontier_never_skips_a_changed_message():
    """On a chain whose beliefs barely move while the messages through them change a lot, the
    frontier sweeps plus the verification pass give the same answer as plain flooding."""
    g = peaked_chain(300, 3, seed=1)
    a = loopy_bp(g, frontier=True)
    b = loopy_bp(g, frontier=False)
    assert a.converged and b.converged
    assert a.max_abs_difference(b) < 1e-9


# ----------------------------------------------------------------------------- property tests
@st.composite
def peaked_trees(draw):
    """Random trees (chains or random attachment) with peaked tables: entries exp(-U(0, 690)) (down to
    ~1e-300), some exact zeros (each row/column keeps a positive entry), cardinalities up to 50."""
    seed = draw(st.integers(0, 2**32 - 1))
    shape = draw(st.sampled_from(["chain", "tree", "star"]))
    n = draw(st.integers(2, 40)) if shape != "chain" else draw(st.sampled_from([2, 5, 50, 400, 3000, 10000]))
    max_card = 3 if n > 1000 else (50 if n <= 6 else 8)
    rng = np.random.default_rng(seed)
    peak = float(draw(st.sampled_from([1.0, 30.0, 300.0, 690.0])))
    zeros = draw(st.booleans())
    g = FactorGraph()
    cards = rng.integers(2, max_card + 1, size=n)
    for i in range(n):
        g.add_variable(f"v{i}", int(cards[i]))
    for i in range(1, n):
        j = i - 1 if shape == "chain" else (0 if shape == "star" else int(rng.integers(0, i)))
        t = np.exp(-peak * rng.random((cards[j], cards[i])))
        if zeros:
            t[rng.random(t.shape) < 0.3] = 0.0
            t[np.arange(cards[j]), rng.integers(0, cards[i], cards[j])] = 1.0
            t[rng.integers(0, cards[j], cards[i]), np.arange(cards[i])] = 1.0
        g.add_factor([f"v{j}", f"v{i}"], t)
    for i in range(n):
        if rng.random() < 0.6:
            u = np.exp(-peak * rng.random(cards[i]))
            if zeros and cards[i] > 2:
                u[rng.integers(0, cards[i])] = 0.0
            g.add_factor([f"v{i}"], u)
    return g, seed


@settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck))
@given(peaked_trees(), st.sampled_from(SCHEDULES), st.booleans(), st.booleans())
def test_property_every_schedule_is_exact_on_peaked_trees(tree, schedule, leaves, warm):
    g, seed = tree
    rng = np.random.default_rng(seed + 1)
    engine = BeliefPropagation(g, leaf_compilation=leaves)
    if warm:
        # warm start: converge on other evidence first, then change it
        first = g.variable_names[int(rng.integers(0, g.num_variables))]
        g.set_likelihood(first, rng.random(g.variable(first).cardinality) + 0.01)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NonConvergenceWarning)
            try:
                engine.run(schedule=schedule)
            except InconsistentEvidenceError:
                pass  # the drawn tree itself may be infeasible; decided below against exact inference
        g.set_likelihood(first, np.exp(-300 * rng.random(g.variable(first).cardinality)))
    try:
        ref = exact_infer(g)
    except InconsistentEvidenceError:
        # zeros can make the drawn tree infeasible (Z = 0); on a tree BP is exact, so it must prove it too
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with pytest.raises(InconsistentEvidenceError):
                engine.run(schedule=schedule)
        return
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = engine.run(schedule=schedule)
    assert res.converged
    assert res.details["support"] in ("no zeros", "verified (no loop: BP is exact)")
    assert max_error(res, ref) < 1e-8


def random_loopy(seed: int, n: int, extra: int, card: int, coupling: float) -> FactorGraph:
    rng = np.random.default_rng(seed)
    g = FactorGraph()
    for i in range(n):
        g.add_variable(f"v{i}", card)
    pairs = [(int(rng.integers(0, i)), i) for i in range(1, n)]
    pairs += [tuple(int(x) for x in rng.choice(n, 2, replace=False)) for _ in range(extra)]
    for a, b in pairs:
        g.add_factor([f"v{a}", f"v{b}"], np.exp(coupling * rng.normal(size=(card, card))))
    for i in range(n):
        g.add_factor([f"v{i}"], np.exp(rng.normal(size=card)))
    return g


@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.integers(0, 2**32 - 1), st.integers(3, 30), st.integers(1, 20), st.integers(2, 5),
       st.sampled_from([0.3, 1.0, 3.0]), st.sampled_from(SCHEDULES), st.sampled_from([0.0, 0.3]),
       st.booleans())
def test_property_converged_messages_satisfy_bp_equations(seed, n, extra, card, coupling, schedule,
                                                          damping, leaves):
    """Whenever a run says converged, one more undamped full pass (computed independently of the
    schedule that ran) changes no message by more than tol."""
    g = random_loopy(seed, n, extra, card, coupling)
    engine = BeliefPropagation(g, leaf_compilation=leaves)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonConvergenceWarning)
        res = engine.run(schedule=schedule, damping=damping, max_iter=500, tol=1e-9)
    if not res.converged:
        assert res.residual >= 1e-9 or res.details["stop_reason"] != "converged"
        return
    change, zero = _sweep_parallel(engine._state, BPOptions(), None, apply=False)
    assert not zero.any()
    # an undamped pass may move by up to tol / (1 - damping) at a damped fixed point
    assert change.max() < 1e-9 / (1.0 - damping) * 1.01


# ----------------------------------------------------------------------------- method="auto" fallback
def frustrated_grid(n: int = 6, seed: int = 0) -> FactorGraph:
    rng = np.random.default_rng(seed)
    g = FactorGraph()
    for i in range(n):
        for j in range(n):
            g.add_variable(f"s{i}_{j}", 2)
            h = 0.5 * rng.normal()
            g.add_factor([f"s{i}_{j}"], np.exp([h, -h]))
    for i in range(n):
        for j in range(n):
            for di, dj in ((0, 1), (1, 0)):
                if i + di < n and j + dj < n:
                    c = 3.0 * rng.normal()
                    g.add_factor([f"s{i}_{j}", f"s{i + di}_{j + dj}"], np.exp(c * np.array([[1.0, -1.0], [-1.0, 1.0]])))
    return g


def test_auto_falls_back_to_damping_then_exact(monkeypatch):
    import semgraph.chaingraph.inference as inference

    monkeypatch.setattr(inference, "exact_is_cheap", lambda graph: False)  # force the BP path
    g = frustrated_grid()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonConvergenceWarning)
        plain = loopy_bp(g, max_iter=200)
    assert not plain.converged
    res = infer(g, max_iter=200)
    attempts = res.details["attempts"]
    labels = [a["method"].split(",")[0] for a in attempts
              if not a["method"].startswith(("bp (restart)", "exact"))]
    assert labels[:3] == ["bp", "bp (sequential retry)", "bp (damped retry)"][:len(labels[:3])]
    assert not attempts[0]["converged"]
    ok = [a for a in attempts if a.get("converged") and a["method"].startswith("bp")]
    if ok:  # the first converged retry -- replaced by exact (it fits the budget: BP on a loop approximates)
        assert res.converged
        assert res.method == "exact" and "loopy graph" in res.details["fallback_reason"]
        assert res.max_abs_difference(exact_infer(g)) == 0.0
        kept = infer(g, max_iter=200, exact_budget=0)  # or, with no exact budget, that BP answer
        assert kept.converged and kept.method.startswith("bp")
    else:
        assert res.method == "exact" and attempts[-1]["method"] == "exact (fallback)"
        assert res.max_abs_difference(exact_infer(g)) == 0.0


def test_auto_without_affordable_exact_returns_flagged_bp(monkeypatch):
    import semgraph.chaingraph.inference as inference

    monkeypatch.setattr(inference, "exact_is_cheap", lambda graph: False)
    monkeypatch.setattr(inference, "AUTO_FALLBACK_MAX_TOTAL_ENTRIES", 1)  # the default budget
    g = frustrated_grid()
    with pytest.warns(NonConvergenceWarning, match="exact inference is too large"):
        res = infer(g, max_iter=5)
    assert not res.converged and res.method == "bp"
    assert res.details["attempts"][-1]["skipped"]


@pytest.mark.realdata
@pytest.mark.slow
def test_cli_auto_on_grids_11_uses_exact(tmp_path, capsys, data_path):
    """Regression: BP does not converge on Grids_11; auto used to exit 0 with marginals 0.999 off."""
    from semgraph.chaingraph import read_mar, read_uai
    from semgraph.cli import main

    model = data_path("uai2014", "Grids_11.uai")
    out = tmp_path / "g.MAR"
    rc = main(["infer", str(model), "-o", str(out), "--max-iter", "300"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "method exact" in err and "tried:" in err and "not converged" in err
    g = read_uai(model)
    ref = read_mar(str(model) + ".MAR", g)
    got = read_mar(out, g)
    assert max(float(np.abs(a - b).max()) for a, b in zip(got, ref)) < 1e-4


# ----------------------------------------------------------------------------- auto: several fixed points
def test_has_loops_matches_networkx_cycle_test():
    import networkx as nx

    from semgraph.chaingraph.inference import has_loops

    rng = np.random.default_rng(3)
    for trial in range(40):
        g = FactorGraph()
        n = int(rng.integers(2, 9))
        for i in range(n):
            g.add_variable(f"v{i}", 2)
            g.add_factor([f"v{i}"], np.ones(2))
        for _ in range(int(rng.integers(0, n + 2))):
            a, b = rng.choice(n, 2, replace=False)
            g.add_factor([f"v{a}", f"v{b}"], np.ones((2, 2)))
        bip = nx.MultiGraph()
        for fid, f in g.iter_factors():
            if len(f.scope) > 1:
                for v in f.scope:
                    bip.add_edge(("f", fid), ("v", v.name if hasattr(v, "name") else str(v)))
        assert has_loops(g) == (len(nx.cycle_basis(nx.Graph(bip))) > 0 or bip.number_of_edges() > nx.Graph(bip).number_of_edges()), trial


def test_auto_keeps_the_lowest_bethe_free_energy_fixed_point(monkeypatch):
    """On a loopy graph auto restarts BP and returns the converged fixed point with the highest Bethe
    log Z among its attempts; the engine-free result equals a direct run of that schedule / seed."""
    import semgraph.chaingraph.inference as inference

    monkeypatch.setattr(inference, "exact_is_cheap", lambda graph: False)
    for seed in range(6):
        g = frustrated_grid(n=4, seed=seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NonConvergenceWarning)
            res = infer(g, max_iter=3000, exact_budget=0)  # keep BP's answer: the restarts are tested
        attempts = res.details["attempts"]
        if not res.converged:
            continue
        assert not res.method.startswith("exact")
        restarts = [a for a in attempts if a["method"].startswith("bp (restart)")]
        assert len(restarts) == len(inference.AUTO_RESTARTS)
        zs = [a["log_z"] for a in attempts if a.get("converged") and "log_z" in a]
        assert res.log_z == pytest.approx(max(zs), abs=1e-6)
        if res.method.startswith("bp (restart"):
            sched = res.method.split("restart ")[1].split(",")[0]
            s = int(res.method.split("seed ")[1].split(":")[0].split(",")[0])
            start = res.method.split("start ")[1].split(":")[0] if ", start " in res.method else "uniform"
            engine = BeliefPropagation(g)
            engine.reset(start)
            direct = engine.run(schedule=sched, seed=s, max_iter=3000)
            assert res.max_abs_difference(direct) < 1e-8
    # trees: one fixed point, no restarts
    t = FactorGraph()
    for i in range(6):
        t.add_variable(f"x{i}", 2)
    for i in range(5):
        t.add_factor([f"x{i}", f"x{i + 1}"], np.array([[2.0, 1.0], [1.0, 3.0]]))
    tres = infer(t, method="auto")
    assert all(not a["method"].startswith("bp (restart)") for a in tres.details["attempts"])
    assert tres.converged and tres.max_abs_difference(exact_infer(t)) < 1e-9


@pytest.mark.realdata
def test_cli_auto_finds_libdai_fixed_point_on_dbn_11(tmp_path, capsys, data_path):
    """Regression: on DBN_11 the parallel schedule converges to a fixed point 0.88 off; libDAI's best BP
    (recorded anchor) is 0.12 off. auto's Bethe-selected restart gets libDAI's error + 0.01 or better."""
    from semgraph.chaingraph import read_mar, read_uai
    from semgraph.cli import main

    model = data_path("uai2014", "DBN_11.uai")
    out = tmp_path / "d.MAR"
    # --exact-budget 0: BP's answer is kept (by default exact inference, 6.2e7 entries, replaces it)
    assert main(["infer", str(model), "-o", str(out), "--exact-budget", "0"]) == 0
    err = capsys.readouterr().err
    assert "lowest Bethe free energy" in err
    g = read_uai(model)
    ref = read_mar(str(model) + ".MAR", g)
    got = read_mar(out, g)
    assert max(float(np.abs(a - b).max()) for a, b in zip(got, ref)) <= 0.1204 + 0.01


@pytest.mark.realdata
def test_libdai_start_reaches_libdais_fixed_point_on_object_detection_20(tmp_path, capsys, data_path):
    """Regression: on ObjectDetection_20 uniform messages with the unary potentials folded in from the
    first sweep end at a fixed point 0.247 off; libDAI's start (factor marginals, now the default cold
    start) reaches libDAI's (recorded anchor 0.142), which also has the higher Bethe log Z -- so auto keeps
    it whatever it ran first."""
    from semgraph.chaingraph import read_mar, read_uai
    from semgraph.cli import main

    model = data_path("uai2014", "ObjectDetection_20.uai")
    g = read_uai(model)
    ref = read_mar(str(model) + ".MAR", g)

    def err(marginals):
        rows = [marginals[v] for v in g.variable_names] if hasattr(marginals, "keys") else marginals
        return max(float(np.abs(np.asarray(p) - q).max()) for p, q in zip(rows, ref))

    engine = BeliefPropagation(g)
    default = engine.run()
    engine.reset("uniform")
    uniform = engine.run()
    assert default.converged and uniform.converged
    assert err(default.marginals) <= 0.1424 + 0.01 < 0.2 < err(uniform.marginals)
    assert default.log_z > uniform.log_z
    out = tmp_path / "o.MAR"
    assert main(["infer", str(model), "-o", str(out), "--exact-budget", "0"]) == 0
    capsys.readouterr()
    assert err(read_mar(out, g)) <= 0.1424 + 0.01


def test_factor_marginal_start_is_the_first_sweep_without_unaries():
    """reset("factor_marginals"): each factor sends its table summed over the other variables (the first
    flooding sweep of a graph whose unary factors still send uniform messages), checked against a
    direct sum; on a tree BP from that start still ends at the exact marginals."""
    rng = np.random.default_rng(0)
    g = FactorGraph()
    for v, k in (("a", 2), ("b", 3), ("c", 4)):
        g.add_variable(v, k)
        g.add_factor([v], rng.random(k) + 0.1)
    tab_ab = rng.random((2, 3))
    tab_bc = rng.random((3, 4))
    tab_bc[0, :] = 0.0  # b = 0 has no support through this factor
    f_ab = g.add_factor(["a", "b"], tab_ab)
    f_bc = g.add_factor(["b", "c"], tab_bc)
    engine = BeliefPropagation(g, leaf_compilation=False)
    engine.reset("factor_marginals")
    from semgraph.chaingraph.bp_state import factor_marginal_messages

    cg = engine.compiled
    assert np.array_equal(engine.state.M, factor_marginal_messages(cg))
    for fid, var, axis, tab in ((f_ab, "a", 1, tab_ab), (f_ab, "b", 0, tab_ab), (f_bc, "b", 1, tab_bc), (f_bc, "c", 0, tab_bc)):
        want = tab.sum(axis=axis)
        want = want / want.max()
        kind, gi, r = cg.factor_location(fid)
        grp = cg.groups[gi]
        pos = [int(grp.var_idx[i][r]) for i in range(grp.arity)].index(cg.var_index[var])
        with np.errstate(divide="ignore"):
            assert np.allclose(engine.state.M[grp.edge_idx[pos][r]], np.log(want)), (fid, var)
    res = engine.run()
    assert res.converged and res.max_abs_difference(exact_infer(g)) < 1e-9
    with pytest.raises(ValueError, match="start must be one of"):
        engine.reset("random")


def test_auto_replaces_converged_loopy_bp_by_affordable_exact(monkeypatch):
    """A converged BP answer on a loopy graph is an approximation: auto returns exact inference when its
    junction tree fits the budget (and says why), BP's answer when the budget is 0."""
    import semgraph.chaingraph.inference as inference

    monkeypatch.setattr(inference, "exact_is_cheap", lambda graph: False)  # skip the cheap-exact path
    g = frustrated_grid(n=3, seed=1)
    res = infer(g)
    assert res.method == "exact" and "loopy graph" in res.details["fallback_reason"]
    assert res.max_abs_difference(exact_infer(g)) == 0.0
    assert any(a["method"].startswith("bp") for a in res.details["attempts"])
    kept = infer(g, exact_budget=0)
    assert kept.method.startswith("bp")
    with pytest.raises(ValueError, match="exact_budget"):
        infer(g, exact_budget=-1)


def test_auto_streams_exact_beyond_the_memory_budget(monkeypatch):
    """A memory budget below the stored junction tree still gets exact marginals, streamed (separators
    only in memory); the work budget is what refuses exact inference, and then BP's answer is kept."""
    import semgraph.chaingraph.inference as inference
    from semgraph.chaingraph import exact_streamed
    from semgraph.chaingraph.elimination import exact_cost
    from semgraph.chaingraph.exact import streamed_entries_for

    monkeypatch.setattr(inference, "exact_is_cheap", lambda graph: False)
    monkeypatch.setattr(exact_streamed, "SLAB_ENTRIES", 4)  # slabs of 4 entries: cliques are streamed
    g = frustrated_grid(n=4, seed=2)
    cost = exact_cost(g)
    held = streamed_entries_for(cost.separator_entries, cost.max_clique_states)
    assert held < cost.total_table_entries
    res = infer(g, exact_budget=held)
    assert res.method == "exact" and res.details["streamed"] is True
    assert res.max_abs_difference(exact_infer(g, streamed=False)) < 1e-12
    kept = infer(g, exact_budget=held, exact_work=cost.clique_entries - 1)
    assert kept.method.startswith("bp")
    with pytest.raises(ValueError, match="exact_work"):
        infer(g, exact_work=-1)
