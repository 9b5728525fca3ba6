"""Summary figure of an evaluation (:func:`semgraph.evaluation.protocol.run_evaluation`)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure


def plot_summary(report: Mapping[str, Any], path: str | Path) -> Path:
    """PNG at ``path``: accuracy over the run (mean over sequences) per test set, and the ablation accuracies
    of a :func:`~semgraph.evaluation.protocol.run_evaluation` report.  Returns the path."""
    fig = Figure(figsize=(11, 4))
    a1, a2 = fig.subplots(1, 2)
    for name, agg in report["tests"].items():
        t = agg["accuracy_over_time"]
        y = [np.nan if v is None else v for v in t["mean_accuracy"]]
        a1.plot(t["fraction_of_events"], y, marker="o", label=f"{name} ({agg['sequences']} runs)")
    a1.set_xlabel("fraction of the run's inference events")
    a1.set_ylabel("room-category accuracy (mapped rooms)")
    a1.set_ylim(0, 1.05)
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8)
    a1.set_title("accuracy over time (full chain graph)")
    names = list(report["tests"])
    width = 0.8 / max(1, len(names))
    # the variants every test set has, in the order of the first one (the protocol's ABLATIONS order)
    shown = [v for v in report["tests"][names[0]]["variants"] if all(v in report["tests"][n]["variants"] for n in names)]
    x = np.arange(len(shown))
    for i, name in enumerate(names):
        acc = [report["tests"][name]["variants"][v]["accuracy"] for v in shown]
        a2.bar(x + i * width, acc, width, label=name)
    a2.set_xticks(x + width * (len(names) - 1) / 2)
    a2.set_xticklabels([v.replace("_", "\n") for v in shown], fontsize=8)
    a2.set_ylim(0, 1.0)
    a2.set_ylabel("accuracy (final maps)")
    a2.set_title("ablations")
    a2.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path
