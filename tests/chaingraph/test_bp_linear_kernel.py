"""The compiled linear-domain flooding kernel (``parallel`` schedule without damping) against the
log-domain numpy sweeps it replaces: same fixed point, same convergence verdict, and a hand-over to
the log domain wherever doubles could lose a tiny entry."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from semgraph.chaingraph import BeliefPropagation, FactorGraph, NonConvergenceWarning, bp_schedules, exact_infer
from semgraph.chaingraph.bp import BPOptions, _sweep_parallel
from semgraph.chaingraph.sequential_kernel import available as kernel_available


def mixed_loopy(seed: int, n: int, extra: int, triples: int, card: int, zeros: bool) -> FactorGraph:
    """Random loopy graph of pairwise and three-way factors, with exact zeros when ``zeros``."""
    rng = np.random.default_rng(seed)
    cards = rng.integers(2, card + 1, size=n)
    g = FactorGraph()
    for i in range(n):
        g.add_variable(f"v{i}", int(cards[i]))
    scopes = [(int(rng.integers(0, i)), i) for i in range(1, n)]
    scopes += [tuple(int(x) for x in rng.choice(n, 2, replace=False)) for _ in range(extra)]
    scopes += [tuple(int(x) for x in rng.choice(n, 3, replace=False)) for _ in range(triples if n >= 3 else 0)]
    for sc in scopes:
        t = np.exp(rng.normal(size=tuple(int(cards[v]) for v in sc)))
        if zeros:
            t[rng.random(t.shape) < 0.2] = 0.0
            t.reshape(-1)[0] = 1.0
        g.add_factor([f"v{v}" for v in sc], t)
    for i in range(n):
        g.add_factor([f"v{i}"], np.exp(rng.normal(size=int(cards[i]))) + (0.0 if zeros else 0.01))
    return g


def _log_domain_only(monkeypatch):
    monkeypatch.setattr(bp_schedules, "run_parallel_linear", lambda *a, **k: (0, np.inf, False, "gave up"))


@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.integers(0, 2**32 - 1), st.integers(2, 25), st.integers(0, 15), st.integers(0, 4), st.integers(2, 4),
       st.booleans(), st.sampled_from(["sum", "max"]), st.booleans(), st.booleans())
@example(53, 15, 14, 4, 4, False, "max", False, False)  # kernel converges in 277 sweeps, the log domain in 675
def test_property_linear_kernel_equals_log_domain_sweeps(seed, n, extra, triples, card, zeros, mode, frontier,
                                                         leaves):
    # loads numba: the parallel schedule then runs the compiled kernel on graphs of every size (below
    # bp_schedules.SMALL_GRAPH_EDGE_STATES it stays in numpy while numba is not loaded), so the kernel is
    # what is compared whatever ran before in this process
    assert kernel_available()
    g = mixed_loopy(seed, n, extra, triples, card, zeros)

    def run(linear: bool, max_iter: int):
        with pytest.MonkeyPatch.context() as mp:
            if not linear:
                _log_domain_only(mp)
            engine = BeliefPropagation(g, leaf_compilation=leaves)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    return engine.run(mode=mode, frontier=frontier, max_iter=max_iter, tol=1e-9), engine
                except Exception as exc:  # noqa: BLE001 - both paths must raise the same error
                    return type(exc), engine

    (a, ea), (b, eb) = run(True, 300), run(False, 300)
    if isinstance(a, type) or isinstance(b, type):
        assert a == b
        return
    if a.converged != b.converged:
        # loopy max-product can creep towards its fixed point for hundreds of sweeps, and rounding alone
        # then decides which path gets there within max_iter (e.g. 277 vs 675 sweeps): the other one
        # must reach the same fixed point given more sweeps
        if a.converged:
            b, eb = run(False, 5000)
        else:
            a, ea = run(True, 5000)
        assert a.converged and b.converged
    if a.converged:
        assert a.max_abs_difference(b) < 1e-6
        # the kernel's verdict checked independently: one more log-domain pass moves nothing by tol
        change, zero = _sweep_parallel(ea.state, BPOptions(mode=mode), None, apply=False)
        assert not zero.any()
        assert change.max(initial=0.0) < 1e-9 * 1.01


def test_kernel_hands_over_to_the_log_domain_on_tiny_entries(monkeypatch):
    """A chain whose products reach entries far below 1e-280 (but positive) after a few sweeps: the
    kernel must not round them to zero; the log-domain sweeps take over from its last sweep and BP
    stays exact."""
    rng = np.random.default_rng(3)
    g = FactorGraph()
    n = 40
    for i in range(n):
        g.add_variable(f"x{i}", 3)
    for i in range(n - 1):
        g.add_factor([f"x{i}", f"x{i + 1}"], np.exp(-300.0 * rng.random((3, 3))))
    g.add_factor(["x0"], [1.0, 1e-100, 1e-120])
    calls = []
    real = bp_schedules.run_parallel_linear

    def spy(*args, **kwargs):
        out = real(*args, **kwargs)
        calls.append((out[0] > 0, out[3]))
        return out

    monkeypatch.setattr(bp_schedules, "run_parallel_linear", spy)
    res = BeliefPropagation(g, leaf_compilation=False).run()
    assert calls == [(True, "gave up")]  # handed over after at least one sweep
    assert res.converged
    ref = exact_infer(g)
    assert max(float(np.abs(res.marginals[v] - ref.marginals[v]).max()) for v in g.variable_names) < 1e-8


def test_kernel_runs_on_a_benign_loop_and_matches_flooding_without_frontier(monkeypatch):
    g = mixed_loopy(7, 30, 12, 3, 4, zeros=False)
    calls = []
    real = bp_schedules.run_parallel_linear
    monkeypatch.setattr(bp_schedules, "run_parallel_linear", lambda *a, **k: calls.append(1) or real(*a, **k))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NonConvergenceWarning)
        a = BeliefPropagation(g).run(frontier=True)
        b = BeliefPropagation(g).run(frontier=False)
    assert calls and a.converged and b.converged
    assert a.max_abs_difference(b) < 1e-8
