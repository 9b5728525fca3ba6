"""Room-category and object-presence metrics for the evaluation of semantic maps.

(Length: the one metrics module of the project on purpose -- every metric exactly once, small
functions sharing the same argument conventions below.)

Conventions used by every function here:

* ``classes`` -- the ordered category names (``k`` of them); column ``j`` of a probability array is
  the probability of ``classes[j]``.  Labels are compared as ``str``.
* ``proba`` -- ``(n, k)`` array (a ``(k,)`` array is one sample); every row must be a distribution:
  finite, non-negative, summing to 1 within ``atol`` (default ``1e-6``; functions that take ``atol``
  say so).  Anything else raises :class:`EvaluationError` naming the argument and the bad row.
* ``y_true`` -- length-``n`` sequence of true category names, each among ``classes``.
* Predictions derived from probabilities are the arg-max; ties go to the first class in ``classes``.

Metrics (all vectorised over samples):

* :func:`accuracy`, :func:`per_class_rates` (recall of each class), :func:`class_averaged_rate`
  (the mean per-class recall that Pronobis & Jensfelt, ICRA 2012, Tab. II report to "exclude the
  influence of unbalanced testing set"), :func:`confusion_matrix` (a labelled
  :class:`ConfusionMatrix`);
* :func:`expected_calibration_error` and :func:`reliability_table` -- top-label calibration with
  equal-width confidence bins (reused from :mod:`semgraph.properties.base`, see there);
  :func:`ece_if_calibrated` -- the ECE a perfectly calibrated predictor would show on the same samples
  (consistency resampling), the yardstick for an observed ECE;
* :func:`brier_score` -- multi-class Brier score ``mean_i sum_j (p_ij - [y_i = j])^2`` in ``[0, 2]``;
* :func:`log_loss` -- mean negative natural-log probability of the true class (nats);
* :func:`auroc` -- binary area under the ROC curve (``sklearn.metrics.roc_auc_score``), e.g. for
  object-presence predictions; :func:`multiclass_auroc` -- one-vs-rest macro average;
* :func:`object_presence_auroc` -- per-object and pooled AUROC of ``{room: {object: p}}``
  predictions (e.g. for the objects hidden from the map);
* :func:`compare_to_baseline` -- a model against a baseline (e.g. the prior) on the same samples;
* :func:`accuracy_over_time` -- per-event room-category accuracy from a belief history;
* :func:`summarize` -- all of the above for one ``(proba, y_true)`` set as a JSON-ready dict.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from semgraph.evaluation.errors import EvaluationError
from semgraph.properties import base as _base

__all__ = [
    "AccuracyCurve",
    "ConfusionMatrix",
    "EvaluationError",
    "accuracy",
    "accuracy_over_time",
    "auroc",
    "bayes_posterior",
    "brier_score",
    "check_probabilities",
    "class_averaged_rate",
    "compare_to_baseline",
    "confusion_matrix",
    "ece_if_calibrated",
    "expected_calibration_error",
    "label_indices",
    "log_loss",
    "multiclass_auroc",
    "object_presence_auroc",
    "paired_log_loss_difference",
    "per_class_rates",
    "predictions",
    "reliability_table",
    "segmentation_counts",
    "summarize",
]


# --------------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------------


def _classes(classes) -> list[str]:
    if classes is None:
        raise EvaluationError("classes must be given (the ordered category names)")
    out = [str(c) for c in classes]
    if not out:
        raise EvaluationError("classes is empty")
    if len(set(out)) != len(out):
        dup = sorted({c for c in out if out.count(c) > 1})
        raise EvaluationError(f"classes contains duplicates: {dup}")
    return out


def check_probabilities(proba, n_classes: int | None = None, *, name: str = "proba", atol: float = 1e-6) -> np.ndarray:
    """Validate probability rows (see the module conventions); return a float ``(n, k)`` array.

    Wraps :func:`semgraph.properties.base.check_proba`, raising :class:`EvaluationError`.
    """
    try:
        return _base.check_proba(proba, n_classes, name=name, atol=atol)
    except _base.PropertyModelError as exc:
        raise EvaluationError(str(exc)) from exc


def label_indices(y_true, classes, *, name: str = "y_true") -> np.ndarray:
    """``(n,)`` int indices of the labels ``y_true`` in ``classes``.

    Raises :class:`EvaluationError` when ``y_true`` is not 1-D or holds names that are not classes
    (the message gives the first offending positions).
    """
    classes = _classes(classes)
    y = np.asarray(y_true)
    if y.ndim != 1:
        raise EvaluationError(f"{name} must be 1-D (one label per sample), got shape {y.shape}")
    y = y.astype(str)
    lookup = {c: i for i, c in enumerate(classes)}
    idx = np.fromiter((lookup.get(v, -1) for v in y), dtype=int, count=y.size)
    bad = np.flatnonzero(idx < 0)
    if bad.size:
        shown = ", ".join(f"[{int(i)}]={str(y[i])!r}" for i in bad[:5])
        raise EvaluationError(
            f"{name} has {bad.size} label(s) not among classes {classes}: {shown}{' ...' if bad.size > 5 else ''}"
        )
    return idx


def _proba_and_labels(proba, y_true, classes, atol: float = 1e-6) -> tuple[np.ndarray, np.ndarray, list[str]]:
    classes = _classes(classes)
    p = check_probabilities(proba, len(classes), atol=atol)
    y = label_indices(y_true, classes)
    if y.shape[0] != p.shape[0]:
        raise EvaluationError(f"proba has {p.shape[0]} rows but y_true has {y.shape[0]} labels")
    if p.shape[0] == 0:
        raise EvaluationError("no samples (proba and y_true are empty)")
    return p, y, classes


def _pair(y_true, y_pred, classes) -> tuple[np.ndarray, np.ndarray, list[str]]:
    classes = _classes(classes)
    yt = label_indices(y_true, classes, name="y_true")
    yp = label_indices(y_pred, classes, name="y_pred")
    if yt.shape != yp.shape:
        raise EvaluationError(f"y_true has {yt.size} labels but y_pred has {yp.size}")
    if yt.size == 0:
        raise EvaluationError("no samples (y_true and y_pred are empty)")
    return yt, yp, classes


def predictions(proba, classes) -> np.ndarray:
    """Arg-max category names ``(n,)`` of ``proba`` (ties: first class in ``classes``)."""
    classes = _classes(classes)
    p = check_probabilities(proba, len(classes))
    return np.asarray(classes)[np.argmax(p, axis=1)]


# --------------------------------------------------------------------------------------------------
# label metrics
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ConfusionMatrix:
    """Counts ``(k, k)``: row = true class, column = predicted class, both in the order of ``labels``."""

    counts: np.ndarray
    labels: tuple[str, ...]

    def normalized(self) -> np.ndarray:
        """Row-normalised matrix (each true class's distribution of predictions); NaN rows for
        classes absent from the truth."""
        c = self.counts.astype(float)
        support = c.sum(axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(support > 0, c / np.where(support > 0, support, 1.0), np.nan)

    @property
    def support(self) -> np.ndarray:
        """``(k,)`` number of samples of each true class."""
        return self.counts.sum(axis=1)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready ``{"labels": [...], "counts": [[...], ...]}``."""
        return {"labels": list(self.labels), "counts": self.counts.tolist()}

    def to_markdown(self) -> str:
        """Markdown table, rows true classes, columns predicted classes."""
        head = "| true \\ predicted | " + " | ".join(self.labels) + " |"
        sep = "|---" * (len(self.labels) + 1) + "|"
        rows = [
            f"| {lab} | " + " | ".join(str(int(v)) for v in row) + " |"
            for lab, row in zip(self.labels, self.counts, strict=True)
        ]
        return "\n".join([head, sep, *rows])


def accuracy(y_true, y_pred, classes=None) -> float:
    """Fraction of samples whose predicted label equals the true one.

    With ``classes`` given, labels are checked against it; without, any labels are compared as strings.
    """
    if classes is not None:
        yt, yp, _ = _pair(y_true, y_pred, classes)
        return float(np.mean(yt == yp))
    yt, yp = np.asarray(y_true).astype(str), np.asarray(y_pred).astype(str)
    if yt.ndim != 1 or yt.shape != yp.shape:
        raise EvaluationError(f"y_true {yt.shape} and y_pred {yp.shape} must be 1-D of the same length")
    if yt.size == 0:
        raise EvaluationError("no samples (y_true and y_pred are empty)")
    return float(np.mean(yt == yp))


def confusion_matrix(y_true, y_pred, classes) -> ConfusionMatrix:
    """Labelled confusion matrix (see :class:`ConfusionMatrix`); counts from
    :func:`semgraph.properties.base.confusion_matrix`."""
    yt, yp, classes = _pair(y_true, y_pred, classes)
    names = np.asarray(classes)
    counts = _base.confusion_matrix(names[yt], names[yp], classes)
    return ConfusionMatrix(counts=counts, labels=tuple(classes))


def per_class_rates(y_true, y_pred, classes) -> dict[str, float]:
    """Recall of each class ``{class: correct / support}``; NaN for classes absent from ``y_true``."""
    cm = confusion_matrix(y_true, y_pred, classes)
    support = cm.support
    diag = np.diag(cm.counts).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        rates = np.where(support > 0, diag / np.where(support > 0, support, 1), np.nan)
    return {c: float(r) for c, r in zip(cm.labels, rates, strict=True)}


def class_averaged_rate(y_true, y_pred, classes) -> float:
    """Mean per-class recall over the classes present in ``y_true`` (ICRA 2012, Tab. II)."""
    cm = confusion_matrix(y_true, y_pred, classes)
    return _base.class_averaged_rate_from_confusion(cm.counts)


# --------------------------------------------------------------------------------------------------
# probabilistic metrics
# --------------------------------------------------------------------------------------------------


def reliability_table(proba, y_true, classes, n_bins: int = 10) -> list[dict]:
    """Top-label reliability table with ``n_bins`` equal-width confidence bins on ``[0, 1]``.

    The confidence of a sample is its largest probability; a sample is correct when its arg-max is
    the true class.  Bin ``b`` holds confidences in ``[b/n_bins, (b+1)/n_bins)`` (the last bin also
    holds 1.0).  Rows ``{lo, hi, count, confidence, accuracy}`` (``None`` for empty bins), from
    :func:`semgraph.properties.base.reliability_table`.
    """
    if int(n_bins) < 1:
        raise EvaluationError(f"n_bins must be >= 1, got {n_bins}")
    p, y, classes = _proba_and_labels(proba, y_true, classes)
    return _base.reliability_table(p, np.asarray(classes)[y], classes, int(n_bins))


def expected_calibration_error(proba, y_true, classes, n_bins: int = 10) -> float:
    """Top-label expected calibration error, ``sum_b (n_b / n) |accuracy_b - confidence_b|``, over the
    equal-width bins of :func:`reliability_table` (0 = perfectly calibrated, at most 1)."""
    if int(n_bins) < 1:
        raise EvaluationError(f"n_bins must be >= 1, got {n_bins}")
    p, y, classes = _proba_and_labels(proba, y_true, classes)
    return _base.expected_calibration_error(p, np.asarray(classes)[y], classes, int(n_bins))


def ece_if_calibrated(proba, y_true, classes, n_bins: int = 10, *, n_draws: int = 2000, seed: int = 0,
                      level: float = 0.9) -> dict[str, float]:
    """The ECE that a *perfectly calibrated* predictor with these probabilities would show on this many
    samples: consistency resampling (Bröcker & Smith 2007, "Increasing the reliability of reliability
    diagrams").  Each sample's top label is drawn correct with probability equal to its confidence
    (what calibration means), ``n_draws`` times; the samples stay in their confidence bins.

    Returns ``{"observed", "median", "lo", "hi", "level", "p_value", "n_draws"}``: the observed ECE
    (:func:`expected_calibration_error`), the median and the central ``level`` interval of the
    resampled ECEs, and the fraction of draws at least as large as the observed one (small: more
    miscalibration than sampling alone explains).  With few samples per bin even a calibrated model
    has an ECE well above 0, so an ECE target means little without this band.

    >>> import numpy as np
    >>> p = np.array([[0.9, 0.1]] * 40 + [[0.6, 0.4]] * 40)
    >>> band = ece_if_calibrated(p, ["a"] * 36 + ["b"] * 4 + ["a"] * 24 + ["b"] * 16, ["a", "b"])
    >>> band["observed"] < band["hi"] and 0.0 < band["median"] < 0.1
    True
    """
    if int(n_bins) < 1:
        raise EvaluationError(f"n_bins must be >= 1, got {n_bins}")
    if int(n_draws) < 1:
        raise EvaluationError(f"n_draws must be >= 1, got {n_draws}")
    if not 0.0 < float(level) < 1.0:
        raise EvaluationError(f"level must lie in (0, 1), got {level}")
    p, y, classes = _proba_and_labels(proba, y_true, classes)
    observed = _base.expected_calibration_error(p, np.asarray(classes)[y], classes, int(n_bins))
    conf = p.max(axis=1)
    edges = np.linspace(0.0, 1.0, int(n_bins) + 1)
    which = np.clip(np.digitize(conf, edges[1:-1]), 0, int(n_bins) - 1)  # the bins of reliability_table
    onehot = np.zeros((len(conf), int(n_bins)))
    onehot[np.arange(len(conf)), which] = 1.0
    count = onehot.sum(axis=0)
    used = count > 0
    conf_b = (conf @ onehot)[used] / count[used]
    correct = np.random.default_rng(seed).random((int(n_draws), len(conf))) < conf  # (draws, n)
    acc_b = (correct.astype(float) @ onehot)[:, used] / count[used]
    eces = (np.abs(acc_b - conf_b) * (count[used] / len(conf))).sum(axis=1)
    lo, med, hi = np.quantile(eces, [(1 - level) / 2, 0.5, (1 + level) / 2])
    return {"observed": float(observed), "median": float(med), "lo": float(lo), "hi": float(hi),
            "level": float(level), "p_value": float(np.mean(eces >= observed - 1e-12)), "n_draws": int(n_draws)}


def paired_log_loss_difference(p_true, p_true_reference, clusters, *, n_boot: int = 2000,
                               seed: int = 0) -> dict[str, float]:
    """Mean log loss (nats) of one predictor minus a reference's on the same samples, with the standard
    error of that difference from a *cluster* bootstrap: ``clusters`` (one label per sample, e.g. the
    true room a mapped room lies in) are resampled whole, ``n_boot`` times, because samples of one
    cluster (the same room seen in several runs) are not independent.  ``p_true`` /
    ``p_true_reference``: ``(n,)`` probabilities each gave the true class (floored at 1e-15).

    Returns ``{"difference", "se", "clusters", "n"}``; a difference within about 2 SE is not resolved
    by these samples.

    >>> d = paired_log_loss_difference([0.5, 0.5, 0.25], [1.0, 0.5, 0.5], ["r1", "r1", "r2"])
    >>> round(d["difference"], 3), d["clusters"], d["n"]
    (0.462, 2, 3)
    """
    a = np.asarray(p_true, dtype=float)
    b = np.asarray(p_true_reference, dtype=float)
    c = np.asarray(clusters)
    if a.ndim != 1 or a.shape != b.shape or c.shape != a.shape:
        raise EvaluationError(f"p_true, p_true_reference and clusters must be 1-D of one length, got shapes "
                              f"{a.shape}, {b.shape}, {c.shape}")
    if not len(a):
        raise EvaluationError("no samples to compare")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))) or np.any(a < 0) or np.any(b < 0) \
            or np.any(a > 1 + 1e-9) or np.any(b > 1 + 1e-9):
        raise EvaluationError("p_true values must be probabilities in [0, 1]")
    if int(n_boot) < 2:
        raise EvaluationError(f"n_boot must be >= 2, got {n_boot}")
    diff = np.log(np.maximum(b, 1e-15)) - np.log(np.maximum(a, 1e-15))      # loss(a) - loss(reference)
    _, inv = np.unique(c, return_inverse=True)
    k = int(inv.max()) + 1
    sums = np.bincount(inv, weights=diff, minlength=k)
    sizes = np.bincount(inv, minlength=k).astype(float)
    draws = np.random.default_rng(seed).integers(0, k, size=(int(n_boot), k))
    boot = sums[draws].sum(axis=1) / sizes[draws].sum(axis=1)
    return {"difference": float(diff.mean()), "se": float(boot.std(ddof=1)), "clusters": k, "n": int(len(a))}


def brier_score(proba, y_true, classes) -> float:
    """Multi-class Brier score ``mean_i sum_j (p_ij - [y_i == classes[j]])^2``.

    Range ``[0, 2]``: 0 for certain and correct, 2 for certain and wrong; a uniform prediction over
    ``k`` classes scores ``1 - 1/k``.  (The binary "half" Brier score of some texts is half of this
    for ``k = 2``.)
    """
    p, y, _ = _proba_and_labels(proba, y_true, classes)
    onehot = np.zeros_like(p)
    onehot[np.arange(p.shape[0]), y] = 1.0
    return float(np.mean(np.sum((p - onehot) ** 2, axis=1)))


def log_loss(proba, y_true, classes, eps: float = 1e-15) -> float:
    """Mean negative log-likelihood of the true class, ``-mean_i ln p_i,y_i`` (nats).

    Probabilities are floored at ``eps`` so a confident mistake costs ``-ln(eps)`` (34.5 nats for the
    default) instead of infinity.
    """
    if not 0.0 < float(eps) < 1.0:
        raise EvaluationError(f"eps must lie in (0, 1), got {eps}")
    p, y, _ = _proba_and_labels(proba, y_true, classes)
    return float(-np.mean(np.log(np.maximum(p[np.arange(p.shape[0]), y], eps))))


def auroc(y_true, scores, *, single_class: str = "raise") -> float:
    """Binary AUROC of ``scores`` (higher = more likely positive) against ``y_true`` (0/1 or bool).

    ``sklearn.metrics.roc_auc_score``.  The AUROC is undefined when ``y_true`` holds one class only
    (e.g. an object that is present in every test room): ``single_class="raise"`` (default) raises
    :class:`EvaluationError`, ``"nan"`` returns ``nan`` so that a sweep over many objects can go on
    (aggregate with ``np.nanmean`` and report how many were undefined).
    """
    if single_class not in ("raise", "nan"):
        raise EvaluationError(f"single_class must be 'raise' or 'nan', got {single_class!r}")
    y = np.asarray(y_true)
    s = np.asarray(scores, dtype=float)
    if y.ndim != 1 or s.ndim != 1 or y.shape != s.shape:
        raise EvaluationError(f"y_true {y.shape} and scores {s.shape} must be 1-D of the same length")
    if y.size == 0:
        raise EvaluationError("no samples (y_true and scores are empty)")
    if y.dtype == bool:
        y = y.astype(int)
    elif not np.all(np.isin(y, (0, 1))):
        bad = np.flatnonzero(~np.isin(y, (0, 1)))
        raise EvaluationError(f"y_true must be binary (0/1 or bool); y_true[{int(bad[0])}] = {y[bad[0]]!r}")
    if not np.all(np.isfinite(s)):
        raise EvaluationError(f"scores contain NaN or inf (first at index {int(np.flatnonzero(~np.isfinite(s))[0])})")
    if np.unique(y).size < 2:
        if single_class == "nan":
            return math.nan
        raise EvaluationError(
            f"AUROC is undefined: y_true has only class {int(y[0])} in all {y.size} samples "
            "(pass single_class='nan' to get NaN instead)"
        )
    from sklearn.metrics import roc_auc_score

    return float(roc_auc_score(y.astype(int), s))


def multiclass_auroc(proba, y_true, classes) -> dict[str, float]:
    """One-vs-rest AUROC of each class (``nan`` for classes absent from, or the only class in,
    ``y_true``) and their mean over the defined ones under key ``"macro"``."""
    p, y, classes = _proba_and_labels(proba, y_true, classes)
    out = {c: auroc(y == j, p[:, j], single_class="nan") for j, c in enumerate(classes)}
    defined = [v for v in out.values() if not math.isnan(v)]
    out["macro"] = float(np.mean(defined)) if defined else math.nan
    return out


def object_presence_auroc(predictions: Mapping, truth: Mapping, pairs=None) -> dict[str, Any]:
    """AUROC of object-presence predictions, per object class and pooled.

    Parameters
    ----------
    predictions:
        ``{room: {object: p_present}}``; values may also be ``ConceptualMap.object_predictions()``
        entries ``{"p_present": p, ...}``.
    truth:
        ``{room: {object: present}}`` with ``present`` a bool or a count (``> 0`` = present).
    pairs:
        The ``(room, object)`` pairs to score, e.g. the objects hidden from the map in the paper's
        protocol ("AUROC for rooms where the object was hidden"); default: every pair of ``truth``.
        Every pair must be in both ``predictions`` and ``truth`` (``EvaluationError`` naming it).

    Returns ``{"per_object": {object: auroc or nan}, "macro": mean of the defined per-object values,
    "pooled": AUROC over all pairs together (nan if single-class), "n_pairs": int,
    "n_undefined": objects whose AUROC is undefined (present everywhere or nowhere)}``.
    """
    if pairs is None:
        pairs = [(r, o) for r, objs in truth.items() for o in objs]
    pairs = [(str(r), str(o)) for r, o in pairs]
    if not pairs:
        raise EvaluationError("no (room, object) pairs to score")
    labels, scores, objects = [], [], []
    for room, obj in pairs:
        try:
            t = truth[room][obj]
        except KeyError:
            raise EvaluationError(f"truth has no entry for object {obj!r} in room {room!r}") from None
        try:
            p = predictions[room][obj]
        except KeyError:
            raise EvaluationError(f"predictions have no entry for object {obj!r} in room {room!r}") from None
        if isinstance(p, Mapping):
            if "p_present" not in p:
                raise EvaluationError(f"predictions[{room!r}][{obj!r}] has no 'p_present' key")
            p = p["p_present"]
        p = float(p)
        if not 0.0 <= p <= 1.0:
            raise EvaluationError(f"predictions[{room!r}][{obj!r}] = {p} is not a probability")
        labels.append(int(float(t) > 0))
        scores.append(p)
        objects.append(obj)
    y, s, objs = np.asarray(labels), np.asarray(scores), np.asarray(objects)
    per_object = {o: auroc(y[objs == o], s[objs == o], single_class="nan") for o in dict.fromkeys(objects)}
    defined = [v for v in per_object.values() if not math.isnan(v)]
    return {
        "per_object": per_object,
        "macro": float(np.mean(defined)) if defined else math.nan,
        "pooled": auroc(y, s, single_class="nan"),
        "n_pairs": int(y.size),
        "n_undefined": len(per_object) - len(defined),
    }


def compare_to_baseline(proba, baseline_proba, y_true, classes, *, n_bins: int = 10) -> dict[str, Any]:
    """:func:`summarize` of a model and of a baseline on the same samples, plus the differences
    ``model - baseline`` of the scalar metrics under ``"delta"`` (e.g. placeholder predictions
    against the prior-only baseline; positive delta = better for accuracy / rates, worse for
    ``ece`` / ``brier`` / ``log_loss``)."""
    model = summarize(proba, y_true, classes, n_bins=n_bins)
    base = summarize(baseline_proba, y_true, classes, n_bins=n_bins)
    keys = ("accuracy", "class_averaged_rate", "ece", "brier", "log_loss")
    return {"model": model, "baseline": base, "delta": {k: model[k] - base[k] for k in keys}}


# --------------------------------------------------------------------------------------------------
# accuracy over time
# --------------------------------------------------------------------------------------------------


@dataclass
class AccuracyCurve:
    """Room-category accuracy after each inference event of a run.

    ``accuracy[t]`` -- fraction of the evaluated rooms of event ``t`` whose arg-max category is the
    true one (NaN when no room with a ground truth exists yet); ``n_rooms[t]`` / ``n_correct[t]`` --
    evaluated and correct rooms; ``rooms`` -- every evaluated room, in order of first appearance;
    ``correct`` -- ``(n_events, len(rooms))`` float array, 1 / 0 for correct / wrong, NaN when the
    room is absent from that snapshot; ``p_true`` -- same shape, probability given to the true
    category (NaN when absent); ``times`` -- event times when the history had them (else indices);
    ``n_unlabelled[t]`` -- rooms of the snapshot without a ground truth (ignored).
    """

    accuracy: np.ndarray
    n_rooms: np.ndarray
    n_correct: np.ndarray
    rooms: list[str]
    correct: np.ndarray
    p_true: np.ndarray
    times: np.ndarray
    n_unlabelled: np.ndarray
    classes: list[str] = field(default_factory=list)

    @property
    def final_accuracy(self) -> float:
        """Accuracy after the last event (NaN for an empty history)."""
        return float(self.accuracy[-1]) if self.accuracy.size else math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (NaN as ``None``)."""

        def clean(a):
            values = np.asarray(a, dtype=float).tolist()
            return [None if math.isnan(v) else v for v in values]

        return {
            "times": np.asarray(self.times, dtype=float).tolist(),
            "accuracy": clean(self.accuracy),
            "n_rooms": self.n_rooms.tolist(),
            "n_correct": self.n_correct.tolist(),
            "n_unlabelled": self.n_unlabelled.tolist(),
            "rooms": list(self.rooms),
            "correct": [clean(row) for row in self.correct],
            "p_true": [clean(row) for row in self.p_true],
        }


def _snapshot_rooms(event, t: int) -> tuple[Mapping[str, Any], float | None]:
    """``({room: {category: p}}, time)`` of one history entry (dict, ``HistoryEvent`` or snapshot)."""
    time = None
    rooms = event
    if hasattr(event, "rooms") and not isinstance(event, Mapping):  # semgraph.conceptual HistoryEvent
        rooms = event.rooms
        time = getattr(event, "time", None)
    if not isinstance(rooms, Mapping):
        raise EvaluationError(f"history[{t}] must be a mapping {{room: {{category: p}}}}, got {type(event).__name__}")
    return rooms, time


def _category_dist(value, t: int, room: str) -> Mapping[str, float]:
    # A ConceptualMap.snapshot() entry is {"category": {...}, "properties": ..., "objects": ...}.
    if isinstance(value, Mapping) and isinstance(value.get("category"), Mapping):
        value = value["category"]
    if not isinstance(value, Mapping):
        raise EvaluationError(f"history[{t}][{room!r}] must map category -> probability, got {type(value).__name__}")
    return value


def accuracy_over_time(history: Sequence, ground_truth, classes=None, *, atol: float = 1e-4) -> AccuracyCurve:
    """Per-event room-category accuracy of a belief history.

    Parameters
    ----------
    history:
        Sequence of snapshots, one per inference event, each ``{room: {category: p}}``; entries may
        also be ``ConceptualMap.snapshot()`` dicts (``{room: {"category": {...}, ...}}``) or
        :class:`semgraph.conceptual.conceptual_map.HistoryEvent` objects (their ``rooms`` and ``time``).
    ground_truth:
        ``{room: true category}`` for the whole run, or a sequence of such mappings, one per event.
        Rooms of a snapshot without a ground truth are not evaluated (counted in ``n_unlabelled``).
    classes:
        Category names; default: the keys of the first distribution met.  Every distribution must
        give a probability for exactly these categories, summing to 1 within ``atol``; every true
        category must be one of them.
    """
    if isinstance(history, (Mapping, str, bytes)):
        raise EvaluationError("history must be a sequence of snapshots, not a single mapping")
    history = list(history)
    n_events = len(history)
    if isinstance(ground_truth, Mapping):
        truths = [ground_truth] * n_events
    else:
        truths = list(ground_truth)
        if len(truths) != n_events:
            raise EvaluationError(f"ground_truth has {len(truths)} entries but history has {n_events} events")
    snapshots = [_snapshot_rooms(e, t) for t, e in enumerate(history)]
    if classes is None:
        first = next(
            (_category_dist(v, t, r) for t, (rooms, _) in enumerate(snapshots) for r, v in rooms.items()), None
        )
        classes = [] if first is None else list(first)
    classes = _classes(classes) if n_events else [str(c) for c in classes]
    cindex = {c: j for j, c in enumerate(classes)}

    room_index: dict[str, int] = {}
    entries: list[tuple[int, int, int, np.ndarray]] = []  # (event, room col, true idx, dist)
    n_unlabelled = np.zeros(n_events, dtype=int)
    times = np.arange(n_events, dtype=float)
    for t, ((rooms, time), truth) in enumerate(zip(snapshots, truths, strict=True)):
        if not isinstance(truth, Mapping):
            raise EvaluationError(f"ground_truth[{t}] must be a mapping room -> category")
        if time is not None:
            times[t] = float(time)
        for room, value in rooms.items():
            room = str(room)
            if room not in truth:
                n_unlabelled[t] += 1
                continue
            true_cat = str(truth[room])
            if true_cat not in cindex:
                raise EvaluationError(f"ground truth of room {room!r} is {true_cat!r}, not among classes {classes}")
            dist = _category_dist(value, t, room)
            keys = {str(k) for k in dist}
            if keys != set(classes):
                missing, extra = sorted(set(classes) - keys), sorted(keys - set(classes))
                raise EvaluationError(
                    f"history[{t}][{room!r}] categories differ from classes: missing {missing}, unexpected {extra}"
                )
            vec = np.empty(len(classes))
            for k, v in dist.items():
                vec[cindex[str(k)]] = float(v)
            check_probabilities(vec, len(classes), name=f"history[{t}][{room!r}]", atol=atol)
            col = room_index.setdefault(room, len(room_index))
            entries.append((t, col, cindex[true_cat], vec))

    n_rooms_total = len(room_index)
    correct = np.full((n_events, n_rooms_total), np.nan)
    p_true = np.full((n_events, n_rooms_total), np.nan)
    if entries:
        ev = np.array([e[0] for e in entries])
        col = np.array([e[1] for e in entries])
        tru = np.array([e[2] for e in entries])
        dists = np.stack([e[3] for e in entries])
        correct[ev, col] = (np.argmax(dists, axis=1) == tru).astype(float)
        p_true[ev, col] = dists[np.arange(len(entries)), tru]
    present = ~np.isnan(correct)
    n_rooms = present.sum(axis=1)
    n_correct = np.nansum(correct, axis=1).astype(int)
    with np.errstate(invalid="ignore", divide="ignore"):
        acc = np.where(n_rooms > 0, n_correct / np.maximum(n_rooms, 1), np.nan)
    return AccuracyCurve(
        accuracy=acc,
        n_rooms=n_rooms,
        n_correct=n_correct,
        rooms=list(room_index),
        correct=correct,
        p_true=p_true,
        times=times,
        n_unlabelled=n_unlabelled,
        classes=list(classes),
    )


# --------------------------------------------------------------------------------------------------
# segmentation and ceilings
# --------------------------------------------------------------------------------------------------


def segmentation_counts(overlap: Mapping[str, Mapping[str, int]], *, min_share: float = 0.25) -> dict[str, Any]:
    """Over- and under-segmentation of mapped rooms against true rooms.

    ``overlap``: mapped room -> {true room: number of the mapped room's places lying in it} (only
    true rooms that count, e.g. categorised ones).  Each mapped room belongs to the true room holding
    most of its places.  Returns ``mapped_rooms`` (with any true place), ``true_rooms`` (true rooms
    that own at least one mapped room), ``mapped_per_true`` (their ratio; 1 = one mapped room per
    true room), ``over_segmented`` (true rooms owning >= 2 mapped rooms), ``extra_pieces`` (mapped
    rooms beyond the first of each true room) and ``under_segmented`` (mapped rooms in which at
    least two true rooms each hold >= ``min_share`` of the places).
    """
    if not 0.0 < float(min_share) <= 0.5:
        raise EvaluationError(f"min_share must lie in (0, 0.5], got {min_share}")
    owner: dict[str, list[str]] = {}
    under = 0
    n_mapped = 0
    for room, counts in overlap.items():
        counts = {t: int(n) for t, n in counts.items() if int(n) > 0}
        if any(n < 0 for n in counts.values()):
            raise EvaluationError(f"negative place count in mapped room {room!r}")
        if not counts:
            continue
        n_mapped += 1
        total = sum(counts.values())
        best = max(sorted(counts), key=lambda t: counts[t])
        owner.setdefault(best, []).append(room)
        if sum(n >= min_share * total for n in counts.values()) >= 2:
            under += 1
    n_true = len(owner)
    return {"mapped_rooms": n_mapped, "true_rooms": n_true,
            "mapped_per_true": (n_mapped / n_true) if n_true else float("nan"),
            "over_segmented": sum(len(v) >= 2 for v in owner.values()),
            "extra_pieces": sum(len(v) - 1 for v in owner.values()),
            "under_segmented": under}


def bayes_posterior(log_prior, log_likelihoods) -> np.ndarray:
    """``(n, K)`` normalised posteriors from a ``(K,)`` log prior and ``(n, K)`` summed log
    likelihoods (``-inf`` allowed; a row with no possible class raises)."""
    lp = np.asarray(log_prior, dtype=float).reshape(1, -1)
    ll = np.asarray(log_likelihoods, dtype=float)
    if ll.ndim != 2 or ll.shape[1] != lp.shape[1]:
        raise EvaluationError(f"log likelihoods must be (n, {lp.shape[1]}), got shape {ll.shape}")
    z = lp + ll
    m = np.max(z, axis=1, keepdims=True)
    if not np.all(np.isfinite(m)):
        raise EvaluationError("a row has zero probability for every class")
    p = np.exp(z - m)
    return p / p.sum(axis=1, keepdims=True)


# --------------------------------------------------------------------------------------------------
# everything at once
# --------------------------------------------------------------------------------------------------


def summarize(proba, y_true, classes, *, n_bins: int = 10) -> dict[str, Any]:
    """All room-category metrics of one evaluation set as a JSON-ready dict.

    Keys: ``n``, ``accuracy``, ``class_averaged_rate``, ``per_class_rates``, ``confusion``
    (:meth:`ConfusionMatrix.to_dict`), ``ece``, ``ece_if_calibrated`` (:func:`ece_if_calibrated` without
    the observed value), ``n_bins``, ``reliability``, ``brier``, ``log_loss``,
    ``auroc_ovr`` (:func:`multiclass_auroc`).  NaN values become ``None``.
    """
    p, y, classes = _proba_and_labels(proba, y_true, classes)
    names = np.asarray(classes)
    truth, pred = names[y], names[np.argmax(p, axis=1)]

    def clean(v):
        return None if isinstance(v, float) and math.isnan(v) else v

    return {
        "n": int(p.shape[0]),
        "accuracy": accuracy(truth, pred, classes),
        "class_averaged_rate": class_averaged_rate(truth, pred, classes),
        "per_class_rates": {k: clean(v) for k, v in per_class_rates(truth, pred, classes).items()},
        "confusion": confusion_matrix(truth, pred, classes).to_dict(),
        "ece": expected_calibration_error(p, truth, classes, n_bins),
        "ece_if_calibrated": {k: v for k, v in ece_if_calibrated(p, truth, classes, n_bins).items() if k != "observed"},
        "n_bins": int(n_bins),
        "reliability": reliability_table(p, truth, classes, n_bins),
        "brier": brier_score(p, truth, classes),
        "log_loss": log_loss(p, truth, classes),
        "auroc_ovr": {k: clean(v) for k, v in multiclass_auroc(p, truth, classes).items()},
    }
