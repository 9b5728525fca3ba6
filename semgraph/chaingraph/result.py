"""The result object shared by every inference method (BP, exact)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from semgraph.chaingraph.distribution import Distribution, UnknownValueError, did_you_mean


class InconsistentEvidenceError(ValueError):
    """The evidence (or zero entries of the factors) gives the model zero probability."""


class NoSupportError(ValueError):
    """Loopy BP's messages ruled out every state of a variable.

    On a graph with loops this is *not* proof that the evidence is impossible (BP's messages are
    approximate); exact inference (:func:`semgraph.chaingraph.exact_infer`) decides. ``variables``
    names the variables concerned.
    """

    def __init__(self, message: str, variables: list[str] | None = None) -> None:
        super().__init__(message)
        self.variables = list(variables or [])


class SupportWarning(UserWarning):
    """BP converged on a model with zero entries, but could not show that the model (with its
    evidence) has positive probability: its decoding is an impossible assignment. The marginals may
    describe an impossible model; exact inference decides."""


class NonConvergenceWarning(UserWarning):
    """Loopy BP stopped (max iterations or time limit) before the belief change fell below tol."""


class InferenceResult:
    """Posterior quantities of a factor graph.

    Attributes
    ----------
    marginals:
        ``{variable name: probability vector}`` (sum-product) or normalised max-marginals
        (max-product), one entry per state, summing to 1. Clamped variables get their one-hot vector.
    factor_beliefs:
        ``{factor id: normalised table over the factor's scope}`` (same axis order as the factor).
        May be computed lazily on first access (BP does so: it is not needed for marginals).
    log_z:
        Natural log of the partition function given the evidence: exact for exact inference, the
        Bethe free-energy estimate for BP (``nan`` for max-product). May be computed lazily.
    map_assignment:
        ``{variable name: state index}`` -- argmax of the (max-)marginals; the MAP for max-product on
        trees and exact max-product, a decoding otherwise.
    iterations, residual, converged:
        BP sweeps done, final max change of any belief between the last two sweeps, and whether
        that change fell below the tolerance (1 / 0.0 / True for exact inference).
    method:
        ``"bp"``, ``"exact"``, ...; ``seconds`` the wall time; ``details`` method-specific extras.
    states:
        ``{variable name: state names}`` of the model (a mapping such as ``FactorGraph.variables``'
        ``Variable.states``, or a callable giving it); used by :meth:`distribution` to name the
        entries of a marginal. Without it the states are named ``"0", "1", ...``.

    ``factor_beliefs`` and ``log_z`` may be given as zero-argument callables; they are evaluated once,
    on first access.
    """

    def __init__(
        self,
        marginals: dict[str, np.ndarray],
        factor_beliefs=None,
        log_z=float("nan"),
        map_assignment: dict[str, int] | None = None,
        iterations: int = 0,
        residual: float = 0.0,
        converged: bool = True,
        method: str = "",
        seconds: float = 0.0,
        details: dict | None = None,
        states=None,
    ) -> None:
        self.marginals = marginals
        self._factor_beliefs = {} if factor_beliefs is None else factor_beliefs
        self._log_z = log_z
        self.map_assignment = {} if map_assignment is None else map_assignment
        self.iterations = iterations
        self.residual = residual
        self.converged = converged
        self.method = method
        self.seconds = seconds
        self.details = {} if details is None else details
        self._states = states

    @property
    def factor_beliefs(self) -> dict[int, np.ndarray]:
        if callable(self._factor_beliefs):
            self._factor_beliefs = self._factor_beliefs()
        return self._factor_beliefs

    @factor_beliefs.setter
    def factor_beliefs(self, value) -> None:
        self._factor_beliefs = value

    @property
    def log_z(self) -> float:
        if callable(self._log_z):
            self._log_z = float(self._log_z())
        return self._log_z

    @log_z.setter
    def log_z(self, value) -> None:
        self._log_z = value

    def __repr__(self) -> str:
        return (
            f"InferenceResult(method={self.method!r}, {len(self.marginals)} marginals, "
            f"iterations={self.iterations}, converged={self.converged}, residual={self.residual:.3g})"
        )

    def marginal(self, name: str) -> np.ndarray:
        try:
            return self.marginals[name]
        except KeyError:
            raise KeyError(f"no marginal for variable {name!r}") from None

    def set_state_names(self, states) -> None:
        """Attach the model's state names (see ``states`` in the class docstring)."""
        self._states = states

    def states(self, name: str) -> tuple[str, ...]:
        """State names of variable ``name`` (index order of its marginal)."""
        p = self.marginal(name)
        table = self._states() if callable(self._states) else self._states
        names = None if table is None else table.get(name)
        if names is None:
            return tuple(str(i) for i in range(len(p)))
        names = tuple(getattr(names, "states", names))
        if len(names) != len(p):
            raise ValueError(f"variable {name!r}: {len(names)} state names for a marginal of {len(p)} entries")
        return names

    def distribution(self, name: str) -> Distribution:
        """The marginal of ``name`` with its state names: a :class:`Distribution` (a Mapping
        ``state -> probability``; ``.to_pandas()``, ``.map()``, ...).

        >>> from semgraph.chaingraph import FactorGraph, infer
        >>> g = FactorGraph()
        >>> room = g.add_variable("room", ["kitchen", "office"])
        >>> _ = g.add_factor([room], [0.3, 0.7])
        >>> d = infer(g).distribution("room")
        >>> d.map(), round(d["kitchen"], 3)
        ('office', 0.3)
        """
        if name not in self.marginals:
            raise UnknownValueError(str(did_you_mean("variable", name, list(self.marginals))))
        return Distribution(self.states(name), np.asarray(self.marginal(name), dtype=float), variable=name)

    def distributions(self, names: Sequence[str] | None = None) -> dict[str, Distribution]:
        """:meth:`distribution` of each of ``names`` (default: every variable), in that order."""
        return {n: self.distribution(n) for n in (self.marginals if names is None else names)}

    def to_pandas(self, names: Sequence[str] | None = None):
        """The marginals as a long ``pandas.DataFrame`` with columns ``variable, state, probability``
        (one row per state of each of ``names``, default every variable); needs pandas."""
        try:
            import pandas as pd
        except ImportError:  # pragma: no cover - pandas comes with the test extra
            raise ImportError("InferenceResult.to_pandas() needs pandas (pip install pandas)") from None
        rows = [(n, s, float(p)) for n, d in self.distributions(names).items() for s, p in d.items()]
        return pd.DataFrame(rows, columns=["variable", "state", "probability"])

    def max_abs_difference(self, other: InferenceResult) -> float:
        """Largest absolute difference of any marginal entry between two results."""
        worst = 0.0
        for name, p in self.marginals.items():
            q = other.marginals[name]
            worst = max(worst, float(np.max(np.abs(np.asarray(p) - np.asarray(q)))))
        return worst
