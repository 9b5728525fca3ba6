"""A chain graph whose factor graph is kept up to date edit by edit (the conceptual map's model).

:class:`ChainGraph.convert <semgraph.chaingraph.chain_graph.ChainGraph.convert>` turns a finished chain
graph into a factor graph in one go, adding a normaliser ``1 / Z_tau(pa)`` for every chain component
with parents and more than one factor.  A growing map cannot afford that on every edit.  The chain
graphs of the conceptual map have a structure that needs no normaliser at all:

* the room-category variables form the undirected part: potentials (the category prior, room-room
  connectivity, human assertions) link them into one or more parentless components, whose constant
  ``Z`` only scales the joint;
* every property, object-count and place-property variable is the **child of exactly one
  conditional** ``p(child | room category)`` and takes part in no potential: its component is
  ``{child}`` with a single normalised table, so ``Z_tau(pa) = 1``.

:class:`LiveChainGraph` enforces that structure on every edit (a conditional's child must be a
variable without factors, and stays out of potentials) and mirrors each conditional and potential as
one factor of :attr:`~LiveChainGraph.factor_graph`, which is then *exactly* the conversion of
the chain graph (:meth:`~semgraph.chaingraph.chain_graph.ChainGraph.to_factor_graph` gives the same
factors; tests check both against exact inference).  The rule also keeps the graph of components
acyclic: a conditional always creates a new component, which cannot be an ancestor of older ones.

>>> cg = LiveChainGraph()
>>> room = cg.add_variable("room", ["kitchen", "office"])
>>> _ = cg.add_potential(["room"], [0.3, 0.7], name="prior")
>>> shape = cg.add_variable("shape", ["square", "elongated"])
>>> fid = cg.add_conditional("shape", ["room"], [[0.7, 0.3], [0.4, 0.6]])
>>> len(cg.factor_graph.factors), cg.components()
(2, [('room',), ('shape',)])
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from semgraph.chaingraph.chain_graph import ChainGraph, ChainGraphError, Conditional, Potential
from semgraph.chaingraph.exact import exact_infer
from semgraph.chaingraph.factor import DiscreteFactor, Variable
from semgraph.chaingraph.factor_graph import FactorGraph

__all__ = ["LiveChainGraph"]


class LiveChainGraph(ChainGraph):
    """A :class:`~semgraph.chaingraph.chain_graph.ChainGraph` with a live factor graph (module docs).

    Tables are keyed by the id of their factor in :attr:`factor_graph` (``add_conditional`` /
    ``add_potential`` return it); :meth:`remove_factor` and :meth:`remove_variable` edit both.
    Evidence is the factor graph's (:meth:`set_evidence`, :meth:`set_likelihood` delegate to it).
    """

    def __init__(self) -> None:  # noqa: D107 - see the class docstring
        self._variables: dict[str, Variable] = {}
        self._tables: dict[int, Conditional | Potential] = {}
        #: conditional child -> id of its factor (the child's only factor)
        self._child_factor: dict[str, int] = {}
        self.factor_graph = FactorGraph()
        #: checked read-only input tables, by (kind, id, cardinalities): the same table object shared by many
        #: factors (a map's p(size | category) for every room) is checked once; writeable inputs every time
        self._checked: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    # ------------------------------------------------------------------ views of the base class
    @property
    def conditionals(self) -> list[Conditional]:
        return [t for t in self._tables.values() if isinstance(t, Conditional)]

    @property
    def potentials(self) -> list[Potential]:
        return [t for t in self._tables.values() if isinstance(t, Potential)]

    @property
    def evidence(self) -> dict[str, int]:
        return self.factor_graph.evidence

    @property
    def likelihoods(self) -> dict[str, np.ndarray]:
        return self.factor_graph.likelihoods

    def table(self, factor_id: int) -> Conditional | Potential:
        """The conditional or potential behind factor ``factor_id``."""
        try:
            return self._tables[factor_id]
        except KeyError:
            raise ChainGraphError(f"unknown factor id {factor_id}") from None

    # ------------------------------------------------------------------ edits
    def add_variable(self, name: str | Variable, states: int | Sequence[str] | None = None) -> Variable:
        var = super().add_variable(name, states)
        if var.name not in self.factor_graph:
            self.factor_graph.add_variable(var)
        return var

    def add_conditional(self, child: str | Variable, parents: Sequence[str | Variable],
                        table: np.ndarray | Sequence, name: str | None = None) -> int:
        """Add ``p(child | parents)`` (axes ``(parents..., child)``, rows summing to 1 over the child) and
        its factor; returns the factor id.  The child must not have any factor yet (module docs)."""
        c = self._resolve(child)
        if self.factor_graph.factors_of(c):
            raise ChainGraphError(
                f"conditional p({c} | ...): {c!r} already has factors; in a live chain graph a conditional's "
                "child has exactly one table (otherwise its component would need a normaliser: use ChainGraph.convert)")
        ps = tuple(self._resolve(p) for p in parents)
        what = f"conditional p({c} | {', '.join(ps)})"
        if c in ps or len(set(ps)) != len(ps):
            raise ChainGraphError(f"{what}: a variable is listed twice")
        cond = Conditional(c, ps, self._checked_table("conditional", ps + (c,), table,
                                                      lambda: self._check_conditional(ps, c, table, what)), name)
        scope = tuple(self._variables[p] for p in ps) + (self._variables[c],)
        fid = self.factor_graph.add_factor(DiscreteFactor(scope, cond.table, name))
        self._tables[fid] = cond
        self._child_factor[c] = fid
        return fid

    def add_potential(self, variables: Sequence[str | Variable], table: np.ndarray | Sequence,
                      name: str | None = None) -> int:
        """Add an undirected potential and its factor; returns the factor id.  Its variables must not be
        children of conditionals (module docs)."""
        vs = tuple(self._resolve(v) for v in variables)
        children = [v for v in vs if v in self._child_factor]
        if children:
            raise ChainGraphError(
                f"potential over {list(vs)}" + (f" ({name})" if name else "") + f": {children} are children of "
                "conditionals; in a live chain graph they take part in no potential")
        if not vs:
            raise ChainGraphError("a potential needs at least one variable")
        if len(set(vs)) != len(vs):
            raise ChainGraphError(f"potential over {list(vs)}: a variable is listed twice")
        arr = self._checked_table("potential", vs, table, lambda: self._check_table(
            tuple(self._variables[v] for v in vs), table, f"potential over {list(vs)}"))
        fid = self.factor_graph.add_factor(DiscreteFactor(tuple(self._variables[v] for v in vs), arr, name))
        self._tables[fid] = Potential(vs, arr, name)
        return fid

    def _checked_table(self, kind: str, names: tuple[str, ...], table, check) -> np.ndarray:
        if not (isinstance(table, np.ndarray) and not table.flags.writeable):
            return check()
        key = (kind, id(table), tuple(self._variables[n].cardinality for n in names))
        hit = self._checked.get(key)
        if hit is not None and hit[0] is table:
            return hit[1]
        arr = check()
        self._checked[key] = (table, arr)  # the input is kept alive, so its id is not reused
        return arr

    def remove_factor(self, factor_id: int) -> None:
        """Remove a conditional or potential and its factor."""
        t = self.table(factor_id)
        self.factor_graph.remove_factor(factor_id)
        del self._tables[factor_id]
        if isinstance(t, Conditional):
            del self._child_factor[t.child]

    def remove_variable(self, name: str, *, cascade: bool = False) -> None:
        """Remove a variable; with ``cascade`` its tables too (otherwise a variable in use raises)."""
        var = self.variable(name)
        used = self.factor_graph.factors_of(var.name)
        if used and not cascade:
            raise ChainGraphError(f"variable {var.name!r} is still used by {len(used)} table(s)")
        for fid in used:
            self.remove_factor(fid)
        self.factor_graph.remove_variable(var.name)
        del self._variables[var.name]

    # ------------------------------------------------------------------ evidence: the factor graph's
    def set_evidence(self, name: str | Variable, state: int | str) -> None:
        self.factor_graph.set_evidence(self.variable(name).name, state)

    def set_likelihood(self, name: str | Variable, likelihood: Sequence[float] | np.ndarray) -> None:
        self.factor_graph.set_likelihood(self.variable(name).name, likelihood)

    def clear_evidence(self, name: str | Variable | None = None) -> None:
        self.factor_graph.clear_evidence(None if name is None else self.variable(name).name)

    # ------------------------------------------------------------------ exact inference
    def _conditionals_by_parent(self) -> dict[str, list[int]]:
        """Parent variable -> ids of the conditionals it is a parent of."""
        kids: dict[str, list[int]] = {}
        for fid, t in self._tables.items():
            if isinstance(t, Conditional):
                for p in t.parents:
                    kids.setdefault(p, []).append(fid)
        return kids

    def _evidence_vector(self, fg: FactorGraph, name: str) -> np.ndarray:
        """A fresh vector over the variable's states: one-hot for hard evidence, the likelihood, or ones."""
        card = self._variables[name].cardinality
        if name in fg.evidence:
            e = np.zeros(card)
            e[fg.evidence[name]] = 1.0
            return e
        return np.array(fg.likelihoods.get(name, np.ones(card)), dtype=float)

    def _sum_out_children(self, fg: FactorGraph):
        """Per conditional, bottom-up: ``e'(c)`` = the child's evidence times the messages of its own
        children, and ``m(ps) = sum_c T(ps, c) e'(c)``.  Returns ``({fid: (T * e', m)}, core fids)``, the
        core fids being the conditionals whose parents are all parentless-part variables.  A nested
        conditional (a parent that is itself a child) must have exactly one parent."""
        kids = self._conditionals_by_parent()
        out: dict[int, tuple[np.ndarray, np.ndarray]] = {}

        def visit(fid: int) -> np.ndarray:  # m of conditional fid (memoised in out)
            if fid in out:
                return out[fid][1]
            t = self._tables[fid]
            e = self._evidence_vector(fg, t.child)
            for k in kids.get(t.child, ()):
                if len(self._tables[k].parents) != 1:
                    raise ChainGraphError(f"{self._tables[k].child!r} has a child-variable parent among several")
                e = e * visit(k)
            te = t.table * e
            out[fid] = (te, te.sum(axis=-1))
            return out[fid][1]

        core = [fid for fid, t in self._tables.items() if isinstance(t, Conditional)
                and not any(p in self._child_factor for p in t.parents)]
        for fid in core:
            visit(fid)
        return out, core

    def core_graph(self, evidence_from: FactorGraph | None = None) -> tuple[FactorGraph, dict[int, int | None]]:
        """The parentless part (room categories, potentials) with every conditional summed out exactly into
        a factor ``m(ps) = sum_c p(c | ps) e'(c)`` over its parents (``e'``: the child's evidence times
        the messages of the child's own children; the factors of one parent multiplied into one).  Returns
        the core graph and ``{conditional fid: core factor id, or None when merged into its parent's}``.  ``evidence_from``: the factor graph whose evidence is used (default
        :attr:`factor_graph`; e.g. a forked copy with extra conditions)."""
        core, where, _ = self._core(self.factor_graph if evidence_from is None else evidence_from)
        return core, where

    def _core(self, fg: FactorGraph):
        summed, core_fids = self._sum_out_children(fg)
        core = FactorGraph()
        for t in self._tables.values():
            if isinstance(t, Potential):
                core.add_factor([self._variables[v] for v in t.variables], t.table)
        # single-parent conditionals: one product factor per parent (fewer, larger-scope-free factors);
        # a conditional with several parents keeps a factor of its own (its parents' joint belief is needed)
        unary: dict[str, np.ndarray] = {}
        where: dict[int, int | None] = {}
        for fid in core_fids:
            ps = self._tables[fid].parents
            if len(ps) == 1:
                unary[ps[0]] = unary[ps[0]] * summed[fid][1] if ps[0] in unary else summed[fid][1]
                where[fid] = None
            else:
                where[fid] = core.add_factor([self._variables[p] for p in ps], summed[fid][1])
        for v, vec in unary.items():
            core.add_factor([self._variables[v]], vec)
        for name in core.variable_names:
            if name in fg.evidence:
                core.set_evidence(name, fg.evidence[name])
            elif name in fg.likelihoods:
                core.set_likelihood(name, fg.likelihoods[name])
        return core, where, summed

    def exact_marginals(self, evidence_from: FactorGraph | None = None) -> dict[str, np.ndarray]:
        """Exact posterior marginals of every variable: a junction tree on :meth:`core_graph`, then the
        children top-down, ``P(c) = sum_ps w(ps) T(ps, c) e'(c)`` with ``w = Bel(ps) / m(ps)`` (0 where
        ``m = 0``) -- ``Bel`` the exact belief of the parents (a core factor's belief, or the parent's
        marginal for a nested conditional).  Raises
        :class:`~semgraph.chaingraph.exact.ExactInferenceTooLarge` when the core is too large."""
        fg = self.factor_graph if evidence_from is None else evidence_from
        core, where, summed = self._core(fg)
        res = exact_infer(core, factor_beliefs=any(c is not None for c in where.values()))
        out = {name: np.asarray(res.marginals[name], dtype=float) for name in core.variable_names}
        kids = self._conditionals_by_parent()

        def child_marginal(fid: int, bel: np.ndarray) -> None:
            te, m = summed[fid]
            with np.errstate(divide="ignore", invalid="ignore"):
                w = np.where(m > 0, bel / np.where(m > 0, m, 1.0), 0.0)
            p = np.tensordot(w, te, axes=(tuple(range(w.ndim)), tuple(range(w.ndim))))
            child = self._tables[fid].child
            out[child] = p / p.sum()
            for k in kids.get(child, ()):
                child_marginal(k, out[child])

        for fid, cfid in where.items():
            bel = out[self._tables[fid].parents[0]] if cfid is None else res.factor_beliefs[cfid]
            child_marginal(fid, np.asarray(bel, dtype=float))
        for name in self._variables:  # variables without any table: their evidence alone
            if name not in out:
                e = self._evidence_vector(fg, name)
                out[name] = e / e.sum()
        return out

    # ------------------------------------------------------------------ copies
    def copy(self) -> LiveChainGraph:
        """An independent copy (tables are shared: they are read-only); the factor graph is copied with
        its factor ids."""
        other = LiveChainGraph.__new__(LiveChainGraph)
        other._variables = dict(self._variables)
        other._tables = dict(self._tables)
        other._child_factor = dict(self._child_factor)
        other._checked = dict(self._checked)
        other.factor_graph = self.factor_graph.copy()
        return other

    def __repr__(self) -> str:
        return (f"LiveChainGraph({len(self._variables)} variables, {len(self.conditionals)} conditionals, "
                f"{len(self.potentials)} potentials)")
