"""Discrete variables and factors (potential tables over named variables).

Conventions
-----------
* A :class:`Variable` has a name and an ordered tuple of state names; its *cardinality* is the number
  of states. Variables compare by name and states.
* A :class:`DiscreteFactor` holds a *scope* (tuple of variables) and a non-negative ``numpy`` table
  whose axis ``i`` indexes the states of ``scope[i]`` (C order: the last variable changes fastest when
  the table is flattened). Tables may hold zeros (hard constraints); they may not hold negative, NaN
  or infinite entries.
* All operations return new factors; factors are immutable by convention (the table is made read-only).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np


class FactorError(ValueError):
    """A factor, variable or evidence is malformed (the message names the variable or factor)."""


@dataclass(frozen=True)
class Variable:
    """A discrete random variable with named states.

    Parameters
    ----------
    name:
        Unique name within a model (e.g. ``"room3.category"``).
    states:
        State names, in index order (e.g. ``("kitchen", "office", ...)``).
    """

    name: str
    states: tuple[str, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise FactorError(f"variable name must be a non-empty string, got {self.name!r}")
        states = tuple(str(s) for s in self.states)
        object.__setattr__(self, "states", states)
        if len(states) == 0:
            raise FactorError(f"variable {self.name!r} has no states")
        if len(set(states)) != len(states):
            raise FactorError(f"variable {self.name!r} has duplicate state names: {states}")

    @classmethod
    def with_cardinality(cls, name: str, cardinality: int) -> Variable:
        """A variable with states ``"0", "1", ..., str(cardinality - 1)``."""
        if int(cardinality) < 1:
            raise FactorError(f"variable {name!r}: cardinality must be >= 1, got {cardinality}")
        return cls(name, tuple(str(i) for i in range(int(cardinality))))

    @property
    def cardinality(self) -> int:
        return len(self.states)

    def state_index(self, state: int | str) -> int:
        """Index of ``state`` given as an index or a state name; raises :class:`FactorError`."""
        if isinstance(state, (int, np.integer)) and not isinstance(state, bool):
            if 0 <= int(state) < self.cardinality:
                return int(state)
            raise FactorError(
                f"variable {self.name!r}: state index {state} out of range 0..{self.cardinality - 1}"
            )
        try:
            return self.states.index(str(state))
        except ValueError:
            raise FactorError(
                f"variable {self.name!r} has no state {state!r}; states are {list(self.states)}"
            ) from None

    def __repr__(self) -> str:
        return f"Variable({self.name!r}, {self.cardinality} states)"


def as_variable(name: str | Variable, states: int | Sequence[str] | None = None) -> Variable:
    """A :class:`Variable` from a Variable, or a name with a state list or a cardinality."""
    if isinstance(name, Variable):
        return name
    if isinstance(states, (int, np.integer)):
        return Variable.with_cardinality(name, int(states))
    if states is None:
        raise FactorError(f"add_variable({name!r}): give the states or a cardinality")
    return Variable(name, tuple(states))


def _check_table(scope: tuple[Variable, ...], table: np.ndarray, what: str) -> np.ndarray:
    arr = np.asarray(table, dtype=np.float64)
    shape = tuple(v.cardinality for v in scope)
    if arr.shape != shape:
        if arr.size == int(np.prod(shape, dtype=np.int64)) and arr.ndim <= 1:
            arr = arr.reshape(shape)
        else:
            raise FactorError(
                f"{what}: table shape {arr.shape} does not match the scope cardinalities {shape} "
                f"of {[v.name for v in scope]}"
            )
    if not np.all(np.isfinite(arr)):
        raise FactorError(f"{what}: table holds NaN or infinite entries")
    if np.any(arr < 0):
        raise FactorError(f"{what}: table holds negative entries (min {arr.min():g})")
    return arr


@dataclass(frozen=True, eq=False)
class DiscreteFactor:
    """A non-negative table over a scope of discrete variables.

    ``table.shape == tuple(v.cardinality for v in scope)``; a flat table of the right size is reshaped.
    """

    scope: tuple[Variable, ...]
    table: np.ndarray = field(repr=False)
    name: str | None = None

    def __post_init__(self) -> None:
        scope = tuple(self.scope)
        object.__setattr__(self, "scope", scope)
        for v in scope:
            if not isinstance(v, Variable):
                raise FactorError(f"factor {self.name or ''}: scope entries must be Variable, got {v!r}")
        names = [v.name for v in scope]
        if len(set(names)) != len(names):
            raise FactorError(f"factor {self.name or names}: a variable appears twice in the scope {names}")
        arr = _check_table(scope, self.table, f"factor {self.name or names}")
        arr = np.array(arr, dtype=np.float64, copy=True)
        arr.setflags(write=False)
        object.__setattr__(self, "table", arr)

    # ------------------------------------------------------------------ basic views
    @property
    def variable_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.scope)

    @property
    def cardinalities(self) -> tuple[int, ...]:
        return tuple(v.cardinality for v in self.scope)

    def axis(self, variable: Variable | str) -> int:
        name = variable.name if isinstance(variable, Variable) else variable
        try:
            return self.variable_names.index(name)
        except ValueError:
            raise FactorError(f"variable {name!r} is not in the scope {list(self.variable_names)}") from None

    def __repr__(self) -> str:
        label = f"{self.name!r}, " if self.name else ""
        return f"DiscreteFactor({label}scope={list(self.variable_names)})"

    # ------------------------------------------------------------------ algebra
    def permute(self, order: Sequence[Variable | str]) -> DiscreteFactor:
        """The same factor with its axes in ``order`` (all scope variables, any order)."""
        axes = [self.axis(v) for v in order]
        if sorted(axes) != list(range(len(self.scope))):
            raise FactorError(f"permute: {order} is not a permutation of {list(self.variable_names)}")
        return DiscreteFactor(tuple(self.scope[a] for a in axes), np.transpose(self.table, axes), self.name)

    def product(self, other: DiscreteFactor) -> DiscreteFactor:
        """Pointwise product over the union of the scopes (this factor's variables first)."""
        scope = list(self.scope)
        for v in other.scope:
            if v.name in self.variable_names:
                mine = self.scope[self.axis(v)]
                if mine != v:
                    raise FactorError(f"product: variable {v.name!r} has different states in the two factors")
            else:
                scope.append(v)
        a = _expand(self.table, self.scope, scope)
        b = _expand(other.table, other.scope, scope)
        return DiscreteFactor(tuple(scope), a * b)

    __mul__ = product

    def marginalize(self, variables: Iterable[Variable | str]) -> DiscreteFactor:
        """Sum out ``variables``."""
        axes = tuple(sorted({self.axis(v) for v in variables}))
        keep = tuple(v for i, v in enumerate(self.scope) if i not in axes)
        return DiscreteFactor(keep, self.table.sum(axis=axes) if axes else self.table, self.name)

    def maximize(self, variables: Iterable[Variable | str]) -> DiscreteFactor:
        """Max out ``variables`` (max-marginal)."""
        axes = tuple(sorted({self.axis(v) for v in variables}))
        keep = tuple(v for i, v in enumerate(self.scope) if i not in axes)
        return DiscreteFactor(keep, self.table.max(axis=axes) if axes else self.table, self.name)

    def reduce(self, evidence: Mapping[str, int | str]) -> DiscreteFactor:
        """Condition on hard evidence ``{variable name: state index or name}``; evidence on variables
        outside the scope is ignored. The observed variables leave the scope."""
        index: list[object] = []
        keep: list[Variable] = []
        for v in self.scope:
            if v.name in evidence:
                index.append(v.state_index(evidence[v.name]))
            else:
                index.append(slice(None))
                keep.append(v)
        return DiscreteFactor(tuple(keep), self.table[tuple(index)], self.name)

    def normalize(self) -> DiscreteFactor:
        """Scale the table to sum to one; raises :class:`FactorError` when it sums to zero."""
        total = float(self.table.sum())
        if not total > 0:
            raise FactorError(f"factor {self.name or list(self.variable_names)}: cannot normalise an all-zero table")
        return DiscreteFactor(self.scope, self.table / total, self.name)

    def value(self, assignment: Mapping[str, int | str]) -> float:
        """Table entry at a full assignment of the scope."""
        idx = tuple(v.state_index(assignment[v.name]) for v in self.scope)
        return float(self.table[idx])


def _expand(table: np.ndarray, scope: Sequence[Variable], target: Sequence[Variable]) -> np.ndarray:
    """View ``table`` (over ``scope``) broadcastable to ``target`` (a superset of ``scope``)."""
    names = [v.name for v in scope]
    target_names = [v.name for v in target]
    order = sorted(range(len(names)), key=lambda i: target_names.index(names[i]))
    t = np.transpose(table, order) if order != list(range(len(names))) else table
    shape = [1] * len(target)
    for i in order:
        shape[target_names.index(names[i])] = scope[i].cardinality
    return t.reshape(shape)


def factor_product(factors: Sequence[DiscreteFactor]) -> DiscreteFactor:
    """Product of a non-empty sequence of factors."""
    if not factors:
        raise FactorError("factor_product: no factors given")
    out = factors[0]
    for f in factors[1:]:
        out = out.product(f)
    return out
