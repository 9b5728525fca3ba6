"""Extending a compiled factor graph by appended variables and factors, without recompiling.

Building a map room by room adds a few variables and factors at a time to a large graph; a full
:func:`~semgraph.chaingraph.compiled.compile_graph` per edit costs time proportional to the whole
graph, so the map would be built in quadratic time. :func:`extend_compiled` reads the graph's
structure change log (:meth:`~semgraph.chaingraph.FactorGraph.structure_changes_since`) and appends
the new variables, edges, factor groups and leaf groups to the flat arrays of the previous
compilation (see :mod:`semgraph.chaingraph.compiled` for the layout):

* new variables and their states go after the existing ones (the graph keeps insertion order);
* new BP factors and their edges go after the existing ones, in new stacked groups; new pairwise
  factors with a new degree-one variable become leaf factors, in new leaf groups, as a fresh
  compilation would make them;
* variables that gain their first BP edge join the *core* layout at its end (the core order is then
  no longer sorted by variable index; nothing relies on it);
* groups of one signature are merged when the newer is at least half the size of the older
  (a binary-counter policy: a row is copied O(log n) times in all, and a signature holds
  O(log n) groups).

Anything else -- a removed variable or factor, a new factor on a variable that was summed out as a
leaf, a log that does not reach back far enough -- returns ``None``, and the caller compiles afresh.
The extended form is equivalent to a fresh compilation (same variables, factors, evidence and
leaves; edge and group order may differ), which the tests check against exact inference.
"""

from __future__ import annotations

import copy

import numpy as np

from semgraph.chaingraph.compiled import (
    CompiledGraph,
    CoreLayout,
    FactorGroup,
    LeafGroup,
    _gather_rows,
    _leaf_messages,
    _safe_log,
    _scale,
)
from semgraph.chaingraph.factor_graph import FactorGraph
from semgraph.chaingraph.result import InconsistentEvidenceError

NEG_INF = -np.inf

__all__ = ["extend_compiled"]


def _grown(grow: dict, key: str, arr: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """``concatenate([arr, extra])`` written into a buffer with spare capacity (``grow[key]``, grown
    by half when full), so appending a few entries to a large array copies only those entries. The
    entries of earlier views of the buffer are never written."""
    n, k = arr.shape[0], extra.shape[0]
    slot = grow.get(key)
    ok = (slot is not None and slot[1] == n and slot[0].shape[0] >= n + k and slot[0].dtype == arr.dtype
          and (n == 0 or np.shares_memory(slot[0][:1], arr[:1])))
    if not ok:
        buf = np.empty((max(64, (3 * (n + k)) // 2),) + arr.shape[1:], dtype=arr.dtype)
        buf[:n] = arr
        slot = [buf, n]
        grow[key] = slot
    buf = slot[0]
    buf[n:n + k] = extra
    slot[1] = n + k
    return buf[:n + k]


def _multi_degree(cg: CompiledGraph) -> np.ndarray:
    """Number of non-unary factors (BP and leaf) of every variable (cached on ``cg``)."""
    if cg._multi_degree is None or cg._multi_degree.shape[0] != cg.num_variables:
        deg = cg.degree.copy()
        deg[cg.is_leaf] += 1
        for lg in cg.leaves:
            deg += np.bincount(lg.anchor_var, minlength=deg.shape[0])
        cg._multi_degree = deg
    return cg._multi_degree


def _merge_leaf_groups(a: LeafGroup, b: LeafGroup) -> LeafGroup:
    cat = np.concatenate
    return LeafGroup(a.signature, cat([a.factor_ids, b.factor_ids]), cat([a.anchor_var, b.anchor_var]),
                     cat([a.leaf_var, b.leaf_var]), cat([a.lin, b.lin]), cat([a.log_scale, b.log_scale]),
                     cat([a.leaf_axis, b.leaf_axis]))


def _merge_factor_groups(a: FactorGroup, b: FactorGroup) -> FactorGroup:
    cat = np.concatenate
    return FactorGroup(a.signature, cat([a.factor_ids, b.factor_ids]), cat([a.rows, b.rows]), cat([a.lin, b.lin]),
                       cat([a.log_scale, b.log_scale]), [cat(p) for p in zip(a.var_idx, b.var_idx)],
                       [cat(p) for p in zip(a.edge_idx, b.edge_idx)], [cat(p) for p in zip(a.edges, b.edges)],
                       log_tmin=cat([a.log_tmin, b.log_tmin]), has_zero=bool(a.has_zero or b.has_zero))


def _settle(groups: list, signature: tuple, merge, parallel: list[list] = ()) -> None:
    """Merge the two newest groups of ``signature`` while the older is at most twice the newer
    (``parallel``: lists with one array per group, concatenated alongside)."""
    idx = [i for i, g in enumerate(groups) if g.signature == signature]
    while len(idx) >= 2 and groups[idx[-2]].size <= 2 * groups[idx[-1]].size:
        i, j = idx[-2], idx.pop()
        groups[i] = merge(groups[i], groups[j])
        del groups[j]
        for lst in parallel:
            lst[i] = np.concatenate([lst[i], lst[j]])
            del lst[j]


def extend_compiled(cg: CompiledGraph, graph: FactorGraph, *, leaf_compilation: bool = True) -> CompiledGraph | None:
    """A compiled form of ``graph`` made by appending to ``cg`` (compiled from an earlier state of the
    same graph), or ``None`` when the edits since are not appends (see the module docstring).
    ``cg`` itself is not changed except for spare-capacity buffers beyond its arrays' ends and its
    shared variable index (new names are added; results of earlier runs ignore them)."""
    if cg.static_unary_log is None or cg.unary_log is None:
        return None
    changes = graph.structure_changes_since(cg.structure_version)
    if not changes:
        return None
    new_names: list[str] = []
    new_fids: list[int] = []
    for kind, key in changes:
        if kind == "add_variable":
            new_names.append(key)
        elif kind == "add_factor":
            new_fids.append(int(key))
        else:
            return None  # removals: compile afresh
    V0 = cg.num_variables
    if graph.num_variables != V0 + len(new_names) or len(new_fids) > max(64, graph.num_factors // 4):
        return None
    var_index = cg.var_index
    if any(n in var_index for n in new_names):
        return None
    new_vars = [graph.variable(n) for n in new_names]
    factors = []
    for fid in new_fids:
        f = graph.factor(fid)
        for v in f.scope:
            if graph._variables.get(v.name) != v:
                return None  # let compile_graph report it
        factors.append((fid, f))
    multi0 = _multi_degree(cg)
    is_leaf0 = cg.is_leaf
    # ---------------------------------------------------------------- classify the new factors
    V1 = V0 + len(new_vars)
    index_of = dict(zip(new_names, range(V0, V1)))

    def idx(name: str) -> int:
        i = index_of.get(name)
        return var_index[name] if i is None else i

    unary: list[tuple[int, int]] = []
    multi: list[tuple[int, tuple[int, ...]]] = []
    for fid, f in factors:
        scope = tuple(idx(v.name) for v in f.scope)
        if len(scope) == 1:
            unary.append((fid, scope[0]))
        elif len(scope) > 1:
            if any(v < V0 and is_leaf0[v] for v in scope):
                return None  # a summed-out leaf gains a factor: its leaf factor must become a BP factor
            multi.append((fid, scope))
    multi_deg = np.concatenate([multi0, np.zeros(V1 - V0, dtype=np.int64)])
    for _, scope in multi:
        multi_deg[list(scope)] += 1
    is_leaf = np.concatenate([is_leaf0, np.zeros(V1 - V0, dtype=bool)])
    leaf_of: dict[int, tuple[int, int]] = {}
    if leaf_compilation:
        for fid, scope in multi:
            if len(scope) != 2:
                continue
            a, b = scope
            if multi_deg[b] == 1 and not is_leaf[a]:
                leaf_of[fid] = (a, b)
                is_leaf[b] = True
            elif multi_deg[a] == 1 and not is_leaf[b]:
                leaf_of[fid] = (b, a)
                is_leaf[a] = True
    bp = [(fid, scope) for fid, scope in multi if fid not in leaf_of]

    # ---------------------------------------------------------------- variables and their states
    out = copy.copy(cg)
    out._grow = dict(cg._grow)
    cards_new = np.array([v.cardinality for v in new_vars], dtype=np.int64)
    S0 = cg.n_var_states
    # the variable list, names and index are shared and appended to in place (every reader looks
    # at its first num_variables entries only), unless an earlier extension already appended to them
    if len(cg.variables) == V0:
        out.variables = cg.variables
        out.variables.extend(new_vars)
    else:
        out.variables = cg.variables[:V0] + new_vars
    var_index.update(index_of)  # shared: results of earlier runs only look at their first V0 names
    if cg._names is not None and len(cg._names) == V0:
        out._names = cg._names
        out._names.extend(new_names)
    else:
        out._names = None if cg._names is None else cg._names[:V0] + new_names
    out.cards = _grown(out._grow, "cards", cg.cards, cards_new)
    out.var_offset = _grown(out._grow, "var_offset", cg.var_offset, S0 + np.cumsum(cards_new))
    new_state_var = np.repeat(np.arange(V0, V1, dtype=np.int64), cards_new)
    out.state_var = _grown(out._grow, "state_var", cg.state_var, new_state_var)
    S1 = out.n_var_states
    out.is_leaf = is_leaf
    out._multi_degree = multi_deg
    static_new = np.zeros(S1 - S0)
    touched_old: set[int] = set()
    for fid, v in unary:
        if v < V0:
            touched_old.add(v)  # recomputed by _refresh_vars below
        else:
            lo = out.var_offset[v] - S0
            static_new[lo:lo + out.cards[v]] += _safe_log(graph.factor(fid).table)
    ev_new = static_new.copy()
    for i, name in enumerate(new_names):
        if name in graph.likelihoods or name in graph.evidence:
            lo = out.var_offset[V0 + i] - S0
            ev_new[lo:lo + cards_new[i]] += out._evidence_log_vec(graph, V0 + i)
    out.static_unary_log = _grown(out._grow, "static_unary_log", cg.static_unary_log, static_new)
    out._evidence_unary = _grown(out._grow, "evidence_unary", cg._evidence_unary, ev_new)
    # appended in place (spare capacity); later edits of the old entries go through the edit log
    out.unary_log = _grown(out._grow, "unary_log", cg.unary_log, ev_new)
    unary_log = out._own("unary_log")  # copied while a what-if fork still reads the shared buffer
    if unary:
        out.unary_factor_ids = _grown(out._grow, "unary_factor_ids", cg.unary_factor_ids,
                                      np.array([f for f, _ in unary], dtype=np.int64))
        out.unary_factor_var = _grown(out._grow, "unary_factor_var", cg.unary_factor_var,
                                      np.array([v for _, v in unary], dtype=np.int64))

    # ---------------------------------------------------------------- leaf factors
    out.leaves = list(cg.leaves)
    if not leaf_of and cg._leaf_idx is not None and cg._leaf_idx[0] is cg.leaves and cg._leaf_idx[1] == V0:
        # the same leaf groups: the variables' leaf index carries over, the new variables are no leaves
        _, _, group_of, row_of = cg._leaf_idx
        out._leaf_idx = (out.leaves, V1, np.concatenate([group_of, np.full(V1 - V0, -1, dtype=np.int64)]),
                         np.concatenate([row_of, np.zeros(V1 - V0, dtype=np.int64)]))
    out.leaf_unary_log = list(cg.leaf_unary_log)
    out.leaf_message_log = list(cg.leaf_message_log)
    check_vars = list(range(V0, V1))
    if leaf_of:
        by_sig: dict[tuple[int, int], list[int]] = {}
        for fid, (a, b) in leaf_of.items():
            by_sig.setdefault((int(out.cards[a]), int(out.cards[b])), []).append(fid)
        for sig, fids in sorted(by_sig.items()):
            anchors = np.array([leaf_of[f][0] for f in fids], dtype=np.int64)
            leafs = np.array([leaf_of[f][1] for f in fids], dtype=np.int64)
            axes, tabs = [], []
            for f in fids:
                fac = graph.factor(f)
                leaf_axis = 1 if idx(fac.scope[1].name) == leaf_of[f][1] else 0
                axes.append(leaf_axis)
                tabs.append(fac.table if leaf_axis == 1 else fac.table.T)
            lin, ls = _scale(np.stack(tabs))
            lg = LeafGroup(sig, np.array(fids, dtype=np.int64), anchors, leafs, lin, ls, np.array(axes, dtype=np.int64))
            lu = _gather_rows(out._evidence_unary, out.var_offset, leafs, sig[1])
            msg = _leaf_messages(lg, lu, out.leaf_mode)
            at = (out.var_offset[anchors][:, None] + np.arange(sig[0])[None, :]).ravel()
            out._edits.save(unary_log, at)
            np.add.at(unary_log, at, msg.ravel())
            out.leaves.append(lg)
            out.leaf_unary_log.append(lu)
            out.leaf_message_log.append(msg)
            check_vars.extend(anchors.tolist())
            _settle(out.leaves, sig, _merge_leaf_groups, [out.leaf_unary_log, out.leaf_message_log])
    out.unary_log = unary_log
    if check_vars:
        cv = np.unique(np.array(check_vars, dtype=np.int64))
        cc = out.cards[cv]
        states = np.repeat(out.var_offset[cv], cc) + (np.arange(int(cc.sum())) - np.repeat(np.cumsum(cc) - cc, cc))
        starts = np.concatenate([[0], np.cumsum(cc)[:-1]])
        impossible = np.maximum.reduceat(unary_log[states], starts) == NEG_INF
        if impossible.any():
            bad = [out.variables[int(v)].name for v in cv[impossible][:5]]
            raise InconsistentEvidenceError(
                f"evidence and zero entries of the factors rule out every state of variable(s) {bad}")

    # ---------------------------------------------------------------- BP factors and edges
    F0, E0, ES0 = int(cg.factor_ids.shape[0]), cg.num_edges, cg.n_edge_states
    seq_done = False
    degree = np.concatenate([cg.degree, np.zeros(V1 - V0, dtype=np.int64)])
    out.degree = degree
    out.groups = list(cg.groups)
    if bp:
        arities = np.array([len(s) for _, s in bp], dtype=np.int64)
        En = int(arities.sum())
        edge_var = np.fromiter((v for _, s in bp for v in s), dtype=np.int64, count=En)
        edge_cards = out.cards[edge_var]
        edge_offset = ES0 + np.cumsum(edge_cards)
        edge_state_edge = np.repeat(np.arange(E0, E0 + En, dtype=np.int64), edge_cards)
        first = np.concatenate([[ES0], edge_offset[:-1]])
        within = np.arange(int(edge_cards.sum()), dtype=np.int64) - np.repeat(first - ES0, edge_cards)
        edge_state_var_state = out.var_offset[np.repeat(edge_var, edge_cards)] + within
        gr = out._grow  # appended arrays: spare capacity, so an edit copies only what it adds
        out.factor_ids = _grown(gr, "factor_ids", cg.factor_ids, np.array([f for f, _ in bp], dtype=np.int64))
        out.edge_var = _grown(gr, "edge_var", cg.edge_var, edge_var)
        out.edge_factor = _grown(gr, "edge_factor", cg.edge_factor,
                                 F0 + np.repeat(np.arange(len(bp), dtype=np.int64), arities))
        out.edge_offset = _grown(gr, "edge_offset", cg.edge_offset, edge_offset)
        out.edge_state_var_state = _grown(gr, "edge_state_var_state", cg.edge_state_var_state, edge_state_var_state)
        out.edge_state_edge = _grown(gr, "edge_state_edge", cg.edge_state_edge, edge_state_edge)
        became_core = [v for v in np.unique(edge_var).tolist() if degree[v] == 0]
        np.add.at(degree, edge_var, 1)
        first_edge = E0 + np.concatenate([[0], np.cumsum(arities)[:-1]])
        lin_rows: dict[int, np.ndarray] = {}
        by_sig2: dict[tuple[int, ...], list[int]] = {}
        for row, (_, scope) in enumerate(bp):
            by_sig2.setdefault(tuple(int(out.cards[v]) for v in scope), []).append(row)
        for sig, rows in sorted(by_sig2.items()):
            rows_a = np.array(rows, dtype=np.int64)
            fids = np.array([bp[r][0] for r in rows], dtype=np.int64)
            lin, ls = _scale(np.stack([graph.factor(int(f)).table for f in fids]))
            var_idx, edge_idx, edges = [], [], []
            for i, c in enumerate(sig):
                e = first_edge[rows_a] + i
                edges.append(e)
                var_idx.append(out.edge_var[e])
                edge_idx.append(out.edge_offset[e][:, None] + np.arange(c, dtype=np.int64)[None, :])
            out.groups.append(FactorGroup(sig, fids, F0 + rows_a, lin, ls, var_idx, edge_idx, edges))
            lin_rows.update(zip(rows, lin))
            _settle(out.groups, sig, _merge_factor_groups)
        _extend_core(out, cg, became_core, ES0)
        out._forest = False if cg._forest is False else None  # adding edges never removes a loop
        out._locations = None
        if out._sequential is not None:
            _extend_sequential(out, F0, [lin_rows[r] for r in range(len(bp))])
            seq_done = True
    elif cg._core is not None:
        core = cg._core
        out._core = CoreLayout(core.vars, core.offset, core.states, core.state_var, core.edge_state_core,
                               core.edge_core_var, np.concatenate([core.full_to_core_var,
                                                                   np.full(V1 - V0, -1, dtype=np.int64)]))
    if leaf_of:
        out._locations = None
    if out._sequential is not None and not seq_done:
        _extend_sequential(out, F0, [])
    out.structure_version = graph.structure_version
    if touched_old:
        out._refresh_vars(graph, np.array(sorted(touched_old), dtype=np.int64))
    out.refresh_evidence(graph)
    return out


def _extend_sequential(cg: CompiledGraph, F0: int, new_lin: list[np.ndarray]) -> None:
    """The sequential kernel's flat arrays (:meth:`CompiledGraph.sequential_arrays`, built for the
    first ``F0`` BP factors) extended by the tables ``new_lin`` of BP factors ``F0, F0 + 1, ...``."""
    version, old = cg._sequential
    arrays = dict(old)
    if new_lin:
        sizes = np.array([t.size for t in new_lin], dtype=np.int64)
        arrays["tab_ptr"] = np.concatenate([old["tab_ptr"], old["tab_ptr"][-1] + np.cumsum(sizes)])
        log_new = _safe_log(np.concatenate([t.ravel() for t in new_lin]))
        arrays["log_tab"] = _grown(cg._grow, "log_tab", old["log_tab"], log_new)
        arrays["lin_tab"] = _grown(cg._grow, "lin_tab", old["lin_tab"], np.exp(log_new))
        F = cg.factor_ids.shape[0]
        f_edge_ptr = np.zeros(F + 1, dtype=np.int64)
        np.cumsum(np.bincount(cg.edge_factor, minlength=F), out=f_edge_ptr[1:])
        arrays["f_edge_ptr"] = f_edge_ptr
    arrays["edge_var"], arrays["edge_off"], arrays["var_off"] = cg.edge_var, cg.edge_offset, cg.var_offset
    arrays["v_ptr"], arrays["v_edges"] = _extend_variable_edges(old["v_ptr"], old["v_edges"], cg)
    arrays["core_vars"] = cg.core_layout().vars
    cg._sequential = (version, arrays)


def _extend_variable_edges(v_ptr: np.ndarray, v_edges: np.ndarray, cg: CompiledGraph) -> tuple[np.ndarray, np.ndarray]:
    """The CSR of edges per variable (:func:`~semgraph.chaingraph.sequential_kernel.variable_edges`) of
    ``cg`` from the CSR of its first ``len(v_edges)`` edges: the appended edges (the largest indices)
    go at the end of their variables' runs, as a stable sort by variable would put them."""
    V, E0 = cg.num_variables, int(v_edges.shape[0])
    new_var = cg.edge_var[E0:]
    if v_ptr.shape[0] > V + 1 or E0 > cg.num_edges:
        from semgraph.chaingraph.sequential_kernel import variable_edges

        return variable_edges(cg)
    ptr = np.concatenate([v_ptr, np.full(V + 1 - v_ptr.shape[0], v_ptr[-1], dtype=np.int64)])
    if new_var.shape[0] == 0:
        return ptr, v_edges
    order = np.argsort(new_var, kind="stable")
    edges = np.insert(v_edges, ptr[new_var[order] + 1], E0 + order).astype(np.int64)
    counts = np.bincount(new_var, minlength=V)
    ptr[1:] += np.cumsum(counts)
    return ptr, edges


def _extend_core(self: CompiledGraph, old: CompiledGraph, became_core: list[int], ES0: int) -> None:
    """Core layout of ``self`` (edges appended to ``old``'s): variables in ``became_core`` join it at
    the end. Built afresh when ``old`` had none cached."""
    if old._core is None:
        self._core = None
        return
    core = old._core
    V1 = self.num_variables
    f2c = np.concatenate([core.full_to_core_var, np.full(V1 - core.full_to_core_var.shape[0], -1, dtype=np.int64)])
    Vc0 = int(core.vars.shape[0])
    nc = np.array(became_core, dtype=np.int64)
    cc = self.cards[nc]
    n0 = int(core.offset[-1])
    gr = self._grow
    offset = _grown(gr, "core.offset", core.offset, n0 + np.cumsum(cc))
    within = np.arange(int(cc.sum()), dtype=np.int64) - np.repeat(np.cumsum(cc) - cc, cc)
    states = _grown(gr, "core.states", core.states, np.repeat(self.var_offset[nc], cc) + within)
    state_var = _grown(gr, "core.state_var", core.state_var,
                       Vc0 + np.repeat(np.arange(nc.shape[0], dtype=np.int64), cc))
    f2c[nc] = Vc0 + np.arange(nc.shape[0], dtype=np.int64)
    E0 = int(core.edge_core_var.shape[0])
    new_edge_var = self.edge_var[E0:]
    edge_core_var = _grown(gr, "core.edge_core_var", core.edge_core_var, f2c[new_edge_var])
    ev = self.edge_var[self.edge_state_edge[ES0:]]
    within_e = np.arange(ES0, self.n_edge_states) - self.edge_offset[self.edge_state_edge[ES0:]]
    edge_state_core = _grown(gr, "core.edge_state_core", core.edge_state_core, offset[f2c[ev]] + within_e)
    self._core = CoreLayout(vars=_grown(gr, "core.vars", core.vars, nc), offset=offset, states=states, state_var=state_var,
                            edge_state_core=edge_state_core, edge_core_var=edge_core_var, full_to_core_var=f2c)

