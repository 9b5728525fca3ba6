"""Small pure functions for the probability tables of the conceptual map.

Conventions: tables are numpy arrays with the room-category axis first, ``(n_categories, ...)``;
object counts are truncated at ``max_count``: the last count state means "``max_count`` or more".
"""

from __future__ import annotations

import math

import numpy as np

# scipy.stats is not imported here: it costs seconds of start-up for every CLI command that loads a
# map (`semgraph query`); the pmfs are a few lines of numpy (the Poisson ones live with the ontology's
# count models, :mod:`semgraph.ontology.counts`, and are re-exported here).
from semgraph.ontology.counts import DEFAULT_MAX_COUNT, _log_factorials, _xlogy, poisson_count_table  # noqa: F401


def _binomial_log_pmf(k: np.ndarray, n: np.ndarray, p: float, log_fact: np.ndarray) -> np.ndarray:
    """log P(K = k) for K ~ Binomial(n, p), broadcasting k against n; -inf where k > n."""
    k, n = np.broadcast_arrays(k, n)
    ok = k <= n
    nk = np.where(ok, n - k, 0)
    with np.errstate(invalid="ignore"):
        out = (log_fact[n] - log_fact[np.where(ok, k, 0)] - log_fact[nk]
               + _xlogy(k, p) + _xlogy(nk, 1.0 - p))
    return np.where(ok, out, -np.inf)

#: Largest accepted ``max_count``: every room holds one count variable of ``max_count + 1`` states
#: per object class, so memory grows as rooms x objects x max_count (10^7 took 4.7 GB for one room).
MAX_COUNT_LIMIT = 1000
#: Largest accepted number of detections in one search of a room (far beyond any real detector run).
MAX_DETECTIONS = 10**9


def check_max_count(max_count, key: str = "max_count") -> int:
    """``max_count`` as an int in 1 .. :data:`MAX_COUNT_LIMIT`, else ValueError naming ``key``."""
    if isinstance(max_count, bool) or not isinstance(max_count, (int, np.integer)):
        raise ValueError(f"{key} must be a whole number, got {max_count!r}")
    if not 1 <= int(max_count) <= MAX_COUNT_LIMIT:
        raise ValueError(f"{key} must be between 1 and {MAX_COUNT_LIMIT} (count states 0 .. {key}), "
                         f"got {max_count}")
    return int(max_count)


def count_values(max_count: int = DEFAULT_MAX_COUNT) -> np.ndarray:
    """Numeric value used for each count state when computing expectations (the tail state counts
    as ``max_count``, a lower bound; with the default 16 the truncation is negligible for rates < 8)."""
    return np.arange(max_count + 1, dtype=float)


def count_state_names(max_count: int = DEFAULT_MAX_COUNT) -> list[str]:
    return [str(i) for i in range(max_count)] + [f"{max_count}+"]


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


def count_assertion_likelihood(value: int | str, match: float = 0.8, max_count: int = DEFAULT_MAX_COUNT) -> np.ndarray:
    """phi_ha over count states for an asserted count: an integer (``exactly n``), ``"present"``
    (n >= 1) or ``"absent"`` (n = 0).

    An exact count is one of ``max_count + 1`` possible utterances: ``match`` on the matching state,
    ``1 - match`` spread over the others (0.8 / 0.2 as in the paper). "present" / "absent" is a
    yes/no utterance: ``match`` on every state it is true for and ``1 - match`` on the others
    (spreading ``match`` over the 16 "present" states would make the assertion *lower* P(present)).
    """
    k = max_count + 1
    matched = np.zeros(k, dtype=bool)
    if isinstance(value, str):
        key = value.strip().lower()
        if key in ("present", "yes", "some", "at least one"):
            matched[1:] = True
            return np.where(matched, match, 1.0 - match)
        elif key in ("absent", "no", "none"):
            matched[0] = True
            return np.where(matched, match, 1.0 - match)
        elif key.isdigit():
            matched[min(int(key), max_count)] = True
        else:
            raise ValueError(f"object assertion value must be a count, 'present' or 'absent', got {value!r}")
    else:
        if int(value) < 0:
            raise ValueError(f"asserted count must be >= 0, got {value}")
        matched[min(int(value), max_count)] = True
    n_match = int(matched.sum())
    if n_match == k:
        return np.full(k, 1.0 / k)
    return np.where(matched, match / n_match, (1.0 - match) / (k - n_match))


def placeholder_space_probability(associated_space: float, scale: float = 5.0) -> float:
    """p(ph): probability that a placeholder leads on to more unexplored space, from its associated
    space (m^2 of visible free space not yet assigned to a place): ``1 - exp(-A / scale)``.

    0 for no associated space; ``scale`` (m^2) is the area at which p(ph) reaches 63 %.
    """
    if associated_space < 0 or not math.isfinite(associated_space):
        raise ValueError(f"associated space must be a finite area >= 0 m^2, got {associated_space}")
    if scale <= 0:
        raise ValueError(f"scale must be > 0 m^2, got {scale}")
    return 1.0 - math.exp(-associated_space / scale)


def placeholder_room_probability(p_doorway: float, p_space: float) -> float:
    """p(r) = p(ph)(1 - p(d)) + p(d): probability that a placeholder leads to at least one new room
    (Pronobis & Jensfelt 2012, Sec. VI-C)."""
    for name, v in (("doorway probability", p_doorway), ("p(ph)", p_space)):
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {v}")
    return p_space * (1.0 - p_doorway) + p_doorway


def _hypothesised_rooms(anchor_cavity: np.ndarray, connectivity: np.ndarray, prior: np.ndarray):
    """``(p_one, joint)``: configuration (2)'s ``H1`` distribution, P(H1 = c) ∝ sum_x b(x) phi(x, c) pi(c),
    and configuration (3)'s normalised joint of ``(H1, H2)`` ∝ w1(c1) phi(c1, c2) pi(c2)."""
    b = np.asarray(anchor_cavity, dtype=float)
    b = b / b.sum()
    pi = np.asarray(prior, dtype=float)
    w1 = (b @ connectivity) * pi
    joint = w1[:, None] * connectivity * pi[None, :]
    return w1 / w1.sum(), joint / joint.sum()


def next_room_categories(anchor_cavity: np.ndarray, connectivity: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """``(n_categories,)`` P(the first new room behind a placeholder, ``H1``, is of category c | the
    placeholder leads to a new room): configurations (2) and (3) of
    :func:`hypothesised_room_categories` weighted equally (as ``p(r)`` splits between them), the ``H1``
    marginal of each -- the room a robot crossing that frontier enters first (``H2`` of configuration
    (3) lies beyond it)."""
    p_one, joint = _hypothesised_rooms(anchor_cavity, connectivity, prior)
    return 0.5 * p_one + 0.5 * joint.sum(axis=1)


def hypothesised_room_categories(anchor_cavity: np.ndarray, connectivity: np.ndarray, prior: np.ndarray):
    """Category distributions of the rooms hypothesised behind a placeholder of a room.

    ``anchor_cavity`` is the belief of the placeholder's room (the hypothesised rooms are a tree hung
    off it, so the extended model's joint is exact from this belief). Returns
    ``(p_one, p_two_any)``: for configuration (2) -- one new room ``H1`` connected to the room -- the
    distribution of ``H1``; for configuration (3) -- ``H1`` connected to a further new room ``H2`` --
    the probability, per category, that ``H1`` or ``H2`` is of that category.
    """
    p_one, joint = _hypothesised_rooms(anchor_cavity, connectivity, prior)
    return p_one, joint.sum(axis=1) + joint.sum(axis=0) - np.diag(joint)
