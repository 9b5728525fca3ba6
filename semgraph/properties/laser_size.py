"""Room-size classes learned from the training rooms instead of a fixed threshold.

The paper's size rule (longest edge of the fitted rectangle: small < 3 m <= medium < 5 m <= large)
puts most COLD offices (4.8-5.1 m long) right on its 5 m boundary, so the "size" of an office is a
coin flip that no laser model can learn and that does not carry to another building.
:class:`SizeClasses` instead learns the two class boundaries from the training building's rooms:
the exact 1-D three-class k-means ("natural breaks") of the rooms' log floor areas (m²), with each
boundary at the geometric mean of the largest area of the lower class and the smallest of the
upper one.  Rooms of the same kind then fall in the same class, and the classes keep their
meaning (small: bathrooms, anterooms, elevators; medium: offices; large: labs, kitchens, halls,
corridors) in a new building.

Units: areas in m², thresholds in m².
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from semgraph.properties.room_geometry import SIZE_CLASSES, RoomGeometryError

__all__ = ["SizeClasses", "natural_breaks"]


def natural_breaks(values: Sequence[float], k: int = 3) -> list[int]:
    """Exact 1-D k-means of ``values`` (sorted internally): the ``k - 1`` split indices into the sorted
    array minimising the within-class sum of squares (dynamic programming, ``O(k n^2)``)."""
    x = np.sort(np.asarray(values, dtype=float))
    n = x.size
    if k < 2 or n < k:
        raise RoomGeometryError(f"natural_breaks needs at least k={k} >= 2 values, got {n}")
    c1 = np.concatenate([[0.0], np.cumsum(x)])
    c2 = np.concatenate([[0.0], np.cumsum(x * x)])

    def sse(i, j):  # values x[i:j]
        m = j - i
        s = c1[j] - c1[i]
        return (c2[j] - c2[i]) - s * s / m

    cost = np.full((k + 1, n + 1), np.inf)
    arg = np.zeros((k + 1, n + 1), dtype=int)
    cost[0, 0] = 0.0
    for c in range(1, k + 1):
        for j in range(c, n + 1):
            best, bi = np.inf, c - 1
            for i in range(c - 1, j):
                v = cost[c - 1, i] + sse(i, j)
                if v < best:
                    best, bi = v, i
            cost[c, j], arg[c, j] = best, bi
    splits, j = [], n
    for c in range(k, 1, -1):
        j = arg[c, j]
        splits.append(j)
    return sorted(splits)


@dataclass(frozen=True)
class SizeClasses:
    """Size classes ``names`` (small -> large) separated by ``thresholds`` (m² of floor area)."""

    thresholds: tuple[float, float]
    names: tuple[str, str, str] = SIZE_CLASSES
    source: str = ""

    def label(self, area: float) -> str:
        a = float(area)
        if not (np.isfinite(a) and a > 0):
            raise RoomGeometryError(f"room area must be a positive number of m², got {area}")
        if a < self.thresholds[0]:
            return self.names[0]
        return self.names[1] if a < self.thresholds[1] else self.names[2]

    def labels(self, areas) -> np.ndarray:
        return np.array([self.label(a) for a in np.asarray(areas, dtype=float)])

    @classmethod
    def learn(cls, areas: Sequence[float], source: str = "") -> SizeClasses:
        """Boundaries from the natural breaks of the log areas (see the module docstring)."""
        a = np.sort(np.asarray(areas, dtype=float))
        if a.size < 3 or not np.all(np.isfinite(a) & (a > 0)):
            raise RoomGeometryError(f"need at least 3 positive room areas to learn size classes, got {a.size}")
        s1, s2 = natural_breaks(np.log(a), 3)
        t = (float(np.sqrt(a[s1 - 1] * a[s1])), float(np.sqrt(a[s2 - 1] * a[s2])))
        return cls(t, source=source or f"natural breaks of {a.size} room areas")
