"""Seeded placement of objects in the rooms of a :class:`~semgraph.simulation.world.World`.

For every room with an ontology category ``c`` and every object class ``o`` of the ontology, the
number of instances is drawn from ``Poisson(onto.object_rate(o)[c])`` (the ontology's existence
model: ``P(at least one) = onto.object_probability(o)[c]``), optionally capped by ``max_per_class``.
Each instance goes to a uniformly drawn free pixel of the room whose clearance (distance to the
nearest obstacle) is at least ``min_clearance`` metres (the room's freest pixels when none is that
clear).  Rooms are processed in sorted id order and classes in ontology order, so a seed fixes the
result.
"""

from __future__ import annotations

import warnings

import numpy as np

from semgraph.simulation.world import WorldObject

__all__ = ["object_rate_table", "place_object_counts", "place_objects", "sample_object_counts"]


def object_rate_table(onto) -> np.ndarray:
    """``(n_categories, n_objects)`` Poisson rates, columns in ``onto.object_names`` order."""
    names = list(onto.object_names)
    if not names:
        return np.zeros((onto.n_categories, 0))
    return np.stack([np.asarray(onto.object_rate(o), dtype=float) for o in names], axis=1)


def sample_object_counts(onto, category: str, rng: np.random.Generator, max_per_class: int | None = None,
                         rates: np.ndarray | None = None) -> dict[str, int]:
    """Object class -> count drawn from the ontology's Poisson rates for ``category`` (``rates``: a
    precomputed :func:`object_rate_table`), or from its explicit count distribution where it gives one."""
    table = object_rate_table(onto) if rates is None else rates
    lam = table[onto.category_index(category)]
    lam = np.where(np.isfinite(lam) & (lam > 0), lam, 0.0)
    n = rng.poisson(lam)
    for j, o in enumerate(onto.object_names):  # explicit count distributions (ontology ``counts``)
        pmf = onto.object_count_distribution(o, category)
        if pmf is not None:
            n[j] = rng.choice(len(pmf), p=pmf / pmf.sum())
    if max_per_class is not None:
        n = np.minimum(n, int(max_per_class))
    return {o: int(k) for o, k in zip(onto.object_names, n)}


def place_objects(world, onto, rng: np.random.Generator, *, min_clearance: float = 0.25,
                  max_per_class: int | None = 6) -> tuple:
    """Objects for every categorised room of ``world`` from the ontology's Poisson rates (see the module
    docstring); ids start at 0.  This is the *matched* world (drawn from the model); a world model
    (:mod:`semgraph.simulation.world_model`) is the independent alternative."""
    rates = object_rate_table(onto)

    def counts_for(room):
        if room.category is None:
            return None
        return sample_object_counts(onto, room.category, rng, max_per_class, rates)

    return place_object_counts(world, counts_for, rng, min_clearance=min_clearance)


def place_object_counts(world, counts_for, rng: np.random.Generator, *, min_clearance: float = 0.25) -> tuple:
    """Objects for every room of ``world``: ``counts_for(room)`` returns ``{class: count}`` (or ``None`` /
    ``{}``: no objects); each instance goes to a uniformly drawn free pixel of the room with clearance
    >= ``min_clearance`` metres (see the module docstring).  Rooms in sorted id order; ids start at 0."""
    if min_clearance < 0:
        raise ValueError(f"min_clearance must be >= 0 metres, got {min_clearance!r}")
    objects = []
    for rid in sorted(world.rooms):
        room = world.rooms[rid]
        counts = counts_for(room)
        if not counts:
            continue
        total = sum(counts.values())
        if total == 0:
            continue
        rr, cc = world.room_pixels(rid)
        cl = world.clearance[rr, cc] if rr.size else np.zeros(0)
        ok = cl >= max(min_clearance, 1e-9)
        if not ok.any() and cl.size and cl.max() > 0:
            ok = cl >= 0.5 * cl.max()
        if not ok.any():
            warnings.warn(f"room {rid!r} of {world.name}: no free pixel to place its {total} object(s)", stacklevel=2)
            continue
        pts = world.pixel_centres(rr[ok], cc[ok])
        for o, n in counts.items():
            for _ in range(n):
                j = int(rng.integers(len(pts)))
                jitter = (rng.random(2) - 0.5) * world.resolution
                objects.append(WorldObject(len(objects), o, pts[j] + jitter, rid))
    return tuple(objects)
