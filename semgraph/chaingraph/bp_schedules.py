"""Schedules of belief propagation on a :class:`~semgraph.chaingraph.bp_state.MessageState`:
flooding sweeps with a frontier (``parallel``), the compiled residual queue (``residual``, and warm
local updates), compiled sequential sweeps (``sequential``), and the verification pass that proves
convergence. Each runner returns ``(iterations, residual, converged, stop reason)``; an all-zero
message stops the run with :class:`~semgraph.chaingraph.result.NoSupportError` (or
:class:`~semgraph.chaingraph.result.InconsistentEvidenceError` on a loop-free graph, where it is proof).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from semgraph.chaingraph import sequential_kernel as _sequential_kernel
from semgraph.chaingraph.bp_state import MessageState, _factors_touching
from semgraph.chaingraph.bp_updates import _sweep_parallel
from semgraph.chaingraph.compiled import CompiledGraph
from semgraph.chaingraph.result import InconsistentEvidenceError, NoSupportError
from semgraph.chaingraph.sequential_kernel import KernelGraph, kernel_graph

#: Graphs with at most this many message entries run the parallel schedule in numpy while numba is not yet
#: loaded: importing it and loading the compiled kernels costs ~0.3 s, more than BP on such a graph (a
#: map file queried from the command line), and the numpy sweeps reach the same fixed point.
SMALL_GRAPH_EDGE_STATES = 5000


def run_parallel(st: MessageState, opts, active: np.ndarray | None, eps: float, deadline: float | None):
    """Flooding sweeps. With the frontier, a sweep updates only factors next to a variable that
    received a message changed by more than ``eps``; a frontier sweep that changes nothing by
    ``tol`` is followed by a verification pass over every factor, and only a full pass whose
    largest message change is below ``tol`` ends the run as converged.

    Without damping (and beyond :data:`SMALL_GRAPH_EDGE_STATES`) the sweeps run in the compiled
    linear-domain kernel (:func:`run_parallel_linear`) as long as that is safe; where it is not (entries too small for
    doubles, an all-zero message) the run goes on here, in the log domain, from the kernel's last
    complete sweep."""
    cg = st.cg
    iterations, residual = 0, np.inf
    small = cg.n_edge_states <= SMALL_GRAPH_EDGE_STATES and "numba" not in sys.modules
    if opts.damping <= 0.0 and not small and _sequential_kernel.available():
        out = run_parallel_linear(st, opts, active, eps, deadline)
        if out[3] != "gave up":
            return out
        iterations, active = out[0], None
        st.recompute_beliefs()
    while iterations < opts.max_iter:
        change, zero = _sweep_parallel(st, opts, active)
        iterations += 1
        raise_no_support(st, zero)
        residual = float(change.max()) if change.size else 0.0
        if residual < opts.tol:
            # the returned messages must satisfy the BP equations to tol, not only have moved
            # less than tol in the last sweep
            change, residual = verification_pass(st, opts)
            if residual < opts.tol:
                return iterations, residual, True, "converged"
            active = np.zeros(cg.factor_ids.shape[0], dtype=bool)
            active[cg.edge_factor[change >= opts.tol]] = True  # factors whose messages are stale
        elif opts.frontier:
            changed_vars = np.zeros(st.core_offset.shape[0] - 1, dtype=bool)
            changed_vars[st.edge_core_var[change > eps]] = True
            active = _factors_touching(st, changed_vars)
            if active.all():
                active = None
        if deadline is not None and time.perf_counter() > deadline:
            return iterations, residual, False, "time_limit"
    return iterations, residual, False, "max_iter"


#: log of the smallest entry (relative to its row's maximum) the linear-domain kernel accepts
LOG_TINY = float(np.log(1e-280))


def run_parallel_linear(st: MessageState, opts, active: np.ndarray | None, eps: float, deadline: float | None):
    """The ``parallel`` schedule without damping in the compiled linear-domain kernel
    (:func:`semgraph.chaingraph._bp_kernels.parallel_linear`): same sweeps, frontier, change
    measure and final verification pass as :func:`run_parallel`, with no exp/log per message
    entry. Returns ``(iterations, residual, converged, stop reason)``; the reason ``"gave up"``
    means the linear domain is not safe for this graph's messages (an entry below 1e-280 of its
    row's maximum, a product that could underflow, or an all-zero message): ``st.M`` then holds
    the messages of the last complete sweep and the caller goes on in the log domain."""
    from semgraph.chaingraph._bp_kernels import CONVERGED, GAVE_UP, parallel_linear

    cg = st.cg
    lin = linear_domain(st)
    if lin is None:
        return 0, np.inf, False, "gave up"
    kg, tmin, U, L = lin
    F = cg.factor_ids.shape[0]
    act = np.ones(F, dtype=np.bool_) if active is None else np.ascontiguousarray(active, dtype=np.bool_).copy()
    iterations, residual, converged, reason = 0, np.inf, False, "max_iter"
    chunk = 8
    while iterations < opts.max_iter:
        n = min(chunk, opts.max_iter - iterations)
        t0 = time.perf_counter()
        done, resid, status = parallel_linear(n, opts.tol, eps, opts.mode == "max", bool(opts.frontier), kg, tmin,
                                              U, L, act, cg.core_is_forest())
        iterations += int(done)
        residual = float(resid)
        if status == CONVERGED:
            converged, reason = True, "converged"
            break
        if status == GAVE_UP:
            reason = "gave up"
            break
        if deadline is not None and time.perf_counter() > deadline:
            reason = "time_limit"
            break
        spent = time.perf_counter() - t0
        chunk = int(min(4096, max(1, chunk * (2 if spent < 0.05 else 0.5))))
    with np.errstate(divide="ignore"):
        st.M = np.log(L)
    return iterations, residual, converged, reason


def linear_domain(st: MessageState):
    """``(kernel graph, smallest positive table entry per factor, linear unary U, linear messages L)``
    for the linear-domain kernels, or ``None`` when that is not safe: a finite log message or core
    unary entry below ``LOG_TINY`` relative to its row's maximum (its exp would be a false zero or
    lose precision). The kernel graph numbers variables in the core layout (:func:`_core_kernel_graph`);
    ``U`` (max 1 per core variable, core state order) and ``L = exp(M)`` are fresh arrays."""
    cg = st.cg
    M = st.M
    uc = cg.unary_log[st.core_states]
    with np.errstate(invalid="ignore"):
        if uc.size:
            mx = np.maximum.reduceat(uc, st.core_offset[:-1])
            mx = np.where(np.isfinite(mx), mx, 0.0)
            uc = uc - mx[st.core_state_var]
        if np.any((uc < LOG_TINY) & (uc > -np.inf)) or np.any((M < LOG_TINY) & (M > -np.inf)):
            return None
    kg, tmin = _core_kernel_graph(st)
    return kg, tmin, np.exp(uc), np.exp(M)


def _core_kernel_graph(st: MessageState) -> tuple[KernelGraph, np.ndarray]:
    """The :class:`KernelGraph` of the linear kernels and the smallest positive entry of each
    factor's table (cached on ``st``). Variables are numbered in the *core* layout (``edge_var`` =
    core variable of each edge, ``var_off`` = core state offsets, edges per core variable), so the
    per-variable arrays are as small as the core; a group of factors that all have the same table
    (the conceptual map's room-room and property tables) stores it once (``tab_ptr[f]`` is where
    factor ``f``'s table starts; the linear kernels take its size from the cardinalities), so a
    sweep streams a few tables instead of one per factor."""
    kg = kernel_graph(st.cg)
    cached = getattr(st, "_core_graph", None)
    if cached is not None and cached[0] is kg.lin_tab and cached[1] is kg.f_edge_ptr:
        return cached[2], cached[3]
    cg = st.cg
    ecv = np.ascontiguousarray(st.edge_core_var, dtype=np.int64)
    n_core = st.core_offset.shape[0] - 1
    v_ptr = np.zeros(n_core + 1, dtype=np.int64)
    np.cumsum(np.bincount(ecv, minlength=n_core), out=v_ptr[1:])
    v_edges = np.argsort(ecv, kind="stable").astype(np.int64)
    F = cg.factor_ids.shape[0]
    tab_ptr = np.zeros(F + 1, dtype=np.int64)
    tmin = np.ones(F)
    pieces, n = [], 0
    for g in cg.groups:
        flat = g.lin.reshape(g.size, -1)
        if g.size and np.array_equal(flat, np.broadcast_to(flat[0], flat.shape)):
            flat = flat[:1]  # one table for the whole group
        tab_ptr[g.rows] = n + (np.arange(g.size) * flat.shape[1] if flat.shape[0] > 1 else 0)
        pos = np.where(flat > 0.0, flat, np.inf).min(axis=1)
        tmin[g.rows] = np.where(np.isfinite(pos), pos, 1.0)
        pieces.append(flat.ravel())
        n += flat.size
    tab_ptr[F] = n
    lin = np.ascontiguousarray(np.concatenate(pieces)) if pieces else np.zeros(0)
    core = kg._replace(edge_var=ecv, var_off=np.ascontiguousarray(st.core_offset, dtype=np.int64),
                       v_ptr=v_ptr, v_edges=v_edges, tab_ptr=tab_ptr, lin_tab=lin)
    st._core_graph = (kg.lin_tab, kg.f_edge_ptr, core, tmin)
    return core, tmin


def verification_pass(st: MessageState, opts) -> tuple[np.ndarray, float]:
    """One full parallel pass that measures and applies nothing: per-edge message change and its max.
    Beliefs must be current. Raises (via :meth:`_raise_no_support`) on an all-zero message."""
    change, zero = _sweep_parallel(st, opts, None, apply=False)
    raise_no_support(st, zero)
    return change, float(change.max()) if change.size else 0.0


def verification_kernel(st: MessageState, opts, kg: KernelGraph, unary: np.ndarray, M: np.ndarray,
                        factors: np.ndarray):
    """The verification pass restricted to ``factors`` in the compiled kernel, on the flat message
    array ``M`` (beliefs need not be current): the same parallel pass that applies nothing."""
    change, worst, zero_edge = _sequential_kernel.verify_kernel()(
        np.ascontiguousarray(factors, dtype=np.int64), opts.damping, opts.mode == "max", kg, unary, M,
        st.cg.core_is_forest())
    if zero_edge >= 0:
        st.recompute_beliefs()
        raise_no_support(st, int(zero_edge))
    return change, float(worst)


def raise_no_support(st: MessageState, zero_edges: np.ndarray | int) -> None:
    """Stop with a clear error when a new message was all zero (``zero_edges``: bool per edge or
    one edge index, -1 for none)."""
    cg = st.cg
    if isinstance(zero_edges, np.ndarray):
        hit = np.nonzero(zero_edges)[0]
        if hit.size == 0:
            return
        edges = hit
    else:
        if zero_edges < 0:
            return
        edges = np.array([zero_edges])
    names = sorted({cg.names[int(v)] for v in cg.edge_var[edges]})
    fids = sorted({int(f) for f in cg.factor_ids[cg.edge_factor[edges]]})
    st.last_converged = False
    no_support(cg, names, f"the message of factor(s) {fids[:5]} to it is all zero")


def no_support(cg: CompiledGraph, names: list[str], why: str) -> None:
    """Raise the error for variables without support: a proof on a loop-free graph, not on loops."""
    shown = ", ".join(repr(n) for n in names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
    if cg.core_is_forest():
        raise InconsistentEvidenceError(
            f"the evidence has zero probability: no state of variable {shown} is possible ({why}; "
            "the graph has no loop, so belief propagation is exact and this is proof)"
        )
    raise NoSupportError(
        f"BP found no support for variable {shown} ({why}). On a graph with loops this does not "
        "prove the evidence impossible; exact inference decides (method='exact' or 'auto')",
        names,
    )


def check_support(st: MessageState, core_probs: np.ndarray) -> np.ndarray:
    """``core_probs``, or a clear error when some variable's belief is zero in every state."""
    bad = np.isnan(core_probs)
    if bad.any():
        vars_ = np.unique(st.core_state_var[bad])
        names = [st.cg.names[int(v)] for v in st.core_layout_vars[vars_]]
        st.last_converged = False
        no_support(st.cg, names, "the product of its messages is zero in every state")
    return core_probs


def run_queue_kernel(st: MessageState, opts, initial: np.ndarray, deadline: float | None,
                     verified: np.ndarray | None = None, appended: np.ndarray | None = None):
    """Residual-threshold (queue) updates in the compiled kernel, in chunks for the time limit.
    When the queue empties, a verification pass decides: converged if no message of any factor
    would change by ``tol`` or more, else the stale factors are queued again. ``iterations``
    counts factor updates divided by the number of factors (equivalent sweeps).

    ``verified``: bool per core variable, the variables whose unary changed since the last run,
    given when that run ended with every factor verified (all messages within ``tol`` of their
    BP update). A factor none of whose variables had its unary or any incoming message changed
    since then computes exactly the update it computed then, so the pass re-checks only the
    factors touching a variable whose unary or messages changed, and the ``appended`` factors
    (never checked; the others' check stands); without ``verified``, every factor is checked."""
    cg = st.cg
    kg = kernel_graph(cg)
    run_queue = _sequential_kernel.queue_kernel()
    M = np.ascontiguousarray(st.M, dtype=np.float64)
    st.M = M
    unary = np.ascontiguousarray(cg.unary_log, dtype=np.float64)
    F = max(1, int(cg.factor_ids.shape[0]))
    budget = int(opts.max_iter) * F
    done, residual, converged, reason = 0, np.inf, False, "max_iter"
    queue = np.ascontiguousarray(initial, dtype=np.int64)
    chunk = 64 * F
    M_start = M.copy() if verified is not None else None
    # without damping, the linear-domain kernels while they are safe (kept in step with M)
    lin = linear_domain(st) if opts.damping <= 0.0 and _sequential_kernel.available() else None
    relative = cg.core_is_forest()
    while done < budget:
        if lin is not None:
            from semgraph.chaingraph._bp_kernels import residual_queue_linear

            n, emptied, resid, queue, gave_up = residual_queue_linear(
                queue, min(chunk, budget - done), opts.tol, opts.mode == "max", lin[0], lin[1], lin[2], lin[3], M,
                relative)
            zero_edge = -1
            if gave_up:
                lin = None  # the log-domain kernel goes on from M
        else:
            n, emptied, resid, queue, zero_edge = run_queue(
                queue, min(chunk, budget - done), opts.tol, opts.damping, opts.mode == "max", kg, unary, M,
                relative,
            )
        done += int(n)
        residual = float(resid)
        if zero_edge >= 0:
            st.recompute_beliefs()
            raise_no_support(st, int(zero_edge))
        if emptied:
            if M_start is None:
                scope = None
            else:
                moved = verified.copy()
                diff = M != M_start
                if diff.any():
                    moved[st.edge_core_var[np.unique(cg.edge_state_edge[np.nonzero(diff)[0]])]] = True
                scope = _factors_touching(st, moved)
                if appended is not None:
                    scope[appended] = True
                scope = np.nonzero(scope)[0]
            ok = False
            if lin is not None:
                from semgraph.chaingraph._bp_kernels import verify_linear

                factors = np.arange(cg.factor_ids.shape[0]) if scope is None else scope
                change, residual, ok = verify_linear(np.ascontiguousarray(factors, dtype=np.int64),
                                                     opts.mode == "max", lin[0], lin[1], lin[2], lin[3], relative)
                residual = float(residual)
            if not ok and scope is None:
                st.recompute_beliefs()
                change, residual = verification_pass(st, opts)
            elif not ok:
                change, residual = verification_kernel(st, opts, kg, unary, M, scope)
            if residual < opts.tol:
                converged, reason = True, "converged"
                break
            queue = np.ascontiguousarray(np.unique(cg.edge_factor[change >= opts.tol]), dtype=np.int64)
        if deadline is not None and time.perf_counter() > deadline:
            reason = "time_limit"
            break
    if not converged and queue.size and residual < opts.tol:
        residual = opts.tol  # stopped with factors still queued: not settled
    st.M = M  # the caller recomputes the beliefs
    return int(np.ceil(done / F)), residual, converged, reason


def run_sequential_kernel(st: MessageState, opts, deadline: float | None):
    """Sequential sweeps in the compiled kernel, in chunks so the time limit is honoured.
    Converged when one whole sweep (every factor, latest messages) changed no message by ``tol``."""
    cg = st.cg
    kg = kernel_graph(cg)
    sweeps = _sequential_kernel.kernel()
    M = np.ascontiguousarray(st.M, dtype=np.float64)
    st.M = M
    unary = np.ascontiguousarray(cg.unary_log, dtype=np.float64)
    iterations, residual, converged, reason = 0, np.inf, False, "max_iter"
    chunk = 8
    while iterations < opts.max_iter:
        n = min(chunk, opts.max_iter - iterations)
        t0 = time.perf_counter()
        done, diff, conv, zero_edge = sweeps(
            n, opts.tol, opts.damping, opts.mode == "max", opts.seed + iterations, kg, unary, M,
            cg.core_is_forest(),
        )
        iterations += int(done)
        if zero_edge >= 0:
            st.recompute_beliefs()
            raise_no_support(st, int(zero_edge))
        residual = float(diff)
        if conv:
            st.recompute_beliefs()
            change, residual = verification_pass(st, opts)
            if residual < opts.tol:
                converged, reason = True, "converged"
                break
        if deadline is not None and time.perf_counter() > deadline:
            reason = "time_limit"
            break
        # aim at chunks of ~50 ms between time-limit checks
        spent = time.perf_counter() - t0
        chunk = int(min(4096, max(1, chunk * (2 if spent < 0.05 else 0.5))))
    st.M = M  # the caller recomputes the beliefs
    return iterations, residual, converged, reason
