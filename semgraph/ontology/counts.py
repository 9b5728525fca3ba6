"""Count distributions of the ontology's object models: the Poisson table P(n | rate), n = 0 .. max_count
with the last state meaning "max_count or more", and the object detector's likelihood p(d detected | n
present) (:func:`detection_likelihood`), in a few lines of numpy (no scipy.stats: it costs a second of
start-up for every command that loads a map).  :mod:`semgraph.conceptual.observation_models` re-exports
these for the conceptual map's tables; the ontology learner fits detector models with the same
likelihood (:func:`semgraph.ontology.learning.fit_detector`)."""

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


#: Largest accepted number of detections in one search of a room (far beyond any real detector run).
MAX_DETECTIONS = 10**9


def _binomial_log_pmf(k: np.ndarray, n: np.ndarray, p: float, log_fact: np.ndarray) -> np.ndarray:
    """log P(K = k) for K ~ Binomial(n, p), broadcasting k against n; -inf where k > n."""
    k, n = np.broadcast_arrays(k, n)
    ok = k <= n
    nk = np.where(ok, n - k, 0)
    with np.errstate(invalid="ignore"):
        out = (log_fact[n] - log_fact[np.where(ok, k, 0)] - log_fact[nk]
               + _xlogy(k, p) + _xlogy(nk, 1.0 - p))
    return np.where(ok, out, -np.inf)


def detection_likelihood(detected: int, true_positive: float, true_negative: float,
                         max_count: int = DEFAULT_MAX_COUNT, false_alarm_ratio: float = 0.5) -> np.ndarray:
    """Likelihood p(d detected instances | n present), as a function of n = 0 .. max_count.

    The room was searched for the object class and ``detected`` distinct instances were found (after
    data association). Model: each present instance is detected independently with probability
    ``true_positive`` (Binomial); false alarms add ``m`` spurious instances with p(m = 0) =
    ``true_negative`` and p(m) = (1 - true_negative)(1 - r) r^(m-1) for m >= 1 (geometric, ratio
    ``false_alarm_ratio``). ``detected = 0`` is the "searched but not seen" observation.

    Only ``k <= min(detected, max_count)`` true detections are possible (at most ``max_count``
    instances are modelled), so the sum has at most ``max_count + 1`` terms whatever ``detected``
    is; it is evaluated in the log domain and, only when the probabilities would underflow, scaled
    by a constant (a likelihood is defined up to a constant), so a huge ``detected`` (many false
    alarms) neither underflows nor takes long.
    ``detected`` above :data:`MAX_DETECTIONS` is refused.
    """
    if isinstance(detected, bool) or not isinstance(detected, (int, np.integer)):
        raise ValueError(f"detected count must be a whole number, got {detected!r}")
    detected = int(detected)
    if detected < 0:
        raise ValueError(f"detected count must be >= 0, got {detected}")
    if detected > MAX_DETECTIONS:
        raise ValueError(f"detected count {detected} is above the limit of {MAX_DETECTIONS} detections per search")
    for name, v in (("true_positive", true_positive), ("true_negative", true_negative)):
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {v}")
    n = np.arange(max_count + 1)
    r = float(false_alarm_ratio)
    k = np.arange(min(detected, max_count) + 1)  # true detections; detected - k false alarms
    m = detected - k
    with np.errstate(divide="ignore"):
        log_fa = np.where(m == 0, np.log(true_negative),
                          np.log1p(-true_negative) + np.log1p(-r) + (m - 1).astype(float) * np.log(r))
        log_terms = (_binomial_log_pmf(k[:, None], n[None, :], true_positive, _log_factorials(max_count))
                     + log_fa[:, None])  # (k, n)
    top = np.max(log_terms)
    if not np.isfinite(top):
        raise ValueError(
            f"{detected} detections are impossible under the detector model (tp={true_positive}, tn={true_negative})")
    # absolute probabilities p(d | n) when they are representable; scaled by exp(-top) when they
    # would underflow (huge d) -- a likelihood only matters up to a constant factor
    shift = top if top < -600.0 else 0.0
    return np.exp(log_terms - shift).sum(axis=0)
