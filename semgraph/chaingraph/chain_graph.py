"""Chain graphs (LWF semantics) and their conversion to factor graphs.

A chain graph has directed and undirected edges. Here

* a **conditional** ``add_conditional(child, parents, table)`` is a table ``p(child | parents)`` with
  axes ``(parents..., child)``; it adds the directed edges ``parent -> child``. For every parent
  configuration the table must sum to 1 over the child (tolerance :data:`CPT_TOLERANCE`);
* a **potential** ``add_potential(variables, table)`` is a non-negative table over variables of one chain
  component; it adds undirected edges between all its variables.

The **chain components** are the connected components of the undirected edges (a variable without
undirected edges is a component by itself). The graph of components (an arc ``tau' -> tau`` when some
variable of ``tau'`` is a parent of a variable of ``tau``) must be a DAG: a directed edge inside a
component, or a directed cycle of components, is a partially directed cycle and raises
:class:`ChainGraphError`.

Factorisation (Lauritzen & Wermuth; Frydenberg; Lauritzen & Richardson 2002)::

    p(x) = prod_tau p(x_tau | x_pa(tau)),   p(x_tau | x_pa(tau)) = Z_tau(x_pa(tau))^-1 prod_{phi in tau} phi

where the factors ``phi`` of component ``tau`` are its potentials and the conditionals whose child lies in
``tau`` (each read as a potential over ``{child} u parents``), and
``Z_tau(x_pa) = sum_{x_tau} prod_phi phi(x)``.

:meth:`ChainGraph.to_factor_graph` keeps every conditional and potential as a factor and adds, for each
component with parents and more than one factor, the factor ``1 / Z_tau`` over ``pa(tau)``, computed
exactly by variable elimination (log domain) over the component's variables for all parent
configurations at once. A single conditional table is already normalised and needs no normaliser.
Components without parents need none either: their constant ``Z_tau`` only scales the joint; it is
reported (``ChainGraphConversion.log_constant``) when cheap.

Conventions of the normaliser factor: its table is ``exp(m - log Z_tau)`` with ``m = min log Z_tau``
(entries in ``(0, 1]``, the constant ``m`` goes to ``log_constant``); parent configurations where
``Z_tau = 0`` (the component's factors vanish for every ``x_tau``) get 0 (``0/0 = 0``). A component
whose factors vanish for every assignment (and every parent configuration) raises
:class:`ChainGraphError`: the chain graph would have probability 0 everywhere.

Hard and soft evidence set on the chain graph are carried over to the factor graph.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from semgraph.chaingraph.factor import DiscreteFactor, FactorError, Variable, as_variable
from semgraph.chaingraph.factor_graph import FactorGraph

if TYPE_CHECKING:  # networkx is imported lazily (keeps `import semgraph.chaingraph` light)
    import networkx as nx

#: Tolerance on ``|sum_child p(child | parents) - 1|``.
CPT_TOLERANCE = 1e-6
#: Default limit on the largest table (entries) built while computing a normaliser ``Z_tau``.
DEFAULT_MAX_NORMALIZER_ENTRIES = 10_000_000


class ChainGraphError(ValueError):
    """A chain graph is malformed (bad table, partially directed cycle) or cannot be converted."""


@dataclass(frozen=True)
class Conditional:
    """``p(child | parents)``; ``table`` axes ``(parents..., child)``."""

    child: str
    parents: tuple[str, ...]
    table: np.ndarray = field(repr=False)
    name: str | None = None


@dataclass(frozen=True)
class Potential:
    """A non-negative table over ``variables`` (one chain component)."""

    variables: tuple[str, ...]
    table: np.ndarray = field(repr=False)
    name: str | None = None


@dataclass
class ChainGraphConversion:
    """Result of :meth:`ChainGraph.convert`.

    Attributes
    ----------
    graph:
        The factor graph; its factors multiply to ``exp(log_constant) * p(x)``.
    log_constant:
        Natural log of the factor graph's partition function without evidence (``nan`` when a
        parentless component was too large to sum). ``exact log Z(fg with evidence) - log_constant`` is
        ``log p(evidence)`` under the chain graph.
    components:
        The chain components (tuples of variable names, insertion order), in a topological order.
    parents:
        ``parents[i]``: the parents ``pa(tau_i)`` (names, insertion order).
    factor_ids:
        ``{("conditional" | "potential", index) : factor id}`` for the chain graph's own tables.
    normalizer_ids:
        ``{component index: factor id}`` of the added ``1 / Z`` factors.
    """

    graph: FactorGraph
    log_constant: float
    components: list[tuple[str, ...]]
    parents: list[tuple[str, ...]]
    factor_ids: dict[tuple[str, int], int]
    normalizer_ids: dict[int, int]


class ChainGraph:
    """A chain graph over discrete variables (see the module docs).

    >>> cg = ChainGraph()
    >>> _ = cg.add_variable("room", ["kitchen", "office"])
    >>> _ = cg.add_variable("shape", ["square", "elongated"])
    >>> _ = cg.add_conditional("shape", ["room"], [[0.7, 0.3], [0.4, 0.6]])
    >>> fg = cg.to_factor_graph()
    """

    def __init__(self) -> None:
        self._variables: dict[str, Variable] = {}
        self.conditionals: list[Conditional] = []
        self.potentials: list[Potential] = []
        self.evidence: dict[str, int] = {}
        self.likelihoods: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------ variables
    def add_variable(self, name: str | Variable, states: int | Sequence[str] | None = None) -> Variable:
        """Add a variable (a :class:`Variable`, or a name with states or a cardinality); re-adding an
        identical one returns it, a clash of states raises :class:`ChainGraphError`."""
        try:
            var = as_variable(name, states)
        except FactorError as e:
            raise ChainGraphError(str(e)) from None
        old = self._variables.get(var.name)
        if old is not None:
            if old != var:
                raise ChainGraphError(f"variable {var.name!r} already exists with states {list(old.states)}")
            return old
        self._variables[var.name] = var
        return var

    def variable(self, name: str | Variable) -> Variable:
        key = name.name if isinstance(name, Variable) else name
        try:
            return self._variables[key]
        except KeyError:
            raise ChainGraphError(f"unknown variable {key!r}") from None

    @property
    def variables(self) -> list[Variable]:
        return list(self._variables.values())

    @property
    def variable_names(self) -> list[str]:
        return list(self._variables)

    def _resolve(self, v: str | Variable) -> str:
        if isinstance(v, Variable):
            return self.add_variable(v).name
        return self.variable(v).name

    # ------------------------------------------------------------------ tables
    def add_conditional(
        self,
        child: str | Variable,
        parents: Sequence[str | Variable],
        table: np.ndarray | Sequence,
        name: str | None = None,
    ) -> int:
        """Add ``p(child | parents)`` (table axes ``(parents..., child)``); returns its index in
        :attr:`conditionals`. Raises :class:`ChainGraphError` naming the variable when the table has the
        wrong shape, negative/NaN entries, or does not sum to 1 over the child for some parent
        configuration."""
        c = self._resolve(child)
        ps = tuple(self._resolve(p) for p in parents)
        what = f"conditional p({c} | {', '.join(ps)})" if ps else f"conditional p({c})"
        if c in ps:
            raise ChainGraphError(f"{what}: the child is also listed as a parent")
        if len(set(ps)) != len(ps):
            raise ChainGraphError(f"{what}: a parent is listed twice")
        arr = self._check_conditional(ps, c, table, what)
        self.conditionals.append(Conditional(c, ps, arr, name))
        return len(self.conditionals) - 1

    def _check_conditional(self, ps: tuple[str, ...], c: str, table, what: str) -> np.ndarray:
        """The table of ``p(c | ps)`` as a read-only array, checked: shape, entries, rows summing to 1."""
        scope = tuple(self._variables[p] for p in ps) + (self._variables[c],)
        arr = self._check_table(scope, table, what)
        sums = arr.sum(axis=-1)
        bad = np.argwhere(np.abs(sums - 1.0) > CPT_TOLERANCE)
        if bad.size:
            cfg = tuple(int(i) for i in bad[0])
            where = {p: self._variables[p].states[s] for p, s in zip(ps, cfg)}
            raise ChainGraphError(
                f"{what}: the table must sum to 1 over {c!r} for every parent configuration; it sums to "
                f"{float(sums[cfg]):.6g} at {where or 'the (empty) parent configuration'} "
                f"({len(bad)} configuration(s) off by more than {CPT_TOLERANCE:g})"
            )
        return arr

    def add_potential(
        self, variables: Sequence[str | Variable], table: np.ndarray | Sequence, name: str | None = None
    ) -> int:
        """Add an undirected potential over ``variables`` (axes in that order); it links them into one
        chain component. Returns its index in :attr:`potentials`."""
        vs = tuple(self._resolve(v) for v in variables)
        what = f"potential over {list(vs)}" + (f" ({name})" if name else "")
        if not vs:
            raise ChainGraphError(f"{what}: a potential needs at least one variable")
        if len(set(vs)) != len(vs):
            raise ChainGraphError(f"{what}: a variable is listed twice")
        arr = self._check_table(tuple(self._variables[v] for v in vs), table, what)
        self.potentials.append(Potential(vs, arr, name))
        return len(self.potentials) - 1

    @staticmethod
    def _check_table(scope: tuple[Variable, ...], table, what: str) -> np.ndarray:
        try:
            arr = np.array(DiscreteFactor(scope, np.asarray(table, dtype=np.float64)).table)
        except FactorError as e:
            raise ChainGraphError(f"{what}: {e}") from None
        except (TypeError, ValueError) as e:
            raise ChainGraphError(f"{what}: table is not numeric: {e}") from None
        arr.setflags(write=False)
        return arr

    # ------------------------------------------------------------------ evidence
    def set_evidence(self, name: str | Variable, state: int | str) -> None:
        """Clamp a variable (state index or name); carried to the factor graph."""
        var = self.variable(name)
        try:
            self.evidence[var.name] = var.state_index(state)
        except FactorError as e:
            raise ChainGraphError(str(e)) from None

    def set_likelihood(self, name: str | Variable, likelihood: Sequence[float] | np.ndarray) -> None:
        """Soft evidence (likelihood vector over the variable's states); carried to the factor graph."""
        var = self.variable(name)
        vec = np.asarray(likelihood, dtype=np.float64).reshape(-1)
        if vec.shape != (var.cardinality,) or not np.all(np.isfinite(vec)) or np.any(vec < 0) or not vec.sum() > 0:
            raise ChainGraphError(
                f"likelihood for {var.name!r} must hold {var.cardinality} finite non-negative entries, "
                f"not all zero; got {vec}"
            )
        self.likelihoods[var.name] = vec

    def clear_evidence(self, name: str | Variable | None = None) -> None:
        if name is None:
            self.evidence.clear()
            self.likelihoods.clear()
        else:
            var = self.variable(name)
            self.evidence.pop(var.name, None)
            self.likelihoods.pop(var.name, None)

    # ------------------------------------------------------------------ structure
    def undirected_graph(self) -> nx.Graph:
        """Variables with the undirected edges of the potentials (a :class:`networkx.Graph`)."""
        import networkx as nx

        g = nx.Graph()
        g.add_nodes_from(self._variables)
        for pot in self.potentials:
            vs = pot.variables
            g.add_edges_from((vs[i], vs[j]) for i in range(len(vs)) for j in range(i + 1, len(vs)))
        return g

    def components(self) -> list[tuple[str, ...]]:
        """Chain components in a topological order of the component DAG (ties: first variable's
        insertion index); each a tuple of names in insertion order. Validates the graph."""
        import networkx as nx

        comps, comp_of = self._raw_components()
        dag = self._component_dag(comps, comp_of)
        order = list(nx.lexicographical_topological_sort(dag, key=lambda k: k))
        return [comps[k] for k in order]

    def _raw_components(self) -> tuple[list[tuple[str, ...]], dict[str, int]]:
        import networkx as nx

        pos = {n: i for i, n in enumerate(self._variables)}
        comps = [tuple(sorted(c, key=pos.__getitem__)) for c in nx.connected_components(self.undirected_graph())]
        comps.sort(key=lambda c: pos[c[0]])
        comp_of = {n: k for k, c in enumerate(comps) for n in c}
        return comps, comp_of

    def _component_dag(self, comps, comp_of) -> nx.DiGraph:
        import networkx as nx

        dag = nx.DiGraph()
        dag.add_nodes_from(range(len(comps)))
        for cond in self.conditionals:
            kc = comp_of[cond.child]
            for p in cond.parents:
                kp = comp_of[p]
                if kp == kc:
                    raise ChainGraphError(
                        f"directed edge {p!r} -> {cond.child!r} (conditional p({cond.child} | "
                        f"{', '.join(cond.parents)})) lies inside the chain component {list(comps[kc])}: "
                        "a partially directed cycle (parent and child are also joined by undirected edges)"
                    )
                dag.add_edge(kp, kc)
        if not nx.is_directed_acyclic_graph(dag):
            cycle = nx.find_cycle(dag)
            names = [list(comps[a]) for a, _ in cycle]
            raise ChainGraphError(
                f"the chain components form a directed cycle {names} (a partially directed cycle); "
                "a chain graph needs an acyclic graph of components"
            )
        return dag

    def check(self) -> None:
        """Raise :class:`ChainGraphError` when the graph has a partially directed cycle."""
        self.components()

    def parents_of_component(self, component: Sequence[str]) -> tuple[str, ...]:
        """``pa(tau)``: parents of the component's variables outside it (insertion order)."""
        members = set(component)
        pa = {p for cond in self.conditionals if cond.child in members for p in cond.parents}
        pa -= members
        return tuple(n for n in self._variables if n in pa)

    # ------------------------------------------------------------------ conversion
    def convert(self, max_normalizer_entries: int = DEFAULT_MAX_NORMALIZER_ENTRIES) -> ChainGraphConversion:
        """The factor graph of the chain-graph factorisation with the normalisers and the log constant
        (see the module docs). Raises :class:`ChainGraphError` when a normaliser would need a table of
        more than ``max_normalizer_entries`` entries."""
        import networkx as nx

        comps, comp_of = self._raw_components()
        dag = self._component_dag(comps, comp_of)
        topo = list(nx.lexicographical_topological_sort(dag, key=lambda k: k))
        pos = {n: i for i, n in enumerate(self._variables)}

        fg = FactorGraph()
        for v in self._variables.values():
            fg.add_variable(v)
        factor_ids: dict[tuple[str, int], int] = {}
        members: dict[int, list[tuple[tuple[str, ...], np.ndarray]]] = {k: [] for k in range(len(comps))}
        for i, cond in enumerate(self.conditionals):
            scope = cond.parents + (cond.child,)
            label = cond.name or f"p({cond.child}|{','.join(cond.parents)})"
            factor_ids[("conditional", i)] = fg.add_factor(
                DiscreteFactor(tuple(self._variables[n] for n in scope), cond.table, label)
            )
            members[comp_of[cond.child]].append((scope, cond.table))
        for i, pot in enumerate(self.potentials):
            label = pot.name or f"phi({','.join(pot.variables)})"
            factor_ids[("potential", i)] = fg.add_factor(
                DiscreteFactor(tuple(self._variables[n] for n in pot.variables), pot.table, label)
            )
            members[comp_of[pot.variables[0]]].append((pot.variables, pot.table))

        log_constant = 0.0
        normalizer_ids: dict[int, int] = {}
        out_comps: list[tuple[str, ...]] = []
        out_parents: list[tuple[str, ...]] = []
        parent_sets: list[set[str]] = [set() for _ in comps]
        for cond in self.conditionals:
            parent_sets[comp_of[cond.child]].update(cond.parents)
        cards = {n: v.cardinality for n, v in self._variables.items()}
        for k in topo:
            comp = comps[k]
            pa = tuple(sorted(parent_sets[k], key=pos.__getitem__))
            out_comps.append(comp)
            out_parents.append(pa)
            facs = members[k]
            if not facs:
                log_constant += sum(math.log(self._variables[n].cardinality) for n in comp)
                continue
            if pa and len(facs) == 1:
                continue  # a single conditional table: already normalised
            try:
                log_z = log_partial_sum(facs, eliminate=comp, keep=pa, cards=cards, order_key=pos,
                                        max_entries=max_normalizer_entries)
            except _TooLarge as e:
                if pa:
                    raise ChainGraphError(
                        f"normaliser Z(pa) of chain component {_short(comp)} with parents {_short(pa)} is "
                        f"intractable: {e} > max_normalizer_entries={max_normalizer_entries:,}"
                    ) from None
                log_constant = float("nan")
                continue
            finite = np.isfinite(log_z)
            if not finite.any():
                raise ChainGraphError(
                    f"chain component {_short(comp)}: its factors are zero for every assignment"
                    + (f" and every configuration of its parents {_short(pa)}" if pa else "")
                    + ", so the chain graph has probability 0 everywhere"
                )
            if not pa:
                log_constant += float(log_z)
                continue
            m = float(np.min(log_z[finite]))
            with np.errstate(over="ignore"):
                table = np.where(finite, np.exp(m - np.where(finite, log_z, 0.0)), 0.0)
            log_constant += m
            label = f"1/Z[{','.join(comp)}]"
            normalizer_ids[k] = fg.add_factor(
                DiscreteFactor(tuple(self._variables[n] for n in pa), table, label)
            )
        # re-key normalisers by position in the topological list
        topo_pos = {k: i for i, k in enumerate(topo)}
        normalizer_ids = {topo_pos[k]: fid for k, fid in normalizer_ids.items()}
        for n, s in self.evidence.items():
            fg.set_evidence(n, s)
        for n, lik in self.likelihoods.items():
            fg.set_likelihood(n, lik)
        return ChainGraphConversion(fg, log_constant, out_comps, out_parents, factor_ids, normalizer_ids)

    def to_factor_graph(self, max_normalizer_entries: int = DEFAULT_MAX_NORMALIZER_ENTRIES) -> FactorGraph:
        """The factor graph of the chain-graph factorisation (see :meth:`convert`)."""
        return self.convert(max_normalizer_entries).graph

    def __repr__(self) -> str:
        return (
            f"ChainGraph({len(self._variables)} variables, {len(self.conditionals)} conditionals, "
            f"{len(self.potentials)} potentials)"
        )


def _short(names: Sequence[str], limit: int = 8) -> str:
    names = list(names)
    return str(names[:limit])[:-1] + (", ...]" if len(names) > limit else "]")


class _TooLarge(Exception):
    pass


def _logsumexp(x: np.ndarray, axis: int) -> np.ndarray:
    m = np.max(x, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        return np.log(np.sum(np.exp(x - m), axis=axis)) + np.squeeze(m, axis=axis)


def log_partial_sum(
    factors: Sequence[tuple[Sequence[str], np.ndarray]],
    eliminate: Sequence[str],
    keep: Sequence[str],
    cards: dict[str, int],
    order_key: dict[str, int],
    max_entries: int = DEFAULT_MAX_NORMALIZER_ENTRIES,
) -> np.ndarray:
    """``log sum_{eliminate} prod factors`` as a table over ``keep`` (axes in ``keep`` order).

    Variable elimination in the log domain (log-sum-exp, so no underflow) with a greedy min-fill
    order over the ``eliminate`` variables only (:func:`~semgraph.chaingraph.elimination._greedy_order`,
    ties by ``order_key``). The order is found on the scopes first and ``_TooLarge`` (internal) is raised
    before any allocation when an intermediate table would exceed ``max_entries``. Every variable of a
    factor must be in ``eliminate`` or ``keep``.
    """
    from semgraph.chaingraph.elimination import _CliqueTooLarge, _greedy_order

    keep = tuple(keep)
    names = sorted(eliminate, key=order_key.__getitem__) + sorted(keep, key=order_key.__getitem__)
    local = {n: i for i, n in enumerate(names)}
    adj: list[set[int]] = [set() for _ in names]
    for scope, _ in factors:
        ids = [local[n] for n in scope]
        for a in ids:
            adj[a].update(ids)
    for i, nb in enumerate(adj):
        nb.discard(i)
    lcards = [cards[n] for n in names]
    n_elim = len(names) - len(keep)
    try:
        order = _greedy_order(adj, lcards, "min_fill", stop_above=max_entries, eliminable=set(range(n_elim)))
    except _CliqueTooLarge as e:
        raise _TooLarge(f"eliminating needs a table over {e.size} variables with {e.entries:,} entries") from None
    final_entries = math.prod(cards[n] for n in keep)
    if final_entries > max_entries:
        raise _TooLarge(f"the table over the parents has {final_entries:,} entries")

    # numeric pass; tables are (scope sorted by local index, log array)
    tabs: dict[int, tuple[tuple[int, ...], np.ndarray]] = {}
    holders: dict[int, set[int]] = {i: set() for i in range(len(names))}
    for tid, (scope, table) in enumerate(factors):
        ids = [local[n] for n in scope]
        perm = sorted(range(len(ids)), key=ids.__getitem__)
        with np.errstate(divide="ignore"):
            lt = np.log(np.asarray(table, dtype=np.float64))
        tabs[tid] = (tuple(ids[a] for a in perm), np.transpose(lt, perm))
        for i in ids:
            holders[i].add(tid)
    next_id = len(factors)

    def expand(scope, table, target):
        return table.reshape([lcards[i] if i in scope else 1 for i in target])

    for v in order:
        tids = sorted(holders.pop(v))
        touching = [tabs.pop(t) for t in tids]
        union = sorted({i for sc, _ in touching for i in sc} | {v})
        acc = np.zeros([lcards[i] for i in union])
        for sc, t in touching:
            acc += expand(sc, t, union)
        out_scope = tuple(i for i in union if i != v)
        tabs[next_id] = (out_scope, _logsumexp(acc, union.index(v)))
        for i in out_scope:
            holders[i].difference_update(tids)
            holders[i].add(next_id)
        next_id += 1
    target = tuple(range(n_elim, len(names)))
    acc = np.zeros([lcards[i] for i in target])
    for sc, t in tabs.values():
        acc = acc + expand(sc, t, target)
    # back to the order of `keep`
    perm = [target.index(local[n]) for n in keep]
    return np.transpose(acc, perm) if perm else acc
