"""Evaluation of semantic maps: metrics, the naive-Bayes objects-only baseline, batch runs.

* :mod:`semgraph.evaluation.metrics` -- room-category accuracy, per-class and class-averaged rates,
  confusion matrices, calibration (ECE, reliability table), Brier score, log loss, AUROC, and
  accuracy over time from a belief history;
* :mod:`semgraph.evaluation.naive_bayes` -- the multivariate-Bernoulli naive Bayes room classifier of
  Hwang et al. (IEEE Access 2018) from object presence, trained or built from an ontology;
* :mod:`semgraph.evaluation.batch` -- :func:`run_batch` over many maps / parameter settings in local
  worker processes or on a Ray cluster (optional extra ``ray``).

Sub-modules are imported on first attribute access so that ``import semgraph.evaluation`` stays light.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "metrics": (
        "AccuracyCurve", "ConfusionMatrix", "accuracy", "accuracy_over_time", "auroc",
        "brier_score", "check_probabilities", "class_averaged_rate", "compare_to_baseline", "confusion_matrix",
        "ece_if_calibrated", "expected_calibration_error", "label_indices", "log_loss", "multiclass_auroc", "object_presence_auroc",
        "per_class_rates", "predictions", "reliability_table", "summarize",
    ),
    "naive_bayes": ("BernoulliRoomClassifier", "NotFittedClassifierError", "presence_matrix"),
    "errors": ("EvaluationError",),
    "batch": ("BatchError", "JobResult", "job_seed", "parameter_grid", "run_batch"),
}
_WHERE = {name: mod for mod, names in _EXPORTS.items() for name in names}


def __getattr__(name: str):
    if name in _EXPORTS:
        return importlib.import_module(f"semgraph.evaluation.{name}")
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'semgraph.evaluation' has no attribute {name!r}")
    return getattr(importlib.import_module(f"semgraph.evaluation.{mod}"), name)


def __dir__():
    return sorted([*_WHERE, *_EXPORTS, "__doc__"])


__all__ = [
    "AccuracyCurve", "BatchError", "BernoulliRoomClassifier", "ConfusionMatrix", "EvaluationError", "JobResult",
    "NotFittedClassifierError", "accuracy", "accuracy_over_time", "auroc", "brier_score", "check_probabilities",
    "class_averaged_rate", "compare_to_baseline", "confusion_matrix", "ece_if_calibrated", "expected_calibration_error",
    "job_seed",
    "label_indices", "log_loss", "multiclass_auroc", "object_presence_auroc", "parameter_grid", "per_class_rates",
    "predictions", "presence_matrix", "reliability_table", "run_batch", "summarize",
]
assert sorted(__all__) == sorted(_WHERE), "semgraph.evaluation: __all__ and _EXPORTS disagree"
