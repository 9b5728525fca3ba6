"""Room extent on the laser map: each mapped room's free space, measured once per room.

A place's shape / size reading (:mod:`semgraph.properties.shape_size`) sees one scan; in a furnished
room that scan ends at desks and shelves, so a 17 m² two-person office reads like a 12 m² one.  The
occupancy grid that the mapper builds from all the room's scans sees past the furniture, so the
*extent* of a room's free space is a room-level measurement of its shape and size.

:func:`room_cell_labels` assigns every free cell of the grid to the room of its geodesically nearest
place (growth through free cells only, at most ``max_distance`` metres), :func:`extent_features`
turns one room's cells into features (log free area, side ratio and log sides of the minimum-area
rectangle), and :class:`RoomExtentModel` (a scikit-learn estimator) maps the features to a
distribution over the ontology's shape or size classes.  It is fitted on the mapped rooms of the
training floors' runs, labelled with the class of the true room's annotated outline
(:func:`semgraph.ontology.geometry_classes` discretisation), so what a partly explored, furnished room
looks like on the map is learned, not assumed; its output enters the conceptual map as ONE soft
factor per room and property (:meth:`semgraph.conceptual.ConceptualMap.set_room_geometry`).

A *fused* model (``RoomExtentModel(reading_values=...)``) also takes the room's pooled place readings
(:func:`pooled_reading_features`: the log-normalised product of the places' laser readings) as input
and then replaces them: the room's places' readings of that property enter the map only through this
one factor, whose trust in them is learned (the readings of one room share scans and furniture, so N
of them are not N independent observations).

>>> import numpy as np
>>> free = np.ones((40, 30), bool)            # a 4 m x 3 m free room at 0.1 m cells
>>> labels = room_cell_labels(free, np.array([[20, 15]]), np.array([1]), resolution=0.1)
>>> f = extent_features(np.argwhere(labels == 1), 0.1)
>>> round(float(np.exp(f[0])), 1), round(float(f[1]), 2)   # area m², side ratio
(12.0, 0.75)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.validation import check_is_fitted

from semgraph.properties.base import PropertyModelError

__all__ = ["EXTENT_FEATURES", "READING_FLOOR", "READING_POOLINGS", "RoomCategoryModel", "RoomExtentModel", "extent_features", "pooled_reading_features",
           "room_cell_labels", "room_extents"]

#: names of the columns of :func:`extent_features`
EXTENT_FEATURES = ("log_area", "ratio", "log_long", "log_short")
#: fewest free cells a room needs for a measurement
MIN_CELLS = 10
#: lower clip (nats) of :func:`pooled_reading_features`, so one near-zero reading cannot dominate
READING_FLOOR = -20.0


READING_POOLINGS = ("product", "mean")


def pooled_reading_features(readings, pooling: str = "product") -> np.ndarray:
    """``(K,)`` features of a room's place readings of one property: the log of the product of the
    places' distributions (``(n_places, K)``, each over the same K values) -- or with ``pooling="mean"``
    of their geometric mean (the product's log divided by the number of places: one reading's worth of
    evidence whatever the number of places, since the places of one room see much the same walls) --
    normalised to sum to one in probability and clipped below at :data:`READING_FLOOR`.  No reading:
    the uniform ``-log K``.

    >>> pooled_reading_features([[0.5, 0.5], [0.9, 0.1]]).round(3).tolist()
    [-0.105, -2.303]
    >>> pooled_reading_features([[0.5, 0.5], [0.9, 0.1]], pooling="mean").round(3).tolist()
    [-0.288, -1.386]
    >>> pooled_reading_features(np.zeros((0, 2))).round(3).tolist()
    [-0.693, -0.693]
    """
    if pooling not in READING_POOLINGS:
        raise PropertyModelError(f"pooling must be one of {READING_POOLINGS}, got {pooling!r}")
    R = np.asarray(readings, dtype=np.float64)
    if R.ndim != 2:
        raise PropertyModelError(f"readings must be (n_places, n_values), got shape {R.shape}")
    if R.shape[1] < 1:
        raise PropertyModelError("readings need at least one value")
    if len(R) == 0:
        return np.full(R.shape[1], -np.log(R.shape[1]))
    if not np.all(np.isfinite(R)) or np.any(R < 0):
        raise PropertyModelError("readings must be finite and non-negative")
    s = np.log(np.maximum(R, 1e-12)).sum(axis=0)
    if pooling == "mean":
        s = s / len(R)
    s = s - (s.max() + np.log(np.exp(s - s.max()).sum()))
    return np.maximum(s, READING_FLOOR)


def room_cell_labels(free: np.ndarray, seed_cells: np.ndarray, seed_labels: np.ndarray, *,
                     resolution: float, max_distance: float = 3.0) -> np.ndarray:
    """Free cells labelled by the geodesically nearest seed (8-neighbour growth through ``free``).

    ``free``: ``(rows, cols)`` bool; ``seed_cells``: ``(N, 2)`` int [row, col] (seeds off the grid are
    ignored); ``seed_labels``: ``(N,)`` positive ints (e.g. room index + 1); growth stops after
    ``max_distance`` metres (one cell per step).  Returns ``(rows, cols)`` int32, 0 = no room.
    """
    from semgraph.topology.segmentation import fill_unlabelled

    free = np.asarray(free, dtype=bool)
    if free.ndim != 2:
        raise PropertyModelError(f"free mask must be 2-D, got shape {free.shape}")
    cells = np.asarray(seed_cells, dtype=np.int64).reshape(-1, 2)
    labels = np.asarray(seed_labels, dtype=np.int64).reshape(-1)
    if len(cells) != len(labels):
        raise PropertyModelError(f"{len(cells)} seed cells but {len(labels)} seed labels")
    if resolution <= 0 or max_distance < 0:
        raise PropertyModelError(f"resolution must be > 0 and max_distance >= 0, got {resolution}, {max_distance}")
    seeds = np.zeros(free.shape, dtype=np.int32)
    ok = ((cells[:, 0] >= 0) & (cells[:, 0] < free.shape[0]) & (cells[:, 1] >= 0) & (cells[:, 1] < free.shape[1])
          & (labels > 0))
    seeds[cells[ok, 0], cells[ok, 1]] = labels[ok]
    # a place whose own cell is not free (e.g. next to a wall) still seeds its neighbourhood
    reach = free | (seeds > 0)
    grown = fill_unlabelled(seeds, reach, max_iter=int(round(max_distance / resolution)))
    grown[~free] = 0
    return grown


def extent_features(cells: np.ndarray, resolution: float) -> np.ndarray:
    """Features of one room's free cells ``(N, 2)`` [row, col]: :data:`EXTENT_FEATURES` -- log of the
    free area (m²), short / long side of the minimum-area rectangle (in (0, 1]), log of its long and
    short sides (m; a cell's width is added to each side)."""
    import cv2

    c = np.asarray(cells, dtype=np.float32).reshape(-1, 2)
    if len(c) < MIN_CELLS:
        raise PropertyModelError(f"a room needs at least {MIN_CELLS} free cells for its extent, got {len(c)}")
    (_, _), (w, h), _ = cv2.minAreaRect(c)
    long_, short = (max(w, h) + 1.0) * resolution, (min(w, h) + 1.0) * resolution
    area = len(c) * resolution * resolution
    return np.array([np.log(area), short / long_, np.log(long_), np.log(short)])


def room_extents(free: np.ndarray, place_cells: np.ndarray, place_rooms: Sequence, *, resolution: float,
                 max_distance: float = 3.0) -> dict:
    """``{room: features}`` of every room with at least :data:`MIN_CELLS` free cells.

    ``place_cells``: ``(N, 2)`` [row, col] of the places; ``place_rooms``: the room of each place
    (any hashable; None = no room)."""
    rooms = sorted({r for r in place_rooms if r is not None}, key=str)
    index = {r: i + 1 for i, r in enumerate(rooms)}
    seed_labels = np.array([index.get(r, 0) if r is not None else 0 for r in place_rooms], dtype=np.int64)
    lab = room_cell_labels(free, place_cells, seed_labels, resolution=resolution, max_distance=max_distance)
    cells = np.argwhere(lab > 0)           # one pass over the grid, then the cells grouped by room
    labels = lab[cells[:, 0], cells[:, 1]]
    order = np.argsort(labels, kind="stable")
    cells, labels = cells[order], labels[order]
    starts = np.searchsorted(labels, np.arange(1, len(rooms) + 2))
    out = {}
    for r, i in index.items():
        mine = cells[starts[i - 1]:starts[i]]
        if len(mine) >= MIN_CELLS:
            out[r] = extent_features(mine, resolution)
    return out


class RoomExtentModel(ClassifierMixin, BaseEstimator):
    """Shape or size class of a room from its :func:`extent_features` (scikit-learn estimator).

    A standardised multinomial logistic regression (``C``: inverse regularisation strength;
    ``class_weight="balanced"``, so that frequent classes are not favoured -- the ontology's
    P(class | category) carries the frequencies).  :meth:`predict_likelihood` divides the posterior
    by the balanced training prior (uniform), i.e. returns the posterior as a likelihood over
    :attr:`classes_`.

    ``reading_values``: None (features: :data:`EXTENT_FEATURES` only) or the property's value names in
    the order of the :func:`pooled_reading_features` columns appended to them -- a *fused* model, whose
    factor replaces the room's place readings of the property (module docstring).

    >>> import numpy as np
    >>> X = np.array([[np.log(a), 0.5, 0, 0] for a in (8, 9, 10, 16, 18, 20)])
    >>> m = RoomExtentModel().fit(X, ["medium"] * 3 + ["large"] * 3)
    >>> m.predict(X[[0, -1]]).tolist()
    ['medium', 'large']
    """

    def __init__(self, C: float = 1.0, reading_values: Sequence[str] | None = None):
        self.C = C
        self.reading_values = reading_values

    @property
    def fused(self) -> bool:
        """Whether the model takes the room's pooled place readings (``reading_values`` set)."""
        return self.reading_values is not None

    def fit(self, X, y):
        from sklearn.linear_model import LogisticRegression
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler
        from sklearn.utils.validation import check_X_y

        X, y = check_X_y(X, np.asarray(y).astype(str), dtype=np.float64)
        want = len(EXTENT_FEATURES) + (len(self.reading_values) if self.fused else 0)
        if X.shape[1] != want:
            raise PropertyModelError(f"room extent model expects {want} feature columns ({len(EXTENT_FEATURES)} extent"
                                     + (f" + {len(self.reading_values)} pooled readings" if self.fused else "")
                                     + f"), got {X.shape[1]}")
        self.classes_ = np.unique(y)
        if len(self.classes_) < 2:
            raise PropertyModelError(f"room extent model needs at least two classes, got {self.classes_.tolist()}")
        self.pipeline_ = make_pipeline(StandardScaler(), LogisticRegression(C=self.C, class_weight="balanced",
                                                                            max_iter=2000))
        self.pipeline_.fit(X, y)
        self.n_features_in_ = X.shape[1]
        return self

    def predict_proba(self, X) -> np.ndarray:
        check_is_fitted(self, "pipeline_")
        return self.pipeline_.predict_proba(np.asarray(X, dtype=np.float64))

    def predict(self, X) -> np.ndarray:
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]

    def predict_likelihood(self, X) -> np.ndarray:
        """``(n, n_classes)`` likelihood vectors (rows sum to 1) over :attr:`classes_`."""
        p = self.predict_proba(X)
        return p / p.sum(axis=1, keepdims=True)


class RoomCategoryModel(ClassifierMixin, BaseEstimator):
    """Likelihood of a room's laser measurements under each *category* (scikit-learn estimator): the
    room's :func:`extent_features`, optionally followed by its pooled place readings of some
    properties, as ONE likelihood over categories, learned from the training floors' mapped rooms with
    their true rooms' categories.

    Where the shape / size route goes extent -> class -> P(class | category), with hard class boundaries
    and a table counted from a handful of rooms per category, this model learns directly what each
    category's rooms look like on the laser map (e.g. a double office's short side is longer than a
    single office's, whatever the shape class).

    A generative model, so that a category seen in few rooms cannot produce a sharp likelihood: the
    features are standardised over all training rows; each category's mean is shrunk towards the pooled
    mean with ``shrinkage`` pseudo-rooms, ``(n_c * mean_c + shrinkage * 0) / (n_c + shrinkage)`` with
    ``n_c`` the number of distinct *true rooms* of the category (``groups`` in :meth:`fit`; the rows of
    one room in several runs are not independent); the scatter is the pooled within-category covariance
    (Ledoit-Wolf), widened by ``1 + 1 / (n_c + shrinkage)`` for the uncertain mean; the density is a
    multivariate Student t with ``df`` degrees of freedom (heavy tails: a room unlike every training room
    does not get extreme ratios).  A category the model never saw gets the *pooled* density (all rows,
    Ledoit-Wolf), i.e. the evidence neither for nor against it (:meth:`likelihood_over`).

    ``reading_properties``: ``((property, (value, ...)), ...)`` -- the pooled-reading columns
    (:func:`pooled_reading_features` with ``reading_pooling``, in the given value order) appended to the
    extent features, one block per property.  The readings of these properties then enter the map only through this
    model's factor (no place or room-level shape / size factors).

    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> short = np.r_[rng.normal(2.5, 0.1, 20), rng.normal(3.5, 0.1, 20)]     # singles, doubles
    >>> X = np.column_stack([np.log(short * short / 0.7), np.full(40, 0.7) + rng.normal(0, 0.02, 40),
    ...                      np.log(short / 0.7), np.log(short)])
    >>> y = ["single_office"] * 20 + ["double_office"] * 20
    >>> m = RoomCategoryModel().fit(X, y, groups=[i % 10 for i in range(40)])
    >>> m.predict(X[[0, -1]]).tolist()
    ['single_office', 'double_office']
    >>> L = m.likelihood_over(X[[0]], ["double_office", "kitchen", "single_office"])
    >>> bool(L[0, 2] > L[0, 1] > L[0, 0])     # single > unseen (pooled density) > double
    True
    """

    def __init__(self, shrinkage: float = 4.0, df: float = 4.0,
                 reading_properties: Sequence[tuple[str, Sequence[str]]] = (),
                 scatter_shrinkage: float | None = None, reading_pooling: str = "product"):
        self.shrinkage = shrinkage
        self.df = df
        self.reading_properties = reading_properties
        self.scatter_shrinkage = scatter_shrinkage
        self.reading_pooling = reading_pooling

    fused = False                    # not a per-property room model (see RoomExtentModel)
    reading_values = None

    @property
    def properties(self) -> tuple[str, ...]:
        """The properties whose pooled readings are inputs (in column order)."""
        return tuple(str(p) for p, _ in self.reading_properties)

    def _n_columns(self) -> int:
        return len(EXTENT_FEATURES) + int(sum(len(v) for _, v in self.reading_properties))

    def fit(self, X, y, groups=None):
        """``X`` ``(n, n_columns)``, ``y`` categories, ``groups`` the true room of each row (None: every
        row its own room)."""
        from sklearn.covariance import LedoitWolf
        from sklearn.utils.validation import check_X_y

        X, y = check_X_y(X, np.asarray(y).astype(str), dtype=np.float64)
        if X.shape[1] != self._n_columns():
            n_read = self._n_columns() - len(EXTENT_FEATURES)
            raise PropertyModelError(f"room category model expects {self._n_columns()} feature columns "
                                     f"({len(EXTENT_FEATURES)} extent" + (f" + {n_read} pooled readings" if n_read else "")
                                     + f"), got {X.shape[1]}")
        if not self.shrinkage >= 0 or not self.df > 0:
            raise PropertyModelError(f"shrinkage must be >= 0 and df > 0, got {self.shrinkage}, {self.df}")
        if self.reading_pooling not in READING_POOLINGS:
            raise PropertyModelError(f"reading_pooling must be one of {READING_POOLINGS}, got {self.reading_pooling!r}")
        if self.scatter_shrinkage is not None and not float(self.scatter_shrinkage) > 0:
            raise PropertyModelError(f"scatter_shrinkage must be None or > 0, got {self.scatter_shrinkage}")
        groups = np.arange(len(y)) if groups is None else np.asarray(groups).astype(str)
        if groups.shape != y.shape:
            raise PropertyModelError(f"{len(groups)} groups for {len(y)} rows")
        self.classes_ = np.unique(y)
        if len(self.classes_) < 2:
            raise PropertyModelError(f"room category model needs at least two classes, got {self.classes_.tolist()}")
        self.center_ = X.mean(axis=0)
        self.scale_ = np.where(X.std(axis=0) > 1e-9, X.std(axis=0), 1.0)
        Z = (X - self.center_) / self.scale_
        own = np.array([Z[y == c].mean(axis=0) for c in self.classes_])
        self.n_rooms_ = np.array([len(np.unique(groups[y == c])) for c in self.classes_], dtype=float)
        k = float(self.shrinkage)
        self.means_ = own * (self.n_rooms_ / (self.n_rooms_ + k))[:, None]
        resid = Z - own[np.searchsorted(self.classes_, y)]
        self.within_ = LedoitWolf(assume_centered=True).fit(resid).covariance_
        self.scatters_ = np.array([self._category_scatter(resid[y == c], n) for c, n in zip(self.classes_, self.n_rooms_)])
        self.pooled_ = LedoitWolf().fit(Z).covariance_
        self.n_features_in_ = X.shape[1]
        return self

    def _category_scatter(self, resid: np.ndarray, n_rooms: float) -> np.ndarray:
        """One category's scatter (``resid``: its rows' residuals about its own mean): the pooled one, or
        with :attr:`scatter_shrinkage` its own shrunk towards the pooled one (class docstring)."""
        if self.scatter_shrinkage is None:
            return self.within_
        m = float(self.scatter_shrinkage)
        own = resid.T @ resid / len(resid)
        return (n_rooms * own + m * self.within_) / (n_rooms + m)

    def _z(self, X) -> np.ndarray:
        check_is_fitted(self, "means_")
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.n_features_in_ or not np.all(np.isfinite(X)):
            raise PropertyModelError(f"room category model expects finite rows of {self.n_features_in_} features, "
                                     f"got shape {X.shape}")
        return (X - self.center_) / self.scale_

    def log_likelihood(self, X) -> np.ndarray:
        """``(n, n_classes)`` log densities (standardised features) under each of :attr:`classes_`."""
        from scipy.stats import multivariate_t

        Z = self._z(X)
        k = float(self.shrinkage)
        scatters = getattr(self, "scatters_", None)      # None: a model saved before per-category scatters
        scatters = [self.within_] * len(self.means_) if scatters is None else scatters
        cols = [np.atleast_1d(multivariate_t(m, S * (1.0 + 1.0 / (n + k)), df=self.df).logpdf(Z))
                for m, S, n in zip(self.means_, scatters, self.n_rooms_)]
        return np.column_stack(cols)

    def pooled_log_likelihood(self, X) -> np.ndarray:
        """``(n,)`` log density under the pooled model (every training row), the level of unseen categories."""
        from scipy.stats import multivariate_t

        Z = self._z(X)
        return np.atleast_1d(multivariate_t(np.zeros(Z.shape[1]), self.pooled_, df=self.df).logpdf(Z))

    def predict_proba(self, X) -> np.ndarray:
        """Posterior over :attr:`classes_` under a uniform prior (rows sum to 1)."""
        ll = self.log_likelihood(X)
        p = np.exp(ll - ll.max(axis=1, keepdims=True))
        return p / p.sum(axis=1, keepdims=True)

    def predict(self, X) -> np.ndarray:
        return self.classes_[np.argmax(self.log_likelihood(X), axis=1)]

    def likelihood_over(self, X, categories: Sequence[str]) -> np.ndarray:
        """``(n, len(categories))`` likelihoods over ``categories`` (e.g. the ontology's), scaled so each
        row's largest is 1: the category's density for the categories the model was trained on, the
        pooled density for the others; every entry at least 1e-6."""
        ll = self.log_likelihood(X)
        pooled = self.pooled_log_likelihood(X)
        known = {str(c): i for i, c in enumerate(self.classes_)}
        out = np.column_stack([ll[:, known[c]] if c in known else pooled for c in categories])
        return np.maximum(np.exp(out - out.max(axis=1, keepdims=True)), 1e-6)
