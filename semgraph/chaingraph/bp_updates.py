"""Vectorised factor updates of belief propagation: new factor -> variable messages of stacked factor
groups in a few numpy operations, damping, the change measure, and one flooding sweep (the
``parallel`` schedule's step and the verification pass). See :mod:`semgraph.chaingraph.bp` for the
numerics.
"""

from __future__ import annotations

import numpy as np

from semgraph.chaingraph.bp_state import MessageState, _apply_messages
from semgraph.chaingraph.compiled import UNDERFLOW_LOG, FactorGroup, log_contract, row_max, row_min_finite

#: Log messages (normalised to max 0) are compared above this floor: an entry below e^-700 of its
#: message's maximum counts as zero when measuring a change (same constant as the compiled kernel).
LOG_FLOOR = -700.0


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


def _group_update(state: MessageState, g: FactorGroup, rows: np.ndarray | None, mode: str, with_linear: bool = False):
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


def _sweep_parallel(state: MessageState, opts, active: np.ndarray | None = None,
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
