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
from semgraph.ontology.counts import (  # noqa: F401  (re-exported: the map's observation models)
    DEFAULT_MAX_COUNT,
    MAX_DETECTIONS,
    _log_factorials,
    _xlogy,
    detection_likelihood,
    poisson_count_table,
)

#: Largest accepted ``max_count``: every room holds one count variable of ``max_count + 1`` states
#: per object class, so memory grows as rooms x objects x max_count (10^7 took 4.7 GB for one room).
MAX_COUNT_LIMIT = 1000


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
