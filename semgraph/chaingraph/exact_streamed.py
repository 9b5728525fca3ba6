"""Sum-product over one junction-tree clique without allocating the clique's table ("streamed").

A clique over variables ``c`` (sorted free-variable indices, cardinalities ``shape``) has the log
potential ``sum_p piece_p`` where every *piece* is a log table over a subset of ``c`` (a factor, a
separator message, a Hugin correction). Exact inference only ever needs sums of ``exp(potential)`` onto
small scopes: the separator to a neighbour, a variable, a factor's scope. This module computes those
sums slab by slab: the clique's first ``L`` axes are iterated over, and each *slab* -- the potential at
one value of those axes, ``prod(shape[L:]) <= slab_entries`` entries -- is built, reduced onto every
target scope and dropped. Peak memory is a few slabs plus the targets, whatever the clique's size;
the work is the clique's size times the number of pieces, as for a stored table.

Numerics (log domain, as :mod:`semgraph.chaingraph.exact`): targets accumulate with ``logaddexp``
across slabs (``-inf`` for zeros, no NaN). ``rows="exact"`` reduces each slab with a per-row max shift
(used for upward messages, which are not posteriors); ``rows="shared"`` shifts each slab by its own
maximum and exponentiates it once for all targets (used for the final beliefs, where entries below
~1e-308 of the slab's maximum have posterior probability below that and flush to zero).

>>> import numpy as np
>>> a = np.log(np.array([[1.0, 2.0], [3.0, 4.0]]))
>>> out = stream_reduce((2, 2), (0, 1), [((0, 1), a)], [(0,), (1,), ()], slab_entries=2)
>>> [np.round(np.exp(t), 6).tolist() for t in out]
[[3.0, 7.0], [4.0, 6.0], 10.0]
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

#: Default slab size (float64 entries; 2**20 = 8 MiB).
SLAB_ENTRIES = 2**20

#: Slab-sized temporaries alive at once while a clique is streamed (the slab, its exponential, a
#: reduction), for memory estimates.
SLAB_TEMPORARIES = 4


def leading_axes(shape: Sequence[int], slab_entries: int) -> int:
    """Smallest ``L`` with ``prod(shape[L:]) <= slab_entries`` (the axes iterated over)."""
    lead = 0
    while lead < len(shape) and math.prod(shape[lead:]) > slab_entries:
        lead += 1
    return lead


def expand_to(scope: Sequence[int], table: np.ndarray, clique: Sequence[int]) -> np.ndarray:
    """View of ``table`` (axes ``scope``, sorted) broadcastable against ``clique`` (sorted superset)."""
    pos = {v: k for k, v in enumerate(clique)}
    shape = [1] * len(clique)
    for v, n in zip(scope, table.shape):
        shape[pos[v]] = n
    return table.reshape(shape)


def logsumexp(x: np.ndarray, axes: tuple[int, ...]) -> np.ndarray:
    """``log(sum(exp(x), axes))`` with ``-inf`` for all-zero slices and no NaN."""
    if not axes:
        return x
    m = np.max(x, axis=axes, keepdims=True)
    m[~np.isfinite(m)] = 0.0
    t = x - m
    np.exp(t, out=t)
    s = np.sum(t, axis=axes)
    with np.errstate(divide="ignore"):
        return np.log(s) + np.squeeze(m, axis=axes)


def stream_reduce(
    shape: Sequence[int],
    clique: Sequence[int],
    pieces: Sequence[tuple[Sequence[int], np.ndarray]],
    targets: Sequence[Sequence[int]],
    rows: str = "exact",
    slab_entries: int | None = None,
) -> list[np.ndarray]:
    """``log sum exp(sum of pieces)`` onto each target scope, one slab of the clique at a time.

    Parameters
    ----------
    shape, clique:
        Cardinalities and (sorted) variable indices of the clique.
    pieces:
        ``(scope, log_table)`` with ``scope`` a sorted subset of ``clique`` and ``log_table`` of shape
        ``[card(v) for v in scope]``.
    targets:
        Sorted subsets of ``clique``; ``()`` gives the log of the clique's total.
    rows:
        ``"exact"`` (per-row max shift) or ``"shared"`` (one shift per slab), see the module docs.
    slab_entries:
        Largest slab (default :data:`SLAB_ENTRIES`, read at call time).

    Returns one log table per target, axes in the target's order (a 0-d array for ``()``).
    """
    if rows not in ("exact", "shared"):
        raise ValueError(f"stream_reduce: rows must be 'exact' or 'shared', got {rows!r}")
    shape = tuple(int(n) for n in shape)
    pos = {v: k for k, v in enumerate(clique)}
    lead = leading_axes(shape, SLAB_ENTRIES if slab_entries is None else slab_entries)
    trail = shape[lead:]
    # pieces that do not touch the leading axes are the same in every slab: summed once
    static = np.zeros(trail)
    views = []
    for scope, tab in pieces:
        v = expand_to(scope, tab, clique)
        if any(n != 1 for n in v.shape[:lead]):
            views.append(v)
        else:
            static += v.reshape(v.shape[lead:])
    plans = []
    for t in targets:
        tpos = [pos[v] for v in t]
        lead_t = [p for p in tpos if p < lead]
        keep = {p - lead for p in tpos if p >= lead}
        axes = tuple(a for a in range(len(trail)) if a not in keep)
        plans.append((lead_t, axes, np.full(tuple(shape[p] for p in tpos), -np.inf)))
    slab = np.empty(trail)
    for idx in itertools.product(*(range(n) for n in shape[:lead])):
        slab[...] = static
        for v in views:
            key = tuple(i if v.shape[a] != 1 else 0 for a, i in enumerate(idx))
            slab += v[key]
        if rows == "shared":
            top = float(np.max(slab))
            if top == -np.inf:
                continue  # the slab is all zeros: nothing to add
            e = np.exp(slab - top)
        for lead_t, axes, acc in plans:
            if rows == "exact":
                part = logsumexp(slab, axes)
            else:
                s = np.sum(e, axis=axes) if axes else e
                with np.errstate(divide="ignore"):
                    part = np.log(s) + top
            view = acc[tuple(idx[p] for p in lead_t) + (Ellipsis,)]
            np.logaddexp(view, part, out=view)
    return [acc for _, _, acc in plans]
