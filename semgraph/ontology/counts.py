"""Count distributions of the ontology's object models: the Poisson table P(n | rate), n = 0 .. max_count
with the last state meaning "max_count or more", in a few lines of numpy (no scipy.stats: it costs a
second of start-up for every command that loads a map).  :mod:`semgraph.conceptual.observation_models`
re-exports these for the conceptual map's tables."""

from __future__ import annotations

import numpy as np

#: Default number of count states of an object variable minus one: counts 0 .. 15 and "16 or more".
DEFAULT_MAX_COUNT = 16


def _log_factorials(n_max: int) -> np.ndarray:
    """log(n!) for n = 0 .. n_max, shape ``(n_max + 1,)``."""
    return np.concatenate([[0.0], np.cumsum(np.log(np.arange(1, n_max + 1, dtype=float)))])


def _xlogy(x: np.ndarray, y) -> np.ndarray:
    """x * log(y) with 0 * log(0) = 0 (the convention of the pmfs below)."""
    x = np.asarray(x, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(x == 0, 0.0, x * np.log(y))


def _poisson_log_pmf(n: np.ndarray, lam: np.ndarray, log_fact: np.ndarray) -> np.ndarray:
    """log P(N = n) for N ~ Poisson(lam); broadcasting n against lam (lam = 0 allowed)."""
    return _xlogy(n, lam) - lam - log_fact[n]


def poisson_count_table(rates: np.ndarray, max_count: int = DEFAULT_MAX_COUNT) -> np.ndarray:
    """p(n | category) for n = 0 .. max_count (last state: n >= max_count), Poisson with the given rates.

    ``rates`` is ``(n_categories,)`` of lambda >= 0 (lambda = 0: no object, all mass on n = 0).
    Returns ``(n_categories, max_count + 1)``, rows summing to 1.
    """
    lam = np.asarray(rates, dtype=float).reshape(-1, 1)
    if np.any(lam < 0) or not np.all(np.isfinite(lam)):
        raise ValueError(f"Poisson rates must be finite and >= 0, got {rates}")
    n = np.arange(max_count)[None, :]
    lam_max = float(lam.max()) if lam.size else 0.0
    # P(N >= max_count) as the series of its terms (no cancellation for small tails), over enough
    # terms that the rest is below double precision; 1 - P(N < max_count) when that would be long
    extra = int(np.ceil(lam_max + 40.0 * np.sqrt(lam_max) + 60.0))
    log_fact = _log_factorials(max_count + (extra if extra <= 100_000 else 0))
    head = np.exp(_poisson_log_pmf(n, lam, log_fact))
    if extra <= 100_000:
        t = np.arange(max_count, max_count + extra + 1)[None, :]
        tail = np.exp(_poisson_log_pmf(t, lam, log_fact)).sum(axis=1, keepdims=True)
    else:
        tail = np.clip(1.0 - head.sum(axis=1, keepdims=True), 0.0, 1.0)
    table = np.concatenate([head, tail], axis=1)
    return table / table.sum(axis=1, keepdims=True)
