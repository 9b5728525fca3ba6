"""Factor graphs: variables, factors, hard and soft evidence, editable after construction.

A :class:`FactorGraph` is the model every inference routine of :mod:`semgraph.chaingraph` consumes.
It stores

* variables (by name, in insertion order -- the order used by file formats and result arrays),
* factors (by integer id, ids are never reused),
* hard evidence ``{name: state index}`` (clamping) and soft evidence ``{name: likelihood vector}``.

Structure edits (adding or removing variables and factors) and evidence edits bump separate
counters (:attr:`structure_version`, :attr:`evidence_version`) so compiled forms and warm-start
messages can be reused safely (see :mod:`semgraph.chaingraph.bp`).
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Iterable, Iterator, Mapping, Sequence
from types import MappingProxyType

import numpy as np

from semgraph.chaingraph.factor import DiscreteFactor, FactorError, Variable, as_variable


class FactorGraph:
    """A factor graph over discrete variables.

    >>> g = FactorGraph()
    >>> a = g.add_variable("a", ["no", "yes"])
    >>> b = g.add_variable("b", 2)
    >>> fid = g.add_factor([a, b], [[1.0, 2.0], [3.0, 4.0]])
    >>> g.set_evidence("a", "yes")
    """

    def __init__(self) -> None:
        self._variables: dict[str, Variable] = {}
        self._factors: dict[int, DiscreteFactor] = {}
        self._var_factors: dict[str, list[int]] = {}
        self._next_factor_id = 0
        self.evidence: dict[str, int] = {}
        self.likelihoods: dict[str, np.ndarray] = {}
        self.structure_version = 0
        self.evidence_version = 0
        # Change log of evidence-level edits: (evidence_version after the edit, kind, key) with kind in
        # {"evidence", "likelihood", "table", "clear"}; lets compiled forms refresh only what changed.
        self._evidence_log: list[tuple[int, str, object]] = []
        # Change log of structure edits: (structure_version after the edit, kind, key) with kind in
        # {"add_variable", "remove_variable", "add_factor", "remove_factor"}; lets a compiled form be
        # extended by appended variables and factors instead of recompiled.
        self._structure_log: list[tuple[int, str, object]] = []

    _EVIDENCE_LOG_LIMIT = 100_000

    def _log_evidence(self, kind: str, key: object) -> None:
        self.evidence_version += 1
        self._evidence_log.append((self.evidence_version, kind, key))
        if len(self._evidence_log) > self._EVIDENCE_LOG_LIMIT:
            del self._evidence_log[: self._EVIDENCE_LOG_LIMIT // 2]

    def _log_structure(self, kind: str, key: object) -> None:
        self.structure_version += 1
        self._structure_log.append((self.structure_version, kind, key))
        if len(self._structure_log) > self._EVIDENCE_LOG_LIMIT:
            del self._structure_log[: self._EVIDENCE_LOG_LIMIT // 2]

    @staticmethod
    def _changes_since(log: list[tuple[int, str, object]], version: int, current: int):
        if version == current:
            return []
        if not log or log[0][0] > version + 1:
            return None
        # versions in the log increase by one per entry: binary search, then the tail only
        start = bisect_right(log, version, key=lambda entry: entry[0])
        return [(kind, key) for _, kind, key in log[start:]]

    def evidence_changes_since(self, version: int) -> list[tuple[str, object]] | None:
        """Evidence-level edits made after ``version`` as ``(kind, key)`` pairs, or None when the
        log no longer reaches back that far (the caller must then refresh everything)."""
        return self._changes_since(self._evidence_log, version, self.evidence_version)

    def structure_changes_since(self, version: int) -> list[tuple[str, object]] | None:
        """Structure edits made after ``version`` as ``(kind, key)`` pairs (``key``: a variable name
        or a factor id), or None when the log does not reach back that far."""
        return self._changes_since(self._structure_log, version, self.structure_version)

    # ------------------------------------------------------------------ variables
    def add_variable(self, name: str | Variable, states: int | Sequence[str] | None = None) -> Variable:
        """Add a variable given a :class:`Variable`, or a name with a state list or a cardinality.

        Re-adding an identical variable returns it; a clash of states raises :class:`FactorError`.
        """
        var = as_variable(name, states)
        old = self._variables.get(var.name)
        if old is not None:
            if old != var:
                raise FactorError(f"variable {var.name!r} already exists with states {list(old.states)}")
            return old
        self._variables[var.name] = var
        self._var_factors[var.name] = []
        self._log_structure("add_variable", var.name)
        return var

    def remove_variable(self, name: str, *, cascade: bool = False) -> None:
        """Remove a variable. Its factors are removed too when ``cascade`` is true; otherwise a
        variable still used by a factor raises :class:`FactorError`."""
        var = self.variable(name)
        used = list(self._var_factors[var.name])
        if used and not cascade:
            raise FactorError(
                f"variable {name!r} is used by factors {used}; remove them first or pass cascade=True"
            )
        for fid in used:
            self.remove_factor(fid)
        del self._variables[var.name]
        del self._var_factors[var.name]
        had_evidence = self.evidence.pop(var.name, None) is not None
        had_likelihood = self.likelihoods.pop(var.name, None) is not None   # both go, whichever was set
        if had_evidence or had_likelihood:
            self._log_evidence("clear", var.name)
        self._log_structure("remove_variable", var.name)

    def variable(self, name: str | Variable) -> Variable:
        key = name.name if isinstance(name, Variable) else name
        try:
            return self._variables[key]
        except KeyError:
            raise FactorError(f"unknown variable {key!r}") from None

    @property
    def variables(self) -> list[Variable]:
        return list(self._variables.values())

    @property
    def variables_by_name(self) -> Mapping[str, Variable]:
        """Read-only live view ``name -> Variable`` (no copy; it follows later edits of the graph)."""
        return MappingProxyType(self._variables)

    @property
    def variable_names(self) -> list[str]:
        return list(self._variables)

    def __contains__(self, name: object) -> bool:
        return name in self._variables

    @property
    def num_variables(self) -> int:
        return len(self._variables)

    # ------------------------------------------------------------------ factors
    def add_factor(
        self,
        scope: DiscreteFactor | Sequence[Variable | str],
        table: np.ndarray | Sequence | None = None,
        name: str | None = None,
    ) -> int:
        """Add a factor; returns its id. ``scope`` is a :class:`DiscreteFactor`, or variables (or
        their names, already in the graph) with a table. Unknown variables of a factor are added."""
        if isinstance(scope, DiscreteFactor):
            factor = scope if name is None else DiscreteFactor(scope.scope, scope.table, name)
        else:
            vars_ = [self.variable(v) if isinstance(v, str) else v for v in scope]
            if table is None:
                raise FactorError(f"add_factor({[v.name for v in vars_]}): no table given")
            factor = DiscreteFactor(tuple(vars_), np.asarray(table, dtype=np.float64), name)
        for v in factor.scope:
            self.add_variable(v)
        fid = self._next_factor_id
        self._next_factor_id += 1
        self._factors[fid] = factor
        for v in factor.scope:
            self._var_factors[v.name].append(fid)
        self._log_structure("add_factor", fid)
        return fid

    def remove_factor(self, factor_id: int) -> DiscreteFactor:
        try:
            factor = self._factors.pop(factor_id)
        except KeyError:
            raise FactorError(f"unknown factor id {factor_id}") from None
        for v in factor.scope:
            self._var_factors[v.name].remove(factor_id)
        self._log_structure("remove_factor", factor_id)
        return factor

    def replace_factor_table(self, factor_id: int, table: np.ndarray | Sequence) -> None:
        """Change a factor's table in place (same scope). Counts as an evidence-level change, so
        compiled structure is kept and BP warm-starts."""
        old = self.factor(factor_id)
        self._factors[factor_id] = DiscreteFactor(old.scope, np.asarray(table, dtype=np.float64), old.name)
        self._log_evidence("table", factor_id)

    def factor(self, factor_id: int) -> DiscreteFactor:
        try:
            return self._factors[factor_id]
        except KeyError:
            raise FactorError(f"unknown factor id {factor_id}") from None

    @property
    def factors(self) -> dict[int, DiscreteFactor]:
        """Mapping factor id -> factor (a copy of the mapping; factors themselves are immutable)."""
        return dict(self._factors)

    @property
    def factor_ids(self) -> list[int]:
        return list(self._factors)

    @property
    def num_factors(self) -> int:
        return len(self._factors)

    def factors_of(self, name: str | Variable) -> list[int]:
        """Ids of the factors whose scope contains the variable."""
        var = self.variable(name)
        return list(self._var_factors[var.name])

    def iter_factors(self) -> Iterator[tuple[int, DiscreteFactor]]:
        return iter(self._factors.items())

    # ------------------------------------------------------------------ evidence
    def set_evidence(self, name: str | Variable, state: int | str) -> None:
        """Clamp a variable to one state (hard evidence)."""
        var = self.variable(name)
        self.evidence[var.name] = var.state_index(state)
        self._log_evidence("evidence", var.name)

    def set_likelihood(self, name: str | Variable, likelihood: Sequence[float] | np.ndarray) -> None:
        """Soft evidence: multiply the variable's belief by a non-negative likelihood vector."""
        var = self.variable(name)
        vec = np.asarray(likelihood, dtype=np.float64).reshape(-1)
        if vec.shape != (var.cardinality,):
            raise FactorError(
                f"likelihood for {var.name!r} has {vec.size} entries, the variable has {var.cardinality} states"
            )
        if not np.all(np.isfinite(vec)) or np.any(vec < 0) or not vec.sum() > 0:
            raise FactorError(f"likelihood for {var.name!r} must be finite, non-negative and not all zero: {vec}")
        vec = vec.copy()
        vec.setflags(write=False)
        self.likelihoods[var.name] = vec
        self._log_evidence("likelihood", var.name)

    def update_evidence(self, evidence: Mapping[str, int | str]) -> None:
        for k, v in evidence.items():
            self.set_evidence(k, v)

    def clear_evidence(self, name: str | Variable | None = None) -> None:
        """Remove hard and soft evidence of one variable, or of all when ``name`` is None."""
        if name is None:
            names = set(self.evidence) | set(self.likelihoods)
            self.evidence.clear()
            self.likelihoods.clear()
            for n in sorted(names):
                self._log_evidence("clear", n)
            if not names:
                self._log_evidence("clear", None)
        else:
            var = self.variable(name)
            self.evidence.pop(var.name, None)
            self.likelihoods.pop(var.name, None)
            self._log_evidence("clear", var.name)

    def unary_evidence(self, name: str) -> np.ndarray | None:
        """The product of hard and soft evidence on a variable as a vector, or None if there is none."""
        var = self._variables[name]
        vec = None
        if name in self.likelihoods:
            vec = np.array(self.likelihoods[name], dtype=np.float64)
        if name in self.evidence:
            onehot = np.zeros(var.cardinality)
            onehot[self.evidence[name]] = 1.0
            vec = onehot if vec is None else vec * onehot
        return vec

    # ------------------------------------------------------------------ misc
    def copy(self) -> FactorGraph:
        g = FactorGraph()
        g._variables = dict(self._variables)
        g._factors = dict(self._factors)
        g._var_factors = {k: list(v) for k, v in self._var_factors.items()}
        g._next_factor_id = self._next_factor_id
        g.evidence = dict(self.evidence)
        g.likelihoods = dict(self.likelihoods)
        return g

    def neighbors(self, name: str) -> set[str]:
        """Names of the variables sharing a factor with ``name``."""
        out: set[str] = set()
        for fid in self.factors_of(name):
            out.update(self._factors[fid].variable_names)
        out.discard(name)
        return out

    def check(self) -> None:
        """Raise :class:`FactorError` if a factor refers to a variable that is not in the graph."""
        for fid, f in self._factors.items():
            for v in f.scope:
                if self._variables.get(v.name) != v:
                    raise FactorError(f"factor {fid} refers to unknown or changed variable {v.name!r}")

    def __repr__(self) -> str:
        return (
            f"FactorGraph({self.num_variables} variables, {self.num_factors} factors, "
            f"{len(self.evidence)} clamped, {len(self.likelihoods)} soft)"
        )


def from_factors(factors: Iterable[DiscreteFactor], variables: Iterable[Variable] = ()) -> FactorGraph:
    """Build a factor graph from factors (and optionally extra variables, added first in order)."""
    g = FactorGraph()
    for v in variables:
        g.add_variable(v)
    for f in factors:
        g.add_factor(f)
    return g
