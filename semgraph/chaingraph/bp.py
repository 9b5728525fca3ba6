"""Vectorised loopy belief propagation (sum-product and max-product) on compiled factor graphs.

Numerics
--------
Messages factor -> variable are kept as **log** vectors normalised to a maximum of 0, so long chains,
high-degree variables and hundreds of states never underflow. A factor update exponentiates its
incoming variable -> factor messages after subtracting their maximum (values in ``[0, 1]``),
contracts them with the factor's table scaled to a maximum of 1, and takes the log again; zero table
entries and clamped states stay exact zeros (``-inf`` in the log domain). Variable beliefs are sums
of log messages; the exclusion of a factor's own message from its variable -> factor message is done
with separate *finite part* and *zero count* sums, so a ``-inf`` never meets a ``-inf`` and no NaN
can arise.

Schedules
---------
``parallel``   flooding: all messages from the previous sweep's messages.
``sequential`` factors updated one at a time from the latest messages, in a fresh random order
               each sweep (seeded), like libDAI's SEQRND; a compiled loop
               (:mod:`semgraph.chaingraph.sequential_kernel`, numba).
``residual``   asynchronous residual-threshold BP (in the spirit of Elidan et al., 2006): factors wait
               in a queue; an update that changes a message by more than ``tol`` queues the other
               factors of that variable; when the queue empties a verification pass decides
               (compiled kernel).
               A warm-started ``parallel`` run after a *local* change (evidence or tables of a few
               variables) uses the same queue, so the update spreads only as far as it matters.

Convergence: "converged" means a *full pass* over every factor changed no factor -> variable
message by ``tol`` or more -- a flooding sweep over all factors, a whole sequential sweep, or (after
frontier sweeps or residual-queue updates, which skip factors) a vectorised verification pass that
measures without applying. On loop-free graphs the change is relative (log entries, floored at
e^-700), so tiny entries count; on loopy graphs it is the change of the messages scaled to max 1.
Zero-probability claims: an all-zero message or belief raises
:class:`~semgraph.chaingraph.result.NoSupportError` on loopy graphs (not a proof) and
:class:`~semgraph.chaingraph.result.InconsistentEvidenceError` only on loop-free ones (BP is exact).
A run that stops on ``max_iter`` or ``time_limit`` returns ``converged=False`` and warns with
:class:`~semgraph.chaingraph.result.NonConvergenceWarning`.

Warm start: a :class:`BeliefPropagation` object keeps its messages; after evidence or tables change
it resumes from them, and after variables or factors are added/removed the messages of edges that
still exist are carried over.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np

from semgraph.chaingraph.bp_results import (  # noqa: F401 - re-exported for callers of the former module
    FlatAssignment,
    FlatMarginals,
    _safe_log_any,
    _support_status,
    assemble_result,
)
from semgraph.chaingraph.bp_schedules import (
    check_support,
    run_parallel,
    run_queue_kernel,
    run_sequential_kernel,
)
from semgraph.chaingraph.bp_state import (
    MessageState,
    _factors_touching,
    carry_messages,
    extended_state,
    factor_marginal_messages,
)
from semgraph.chaingraph.bp_updates import LOG_FLOOR, _sweep_parallel  # noqa: F401 - re-exported
from semgraph.chaingraph.compiled import CompiledGraph, compile_graph
from semgraph.chaingraph.factor import FactorError
from semgraph.chaingraph.factor_graph import FactorGraph
from semgraph.chaingraph.incremental import extend_compiled
from semgraph.chaingraph.result import InferenceResult, NonConvergenceWarning, SupportWarning

#: the former private name of the message state
_State = MessageState
SCHEDULES = ("parallel", "sequential", "residual")
MODES = ("sum", "max")


@dataclass
class BPOptions:
    """Settings of a BP run (see :func:`loopy_bp`)."""

    mode: str = "sum"
    schedule: str = "parallel"
    damping: float = 0.0
    tol: float = 1e-9
    max_iter: int = 10000
    time_limit: float | None = None
    seed: int = 0
    frontier: bool = True
    frontier_eps: float | None = None

    def validate(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.schedule not in SCHEDULES:
            raise ValueError(f"schedule must be one of {SCHEDULES}, got {self.schedule!r}")
        if not 0.0 <= self.damping < 1.0:
            raise ValueError(f"damping must be in [0, 1), got {self.damping}")
        if not self.tol > 0:
            raise ValueError(f"tol must be > 0, got {self.tol}")
        if int(self.max_iter) < 1:
            raise ValueError(f"max_iter must be >= 1, got {self.max_iter}")
        if self.time_limit is not None and not self.time_limit > 0:
            raise ValueError(f"time_limit must be > 0 seconds, got {self.time_limit}")
        if self.frontier_eps is not None and not self.frontier_eps >= 0:
            raise ValueError(f"frontier_eps must be >= 0, got {self.frontier_eps}")


#: Cold starts of :meth:`BeliefPropagation.reset`.
RESET_STARTS = ("uniform", "factor_marginals")
#: The cold start of a new engine and of :meth:`BeliefPropagation.reset` on a graph with loops: libDAI's
#: (every factor's first message is its table marginal, before any unary potential takes part).  On the
#: 83 UAI 2014 instances (sequential schedule, seed 0, measured 2026-12-24) it reached another fixed
#: point than uniform messages on 8, closer to the exact marginals on 6 (ObjectDetection_18/20/40/46/48/50:
#: e.g. 0.80 -> 0.035 off) and farther on 2 (ObjectDetection_70/72), and where libDAI's error is recorded
#: it is now libDAI's.  On a forest every start ends at the same exact answer and uniform messages
#: converge in fewer sweeps (conceptual map, 1 000 rooms: 54 vs 63), so forests start uniform.
DEFAULT_START = "factor_marginals"


def _cold_messages(cg: CompiledGraph, mode: str, start: str | None = None) -> np.ndarray | None:
    """Initial messages of a cold start (None: uniform); ``start`` None: :data:`DEFAULT_START` on a
    graph with loops, uniform on a forest."""
    if start is None:
        start = "uniform" if cg.core_is_forest() else DEFAULT_START
    return factor_marginal_messages(cg, mode) if start == "factor_marginals" else None


class BeliefPropagation:
    """Loopy BP engine bound to a :class:`FactorGraph`, keeping messages between runs (warm start).

    >>> graph = FactorGraph()
    >>> place = graph.add_variable("place3.shape", ["square", "elongated", "round"])
    >>> room = graph.add_variable("room3", ["office", "corridor"])
    >>> fid = graph.add_factor([room, place], [[0.6, 0.3, 0.1], [0.1, 0.8, 0.1]])
    >>> bp = BeliefPropagation(graph)
    >>> r1 = bp.run()                              # cold start
    >>> graph.set_likelihood("place3.shape", [.7, .2, .1])
    >>> r2 = bp.run()                              # warm start from r1's messages (bp.state)
    >>> [round(float(p), 3) for p in r2.marginals["room3"]]  # (.6*.7+.3*.2+.1*.1) : (.1*.7+.8*.2+.1*.1)
    [0.671, 0.329]
    """

    def __init__(self, graph: FactorGraph, *, leaf_compilation: bool = True, **options):
        self.graph = graph
        self.leaf_compilation = leaf_compilation
        self.options = BPOptions(**options)
        self.options.validate()
        self.compiled: CompiledGraph | None = None
        self._state: MessageState | None = None
        self._edge_keys: np.ndarray | None = None
        self.compile_seconds = 0.0
        #: how many structure changes were applied by extending the compiled arrays (no recompilation)
        self.incremental_compiles = 0

    def _ensure_compiled(self, mode: str = "sum") -> None:
        g = self.graph
        if (
            self.compiled is not None
            and self.compiled.structure_version == g.structure_version
            and (self.compiled.leaf_mode == mode or not self.compiled.leaves)
        ):
            self.compiled.refresh_evidence(g)
            return
        t0 = time.perf_counter()
        old, st = self.compiled, self._state
        cg = None
        if old is not None and st is not None and old.leaf_mode == mode:
            cg = extend_compiled(old, g, leaf_compilation=self.leaf_compilation)
        if cg is not None:
            # appended edges start from uniform messages; the factors they belong to are queued
            self.compiled, self._state = cg, extended_state(st, old, cg)
            self.incremental_compiles += 1
        else:
            cg = compile_graph(g, leaf_compilation=self.leaf_compilation, mode=mode)
            if st is not None and old is not None:
                messages = carry_messages(old, st.M, cg)
            else:  # a cold start
                messages = _cold_messages(cg, mode)
            self.compiled, self._state = cg, MessageState(cg, messages)
        self.compile_seconds = time.perf_counter() - t0

    def reset(self, start: str | None = None) -> None:
        """Forget the messages: the next run is a cold start from ``start`` (:data:`RESET_STARTS`) --
        ``"factor_marginals"``: each factor's table summed over its other variables, i.e. the first
        flooding sweep without the unary potentials (libDAI's start, see
        :func:`~semgraph.chaingraph.bp_state.factor_marginal_messages`), or ``"uniform"`` messages;
        None (default): :data:`DEFAULT_START` on a graph with loops, uniform on a forest."""
        if start is not None and start not in RESET_STARTS:
            raise ValueError(f"start must be one of {RESET_STARTS}, got {start!r}")
        self._ensure_compiled(self.options.mode if self.compiled is None else self.compiled.leaf_mode)
        self._state = MessageState(self.compiled, _cold_messages(self.compiled, self.compiled.leaf_mode, start))

    def run(self, **overrides) -> InferenceResult:
        """Run BP to convergence (or a limit) from the current messages; see :class:`BPOptions`."""
        opts = BPOptions(**{**self.options.__dict__, **overrides})
        opts.validate()
        t_start = time.perf_counter()
        self._ensure_compiled(opts.mode)
        cg, st = self.compiled, self._state
        u_core = cg.unary_log[st.core_states]
        if cg.tables_changed:
            cg.tables_changed = False
            st.u_core_seen = None  # a BP factor changed: every factor may send new messages
        if not st.last_converged:
            st.u_core_seen = None  # the last run did not converge: everything may still change
        changed_vars = None
        if st.u_core_seen is not None and st.u_core_seen.shape == u_core.shape:
            with np.errstate(invalid="ignore"):
                changed_states = ~((u_core == st.u_core_seen) | (np.abs(u_core - st.u_core_seen) < 1e-300))
            changed_vars = np.zeros(st.core_offset.shape[0] - 1, dtype=bool)
            changed_vars[st.core_state_var[changed_states]] = True
            active = _factors_touching(st, changed_vars)
            if st.pending is not None:
                active[st.pending] = True  # factors appended since the last run
        else:
            active = None  # cold start or new structure: update everything
        eps = opts.tol * 0.1 if opts.frontier_eps is None else opts.frontier_eps
        deadline = None if opts.time_limit is None else t_start + opts.time_limit
        iterations, residual, converged = 0, 0.0, False
        stop_reason = "max_iter"
        local = (opts.schedule == "parallel" and opts.frontier and active is not None
                 and active.sum() <= 0.5 * cg.factor_ids.shape[0])
        if opts.schedule == "parallel" and not local:
            st.recompute_beliefs()  # evidence may have changed the unary part (the kernels read M only)
        refresh = None  # core variables whose belief sums need recomputing after a warm run (None: all)
        if not cg.groups:
            converged, stop_reason = True, "no loops: nothing to iterate"
        elif (active is not None and not active.any() and opts.schedule != "sequential"
              and st.last_check == (opts.mode, opts.damping, opts.tol)):
            # nothing changed since a run that converged, verified with these options
            converged, stop_reason = True, "converged (nothing changed since the last run)"
            residual = st.last_residual
            refresh = np.zeros(0, dtype=np.int64)
        elif opts.schedule == "residual" or local:
            # residual-threshold updates; a warm start after a local change uses the same queue, so
            # the update spreads only as far as messages keep changing (same fixed point as flooding)
            initial = np.arange(cg.factor_ids.shape[0]) if active is None else np.nonzero(active)[0]
            # after a converged run, only factors whose inputs change need re-verifying; appended
            # factors (never verified) are in the initial queue and touch changed variables
            verified = None
            if (active is not None and changed_vars is not None
                    and st.last_check == (opts.mode, opts.damping, opts.tol)):
                verified = changed_vars
            M_before = st.M.copy() if changed_vars is not None else None
            iterations, residual, converged, stop_reason = run_queue_kernel(
                st, opts, initial, deadline, verified, st.pending)
            if M_before is not None:  # the variables whose unary or incoming messages changed
                touched = changed_vars.copy()
                touched[st.core_state_var[st.es[np.flatnonzero(st.M != M_before)]]] = True
                refresh = np.flatnonzero(touched)
            if converged and local:
                stop_reason = "converged (residual queue, warm start)"
        elif opts.schedule == "sequential":
            iterations, residual, converged, stop_reason = run_sequential_kernel(st, opts, deadline)
        else:
            iterations, residual, converged, stop_reason = run_parallel(
                st, opts, active if opts.frontier else None, eps, deadline)
        if refresh is None:
            st.recompute_beliefs()  # exact sums (the frontier updates them incrementally)
        elif refresh.size:
            st.refresh_beliefs(refresh)  # the same sums, on the variables that changed only
        st.u_core_seen = u_core
        st.pending = None
        st.last_converged = converged
        # the options of the full check that proved convergence (an incremental check reuses it)
        st.last_check = (opts.mode, opts.damping, opts.tol) if converged else None
        st.last_residual = residual
        probs = check_support(st, st.core_probabilities())
        result = assemble_result(st, opts, iterations, residual, converged, stop_reason, probs, self.compile_seconds)
        result.set_state_names(self.graph.variables_by_name)
        support = _support_status(cg, st, probs)
        result.details["support"] = support
        # whether BP ran on a graph with loops (its answer is then an approximation, even converged)
        result.details["loopy"] = not cg.core_is_forest()
        if support == "unverified":
            result.log_z = float("nan")
            warnings.warn(
                "BP finished, but the model has zero entries and BP's decoding is an impossible "
                "assignment: the model with its evidence may have zero probability (exact inference "
                "decides); log Z is not reported",
                SupportWarning,
                stacklevel=2,
            )
        result.seconds = time.perf_counter() - t_start
        if not converged:
            warnings.warn(
                f"loopy BP did not converge: stopped on {stop_reason} after {iterations} iterations "
                f"with message change {residual:.3g} >= tol {opts.tol:g} ({opts.schedule} schedule)",
                NonConvergenceWarning,
                stacklevel=2,
            )
        return result

    def message(self, factor_id: int, variable: str) -> np.ndarray:
        """The current factor -> variable message (normalised to sum 1) of the last run.

        For a leaf-compiled factor, the (exact) message of the summed-out leaf to its anchor; for a
        unary factor, its normalised table. Useful to explain how much one source of evidence moves
        a variable's belief (:meth:`semgraph.conceptual.ConceptualMap.explain`).
        """
        if self.compiled is None or self._state is None:
            raise FactorError("message(): run the engine first")
        cg = self.compiled
        if cg.structure_version != self.graph.structure_version:
            raise FactorError("message(): the graph changed since the last run; run the engine again")
        f = self.graph.factor(factor_id)
        if variable not in f.variable_names:
            raise FactorError(f"factor {factor_id} does not contain variable {variable!r}")
        v = cg.var_index[variable]
        log_msg = None
        if len(f.scope) == 1:
            log_msg = _safe_log_any(f.table)
        else:
            loc = cg.factor_location(factor_id)
            kind, gi, r = loc
            if kind == "leaf":
                lg = cg.leaves[gi]
                if lg.anchor_var[r] != v:
                    raise FactorError(f"variable {variable!r} is the summed-out leaf of factor {factor_id}; "
                                      "ask for the message to its anchor")
                log_msg = cg.leaf_message_log[gi][r]
            else:
                g = cg.groups[gi]
                pos = [int(g.var_idx[i][r]) for i in range(g.arity)].index(v)
                log_msg = self._state.M[g.edge_idx[pos][r]]
        p = np.exp(log_msg - np.max(log_msg))
        return p / p.sum()

    @property
    def messages(self) -> np.ndarray | None:
        """Current flat log messages factor -> variable (see :mod:`semgraph.chaingraph.compiled`)."""
        return None if self._state is None else self._state.M

    @property
    def state(self) -> MessageState | None:
        """The warm-start state (messages and what the last run proved); ``None`` before the first run."""
        return self._state

    def restore(self, state: MessageState) -> None:
        """Make ``state`` -- the :attr:`state` object of an earlier run of this engine, kept across a
        :meth:`reset` (which starts a new one) -- the current state again."""
        if state.cg is not self.compiled:
            raise FactorError("restore: the state belongs to another compiled graph (the graph changed since)")
        self._state = state


def loopy_bp(graph: FactorGraph, *, leaf_compilation: bool = True, init: BeliefPropagation | None = None,
             **options) -> InferenceResult:
    """One-shot loopy BP on ``graph``. Options: ``mode`` ("sum" | "max"), ``schedule``
    ("parallel" | "sequential" | "residual"), ``damping`` in [0, 1), ``tol`` (max belief change),
    ``max_iter``, ``time_limit`` (seconds), ``seed``, ``frontier``.

    Pass ``init=`` a :class:`BeliefPropagation` engine to warm-start from its messages.
    """
    if not isinstance(graph, FactorGraph):
        raise FactorError(f"loopy_bp expects a FactorGraph, got {type(graph).__name__}")
    engine = init if init is not None else BeliefPropagation(graph, leaf_compilation=leaf_compilation)
    if engine.graph is not graph:
        raise FactorError("the warm-start engine is bound to a different factor graph")
    return engine.run(**options)
