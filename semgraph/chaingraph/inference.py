"""One entry point for inference: :func:`infer` picks exact inference when it is cheap, loopy BP
otherwise -- and, with ``method="auto"``, falls back when BP fails: sequential and damped retries, then exact
inference if its junction tree fits a budget. It returns an
:class:`~semgraph.chaingraph.result.InferenceResult` either way; ``result.method`` says which method
produced the answer and ``result.details["attempts"]`` what was tried."""

from __future__ import annotations

import time
import warnings

import numpy as np

from semgraph.chaingraph.bp import BeliefPropagation
from semgraph.chaingraph.compiled import compile_graph
from semgraph.chaingraph.elimination import AUTO_EXACT_MAX_TOTAL_ENTRIES, ExactCost, exact_cost
from semgraph.chaingraph.exact import ExactInferenceTooLarge, exact_infer, streamed_entries_for
from semgraph.chaingraph.factor import FactorError
from semgraph.chaingraph.factor_graph import FactorGraph
from semgraph.chaingraph.result import InferenceResult, NonConvergenceWarning, NoSupportError, SupportWarning

METHODS = ("auto", "bp", "exact")

#: Above this many variables, ``auto`` estimates the exact cost on the loopy core of the graph
#: (variables left after summing out leaves) instead of the whole graph, and gives up on exact
#: inference when even that core is larger than this.
AUTO_COST_MAX_VARIABLES = 3000

#: ``auto``'s default exact (memory) budget (``exact_budget`` of :func:`infer`): when BP fails (no
#: convergence, no support) *or* converges on a loopy graph (a fixed point of an approximation, with no
#: error bound), exact inference replaces BP's answer if it holds at most this many table entries at once
#: (all clique tables stored, or the streamed separators, see :data:`AUTO_FALLBACK_MAX_WORK_ENTRIES`).
#: Peak memory of stored tables measured with ``semgraph infer`` on UAI 2014 instances: 9.5 to 14.5 bytes per entry
#: (ObjectDetection_12, 1.27e8 entries: 1.2 GB, 6 s on one core; ObjectDetection_28, 2.83e8 entries with
#: one clique of 2.1e8: 4.1 GB, 17 s), so this default may need about 5 GB; ``semgraph infer
#: --exact-budget`` lowers it (0: never replace BP's answer).
AUTO_FALLBACK_MAX_TOTAL_ENTRIES = 350_000_000

#: ``auto``'s default work budget (``exact_work`` of :func:`infer`): exact inference replaces BP's answer
#: only if its clique tables hold at most this many entries in all (the work of one pass). Sum-product
#: beyond the memory budget is streamed (clique tables never allocated, see
#: :mod:`~semgraph.chaingraph.exact_streamed`): measured 20.6 s and 270 MB peak for the 6.2e8 clique
#: entries of UAI 2014 ObjectDetection_14, so this default is about a minute of one core.
AUTO_FALLBACK_MAX_WORK_ENTRIES = 2_000_000_000

#: ``auto``'s damped retry after BP did not converge.
AUTO_RETRY_DAMPING = 0.5

#: ``auto`` on a loopy graph: after a converged BP run, BP is restarted with these ``(schedule, seed,
#: start)`` settings (the seed sets the sequential update order; ``start`` is the cold start of
#: :meth:`~semgraph.chaingraph.bp.BeliefPropagation.reset`: uniform messages, or the factors' own
#: marginals -- libDAI's start, whose first sweep does not yet see the unary potentials) and the
#: converged fixed point with the lowest Bethe free energy (highest Bethe ``log_z``) is returned --
#: loopy BP can have several fixed points, and which one a run reaches is an accident of its update
#: order and start (on UAI 2014's ObjectDetection_20 / _46 the two starts end 0.10 / 0.82 apart, and
#: the higher Bethe ``log_z`` is the closer one on both).
AUTO_RESTARTS = (("sequential", 1, "uniform"), ("sequential", 2, "uniform"), ("sequential", 3, "uniform"),
                 ("residual", 0, "uniform"), ("parallel", 0, "factor_marginals"),
                 ("sequential", 1, "factor_marginals"))


def has_loops(graph: FactorGraph) -> bool:
    """Whether the factor graph (variables and factors of two or more variables as nodes) has a cycle.

    >>> g = FactorGraph()
    >>> for v in "abc":
    ...     _ = g.add_variable(v, 2)
    >>> _ = g.add_factor(["a", "b"], np.ones((2, 2))); _ = g.add_factor(["b", "c"], np.ones((2, 2)))
    >>> has_loops(g)
    False
    >>> _ = g.add_factor(["a", "c"], np.ones((2, 2)))
    >>> has_loops(g)
    True
    """
    parent: dict = {}

    def root(x):
        while parent.setdefault(x, x) != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for fid, f in graph.iter_factors():
        scope = [v.name if hasattr(v, "name") else str(v) for v in f.scope]
        if len(scope) < 2:
            continue
        node = ("factor", fid)
        for v in scope:
            a, b = root(node), root(("var", v))
            if a == b:
                return True
            parent[a] = b
    return False


def _exact_estimate(graph: FactorGraph, limit: float) -> ExactCost | None:
    """Cost of the junction tree exact inference would build on ``graph`` (the best ordering heuristic,
    stopped at a clique above ``limit`` entries), or ``None`` when it is above ``limit`` or deemed too
    large to estimate. Graphs with more than :data:`AUTO_COST_MAX_VARIABLES` variables are estimated on
    their loopy core (leaves summed out: same treewidth), and refused when even the core is larger."""
    def cost_of(g: FactorGraph) -> ExactCost | None:
        cost = exact_cost(g, limit=limit)
        return cost if cost.complete and cost.total_table_entries <= limit else None

    if graph.num_variables <= AUTO_COST_MAX_VARIABLES:
        return cost_of(graph)
    cg = compile_graph(graph, leaf_compilation=True)
    core_vars = np.nonzero(cg.degree > 0)[0]
    if core_vars.size == 0:
        return ExactCost(0, 0, 0)
    if core_vars.size > AUTO_COST_MAX_VARIABLES:
        return None
    core = FactorGraph()
    for fid in cg.factor_ids.tolist():
        f = graph.factor(fid)
        core.add_factor([v for v in f.scope], np.ones(f.cardinalities))
    for name in graph.evidence:
        if name in core:
            core.set_evidence(name, graph.evidence[name])
    return cost_of(core)


def exact_is_cheap(graph: FactorGraph, max_total_entries: int = AUTO_EXACT_MAX_TOTAL_ENTRIES) -> bool:
    """Whether a junction tree of ``graph`` has at most ``max_total_entries`` table entries.

    For large graphs the estimate is made on the loopy core (leaves summed out), which has the same
    treewidth; graphs whose core has more than :data:`AUTO_COST_MAX_VARIABLES` variables are deemed
    too expensive without running the (quadratic) ordering heuristic.
    """
    cost = _exact_estimate(graph, max_total_entries)
    return cost is not None and cost.total_table_entries <= max_total_entries


def infer(
    graph: FactorGraph,
    method: str = "auto",
    *,
    mode: str = "sum",
    schedule: str = "parallel",
    damping: float = 0.0,
    tol: float = 1e-9,
    max_iter: int = 10000,
    time_limit: float | None = None,
    init: BeliefPropagation | None = None,
    leaf_compilation: bool = True,
    exact_budget: int | None = None,
    exact_work: int | None = None,
    **bp_options,
) -> InferenceResult:
    """Posterior marginals (``mode="sum"``) or max-marginals and a MAP decoding (``mode="max"``).

    Parameters
    ----------
    method:
        ``"exact"`` (junction tree, min-fill ordering), ``"bp"`` (loopy belief propagation) or
        ``"auto"``: exact when its junction tree is small (see :func:`exact_is_cheap`), BP otherwise;
        if BP does not converge (or finds no support for a variable, or cannot show that a model with
        zero entries is possible) it retries with the sequential schedule (when the parallel one was
        asked for), then with damping :data:`AUTO_RETRY_DAMPING`, then runs exact
        inference if it holds at most :data:`AUTO_FALLBACK_MAX_TOTAL_ENTRIES` table entries in memory
        (sum-product beyond that is streamed, holding the separators only) and its clique tables
        total at most :data:`AUTO_FALLBACK_MAX_WORK_ENTRIES` entries (the time).
        On a loopy graph (sum-product, no ``init``) a converged BP answer is followed by restarts
        from other starts and update orders (:data:`AUTO_RESTARTS`) and the fixed point with the lowest Bethe
        free energy is returned (loopy BP can have several; which one a schedule reaches is an
        accident of its update order).
        ``result.method`` tells which produced the answer, ``result.details["attempts"]`` what ran;
        an answer that is still not converged has ``result.converged == False``.
    schedule, damping, tol, max_iter, time_limit:
        BP settings (see :class:`~semgraph.chaingraph.bp.BPOptions`); ignored by exact inference.
    init:
        A :class:`~semgraph.chaingraph.bp.BeliefPropagation` engine bound to ``graph`` to warm-start
        from (its messages are updated in place). Implies BP unless ``method="exact"``.
    leaf_compilation:
        Sum leaf variables into unary messages before BP (exact; much faster on conceptual maps).
    exact_budget:
        ``auto`` only: the table entries that exact inference replacing a failed BP run (or a converged
        one on a loopy graph) may hold in memory at once (default :data:`AUTO_FALLBACK_MAX_TOTAL_ENTRIES`;
        0: BP's answer is kept).
    exact_work:
        ``auto`` only: the most clique-table entries (all cliques, one pass: the time) that exact
        inference may take to replace BP's answer (default :data:`AUTO_FALLBACK_MAX_WORK_ENTRIES`).
    """
    if not isinstance(graph, FactorGraph):
        raise FactorError(f"infer expects a FactorGraph, got {type(graph).__name__}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    bp_kw = dict(mode=mode, schedule=schedule, damping=damping, tol=tol, max_iter=max_iter,
                 time_limit=time_limit, **bp_options)
    if method == "auto":
        if init is None and exact_is_cheap(graph):
            result = _run_exact(graph, mode)
            result.details["attempts"] = [_attempt(result, "exact (cheap)")]
            return result
        if exact_budget is None:
            exact_budget = AUTO_FALLBACK_MAX_TOTAL_ENTRIES
        if exact_work is None:
            exact_work = AUTO_FALLBACK_MAX_WORK_ENTRIES
        if int(exact_budget) < 0:
            raise ValueError(f"exact_budget must be >= 0, got {exact_budget}")
        if int(exact_work) < 0:
            raise ValueError(f"exact_work must be >= 0, got {exact_work}")
        return _auto_with_fallback(graph, init, leaf_compilation, bp_kw, int(exact_budget), int(exact_work))
    if method == "exact":
        return _run_exact(graph, mode)
    engine = init if init is not None else BeliefPropagation(graph, leaf_compilation=leaf_compilation)
    if engine.graph is not graph:
        raise FactorError("init: the warm-start engine is bound to a different factor graph")
    return engine.run(**bp_kw)


def _run_exact(graph: FactorGraph, mode: str, **limits) -> InferenceResult:
    t0 = time.perf_counter()
    result = exact_infer(graph, mode=mode, **limits)
    result.seconds = time.perf_counter() - t0
    return result


def _attempt(result: InferenceResult | None, label: str, error: str | None = None, seconds: float = 0.0) -> dict:
    if result is None:
        return {"method": label, "converged": False, "error": error, "seconds": seconds}
    return {"method": label, "converged": bool(result.converged), "iterations": int(result.iterations),
            "residual": float(result.residual), "support": result.details.get("support"),
            "seconds": float(result.seconds)}


def _trusted(result: InferenceResult) -> bool:
    return result.converged and result.details.get("support") != "unverified"


def _best_bethe_fixed_point(engine, first: InferenceResult, bp_kw: dict, attempts: list[dict]) -> InferenceResult:
    """Restart BP (:data:`AUTO_RESTARTS`) and keep the trusted fixed point with the highest Bethe
    ``log_z`` (``first`` unless a restart beats it by more than 1e-6 nats); the engine ends holding
    the returned run's messages.  Each restart is recorded in ``attempts`` with its ``log_z``."""
    best, best_z, best_state = first, float(first.log_z), engine.state
    attempts[-1]["log_z"] = best_z
    for sched, seed, start in AUTO_RESTARTS:
        t0 = time.perf_counter()
        engine.reset(start)
        label = f"bp (restart), {sched}, seed {seed}" + ("" if start == "uniform" else f", start {start}")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", NonConvergenceWarning)
                warnings.simplefilter("ignore", SupportWarning)
                res = engine.run(**{**bp_kw, "schedule": sched, "seed": seed})
        except NoSupportError as exc:
            attempts.append(_attempt(None, label, str(exc), time.perf_counter() - t0))
            continue
        z = float(res.log_z)
        attempts.append({**_attempt(res, label), "log_z": z})
        if _trusted(res) and np.isfinite(z) and z > best_z + 1e-6:
            best, best_z = res, z
            best.method = (f"bp (restart {sched}, seed {seed}" + ("" if start == "uniform" else f", start {start}")
                           + ": lowest Bethe free energy)")
            best_state = engine.state
    engine.restore(best_state)
    return best


def _exact_fits(graph: FactorGraph, budget: int, work: int = AUTO_FALLBACK_MAX_WORK_ENTRIES,
                mode: str = "sum") -> tuple[bool, float]:
    """(whether exact inference fits the memory ``budget`` and the ``work`` budget, its clique-table
    entries or inf). Memory: the stored junction tree, or for sum-product the streamed one
    (:func:`~semgraph.chaingraph.exact.streamed_entries_for`); work: all clique tables of one pass."""
    if budget <= 0 or work <= 0:
        return False, float("inf")
    cost = _exact_estimate(graph, max(work, budget))
    if cost is None or cost.clique_entries > work:
        return False, float("inf")
    held = cost.total_table_entries
    if mode == "sum":
        held = min(held, streamed_entries_for(cost.separator_entries, cost.max_clique_states))
    return held <= budget, float(cost.clique_entries)


def _exact_instead(graph: FactorGraph, mode: str, attempts: list[dict], reason: str, budget: int,
                   label: str, work: int = AUTO_FALLBACK_MAX_WORK_ENTRIES) -> InferenceResult | None:
    """Exact inference replacing a BP answer (recorded in ``attempts`` as ``label``), holding at most
    ``budget`` table entries in memory and ``work`` clique entries per pass (``None`` when it does not
    fit or memory runs out: the caller keeps BP's answer)."""
    try:
        result = _run_exact(graph, mode, max_table_entries=work, max_total_entries=budget, max_work_entries=work)
    except ExactInferenceTooLarge as exc:
        attempts.append({"method": "exact", "skipped": True, "reason": str(exc)})
        return None
    except MemoryError:
        attempts.append({"method": "exact", "skipped": True, "reason": "out of memory"})
        return None
    attempts.append(_attempt(result, label))
    result.details["attempts"] = attempts
    result.details["fallback_reason"] = reason
    return result


def _auto_with_fallback(graph: FactorGraph, init, leaf_compilation: bool, bp_kw: dict,
                        exact_budget: int = AUTO_FALLBACK_MAX_TOTAL_ENTRIES,
                        exact_work: int = AUTO_FALLBACK_MAX_WORK_ENTRIES) -> InferenceResult:
    """BP; if it did not converge (or found no support, or cannot show the model is possible): BP
    again with the sequential schedule (if parallel was asked for), then with damping; then exact
    inference if it fits ``exact_budget`` entries in memory and ``exact_work`` clique entries.  A
    converged answer on a loopy graph (sum-product, no warm start) is replaced by exact inference when
    that fits the budgets, else followed by the Bethe restarts (:func:`_best_bethe_fixed_point`).
    Returns the first trusted answer, else exact, else the last BP answer (``converged=False``; a
    :class:`NonConvergenceWarning` says so) -- or re-raises BP's :class:`NoSupportError`."""
    engine = init if init is not None else BeliefPropagation(graph, leaf_compilation=leaf_compilation)
    if engine.graph is not graph:
        raise FactorError("init: the warm-start engine is bound to a different factor graph")
    attempts: list[dict] = []
    last: InferenceResult | None = None
    failure: NoSupportError | None = None
    damping = float(bp_kw.get("damping", 0.0))
    schedule = bp_kw.get("schedule", "parallel")
    tries = [("bp", schedule, damping)]
    if schedule == "parallel":  # flooding fails more often on hard (deterministic) loops
        tries.append(("bp (sequential retry)", "sequential", damping))
    if damping < AUTO_RETRY_DAMPING:
        tries.append(("bp (damped retry)", "sequential" if schedule == "parallel" else schedule, AUTO_RETRY_DAMPING))
    for label, sched, d in tries:
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", NonConvergenceWarning)
                warnings.simplefilter("ignore", SupportWarning)
                if label != "bp":
                    engine.reset()
                res = engine.run(**{**bp_kw, "damping": d, "schedule": sched})
        except NoSupportError as exc:
            failure = exc
            attempts.append(_attempt(None, f"{label}, {sched}, damping {d:g}", str(exc), time.perf_counter() - t0))
            continue
        attempts.append(_attempt(res, f"{label}, {sched}, damping {d:g}"))
        last = res
        if _trusted(res):
            if label != "bp":
                res.method = label
            if init is None and bp_kw.get("mode", "sum") == "sum" and res.details.get("loopy"):
                fits, size = _exact_fits(graph, exact_budget, exact_work, "sum")
                if fits:
                    reason = (f"BP converged on a loopy graph, an approximation; junction tree {size:.3g} "
                              "clique entries fits the exact budgets")
                    exact = _exact_instead(graph, "sum", attempts, reason, exact_budget, f"exact ({reason})",
                                           exact_work)
                    if exact is not None:
                        return exact
                res = _best_bethe_fixed_point(engine, res, bp_kw, attempts)
            res.details["attempts"] = attempts
            return res
    fits, _ = _exact_fits(graph, exact_budget, exact_work, bp_kw.get("mode", "sum"))
    if fits:
        reason = ("BP found no support" if last is None else "BP did not converge" if not last.converged
                  else "BP could not show the model is possible")
        result = _exact_instead(graph, bp_kw.get("mode", "sum"), attempts, reason, exact_budget, "exact (fallback)",
                                exact_work)
        if result is not None:
            return result
    else:
        attempts.append({"method": "exact (fallback)", "skipped": True,
                         "reason": f"junction tree needs more than {exact_budget:,} entries in memory or "
                                   f"{exact_work:,} clique entries (the exact budgets)"})
    if last is None:
        raise failure
    last.details["attempts"] = attempts
    if not last.converged:
        warnings.warn(
            f"loopy BP did not converge (also with damping {AUTO_RETRY_DAMPING}) and exact inference is "
            f"too large: the marginals are BP's last iterate (message change {last.residual:.3g})",
            NonConvergenceWarning, stacklevel=3,
        )
    return last
