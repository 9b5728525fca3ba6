"""Summary figure of an evaluation (:func:`semgraph.evaluation.protocol.run_evaluation`).

Two panels, each a function drawing onto a caller's matplotlib Axes: :func:`accuracy_over_time_on_axes`
(mean room-category accuracy over the run per test set) and :func:`ablations_on_axes` (final-map accuracy
of every ablation); :func:`plot_summary` puts both side by side in a PNG.

>>> from matplotlib.figure import Figure
>>> report = {"tests": {"floor6": {"sequences": 2, "variants": {"full": {"accuracy": 0.8}},
...                                "accuracy_over_time": {"fraction_of_events": [0.5, 1.0],
...                                                       "mean_accuracy": [None, 0.8]}}}}
>>> ax = Figure().add_subplot()
>>> accuracy_over_time_on_axes(ax, report)
>>> [line.get_label() for line in ax.get_lines()]
['floor6 (2 runs)']
>>> ablations_on_axes(ax, report)
['full']
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from semgraph.viz._figure import new_figure, save_png

__all__ = ["ablations_on_axes", "accuracy_over_time_on_axes", "plot_summary"]


def accuracy_over_time_on_axes(ax, report: Mapping[str, Any]) -> None:
    """Mean accuracy (over the sequences; a missing value is a gap) against the fraction of the run's
    inference events, one line per test set of ``report["tests"]``, with a legend."""
    for name, agg in report["tests"].items():
        t = agg["accuracy_over_time"]
        y = [np.nan if v is None else v for v in t["mean_accuracy"]]
        ax.plot(t["fraction_of_events"], y, marker="o", label=f"{name} ({agg['sequences']} runs)")
    ax.set_xlabel("fraction of the run's inference events")
    ax.set_ylabel("room-category accuracy (mapped rooms)")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("accuracy over time (full chain graph)")


def ablations_on_axes(ax, report: Mapping[str, Any]) -> list[str]:
    """Grouped bars of the final-map accuracy of every ablation variant that all test sets have (in the
    order of the first one, the protocol's ABLATIONS order), one colour per test set.  Returns the variants."""
    names = list(report["tests"])
    width = 0.8 / max(1, len(names))
    shown = [v for v in report["tests"][names[0]]["variants"] if all(v in report["tests"][n]["variants"] for n in names)]
    x = np.arange(len(shown))
    for i, name in enumerate(names):
        acc = [report["tests"][name]["variants"][v]["accuracy"] for v in shown]
        ax.bar(x + i * width, acc, width, label=name)
    ax.set_xticks(x + width * (len(names) - 1) / 2)
    ax.set_xticklabels([v.replace("_", "\n") for v in shown], fontsize=8)
    ax.set_ylim(0, 1.0)
    ax.set_ylabel("accuracy (final maps)")
    ax.set_title("ablations")
    ax.legend(fontsize=8)
    return shown


def plot_summary(report: Mapping[str, Any], path: str | Path) -> Path:
    """PNG at ``path``: accuracy over the run (mean over sequences) per test set, and the ablation accuracies
    of a :func:`~semgraph.evaluation.protocol.run_evaluation` report.  Returns the path."""
    fig = new_figure((11, 4))
    a1, a2 = fig.subplots(1, 2)
    accuracy_over_time_on_axes(a1, report)
    ablations_on_axes(a2, report)
    fig.tight_layout()
    return save_png(fig, path, 110, tight=False)
