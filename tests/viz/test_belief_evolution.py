"""Fig. 7 of the paper: the belief evolution (:mod:`semgraph.viz.belief_evolution`)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from semgraph.conceptual import ConceptualMap
from semgraph.viz import (
    belief_panel_on_axes,
    belief_table,
    plot_belief_evolution,
    significant_columns,
)

from ._scene import GT, png_ok


def test_belief_evolution_heatmap_shows_the_history(cmap, tmp_path):
    out = tmp_path / "evolution.png"
    fig = plot_belief_evolution(cmap.history, ground_truth=GT, path=out)
    png_ok(out)
    images = [a for ax in fig.axes for a in ax.get_images()]
    n_props = len(cmap.properties)
    assert len(images) == 3 * (1 + n_props + 1)  # per room: category, each property, objects
    by_room = {ax.get_title().split(":")[0]: ax for ax in fig.axes if ax.get_title()}
    assert set(by_room) == set(GT)
    # the category heat map of office1 holds exactly the recorded posteriors
    ax = by_room["office1"]
    _, _, expected = belief_table(cmap.history, "office1")
    assert np.asarray(ax.get_images()[0].get_array()) == pytest.approx(expected)
    # MAP dots: one per event, on the argmax row
    dots = ax.collections[0].get_offsets()
    assert len(dots) == expected.shape[1]
    assert list(np.asarray(dots)[:, 1].astype(int)) == list(np.argmax(expected, axis=0))
    # ground truth: a dashed box on the true row
    boxes = [p for p in ax.patches if isinstance(p, Rectangle) and p.get_linestyle() == "--"]
    assert len(boxes) == 1 and boxes[0].get_y() == pytest.approx(cmap.categories.index("professors_office") - 0.5)
    final = cmap.category("office1").map()
    assert ax.get_title().startswith(f"office1: {final}")
    # triggers listed under the plot
    assert any("assertion" in t.get_text() for t in fig.texts)


def test_belief_evolution_lines_subsets_and_json_history(cmap, tmp_path):
    hist = json.loads(json.dumps(cmap.to_dict()["history"]))  # as read back from a map file
    fig = plot_belief_evolution(hist, rooms=["lab", "hall"], objects=["robot", "computer"], properties=["size"],
                                style="lines", ground_truth={"lab": "robot lab"}, path=tmp_path / "lines.png")
    png_ok(tmp_path / "lines.png")
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert [t.split(":")[0] for t in titles] == ["lab", "hall"]
    assert len(fig.axes) == 2 * 3  # category, size, objects
    lab_axes = fig.axes[:3]
    assert len(lab_axes[0].collections) == len(cmap.categories)  # stacked areas
    assert len(lab_axes[2].get_lines()) == 2  # robot, computer
    robot = lab_axes[2].get_lines()[0].get_ydata()
    assert robot == pytest.approx([e.rooms["lab"]["objects"]["robot"] for e in cmap.history[3:]])
    # no property / object panels at all
    fig = plot_belief_evolution(cmap, objects=[], properties=[])
    assert len(fig.axes) == 3


def test_belief_evolution_min_change_drops_unchanged_events(cmap):
    fig = plot_belief_evolution(cmap.history, rooms=["hall"], min_change=0.01)
    img = fig.axes[0].get_images()[0]
    _, idx, full = belief_table(cmap.history, "hall")
    keep = significant_columns(np.vstack([belief_table(cmap.history, "hall", *a)[2] for a in
                                          [("category", None)] + [("property", k) for k in cmap.properties]
                                          + [("objects", None)]]), 0.01)
    assert len(keep) < len(idx)  # the hallway's beliefs barely move after the first event
    assert np.asarray(img.get_array()) == pytest.approx(full[:, keep])
    assert [t.get_text() for t in fig.axes[-1].get_xticklabels()] == [str(idx[j]) for j in keep]
    with pytest.raises(ValueError, match="min_change"):
        plot_belief_evolution(cmap.history, min_change=1.5)


def test_belief_evolution_bad_input_is_named(cmap):
    with pytest.raises(ValueError, match="history is empty"):
        plot_belief_evolution([])
    with pytest.raises(ValueError, match="history is empty"):
        plot_belief_evolution(ConceptualMap("office"))
    with pytest.raises(ValueError, match=r"history\[0\]\.rooms\['r'\]\.category"):
        plot_belief_evolution([{"index": 0, "trigger": "x", "rooms": {"r": {"properties": {}}}}])
    with pytest.raises(ValueError, match="rooms: unknown room 'lba' -- did you mean 'lab'"):
        plot_belief_evolution(cmap.history, rooms=["lba"])
    with pytest.raises(ValueError, match="objects: unknown object 'sofa'"):
        plot_belief_evolution(cmap.history, objects=["sofa"])
    with pytest.raises(ValueError, match="properties: unknown property 'colour'"):
        plot_belief_evolution(cmap.history, properties=["colour"])
    with pytest.raises(ValueError, match="ground_truth: unknown room 'attic'"):
        plot_belief_evolution(cmap.history, ground_truth={"attic": "kitchen"})
    with pytest.raises(ValueError, match=r"ground_truth\['lab'\]: unknown category 'robotlab'"):
        plot_belief_evolution(cmap.history, ground_truth={"lab": "robotlab"})
    with pytest.raises(ValueError, match="style must be"):
        plot_belief_evolution(cmap.history, style="pie")


# ----------------------------------------------------------------------------- one panel in the caller's axes
def test_belief_panel_on_axes_heatmap_holds_the_rooms_posteriors(cmap):
    fig = Figure()
    ax = fig.add_subplot()
    assert belief_panel_on_axes(ax, cmap.history, "office1", truth="professors office") == []  # no legend
    assert fig.axes == [ax] and not fig.texts  # drawn into the given axes only
    labels, idx, expected = belief_table(cmap.history, "office1")
    assert np.asarray(ax.get_images()[0].get_array()) == pytest.approx(expected)
    dots = np.asarray(ax.collections[0].get_offsets())
    assert list(dots[:, 1].astype(int)) == list(np.argmax(expected, axis=0))
    boxes = [p for p in ax.patches if isinstance(p, Rectangle) and p.get_linestyle() == "--"]
    assert len(boxes) == 1 and boxes[0].get_y() == pytest.approx(labels.index("professors_office") - 0.5)
    assert ax.get_title().startswith(f"office1: {cmap.category('office1').map()}")
    assert [t.get_text() for t in ax.get_xticklabels()] == [str(i) for i in idx]


def test_belief_panel_on_axes_lines_and_min_change(cmap):
    ax = Figure().add_subplot()
    handles = belief_panel_on_axes(ax, cmap.history, "office1", "property", "size", style="lines", title=False)
    values, idx, size = belief_table(cmap.history, "office1", "property", "size")
    assert [h.get_label() for h in handles] == values == ["small", "medium", "large"]
    for i, line in enumerate(ax.get_lines()):
        assert line.get_ydata() == pytest.approx(size[i])
    assert ax.get_legend() is not None and ax.get_title() == ""
    ax = Figure().add_subplot()
    belief_panel_on_axes(ax, cmap.history, "hall", min_change=0.05)
    _, idx, full = belief_table(cmap.history, "hall")
    keep = significant_columns(full, 0.05)
    assert len(keep) < len(idx)
    assert np.asarray(ax.get_images()[0].get_array()) == pytest.approx(full[:, keep])
    with pytest.raises(ValueError, match="unknown room 'lba'"):
        belief_panel_on_axes(ax, cmap.history, "lba")
    with pytest.raises(ValueError, match="style must be"):
        belief_panel_on_axes(ax, cmap.history, "lab", style="pie")
    with pytest.raises(ValueError, match="truth of room 'lab': unknown category 'robotlab'"):
        belief_panel_on_axes(ax, cmap.history, "lab", truth="robotlab")
