"""Exact inference on a factor graph with a calibrated junction tree (Hugin, in the log domain).

What it computes (:func:`exact_infer`)
-------------------------------------
* every variable marginal (``mode="sum"``) or normalised max-marginal (``mode="max"``); clamped
  variables get their one-hot vector;
* a belief for every factor id: the normalised (max-)marginal table over the factor's scope, axes in the
  factor's order (clamped axes are one-hot);
* ``log_z``: natural log of the partition function with the evidence, i.e. of
  ``sum_x prod_f f(x_f) prod_v L_v(x_v)`` over the assignments that agree with the hard evidence
  (``L_v`` the soft-evidence likelihood vectors). For ``mode="max"`` ``log_z`` is ``nan`` and
  ``details["log_max"]`` holds the log of the largest unnormalised product (the MAP value);
* ``map_assignment``: for ``mode="max"`` a MAP assignment decoded by backtracking through the calibrated
  tree (consistent: it attains ``details["log_max"]``); for ``mode="sum"`` the argmax of each marginal.

Numerics
--------
Hard evidence is applied by slicing the tables (clamped variables never enter a clique). All clique and
separator tables are kept as natural logs (``-inf`` for zeros). Summing out uses a max-shifted
exponential (log-sum-exp), so long chains, hundreds of states and zero entries give neither underflow
nor NaN; ``-inf - -inf`` never occurs (the Hugin division uses ``0/0 = 0``). In the distribute pass a
final clique is exponentiated once, shifted by its maximum, and that table gives both its outputs and its
messages to the children; entries below ~1e-308 of the clique's maximum (posterior probability below
that) flush to zero there. Products inside a clique are vectorised numpy broadcasting; Python loops run
over cliques and factors only. Memory: all clique tables plus one or two clique-sized temporaries --
or, *streamed* (sum mode, the default above :data:`STREAM_ABOVE_ENTRIES` entries or when the stored
tables exceed ``max_total_entries``), only the separator messages: each clique is rebuilt slab by slab
from its factor tables and messages in both passes and never allocated whole
(:mod:`~semgraph.chaingraph.exact_streamed`); the time is then bounded by ``max_work_entries``.

Cost
----
Before allocating anything the junction tree's sizes are checked against ``max_table_entries``
(largest clique) and ``max_total_entries`` (all cliques and separators);
:class:`ExactInferenceTooLarge` names the clique and its size when a limit is exceeded.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from semgraph.chaingraph import exact_streamed
from semgraph.chaingraph.elimination import (
    JunctionTree,
    best_junction_tree,
    junction_tree,
)
from semgraph.chaingraph.exact_streamed import SLAB_TEMPORARIES, expand_to, logsumexp, stream_reduce
from semgraph.chaingraph.factor_graph import FactorGraph
from semgraph.chaingraph.result import InconsistentEvidenceError, InferenceResult

#: Default limit on the entries of the largest clique table (float64; 2**25 = 256 MB).
DEFAULT_MAX_TABLE_ENTRIES = 2**25
#: Default limit on the entries of all clique and separator tables together (1 GB of float64).
DEFAULT_MAX_TOTAL_ENTRIES = 2**27
#: Sum-product on a junction tree of more entries than this is streamed by default (no clique tables;
#: as fast on the UAI 2014 models measured -- CSP_11 9.6 s against 9.9 s stored, ObjectDetection_32
#: 2.2 s against 2.4 s -- with the memory of the separators only).
STREAM_ABOVE_ENTRIES = 2**24
#: Default limit on the entries of all clique tables together (the work of one pass: about a minute of
#: streamed calibration on this project's machines at 2**31).
DEFAULT_MAX_WORK_ENTRIES = 2**31


class ExactInferenceTooLarge(ValueError):
    """The junction tree needed for exact inference exceeds the allowed table size."""


# ---------------------------------------------------------------------------------------------- log ops
def _log(table: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.log(table)


def _reduce(x: np.ndarray, axes: tuple[int, ...], mode: str) -> np.ndarray:
    if not axes:
        return x
    if mode == "max":
        return np.max(x, axis=axes)
    return logsumexp(x, axes)


def _total(x: np.ndarray, mode: str) -> float:
    return float(_reduce(x, tuple(range(x.ndim)), mode)) if x.ndim else float(x)


# ---------------------------------------------------------------------------------------------- data
@dataclass
class _Prepared:
    """Factors reduced by hard evidence, as log tables over free-variable indices (sorted)."""

    free: list[str]  # free variable names, in graph order
    index: dict[str, int]
    cards: list[int]
    tables: list[tuple[tuple[int, ...], np.ndarray]]  # (sorted free indices, log table)
    owner: list[int | None]  # per entry of `tables`: the factor id, or None for soft evidence
    factor_scope: dict[int, tuple[int, ...]]  # factor id -> sorted free indices of its scope
    log_const: float


def _prepare(graph: FactorGraph) -> _Prepared:
    clamped = dict(graph.evidence)
    free = [n for n in graph.variable_names if n not in clamped]
    index = {n: i for i, n in enumerate(free)}
    cards = [graph.variable(n).cardinality for n in free]
    tables: list[tuple[tuple[int, ...], np.ndarray]] = []
    owner: list[int | None] = []
    factor_scope: dict[int, tuple[int, ...]] = {}
    log_const = 0.0
    for fid, f in graph.iter_factors():
        idx: list[object] = []
        keep: list[int] = []
        for v in f.scope:
            if v.name in clamped:
                idx.append(clamped[v.name])
            else:
                idx.append(slice(None))
                keep.append(index[v.name])
        t = f.table[tuple(idx)]
        order = sorted(range(len(keep)), key=lambda a: keep[a])
        scope = tuple(keep[a] for a in order)
        t = np.transpose(t, order) if order != list(range(len(keep))) else t
        factor_scope[fid] = scope
        if not scope:
            value = float(t)
            if value <= 0.0:
                ev = {v.name: graph.evidence[v.name] for v in f.scope}
                raise InconsistentEvidenceError(
                    f"factor {fid} {f!r} is zero at the hard evidence {ev}: the evidence has probability 0"
                )
            log_const += math.log(value)
            continue
        if not np.any(t > 0):
            ev = {v.name: graph.evidence[v.name] for v in f.scope if v.name in clamped}
            raise InconsistentEvidenceError(
                f"factor {fid} {f!r} is zero everywhere"
                + (f" given the hard evidence {ev}" if ev else "")
                + ": the model has probability 0"
            )
        tables.append((scope, _log(np.asarray(t, dtype=np.float64))))
        owner.append(fid)
    for name, lik in graph.likelihoods.items():
        lik = np.asarray(lik, dtype=np.float64)
        if name in clamped:
            value = float(lik[clamped[name]])
            if value <= 0.0:
                raise InconsistentEvidenceError(
                    f"variable {name!r} is clamped to state {clamped[name]} where its soft-evidence "
                    f"likelihood is 0: the evidence has probability 0"
                )
            log_const += math.log(value)
        else:
            tables.append(((index[name],), _log(lik)))
            owner.append(None)
    return _Prepared(free, index, cards, tables, owner, factor_scope, log_const)


def _axes_out(clique: Sequence[int], keep: Sequence[int]) -> tuple[int, ...]:
    ks = set(keep)
    return tuple(k for k, v in enumerate(clique) if v not in ks)


# ---------------------------------------------------------------------------------------------- main
def exact_infer(
    graph: FactorGraph,
    mode: str = "sum",
    max_table_entries: int = DEFAULT_MAX_TABLE_ENTRIES,
    max_total_entries: int = DEFAULT_MAX_TOTAL_ENTRIES,
    order: Sequence[str] | None = None,
    factor_beliefs: bool = True,
    max_work_entries: int = DEFAULT_MAX_WORK_ENTRIES,
    streamed: bool | None = None,
) -> InferenceResult:
    """Exact marginals, factor beliefs, log Z and (``mode="max"``) a MAP assignment; see the module docs.

    Parameters
    ----------
    graph:
        The factor graph with its hard evidence (``graph.evidence``) and soft evidence
        (``graph.likelihoods``).
    mode:
        ``"sum"`` (marginals) or ``"max"`` (max-marginals and MAP).
    max_table_entries, max_total_entries:
        Size limits (float64 entries) on the largest clique and on the tables held in memory at once
        (all clique and separator tables; streamed: the separators twice and a few slabs);
        :class:`ExactInferenceTooLarge` is raised before any allocation when exceeded.
    max_work_entries:
        Limit on the entries of all clique tables together (the work of a pass; bounds the time).
    streamed:
        Sum mode only: calibrate without clique tables, each clique rebuilt slab by slab in both
        passes (:mod:`~semgraph.chaingraph.exact_streamed`; about the time of the stored tables on the
        UAI 2014 models measured, memory of the separators only). ``None`` (default): streamed exactly when the stored tables exceed
        ``max_total_entries`` (or :data:`STREAM_ABOVE_ENTRIES`) and the streamed ones do not;
        ``details["streamed"]`` says which ran.
    order:
        Elimination order of the free variables (names); default: the best of min-fill and weighted
        min-fill.
    factor_beliefs:
        Compute the factor beliefs (skip to save time on graphs with many factors).

    Raises
    ------
    InconsistentEvidenceError
        The evidence (with the zeros of the tables) has probability zero.
    ExactInferenceTooLarge
        The junction tree exceeds a size limit.
    """
    if mode not in ("sum", "max"):
        raise ValueError(f"exact_infer: mode must be 'sum' or 'max', got {mode!r}")
    t0 = time.perf_counter()
    graph.check()
    prep = _prepare(graph)
    if order is None:
        jt, _ = best_junction_tree(graph)
    else:
        jt = junction_tree(graph, order)
    if streamed and mode != "sum":
        raise ValueError("exact_infer: streamed calibration is for mode='sum' only")
    if streamed is None:
        streamed = (mode == "sum" and jt.total_table_entries > min(max_total_entries, STREAM_ABOVE_ENTRIES)
                    and streamed_entries(jt) <= max_total_entries)
    _check_size(jt, max_table_entries, max_total_entries, max_work_entries, bool(streamed))

    cliques = [tuple(prep.index[n] for n in c) for c in jt.cliques]
    ncl = len(cliques)
    holders: dict[int, list[int]] = {}
    for k, c in enumerate(cliques):
        for v in c:
            holders.setdefault(v, []).append(k)
    size = [math.prod(prep.cards[v] for v in c) for c in cliques]

    def smallest_holder(scope: Sequence[int]) -> int:
        cand = set(holders[scope[0]])
        for v in scope[1:]:
            cand &= set(holders[v])
        return min(cand, key=lambda k: (size[k], k))

    # --- assign tables to cliques, merging tables whose scope is inside another's first
    assigned: list[list[int]] = [[] for _ in range(ncl)]
    for t_id, (scope, _) in enumerate(prep.tables):
        assigned[smallest_holder(scope)].append(t_id)
    pieces: list[list[tuple[tuple[int, ...], np.ndarray]]] = []
    for k in range(ncl):
        buckets: list[tuple[tuple[int, ...], np.ndarray]] = []
        for t_id in sorted(assigned[k], key=lambda i: (-len(prep.tables[i][0]), i)):
            scope, tab = prep.tables[t_id]
            for b, (bscope, btab) in enumerate(buckets):
                if set(scope) <= set(bscope):
                    buckets[b] = (bscope, btab + expand_to(scope, tab, bscope))
                    break
            else:
                buckets.append((scope, np.array(tab, dtype=np.float64)))
        pieces.append(buckets)

    # --- rooted forest: BFS from the lowest clique index of each tree
    nbrs: list[list[int]] = [[] for _ in range(ncl)]
    for a, b in jt.edges:
        nbrs[a].append(b)
        nbrs[b].append(a)
    parent = [-1] * ncl
    bfs: list[int] = []
    roots: list[int] = []
    seen = [False] * ncl
    for r in range(ncl):
        if seen[r]:
            continue
        roots.append(r)
        seen[r] = True
        queue = deque([r])
        while queue:
            k = queue.popleft()
            bfs.append(k)
            for m in sorted(nbrs[k]):
                if not seen[m]:
                    seen[m] = True
                    parent[m] = k
                    queue.append(m)
    sep: list[tuple[int, ...]] = [()] * ncl  # separator with the parent (sorted free indices)
    for k in range(ncl):
        if parent[k] >= 0:
            ps = set(cliques[parent[k]])
            sep[k] = tuple(v for v in cliques[k] if v in ps)
    children: list[list[int]] = [[] for _ in range(ncl)]
    for k in bfs:
        if parent[k] >= 0:
            children[parent[k]].append(k)

    # --- which clique serves each output: the smallest clique holding the scope
    homes: list[list[tuple[str, object]]] = [[] for _ in range(ncl)]
    for name in graph.variable_names:
        if name not in graph.evidence:
            homes[smallest_holder((prep.index[name],))].append(("var", name))
    if factor_beliefs:
        for fid in graph.factor_ids:
            if prep.factor_scope[fid]:
                homes[smallest_holder(prep.factor_scope[fid])].append(("factor", fid))

    if streamed:
        log_comp, free_tables = _streamed_calibration(
            graph, prep, cliques, pieces, bfs, parent, roots, sep, children, homes)
    else:
        log_comp, free_tables, pot = _stored_calibration(
            graph, prep, cliques, pieces, bfs, parent, roots, sep, children, homes, mode)
    log_total = prep.log_const + float(sum(log_comp))

    marginals: dict[str, np.ndarray] = {}
    for name in graph.variable_names:
        var = graph.variable(name)
        if name in graph.evidence:
            vec = np.zeros(var.cardinality)
            vec[graph.evidence[name]] = 1.0
        else:
            vec = free_tables[("var", name)]
        marginals[name] = vec

    beliefs: dict[int, np.ndarray] = {}
    if factor_beliefs:
        for fid, f in graph.iter_factors():
            scope = prep.factor_scope[fid]
            free_table = free_tables[("factor", fid)] if scope else np.ones(())
            beliefs[fid] = _embed_belief(graph, f, prep, scope, free_table)

    details: dict = {
        "mode": mode,
        "treewidth": jt.treewidth,
        "max_clique_states": jt.max_clique_states,
        "total_table_entries": jt.total_table_entries,
        "num_cliques": ncl,
        "streamed": bool(streamed),
    }
    if mode == "max":
        assignment = _decode(graph, prep, cliques, pot, bfs, parent)
        details["log_max"] = log_total
        log_z = float("nan")
    else:
        assignment = {n: int(np.argmax(p)) for n, p in marginals.items()}
        log_z = log_total
    return InferenceResult(
        marginals=marginals,
        factor_beliefs=beliefs,
        log_z=log_z,
        map_assignment=assignment,
        iterations=1,
        residual=0.0,
        converged=True,
        method="exact",
        seconds=time.perf_counter() - t0,
        details=details,
        states=graph.variables_by_name,
    )


# ---------------------------------------------------------------------------------------------- calibration
def _zero_component(graph, prep: _Prepared, r, bfs, parent, cliques, roots) -> InconsistentEvidenceError:
    names = [prep.free[v] for v in _component_vars(r, bfs, parent, cliques, roots)]
    return InconsistentEvidenceError(
        "the evidence has probability 0: the partition function of the component with variables "
        f"{names[:12]}{' ...' if len(names) > 12 else ''} is zero "
        f"(hard evidence {dict(list(graph.evidence.items())[:12])})"
    )


def _output_scope(prep: _Prepared, key: tuple[str, object]) -> tuple[int, ...]:
    return (prep.index[key[1]],) if key[0] == "var" else prep.factor_scope[key[1]]


def _stored_calibration(graph, prep, cliques, pieces, bfs, parent, roots, sep, children, homes, mode):
    """Hugin on stored clique tables: (log Z per component, normalised output tables, clique tables)."""
    ncl = len(cliques)
    pot: list[np.ndarray] = []
    for k, c in enumerate(cliques):
        arr = np.zeros(tuple(prep.cards[v] for v in c))
        for bscope, btab in pieces[k]:
            arr += expand_to(bscope, btab, c)
        pot.append(arr)

    # --- collect (leaves to roots)
    msg: list[np.ndarray | None] = [None] * ncl  # upward separator messages (log)
    for k in reversed(bfs):
        p = parent[k]
        if p < 0:
            continue
        m = _reduce(pot[k], _axes_out(cliques[k], sep[k]), mode)
        msg[k] = m
        pot[p] += expand_to(sep[k], m, cliques[p])

    log_comp = []
    for r in roots:
        lz = _total(pot[r], mode)
        if lz == -math.inf:
            raise _zero_component(graph, prep, r, bfs, parent, cliques, roots)
        log_comp.append(lz)

    # --- distribute (roots to leaves), Hugin update with 0/0 = 0. A clique is final once its parent's
    # message is in; its max-shifted linear table e = exp(b - max b) then serves its outputs and (sum
    # mode) its messages to the children, and is dropped.
    free_tables: dict[tuple[str, object], np.ndarray] = {}
    down: dict[int, np.ndarray] = {}
    for k in bfs:
        if parent[k] >= 0:
            new = down.pop(k)
            old = msg[k]
            old_safe = np.where(np.isfinite(old), old, 0.0)
            pot[k] += expand_to(sep[k], new - old_safe, cliques[k])
            msg[k] = None
        if not homes[k] and not children[k]:
            continue
        top = float(np.max(pot[k]))
        e = pot[k] - top
        np.exp(e, out=e)
        for key in homes[k]:
            axes = _axes_out(cliques[k], _output_scope(prep, key))
            m = (np.max(e, axis=axes) if mode == "max" else np.sum(e, axis=axes)) if axes else e
            free_tables[key] = m / m.sum()
        for c in children[k]:
            axes = _axes_out(cliques[k], sep[c])
            if mode == "max":
                down[c] = _reduce(pot[k], axes, "max")
            else:
                down[c] = _log(np.sum(e, axis=axes) if axes else e) + top
        del e
    return log_comp, free_tables, pot


def _streamed_calibration(graph, prep, cliques, pieces, bfs, parent, roots, sep, children, homes):
    """Sum-product Hugin without clique tables (:mod:`~semgraph.chaingraph.exact_streamed`): each clique
    is rebuilt slab by slab from its factor tables and separator messages, once per pass."""
    ncl = len(cliques)
    shapes = [tuple(prep.cards[v] for v in c) for c in cliques]
    msg: list[np.ndarray | None] = [None] * ncl
    comp: dict[int, float] = {}

    def collected(k: int) -> list[tuple[tuple[int, ...], np.ndarray]]:
        """Clique ``k``'s factor tables and its children's upward messages."""
        return list(pieces[k]) + [(sep[c], msg[c]) for c in children[k]]

    for k in reversed(bfs):
        own = collected(k)
        target = sep[k] if parent[k] >= 0 else ()
        (out,) = stream_reduce(shapes[k], cliques[k], own, [target], rows="exact")
        if parent[k] >= 0:
            msg[k] = out
        else:
            lz = float(out)
            if lz == -math.inf:
                raise _zero_component(graph, prep, k, bfs, parent, cliques, roots)
            comp[k] = lz
    log_comp = [comp[r] for r in roots]

    free_tables: dict[tuple[str, object], np.ndarray] = {}
    down: dict[int, np.ndarray] = {}
    for k in bfs:
        if not homes[k] and not children[k]:
            continue
        own = collected(k)
        if parent[k] >= 0:
            old = msg[k]
            own.append((sep[k], down.pop(k) - np.where(np.isfinite(old), old, 0.0)))
        targets = [_output_scope(prep, key) for key in homes[k]] + [sep[c] for c in children[k]]
        outs = stream_reduce(shapes[k], cliques[k], own, targets, rows="shared")
        for key, t in zip(homes[k], outs):
            m = np.exp(t - np.max(t)) if t.ndim else np.ones(())
            free_tables[key] = m / m.sum()
        for c, t in zip(children[k], outs[len(homes[k]):]):
            down[c] = t
    return log_comp, free_tables


def streamed_entries_for(separator_entries: int, max_clique_states: int) -> int:
    """Table entries streamed exact inference holds at once: every separator twice (upward and downward
    messages) and a few slabs (of at most the largest clique)."""
    return 2 * separator_entries + SLAB_TEMPORARIES * min(exact_streamed.SLAB_ENTRIES, max_clique_states)


def streamed_entries(jt: JunctionTree) -> int:
    """:func:`streamed_entries_for` of a junction tree."""
    if not jt.cliques:
        return 0
    return streamed_entries_for(jt.separator_entries, jt.max_clique_states)


def _check_size(jt: JunctionTree, max_table_entries: int, max_total_entries: int,
                max_work_entries: int = DEFAULT_MAX_WORK_ENTRIES, streamed: bool = False) -> None:
    if not jt.cliques:
        return
    k = max(range(len(jt.cliques)), key=jt.clique_entries)
    biggest = jt.clique_entries(k)
    if biggest > max_table_entries:
        clique = jt.cliques[k]
        raise ExactInferenceTooLarge(
            f"exact inference needs a clique of {len(clique)} variables with {biggest:,} table entries "
            f"({biggest * 8 / 2**20:,.0f} MiB; treewidth {jt.treewidth}), above max_table_entries="
            f"{max_table_entries:,}; clique: {list(clique[:12])}{' ...' if len(clique) > 12 else ''}"
        )
    total = streamed_entries(jt) if streamed else jt.total_table_entries
    if total > max_total_entries:
        what = "streamed separator and slab" if streamed else "clique and separator"
        raise ExactInferenceTooLarge(
            f"exact inference needs {total:,} {what} table entries in memory for {len(jt.cliques)} cliques "
            f"({total * 8 / 2**20:,.0f} MiB; largest clique {biggest:,} entries, treewidth {jt.treewidth}), "
            f"above max_total_entries={max_total_entries:,}"
        )
    work = jt.clique_table_entries
    if work > max_work_entries:
        raise ExactInferenceTooLarge(
            f"exact inference needs {work:,} clique table entries per pass ({len(jt.cliques)} cliques, "
            f"largest {biggest:,}, treewidth {jt.treewidth}), above max_work_entries={max_work_entries:,}"
        )


def _component_vars(root, bfs, parent, cliques, roots) -> list[int]:
    top = {}
    for k in bfs:
        top[k] = k if parent[k] < 0 else top[parent[k]]
    out: set[int] = set()
    for k, r in top.items():
        if r == root:
            out.update(cliques[k])
    return sorted(out)


def _embed_belief(graph, f, prep: _Prepared, scope: tuple[int, ...], free_table: np.ndarray) -> np.ndarray:
    """Full-scope belief (factor axis order) from the belief over the free variables (sorted axes)."""
    free_axes = [a for a, v in enumerate(f.scope) if v.name not in graph.evidence]
    # free_table axes follow `scope` (sorted indices); bring them to the factor's order
    ranks = [prep.index[f.scope[a].name] for a in free_axes]
    perm = [scope.index(r) for r in ranks]
    t = np.transpose(free_table, perm) if perm != list(range(len(perm))) else free_table
    out = np.zeros(f.cardinalities)
    idx: list[object] = []
    for v in f.scope:
        idx.append(graph.evidence[v.name] if v.name in graph.evidence else slice(None))
    out[tuple(idx)] = t
    return out


def _decode(graph, prep: _Prepared, cliques, pot, bfs, parent) -> dict[str, int]:
    """MAP assignment by backtracking through the calibrated max-product tree (parents first)."""
    value: dict[int, int] = {}
    for k in bfs:
        c = cliques[k]
        idx = tuple(value[v] if v in value else slice(None) for v in c)
        sub = pot[k][idx]
        rest = [v for v in c if v not in value]
        if rest:
            best = np.unravel_index(int(np.argmax(sub)), sub.shape)
            for v, s in zip(rest, best):
                value[v] = int(s)
    out = {}
    for name in graph.variable_names:
        out[name] = int(graph.evidence[name]) if name in graph.evidence else value[prep.index[name]]
    return out
