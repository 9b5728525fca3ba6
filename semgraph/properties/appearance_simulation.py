"""SIMULATION ONLY: a simulated appearance sensor for evaluating the semantic map without images.

No image data set ships with semgraph, so the conceptual map is evaluated with a *simulated*
appearance classifier: given the true appearance category of a place, :class:`SimulatedAppearanceSensor`
draws the predicted category from a confusion matrix and then a classifier-like probability vector
whose maximum is that prediction, with a confidence drawn from a Beta model (higher when the
prediction is right than when it is wrong, as for real classifiers).

Default configuration: the 7 appearance categories of Pronobis & Jensfelt (ICRA 2012; anteroom-like,
bathroom-like, hallway-like, kitchen-like, lab-like, meetingroom-like, office-like) and their 84.9 %
class-averaged classification rate (CRFH + BOW-SURF, their Table II): every class is recognised with
probability 0.849 and errors are spread uniformly over the other classes.  Any confusion matrix
(rows = true class, columns = predicted class, rows summing to 1) can be given instead, e.g. one
measured from a real classifier with :meth:`SimulatedAppearanceSensor.from_predictions`.

This is not a model of images and is never trained on images; it is named ``Simulated...`` on purpose.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

#: The 7 appearance categories of Pronobis & Jensfelt (ICRA 2012).
APPEARANCE_CLASSES = (
    "anteroom-like",
    "bathroom-like",
    "hallway-like",
    "kitchen-like",
    "lab-like",
    "meetingroom-like",
    "office-like",
)

#: Class-averaged appearance classification rate reported in the ICRA 2012 paper (CRFH + BOW-SURF).
PAPER_APPEARANCE_RATE = 0.849


def uniform_confusion(n_classes: int, rate: float | Sequence[float]) -> np.ndarray:
    """Confusion matrix ``(K, K)`` with diagonal ``rate`` (scalar or per class) and errors spread
    uniformly over the other classes."""
    if n_classes < 2:
        raise ValueError(f"need at least 2 classes, got {n_classes}")
    r = np.broadcast_to(np.asarray(rate, dtype=np.float64), (n_classes,)).copy()
    if np.any((r < 0) | (r > 1)) or not np.all(np.isfinite(r)):
        raise ValueError(f"recognition rates must lie in [0, 1], got {rate!r}")
    C = np.repeat(((1.0 - r) / (n_classes - 1))[:, None], n_classes, axis=1)
    np.fill_diagonal(C, r)
    return C


@dataclass
class SimulatedAppearanceSensor:
    """SIMULATION: emits classifier-like appearance probabilities for known true categories.

    Args:
        classes: category names (default :data:`APPEARANCE_CLASSES`).
        confusion: ``(K, K)`` row-stochastic matrix, ``confusion[i, j] = P(predict j | true i)``;
            default :func:`uniform_confusion` with ``rate``.
        rate: diagonal of the default confusion matrix (scalar or per class); default 0.849.
        correct_confidence, wrong_confidence: Beta ``(a, b)`` parameters of the confidence ``s`` when the
            prediction is right / wrong; the predicted class gets probability ``1/K + (1 - 1/K) s``.
        concentration: Dirichlet concentration spreading the remaining mass over the other classes.
        true_second: probability that, on a wrong prediction, the true class gets the largest share of
            the remaining mass (it is the runner-up).
        seed: seed of the random generator (same seed, same outputs).
    """

    classes: Sequence[str] = APPEARANCE_CLASSES
    confusion: np.ndarray | None = None
    rate: float | Sequence[float] = PAPER_APPEARANCE_RATE
    correct_confidence: tuple[float, float] = (5.0, 2.0)
    wrong_confidence: tuple[float, float] = (2.0, 3.0)
    concentration: float = 1.0
    true_second: float = 0.5
    seed: int | None = 0
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.classes = [str(c) for c in self.classes]
        k = len(self.classes)
        if k < 2 or len(set(self.classes)) != k:
            raise ValueError(f"need at least 2 distinct class names, got {self.classes!r}")
        C = uniform_confusion(k, self.rate) if self.confusion is None else np.asarray(self.confusion, dtype=np.float64)
        if C.shape != (k, k):
            raise ValueError(f"confusion must be {k}x{k} (true x predicted), got shape {C.shape}")
        if not np.all(np.isfinite(C)) or np.any(C < 0):
            raise ValueError("confusion must hold finite non-negative probabilities")
        bad = np.flatnonzero(np.abs(C.sum(axis=1) - 1.0) > 1e-6)
        if bad.size:
            raise ValueError(f"confusion row {int(bad[0])} ({self.classes[bad[0]]!r}) sums to {C[bad[0]].sum():.6g}, not 1")
        self.confusion = C
        for name in ("correct_confidence", "wrong_confidence"):
            a, b = getattr(self, name)
            if not (a > 0 and b > 0):
                raise ValueError(f"{name} Beta parameters must be > 0, got {(a, b)!r}")
        if not self.concentration > 0:
            raise ValueError(f"concentration must be > 0, got {self.concentration!r}")
        if not 0 <= self.true_second <= 1:
            raise ValueError(f"true_second must lie in [0, 1], got {self.true_second!r}")
        self._rng = np.random.default_rng(self.seed)

    @classmethod
    def from_predictions(cls, y_true: Sequence[str], y_pred: Sequence[str], classes: Sequence[str], **kw) -> SimulatedAppearanceSensor:
        """Sensor whose confusion matrix is measured from a real classifier's predictions (rows of
        classes never seen as true are filled with the uniform 84.9 % default)."""
        classes = [str(c) for c in classes]
        index = {c: i for i, c in enumerate(classes)}
        k = len(classes)
        C = np.zeros((k, k))
        for t, p in zip(y_true, y_pred, strict=True):
            C[index[str(t)], index[str(p)]] += 1
        default = uniform_confusion(k, PAPER_APPEARANCE_RATE)
        rows = C.sum(axis=1)
        C = np.where(rows[:, None] > 0, C / np.maximum(rows[:, None], 1), default)
        return cls(classes=classes, confusion=C, **kw)

    @property
    def classes_(self) -> np.ndarray:
        return np.asarray(self.classes)

    @property
    def class_averaged_rate(self) -> float:
        """The configured class-averaged recognition rate (mean of the confusion diagonal)."""
        return float(np.mean(np.diag(self.confusion)))

    def reset(self, seed: int | None = None) -> None:
        """Restart the random stream (with ``seed``, or the constructor's seed)."""
        self._rng = np.random.default_rng(self.seed if seed is None else seed)

    def _indices(self, true_categories) -> np.ndarray:
        vals = np.atleast_1d(np.asarray(true_categories))
        if vals.size == 0:
            raise ValueError("true_categories is empty")
        if np.issubdtype(vals.dtype, np.integer):
            if np.any((vals < 0) | (vals >= len(self.classes))):
                raise ValueError(f"category indices must lie in [0, {len(self.classes)}), got {vals.min()}..{vals.max()}")
            return vals.astype(np.int64)
        index = {c: i for i, c in enumerate(self.classes)}
        try:
            return np.array([index[str(v)] for v in vals], dtype=np.int64)
        except KeyError as exc:
            raise ValueError(f"unknown appearance category {exc.args[0]!r}; known: {self.classes}") from None

    def sample(self, true_categories) -> tuple[np.ndarray, np.ndarray]:
        """Draw ``(proba (n, K), predicted (n,) indices)`` for the true categories (names or indices)."""
        t = self._indices(true_categories)
        n, k = t.size, len(self.classes)
        rng = self._rng
        cum = np.cumsum(self.confusion[t], axis=1)
        pred = np.minimum((rng.random((n, 1)) > cum).sum(axis=1), k - 1)
        correct = pred == t
        a = np.where(correct, self.correct_confidence[0], self.wrong_confidence[0])
        b = np.where(correct, self.correct_confidence[1], self.wrong_confidence[1])
        top = 1.0 / k + (1.0 - 1.0 / k) * rng.beta(a, b)
        rest = rng.dirichlet(np.full(k - 1, self.concentration), size=n)  # (n, K-1)
        P = np.empty((n, k))
        rows = np.arange(n)
        others = np.array([[j for j in range(k) if j != p] for p in range(k)])[pred]  # (n, K-1)
        # on a wrong prediction, optionally make the true class the runner-up
        promote = (~correct) & (rng.random(n) < self.true_second)
        if promote.any():
            pos_true = np.argmax(others == t[:, None], axis=1)
            pos_max = np.argmax(rest, axis=1)
            r = rest[promote]
            i_t, i_m = pos_true[promote], pos_max[promote]
            rr = np.arange(r.shape[0])
            tmp = r[rr, i_t].copy()
            r[rr, i_t] = r[rr, i_m]
            r[rr, i_m] = tmp
            rest[promote] = r
        P[rows, pred] = top
        P[rows[:, None], others] = (1.0 - top)[:, None] * rest
        # guarantee the predicted class is the arg-max (swap with any larger entry)
        jmax = np.argmax(P, axis=1)
        swap = P[rows, jmax] > P[rows, pred]
        if swap.any():
            r_, jm, jp = rows[swap], jmax[swap], pred[swap]
            hi = P[r_, jm].copy()
            P[r_, jm] = P[r_, jp]
            P[r_, jp] = hi
        return P, pred

    def predict_proba(self, true_categories) -> np.ndarray:
        """Simulated classifier output ``(n, K)`` for the true categories (stochastic: a fresh draw per
        call).  Columns follow :attr:`classes_`."""
        return self.sample(true_categories)[0]
