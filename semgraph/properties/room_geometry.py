"""Shape and size labels of rooms from their ground-truth outlines (rules of Pronobis & Jensfelt).

A minimum-area rectangle is fitted to the room polygon (``cv2.minAreaRect``); with ``short`` and
``long`` its side lengths (metres):

* **shape** from ``ratio = short / long``: ``(0, 0.4]`` -> ``"elongated"``, ``(0.4, 0.8)`` ->
  ``"rectangular"``, ``[0.8, 1]`` -> ``"square"``;
* **size** from the longest edge ``long``: ``< 3 m`` -> ``"small"``, ``< 5 m`` -> ``"medium"``,
  ``>= 5 m`` -> ``"large"``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "SHAPE_CLASSES",
    "SIZE_CLASSES",
    "RoomGeometry",
    "RoomGeometryError",
    "fit_room_rectangle",
    "room_geometry",
    "shape_label",
    "size_label",
    "soft_shape_likelihood",
    "soft_size_likelihood",
]

#: State names of the shape property, in the order used by the models.
SHAPE_CLASSES = ("elongated", "rectangular", "square")
#: State names of the size property.
SIZE_CLASSES = ("small", "medium", "large")

ELONGATED_MAX = 0.4  # ratio <= 0.4: elongated
SQUARE_MIN = 0.8  # ratio >= 0.8: square
SMALL_MAX = 3.0  # long edge < 3 m: small
MEDIUM_MAX = 5.0  # long edge < 5 m: medium


class RoomGeometryError(ValueError):
    """Bad room outline or rectangle (message names the room or argument)."""


def shape_label(ratio: float) -> str:
    """Shape state of a rectangle with side ratio ``short / long`` in ``(0, 1]``."""
    r = float(ratio)
    if not (np.isfinite(r) and 0.0 < r <= 1.0 + 1e-12):
        raise RoomGeometryError(f"side ratio short/long must lie in (0, 1], got {ratio}")
    if r <= ELONGATED_MAX:
        return "elongated"
    if r < SQUARE_MIN:
        return "rectangular"
    return "square"


def size_label(long_edge: float) -> str:
    """Size state of a rectangle whose longest edge is ``long_edge`` metres (> 0)."""
    v = float(long_edge)
    if not (np.isfinite(v) and v > 0.0):
        raise RoomGeometryError(f"longest edge must be a positive number of metres, got {long_edge}")
    if v < SMALL_MAX:
        return "small"
    if v < MEDIUM_MAX:
        return "medium"
    return "large"


def _logistic(x: float) -> float:
    return float(0.5 * (1.0 + np.tanh(0.5 * x)))


def _three_bands(value: float, low_edge: float, high_edge: float, width: float) -> np.ndarray:
    """``(3,)`` soft membership of ``value`` in (below ``low_edge``, between, above ``high_edge``),
    each edge a logistic of ``width`` (same units as ``value``)."""
    lo = _logistic((low_edge - value) / width)
    hi = _logistic((value - high_edge) / width)
    return np.array([lo, max(0.0, 1.0 - lo - hi), hi])


def soft_shape_likelihood(ratio: float, width: float = 0.08) -> np.ndarray:
    """``(3,)`` likelihood over :data:`SHAPE_CLASSES` of a measured side ratio ``short / long`` in
    ``(0, 1]``: the paper's boundaries (0.4, 0.8) as logistic edges of ``width`` (ratio units), so a
    measurement near a boundary supports both neighbours instead of flipping a hard label."""
    r = float(ratio)
    if not (np.isfinite(r) and 0.0 < r <= 1.0 + 1e-12):
        raise RoomGeometryError(f"side ratio short/long must lie in (0, 1], got {ratio}")
    if not width > 0:
        raise RoomGeometryError(f"soft boundary width must be positive, got {width}")
    return _three_bands(r, ELONGATED_MAX, SQUARE_MIN, width)


def soft_size_likelihood(long_edge: float, width: float = 0.5) -> np.ndarray:
    """``(3,)`` likelihood over :data:`SIZE_CLASSES` of a measured longest edge (metres, > 0): the
    3 m / 5 m boundaries as logistic edges of ``width`` metres (an office of 4.8-5.1 m is then about
    as much "medium" as "large", not a coin flip decided by the threshold)."""
    v = float(long_edge)
    if not (np.isfinite(v) and v > 0.0):
        raise RoomGeometryError(f"longest edge must be a positive number of metres, got {long_edge}")
    if not width > 0:
        raise RoomGeometryError(f"soft boundary width must be positive, got {width}")
    return _three_bands(v, SMALL_MAX, MEDIUM_MAX, width)


@dataclass(frozen=True)
class RoomGeometry:
    """Fitted rectangle of a room: ``center`` (x, y) m, ``long`` / ``short`` side lengths m,
    ``angle`` radians of the long side from +x, ``area`` of the polygon m², ``perimeter`` of the
    polygon m (None when not known), and the labels."""

    center: tuple[float, float]
    long: float
    short: float
    angle: float
    area: float
    perimeter: float | None = None

    @property
    def ratio(self) -> float:
        return self.short / self.long

    @property
    def equivalent_ratio(self) -> float:
        """Side ratio (short / long, in (0, 1]) of the rectangle with the polygon's area and perimeter.

        Equal to :attr:`ratio` for a rectangular outline; for an L- or U-shaped corridor, whose
        minimum-area rectangle is mostly not the room, it stays the corridor's width over its length.
        Sides ``a, b`` solve ``a + b = P / 2``, ``a b = A`` (real for every plane figure, since
        ``P^2 >= 4 pi A > 16 A``).

        >>> RoomGeometry((0, 0), 4.0, 2.0, 0.0, 8.0, 12.0).equivalent_ratio
        0.5
        """
        if self.perimeter is None or not self.perimeter > 0 or not self.area > 0:
            raise RoomGeometryError("equivalent_ratio needs the outline's area and perimeter (fit_room_rectangle)")
        half = self.perimeter / 4.0
        d = float(np.sqrt(max(half * half - self.area, 0.0)))
        return float((half - d) / (half + d))

    @property
    def shape(self) -> str:
        return shape_label(self.ratio)

    @property
    def size(self) -> str:
        return size_label(self.long)


def fit_room_rectangle(polygon, *, where: str = "polygon") -> RoomGeometry:
    """Minimum-area rectangle of a ``(N, 2)`` polygon in metres (N >= 3, finite, non-degenerate)."""
    import cv2

    p = np.asarray(polygon, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3:
        raise RoomGeometryError(f"{where}: expected an (N >= 3, 2) polygon, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise RoomGeometryError(f"{where}: polygon contains NaN or inf")
    (cx, cy), (w, h), deg = cv2.minAreaRect(p.astype(np.float32))
    long, short = (w, h) if w >= h else (h, w)
    if short <= 1e-6:
        raise RoomGeometryError(f"{where}: degenerate polygon (fitted rectangle {w:.3g} x {h:.3g} m)")
    angle = np.deg2rad(deg if w >= h else deg + 90.0)
    x, y = p[:, 0], p[:, 1]
    area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    perimeter = float(np.sum(np.hypot(np.roll(x, -1) - x, np.roll(y, -1) - y)))
    return RoomGeometry((float(cx), float(cy)), float(long), float(short), float(angle), area, perimeter)


def room_geometry(rooms) -> dict[str, RoomGeometry]:
    """Fitted rectangles of many rooms: ``{room_id: polygon}`` or objects with ``.id`` / ``.polygon``
    (e.g. :class:`semgraph.datasets.cold.ColdRoom`) -> ``{room_id: RoomGeometry}``."""
    items = rooms.items() if isinstance(rooms, dict) else ((r.id, r) for r in rooms)
    out = {}
    for rid, room in items:
        poly = getattr(room, "polygon", room)
        out[str(rid)] = fit_room_rectangle(poly, where=f"room {rid}")
    return out
