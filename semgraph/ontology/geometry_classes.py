"""Room shape and size classes, and choosing their boundaries by leave-one-floor-out.

The ontology models a room's *shape* (elongated / rectangular / square) and *size* (small / medium /
large) as discrete properties.  The paper's rules discretise the minimum-area rectangle of the room
outline with fixed boundaries: side ratio short / long <= 0.4 elongated, < 0.8 rectangular, else
square; longest edge < 3 m small, < 5 m medium, else large (:data:`PAPER_CLASSES`).  Fixed boundaries
can fall right through a building's room types -- on COLD Stockholm every office is 4.8-5.1 m long
(size is a coin flip at 5 m), and two-person offices measure ratios 0.69-0.82, on both sides of 0.8.

:class:`GeometryClasses` is one discretisation: a geometric ``feature`` of the outline (``ratio``,
``long_edge`` in m or ``area`` in m²), increasing ``thresholds`` and the state names -- three classes as
in the paper, or for size four (a two-person office of 17-20 m² and a one-person office of 12-15 m² are
both "medium" with any three classes that also separate bathrooms from corridors).
:func:`select_geometry_classes` picks, among the paper's rule and a grid of candidate boundaries
(:func:`candidate_classes`), the discretisation whose classes best predict the room category on a
held-out annotated floor (mean held-out log P(category | class), leave one map out, tables with
``alpha`` pseudo-counts).  Ties keep the paper's rule.  Only the training maps are used, so the
choice is made without the test floor; the property tables of the ontology and the labels the laser
models are trained on must then use the same classes (:func:`geometry_table`).

>>> c = GeometryClasses("shape", "ratio", (0.4, 0.65))
>>> c.label_value(0.7), c.label_value(0.5), c.label_value(0.3)
('square', 'rectangular', 'elongated')
>>> PAPER_CLASSES["shape"].label_value(0.7)
'rectangular'
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from semgraph.ontology.learning import cold_category
from semgraph.properties.room_geometry import (
    ELONGATED_MAX,
    MEDIUM_MAX,
    SMALL_MAX,
    SQUARE_MIN,
    RoomGeometry,
    RoomGeometryError,
    fit_room_rectangle,
)

SHAPE_NAMES = ("elongated", "rectangular", "square")
SIZE_NAMES = ("small", "medium", "large")
#: Size names of a four-class discretisation (one more class than the paper's).
SIZE_NAMES_4 = ("small", "medium", "large", "very_large")
FEATURES = ("ratio", "equivalent_ratio", "long_edge", "area")
_UNITS = {"ratio": "", "equivalent_ratio": "", "long_edge": " m", "area": " m²"}


@dataclass(frozen=True)
class GeometryClasses:
    """Classes of a room-outline ``feature`` split at increasing ``thresholds`` ``(t1, t2, ...)``:
    ``names[0]`` below ``t1``, ``names[1]`` below ``t2``, ..., ``names[-1]`` from the last threshold on
    (with ``closed_low``, ``t1`` itself is still ``names[0]``: the paper's elongated rule
    ``ratio <= 0.4``).  Three classes (two thresholds) as in the paper, or four for size
    (:data:`SIZE_NAMES_4`); ``names`` defaults to the property's names for that count.
    ``feature``: ``"ratio"`` (short / long side of the minimum-area rectangle, in (0, 1]),
    ``"equivalent_ratio"`` (short / long side of the rectangle with the outline's area and perimeter:
    the same for a rectangle, the width over the length for an L- or U-shaped corridor whose
    minimum-area rectangle is mostly empty; :attr:`RoomGeometry.equivalent_ratio`),
    ``"long_edge"`` (m) or ``"area"`` (polygon area, m²).

    >>> GeometryClasses("size", "area", (9.0, 16.0, 24.0)).label_value(18.0)
    'large'
    """

    prop: str
    feature: str
    thresholds: tuple[float, ...]
    names: tuple[str, ...] = ()
    source: str = ""
    closed_low: bool = False

    def __post_init__(self) -> None:
        if self.feature not in FEATURES:
            raise ValueError(f"geometry feature must be one of {FEATURES}, got {self.feature!r}")
        try:
            t = tuple(float(x) for x in self.thresholds)
        except (TypeError, ValueError):
            raise ValueError(f"{self.prop} class thresholds must be numbers, got {self.thresholds!r}") from None
        if len(t) < 2 or not all(np.isfinite(t)) or not (t[0] > 0 and all(a < b for a, b in zip(t, t[1:]))):
            raise ValueError(f"{self.prop} class thresholds must satisfy 0 < t1 < t2 (< t3 ...), got {self.thresholds}")
        object.__setattr__(self, "thresholds", t)
        names = tuple(str(n) for n in self.names)
        if not names or (names == SHAPE_NAMES and self.prop == "size"):
            names = _default_names(self.prop, len(t) + 1)
        if len(names) != len(t) + 1 or len(set(names)) != len(names):
            raise ValueError(f"{self.prop} classes need {len(t) + 1} distinct names for {len(t)} thresholds, got {list(names)}")
        object.__setattr__(self, "names", names)

    @property
    def name(self) -> str:
        """Short identifier, e.g. ``ratio 0.40/0.65``."""
        return f"{self.feature} {'/'.join(f'{t:g}' for t in self.thresholds)}{_UNITS[self.feature]}"

    def value(self, polygon) -> float:
        """The feature of an ``(N, 2)`` outline in metres (raises ``RoomGeometryError`` if degenerate)."""
        return _feature(fit_room_rectangle(polygon), self.feature)

    def index_value(self, v: float) -> int:
        """Index into :attr:`names` of feature value ``v``."""
        if self.closed_low and v == self.thresholds[0]:
            return 0
        return int(np.searchsorted(self.thresholds, v, side="right"))

    def label_value(self, v: float) -> str:
        return self.names[self.index_value(v)]

    def label(self, polygon) -> str:
        return self.label_value(self.value(polygon))

    def describe(self) -> str:
        u = _UNITS[self.feature]
        parts = [self.names[0]]
        for t, n in zip(self.thresholds, self.names[1:]):
            parts.append(f"{t:g}{u} <= {n}")
        return (f"{self.feature.replace('_', ' ')}: " + " < ".join(parts)
                + (f" ({self.source})" if self.source else ""))

    def to_dict(self) -> dict:
        return {"prop": self.prop, "feature": self.feature, "thresholds": list(self.thresholds),
                "names": list(self.names), "source": self.source, "closed_low": self.closed_low}

    @classmethod
    def from_dict(cls, d: Mapping) -> GeometryClasses:
        return cls(str(d["prop"]), str(d["feature"]), tuple(d["thresholds"]), tuple(d["names"]),
                   str(d.get("source", "")), bool(d.get("closed_low", False)))


def outline_labels(classes: Mapping[str, GeometryClasses], polygon) -> dict[str, str]:
    """``{prop: state}`` of an ``(N, 2)`` outline under each of ``classes``; ``""`` where the outline is
    degenerate (no fitted rectangle), so callers can drop those rows.

    >>> outline_labels(PAPER_CLASSES, [[0, 0], [6, 0], [6, 1], [0, 1]])
    {'shape': 'elongated', 'size': 'large'}
    >>> outline_labels(PAPER_CLASSES, [[0, 0], [1, 0], [2, 0]])
    {'shape': '', 'size': ''}
    """
    out = {}
    for prop, c in classes.items():
        try:
            out[prop] = c.label(polygon)
        except ValueError:  # RoomGeometryError is a ValueError
            out[prop] = ""
    return out


def _default_names(prop: str, k: int) -> tuple[str, ...]:
    named = {("shape", 3): SHAPE_NAMES, ("size", 3): SIZE_NAMES, ("size", 4): SIZE_NAMES_4}
    if (prop, k) in named:
        return named[(prop, k)]
    raise ValueError(f"give the names of the {k} {prop} classes (defaults exist for 3 shape and 3 or 4 size classes)")


#: The paper's rectangle rules (:mod:`semgraph.properties.room_geometry`).
PAPER_CLASSES: dict[str, GeometryClasses] = {
    "shape": GeometryClasses("shape", "ratio", (ELONGATED_MAX, SQUARE_MIN), SHAPE_NAMES,
                             "the paper's rule", closed_low=True),
    "size": GeometryClasses("size", "long_edge", (SMALL_MAX, MEDIUM_MAX), SIZE_NAMES, "the paper's rule"),
}


#: shape features :func:`candidate_classes` offers by default (``"equivalent_ratio"`` on request)
SHAPE_CANDIDATE_FEATURES = ("ratio",)


def candidate_classes(prop: str, *, shape_features: Sequence[str] = SHAPE_CANDIDATE_FEATURES) -> list[GeometryClasses]:
    """The paper's rule first, then a grid of boundaries: shape on each of ``shape_features`` in turn
    (default the rectangle's side ratio; ``("ratio", "equivalent_ratio")`` adds the same grid on the
    equivalent rectangle's ratio after it; three classes, t1 in 0.3 .. 0.5, t2 in 0.55 .. 0.9), size on the floor area (three classes: t1 in 4 .. 12 m²,
    t2 in 12 .. 30 m²; then four classes: t1 in 4 .. 12, t2 in 12 .. 20, t3 in 20 .. 40 m²).  Three-class
    candidates come before four-class ones, so that a tie keeps the smaller number of classes."""
    if prop not in PAPER_CLASSES:
        raise ValueError(f"geometry classes exist for 'shape' and 'size', not {prop!r}")
    out = [PAPER_CLASSES[prop]]
    if prop == "shape":
        pairs = list(itertools.product((0.3, 0.35, 0.4, 0.45, 0.5), np.round(np.arange(0.55, 0.91, 0.05), 2)))
        bad = [f for f in shape_features if f not in ("ratio", "equivalent_ratio")]
        if bad or not shape_features:
            raise ValueError(f"shape_features must be a non-empty subset of ('ratio', 'equivalent_ratio'), got {shape_features!r}")
        for feature in shape_features:  # in the order given: the first wins ties
            out += [GeometryClasses(prop, feature, (float(a), float(b))) for a, b in pairs if a < b]
        return out
    grid = itertools.product((4.0, 6.0, 8.0, 10.0, 12.0), (12.0, 14.0, 16.0, 18.0, 20.0, 24.0, 30.0))
    feature = "area"
    out += [GeometryClasses(prop, feature, (float(a), float(b))) for a, b in grid if a < b]
    if prop == "size":
        grid4 = itertools.product((4.0, 6.0, 8.0, 10.0, 12.0), (12.0, 14.0, 16.0, 18.0, 20.0), (20.0, 24.0, 30.0, 40.0))
        out += [GeometryClasses(prop, feature, (float(a), float(b), float(c))) for a, b, c in grid4 if a < b < c]
    return out


def _room_rows(maps, category_map: Mapping[str, str | None] | None, categories: Sequence[str]):
    """Per map, ``(category index, fitted rectangle)`` of its categorised rooms with a usable outline
    (rectangles fitted once; every candidate discretisation reads its feature from them)."""
    rows = []
    for m in maps:
        r_m = []
        for r in m.rooms.values():
            cat = cold_category(r.category, category_map=category_map) if category_map is not None else r.category
            if cat is None or cat not in categories or r.polygon is None or len(r.polygon) < 3:
                continue
            try:
                r_m.append((list(categories).index(cat), fit_room_rectangle(r.polygon)))
            except RoomGeometryError:
                continue
        rows.append(r_m)
    return rows


def _feature(g: RoomGeometry, feature: str) -> float:
    if feature == "equivalent_ratio":
        return min(1.0, g.equivalent_ratio)
    return {"ratio": min(1.0, g.short / g.long), "long_edge": g.long, "area": g.area}[feature]


def _counts(rows, classes: GeometryClasses, n_cat: int) -> np.ndarray:
    N = np.zeros((n_cat, len(classes.names)))
    for c, g in rows:
        N[c, classes.index_value(_feature(g, classes.feature))] += 1
    return N


def class_table(counts: np.ndarray, alpha: float = 1.0) -> np.ndarray:
    """``(n_categories, k)`` P(class | category) = (count + alpha) / (row total + k alpha)."""
    N = np.asarray(counts, dtype=float)
    return (N + alpha) / (N.sum(axis=1, keepdims=True) + alpha * N.shape[1])


def _heldout(rows, classes: GeometryClasses, n_cat: int, alpha: float) -> float:
    if len(rows) < 2:
        return float("nan")
    per_map = [_counts(r, classes, n_cat) for r in rows]
    total, n = 0.0, 0
    for k, held in enumerate(rows):
        if not held:
            continue
        train = sum(per_map[j] for j in range(len(rows)) if j != k)
        table = class_table(train, alpha)
        prior = (train.sum(axis=1) + alpha) / (train.sum() + alpha * n_cat)
        joint = np.log(table) + np.log(prior)[:, None]                   # (n_cat, k)
        post = joint - np.logaddexp.reduce(joint, axis=0, keepdims=True)  # log P(category | class)
        total += float(np.sum(per_map[k] * post))
        n += len(held)
    return total / n if n else float("nan")


def heldout_score(maps, classes: GeometryClasses, category_map, categories: Sequence[str], *,
                  alpha: float = 1.0) -> float:
    """Mean over the rooms of every held-out map (leave one map out) of log P(category | class), with
    P(class | category) (:func:`class_table`) and the category frequencies (``+ alpha``) of the other
    maps.  ``nan`` with fewer than two maps."""
    return _heldout(_room_rows(maps, category_map, categories), classes, len(categories), alpha)


def select_geometry_classes(maps, prop: str, category_map, categories: Sequence[str], *, alpha: float = 1.0,
                            candidates: Sequence[GeometryClasses] | None = None
                            ) -> tuple[GeometryClasses, dict[str, float]]:
    """The candidate (default :func:`candidate_classes`) with the best :func:`heldout_score` on the
    annotated ``maps`` (leave one map out); ties keep the earlier candidate (the paper's rule first).
    Returns ``(classes, {candidate name: score})``; with fewer than two maps, the paper's rule."""
    cands = list(candidates) if candidates is not None else candidate_classes(prop)
    rows = _room_rows(maps, category_map, categories)
    n_cat = len(categories)
    scores = {c.name: _heldout(rows, c, n_cat, alpha) for c in cands}
    valid = [c for c in cands if np.isfinite(scores[c.name])]
    if not valid:
        return PAPER_CLASSES[prop], scores
    top = max(scores[c.name] for c in valid)
    tied = [c for c in valid if scores[c.name] >= top - 1e-9]
    if PAPER_CLASSES[prop] in tied:
        return PAPER_CLASSES[prop], scores
    # a plateau of equally good boundaries (the rooms fall in the same classes): take its middle,
    # as far from the training rooms on either side as the grid allows
    same = [c for c in tied if c.feature == tied[0].feature and len(c.thresholds) == len(tied[0].thresholds)]
    t = np.mean([c.thresholds for c in same], axis=0)
    mid = GeometryClasses(prop, same[0].feature, tuple(round(float(x), 4) for x in t), same[0].names)
    if abs(_heldout(rows, mid, n_cat, alpha) - top) > 1e-9:
        mid = same[0]
    best = GeometryClasses(prop, mid.feature, mid.thresholds, mid.names,
                           f"chosen by leave-one-map-out held-out log P(category | {prop}) over "
                           f"{len(cands)} candidates on {len(maps)} annotated maps (middle of {len(same)} tied)")
    return best, scores


def geometry_table(maps, classes: GeometryClasses, category_map, categories: Sequence[str], *,
                   alpha: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``(P(class | category) (n_categories, k), counts)`` over all ``maps`` with ``classes`` (k classes)."""
    N = sum((_counts(r, classes, len(categories)) for r in _room_rows(maps, category_map, categories)),
            np.zeros((len(categories), len(classes.names))))
    return class_table(N, alpha), N
