"""The evaluation summary figure (:mod:`semgraph.viz.summary`)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from semgraph.viz import ablations_on_axes, accuracy_over_time_on_axes, plot_summary

from ._scene import png_ok

REPORT = {"tests": {
    "floor4": {"sequences": 3, "accuracy_over_time": {"fraction_of_events": [0.25, 0.5, 1.0],
                                                      "mean_accuracy": [None, 0.5, 0.75]},
               "variants": {"full": {"accuracy": 0.75}, "no_objects": {"accuracy": 0.5}, "only_4": {"accuracy": 0.1}}},
    "floor5": {"sequences": 2, "accuracy_over_time": {"fraction_of_events": [0.5, 1.0], "mean_accuracy": [0.4, 0.6]},
               "variants": {"full": {"accuracy": 0.6}, "no_objects": {"accuracy": 0.55}}},
}}


def test_summary_panels_draw_the_report_into_the_callers_axes(tmp_path):
    fig = Figure()
    a1, a2 = fig.subplots(1, 2)
    accuracy_over_time_on_axes(a1, REPORT)
    lines = a1.get_lines()
    assert [line.get_label() for line in lines] == ["floor4 (3 runs)", "floor5 (2 runs)"]
    y = np.asarray(lines[0].get_ydata(), dtype=float)
    assert np.isnan(y[0]) and y[1:] == pytest.approx([0.5, 0.75])  # a missing mean is a gap
    shown = ablations_on_axes(a2, REPORT)
    assert shown == ["full", "no_objects"]  # only variants every test set has, in the first one's order
    heights = [b.get_height() for b in a2.patches]
    assert heights == pytest.approx([0.75, 0.5, 0.6, 0.55])
    assert fig.axes == [a1, a2]
    assert plot_summary(REPORT, tmp_path / "summary.png") == tmp_path / "summary.png"
    png_ok(tmp_path / "summary.png")
