"""Compilation of a :class:`FactorGraph` into flat index arrays for vectorised belief propagation.

(Length: one data layout and the one function that builds it; the layout is documented once, here,
for every kernel that reads it -- the incremental extension lives in :mod:`~.incremental`.)

Layout (in the spirit of PGMax's flat arrays)
---------------------------------------------
* **Variable states** are concatenated: variable ``v`` owns entries
  ``var_offset[v] : var_offset[v + 1]`` of every per-variable-state array (size ``n_var_states``).
* **Edges** join a non-unary factor to one variable of its scope. Edge ``e`` owns entries
  ``edge_offset[e] : edge_offset[e + 1]`` of the flat message array (size ``n_edge_states``);
  ``edge_state_var_state[s]`` maps an edge-state entry to its variable-state entry.
* **Factor groups**: non-unary factors with the same cardinality signature (the tuple of their
  scope's cardinalities, in scope order) are stacked; a group holds a ``(K, c_0, ..., c_{n-1})`` table
  scaled so each factor's largest entry is 1 (the log of the scale kept apart), and, per axis ``i``, a
  ``(K, c_i)`` array of edge-state indices. Messages of a whole group are computed by a few dense
  numpy operations; the only Python loop is over groups.
* **Unary factors, hard and soft evidence** are folded into one log-potential per variable state
  (``unary_log``; ``-inf`` for impossible states), never into messages.
* **Leaf compilation**: a variable whose only non-unary factor is pairwise (a property with only soft
  evidence, say) is summed out into a unary message on its neighbour before BP; its marginal is
  recovered exactly afterwards (:mod:`semgraph.chaingraph.bp`).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np

from semgraph.chaingraph.edit_log import EditLog
from semgraph.chaingraph.factor import FactorError
from semgraph.chaingraph.factor_graph import FactorGraph
from semgraph.chaingraph.result import InconsistentEvidenceError

NEG_INF = -np.inf


def _safe_log(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.log(x)


@dataclass
class FactorGroup:
    """Non-unary factors sharing one cardinality signature, stacked for batched message updates."""

    signature: tuple[int, ...]
    factor_ids: np.ndarray  # (K,) ids in the FactorGraph
    rows: np.ndarray  # (K,) positions of these factors in CompiledGraph.factor_ids
    lin: np.ndarray  # (K, *signature) table / max(table)   (max entry 1; zeros kept)
    log_scale: np.ndarray  # (K,) log max(table)
    var_idx: list[np.ndarray]  # per axis: (K,) variable index
    edge_idx: list[np.ndarray]  # per axis: (K, c_i) flat edge-state indices
    edges: list[np.ndarray]  # per axis: (K,) edge index
    log_tmin: np.ndarray | None = None  # (K,) log of the smallest positive entry of each scaled table
    _log_lin: np.ndarray | None = None  # log(lin), built on first need

    has_zero: bool | None = None  # some table entry is exactly 0 (a deterministic constraint)

    def __post_init__(self) -> None:
        if self.log_tmin is None:
            self.log_tmin = log_min_positive(self.lin)
        if self.has_zero is None:
            self.has_zero = bool((self.lin == 0).any())

    @property
    def log_lin(self) -> np.ndarray:
        """``log(lin)`` (``-inf`` at zero entries), cached; for the log-domain fallback."""
        if self._log_lin is None:
            self._log_lin = _safe_log(self.lin)
        return self._log_lin

    def table_changed(self, row: int) -> None:
        """Row ``row`` of ``lin`` was replaced: refresh the cached derived arrays."""
        self.log_tmin[row] = log_min_positive(self.lin[row:row + 1])[0]
        self.has_zero = bool((self.lin == 0).any())
        self._log_lin = None

    @property
    def arity(self) -> int:
        return len(self.signature)

    @property
    def size(self) -> int:
        return int(self.factor_ids.shape[0])


@dataclass
class LeafGroup:
    """Pairwise factors ``psi(anchor, leaf)`` whose ``leaf`` variable is summed out before BP.

    ``lin`` is stored with axes (K, c_anchor, c_leaf) whatever the factor's own axis order;
    ``leaf_axis`` records where the leaf sat in the factor (for factor beliefs).
    """

    signature: tuple[int, int]  # (c_anchor, c_leaf)
    factor_ids: np.ndarray  # (K,)
    anchor_var: np.ndarray  # (K,)
    leaf_var: np.ndarray  # (K,)
    lin: np.ndarray  # (K, c_anchor, c_leaf), max entry 1
    log_scale: np.ndarray  # (K,)
    leaf_axis: np.ndarray  # (K,) 0 or 1: the leaf's axis in the original factor

    @property
    def size(self) -> int:
        return int(self.factor_ids.shape[0])


@dataclass
class CoreLayout:
    """Flat layout restricted to the *core* variables (those with BP edges)."""

    vars: np.ndarray  # (Vc,) variable indices
    offset: np.ndarray  # (Vc + 1,)
    states: np.ndarray  # (n_core_states,) indices into the full variable-state array
    state_var: np.ndarray  # (n_core_states,) core-variable index of each core state
    edge_state_core: np.ndarray  # (n_edge_states,) core state of each edge state
    edge_core_var: np.ndarray  # (E,) core-variable index of each edge
    full_to_core_var: np.ndarray  # (V,) core index of each variable, -1 if not core


@dataclass
class CompiledGraph:
    """Flat-array form of a factor graph (see the module docstring for the layout)."""

    variables: list
    var_index: dict[str, int]
    cards: np.ndarray  # (V,)
    var_offset: np.ndarray  # (V + 1,)
    state_var: np.ndarray  # (n_var_states,) variable of each variable-state entry
    factor_ids: np.ndarray  # (F,) ids of the non-unary, non-leaf factors (BP factors)
    edge_var: np.ndarray  # (E,)
    edge_factor: np.ndarray  # (E,) position in factor_ids
    edge_offset: np.ndarray  # (E + 1,)
    edge_state_var_state: np.ndarray  # (n_edge_states,)
    edge_state_edge: np.ndarray  # (n_edge_states,)
    groups: list[FactorGroup]
    leaves: list[LeafGroup]
    unary_factor_ids: np.ndarray  # (U,)
    unary_factor_var: np.ndarray  # (U,)
    degree: np.ndarray  # (V,) number of BP (non-unary, non-leaf) factors per variable
    is_leaf: np.ndarray  # (V,) bool
    structure_version: int
    # evidence-dependent parts (filled by refresh_evidence)
    static_unary_log: np.ndarray = field(default=None)  # (n_var_states,) log prod of unary factors
    unary_log: np.ndarray = field(default=None)  # (n_var_states,) static + evidence + leaf messages
    leaf_unary_log: list[np.ndarray] = field(default_factory=list)  # per leaf group (K, c_leaf)
    leaf_message_log: list[np.ndarray] = field(default_factory=list)  # per leaf group (K, c_anchor)
    evidence_version: int = -1
    tables_changed: bool = False  # a BP factor's table was replaced since the last BP run
    table_version: int = 0  # bumped whenever a BP factor's table is replaced
    _sequential: tuple | None = None  # (table_version, arrays) for the sequential kernel
    leaf_mode: str = "sum"  # leaf messages sum ("sum") or maximise ("max") the leaf out
    _core: CoreLayout | None = None
    _names: list | None = None
    _locations: dict | None = None
    _forest: bool | None = None  # core_is_forest() cache
    _multi_degree: np.ndarray | None = None  # (V,) non-unary factors per variable (BP and leaf), cached
    _leaf_idx: tuple | None = None  # (leaves list, V, (V,) leaf group of each variable or -1, (V,) its row)
    _grow: dict = field(default_factory=dict)  # spare-capacity buffers of appended arrays (incremental.py)
    #: compiled graphs that may share this one's evidence arrays (what-if forks and their base,
    #: :func:`semgraph.chaingraph.fork.fork_engine`): an array still held by a living sharer is
    #: copied before this graph writes into it (copy-on-write), see :meth:`_own` / :meth:`_own_leaf`
    _sharers: list = field(default_factory=list)  # weak references
    #: undo records of in-place edits of the evidence arrays (shared with extended compilations and
    #: forks): results of earlier runs read the values of their run from it (:mod:`.edit_log`)
    _edits: EditLog = field(default_factory=EditLog)

    # ------------------------------------------------------------------ sizes
    @property
    def names(self) -> list[str]:
        if self._names is None:
            self._names = [v.name for v in self.variables]
        return self._names

    @property
    def num_variables(self) -> int:
        return int(self.cards.shape[0])

    @property
    def n_var_states(self) -> int:
        return int(self.var_offset[-1])

    @property
    def n_edge_states(self) -> int:
        return int(self.edge_offset[-1])

    @property
    def num_edges(self) -> int:
        return int(self.edge_var.shape[0])

    def var_slice(self, v: int) -> slice:
        return slice(int(self.var_offset[v]), int(self.var_offset[v + 1]))

    # ------------------------------------------------------------------ copy-on-write
    def share_with(self, other: CompiledGraph) -> None:
        """Record that ``other`` shares (some of) this graph's evidence arrays, and vice versa."""
        self._sharers = [*self._live_sharers(), weakref.ref(other)]
        other._sharers = [*other._live_sharers(), weakref.ref(self)]

    def _live_sharers(self) -> list:
        return [r for r in self._sharers if r() is not None]

    def _sharer_graphs(self) -> list:
        return [g for g in (r() for r in self._sharers) if g is not None]

    def _own(self, name: str) -> np.ndarray:
        """The evidence array ``name``, copied first if a living sharer holds it or a view of the same
        memory (an extended compilation's arrays are longer views of its predecessor's buffers)."""
        arr = getattr(self, name)
        if any(_same_memory(getattr(o, name, None), arr) for o in self._sharer_graphs()):
            arr = arr.copy()
            setattr(self, name, arr)
        return arr

    def _own_leaf(self, gi: int) -> None:
        """Make leaf group ``gi``'s ``leaf_unary_log`` / ``leaf_message_log`` rows this graph's own."""
        for name in ("leaf_unary_log", "leaf_message_log"):
            lst = getattr(self, name)
            arr = lst[gi]
            if any(any(_same_memory(a, arr) for a in getattr(o, name)) for o in self._sharer_graphs()):
                if any(getattr(o, name) is lst for o in self._sharer_graphs()):
                    lst = list(lst)
                    setattr(self, name, lst)
                lst[gi] = arr.copy()

    # ------------------------------------------------------------------ evidence
    def refresh_evidence(self, graph: FactorGraph) -> bool:
        """Bring the evidence-dependent arrays up to date with ``graph``; returns True if anything
        changed. Only the variables and factors named in the graph's change log are recomputed."""
        if graph.structure_version != self.structure_version:
            raise FactorError("the factor graph's structure changed since compilation; compile it again")
        if self.static_unary_log is not None and graph.evidence_version == self.evidence_version:
            return False
        changes = None if self.static_unary_log is None else graph.evidence_changes_since(self.evidence_version)
        if changes is None or len(changes) > max(64, self.num_variables // 4):
            self._refresh_all(graph)
        else:
            vars_touched: set[int] = set()
            for kind, key in changes:
                if kind == "table":
                    f = graph.factor(key)
                    if len(f.scope) != 1:
                        # a non-unary table changed: refresh that factor's group row
                        self._refresh_table(graph, key)
                        continue
                    vars_touched.add(self.var_index[f.scope[0].name])
                elif key is None:
                    self._refresh_all(graph)
                    vars_touched.clear()
                    break
                else:
                    vars_touched.add(self.var_index[key])
            if vars_touched:
                self._refresh_vars(graph, np.fromiter(sorted(vars_touched), dtype=np.int64))
        self.evidence_version = graph.evidence_version
        return True

    def _unary_of_vars(self, graph: FactorGraph, vars_: np.ndarray) -> None:
        """Recompute static_unary_log for ``vars_`` from their unary factors (written, and copied
        first when shared, only where it changed: an evidence edit leaves it as it is)."""
        for v in vars_:
            sl = self.var_slice(int(v))
            acc = np.zeros(int(self.cards[v]))
            for fid in graph.factors_of(self.variables[int(v)].name):
                f = graph.factor(fid)
                if len(f.scope) == 1:
                    acc = acc + _safe_log(f.table)
            if not np.array_equal(self.static_unary_log[sl], acc):
                static = self._own("static_unary_log")
                self._edits.save(static, np.arange(sl.start, sl.stop))
                static[sl] = acc

    def _evidence_log_vec(self, graph: FactorGraph, v: int) -> np.ndarray:
        name = self.variables[v].name
        vec = np.zeros(int(self.cards[v]))
        if name in graph.likelihoods:
            vec = vec + _safe_log(graph.likelihoods[name])
        if name in graph.evidence:
            clamp = np.full(int(self.cards[v]), NEG_INF)
            clamp[graph.evidence[name]] = 0.0
            vec = vec + clamp
        return vec

    def _refresh_all(self, graph: FactorGraph) -> None:
        n = self.n_var_states
        static = np.zeros(n)
        if self.unary_factor_ids.size:
            # vectorised over unary factors: group by cardinality
            for fid, v in zip(self.unary_factor_ids.tolist(), self.unary_factor_var.tolist()):
                sl = self.var_slice(v)
                static[sl] += _safe_log(graph.factor(fid).table)
        self.static_unary_log = static
        unary = static.copy()
        for name in set(graph.evidence) | set(graph.likelihoods):
            v = self.var_index[name]
            unary[self.var_slice(v)] += self._evidence_log_vec(graph, v)
        self._evidence_unary = unary  # static + evidence (before leaf messages)
        self.leaf_unary_log = []
        self.leaf_message_log = []
        for lg in self.leaves:
            lu = _gather_rows(unary, self.var_offset, lg.leaf_var, lg.signature[1])
            self.leaf_unary_log.append(lu)
            self.leaf_message_log.append(_leaf_messages(lg, lu, self.leaf_mode))
        self._assemble_unary()

    def _refresh_vars(self, graph: FactorGraph, vars_: np.ndarray) -> None:
        """Evidence or unary tables of ``vars_`` changed: update their unary, the leaf messages of
        the leaves among them, and the anchors' unary -- by adding the changes while all values
        involved are finite, by re-assembling the affected variables' segments otherwise (hard
        evidence, zeros)."""
        self._unary_of_vars(graph, vars_)
        ev_unary = self._own("_evidence_unary")
        states = np.concatenate([np.arange(self.var_offset[v], self.var_offset[v + 1]) for v in vars_.tolist()])
        old_ev = ev_unary[states].copy()
        self._edits.save(ev_unary, states)
        for v in vars_.tolist():
            sl = self.var_slice(v)
            ev_unary[sl] = self.static_unary_log[sl] + self._evidence_log_vec(graph, v)
        new_ev = ev_unary[states]
        finite = bool(np.isfinite(old_ev).all() and np.isfinite(new_ev).all())
        deltas: list[tuple[np.ndarray, np.ndarray]] = [(states, new_ev - old_ev)] if finite else []
        affected = [vars_]  # variables whose unary_log segment changes
        if self.leaves:
            group_of, row_of = self.leaf_index()
            hit = group_of[vars_] >= 0
            hit_group, hit_row = group_of[vars_][hit], row_of[vars_][hit]
            for gi in np.unique(hit_group).tolist():
                lg = self.leaves[gi]
                rows = np.sort(hit_row[hit_group == gi])
                if rows.size:
                    self._own_leaf(gi)
                    lu = _gather_rows(ev_unary, self.var_offset, lg.leaf_var[rows], lg.signature[1])
                    self._edits.save(self.leaf_unary_log[gi], rows)
                    self._edits.save(self.leaf_message_log[gi], rows)
                    self.leaf_unary_log[gi][rows] = lu
                    sub = LeafGroup(lg.signature, lg.factor_ids[rows], lg.anchor_var[rows], lg.leaf_var[rows],
                                    lg.lin[rows], lg.log_scale[rows], lg.leaf_axis[rows])
                    new_msg = _leaf_messages(sub, lu, self.leaf_mode)
                    old_msg = self.leaf_message_log[gi][rows].copy()
                    self.leaf_message_log[gi][rows] = new_msg
                    affected.append(lg.anchor_var[rows])
                    if finite and np.isfinite(new_msg).all() and np.isfinite(old_msg).all():
                        ca = lg.signature[0]
                        idx = self.var_offset[lg.anchor_var[rows]][:, None] + np.arange(ca)[None, :]
                        deltas.append((idx.ravel(), (new_msg - old_msg).ravel()))
                    else:
                        finite = False
        if self.unary_log is None:
            self._assemble_unary()
            return
        # edited in place: results of earlier runs read their values through the edit log
        unary = self._own("unary_log")
        if finite:
            for idx, d in deltas:
                self._edits.save(unary, idx)
                np.add.at(unary, idx, d)
        else:
            vars_ = np.unique(np.concatenate(affected))
            self._edits.save(unary, _segment_states(self.var_offset, self.cards, vars_))
            self._assemble_segments(unary, vars_)

    def leaf_index(self) -> tuple[np.ndarray, np.ndarray]:
        """``(group, row)``: for every variable, the leaf group that sums it out and its row there
        (``-1`` / 0 for variables that are not leaves); cached while the leaf groups are the same."""
        V = self.num_variables
        c = self._leaf_idx
        if c is not None and c[0] is self.leaves and c[1] == V:
            return c[2], c[3]
        group_of = np.full(V, -1, dtype=np.int64)
        row_of = np.zeros(V, dtype=np.int64)
        for gi, lg in enumerate(self.leaves):
            group_of[lg.leaf_var] = gi
            row_of[lg.leaf_var] = np.arange(lg.size)
        self._leaf_idx = (self.leaves, V, group_of, row_of)
        return group_of, row_of

    def _assemble_segments(self, unary: np.ndarray, vars_: np.ndarray) -> None:
        """Recompute ``unary`` (the full unary_log) on the segments of ``vars_`` only: their evidence
        unary plus the messages of the leaves anchored at them; raises when one rules out every state."""
        cc = self.cards[vars_]
        states = _segment_states(self.var_offset, self.cards, vars_)
        unary[states] = self._evidence_unary[states]
        mask = np.zeros(self.num_variables, dtype=bool)
        mask[vars_] = True
        for lg, msg in zip(self.leaves, self.leaf_message_log):
            rows = np.nonzero(mask[lg.anchor_var])[0]
            if rows.size:
                ca = lg.signature[0]
                idx = (self.var_offset[lg.anchor_var[rows]][:, None] + np.arange(ca)[None, :]).ravel()
                np.add.at(unary, idx, msg[rows].ravel())
        starts = np.concatenate([[0], np.cumsum(cc)[:-1]])
        impossible = np.maximum.reduceat(unary[states], starts) == NEG_INF
        if impossible.any():
            bad = [self.variables[int(v)].name for v in vars_[impossible][:5]]
            raise InconsistentEvidenceError(
                f"evidence and zero entries of the factors rule out every state of variable(s) {bad}")

    def _refresh_table(self, graph: FactorGraph, fid: int) -> None:
        """A non-unary factor's table was replaced (same scope): update its stacked row."""
        f = graph.factor(fid)
        for gi, lg in enumerate(self.leaves):
            hit = np.nonzero(lg.factor_ids == fid)[0]
            if hit.size:
                r = int(hit[0])
                self._own_leaf(gi)
                self._edits.save(lg.lin, hit[:1])
                self._edits.save(lg.log_scale, hit[:1])
                self._edits.save(self.leaf_message_log[gi], hit)
                t = f.table if lg.leaf_axis[r] == 1 else f.table.T
                lin, ls = _scale(t[None])
                lg.lin[r] = lin[0]
                lg.log_scale[r] = ls[0]
                sub = LeafGroup(lg.signature, lg.factor_ids[hit], lg.anchor_var[hit], lg.leaf_var[hit],
                                lg.lin[hit], lg.log_scale[hit], lg.leaf_axis[hit])
                self.leaf_message_log[gi][hit] = _leaf_messages(sub, self.leaf_unary_log[gi][hit], self.leaf_mode)
                self._assemble_unary()
                return
        for g in self.groups:
            hit = np.nonzero(g.factor_ids == fid)[0]
            if hit.size:
                r = int(hit[0])
                lin, ls = _scale(f.table[None])
                self._edits.save(g.lin, hit[:1])
                self._edits.save(g.log_scale, hit[:1])
                g.lin[r] = lin[0]
                g.log_scale[r] = ls[0]
                g.table_changed(r)
                self.tables_changed = True
                self.table_version += 1
                return

    def _assemble_unary(self) -> None:
        unary = self._evidence_unary.copy()
        for lg, msg in zip(self.leaves, self.leaf_message_log):
            ca = lg.signature[0]
            idx = (self.var_offset[lg.anchor_var][:, None] + np.arange(ca)[None, :]).ravel()
            np.add.at(unary, idx, msg.ravel())
        self.unary_log = unary
        impossible = np.maximum.reduceat(unary, self.var_offset[:-1]) == NEG_INF
        if np.any(impossible):
            bad = [self.variables[int(v)].name for v in np.nonzero(impossible)[0][:5]]
            raise InconsistentEvidenceError(
                f"evidence and zero entries of the factors rule out every state of variable(s) {bad}"
            )

    def core_layout(self) -> CoreLayout:
        """Variable states of the variables that have at least one BP edge (cached)."""
        if self._core is None:
            core_vars = np.nonzero(self.degree > 0)[0]
            cc = self.cards[core_vars]
            offset = np.zeros(core_vars.shape[0] + 1, dtype=np.int64)
            np.cumsum(cc, out=offset[1:])
            within = np.arange(int(offset[-1])) - np.repeat(offset[:-1], cc)
            states = np.repeat(self.var_offset[core_vars], cc) + within
            full_to_core_var = np.full(self.num_variables, -1, dtype=np.int64)
            full_to_core_var[core_vars] = np.arange(core_vars.shape[0])
            full_to_core = np.full(self.n_var_states, -1, dtype=np.int64)
            full_to_core[states] = np.arange(states.shape[0])
            self._core = CoreLayout(
                vars=core_vars,
                offset=offset,
                states=states,
                state_var=np.repeat(np.arange(core_vars.shape[0]), cc),
                edge_state_core=full_to_core[self.edge_state_var_state],
                edge_core_var=full_to_core_var[self.edge_var],
                full_to_core_var=full_to_core_var,
            )
        return self._core

    def core_is_forest(self) -> bool:
        """Whether the BP factors and their variables form a forest (no loop): then BP is exact."""
        if self._forest is None:
            F, E = int(self.factor_ids.shape[0]), self.num_edges
            core = self.core_layout()
            Vc = int(core.vars.shape[0])
            if E == 0:
                self._forest = True
            elif E <= _SMALL_FOREST_CHECK:
                # small graphs (the maps a CLI command loads): union-find, no scipy import at start-up
                self._forest = edges_form_forest(self.edge_factor, F + core.edge_core_var, F + Vc)
            else:
                from scipy.sparse import coo_matrix
                from scipy.sparse.csgraph import connected_components

                adj = coo_matrix((np.ones(E), (self.edge_factor, F + core.edge_core_var)), shape=(F + Vc, F + Vc))
                n_comp, _ = connected_components(adj, directed=False)
                self._forest = E == F + Vc - n_comp
        return self._forest

    def factor_location(self, factor_id: int) -> tuple[str, int, int]:
        """Where a non-unary factor lives: ``("group", group index, row)`` or ``("leaf", ...)``."""
        if self._locations is None:
            loc: dict[int, tuple[str, int, int]] = {}
            for gi, g in enumerate(self.groups):
                for r, fid in enumerate(g.factor_ids.tolist()):
                    loc[fid] = ("group", gi, r)
            for gi, lg in enumerate(self.leaves):
                for r, fid in enumerate(lg.factor_ids.tolist()):
                    loc[fid] = ("leaf", gi, r)
            self._locations = loc
        try:
            return self._locations[int(factor_id)]
        except KeyError:
            raise FactorError(f"factor {factor_id} is not a compiled non-unary factor") from None

    def sequential_arrays(self) -> dict:
        """Flat arrays for the compiled sequential kernel (cached per table version)."""
        if self._sequential is None or self._sequential[0] != self.table_version:
            from semgraph.chaingraph.sequential_kernel import flat_tables, variable_edges

            F = self.factor_ids.shape[0]
            f_edge_ptr = np.zeros(F + 1, dtype=np.int64)
            np.cumsum(np.bincount(self.edge_factor, minlength=F), out=f_edge_ptr[1:])
            tab_ptr, log_tab = flat_tables(self)
            v_ptr, v_edges = variable_edges(self)
            arrays = dict(f_edge_ptr=f_edge_ptr, edge_var=self.edge_var, edge_off=self.edge_offset,
                          var_off=self.var_offset, v_ptr=v_ptr, v_edges=v_edges, tab_ptr=tab_ptr,
                          log_tab=log_tab, lin_tab=np.exp(log_tab), core_vars=self.core_layout().vars)
            self._sequential = (self.table_version, arrays)
        return self._sequential[1]


def _same_memory(a, b) -> bool:
    """Whether two arrays may share memory (a cheap bounds check; ``None`` shares nothing)."""
    return a is not None and b is not None and (a is b or np.may_share_memory(a, b))


def _segment_states(var_offset: np.ndarray, cards: np.ndarray, vars_: np.ndarray) -> np.ndarray:
    """Flat variable-state indices of the segments of ``vars_``, in order."""
    cc = cards[vars_]
    return np.repeat(var_offset[vars_], cc) + (np.arange(int(cc.sum())) - np.repeat(np.cumsum(cc) - cc, cc))


def _scale(tables: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scale each table (first axis stacks factors) to max 1; returns (scaled, log scale)."""
    k = tables.shape[0]
    flat = tables.reshape(k, -1)
    mx = flat.max(axis=1)
    if np.any(mx <= 0):
        raise InconsistentEvidenceError("a factor's table is all zeros: the model has zero probability")
    scaled = tables / mx.reshape((k,) + (1,) * (tables.ndim - 1))
    return scaled, np.log(mx)


def _gather_rows(flat: np.ndarray, var_offset: np.ndarray, vars_: np.ndarray, card: int) -> np.ndarray:
    idx = var_offset[vars_][:, None] + np.arange(card)[None, :]
    return flat[idx]


#: Linear-domain products whose log may fall below this are recomputed in the log domain (doubles
#: underflow at about -745 and lose precision below about -708).
UNDERFLOW_LOG = -600.0


def log_min_positive(lin: np.ndarray) -> np.ndarray:
    """Per stacked table (first axis), the log of its smallest positive entry (0 if none)."""
    flat = lin.reshape(lin.shape[0], -1)
    with np.errstate(divide="ignore"):
        m = np.where(flat > 0, flat, np.inf).min(axis=1) if flat.size else np.ones(lin.shape[0])
    return np.log(np.where(np.isfinite(m), m, 1.0))


def row_max(x: np.ndarray) -> np.ndarray:
    """``(K, 1)`` maximum of each row of a log array, 0 for rows that are all ``-inf``."""
    mx = x.max(axis=1, keepdims=True)
    return np.where(np.isfinite(mx), mx, 0.0)


def row_min_finite(x: np.ndarray) -> np.ndarray:
    """``(K,)`` minimum of the finite entries of each row of a log array (0 if none)."""
    return np.where(np.isneginf(x), 0.0, x).min(axis=1)


def log_contract(log_table: np.ndarray, log_inputs: list, out_axis: int, mode: str = "sum") -> np.ndarray:
    """Exact log-domain factor message: ``log sum_{x \\ x_i} T(x) prod_{j != i} m_j(x_j)``
    (``max`` for max-product) for stacked tables ``log_table`` ``(K, c_0, ..., c_{n-1})`` and log inputs
    ``log_inputs[j]`` ``(K, c_j)`` (entry ``out_axis`` is ignored). Returns ``(K, c_out_axis)``; rows
    without any possible configuration give ``-inf``."""
    K, n = log_table.shape[0], log_table.ndim - 1
    tot = log_table
    for j in range(n):
        if j != out_axis:
            shape = [K] + [1] * n
            shape[j + 1] = log_table.shape[j + 1]
            tot = tot + log_inputs[j].reshape(shape)
    axes = tuple(a + 1 for a in range(n) if a != out_axis)
    if not axes:
        return tot.reshape(K, -1)
    if mode == "max":
        return tot.max(axis=axes)
    m = tot.max(axis=axes, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        return np.log(np.exp(tot - m).sum(axis=axes)) + m.reshape(K, -1)


def _leaf_messages(lg: LeafGroup, leaf_unary_log: np.ndarray, mode: str = "sum") -> np.ndarray:
    """log sum_x psi(a, x) lambda(x) (``mode="max"``: log max_x) for each leaf factor, as
    (K, c_anchor) (unnormalised, exact; rows whose products could underflow are done in the log
    domain)."""
    mx = row_max(leaf_unary_log)
    s = leaf_unary_log - mx
    lam = np.exp(s)
    if mode == "max":
        out = (lg.lin * lam[:, None, :]).max(axis=2)
    else:
        out = np.matmul(lg.lin, lam[:, :, None])[:, :, 0]
    out = _safe_log(out)
    risky = np.nonzero(log_min_positive(lg.lin) + row_min_finite(s) < UNDERFLOW_LOG)[0]
    if risky.size:
        out[risky] = log_contract(_safe_log(lg.lin[risky]), [None, s[risky]], 0, mode)
    return out + mx + lg.log_scale[:, None]


def compile_graph(graph: FactorGraph, *, leaf_compilation: bool = True, mode: str = "sum") -> CompiledGraph:
    """Compile ``graph`` into a :class:`CompiledGraph` (structure plus current evidence).

    ``mode`` decides whether leaves are summed ("sum", for sum-product) or maximised ("max", for
    max-product) into their anchors' unary messages."""
    if mode not in ("sum", "max"):
        raise ValueError(f"mode must be 'sum' or 'max', got {mode!r}")
    graph.check()
    variables = graph.variables
    var_index = {v.name: i for i, v in enumerate(variables)}
    V = len(variables)
    cards = np.array([v.cardinality for v in variables], dtype=np.int64)
    var_offset = np.zeros(V + 1, dtype=np.int64)
    np.cumsum(cards, out=var_offset[1:])
    state_var = np.repeat(np.arange(V, dtype=np.int64), cards)

    unary_ids: list[int] = []
    unary_var: list[int] = []
    multi: list[tuple[int, tuple[int, ...]]] = []
    degree = np.zeros(V, dtype=np.int64)
    for fid, f in graph.iter_factors():
        scope = tuple(var_index[v.name] for v in f.scope)
        if len(scope) == 1:
            unary_ids.append(fid)
            unary_var.append(scope[0])
        elif len(scope) == 0:
            continue  # constant factor: irrelevant to marginals
        else:
            multi.append((fid, scope))
            degree[list(scope)] += 1

    # ---- leaf detection: a variable in exactly one non-unary factor, which is pairwise, whose
    # other variable is kept (not itself a leaf of the same factor).
    is_leaf = np.zeros(V, dtype=bool)
    leaf_of: dict[int, tuple[int, int]] = {}  # fid -> (anchor, leaf)
    if leaf_compilation:
        for fid, scope in multi:
            if len(scope) != 2:
                continue
            a, b = scope
            if degree[b] == 1 and not is_leaf[a]:
                leaf_of[fid] = (a, b)
                is_leaf[b] = True
            elif degree[a] == 1 and not is_leaf[b]:
                leaf_of[fid] = (b, a)
                is_leaf[a] = True

    # ---- leaf groups
    leaves: list[LeafGroup] = []
    if leaf_of:
        by_sig: dict[tuple[int, int], list[int]] = {}
        for fid, (a, b) in leaf_of.items():
            by_sig.setdefault((int(cards[a]), int(cards[b])), []).append(fid)
        for sig, fids in sorted(by_sig.items()):
            anchors = np.array([leaf_of[f][0] for f in fids], dtype=np.int64)
            leafs = np.array([leaf_of[f][1] for f in fids], dtype=np.int64)
            axes = []
            tabs = []
            for f in fids:
                fac = graph.factor(f)
                leaf_axis = 1 if var_index[fac.scope[1].name] == leaf_of[f][1] else 0
                axes.append(leaf_axis)
                tabs.append(fac.table if leaf_axis == 1 else fac.table.T)
            lin, ls = _scale(np.stack(tabs))
            leaves.append(LeafGroup(sig, np.array(fids, dtype=np.int64), anchors, leafs, lin, ls,
                                    np.array(axes, dtype=np.int64)))

    # ---- BP factors, edges and groups
    bp_factors = [(fid, scope) for fid, scope in multi if fid not in leaf_of]
    F = len(bp_factors)
    arities = np.array([len(s) for _, s in bp_factors], dtype=np.int64)
    E = int(arities.sum())
    edge_var = np.fromiter((v for _, s in bp_factors for v in s), dtype=np.int64, count=E)
    edge_factor = np.repeat(np.arange(F, dtype=np.int64), arities)
    edge_cards = cards[edge_var] if E else np.zeros(0, dtype=np.int64)
    edge_offset = np.zeros(E + 1, dtype=np.int64)
    np.cumsum(edge_cards, out=edge_offset[1:])
    edge_state_edge = np.repeat(np.arange(E, dtype=np.int64), edge_cards)
    within = np.arange(int(edge_offset[-1]), dtype=np.int64) - edge_offset[edge_state_edge]
    edge_state_var_state = var_offset[edge_var[edge_state_edge]] + within
    first_edge = np.zeros(F + 1, dtype=np.int64)
    np.cumsum(arities, out=first_edge[1:])

    bp_degree = np.bincount(edge_var, minlength=V).astype(np.int64) if E else np.zeros(V, dtype=np.int64)

    groups: list[FactorGroup] = []
    by_sig2: dict[tuple[int, ...], list[int]] = {}
    for row, (_fid, scope) in enumerate(bp_factors):
        by_sig2.setdefault(tuple(int(cards[v]) for v in scope), []).append(row)
    for sig, rows in sorted(by_sig2.items()):
        rows_a = np.array(rows, dtype=np.int64)
        fids = np.array([bp_factors[r][0] for r in rows], dtype=np.int64)
        lin, ls = _scale(np.stack([graph.factor(int(f)).table for f in fids]))
        var_idx, edge_idx, edges = [], [], []
        for i, c in enumerate(sig):
            e = first_edge[rows_a] + i
            edges.append(e)
            var_idx.append(edge_var[e])
            edge_idx.append(edge_offset[e][:, None] + np.arange(c, dtype=np.int64)[None, :])
        groups.append(FactorGroup(sig, fids, rows_a, lin, ls, var_idx, edge_idx, edges))

    cg = CompiledGraph(
        variables=variables,
        var_index=var_index,
        cards=cards,
        var_offset=var_offset,
        state_var=state_var,
        factor_ids=np.array([fid for fid, _ in bp_factors], dtype=np.int64),
        edge_var=edge_var,
        edge_factor=edge_factor,
        edge_offset=edge_offset,
        edge_state_var_state=edge_state_var_state,
        edge_state_edge=edge_state_edge,
        groups=groups,
        leaves=leaves,
        unary_factor_ids=np.array(unary_ids, dtype=np.int64),
        unary_factor_var=np.array(unary_var, dtype=np.int64),
        degree=bp_degree,
        is_leaf=is_leaf,
        structure_version=graph.structure_version,
        leaf_mode=mode,
    )
    cg._evidence_unary = None
    cg.refresh_evidence(graph)
    return cg


#: Graphs with at most this many factor-variable edges are checked for loops by union-find in Python;
#: larger ones by scipy's connected components (importing scipy.sparse costs ~0.5 s of start-up).
_SMALL_FOREST_CHECK = 20_000


def edges_form_forest(a: np.ndarray, b: np.ndarray, n_nodes: int) -> bool:
    """Whether the undirected edges ``a[i] -- b[i]`` over nodes ``0 .. n_nodes - 1`` have no cycle.

    >>> edges_form_forest(np.array([0, 1]), np.array([1, 2]), 3)
    True
    >>> edges_form_forest(np.array([0, 1, 2]), np.array([1, 2, 0]), 3)
    False
    """
    parent = list(range(n_nodes))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for u, v in zip(a.tolist(), b.tolist()):
        ru, rv = find(u), find(v)
        if ru == rv:
            return False
        parent[ru] = rv
    return True
