"""Discrete distributions over named states: the query API's answers and named marginals of inference results."""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np


class QueryError(ValueError):
    """A query names something unknown or is malformed; the message lists close matches."""


class UnknownValueError(QueryError, KeyError):
    """A :class:`Distribution` was asked for a value it does not have (a ``KeyError`` too)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


def did_you_mean(kind: str, name: str, choices: Iterable[str]) -> QueryError:
    """A :class:`QueryError` for an unknown ``name`` that suggests the closest ``choices``."""
    choices = sorted(set(choices))
    close = difflib.get_close_matches(name, choices, n=3, cutoff=0.5)
    hint = f" — did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    shown = ", ".join(choices[:12]) + (", ..." if len(choices) > 12 else "")
    return QueryError(f"no {kind} {name!r}{hint} (known: {shown})")


@dataclass(frozen=True, eq=False)
class Distribution(Mapping):
    """A probability distribution over named values (a room's category, a property, a count).

    A read-only :class:`collections.abc.Mapping` ``value -> probability``: ``dict(d)``,
    ``d.keys()``, ``d.items()``, ``d.values()`` (the probabilities), ``"kitchen" in d``,
    ``d.get("x", 0.0)``; an unknown value raises :class:`UnknownValueError` (a ``QueryError`` and a
    ``KeyError``) listing close matches. ``states`` is the tuple of value names and
    ``probabilities`` the read-only vector aligned with it, summing to 1.
    """

    states: tuple[str, ...]
    probabilities: np.ndarray
    variable: str = ""

    def __post_init__(self) -> None:
        p = np.array(self.probabilities, dtype=float).reshape(-1)
        if p.shape[0] != len(self.states):
            raise ValueError(f"{len(self.states)} values but {p.shape[0]} probabilities")
        p.setflags(write=False)
        object.__setattr__(self, "probabilities", p)
        object.__setattr__(self, "states", tuple(self.states))

    def __getitem__(self, value: str) -> float:
        try:
            return float(self.probabilities[self.states.index(value)])
        except ValueError:
            raise UnknownValueError(str(did_you_mean("value", value, self.states))) from None

    def __iter__(self):
        return iter(self.states)

    def __len__(self) -> int:
        return len(self.states)

    def __contains__(self, value: object) -> bool:
        return value in self.states

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Mapping):
            return dict(self.items()) == dict(other.items())
        return NotImplemented

    __hash__ = None

    def to_pandas(self):
        """The distribution as a ``pandas.Series`` (index: the values, name: the variable); needs pandas."""
        try:
            import pandas as pd
        except ImportError:  # pragma: no cover - pandas comes with the test extra
            raise ImportError("Distribution.to_pandas() needs pandas (pip install pandas)") from None
        return pd.Series(self.probabilities.copy(), index=list(self.states), name=self.variable or None)

    def map(self) -> str:
        """The most probable value (first one on ties)."""
        return self.states[int(np.argmax(self.probabilities))]

    def entropy(self) -> float:
        """Shannon entropy in nats."""
        p = self.probabilities[self.probabilities > 0]
        return float(-(p * np.log(p)).sum())

    def as_dict(self) -> dict[str, float]:
        return {v: float(p) for v, p in zip(self.states, self.probabilities)}

    def top(self, k: int = 3) -> list[tuple[str, float]]:
        order = np.argsort(-self.probabilities, kind="stable")[:k]
        return [(self.states[i], float(self.probabilities[i])) for i in order]

    def __repr__(self) -> str:
        top = ", ".join(f"{v}: {p:.3f}" for v, p in self.top(3))
        label = f"{self.variable}: " if self.variable else ""
        return f"Distribution({label}{top}{', ...' if len(self.states) > 3 else ''})"
