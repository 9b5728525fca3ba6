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

import itertools
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from semgraph.chaingraph import sequential_kernel as _sequential_kernel
from semgraph.chaingraph.compiled import (
    UNDERFLOW_LOG,
    CompiledGraph,
    FactorGroup,
    compile_graph,
    log_contract,
    log_min_positive,
    row_max,
    row_min_finite,
)
from semgraph.chaingraph.factor import FactorError
from semgraph.chaingraph.factor_graph import FactorGraph
from semgraph.chaingraph.incremental import extend_compiled
from semgraph.chaingraph.result import (
    InconsistentEvidenceError,
    InferenceResult,
    NonConvergenceWarning,
    NoSupportError,
    SupportWarning,
)

NEG_INF = -np.inf
#: Log messages (normalised to max 0) are compared above this floor: an entry below e^-700 of its
#: message's maximum counts as zero when measuring a change (same constant as the compiled kernel).
LOG_FLOOR = -700.0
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


# ---------------------------------------------------------------------------- results containers
class FlatMarginals(Mapping):
    """Read-only mapping ``variable name -> marginal`` backed by one flat array (views, no copies).

    The flat array may be given as a zero-argument callable, built on first need; marginals of
    *core* variables (``core`` = (core probabilities, core offsets, full -> core index)) are served
    without building it, which keeps warm-started incremental updates cheap.
    """

    __slots__ = ("_flat", "_offset", "_index", "_core", "_n")

    def __init__(self, flat, offset: np.ndarray, index: dict[str, int], core=None):
        self._flat, self._offset, self._index, self._core = flat, offset, index, core
        # the index may be shared with later (extended) compilations: only its first _n names are ours
        self._n = int(offset.shape[0]) - 1

    def _position(self, name: str) -> int:
        i = self._index[name]
        if i >= self._n:
            raise KeyError(name)
        return i

    def indices(self, names) -> np.ndarray:
        """Positions of ``names`` (for :meth:`stack`, when the same variables are stacked often)."""
        return np.fromiter((self._position(n) for n in names), dtype=np.int64, count=len(names))

    def __getitem__(self, name: str) -> np.ndarray:
        i = self._position(name)
        if self._core is not None and callable(self._flat):
            probs, off, pos = self._core
            c = pos[i]
            if c >= 0:
                return probs[off[c]:off[c + 1]]
        flat = self.flat
        return flat[self._offset[i]:self._offset[i + 1]]

    def __iter__(self):
        return itertools.islice(iter(self._index), self._n)

    def __len__(self) -> int:
        return self._n

    def stack(self, names) -> np.ndarray:
        """Marginals of variables with one common cardinality ``c``, stacked as ``(len(names), c)``
        (a copy); ``names`` may also be an integer array from :meth:`indices`. Core variables are
        served without building the full flat array."""
        idx = names if isinstance(names, np.ndarray) and names.dtype.kind == "i" else self.indices(names)
        if idx.size == 0:
            return np.zeros((0, 0))
        if self._core is not None and callable(self._flat):
            probs, off, pos = self._core
            c = pos[idx]
            if np.all(c >= 0):
                lo = off[c]
                width = off[c + 1] - lo
                if np.any(width != width[0]):
                    raise ValueError("stack(): the variables have different numbers of states")
                return probs[lo[:, None] + np.arange(int(width[0]))[None, :]]
        flat = self.flat
        lo = self._offset[idx]
        width = self._offset[idx + 1] - lo
        if np.any(width != width[0]):
            raise ValueError("stack(): the variables have different numbers of states")
        return flat[lo[:, None] + np.arange(int(width[0]))[None, :]]

    @property
    def flat(self) -> np.ndarray:
        """All marginals concatenated in variable order."""
        if callable(self._flat):
            self._flat = self._flat()
        return self._flat


class FlatAssignment(Mapping):
    """Read-only mapping ``variable name -> state index`` backed by one integer array (which may be
    given as a zero-argument callable, evaluated on first access)."""

    __slots__ = ("_states", "_index", "_n")

    def __init__(self, states, index: dict[str, int], n: int | None = None):
        self._states, self._index = states, index
        self._n = len(index) if n is None else int(n)  # as FlatMarginals: the first n names

    def __getitem__(self, name: str) -> int:
        i = self._index[name]
        if i >= self._n:
            raise KeyError(name)
        if callable(self._states):
            self._states = self._states()
        return int(self._states[i])

    def __iter__(self):
        return itertools.islice(iter(self._index), self._n)

    def __len__(self) -> int:
        return self._n


# ---------------------------------------------------------------------------- kernel pieces
def _split(x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(finite part with -inf replaced by 0, -inf indicator as float or None when there is none)."""
    neg = np.isneginf(x)
    if not neg.any():
        return x, None
    return np.where(neg, 0.0, x), neg.astype(np.float64)


class _State:
    """Messages and belief accumulators of one compiled graph.

    Belief arrays cover only the *core* variable states (variables with at least one BP edge);
    variables without BP edges (leaves, unary-only variables) have their unary as belief.
    ``es`` maps each edge-state entry to its core variable-state entry.
    """

    def __init__(self, cg: CompiledGraph, messages: np.ndarray | None = None):
        self.cg = cg
        self.M = np.zeros(cg.n_edge_states) if messages is None else messages
        core = cg.core_layout()
        self.core_states = core.states  # indices into the full variable-state array
        self.core_layout_vars = core.vars  # full variable index of each core variable
        self.es = core.edge_state_core  # (n_edge_states,)
        self.core_offset = core.offset
        self.core_state_var = core.state_var
        self.edge_core_var = core.edge_core_var
        self.u_core_seen: np.ndarray | None = None  # unary (core) at the end of the last run
        self.pending: np.ndarray | None = None  # BP factors appended since the last run (to update)
        self.recompute_beliefs()

    def recompute_beliefs(self) -> None:
        cg = self.cg
        u_fin, u_zero = _split(cg.unary_log[self.core_states])
        m_fin, m_zero = _split(self.M)
        es = self.es
        n = self.core_states.shape[0]
        self.B_fin = u_fin + np.bincount(es, weights=m_fin, minlength=n) if es.size else u_fin.copy()
        if u_zero is None and m_zero is None:
            self.B_zero = None
        else:
            z = np.zeros(n) if u_zero is None else u_zero.copy()
            if m_zero is not None:
                z += np.bincount(es, weights=m_zero, minlength=n)
            self.B_zero = z
        self.M_fin, self.M_zero = m_fin, m_zero

    def core_log_beliefs(self) -> np.ndarray:
        if self.B_zero is None:
            return self.B_fin
        return np.where(self.B_zero > 0.5, NEG_INF, self.B_fin)

    def log_beliefs(self) -> np.ndarray:
        """Full flat log beliefs (all variables)."""
        out = self.cg.unary_log.copy()
        out[self.core_states] = self.core_log_beliefs()
        return out

    def core_probabilities(self) -> np.ndarray:
        return _segment_probabilities(self.core_log_beliefs(), self.core_offset, self.core_state_var)

    def var_to_factor(self, idx: np.ndarray) -> np.ndarray:
        """Log variable -> factor messages at edge-state indices ``idx`` (any shape)."""
        vs = self.es[idx]
        out = self.B_fin[vs] - self.M_fin[idx]
        if self.B_zero is not None:
            z = self.B_zero[vs]
            if self.M_zero is not None:
                z = z - self.M_zero[idx]
            out = np.where(z > 0.5, NEG_INF, out)
        return out


def _exp_scaled(n: np.ndarray) -> np.ndarray:
    """exp(n - max over the last axis) with all -inf rows mapped to zeros."""
    mx = n.max(axis=-1, keepdims=True)
    if not np.all(np.isfinite(mx)):
        mx = np.where(np.isfinite(mx), mx, 0.0)
    return np.exp(n - mx)


def _factor_messages(lin: np.ndarray, ex: list[np.ndarray], mode: str) -> list[np.ndarray]:
    """New factor -> variable messages (linear, unnormalised) for a stack of factors.

    ``lin`` is ``(K, c_0, ..., c_{n-1})``; ``ex[i]`` is ``(K, c_i)``, the exponentiated incoming
    variable -> factor messages. Returns ``out[i]`` of shape ``(K, c_i)``.
    """
    n = len(ex)
    if n == 2:
        if mode == "sum":
            m0 = np.matmul(lin, ex[1][:, :, None])[:, :, 0]
            m1 = np.matmul(ex[0][:, None, :], lin)[:, 0, :]
        else:
            m0 = (lin * ex[1][:, None, :]).max(axis=2)
            m1 = (lin * ex[0][:, :, None]).max(axis=1)
        return [m0, m1]
    K = lin.shape[0]
    out = []
    if mode == "sum":
        for i in range(n):
            operands: list = [lin, [26] + list(range(n))]
            for j in range(n):
                if j != i:
                    operands += [ex[j], [26, j]]
            operands.append([26, i])
            out.append(np.einsum(*operands, optimize=n > 3))
        return out
    for i in range(n):
        prod = lin
        for j in range(n):
            if j != i:
                shape = [K] + [1] * n
                shape[j + 1] = ex[j].shape[1]
                prod = prod * ex[j].reshape(shape)
        axes = tuple(a + 1 for a in range(n) if a != i)
        out.append(prod.max(axis=axes))
    return out


def _group_update(state: _State, g: FactorGroup, rows: np.ndarray | None, mode: str, with_linear: bool = False):
    """Compute new log messages of group ``g`` (all rows or a subset), normalised to a maximum of 0
    (rows that are all ``-inf`` -- no support -- stay all ``-inf``). With ``with_linear`` also returns
    the same messages in the linear domain (max 1): ``(idx, logs, lins)``.

    The contraction runs in the linear domain on inputs scaled to max 1; rows whose products could
    underflow (smallest positive table entry times smallest positive inputs below ``e^-600``) and
    that have an output entry below ``e^-600`` are recomputed exactly in the log domain, so a
    tiny-but-positive entry never becomes a false zero.
    """
    idx = g.edge_idx if rows is None else [ix[rows] for ix in g.edge_idx]
    lin = g.lin if rows is None else g.lin[rows]
    n_in = [state.var_to_factor(ix) for ix in idx]
    scaled = [n - row_max(n) for n in n_in]
    msgs = _factor_messages(lin, [np.exp(x) for x in scaled], mode)
    lins = []
    for m in msgs:
        mx = m.max(axis=1, keepdims=True)
        lins.append(m / np.where(mx > 0, mx, 1.0))
    with np.errstate(divide="ignore"):
        logs = [np.log(m) for m in lins]
    # cheap global bound first: can any product of this group fall below e^-600 at all?
    tmin = g.log_tmin if rows is None else g.log_tmin[rows]
    bound = float(tmin.min()) if tmin.size else 0.0
    for x in scaled:
        xm = float(x.min()) if x.size else 0.0
        bound += xm if xm > -np.inf else float(row_min_finite(x).min())
    if bound < UNDERFLOW_LOG:
        low = tmin.copy()
        for x in scaled:
            low += row_min_finite(x)
        risky = low < UNDERFLOW_LOG
        if risky.any():
            # products could underflow: only rows with a (near-)zero output entry can have lost anything
            tiny = np.zeros_like(risky)
            for m in logs:
                tiny |= m.min(axis=1) < UNDERFLOW_LOG
            risky &= tiny
        risky = np.nonzero(risky)[0]
        if risky.size:
            llog = g.log_lin[risky] if rows is None else g.log_lin[rows[risky]]
            sub = [x[risky] for x in scaled]
            for i in range(len(logs)):
                exact = log_contract(llog, sub, i, mode)
                exact = exact - row_max(exact)
                logs[i][risky] = exact
                lins[i][risky] = np.exp(exact)
    if with_linear:
        return idx, logs, lins
    return idx, logs


def _message_change(new: np.ndarray, old: np.ndarray, relative: bool, new_linear: np.ndarray | None = None) -> np.ndarray:
    """``(K,)`` change of each (max-0 normalised) log message row. ``relative``: max |new - old| of the
    log entries floored at :data:`LOG_FLOOR`, so tiny entries count as much as large ones (used on
    loop-free graphs, where BP is exact and settles in a few sweeps); otherwise max |new - old| of the
    entries scaled to max 1 (libDAI's measure: on loops, message tails far below the maximum may
    converge slowly and do not matter to tol)."""
    if relative:
        return np.abs(np.maximum(new, LOG_FLOOR) - np.maximum(old, LOG_FLOOR)).max(axis=1)
    return np.abs((np.exp(new) if new_linear is None else new_linear) - np.exp(old)).max(axis=1)


def _segment_probabilities(logb: np.ndarray, offset: np.ndarray, state_var: np.ndarray) -> np.ndarray:
    """Normalise flat log beliefs per variable segment (``offset`` has one entry per variable + 1)."""
    if logb.size == 0:
        return logb
    starts = offset[:-1]
    mx = np.maximum.reduceat(logb, starts)
    mx = np.where(np.isfinite(mx), mx, 0.0)
    p = np.exp(logb - mx[state_var])
    s = np.add.reduceat(p, starts)
    return p / s[state_var]


def _var_probabilities(cg: CompiledGraph, logb: np.ndarray) -> np.ndarray:
    """Normalised per-variable probabilities from flat log beliefs over all variables."""
    return _segment_probabilities(logb, cg.var_offset, cg.state_var)


def _damp(new: np.ndarray, old: np.ndarray, damping: float) -> np.ndarray:
    """Damped log messages ``(K, c)``: ``(1 - d) new + d old`` in the log domain, renormalised to max 0
    (a state that is zero in only one of the two gets the linear mix of the two)."""
    if damping <= 0.0:
        return new
    with np.errstate(invalid="ignore"):
        out = (1.0 - damping) * new + damping * old
    one = np.isneginf(new) ^ np.isneginf(old)
    if one.any():
        out = np.where(one, np.where(np.isneginf(new), old + np.log(damping), new + np.log1p(-damping)), out)
    return out - row_max(out)


# ---------------------------------------------------------------------------- schedules
def _sweep_parallel(state: _State, opts: BPOptions, active: np.ndarray | None = None,
                    apply: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """One flooding sweep: new messages of all BP factors (or, with ``active`` -- bool per BP factor --
    only those) from the same old messages. Returns ``(edge change, zero edges)``: per edge the change
    of its message (0 for edges not updated; see :func:`_message_change`) and a bool per edge marking
    all-zero new messages. ``apply=False`` only measures (a verification pass): the state is left as
    it was. With ``active`` the belief sums are updated incrementally."""
    cg = state.cg
    E = cg.num_edges
    relative = cg.core_is_forest()
    change = np.zeros(E)
    zero = np.zeros(E, dtype=bool)
    full = active is None
    M_new = np.empty_like(state.M) if (full and apply) else None
    ixs, news = [], []
    for g in cg.groups:
        if full:
            rows = None
        else:
            rows = np.nonzero(active[g.rows])[0]
            if rows.size == 0:
                continue
            if rows.size == g.size:
                rows = None
        idx, msgs, lins = _group_update(state, g, rows, opts.mode, with_linear=True)
        for i, (ix, m) in enumerate(zip(idx, msgs)):
            old = state.M[ix]
            new_linear = lins[i] if opts.damping <= 0.0 else None
            m = _damp(m, old, opts.damping)
            edges = g.edges[i] if rows is None else g.edges[i][rows]
            z = np.isneginf(m[:, 0])
            if z.any():
                z &= np.isneginf(m).all(axis=1)
                if z.any():
                    zero[edges[z]] = True
                    m = np.where(z[:, None], old, m)  # keep the old message; the caller stops
                    new_linear = None
            change[edges] = _message_change(m, old, relative, new_linear)
            if not apply:
                continue
            if M_new is not None:
                M_new[ix] = m
            else:
                ixs.append(ix.ravel())
                news.append(m.ravel())
    if apply:
        if M_new is not None:
            state.M = M_new
            state.recompute_beliefs()
        elif ixs:
            _apply_messages(state, np.concatenate(ixs), np.concatenate(news))
    return change, zero


def _apply_messages(state: _State, ix: np.ndarray, new: np.ndarray) -> None:
    """Set messages at distinct edge-state indices ``ix`` to ``new`` and update the belief sums
    incrementally (several indices may share a variable state)."""
    n = state.B_fin.shape[0]
    vs = state.es[ix]
    new_neg = np.isneginf(new)
    if not new_neg.any() and state.M_zero is None:
        state.B_fin += np.bincount(vs, weights=new - state.M[ix], minlength=n)
        state.M[ix] = new
        return
    if state.M_fin is state.M:
        state.M_fin = state.M.copy()
    if state.M_zero is None:
        state.M_zero = np.zeros(state.M.shape[0])
    if state.B_zero is None:
        state.B_zero = np.zeros(n)
    new_fin = np.where(new_neg, 0.0, new)
    nz = new_neg.astype(np.float64)
    state.B_fin += np.bincount(vs, weights=new_fin - state.M_fin[ix], minlength=n)
    state.B_zero += np.bincount(vs, weights=nz - state.M_zero[ix], minlength=n)
    state.M[ix] = new
    state.M_fin[ix] = new_fin
    state.M_zero[ix] = nz


def _factors_touching(state: _State, changed_core_vars: np.ndarray) -> np.ndarray:
    """Bool per BP factor: does the factor contain one of the changed (core) variables?"""
    F = state.cg.factor_ids.shape[0]
    active = np.zeros(F, dtype=bool)
    active[state.cg.edge_factor[changed_core_vars[state.edge_core_var]]] = True
    return active


# ---------------------------------------------------------------------------- results
def _leaf_log_cavities(cg: CompiledGraph, logb: np.ndarray) -> list[np.ndarray]:
    """Per leaf group, the log cavity ``(K, c_anchor)`` of each anchor w.r.t. its leaf factor (the
    anchor's belief divided by the leaf's message, -inf where the message is 0), scaled to max 0."""
    out = []
    for lg, msg in zip(cg.leaves, cg.leaf_message_log):
        ca = lg.signature[0]
        idx = cg.var_offset[lg.anchor_var][:, None] + np.arange(ca)[None, :]
        b = logb[idx]
        with np.errstate(invalid="ignore"):
            cav = np.where(np.isneginf(msg), NEG_INF, b - msg)
        cav = np.where(np.isnan(cav), NEG_INF, cav)
        out.append(cav - row_max(cav))
    return out


def _leaf_recovery(cg: CompiledGraph, logb: np.ndarray, mode: str) -> list[np.ndarray]:
    """Exact log marginals of leaf variables, written into ``logb`` in place (anchor beliefs must
    already be final). Returns the (linear, max-1) cavities for :func:`_leaf_beliefs`. Rows whose
    products could underflow are computed in the log domain."""
    cavities = []
    for lg, lu, lc in zip(cg.leaves, cg.leaf_unary_log, _leaf_log_cavities(cg, logb)):
        cx = lg.signature[1]
        ec = np.exp(lc)
        cavities.append(ec)
        if mode == "sum":
            q = np.matmul(ec[:, None, :], lg.lin)[:, 0, :]
        else:
            q = (lg.lin * ec[:, :, None]).max(axis=1)
        with np.errstate(divide="ignore"):
            qlog = np.log(q)
        risky = np.nonzero(log_min_positive(lg.lin) + row_min_finite(lc) < UNDERFLOW_LOG)[0]
        if risky.size:
            with np.errstate(divide="ignore"):
                qlog[risky] = log_contract(np.log(lg.lin[risky]), [lc[risky], None], 1, mode)
        leaf_idx = cg.var_offset[lg.leaf_var][:, None] + np.arange(cx)[None, :]
        logb[leaf_idx] = qlog + lu
    return cavities


def _leaf_beliefs(cg: CompiledGraph, cavities: list[np.ndarray]) -> list[np.ndarray]:
    """Normalised beliefs ``(K, c_anchor, c_leaf)`` of the leaf factors."""
    beliefs = []
    for lg, lu, ec in zip(cg.leaves, cg.leaf_unary_log, cavities):
        fb = lg.lin * ec[:, :, None] * _exp_scaled(lu)[:, None, :]
        tot = fb.reshape(fb.shape[0], -1).sum(axis=1)
        beliefs.append(fb / np.where(tot > 0, tot, 1.0)[:, None, None])
    return beliefs


def _group_beliefs(state: _State, g: FactorGroup) -> np.ndarray:
    ex = [_exp_scaled(state.var_to_factor(ix)) for ix in g.edge_idx]
    K, n = g.size, g.arity
    prod = g.lin
    for j in range(n):
        shape = [K] + [1] * n
        shape[j + 1] = g.signature[j]
        prod = prod * ex[j].reshape(shape)
    tot = prod.reshape(K, -1).sum(axis=1)
    return prod / np.where(tot > 0, tot, 1.0).reshape((K,) + (1,) * n)


def _xlogx(p: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0)


def _xlogy(p: np.ndarray, logy: np.ndarray) -> np.ndarray:
    return np.where(p > 0, p * np.where(np.isfinite(logy), logy, 0.0), 0.0)


def _average_energy_entropy(b: np.ndarray, lin: np.ndarray, log_scale: np.ndarray) -> float:
    """sum over stacked factors of  sum_x b log b - sum_x b log psi  (psi = lin * exp(log_scale))."""
    K = b.shape[0]
    bl = b.reshape(K, -1)
    with np.errstate(divide="ignore"):
        loglin = np.log(lin.reshape(K, -1))
    return float(_xlogx(bl).sum() - _xlogy(bl, loglin).sum() - log_scale[bl.sum(axis=1) > 0].sum())


def _bethe_log_z(cg: CompiledGraph, probs: np.ndarray, group_beliefs, leaf_beliefs) -> float:
    """-F_Bethe from normalised variable and factor beliefs (natural log).

    F = sum_f sum_x b_f log(b_f / psi_f) - sum_v sum_x b_v log phi_v - sum_v (d_v - 1) sum_x b_v log b_v
    with phi_v the product of the unary factors and evidence of v and d_v its number of non-unary
    factors (BP and leaf factors alike).
    """
    F = 0.0
    for g, b in zip(cg.groups, group_beliefs):
        F += _average_energy_entropy(b, g.lin, g.log_scale)
    for lg, b in zip(cg.leaves, leaf_beliefs):
        F += _average_energy_entropy(b, lg.lin, lg.log_scale)
    F -= float(_xlogy(probs, cg._evidence_unary).sum())
    deg = cg.degree.astype(np.float64).copy()
    for lg in cg.leaves:
        np.add.at(deg, lg.anchor_var, 1.0)
        np.add.at(deg, lg.leaf_var, 1.0)
    F -= float(((deg - 1.0)[cg.state_var] * _xlogx(probs)).sum())
    return -F


def _safe_log_any(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.log(x)


def _segment_argmax(cg: CompiledGraph, probs: np.ndarray) -> np.ndarray:
    """Index of the largest entry of each variable's segment (first on ties)."""
    V = cg.num_variables
    if V == 0:
        return np.zeros(0, dtype=np.int64)
    cmax = int(cg.cards.max())
    pad = np.full((V, cmax), -1.0)
    within = np.arange(probs.shape[0]) - cg.var_offset[cg.state_var]
    pad[cg.state_var, within] = probs
    return pad.argmax(axis=1)


def _support_status(cg: CompiledGraph, st: _State, core_probs: np.ndarray) -> str:
    """Whether the model is known to have positive probability: ``"no zeros"`` (no BP table has a zero
    entry, and every variable has a possible state, so it has), ``"verified"`` (the argmax decoding of
    the beliefs has positive probability -- a witness; or the graph has no loop, so the BP beliefs, all
    normalisable, are exact) or ``"unverified"``."""
    if not any(g.has_zero for g in cg.groups):
        return "no zeros"
    if cg.core_is_forest():
        return "verified (no loop: BP is exact)"
    layout = cg.core_layout()
    Vc = layout.vars.shape[0]
    cards = np.diff(layout.offset)
    pad = np.full((Vc, int(cards.max())), -1.0)
    within = np.arange(core_probs.shape[0]) - layout.offset[layout.state_var]
    pad[layout.state_var, within] = core_probs
    state = np.zeros(cg.num_variables, dtype=np.int64)
    state[layout.vars] = pad.argmax(axis=1)
    if np.isneginf(cg.unary_log[cg.var_offset[layout.vars] + state[layout.vars]]).any():
        return "unverified"
    for g in cg.groups:
        entry = g.lin[(np.arange(g.size),) + tuple(state[v] for v in g.var_idx)]
        if (entry <= 0).any():
            return "unverified"
    return "verified"


# ---------------------------------------------------------------------------- engine
class BeliefPropagation:
    """Loopy BP engine bound to a :class:`FactorGraph`, keeping messages between runs (warm start).

    >>> bp = BeliefPropagation(graph)              # doctest: +SKIP
    >>> r1 = bp.run()                              # cold start
    >>> graph.set_likelihood("place3.shape", [.7, .2, .1])
    >>> r2 = bp.run()                              # warm start from r1's messages
    """

    def __init__(self, graph: FactorGraph, *, leaf_compilation: bool = True, **options):
        self.graph = graph
        self.leaf_compilation = leaf_compilation
        self.options = BPOptions(**options)
        self.options.validate()
        self.compiled: CompiledGraph | None = None
        self._state: _State | None = None
        self._edge_keys: np.ndarray | None = None
        self.compile_seconds = 0.0
        #: how many structure changes were applied by extending the compiled arrays (no recompilation)
        self.incremental_compiles = 0

    # -------------------------------------------------------------- compilation / warm start
    def _edge_key_array(self, cg: CompiledGraph) -> np.ndarray:
        fid = cg.factor_ids[cg.edge_factor]
        pos = np.arange(cg.num_edges) - np.searchsorted(cg.edge_factor, cg.edge_factor, side="left")
        return fid * 64 + pos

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
            messages = np.concatenate([st.M, np.zeros(cg.n_edge_states - old.n_edge_states)])
            self.compiled = cg
            self._state = _State(cg, messages)
            self._state.pending = np.arange(old.factor_ids.shape[0], cg.factor_ids.shape[0])
            if st.u_core_seen is not None and getattr(st, "last_converged", True):
                n_new = self._state.core_states.shape[0] - st.u_core_seen.shape[0]
                self._state.u_core_seen = np.concatenate([st.u_core_seen, np.full(n_new, np.nan)])
            self.incremental_compiles += 1
        else:
            cg = compile_graph(g, leaf_compilation=self.leaf_compilation, mode=mode)
            messages = None
            if st is not None and old is not None:
                messages = self._carry_messages(old, st.M, cg)
            self.compiled = cg
            self._state = _State(cg, messages)
        self.compile_seconds = time.perf_counter() - t0

    def _carry_messages(self, old: CompiledGraph, M_old: np.ndarray, new: CompiledGraph) -> np.ndarray:
        """Messages of edges present in both compilations (same factor id, scope position, card)."""
        M = np.zeros(new.n_edge_states)
        ko, kn = self._edge_key_array(old), self._edge_key_array(new)
        common, io, inew = np.intersect1d(ko, kn, assume_unique=True, return_indices=True)
        if common.size:
            card_o = np.diff(old.edge_offset)[io]
            card_n = np.diff(new.edge_offset)[inew]
            ok = card_o == card_n
            io, inew, card = io[ok], inew[ok], card_o[ok]
            if io.size:
                rep = np.arange(card.sum()) - np.repeat(np.cumsum(card) - card, card)
                src = np.repeat(old.edge_offset[io], card) + rep
                dst = np.repeat(new.edge_offset[inew], card) + rep
                M[dst] = M_old[src]
        return M

    def reset(self) -> None:
        """Forget the messages (next run is a cold start)."""
        if self.compiled is not None:
            self._state = _State(self.compiled)

    # -------------------------------------------------------------- running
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
        if not getattr(st, "last_converged", True):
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
        if not cg.groups:
            converged, stop_reason = True, "no loops: nothing to iterate"
        elif active is not None and not active.any() and opts.schedule != "sequential":
            # nothing changed since a run that converged (verified by a full pass)
            converged, stop_reason = True, "converged (nothing changed since the last run)"
            residual = float(getattr(st, "last_residual", 0.0))
        elif opts.schedule == "residual" or local:
            # residual-threshold updates; a warm start after a local change uses the same queue, so
            # the update spreads only as far as messages keep changing (same fixed point as flooding)
            initial = np.arange(cg.factor_ids.shape[0]) if active is None else np.nonzero(active)[0]
            # after a converged run, only factors whose inputs change need re-verifying; appended
            # factors (never verified) are in the initial queue and touch changed variables
            verified = None
            if (active is not None and changed_vars is not None
                    and getattr(st, "last_check", None) == (opts.mode, opts.damping, opts.tol)):
                verified = changed_vars
            iterations, residual, converged, stop_reason = self._run_queue_kernel(
                opts, initial, deadline, verified, st.pending)
            if converged and local:
                stop_reason = "converged (residual queue, warm start)"
        elif opts.schedule == "sequential":
            iterations, residual, converged, stop_reason = self._run_sequential_kernel(opts, deadline)
        else:
            iterations, residual, converged, stop_reason = self._run_parallel(
                opts, active if opts.frontier else None, eps, deadline)
        st.recompute_beliefs()  # exact sums (the frontier updates them incrementally)
        st.u_core_seen = u_core
        st.pending = None
        st.last_converged = converged
        # the options of the full check that proved convergence (an incremental check reuses it)
        st.last_check = (opts.mode, opts.damping, opts.tol) if converged else None
        st.last_residual = residual
        probs = self._check_support(st.core_probabilities())
        result = self._result(opts, iterations, residual, converged, stop_reason, probs)
        support = _support_status(cg, st, probs)
        result.details["support"] = support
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

    # -------------------------------------------------------------- schedules
    def _run_parallel(self, opts: BPOptions, active: np.ndarray | None, eps: float, deadline: float | None):
        """Flooding sweeps. With the frontier, a sweep updates only factors next to a variable that
        received a message changed by more than ``eps``; a frontier sweep that changes nothing by
        ``tol`` is followed by a verification pass over every factor, and only a full pass whose
        largest message change is below ``tol`` ends the run as converged."""
        cg, st = self.compiled, self._state
        iterations, residual = 0, np.inf
        while iterations < opts.max_iter:
            change, zero = _sweep_parallel(st, opts, active)
            iterations += 1
            self._raise_no_support(zero)
            residual = float(change.max()) if change.size else 0.0
            if residual < opts.tol:
                # the returned messages must satisfy the BP equations to tol, not only have moved
                # less than tol in the last sweep
                change, residual = self._verification_pass(opts)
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

    def _verification_pass(self, opts: BPOptions) -> tuple[np.ndarray, float]:
        """One full parallel pass that measures and applies nothing: per-edge message change and its max.
        Beliefs must be current. Raises (via :meth:`_raise_no_support`) on an all-zero message."""
        change, zero = _sweep_parallel(self._state, opts, None, apply=False)
        self._raise_no_support(zero)
        return change, float(change.max()) if change.size else 0.0

    def _verification_kernel(self, opts: BPOptions, arrays: dict, unary: np.ndarray, M: np.ndarray,
                             factors: np.ndarray):
        """The verification pass restricted to ``factors`` in the compiled kernel, on the flat message
        array ``M`` (beliefs need not be current): the same parallel pass that applies nothing."""
        change, worst, zero_edge = _sequential_kernel.verify_kernel()(
            np.ascontiguousarray(factors, dtype=np.int64), opts.damping, opts.mode == "max", arrays["f_edge_ptr"], arrays["edge_var"], arrays["edge_off"],
            arrays["var_off"], arrays["v_ptr"], arrays["v_edges"], arrays["tab_ptr"], arrays["log_tab"],
            arrays["lin_tab"], unary, M, self.compiled.core_is_forest())
        if zero_edge >= 0:
            self._state.recompute_beliefs()
            self._raise_no_support(int(zero_edge))
        return change, float(worst)

    def _raise_no_support(self, zero_edges: np.ndarray | int) -> None:
        """Stop with a clear error when a new message was all zero (``zero_edges``: bool per edge or
        one edge index, -1 for none)."""
        cg = self.compiled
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
        self._state.last_converged = False
        self._no_support(names, f"the message of factor(s) {fids[:5]} to it is all zero")

    def _no_support(self, names: list[str], why: str) -> None:
        shown = ", ".join(repr(n) for n in names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
        if self.compiled.core_is_forest():
            raise InconsistentEvidenceError(
                f"the evidence has zero probability: no state of variable {shown} is possible ({why}; "
                "the graph has no loop, so belief propagation is exact and this is proof)"
            )
        raise NoSupportError(
            f"BP found no support for variable {shown} ({why}). On a graph with loops this does not "
            "prove the evidence impossible; exact inference decides (method='exact' or 'auto')",
            names,
        )

    def _check_support(self, core_probs: np.ndarray) -> np.ndarray:
        """``core_probs``, or a clear error when some variable's belief is zero in every state."""
        bad = np.isnan(core_probs)
        if bad.any():
            st = self._state
            vars_ = np.unique(st.core_state_var[bad])
            names = [self.compiled.names[int(v)] for v in st.core_layout_vars[vars_]]
            st.last_converged = False
            self._no_support(names, "the product of its messages is zero in every state")
        return core_probs

    def _run_queue_kernel(self, opts: BPOptions, initial: np.ndarray, deadline: float | None,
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
        cg, st = self.compiled, self._state
        arrays = cg.sequential_arrays()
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
        while done < budget:
            n, emptied, resid, queue, zero_edge = run_queue(
                queue, min(chunk, budget - done), opts.tol, opts.damping, opts.mode == "max",
                arrays["f_edge_ptr"], arrays["edge_var"], cg.edge_factor, arrays["edge_off"], arrays["var_off"],
                arrays["v_ptr"], arrays["v_edges"], arrays["tab_ptr"], arrays["log_tab"], arrays["lin_tab"], unary, M,
                cg.core_is_forest(),
            )
            done += int(n)
            residual = float(resid)
            if zero_edge >= 0:
                st.recompute_beliefs()
                self._raise_no_support(int(zero_edge))
            if emptied:
                if M_start is None:
                    st.recompute_beliefs()
                    change, residual = self._verification_pass(opts)
                else:
                    moved = verified.copy()
                    diff = M != M_start
                    if diff.any():
                        moved[st.edge_core_var[np.unique(cg.edge_state_edge[np.nonzero(diff)[0]])]] = True
                    scope = _factors_touching(st, moved)
                    if appended is not None:
                        scope[appended] = True
                    scope = np.nonzero(scope)[0]
                    change, residual = self._verification_kernel(opts, arrays, unary, M, scope)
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

    def _run_sequential_kernel(self, opts: BPOptions, deadline: float | None):
        """Sequential sweeps in the compiled kernel, in chunks so the time limit is honoured.
        Converged when one whole sweep (every factor, latest messages) changed no message by ``tol``."""
        cg, st = self.compiled, self._state
        arrays = cg.sequential_arrays()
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
                n, opts.tol, opts.damping, opts.mode == "max", opts.seed + iterations,
                arrays["f_edge_ptr"], arrays["edge_var"], arrays["edge_off"], arrays["var_off"],
                arrays["v_ptr"], arrays["v_edges"], arrays["tab_ptr"], arrays["log_tab"], arrays["lin_tab"],
                unary, M, cg.core_is_forest(),
            )
            iterations += int(done)
            if zero_edge >= 0:
                st.recompute_beliefs()
                self._raise_no_support(int(zero_edge))
            residual = float(diff)
            if conv:
                st.recompute_beliefs()
                change, residual = self._verification_pass(opts)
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

    def _result(self, opts: BPOptions, iterations: int, residual: float, converged: bool, reason: str,
                core_probs: np.ndarray):
        cg, st = self.compiled, self._state
        cache: dict[str, object] = {}
        B_fin = st.B_fin.copy()
        B_zero = None if st.B_zero is None else st.B_zero.copy()
        unary = cg.unary_log

        def full_log_beliefs() -> np.ndarray:
            logb = unary.copy()
            logb[st.core_states] = B_fin if B_zero is None else np.where(B_zero > 0.5, NEG_INF, B_fin)
            return logb

        def materialise() -> np.ndarray:
            if "probs" not in cache:
                logb = full_log_beliefs()
                cache["cavities"] = _leaf_recovery(cg, logb, opts.mode) if cg.leaves else []
                probs = _var_probabilities(cg, logb)
                if np.isnan(probs).any():
                    raise InconsistentEvidenceError("a variable has no possible state given the evidence")
                probs.setflags(write=False)
                cache["probs"] = probs
            return cache["probs"]

        core_probs = core_probs.copy()
        core_probs.setflags(write=False)
        layout = cg.core_layout()
        marginals = FlatMarginals(materialise, cg.var_offset, cg.var_index,
                                  core=(core_probs, layout.offset, layout.full_to_core_var))
        map_assignment = FlatAssignment(lambda: _segment_argmax(cg, materialise()), cg.var_index, cg.num_variables)
        names = cg.names
        # Factor beliefs and the Bethe estimate are computed lazily from a frozen copy of the state.
        frozen = _State.__new__(_State)
        frozen.__dict__.update(st.__dict__)
        frozen.B_fin = st.B_fin.copy()
        frozen.B_zero = None if st.B_zero is None else st.B_zero.copy()
        frozen.M = st.M.copy()
        frozen.M_fin = frozen.M if st.M_fin is st.M else st.M_fin.copy()
        frozen.M_zero = None if st.M_zero is None else st.M_zero.copy()
        cache: dict[str, list] = {}

        def group_beliefs() -> list:
            if "g" not in cache:
                cache["g"] = [_group_beliefs(frozen, g) for g in cg.groups]
            return cache["g"]

        def leaf_beliefs() -> list:
            if "l" not in cache:
                materialise()
                cache["l"] = _leaf_beliefs(cg, cache["cavities"])
            return cache["l"]

        def factor_beliefs() -> dict[int, np.ndarray]:
            fbel: dict[int, np.ndarray] = {}
            for g, b in zip(cg.groups, group_beliefs()):
                fbel.update(zip(g.factor_ids.tolist(), b))
            for lg, b in zip(cg.leaves, leaf_beliefs()):
                for r, fid in enumerate(lg.factor_ids.tolist()):
                    fbel[fid] = b[r] if lg.leaf_axis[r] == 1 else b[r].T
            for fid, v in zip(cg.unary_factor_ids.tolist(), cg.unary_factor_var.tolist()):
                fbel[fid] = marginals[names[v]]
            return fbel

        if opts.mode == "sum":
            def log_z() -> float:
                return _bethe_log_z(cg, materialise(), group_beliefs(), leaf_beliefs())
        else:
            log_z = float("nan")
        return InferenceResult(
            marginals=marginals,
            factor_beliefs=factor_beliefs,
            log_z=log_z,
            map_assignment=map_assignment,
            iterations=iterations,
            residual=residual,
            converged=converged,
            method="bp",
            details={
                "schedule": opts.schedule,
                "mode": opts.mode,
                "damping": opts.damping,
                "tol": opts.tol,
                "stop_reason": reason,
                "bp_factors": int(cg.factor_ids.shape[0]),
                "leaf_factors": int(sum(lg.factor_ids.shape[0] for lg in cg.leaves)),
                "compile_seconds": self.compile_seconds,
            },
        )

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
