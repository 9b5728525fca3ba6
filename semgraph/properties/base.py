"""Common protocol of the categorical property models, their registry, and viewpoint accumulation.

Every property model (shape, size, doorway, appearance, objects, or one a user writes) is a
scikit-learn style classifier:

* ``property_name`` -- class attribute, the property it estimates (``"shape"``, ``"size"``, ...);
* ``fit(X, y) -> self`` -- ``X`` is an ``(n_samples, n_features)`` array (or whatever the model
  documents as its observation type), ``y`` a length-``n_samples`` sequence of state names;
* ``classes_`` -- ``(k,)`` array of the state names (``str``), fixed after ``fit``; column ``j`` of
  :meth:`predict_proba` is the probability of ``classes_[j]``;
* ``predict_proba(X) -> (n_samples, k)`` -- rows are probability distributions (non-negative, sum 1);
* ``predict(X) -> (n_samples,)`` -- the most probable state names (provided by the base class);
* ``save(path)`` / ``PropertyModel.load(path)`` -- persistence (format below).

**File format** of :meth:`PropertyModel.save`: a `skops <https://skops.readthedocs.io>`_ file (zip of a
JSON schema and numpy arrays; :mod:`semgraph.properties.model_io`) holding a ``dict`` with keys
``"format"`` (``"semgraph-property-model"``), ``"version"`` (``2``), ``"property_name"``,
``"class"`` (``"module:QualName"`` of the model class), ``"classes"`` (list of state names, or
``None`` when unfitted) and ``"model"`` (the estimator object itself).  Loading never runs code from
the file: only trusted types are built (scikit-learn, semgraph's models, registered models, the class
``load`` is called on, and names passed in ``trusted=``).  Version-1 files (joblib pickles) are read
only with ``allow_pickle=True``, for files you made yourself.

The registry maps a property name to a model class so that the conceptual map can build and consume
any model::

    @register_property_model("shape")
    class ShapeModel(PropertyModel): ...

    cls = get_property_model("shape")

Built-in models register themselves when their module is imported; :func:`get_property_model` and
:func:`available_property_models` import the built-in modules on demand, and also load third-party
models advertised through the ``semgraph.property_models`` entry-point group (``name =
"package.module:Class"``).

:class:`ViewpointAccumulator` implements the accumulation of per-viewpoint outputs over the time the
robot spends in a place, normalised to probabilities, with the "changed by more than a threshold"
test of Pronobis & Jensfelt (ICRA 2012, Sec. IV).
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.exceptions import NotFittedError
from sklearn.utils.multiclass import check_classification_targets

from semgraph.properties import model_io
from semgraph.properties.registry import (
    PropertyModelError,
    available_property_models,
    get_property_model,
    register_lazy_property_model,
    register_property_model,
    unregister_property_model,
)

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "PropertyModel",
    "PropertyModelError",
    "PropertyModelNotFittedError",
    "ViewpointAccumulator",
    "available_property_models",
    "check_proba",
    "class_averaged_rate_from_confusion",
    "confusion_matrix",
    "expected_calibration_error",
    "get_property_model",
    "register_lazy_property_model",
    "register_property_model",
    "reliability_table",
    "unregister_property_model",
]

FORMAT_NAME = "semgraph-property-model"
FORMAT_VERSION = 2
#: Versions :meth:`PropertyModel.load` reads (1: joblib pickle, only with ``allow_pickle=True``).
READABLE_VERSIONS = (1, 2)


# --------------------------------------------------------------------------------------------------
# base class
# --------------------------------------------------------------------------------------------------


class PropertyModelNotFittedError(PropertyModelError, NotFittedError):
    """A property model used before :meth:`PropertyModel.fit` (also scikit-learn's ``NotFittedError``)."""


class PropertyModel(ClassifierMixin, BaseEstimator):
    """Base class of the per-place property models (scikit-learn estimator protocol).

    Subclasses set the class attribute ``property_name``, take their hyper-parameters as keyword
    arguments of ``__init__`` stored under the same attribute names (scikit-learn convention, so
    ``get_params`` / ``clone`` work), and implement :meth:`fit` (which must set ``classes_`` to an
    array of ``str``) and :meth:`predict_proba`.
    """

    #: Name of the property this model estimates (overridden by subclasses).
    property_name: ClassVar[str] = ""
    #: Marks semgraph property models for the model-file reader (:mod:`semgraph.properties.model_io`):
    #: classes defined in ``semgraph`` that carry it are trusted when a file is read.
    _semgraph_property_model: ClassVar[bool] = True

    # -- protocol ---------------------------------------------------------------------------------
    def fit(self, X, y):  # pragma: no cover - abstract
        """Fit the model on observations ``X`` and state names ``y``; return ``self``."""
        raise NotImplementedError(f"{type(self).__name__}.fit is not implemented")

    def predict_proba(self, X) -> np.ndarray:  # pragma: no cover - abstract
        """``(n_samples, len(classes_))`` probabilities; column ``j`` is ``classes_[j]``."""
        raise NotImplementedError(f"{type(self).__name__}.predict_proba is not implemented")

    def predict_likelihood(self, X) -> np.ndarray:
        """``(n_samples, len(classes_))`` likelihoods ``p(x | state)`` up to a per-row constant, for use as
        a factor on a property variable (rows normalised to sum 1).

        :meth:`predict_proba` is a posterior ``p(state | x)`` under the state frequencies the model was
        trained on (``class_prior_``, set by :meth:`fit` where the model has one); a posterior used as a
        likelihood would apply that training prior once more at every place.  Dividing it out
        (Bayes' rule: ``p(x | s) ∝ p(s | x) / p(s)``) leaves the evidence of ``x`` alone; the map's own
        prior over states is ``P(state | category)``.  Models without ``class_prior_`` return
        :meth:`predict_proba` (a flat training prior).
        """
        p = np.asarray(self.predict_proba(X), dtype=float)
        prior = getattr(self, "class_prior_", None)
        if prior is None:
            return p
        lik = p / np.maximum(np.asarray(prior, dtype=float), 1e-12)[None, :]
        return lik / lik.sum(axis=1, keepdims=True)

    def predict(self, X) -> np.ndarray:
        """Most probable state name per sample, ``(n_samples,)`` array of ``str``."""
        proba = self.predict_proba(X)
        return np.asarray(self.classes_)[np.argmax(proba, axis=1)]

    # -- helpers for subclasses -------------------------------------------------------------------
    @property
    def is_fitted(self) -> bool:
        """True once :meth:`fit` has set ``classes_``."""
        return hasattr(self, "classes_")

    def _check_fitted(self) -> None:
        if not self.is_fitted:
            raise PropertyModelNotFittedError(
                f"{type(self).__name__} (property {self.property_name!r}) is not fitted: call fit() first"
            )

    @staticmethod
    def _check_labels(y, n_samples: int | None = None) -> np.ndarray:
        """Validate state names: given, discrete (not a continuous target), 1-D, same length as ``X``, at
        least two distinct values."""
        if y is None:
            raise PropertyModelError("this property model requires y to be passed, but the target y is None")
        labels = np.asarray(y)
        if labels.ndim == 1 and labels.dtype.kind in "fc":
            try:  # "Unknown label type: continuous" for a regression target (scikit-learn's wording)
                check_classification_targets(labels)
            except ValueError as exc:
                raise PropertyModelError(f"y must hold state names (classes): {exc}") from None
        if labels.ndim != 1:
            raise PropertyModelError(f"y must be 1-D (one state name per sample), got shape {labels.shape}")
        if n_samples is not None and labels.shape[0] != n_samples:
            raise PropertyModelError(f"X has {n_samples} samples but y has {labels.shape[0]} labels")
        labels = labels.astype(str)
        if np.unique(labels).size < 2:
            raise PropertyModelError(
                f"y needs at least 2 distinct states to fit a classifier, got 1 class: {np.unique(labels)}")
        return labels

    # -- persistence ------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the model to ``path`` (skops file, format in the module docstring; atomic); return the path."""
        payload = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "property_name": self.property_name,
            "class": f"{type(self).__module__}:{type(self).__qualname__}",
            "classes": [str(c) for c in self.classes_] if self.is_fitted else None,
            "model": self,
        }
        return model_io.write_model_file(payload, path)

    @classmethod
    def load(cls, path: str | Path, *, trusted=(), allow_pickle: bool = False) -> PropertyModel:
        """Read a model written by :meth:`save`; never runs code from the file.

        Called on a subclass, the loaded model must be an instance of that subclass (and that class is
        trusted).  ``trusted``: extra ``"module.QualName"`` types to accept; ``allow_pickle=True`` also reads
        old joblib files -- only for files you made yourself.  Raises :class:`PropertyModelError` (or its
        subclass :class:`~semgraph.properties.model_io.ModelFileError`) when the file is not a semgraph
        property model or holds untrusted types, :class:`FileNotFoundError` when it is missing.
        """
        path = Path(path)
        extra = set(trusted)
        if cls is not PropertyModel:
            extra.add(f"{cls.__module__}.{cls.__qualname__}")
        payload = model_io.read_model_file(path, trusted=extra, allow_pickle=allow_pickle)
        if not isinstance(payload, dict) or payload.get("format") != FORMAT_NAME:
            raise PropertyModelError(f"{path}: not a semgraph property model (missing format {FORMAT_NAME!r})")
        if payload.get("version") not in READABLE_VERSIONS:
            raise PropertyModelError(
                f"{path}: unsupported property-model format version {payload.get('version')!r} "
                f"(this semgraph reads versions {', '.join(map(str, READABLE_VERSIONS))})"
            )
        model = payload.get("model")
        if not isinstance(model, cls):
            raise PropertyModelError(
                f"{path}: holds a {type(model).__name__} ({payload.get('class')}), not a {cls.__name__}"
            )
        return model

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.non_deterministic = False
        return tags


def check_proba(proba, n_classes: int | None = None, *, name: str = "proba", atol: float = 1e-6) -> np.ndarray:
    """Validate probability rows; return a float ``(n, k)`` array (a ``(k,)`` input becomes ``(1, k)``).

    Raises :class:`PropertyModelError` on NaN/inf, negative entries, rows not summing to 1 within
    ``atol`` or a wrong number of columns.
    """
    p = np.asarray(proba, dtype=float)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] == 0:
        raise PropertyModelError(f"{name} must be (k,) or (n, k) with k >= 1, got shape {np.shape(proba)}")
    if n_classes is not None and p.shape[1] != n_classes:
        raise PropertyModelError(f"{name} has {p.shape[1]} columns, expected {n_classes} (one per state)")
    if not np.all(np.isfinite(p)):
        raise PropertyModelError(f"{name} contains NaN or inf")
    if np.any(p < -atol):
        raise PropertyModelError(f"{name} contains negative probabilities (min {p.min():g})")
    sums = p.sum(axis=1)
    bad = np.flatnonzero(np.abs(sums - 1.0) > max(atol, 1e-9) * p.shape[1] + atol)
    if bad.size:
        raise PropertyModelError(f"{name} row {int(bad[0])} sums to {sums[bad[0]]:.6g}, not 1")
    return np.clip(p, 0.0, None)


# --------------------------------------------------------------------------------------------------
# spatio-temporal accumulation
# --------------------------------------------------------------------------------------------------


@dataclass
class _PlaceState:
    sums: np.ndarray  # (n_bins, k) sum of per-viewpoint probabilities (or log-probabilities)
    counts: np.ndarray  # (n_bins,) number of observations per viewpoint bin
    published: np.ndarray | None = None  # last distribution reported as significant
    n_updates: int = 0


@dataclass
class ViewpointAccumulator:
    """Accumulate per-viewpoint property outputs while the robot is in a place.

    Pronobis & Jensfelt (ICRA 2012, Sec. IV) accumulate the classification confidence of each
    property value "over each of the viewpoints observed by the robot while being in a certain place
    using a spatio-temporal accumulation algorithm" (Pronobis et al., IJRR 2010, their ref. [17]),
    normalise the result to probabilities and pass it on only when it changed significantly
    (Sec. III: "only if a discrete value changes or a continuous value changes above a certain
    threshold").  The IJRR scheme weights *viewpoints*, not time: outputs observed from the same
    viewpoint are averaged first, so that standing still does not outweigh the other views, and
    the viewpoints are then combined.  Here a viewpoint is a heading bin (``n_heading_bins`` equal
    sectors of the robot heading; a single bin when no heading is given).

    Parameters
    ----------
    classes:
        State names (length ``k``); every ``proba`` passed to :meth:`update` has ``k`` entries in
        this order (e.g. a model's ``classes_``).
    threshold:
        A new distribution is *significant* when its largest absolute change against the last
        published distribution exceeds this (probability units, ``[0, 1]``).  The first update of a
        place is always significant.
    n_heading_bins:
        Number of heading sectors that count as distinct viewpoints (>= 1).
    mode:
        ``"mean"`` (default): the place distribution is the average over viewpoints of the per-view
        mean probability.  ``"log"``: per-view mean log-probabilities are summed over viewpoints and
        normalised by softmax (a naive-Bayes product of views; sharper).
    eps:
        Floor on probabilities before taking logs (``"log"`` mode).
    """

    classes: Iterable[str]
    threshold: float = 0.05
    n_heading_bins: int = 8
    mode: str = "mean"
    eps: float = 1e-6
    _places: dict[Hashable, _PlaceState] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        self.classes = np.asarray([str(c) for c in self.classes])
        if self.classes.size < 1:
            raise PropertyModelError("ViewpointAccumulator needs at least one class name")
        if not 0.0 <= float(self.threshold) <= 1.0:
            raise PropertyModelError(f"threshold must lie in [0, 1], got {self.threshold}")
        if int(self.n_heading_bins) < 1:
            raise PropertyModelError(f"n_heading_bins must be >= 1, got {self.n_heading_bins}")
        if self.mode not in ("mean", "log"):
            raise PropertyModelError(f"mode must be 'mean' or 'log', got {self.mode!r}")
        if not 0.0 < float(self.eps) < 1.0:
            raise PropertyModelError(f"eps must lie in (0, 1), got {self.eps}")

    @property
    def n_classes(self) -> int:
        return int(self.classes.size)

    def _bins(self, headings, n: int) -> np.ndarray:
        if headings is None:
            return np.zeros(n, dtype=int)
        h = np.atleast_1d(np.asarray(headings, dtype=float))
        if h.shape != (n,):
            raise PropertyModelError(f"heading must give one angle per observation ({n}), got shape {h.shape}")
        if not np.all(np.isfinite(h)):
            raise PropertyModelError("heading contains NaN or inf")
        frac = np.mod(h, 2.0 * np.pi) / (2.0 * np.pi)
        return np.minimum((frac * self.n_heading_bins).astype(int), self.n_heading_bins - 1)

    def add(self, place_id: Hashable, proba, heading=None) -> None:
        """Accumulate observations without the significance test.

        ``proba``: ``(k,)`` or ``(n, k)`` probabilities; ``heading``: ``None``, a scalar or ``(n,)``
        robot headings in radians (any range) of those observations.
        """
        p = check_proba(proba, self.n_classes, name=f"proba for place {place_id!r}")
        bins = self._bins(heading, p.shape[0])
        state = self._places.get(place_id)
        if state is None:
            state = _PlaceState(np.zeros((self.n_heading_bins, self.n_classes)), np.zeros(self.n_heading_bins))
            self._places[place_id] = state
        values = np.log(np.maximum(p, self.eps)) if self.mode == "log" else p
        np.add.at(state.sums, bins, values)
        np.add.at(state.counts, bins, 1.0)
        state.n_updates += p.shape[0]

    def distribution(self, place_id: Hashable) -> np.ndarray:
        """Current accumulated ``(k,)`` distribution of ``place_id`` (``KeyError`` if never seen)."""
        state = self._places.get(place_id)
        if state is None:
            raise KeyError(f"place {place_id!r} has no accumulated observations")
        seen = state.counts > 0
        per_view = state.sums[seen] / state.counts[seen, None]
        if self.mode == "log":
            z = per_view.sum(axis=0)
            z = np.exp(z - z.max())
        else:
            z = per_view.mean(axis=0)
        return z / z.sum()

    def update(self, place_id: Hashable, proba, heading=None) -> bool:
        """Accumulate ``proba`` for ``place_id``; True when the distribution changed significantly.

        Significant means: first observation of the place, or the largest absolute difference
        between the new accumulated distribution and the last *published* one exceeds
        ``threshold``.  When significant, the new distribution becomes the published one.
        """
        self.add(place_id, proba, heading)
        state = self._places[place_id]
        current = self.distribution(place_id)
        if state.published is None or float(np.max(np.abs(current - state.published))) > self.threshold:
            state.published = current
            return True
        return False

    def published(self, place_id: Hashable) -> np.ndarray | None:
        """Last distribution reported as significant for ``place_id`` (``None`` if none yet)."""
        state = self._places.get(place_id)
        return None if state is None or state.published is None else state.published.copy()

    def as_dict(self, place_id: Hashable) -> dict[str, float]:
        """Current distribution of ``place_id`` as ``{state name: probability}``."""
        return {str(c): float(v) for c, v in zip(self.classes, self.distribution(place_id), strict=True)}

    def n_observations(self, place_id: Hashable) -> int:
        state = self._places.get(place_id)
        return 0 if state is None else state.n_updates

    def places(self) -> list[Hashable]:
        """Place ids with at least one observation, in order of first observation."""
        return list(self._places)

    def merge(self, keep: Hashable, absorb: Hashable) -> bool:
        """The observations of place ``absorb`` join those of ``keep`` (viewpoint by viewpoint) and
        ``absorb`` is forgotten; True when ``keep`` has observations afterwards.  The merged
        distribution counts as unpublished (its next :meth:`update` is significant)."""
        if keep == absorb:
            raise PropertyModelError(f"cannot merge place {keep!r} into itself")
        gone = self._places.pop(absorb, None)
        if gone is None:
            return keep in self._places
        state = self._places.get(keep)
        if state is None:
            gone.published = None
            self._places[keep] = gone
            return True
        state.sums += gone.sums
        state.counts += gone.counts
        state.n_updates += gone.n_updates
        state.published = None
        return True

    def reset(self, place_id: Hashable | None = None) -> None:
        """Forget one place (or all places when ``place_id`` is None)."""
        if place_id is None:
            self._places.clear()
        else:
            self._places.pop(place_id, None)

    def __contains__(self, place_id: Hashable) -> bool:
        return place_id in self._places


# --------------------------------------------------------------------------------------------------
# evaluation helpers (shared by all property models)
# --------------------------------------------------------------------------------------------------


def confusion_matrix(y_true, y_pred, classes) -> np.ndarray:
    """``(k, k)`` counts, row = true state, column = predicted state, in the order of ``classes``."""
    classes = [str(c) for c in classes]
    index = {c: i for i, c in enumerate(classes)}
    yt, yp = np.asarray(y_true).astype(str), np.asarray(y_pred).astype(str)
    if yt.shape != yp.shape:
        raise PropertyModelError(f"y_true {yt.shape} and y_pred {yp.shape} differ in shape")
    unknown = sorted((set(yt) | set(yp)) - set(classes))
    if unknown:
        raise PropertyModelError(f"labels {unknown} are not among the classes {classes}")
    cm = np.zeros((len(classes), len(classes)), dtype=int)
    np.add.at(cm, ([index[c] for c in yt], [index[c] for c in yp]), 1)
    return cm


def class_averaged_rate_from_confusion(cm: np.ndarray) -> float:
    """Mean per-class recall of a confusion matrix (rows = truth), over the classes present in the truth
    (the "class-averaged classification rate" of the place-classification papers; scikit-learn's
    ``balanced_accuracy_score``).  The one implementation: :func:`semgraph.evaluation.metrics.class_averaged_rate`
    is the same from labels."""
    cm = np.asarray(cm, dtype=float)
    support = cm.sum(axis=1)
    present = support > 0
    if not present.any():
        raise PropertyModelError("confusion matrix is empty")
    return float(np.mean(np.diag(cm)[present] / support[present]))


def reliability_table(proba, y_true, classes, n_bins: int = 10) -> list[dict]:
    """Top-label reliability: per confidence bin ``[lo, hi)`` the count, mean confidence and accuracy.

    ``proba`` ``(n, k)`` with columns ordered as ``classes``; bins are equal-width on ``[0, 1]``.
    Returns a list of dicts ``{lo, hi, count, confidence, accuracy}`` (``None`` for empty bins).
    """
    p = check_proba(proba, len(classes), atol=1e-4)
    yt = np.asarray(y_true).astype(str)
    if yt.shape != (p.shape[0],):
        raise PropertyModelError(f"y_true must have {p.shape[0]} entries, got shape {yt.shape}")
    conf = p.max(axis=1)
    correct = np.asarray(classes).astype(str)[p.argmax(axis=1)] == yt
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    which = np.clip(np.digitize(conf, edges[1:-1]), 0, n_bins - 1)
    rows = []
    for b in range(n_bins):
        m = which == b
        rows.append(
            {
                "lo": float(edges[b]),
                "hi": float(edges[b + 1]),
                "count": int(m.sum()),
                "confidence": float(conf[m].mean()) if m.any() else None,
                "accuracy": float(correct[m].mean()) if m.any() else None,
            }
        )
    return rows


def expected_calibration_error(proba, y_true, classes, n_bins: int = 10) -> float:
    """Top-label ECE: sum over bins of ``count / n * |accuracy - confidence|`` (equal-width bins)."""
    rows = reliability_table(proba, y_true, classes, n_bins)
    n = sum(r["count"] for r in rows)
    return float(sum(r["count"] / n * abs(r["accuracy"] - r["confidence"]) for r in rows if r["count"]))
