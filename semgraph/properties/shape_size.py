"""Shape and size property models from laser-scan geometry (Pronobis & Jensfelt, ICRA 2012, Sec. V-a).

Observations ``X`` are feature matrices ``(n_scans, len(FEATURE_NAMES))`` from
:func:`semgraph.properties.laser_features.scan_features`; the ``*_scans`` methods take raw scans
(``ranges`` ``(n_scans, n_beams)`` metres, ``angles`` ``(n_beams,)`` radians) instead.

The classifier is chosen by ``classifier``:

* ``"svm"`` (default, as in the paper): ``StandardScaler`` + RBF ``SVC`` (class-balanced), with
  probabilities from ``CalibratedClassifierCV`` (Platt sigmoid, ``cv`` folds);
* ``"gbt"``: ``HistGradientBoostingClassifier`` (class-balanced), calibrated the same way;
* ``"rf"``: ``RandomForestClassifier`` (class-balanced), calibrated the same way.

``calibration=None`` skips the calibration wrapper (raw ``predict_proba`` of the classifier; the
SVM then uses libsvm's internal Platt scaling).  When ``fit`` receives ``groups`` (e.g. room ids)
the calibration folds are grouped (``GroupKFold``) so that the calibration data come from rooms
the fold's classifier has not seen -- the honest setting when the model is applied to new rooms.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from sklearn.utils import check_array

from semgraph.properties.base import (
    PropertyModel,
    PropertyModelError,
    register_property_model,
)
from semgraph.properties.laser_features import FEATURE_NAMES, scan_features
from semgraph.properties.room_geometry import SHAPE_CLASSES, SIZE_CLASSES

__all__ = ["LaserPropertyModel", "ShapeModel", "SizeModel", "build_classifier"]

CLASSIFIERS = ("svm", "gbt", "rf")


def build_classifier(kind: str, *, C: float = 10.0, gamma="scale", random_state: int | None = 0):
    """Uncalibrated scikit-learn classifier of kind ``"svm"``, ``"gbt"`` or ``"rf"``."""
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    if kind == "svm":
        from sklearn.svm import SVC

        return make_pipeline(StandardScaler(), SVC(C=C, gamma=gamma, kernel="rbf", class_weight="balanced"))
    if kind == "gbt":
        from sklearn.ensemble import HistGradientBoostingClassifier

        return HistGradientBoostingClassifier(
            max_iter=100, learning_rate=0.1, max_leaf_nodes=15, l2_regularization=1.0,
            class_weight="balanced", random_state=random_state,
        )
    if kind == "rf":
        from sklearn.ensemble import RandomForestClassifier

        return RandomForestClassifier(
            n_estimators=200, min_samples_leaf=3, class_weight="balanced", n_jobs=1, random_state=random_state
        )
    raise PropertyModelError(f"classifier must be one of {CLASSIFIERS}, got {kind!r}")


class LaserPropertyModel(PropertyModel):
    """Calibrated classifier on laser-scan features; subclasses fix ``property_name`` and ``states``.

    Parameters: ``classifier`` (``"svm"``/``"gbt"``/``"rf"``), ``C`` and ``gamma`` (SVM),
    ``calibration`` (``"sigmoid"``, ``"isotonic"`` or ``None``), ``cv`` (calibration folds),
    ``max_range`` (metres, used by the ``*_scans`` methods; None: inferred per call), ``random_state``.
    """

    #: Allowed state names in their canonical column order (empty: any labels, sorted).
    states: ClassVar[tuple[str, ...]] = ()

    def __init__(
        self,
        classifier: str = "svm",
        C: float = 10.0,
        gamma="scale",
        calibration: str | None = "sigmoid",
        cv: int = 5,
        max_range: float | None = None,
        random_state: int | None = 0,
    ):
        self.classifier = classifier
        self.C = C
        self.gamma = gamma
        self.calibration = calibration
        self.cv = cv
        self.max_range = max_range
        self.random_state = random_state

    # ---- input checks ----------------------------------------------------------------------
    def _check_X(self, X, *, columns: bool = True) -> np.ndarray:
        """``X`` as a float ``(n, n_features)`` array of finite values; with ``columns`` also checks the
        feature count (``fit`` checks it after ``y``, so that a bad ``y`` is reported first)."""
        try:  # dense, real, numeric (scikit-learn's wording for sparse, complex or empty input)
            x = check_array(X, dtype=float, ensure_all_finite=False, ensure_2d=False, allow_nd=True)
        except TypeError as exc:  # not numbers
            raise TypeError(f"{type(self).__name__}: X must be a numeric feature matrix: {exc}") from None
        except ValueError as exc:
            raise PropertyModelError(f"{type(self).__name__}: X: {exc}") from None
        if x.ndim != 2 or x.shape[0] == 0:
            raise PropertyModelError(
                f"{type(self).__name__}: X must be a non-empty (n_scans, {len(FEATURE_NAMES)}) feature matrix, "
                f"got shape {x.shape} (use the *_scans methods for raw ranges)"
            )
        bad = np.flatnonzero(~np.all(np.isfinite(x), axis=1))
        if bad.size:
            raise PropertyModelError(f"{type(self).__name__}: X row {int(bad[0])} contains NaN or inf")
        if columns:
            self._check_columns(x)
        return x

    def _check_columns(self, x: np.ndarray) -> None:
        if x.shape[1] != len(FEATURE_NAMES):
            raise PropertyModelError(
                f"{type(self).__name__}: X has {x.shape[1]} columns, expected {len(FEATURE_NAMES)} laser features"
            )

    def _normalise_labels(self, y) -> np.ndarray:
        return np.asarray(y).astype(str)

    # ---- protocol --------------------------------------------------------------------------
    def fit(self, X, y, groups=None):
        """Fit on features ``X`` ``(n, n_features)`` and state names ``y``; ``groups`` optional ``(n,)``
        ids (rooms) for grouped calibration folds.  Returns ``self``."""
        from sklearn.calibration import CalibratedClassifierCV

        x = self._check_X(X, columns=False)
        self._check_labels(y, x.shape[0])  # the labels as given: present, discrete, 1-D, >= 2 classes
        labels = self._check_labels(self._normalise_labels(y), x.shape[0])
        self._check_columns(x)
        if self.states:
            unknown = sorted(set(labels) - set(self.states))
            if unknown:
                raise PropertyModelError(
                    f"{type(self).__name__}: unknown {self.property_name} states {unknown}; allowed {list(self.states)}"
                )
        if self.calibration not in ("sigmoid", "isotonic", None):
            raise PropertyModelError(f"calibration must be 'sigmoid', 'isotonic' or None, got {self.calibration!r}")
        base = build_classifier(self.classifier, C=self.C, gamma=self.gamma, random_state=self.random_state)
        if self.calibration is None:
            if self.classifier == "svm":
                base.set_params(svc__probability=True, svc__random_state=self.random_state)
            est = base
            est.fit(x, labels)
        else:
            splits = self._calibration_splits(x, labels, groups)
            est = CalibratedClassifierCV(base, method=self.calibration, cv=splits)
            est.fit(x, labels)
        self.estimator_ = est
        fitted = [str(c) for c in est.classes_]
        order = [s for s in self.states if s in fitted] if self.states else sorted(fitted)
        self._columns_ = np.array([fitted.index(s) for s in order])
        self.classes_ = np.array(order)
        lab = np.asarray(labels)
        #: state frequencies of the training labels, in ``classes_`` order (see :meth:`predict_likelihood`)
        self.class_prior_ = np.array([np.mean(lab == s) for s in order], dtype=float)
        self.n_features_in_ = x.shape[1]
        return self

    def _calibration_splits(self, x, labels, groups):
        from sklearn.model_selection import GroupKFold, StratifiedKFold

        n_min = int(np.min(np.unique(labels, return_counts=True)[1]))
        if groups is not None:
            g = np.asarray(groups)
            if g.shape != (x.shape[0],):
                raise PropertyModelError(f"groups must have one entry per sample ({x.shape[0]}), got shape {g.shape}")
            n_groups = np.unique(g).size
            k = min(int(self.cv), n_groups)
            if k >= 2:
                splits = list(GroupKFold(n_splits=k).split(x, labels, g))
                # every training fold must see every class, else calibration columns go missing
                if all(np.unique(labels[tr]).size == np.unique(labels).size for tr, _ in splits):
                    return splits
        k = max(2, min(int(self.cv), n_min))
        if n_min < 2:
            raise PropertyModelError(
                f"{type(self).__name__}: each state needs >= 2 samples for calibration (smallest has {n_min}); "
                "use calibration=None"
            )
        return list(StratifiedKFold(n_splits=k, shuffle=True, random_state=self.random_state).split(x, labels))

    def predict_proba(self, X) -> np.ndarray:
        """``(n, len(classes_))`` calibrated probabilities for feature rows ``X``."""
        self._check_fitted()
        x = self._check_X(X)
        p = self.estimator_.predict_proba(x)[:, self._columns_]
        p = np.clip(p, 0.0, None)
        return p / p.sum(axis=1, keepdims=True)

    # ---- raw scans -------------------------------------------------------------------------
    def features(self, ranges, angles) -> np.ndarray:
        """Laser features of raw scans (see :func:`scan_features`), using this model's ``max_range``."""
        return scan_features(ranges, angles, self.max_range)

    def fit_scans(self, ranges, angles, y, groups=None):
        """:meth:`fit` on raw scans ``(n, n_beams)`` metres with beam ``angles`` radians."""
        return self.fit(self.features(ranges, angles), y, groups=groups)

    def predict_proba_scans(self, ranges, angles) -> np.ndarray:
        """:meth:`predict_proba` on raw scans."""
        return self.predict_proba(self.features(ranges, angles))


@register_property_model("shape")
class ShapeModel(LaserPropertyModel):
    """P(shape | laser scan) over ``elongated``, ``rectangular``, ``square``."""

    property_name: ClassVar[str] = "shape"
    states: ClassVar[tuple[str, ...]] = SHAPE_CLASSES


@register_property_model("size")
class SizeModel(LaserPropertyModel):
    """P(size | laser scan) over ``small``, ``medium``, ``large`` (the paper's classes), optionally with
    ``very_large`` (four size classes, :data:`semgraph.ontology.geometry_classes.SIZE_NAMES_4`): the
    states are those of the training labels, in this order."""

    property_name: ClassVar[str] = "size"
    states: ClassVar[tuple[str, ...]] = (*SIZE_CLASSES, "very_large")
