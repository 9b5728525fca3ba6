"""Elimination orderings, junction trees and the cost of exact inference on a factor graph.

Conventions
-----------
* The *interaction graph* of a :class:`~semgraph.chaingraph.factor_graph.FactorGraph` has one node per
  variable and an edge between every two variables that share a factor. Variables with hard evidence
  (clamped) are removed from it: conditioning on them cuts their edges, so they never enter a clique.
* An *elimination order* is a list of variable names. Eliminating variable ``v`` connects all its
  remaining neighbours (the *fill-in* edges) and creates the clique ``{v} u N(v)``.
* Heuristics (greedy, one variable at a time, ties broken deterministically by the clique's table size
  and then by the variable's insertion index in the graph):

  - ``"min_fill"``: fewest fill-in edges;
  - ``"weighted_min_fill"``: smallest sum over fill-in edges of ``card(a) * card(b)``;
  - ``"min_degree"``: fewest remaining neighbours;
  - ``"min_weight"``: smallest clique table (product of the clique's cardinalities).

* A :class:`JunctionTree` holds the maximal cliques of the triangulated graph (each clique a tuple of
  variable names sorted by insertion index in the graph) and the tree edges: a maximum-weight spanning
  forest of the clique graph where the weight of an edge is the separator size (number of shared
  variables). Cliques with no shared variable are not connected (one tree per connected component).
  By default it is built in linear time from the elimination tree (every junction tree of the maximal
  cliques is a maximum-weight spanning tree); ``method="spanning"`` runs Kruskal instead.
* "Table entries" count ``float64`` numbers: a clique over variables of cardinalities ``c_1..c_k`` has
  ``prod c_i`` entries (8 bytes each).
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from semgraph.chaingraph.factor_graph import FactorGraph

if TYPE_CHECKING:  # networkx is imported lazily (keeps `import semgraph.chaingraph` light)
    import networkx as nx

HEURISTICS = ("min_fill", "weighted_min_fill", "min_degree", "min_weight")

#: Recommended threshold for ``infer(method="auto")``: use exact inference when the junction tree holds
#: at most this many table entries in total (cliques + separators; 1e7 float64 = 80 MB; about a second
#: to calibrate on this project's 2-core machines -- UAI 2014 Segmentation_13 / _15, 6.9e6 entries,
#: 0.6 s -- against loopy BP that can converge to a fixed point 0.8-1.0 off on such models).
AUTO_EXACT_MAX_TOTAL_ENTRIES = 10_000_000


# ---------------------------------------------------------------------------------------------- graph
def _free_variables(graph: FactorGraph, evidence_vars: Iterable[str] | None) -> tuple[list[str], set[str]]:
    clamped = set(graph.evidence if evidence_vars is None else evidence_vars)
    for name in clamped:
        graph.variable(name)  # raises FactorError for unknown names
    return [n for n in graph.variable_names if n not in clamped], clamped


def interaction_graph(graph: FactorGraph, evidence_vars: Iterable[str] | None = None) -> nx.Graph:
    """The interaction (Markov) graph of the free variables of ``graph`` as a :class:`networkx.Graph`.

    Nodes are variable names (in insertion order) with attribute ``card`` (number of states); clamped
    variables (``evidence_vars``, default: the graph's hard evidence) are left out.
    """
    import networkx as nx

    free, clamped = _free_variables(graph, evidence_vars)
    g = nx.Graph()
    for name in free:
        g.add_node(name, card=graph.variable(name).cardinality)
    for _, f in graph.iter_factors():
        names = [n for n in f.variable_names if n not in clamped]
        for i in range(len(names)):
            for j in range(i + 1, len(names)):
                g.add_edge(names[i], names[j])
    return g


def _adjacency(graph: FactorGraph, free: list[str], clamped: set[str]) -> tuple[list[set[int]], list[int]]:
    index = {n: i for i, n in enumerate(free)}
    adj: list[set[int]] = [set() for _ in free]
    for _, f in graph.iter_factors():
        ids = [index[n] for n in f.variable_names if n not in clamped]
        for a in ids:
            adj[a].update(ids)
    for i, s in enumerate(adj):
        s.discard(i)
    cards = [graph.variable(n).cardinality for n in free]
    return adj, cards


# ---------------------------------------------------------------------------------------------- orders
def _score(v: int, adj: list[set[int]], cards: list[int], logc: list[float], heuristic: str) -> tuple:
    nb = adj[v]
    logw = logc[v]
    for u in nb:
        logw += logc[u]
    if heuristic == "min_degree":
        primary: float = len(nb)
    elif heuristic == "min_weight":
        primary = logw
    else:
        nbl = sorted(nb)
        fill = 0.0
        weighted = heuristic == "weighted_min_fill"
        for i, a in enumerate(nbl):
            adj_a = adj[a]
            for b in nbl[i + 1 :]:
                if b not in adj_a:
                    fill += cards[a] * cards[b] if weighted else 1.0
        primary = fill
    return (primary, round(logw, 9), v)


class _CliqueTooLarge(Exception):
    """Internal: greedy elimination met a clique above ``stop_above`` entries."""

    def __init__(self, entries: int, size: int) -> None:
        super().__init__(entries)
        self.entries = entries
        self.size = size


def _greedy_order(
    adj: list[set[int]],
    cards: list[int],
    heuristic: str,
    stop_above: float | None = None,
    eliminable: set[int] | None = None,
) -> list[int]:
    """Greedy elimination on a copy of ``adj``; returns the order as indices.

    Only the scores that can change are recomputed after each elimination: the eliminated
    variable's neighbours and, for the fill heuristics, the common neighbours of each new fill edge.
    With ``stop_above``, raises :class:`_CliqueTooLarge` as soon as a clique exceeds that many entries.
    With ``eliminable``, only those vertices are eliminated (the others stay, e.g. kept variables of a
    partial sum).
    """
    if heuristic not in HEURISTICS:
        raise ValueError(f"unknown elimination heuristic {heuristic!r}; choose one of {HEURISTICS}")
    adj = [set(s) for s in adj]
    logc = [math.log(c) for c in cards]
    n = len(adj)
    fill_based = heuristic in ("min_fill", "weighted_min_fill")
    order: list[int] = []
    # Peel vertices of degree <= 1 first (trees hanging off the graph, leaves, isolated variables):
    # they are simplicial, so eliminating them adds no fill and never enlarges the treewidth.
    can = [True] * n if eliminable is None else [v in eliminable for v in range(n)]
    queue = deque(v for v in range(n) if can[v] and len(adj[v]) <= 1)
    removed = [False] * n
    while queue:
        v = queue.popleft()
        if removed[v] or len(adj[v]) > 1:
            continue
        if stop_above is not None:
            entries = cards[v] * math.prod(cards[u] for u in adj[v])
            if entries > stop_above:
                raise _CliqueTooLarge(entries, len(adj[v]) + 1)
        removed[v] = True
        order.append(v)
        for u in adj[v]:
            adj[u].discard(v)
            if can[u] and len(adj[u]) <= 1:
                queue.append(u)
        adj[v] = set()
    scores = {v: _score(v, adj, cards, logc, heuristic) for v in range(n) if can[v] and not removed[v]}
    heap = list(scores.values())
    heapq.heapify(heap)
    log_stop = math.log(stop_above) + 1e-9 if stop_above else None
    while scores:
        top = heapq.heappop(heap)
        v = top[2]
        if scores.get(v) != top:
            continue  # stale entry
        if log_stop is not None and top[1] > log_stop:
            entries = math.prod(cards[u] for u in adj[v]) * cards[v]
            if entries > stop_above:
                raise _CliqueTooLarge(entries, len(adj[v]) + 1)
        order.append(v)
        del scores[v]
        nb = adj[v]
        affected = set(nb)
        for a in nb:
            adj_a = adj[a]
            adj_a.discard(v)
            if fill_based:
                for b in nb:
                    if b > a and b not in adj_a:
                        # new fill edge (a, b): common neighbours see one fill edge fewer
                        affected.update(adj_a & adj[b])
            adj_a.update(nb)
            adj_a.discard(a)
        adj[v] = set()
        for a in affected:
            if a in scores:
                sc = _score(a, adj, cards, logc, heuristic)
                if sc != scores[a]:
                    scores[a] = sc
                    heapq.heappush(heap, sc)
    return order


def elimination_order(
    graph: FactorGraph, heuristic: str = "min_fill", evidence_vars: Iterable[str] | None = None
) -> list[str]:
    """A greedy elimination order of the free variables of ``graph`` (names), see the module docs.

    ``evidence_vars``: variables treated as clamped and left out (default: ``graph.evidence``).
    """
    free, clamped = _free_variables(graph, evidence_vars)
    adj, cards = _adjacency(graph, free, clamped)
    return [free[i] for i in _greedy_order(adj, cards, heuristic)]


def min_fill_order(
    graph: FactorGraph, evidence_vars: Iterable[str] | None = None, heuristic: str = "min_fill"
) -> list[str]:
    """Min-fill elimination order (names); ``heuristic`` may select ``"weighted_min_fill"``,
    ``"min_degree"`` or ``"min_weight"`` instead. Clamped variables (``evidence_vars``, default the
    graph's hard evidence) are excluded from the order."""
    return elimination_order(graph, heuristic=heuristic, evidence_vars=evidence_vars)


# ---------------------------------------------------------------------------------------------- cliques
def _eliminate(adj: list[set[int]], order: Sequence[int]) -> list[frozenset[int]]:
    """Cliques ``{v} u N(v)`` created by eliminating ``order`` on (a copy of) ``adj`` (one per variable)."""
    adj = [set(s) for s in adj]
    raw: list[frozenset[int]] = []
    for v in order:
        nb = adj[v]
        raw.append(frozenset(nb | {v}))
        for a in nb:
            adj[a].discard(v)
            adj[a].update(nb)
            adj[a].discard(a)
        adj[v] = set()
    return raw


def _elimination_tree(
    adj: list[set[int]], order: Sequence[int]
) -> tuple[list[frozenset[int]], list[tuple[int, int]]]:
    """Maximal cliques and junction-tree edges from an elimination order, in linear time.

    The elimination tree links the clique of ``v`` to the clique of the first-eliminated variable of
    ``clique(v) - {v}``; it has the running-intersection property. Each non-maximal clique then has a
    tree neighbour containing it (by that property) and is contracted into it. The result is a junction
    tree of the maximal cliques, hence a maximum-weight spanning forest of the clique graph with
    separator sizes as weights (Jensen & Jensen 1994).
    """
    raw = _eliminate(adj, order)
    pos = {v: k for k, v in enumerate(order)}
    n = len(raw)
    nbrs: list[set[int]] = [set() for _ in range(n)]
    for k in range(n):
        rest = [pos[u] for u in raw[k] if u != order[k]]
        if rest:
            p = min(rest)
            nbrs[k].add(p)
            nbrs[p].add(k)
    alive = [True] * n
    for k in range(n):
        c = raw[k]
        for m in sorted(nbrs[k]):
            if len(raw[m]) >= len(c) and c <= raw[m]:
                for x in nbrs[k]:
                    if x != m:
                        nbrs[x].discard(k)
                        nbrs[x].add(m)
                        nbrs[m].add(x)
                nbrs[m].discard(k)
                nbrs[k] = set()
                alive[k] = False
                break
    keep = [k for k in range(n) if alive[k]]
    new = {k: i for i, k in enumerate(keep)}
    edges = sorted({(min(new[a], new[b]), max(new[a], new[b])) for a in keep for b in nbrs[a]})
    return [raw[k] for k in keep], edges


def _maximal(raw: list[frozenset[int]]) -> list[frozenset[int]]:
    """Maximal cliques among ``raw`` (first occurrence kept, in order)."""
    member: dict[int, list[int]] = {}
    kept: list[frozenset[int]] = []
    for c in sorted(raw, key=len, reverse=True):
        first = min(c, key=lambda x: len(member.get(x, ())))
        if any(c <= kept[k] for k in member.get(first, ())):
            continue
        k = len(kept)
        kept.append(c)
        for x in c:
            member.setdefault(x, []).append(k)
    order = {c: i for i, c in reversed(list(enumerate(raw)))}
    return sorted(kept, key=order.__getitem__)


@dataclass
class JunctionTree:
    """Maximal cliques and the tree (forest) connecting them.

    Attributes
    ----------
    cliques:
        Tuples of variable names, each sorted by the variables' insertion index in the graph.
    edges:
        Tree edges ``(i, j)`` with ``i < j`` (indices into ``cliques``); a forest when the interaction
        graph is disconnected.
    cardinalities:
        ``{name: number of states}`` of the free variables.
    order:
        The elimination order the cliques come from (names).
    """

    cliques: list[tuple[str, ...]]
    edges: list[tuple[int, int]]
    cardinalities: dict[str, int]
    order: list[str] = field(default_factory=list)

    def separator(self, i: int, j: int) -> tuple[str, ...]:
        """Variables shared by cliques ``i`` and ``j`` (in the cliques' common sorted order)."""
        other = set(self.cliques[j])
        return tuple(n for n in self.cliques[i] if n in other)

    def clique_entries(self, i: int) -> int:
        return math.prod(self.cardinalities[n] for n in self.cliques[i])

    @property
    def treewidth(self) -> int:
        """Largest clique size minus one (``-1`` when there are no free variables)."""
        return max((len(c) for c in self.cliques), default=0) - 1

    @property
    def max_clique_states(self) -> int:
        return max((self.clique_entries(i) for i in range(len(self.cliques))), default=0)

    @property
    def separator_entries(self) -> int:
        """Entries of all separator tables."""
        return sum(math.prod(self.cardinalities[n] for n in self.separator(i, j)) for i, j in self.edges)

    @property
    def clique_table_entries(self) -> int:
        """Entries of all clique tables (the work of one pass of exact inference)."""
        return sum(self.clique_entries(i) for i in range(len(self.cliques)))

    @property
    def total_table_entries(self) -> int:
        """Entries of all clique tables plus all separator tables."""
        return self.clique_table_entries + self.separator_entries

    def check_running_intersection(self) -> None:
        """Raise ``AssertionError`` unless every variable's cliques form a connected subtree."""
        import networkx as nx

        t = nx.Graph()
        t.add_nodes_from(range(len(self.cliques)))
        t.add_edges_from(self.edges)
        assert nx.is_forest(t), "junction tree edges contain a cycle"
        holders: dict[str, list[int]] = {}
        for k, c in enumerate(self.cliques):
            for n in c:
                holders.setdefault(n, []).append(k)
        for n, ks in holders.items():
            assert nx.is_connected(t.subgraph(ks)), f"variable {n!r}: its cliques {ks} are not connected"


def _spanning_forest(cliques: list[frozenset[int]]) -> list[tuple[int, int]]:
    """Maximum spanning forest of the clique graph on separator size (Kruskal with union-find; ties
    broken by clique indices, so the result is deterministic). Only cliques sharing a variable are
    candidate neighbours."""
    holders: dict[int, list[int]] = {}
    for k, c in enumerate(cliques):
        for x in c:
            holders.setdefault(x, []).append(k)
    weights: dict[tuple[int, int], int] = {}
    for ks in holders.values():
        for a in range(len(ks)):
            for b in range(a + 1, len(ks)):
                key = (ks[a], ks[b])
                weights[key] = weights.get(key, 0) + 1
    root = list(range(len(cliques)))

    def find(a: int) -> int:
        while root[a] != a:
            root[a] = root[root[a]]
            a = root[a]
        return a

    edges: list[tuple[int, int]] = []
    for (a, b), _ in sorted(weights.items(), key=lambda kv: (-kv[1], kv[0])):
        ra, rb = find(a), find(b)
        if ra != rb:
            root[ra] = rb
            edges.append((a, b))
    return sorted(edges)


def junction_tree(
    graph: FactorGraph,
    order: Sequence[str] | None = None,
    evidence_vars: Iterable[str] | None = None,
    heuristic: str = "min_fill",
    method: str = "elimination",
) -> JunctionTree:
    """Junction tree of the free variables of ``graph`` from an elimination ``order`` (names; default
    the greedy ``heuristic`` order). ``order`` must list every free variable exactly once.

    ``method="elimination"`` (default, linear time) builds the tree from the elimination tree;
    ``method="spanning"`` runs Kruskal on the clique graph (separator sizes as weights). Both give a
    maximum-weight spanning forest, so the same total separator size."""
    if method not in ("elimination", "spanning"):
        raise ValueError(f"junction_tree: method must be 'elimination' or 'spanning', got {method!r}")
    free, clamped = _free_variables(graph, evidence_vars)
    adj, cards = _adjacency(graph, free, clamped)
    index = {n: i for i, n in enumerate(free)}
    if order is None:
        order_idx = _greedy_order(adj, cards, heuristic)
    else:
        unknown = [n for n in order if n not in index]
        if unknown:
            raise ValueError(f"elimination order names variables that are not free variables: {unknown[:10]}")
        order_idx = [index[n] for n in order]
        if len(set(order_idx)) != len(order_idx) or len(order_idx) != len(free):
            missing = [n for n in free if n not in set(order)]
            raise ValueError(
                f"elimination order must list each of the {len(free)} free variables once "
                f"(got {len(order_idx)} entries; missing {missing[:10]})"
            )
    if method == "elimination":
        cl, edges = _elimination_tree(adj, order_idx)
    else:
        cl = _maximal(_eliminate(adj, order_idx))
        edges = _spanning_forest(cl)
    cliques = [tuple(free[i] for i in sorted(c)) for c in cl]
    return JunctionTree(
        cliques=cliques,
        edges=edges,
        cardinalities={n: cards[i] for i, n in enumerate(free)},
        order=[free[i] for i in order_idx],
    )


# ---------------------------------------------------------------------------------------------- cost
@dataclass(frozen=True)
class ExactCost:
    """Size of exact inference on a graph.

    ``treewidth``: largest clique size minus one; ``max_clique_states``: entries of the largest clique
    table; ``total_table_entries``: entries of all clique and separator tables (float64 each);
    ``heuristic``: the ordering heuristic that gave these figures. ``complete`` is False when the
    computation stopped early at a ``limit`` (:func:`exact_cost`): the three figures are then lower
    bounds and exceed the limit. ``separator_entries``: the separator tables' share of
    ``total_table_entries`` (what streamed exact inference keeps in memory; 0 when not complete).
    """

    treewidth: int
    max_clique_states: int
    total_table_entries: int
    heuristic: str = "min_fill"
    complete: bool = True
    separator_entries: int = 0

    @property
    def clique_entries(self) -> int:
        """Entries of all clique tables (the work of one pass of exact inference)."""
        return self.total_table_entries - self.separator_entries

    @property
    def feasible_for_auto(self) -> bool:
        """True when ``total_table_entries <= AUTO_EXACT_MAX_TOTAL_ENTRIES``."""
        return self.complete and self.total_table_entries <= AUTO_EXACT_MAX_TOTAL_ENTRIES


def _tree_cost(adj: list[set[int]], cards: list[int], order: list[int]) -> tuple[int, int, int, int]:
    """(treewidth, largest clique entries, all clique + separator entries, separator entries)."""
    cl, edges = _elimination_tree(adj, order)
    sizes = [math.prod(cards[i] for i in c) for c in cl]
    sep = sum(math.prod(cards[i] for i in (cl[a] & cl[b])) for a, b in edges)
    tw = max((len(c) for c in cl), default=0) - 1
    return tw, max(sizes, default=0), sum(sizes) + sep, sep


def best_junction_tree(
    graph: FactorGraph, heuristics: Sequence[str] = ("min_fill", "weighted_min_fill")
) -> tuple[JunctionTree, ExactCost]:
    """The junction tree (free variables: those without hard evidence in ``graph``) of the best of
    ``heuristics`` by total table entries, with its cost."""
    order, cost = best_order(graph, None, heuristics)
    return junction_tree(graph, order), cost


def best_order(
    graph: FactorGraph,
    evidence_vars: Iterable[str] | None = None,
    heuristics: Sequence[str] = ("min_fill", "weighted_min_fill"),
    limit: float | None = None,
) -> tuple[list[str] | None, ExactCost]:
    """Try each heuristic and keep the order with the fewest total table entries (ties: first).

    With ``limit`` (table entries), a heuristic stops as soon as one of its cliques exceeds it; when
    every heuristic stops, the order is None and the cost is an incomplete lower bound."""
    free, clamped = _free_variables(graph, evidence_vars)
    adj, cards = _adjacency(graph, free, clamped)
    best: tuple[list[int], ExactCost] | None = None
    bound: ExactCost | None = None
    if not heuristics:
        raise ValueError("best_order: no heuristic given")
    for h in heuristics:
        try:
            order = _greedy_order(adj, cards, h, stop_above=limit)
        except _CliqueTooLarge as e:
            lb = ExactCost(e.size - 1, e.entries, e.entries, h, complete=False)
            if bound is None or lb.total_table_entries < bound.total_table_entries:
                bound = lb
            continue
        tw, mx, total, sep = _tree_cost(adj, cards, order)
        cost = ExactCost(tw, mx, total, h, separator_entries=sep)
        if best is None or cost.total_table_entries < best[1].total_table_entries:
            best = (order, cost)
    if best is None:
        assert bound is not None
        return None, bound
    return [free[i] for i in best[0]], best[1]


def exact_cost(
    graph: FactorGraph,
    evidence_vars: Iterable[str] | None = None,
    heuristics: Sequence[str] = ("min_fill", "weighted_min_fill"),
    limit: float | None = None,
) -> ExactCost:
    """Treewidth, largest clique table and total table entries of the junction tree exact inference
    would build (best of ``heuristics``), without allocating any table. Clamped variables
    (default: ``graph.evidence``) are excluded.

    Compare ``total_table_entries`` with :data:`AUTO_EXACT_MAX_TOTAL_ENTRIES` to decide whether exact
    inference is cheap. Pass ``limit`` (e.g. that constant) to stop early on graphs that are clearly
    too large: the result then has ``complete=False`` and lower-bound figures above ``limit``."""
    return best_order(graph, evidence_vars, heuristics, limit)[1]
