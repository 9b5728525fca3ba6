"""Compiled (numba) loops of the sequential and residual-queue BP schedules.

Module-level ``@njit(cache=True)`` functions, so numba compiles them once per machine and loads them
from its cache afterwards. Imported lazily by :mod:`semgraph.chaingraph.sequential_kernel` (numba is
a heavy import). See that module for the conventions.
"""

import numba as nb
import numpy as np

#: Log messages are compared above this floor (an entry below e^-700 of its message's maximum counts
#: as zero when measuring a change).
LOG_FLOOR = -700.0
#: ``relative`` (the kernels' last argument) measures a message's change as the max difference of
#: its log entries floored at LOG_FLOOR (used on loop-free graphs, where BP is exact and converges
#: in a few sweeps); otherwise as the max difference of its entries scaled to max 1 (libDAI's
#: measure, on loopy graphs, where message tails far below the maximum converge slowly and do not
#: matter to tol).
#: The graph's flat arrays reach the kernels as one tuple ``g`` (a
#: :class:`~semgraph.chaingraph.sequential_kernel.KernelGraph`), unpacked on entry.
#: Linear-domain message entries at or below this are recomputed in the log domain.
TINY = 1e-280


@nb.njit(cache=True, nogil=True)
def _buffers(f_edge_ptr, edge_off):
    F = f_edge_ptr.shape[0] - 1
    maxc = 1
    for e in range(edge_off.shape[0] - 1):
        c = edge_off[e + 1] - edge_off[e]
        if c > maxc:
            maxc = c
    max_arity = 1
    for f in range(F):
        a = f_edge_ptr[f + 1] - f_edge_ptr[f]
        if a > max_arity:
            max_arity = a
    return (
        np.empty((max_arity, maxc)),
        np.empty((max_arity, maxc)),
        np.empty((max_arity, maxc)),
        np.empty(max_arity, dtype=np.int64),
        np.empty(max_arity, dtype=np.int64),
        np.empty(max_arity),
        np.empty((max_arity, maxc)),
    )


@nb.njit(cache=True, nogil=True)
def update_factor(
    f,
    damping,
    max_mode,
    f_edge_ptr,
    edge_var,
    edge_off,
    var_off,
    v_ptr,
    v_edges,
    tab_ptr,
    log_tab,
    lin_tab,
    unary,
    M,
    n_in,
    acc,
    mx,
    idx,
    cards,
    change,
    ein,
    relative,
):
    """Recompute the outgoing messages of factor ``f`` in place; ``change[i]`` receives the max
    absolute change of the normalised (max 1) message on the factor's i-th edge."""
    e0 = f_edge_ptr[f]
    a = f_edge_ptr[f + 1] - e0
    # incoming variable -> factor messages, scaled to max 0
    for i in range(a):
        e = e0 + i
        v = edge_var[e]
        c = edge_off[e + 1] - edge_off[e]
        cards[i] = c
        vo = var_off[v]
        for x in range(c):
            n_in[i, x] = unary[vo + x]
        for k in range(v_ptr[v], v_ptr[v + 1]):
            e2 = v_edges[k]
            if e2 != e:
                o2 = edge_off[e2]
                for x in range(c):
                    n_in[i, x] += M[o2 + x]
        m = -np.inf
        for x in range(c):
            if n_in[i, x] > m:
                m = n_in[i, x]
        if m > -np.inf:
            for x in range(c):
                n_in[i, x] -= m
        for x in range(c):
            acc[i, x] = 0.0
            mx[i, x] = -np.inf
    t0 = tab_ptr[f]
    n_conf = tab_ptr[f + 1] - t0
    # fast path in the linear domain: inputs scaled to max 1, tables to max 1, so products stay
    # in [0, 1]; one exp per input state instead of one per configuration
    for i in range(a):
        idx[i] = 0
        for x in range(cards[i]):
            ein[i, x] = np.exp(n_in[i, x])
    for conf in range(n_conf):
        lv = lin_tab[t0 + conf]
        if lv > 0.0:
            for i in range(a):
                q = lv
                for j in range(a):
                    if j != i:
                        q *= ein[j, idx[j]]
                xi = idx[i]
                if max_mode:
                    if q > acc[i, xi]:
                        acc[i, xi] = q
                else:
                    acc[i, xi] += q
        j = a - 1
        while j >= 0:
            idx[j] += 1
            if idx[j] < cards[j]:
                break
            idx[j] = 0
            j -= 1
    underflow = False
    for i in range(a):
        for x in range(cards[i]):
            if acc[i, x] > TINY:
                mx[i, x] = np.log(acc[i, x])
            else:
                underflow = True
    for i in range(a):
        for x in range(cards[i]):
            acc[i, x] = 1.0 if mx[i, x] > -np.inf else 0.0
    if underflow:
        # exact zeros or (near-)underflow: redo this factor in the log domain
        for i in range(a):
            for x in range(cards[i]):
                acc[i, x] = 0.0
                mx[i, x] = -np.inf
        # loop over the factor's configurations (C order: last variable fastest)
        for i in range(a):
            idx[i] = 0
        t0 = tab_ptr[f]
        n_conf = tab_ptr[f + 1] - t0
        for conf in range(n_conf):
            lt = log_tab[t0 + conf]
            if lt > -np.inf:
                for i in range(a):
                    s = lt
                    for j in range(a):
                        if j != i:
                            s += n_in[j, idx[j]]
                    if s > -np.inf:
                        xi = idx[i]
                        if max_mode:
                            if s > mx[i, xi]:
                                mx[i, xi] = s
                        else:
                            # online log-sum-exp
                            if s > mx[i, xi]:
                                acc[i, xi] = acc[i, xi] * np.exp(mx[i, xi] - s) + 1.0
                                mx[i, xi] = s
                            else:
                                acc[i, xi] += np.exp(s - mx[i, xi])
            j = a - 1
            while j >= 0:
                idx[j] += 1
                if idx[j] < cards[j]:
                    break
                idx[j] = 0
                j -= 1
    # write the new messages, normalised to max 0 (damped in the log domain, then renormalised);
    # change = max |new - old| of the log messages floored at LOG_FLOOR; -1 flags an all-zero message
    for i in range(a):
        e = e0 + i
        o = edge_off[e]
        c = cards[i]
        best = -np.inf
        old_best = -np.inf
        for x in range(c):
            if max_mode:
                val = mx[i, x]
            else:
                val = mx[i, x] + np.log(acc[i, x]) if acc[i, x] > 0.0 else -np.inf
            acc[i, x] = val
            if val > best:
                best = val
            if M[o + x] > old_best:
                old_best = M[o + x]
        if best == -np.inf:
            change[i] = -1.0  # no support: leave the old message, the caller stops
            continue
        for x in range(c):
            acc[i, x] -= best
        if damping > 0.0:
            best = -np.inf
            for x in range(c):
                old = M[o + x] - old_best if old_best > -np.inf else -np.inf
                val = acc[i, x]
                if val > -np.inf and old > -np.inf:
                    val = (1.0 - damping) * val + damping * old
                elif old > -np.inf:
                    val = old + np.log(damping)  # zero in the new message: linear mix of the two
                elif val > -np.inf:
                    val = val + np.log(1.0 - damping)
                acc[i, x] = val
                if val > best:
                    best = val
            for x in range(c):
                acc[i, x] -= best
        ch = 0.0
        for x in range(c):
            val = acc[i, x]
            old = M[o + x] - old_best if old_best > -np.inf else -np.inf
            if relative:
                av = val if val > LOG_FLOOR else LOG_FLOOR
                bv = old if old > LOG_FLOOR else LOG_FLOOR
                d = abs(av - bv)
            else:
                d = abs((np.exp(val) if val > -np.inf else 0.0) - (np.exp(old) if old > -np.inf else 0.0))
            if d > ch:
                ch = d
            M[o + x] = val
        change[i] = ch


@nb.njit(cache=True, nogil=True)
def sweeps(
    n_sweeps,
    tol,
    damping,
    max_mode,
    seed,
    g,
    unary,
    M,
    relative,
):
    """Run up to ``n_sweeps`` sweeps, each over every factor in a fresh random order; returns
    (sweeps done, largest message change of the last sweep, converged, zero edge). Converged: a
    whole sweep changed no message by ``tol`` or more. ``zero edge`` is the first edge whose new
    message was all zero (the run stops there), -1 if none."""
    f_edge_ptr, edge_var, edge_factor, edge_off, var_off, v_ptr, v_edges, tab_ptr, log_tab, lin_tab = g
    np.random.seed(seed)
    F = f_edge_ptr.shape[0] - 1
    n_in, acc, mx, idx, cards, change, ein = _buffers(f_edge_ptr, edge_off)
    done = 0
    diff = np.inf
    converged = False
    for _sweep in range(n_sweeps):
        order = np.random.permutation(F)
        diff = 0.0
        for oi in range(F):
            f = order[oi]
            update_factor(
                f,
                damping,
                max_mode,
                f_edge_ptr,
                edge_var,
                edge_off,
                var_off,
                v_ptr,
                v_edges,
                tab_ptr,
                log_tab,
                lin_tab,
                unary,
                M,
                n_in,
                acc,
                mx,
                idx,
                cards,
                change,
                ein,
                relative,
            )
            e0 = f_edge_ptr[f]
            for i in range(f_edge_ptr[f + 1] - e0):
                if change[i] < 0.0:
                    return done, np.inf, False, e0 + i
                if change[i] > diff:
                    diff = change[i]
        done += 1
        if diff < tol:
            converged = True
            break
    return done, diff, converged, -1


@nb.njit(cache=True, nogil=True)
def residual_queue(
    initial,
    max_updates,
    eps,
    damping,
    max_mode,
    g,
    unary,
    M,
    relative,
):
    """Asynchronous residual-threshold BP: factors in a FIFO queue; an update whose message on
    an edge changed by more than ``eps`` queues the other factors of that edge's variable.
    Returns (updates done, queue emptied, largest change of the last update of every factor
    updated, the factors still queued, zero edge: the first edge whose new message was all zero,
    -1 if none). An emptied queue is *not* proof of convergence (changes below ``eps`` may add up):
    the caller verifies with a full sweep."""
    f_edge_ptr, edge_var, edge_factor, edge_off, var_off, v_ptr, v_edges, tab_ptr, log_tab, lin_tab = g
    F = f_edge_ptr.shape[0] - 1
    n_in, acc, mx, idx, cards, change, ein = _buffers(f_edge_ptr, edge_off)
    queue = np.empty(F, dtype=np.int64)
    in_queue = np.zeros(F, dtype=np.bool_)
    last = np.zeros(F)
    head = 0
    size = 0
    for k in range(initial.shape[0]):
        f = initial[k]
        if not in_queue[f]:
            queue[(head + size) % F] = f
            size += 1
            in_queue[f] = True
    updates = 0
    zero_edge = -1
    while size > 0 and updates < max_updates:
        f = queue[head]
        head = (head + 1) % F
        size -= 1
        in_queue[f] = False
        update_factor(
            f,
            damping,
            max_mode,
            f_edge_ptr,
            edge_var,
            edge_off,
            var_off,
            v_ptr,
            v_edges,
            tab_ptr,
            log_tab,
            lin_tab,
            unary,
            M,
            n_in,
            acc,
            mx,
            idx,
            cards,
            change,
            ein,
            relative,
        )
        updates += 1
        e0 = f_edge_ptr[f]
        a = f_edge_ptr[f + 1] - e0
        worst = 0.0
        for i in range(a):
            if change[i] < 0.0:
                zero_edge = e0 + i
                break
            if change[i] > worst:
                worst = change[i]
            if change[i] > eps:
                v = edge_var[e0 + i]
                for k in range(v_ptr[v], v_ptr[v + 1]):
                    h = edge_factor[v_edges[k]]
                    if h != f and not in_queue[h]:
                        queue[(head + size) % F] = h
                        size += 1
                        in_queue[h] = True
        last[f] = worst
        if zero_edge >= 0:
            break
    resid = 0.0
    for f in range(F):
        if last[f] > resid:
            resid = last[f]
    remaining = np.empty(size, dtype=np.int64)
    for k in range(size):
        remaining[k] = queue[(head + k) % F]
    return updates, size == 0 and zero_edge < 0, resid, remaining, zero_edge


@nb.njit(cache=True, nogil=True)
def verify(
    factors,
    damping,
    max_mode,
    g,
    unary,
    M,
    relative,
):
    """A verification pass over ``factors``: the change each factor's update would make to each of
    its messages, all computed from the current messages ``M`` (a parallel pass that measures and
    applies nothing: each factor's own messages are restored after its update). Returns (per-edge
    change, 0 on edges not checked; largest change; first edge whose new message is all zero or -1)."""
    f_edge_ptr, edge_var, edge_factor, edge_off, var_off, v_ptr, v_edges, tab_ptr, log_tab, lin_tab = g
    n_in, acc, mx, idx, cards, change, ein = _buffers(f_edge_ptr, edge_off)
    E = edge_off.shape[0] - 1
    out = np.zeros(E)
    saved = np.empty(acc.shape[0] * acc.shape[1])
    worst = 0.0
    zero_edge = -1
    for q in range(factors.shape[0]):
        f = factors[q]
        e0 = f_edge_ptr[f]
        lo = edge_off[e0]
        hi = edge_off[f_edge_ptr[f + 1]]
        for k in range(hi - lo):
            saved[k] = M[lo + k]
        update_factor(f, damping, max_mode, f_edge_ptr, edge_var, edge_off, var_off, v_ptr, v_edges, tab_ptr,
                      log_tab, lin_tab, unary, M, n_in, acc, mx, idx, cards, change, ein, relative)
        for k in range(hi - lo):
            M[lo + k] = saved[k]
        for i in range(f_edge_ptr[f + 1] - e0):
            if change[i] < 0.0:
                if zero_edge < 0:
                    zero_edge = e0 + i
                out[e0 + i] = 0.0
            else:
                out[e0 + i] = change[i]
                if change[i] > worst:
                    worst = change[i]
    return out, worst, zero_edge


#: The linear-domain flooding kernel (:func:`parallel_linear`) gives up -- and the caller goes on in
#: the log domain -- when a belief entry is positive but below ``TINY`` times its maximum, or a
#: product of a table entry and inputs could be positive but below ``BOUND`` (smallest positive
#: table entry times the smallest positive entry of each input): then doubles could lose precision
#: or underflow to a false zero.
BOUND = 1e-290

#: :func:`parallel_linear` status codes
RUNNING, CONVERGED, GAVE_UP = 0, 1, 2


@nb.njit(cache=True, nogil=True)
def _linear_beliefs(v, var_off, v_ptr, v_edges, edge_off, U, L, P, Z, Zv):
    """Belief of variable ``v`` in the linear domain: ``P`` the product of its unary and messages
    leaving out exact zeros, rescaled to max 1 on the way (states ``var_off[v]:var_off[v+1]``), ``Z``
    the number of exact zeros per state, ``Zv[v]`` their total. Returns False when a positive entry
    fell below ``TINY``."""
    o = var_off[v]
    c = var_off[v + 1] - o
    for x in range(c):
        u = U[o + x]
        if u > 0.0:
            P[o + x] = u
            Z[o + x] = 0
        else:
            P[o + x] = 1.0
            Z[o + x] = 1
    p = P[o:o + c]
    z = Z[o:o + c]
    for k in range(v_ptr[v], v_ptr[v + 1]):
        eo = edge_off[v_edges[k]]
        m = L[eo:eo + c]
        mx = 0.0
        for x in range(c):
            pos = m[x] > 0.0
            p[x] *= m[x] if pos else 1.0
            z[x] += 0 if pos else 1
            mx = max(mx, p[x])
        if mx < 1e-100:
            inv = 1.0 / mx
            for x in range(c):
                p[x] *= inv
    mx = 0.0
    nz = 0
    for x in range(c):
        mx = max(mx, P[o + x])
        nz += Z[o + x]
    Zv[v] = nz
    inv = 1.0 / mx
    small = False
    for x in range(c):
        P[o + x] *= inv
        small = small or P[o + x] < TINY
    return not small


@nb.njit(cache=True, nogil=True)
def _linear_factor(f, max_mode, relative, f_edge_ptr, edge_var, edge_off, var_off, tab_ptr, lin_tab, tmin, L, P, Z,
                   Zv, ein, out, Lnew, change):
    """New messages of factor ``f`` in the linear domain (max 1) from the current messages ``L`` and
    beliefs ``P``/``Z``/``Zv`` (:func:`_linear_beliefs`), written to ``Lnew``; ``change[e]`` per edge of ``f`` (the measure of
    :func:`update_factor`). ``tmin[f]``: the smallest positive entry of the factor's table. Returns
    False when the linear domain is not safe for this update (a product of a table entry and inputs
    could fall below ``BOUND``) or a new message is all zero: the caller gives up."""
    e0 = f_edge_ptr[f]
    a = f_edge_ptr[f + 1] - e0
    bound = tmin[f]
    for i in range(a):
        e = e0 + i
        v = edge_var[e]
        vo = var_off[v]
        eo = edge_off[e]
        c = edge_off[e + 1] - eo
        # slices, not offsets: numba vectorises the loops over them
        p = P[vo:vo + c]
        m = L[eo:eo + c]
        x_in = ein[i]
        mx = 0.0
        if Zv[v] == 0:
            # no zero among the variable's unary and messages: every state's input is P / L
            for x in range(c):
                val = p[x] / m[x]
                x_in[x] = val
                mx = max(mx, val)
        else:
            z = Z[vo:vo + c]
            for x in range(c):
                # the other factors' zeros: all of the variable's, less this message's own
                others = z[x] - (1 if m[x] <= 0.0 else 0)
                val = p[x] / (m[x] if m[x] > 0.0 else 1.0) if others == 0 else 0.0
                x_in[x] = val
                mx = max(mx, val)
        if mx == 0.0:
            return False
        inv = 1.0 / mx
        mn = 1.0
        for x in range(c):
            val = x_in[x] * inv
            x_in[x] = val
            if 0.0 < val < mn:
                mn = val
        bound *= mn
    if bound < BOUND:
        return False  # some product could underflow: every positive product is >= bound
    return _linear_output(f, max_mode, relative, f_edge_ptr, edge_off, tab_ptr, lin_tab, L, ein, out, Lnew, change)


@nb.njit(cache=True, nogil=True)
def _linear_inputs_explicit(f, f_edge_ptr, edge_var, edge_off, var_off, v_ptr, v_edges, tmin, U, L, ein):
    """Inputs of factor ``f`` (variable -> factor messages, max 1) as explicit products of the
    unary and the *other* factors' messages (for asynchronous updates, where beliefs would go
    stale). Returns False when an input is all zero or a positive product could fall below ``BOUND``."""
    e0 = f_edge_ptr[f]
    a = f_edge_ptr[f + 1] - e0
    bound = tmin[f]
    for i in range(a):
        e = e0 + i
        v = edge_var[e]
        vo = var_off[v]
        c = edge_off[e + 1] - edge_off[e]
        for x in range(c):
            ein[i, x] = U[vo + x]
        for k in range(v_ptr[v], v_ptr[v + 1]):
            e2 = v_edges[k]
            if e2 != e:
                o2 = edge_off[e2]
                mx = 0.0
                for x in range(c):
                    ein[i, x] *= L[o2 + x]
                    mx = max(mx, ein[i, x])
                if mx == 0.0:
                    return False
                if mx < 1e-100:
                    for x in range(c):
                        ein[i, x] /= mx
        mx = 0.0
        for x in range(c):
            mx = max(mx, ein[i, x])
        if mx == 0.0:
            return False
        inv = 1.0 / mx
        mn = 1.0
        for x in range(c):
            val = ein[i, x] * inv
            ein[i, x] = val
            if 0.0 < val < mn:
                mn = val
        bound *= mn
    return bound >= BOUND


@nb.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _linear_output(f, max_mode, relative, f_edge_ptr, edge_off, tab_ptr, lin_tab, L, ein, out, Lnew, change):
    """Contract factor ``f``'s table (``lin_tab[tab_ptr[f]:]``, C order, size from the
    cardinalities) with its inputs ``ein`` (scaled to max 1, checked against ``BOUND`` by the caller) and write its new messages (max 1) to ``Lnew``, ``change[e]`` per edge
    measured against ``L`` (``Lnew`` may be ``L``). False when a new message is all zero or, on
    loop-free graphs (``relative``), has an entry below ``TINY``."""
    e0 = f_edge_ptr[f]
    a = f_edge_ptr[f + 1] - e0
    for i in range(a):
        o = out[i]
        for x in range(edge_off[e0 + i + 1] - edge_off[e0 + i]):
            o[x] = 0.0
    t0 = tab_ptr[f]
    if a == 2:
        c0 = edge_off[e0 + 1] - edge_off[e0]
        c1 = edge_off[e0 + 2] - edge_off[e0 + 1]
        # slices, not offsets: numba vectorises the inner loops over them
        e1 = ein[1]
        o1 = out[1]
        tab = lin_tab[t0:t0 + c0 * c1]
        for x0 in range(c0):
            e_0 = ein[0, x0]
            s0 = 0.0
            row = tab[x0 * c1:(x0 + 1) * c1]
            if max_mode:
                for x1 in range(c1):
                    t = row[x1]
                    s0 = max(s0, t * e1[x1])
                    o1[x1] = max(o1[x1], t * e_0)
            else:
                for x1 in range(c1):
                    t = row[x1]
                    s0 += t * e1[x1]
                    o1[x1] += t * e_0
            out[0, x0] = s0
    else:
        idx = np.zeros(a, dtype=np.int64)
        n_conf = 1  # from the cardinalities: tables may be shared (tab_ptr[f + 1] is not the end)
        for i in range(a):
            n_conf *= edge_off[e0 + i + 1] - edge_off[e0 + i]
        for conf in range(n_conf):
            lv = lin_tab[t0 + conf]
            if lv > 0.0:
                for i in range(a):
                    q = lv
                    for j in range(a):
                        if j != i:
                            q *= ein[j, idx[j]]
                    xi = idx[i]
                    if max_mode:
                        if q > out[i, xi]:
                            out[i, xi] = q
                    else:
                        out[i, xi] += q
            j = a - 1
            while j >= 0:
                idx[j] += 1
                if idx[j] < edge_off[e0 + j + 1] - edge_off[e0 + j]:
                    break
                idx[j] = 0
                j -= 1
    for i in range(a):
        e = e0 + i
        eo = edge_off[e]
        c = edge_off[e + 1] - eo
        o = out[i]
        old = L[eo:eo + c]
        dst = Lnew[eo:eo + c]
        mx = 0.0
        for x in range(c):
            mx = max(mx, o[x])
        if mx == 0.0:
            return False
        inv = 1.0 / mx
        ch = 0.0
        if relative:
            for x in range(c):
                val = o[x] * inv
                if 0.0 < val < TINY:
                    return False
                av = max(np.log(val), LOG_FLOOR) if val > 0.0 else LOG_FLOOR
                bv = max(np.log(old[x]), LOG_FLOOR) if old[x] > 0.0 else LOG_FLOOR
                ch = max(ch, abs(av - bv))
                dst[x] = val
        else:
            for x in range(c):
                val = o[x] * inv
                ch = max(ch, abs(val - old[x]))
                dst[x] = val
        change[e] = ch
    return True


@nb.njit(cache=True, nogil=True)
def parallel_linear(n_sweeps, tol, eps, max_mode, frontier, g, tmin, U, L, active, relative):
    """Flooding sweeps (the ``parallel`` schedule without damping) in the linear domain, on
    messages ``L`` scaled to max 1 (exact zeros allowed) and unary ``U`` scaled to max 1 per
    variable, both updated in place; ``tmin``: per factor the smallest positive entry of its
    table. ``active`` (bool per factor, in/out): the factors the next
    sweep updates. With ``frontier``, a sweep updates only factors next to a variable one of whose
    messages changed by more than ``eps`` in the sweep before. When a sweep changes no message by
    ``tol``, a verification pass computes every factor's update from the current messages without
    applying it: converged if none changes by ``tol``, else the factors with a stale message are
    updated next. Returns (sweeps done, residual, status): status CONVERGED, RUNNING (``n_sweeps``
    done) or GAVE_UP -- the linear domain is not safe here (tiny entries that doubles could lose)
    or a message became all zero; ``L`` then holds the messages of the last complete sweep and
    the caller goes on in the log domain."""
    f_edge_ptr, edge_var, edge_factor, edge_off, var_off, v_ptr, v_edges, tab_ptr, log_tab, lin_tab = g
    F = f_edge_ptr.shape[0] - 1
    E = edge_off.shape[0] - 1
    V = var_off.shape[0] - 1
    maxc = 1
    max_arity = 1
    for e in range(E):
        maxc = max(maxc, edge_off[e + 1] - edge_off[e])
    for f in range(F):
        max_arity = max(max_arity, f_edge_ptr[f + 1] - f_edge_ptr[f])
    ein = np.empty((max_arity, maxc))
    out = np.empty((max_arity, maxc))
    P = np.empty(U.shape[0])
    Z = np.zeros(U.shape[0], dtype=np.int64)
    Zv = np.zeros(V, dtype=np.int64)
    Lnew = L.copy()
    change = np.zeros(E)
    stamp = np.full(V, -1, dtype=np.int64)
    moved = np.zeros(V, dtype=np.bool_)
    done = 0
    residual = np.inf
    verifying = False
    sweep_id = 0
    while True:
        if not verifying and done >= n_sweeps:
            return done, residual, RUNNING
        sweep_id += 1
        # beliefs of the variables of the factors to update, in variable order (memory locality)
        for f in range(F):
            if verifying or active[f]:
                for e in range(f_edge_ptr[f], f_edge_ptr[f + 1]):
                    stamp[edge_var[e]] = sweep_id
        for v in range(V):
            if stamp[v] == sweep_id and not _linear_beliefs(v, var_off, v_ptr, v_edges, edge_off, U, L, P, Z, Zv):
                return done, residual, GAVE_UP
        for f in range(F):
            if not (verifying or active[f]):
                continue
            if not _linear_factor(f, max_mode, relative, f_edge_ptr, edge_var, edge_off, var_off, tab_ptr, lin_tab,
                                  tmin, L, P, Z, Zv, ein, out, Lnew, change):
                return done, residual, GAVE_UP
        worst = 0.0
        if verifying:
            # measured, not applied: converged, or update the factors whose messages are stale
            for f in range(F):
                stale = False
                for e in range(f_edge_ptr[f], f_edge_ptr[f + 1]):
                    worst = max(worst, change[e])
                    stale = stale or change[e] >= tol
                active[f] = stale
            residual = worst
            if worst < tol:
                return done, residual, CONVERGED
            verifying = False
            continue
        for v in range(V):
            moved[v] = False
        for f in range(F):
            if not active[f]:
                continue
            for e in range(f_edge_ptr[f], f_edge_ptr[f + 1]):
                ch = change[e]
                worst = max(worst, ch)
                if ch > eps:
                    moved[edge_var[e]] = True
                for k in range(edge_off[e], edge_off[e + 1]):
                    L[k] = Lnew[k]
        done += 1
        residual = worst
        if worst < tol:
            verifying = True  # the returned messages must satisfy the BP equations, not only have stopped moving
            continue
        if frontier:
            for f in range(F):
                hit = False
                for e in range(f_edge_ptr[f], f_edge_ptr[f + 1]):
                    hit = hit or moved[edge_var[e]]
                active[f] = hit
        else:
            for f in range(F):
                active[f] = True


@nb.njit(cache=True, nogil=True)
def _sync_log(touched, edge_off, L, M):
    """``M = log(L)`` on the edges flagged in ``touched`` (which are cleared)."""
    for e in range(touched.shape[0]):
        if touched[e]:
            touched[e] = False
            for k in range(edge_off[e], edge_off[e + 1]):
                M[k] = np.log(L[k]) if L[k] > 0.0 else -np.inf


@nb.njit(cache=True, nogil=True)
def residual_queue_linear(initial, max_updates, eps, max_mode, g, tmin, U, L, M, relative):
    """:func:`residual_queue` (no damping) on linear messages ``L`` (max 1, kept equal to
    ``exp(M)``: every message written to ``L`` is written to the log messages ``M`` too). Returns
    (updates done, queue emptied, largest change of the last update of every factor updated, the
    factors still queued, gave up): gave up -- the factor at the head of the returned queue is not
    safe in the linear domain (see :data:`BOUND`) or would send an all-zero message; the caller
    goes on in the log domain from ``M``."""
    f_edge_ptr, edge_var, edge_factor, edge_off, var_off, v_ptr, v_edges, tab_ptr, log_tab, lin_tab = g
    F = f_edge_ptr.shape[0] - 1
    E = edge_off.shape[0] - 1
    maxc = 1
    max_arity = 1
    for e in range(E):
        maxc = max(maxc, edge_off[e + 1] - edge_off[e])
    for f in range(F):
        max_arity = max(max_arity, f_edge_ptr[f + 1] - f_edge_ptr[f])
    ein = np.empty((max_arity, maxc))
    out = np.empty((max_arity, maxc))
    change = np.zeros(E)
    touched = np.zeros(E, dtype=np.bool_)
    queue = np.empty(F, dtype=np.int64)
    in_queue = np.zeros(F, dtype=np.bool_)
    last = np.zeros(F)
    head = 0
    size = 0
    for k in range(initial.shape[0]):
        f = initial[k]
        if not in_queue[f]:
            queue[(head + size) % F] = f
            size += 1
            in_queue[f] = True
    updates = 0
    gave_up = False
    while size > 0 and updates < max_updates:
        f = queue[head]
        if not (_linear_inputs_explicit(f, f_edge_ptr, edge_var, edge_off, var_off, v_ptr, v_edges, tmin, U, L, ein)
                and _linear_output(f, max_mode, relative, f_edge_ptr, edge_off, tab_ptr, lin_tab, L, ein, out, L,
                                   change)):
            gave_up = True  # f stays at the head of the queue, its messages unchanged
            break
        head = (head + 1) % F
        size -= 1
        in_queue[f] = False
        updates += 1
        worst = 0.0
        for e in range(f_edge_ptr[f], f_edge_ptr[f + 1]):
            touched[e] = True
            worst = max(worst, change[e])
            if change[e] > eps:
                v = edge_var[e]
                for k in range(v_ptr[v], v_ptr[v + 1]):
                    h = edge_factor[v_edges[k]]
                    if h != f and not in_queue[h]:
                        queue[(head + size) % F] = h
                        size += 1
                        in_queue[h] = True
        last[f] = worst
    _sync_log(touched, edge_off, L, M)
    resid = 0.0
    for f in range(F):
        resid = max(resid, last[f])
    remaining = np.empty(size, dtype=np.int64)
    for k in range(size):
        remaining[k] = queue[(head + k) % F]
    return updates, size == 0, resid, remaining, gave_up


@nb.njit(cache=True, nogil=True)
def verify_linear(factors, max_mode, g, tmin, U, L, relative):
    """:func:`verify` (no damping) on linear messages ``L``: per-edge change each factor's update
    would make, nothing applied. Returns (per-edge change, 0 on edges not checked; largest change;
    safe): not safe -- some factor is not safe in the linear domain or would send an all-zero
    message; the caller verifies in the log domain."""
    f_edge_ptr, edge_var, edge_factor, edge_off, var_off, v_ptr, v_edges, tab_ptr, log_tab, lin_tab = g
    E = edge_off.shape[0] - 1
    maxc = 1
    max_arity = 1
    for e in range(E):
        maxc = max(maxc, edge_off[e + 1] - edge_off[e])
    for f in range(f_edge_ptr.shape[0] - 1):
        max_arity = max(max_arity, f_edge_ptr[f + 1] - f_edge_ptr[f])
    ein = np.empty((max_arity, maxc))
    out = np.empty((max_arity, maxc))
    scratch = np.empty(L.shape[0])
    change = np.zeros(E)
    worst = 0.0
    for q in range(factors.shape[0]):
        f = factors[q]
        if not (_linear_inputs_explicit(f, f_edge_ptr, edge_var, edge_off, var_off, v_ptr, v_edges, tmin, U, L, ein)
                and _linear_output(f, max_mode, relative, f_edge_ptr, edge_off, tab_ptr, lin_tab, L, ein, out,
                                   scratch, change)):
            return change, np.inf, False
        for e in range(f_edge_ptr[f], f_edge_ptr[f + 1]):
            worst = max(worst, change[e])
    return change, worst, True
