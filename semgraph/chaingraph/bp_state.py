"""Message state of belief propagation: the flat log messages factor -> variable of a compiled
graph, the belief sums derived from them, and what a warm start needs to know about the last run.

:class:`MessageState` is the explicit warm-start object of :class:`~semgraph.chaingraph.BeliefPropagation`
(``engine.state``): the next run resumes from its messages, updates only the factors next to what
changed since ``seen_unary`` (plus the ``pending`` appended factors), and re-verifies only those
when the last run was proved converged with the same options (``last_check``). See
:mod:`semgraph.chaingraph.bp` for the numerics.
"""

from __future__ import annotations

import numpy as np

from semgraph.chaingraph.compiled import CompiledGraph

NEG_INF = -np.inf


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


def _split(x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(finite part with -inf replaced by 0, -inf indicator as float or None when there is none)."""
    neg = np.isneginf(x)
    if not neg.any():
        return x, None
    return np.where(neg, 0.0, x), neg.astype(np.float64)


class MessageState:
    """Messages and belief accumulators of one compiled graph, and the warm-start bookkeeping.

    Belief arrays cover only the *core* variable states (variables with at least one BP edge);
    variables without BP edges (leaves, unary-only variables) have their unary as belief.
    ``es`` maps each edge-state entry to its core variable-state entry.
    """

    def __init__(self, cg: CompiledGraph, messages: np.ndarray | None = None, *, beliefs: bool = True):
        self.cg = cg
        self.M = np.zeros(cg.n_edge_states) if messages is None else messages
        core = cg.core_layout()
        self.core_states = core.states  # indices into the full variable-state array
        self.core_layout_vars = core.vars  # full variable index of each core variable
        self.es = core.edge_state_core  # (n_edge_states,)
        self.core_offset = core.offset
        self.core_state_var = core.state_var
        self.edge_core_var = core.edge_core_var
        #: the core unary log-potentials at the end of the last run (None: update every factor)
        self.u_core_seen: np.ndarray | None = None
        #: BP factors appended since the last run (updated and verified by the next run)
        self.pending: np.ndarray | None = None
        #: whether the last run ended converged (a full check proved it), its final residual, and the
        #: (mode, damping, tol) of that check (None when it did not converge)
        self.last_converged: bool = True
        self.last_residual: float = 0.0
        self.last_check: tuple | None = None
        if beliefs:
            self.recompute_beliefs()

    def recompute_beliefs(self) -> None:
        self._probs = None  # core probabilities (cached by core_probabilities)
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

    def refresh_beliefs(self, core_vars: np.ndarray) -> None:
        """Exact belief sums (as :meth:`recompute_beliefs` computes them) of the core variables
        ``core_vars`` (sorted, unique) only -- those whose unary or incoming messages changed; the others' sums are
        left as they are. Time in the variables' edges, not in the graph. Falls back to the full
        recomputation when some message or unary entry is zero (``-inf``)."""
        if self.B_zero is not None or self.M_fin is not self.M:
            self.recompute_beliefs()
            return
        cg = self.cg
        off = self.core_offset
        lo, n = off[core_vars], off[core_vars + 1] - off[core_vars]
        states = np.repeat(lo, n) + (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n))
        u = cg.unary_log[self.core_states[states]]
        # the variables' edge states, in edge order (the order in which recompute_beliefs sums them)
        a = cg.sequential_arrays()
        v = self.core_layout_vars[core_vars]
        elo, en = a["v_ptr"][v], a["v_ptr"][v + 1] - a["v_ptr"][v]
        edges = a["v_edges"][np.repeat(elo, en) + (np.arange(int(en.sum())) - np.repeat(np.cumsum(en) - en, en))]
        edges.sort()
        eo = cg.edge_offset
        ec = eo[edges + 1] - eo[edges]
        ix = np.repeat(eo[edges], ec) + (np.arange(int(ec.sum())) - np.repeat(np.cumsum(ec) - ec, ec))
        m = self.M[ix]
        if np.isneginf(u).any() or np.isneginf(m).any():
            self.recompute_beliefs()
            return
        # states is sorted (core_vars sorted, unique): position of each edge state's variable state in it
        sums = np.bincount(np.searchsorted(states, self.es[ix]), weights=m, minlength=states.shape[0])
        self.B_fin[states] = u + sums
        probs = getattr(self, "_probs", None)
        if probs is not None:
            if probs.shape[0] == self.B_fin.shape[0]:
                sub_off = np.concatenate([[0], np.cumsum(n)])
                probs[states] = _segment_probabilities(self.B_fin[states], sub_off,
                                                       np.repeat(np.arange(core_vars.shape[0]), n))
            else:
                self._probs = None

    def core_probabilities(self) -> np.ndarray:
        """Normalised beliefs of the core variables (flat, core order); cached, and kept up to date
        by :meth:`refresh_beliefs` on the variables it refreshes. Callers copy before keeping it."""
        if getattr(self, "_probs", None) is None:
            self._probs = _segment_probabilities(self.core_log_beliefs(), self.core_offset, self.core_state_var)
        return self._probs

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


def _apply_messages(state: MessageState, ix: np.ndarray, new: np.ndarray) -> None:
    """Set messages at distinct edge-state indices ``ix`` to ``new`` and update the belief sums
    incrementally (several indices may share a variable state)."""
    n = state.B_fin.shape[0]
    vs = state.es[ix]
    state._probs = None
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


def _factors_touching(state: MessageState, changed_core_vars: np.ndarray) -> np.ndarray:
    """Bool per BP factor: does the factor contain one of the changed (core) variables?"""
    F = state.cg.factor_ids.shape[0]
    active = np.zeros(F, dtype=bool)
    active[state.cg.edge_factor[changed_core_vars[state.edge_core_var]]] = True
    return active

def carry_messages(old: CompiledGraph, M_old: np.ndarray, new: CompiledGraph) -> np.ndarray:
    """Messages of ``new`` taken from ``old`` for the edges present in both compilations (same factor
    id, scope position and cardinality); other edges start uniform (log 0)."""
    M = np.zeros(new.n_edge_states)
    ko, kn = _edge_keys(old), _edge_keys(new)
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


def factor_marginal_messages(cg: CompiledGraph, mode: str = "sum") -> np.ndarray:
    """Flat log messages ``(n_edge_states,)`` in which every BP factor sends each of its variables its
    table summed (``mode="max"``: maximised) over the other variables, max entry 1: the messages after a
    first flooding sweep from uniform messages with the unary potentials *not yet* applied -- the start
    of libDAI's BP, which keeps unary factors as factors with uniform initial messages.  On a loopy graph
    it can lead to another fixed point than uniform messages with the unary potentials folded into the
    variables from the first sweep on.  A state that no configuration supports gets log 0 (``-inf``)."""
    M = np.zeros(cg.n_edge_states)
    for g in cg.groups:
        k = g.lin.shape[0]
        for i in range(len(g.signature)):
            axes = tuple(a for a in range(1, g.lin.ndim) if a != i + 1)
            m = (g.lin.max(axis=axes) if mode == "max" else g.lin.sum(axis=axes)) if axes else g.lin
            mx = m.max(axis=1, keepdims=True)
            with np.errstate(divide="ignore", invalid="ignore"):
                logm = np.log(np.where(mx > 0, m / np.where(mx > 0, mx, 1.0), 1.0))
            M[g.edge_idx[i].reshape(k, -1)] = logm
    return M


def _edge_keys(cg: CompiledGraph) -> np.ndarray:
    fid = cg.factor_ids[cg.edge_factor]
    pos = np.arange(cg.num_edges) - np.searchsorted(cg.edge_factor, cg.edge_factor, side="left")
    return fid * 64 + pos


def extended_state(st: MessageState, old: CompiledGraph, cg: CompiledGraph) -> MessageState:
    """The state for ``cg``, an extension of ``old`` (:func:`~semgraph.chaingraph.incremental.extend_compiled`):
    the same messages, appended edges uniform, the appended factors pending, and the seen unary of the
    new core states unknown (NaN: changed), so the next run updates exactly what the edit touched."""
    from semgraph.chaingraph.incremental import _grown

    # messages appended in a buffer with spare capacity (the old state is replaced, never run again)
    M = _grown(cg._grow, "state.M", st.M, np.zeros(cg.n_edge_states - old.n_edge_states))
    new = MessageState(cg, M, beliefs=False)
    n0 = st.B_fin.shape[0]
    if (st.B_zero is None and st.M_fin is st.M and new.core_states.shape[0] >= n0
            and np.array_equal(new.core_states[:n0], st.core_states)):  # the old core layout is a prefix
        # appended edges carry log-0 messages: the old core variables' sums are unchanged (their unary
        # changes are refreshed after the next run, like any evidence edit); new core variables
        # start from their unary
        u_new = cg.unary_log[new.core_states[n0:]]
        if np.isneginf(u_new).any():
            new.recompute_beliefs()
        else:
            new.B_fin = np.concatenate([st.B_fin, u_new])
            new.B_zero, new.M_fin, new.M_zero, new._probs = None, new.M, None, None
    else:
        new.recompute_beliefs()
    new.pending = np.arange(old.factor_ids.shape[0], cg.factor_ids.shape[0])
    if st.u_core_seen is not None and st.last_converged:
        n_new = new.core_states.shape[0] - st.u_core_seen.shape[0]
        new.u_core_seen = np.concatenate([st.u_core_seen, np.full(n_new, np.nan)])
        new.last_check = st.last_check
    new.last_converged, new.last_residual = st.last_converged, st.last_residual
    return new
