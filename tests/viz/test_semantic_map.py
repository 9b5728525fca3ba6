"""Fig. 6 of the paper: the semantic map with category pies (:mod:`semgraph.viz.semantic_map`)."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from matplotlib.patches import Circle, Rectangle, Wedge

from semgraph.conceptual import ConceptualMap
from semgraph.slam.occupancy_grid import OccupancyGrid
from semgraph.viz import (
    category_colours,
    plot_belief_evolution,
    plot_semantic_map,
    semantic_map_on_axes,
)

from ._scene import GT, PLACES, POLYS, POS, png_ok


def test_semantic_map_pies_follow_the_category_posteriors(cmap, tmp_path):
    out = tmp_path / "map.png"
    fig = plot_semantic_map(cmap, POS, places_xy=PLACES, room_polygons=POLYS, ground_truth=GT,
                            trajectory=[(0, 0), (2, 0), (0, 3), (2, 0), (4, 3)], top_categories=3,
                            min_fraction=0.0, path=out)
    png_ok(out)
    ax = fig.axes[0]
    colours = category_colours(cmap.categories)
    for room, (x, y) in POS.items():
        wedges = [p for p in ax.patches if isinstance(p, Wedge) and np.allclose(p.center, (x, y))]
        top3 = cmap.category(room).top(3)
        rest = 1.0 - sum(p for _, p in top3)
        assert len(wedges) == 3 + (rest > 1e-3)  # thinner remainders are not drawn
        sweeps = [(w.theta2 - w.theta1) / 360.0 for w in wedges]
        assert sweeps[:3] == pytest.approx([p for _, p in top3], abs=1e-3)
        assert sum(sweeps) == pytest.approx(1.0)
        assert tuple(wedges[0].get_facecolor()[:3]) == pytest.approx(colours[top3[0][0]])
        # the ground-truth ring, in the true category's colour
        rings = [p for p in ax.patches if isinstance(p, Circle) and np.allclose(p.center, (x, y))
                 and p.get_facecolor()[3] == 0.0]
        assert len(rings) == 1
        assert tuple(rings[0].get_edgecolor()[:3]) == pytest.approx(colours[GT[room]])
    # places are drawn (one small circle each) and labels mark right / wrong
    small = [p for p in ax.patches if isinstance(p, Circle) and p.get_facecolor()[3] > 0
             and any(np.allclose(p.center, xy) for xy in PLACES.values()) and p.radius < 0.5]
    assert len(small) == len(PLACES)
    labels = {t.get_text().split("\n")[0]: t for t in ax.texts}
    for room in POS:
        ok = cmap.category(room).map() == GT[room]
        assert labels[room].get_color() == ("darkgreen" if ok else "firebrick")
    legend_text = [t.get_text() for t in fig.legends[0].get_texts()]
    assert cmap.category("lab").map() in legend_text and "ring: ground truth" in legend_text


def test_semantic_map_placeholders():
    m = ConceptualMap("office")
    m.add_room("hall", places=["h1"])
    m.set_place_property("h1", "appearance", {"hallway": 1.0})
    m.set_placeholder("ph1", "hall", doorway=0.8, associated_space=12.0)
    fig = plot_semantic_map(m, {"hall": (2.0, 0.0)}, placeholders_xy={"ph1": (6.0, 0.0)})
    ax = fig.axes[0]
    squares = [p for p in ax.patches if isinstance(p, Rectangle)]
    assert len(squares) == 1
    best = max(m.placeholder_categories("ph1").items(), key=lambda kv: kv[1])[0]
    assert tuple(squares[0].get_edgecolor()[:3]) == pytest.approx(category_colours(m.categories)[best])
    text = next(t.get_text() for t in ax.texts if t.get_text().startswith("ph1"))
    assert f"p(room) {m.placeholder_room_probability('ph1'):.2f}" in text
    assert ax.get_xlim()[1] > 6.0
    with pytest.raises(ValueError, match="placeholders_xy: unknown placeholder 'ph2'"):
        plot_semantic_map(m, {"hall": (2.0, 0.0)}, placeholders_xy={"ph2": (0, 0)})
    with pytest.raises(ValueError, match="placeholders_xy needs a ConceptualMap"):
        plot_semantic_map({"a": {"kitchen": 1.0}}, {"a": (0, 0)}, placeholders_xy={"ph1": (0, 0)})


def test_semantic_map_defaults_backgrounds_and_plain_beliefs(cmap, tmp_path):
    # positions from the places alone; an occupancy grid background
    grid = OccupancyGrid(np.zeros((40, 60)), 0.1, (-1.0, -1.0, 0.0))
    grid.log_odds[:, 0] = 3.0
    grid.log_odds[5:30, 5:50] = -2.0
    fig = plot_semantic_map(cmap, places_xy=PLACES, background=grid)
    im = [a for a in fig.axes[0].get_children() if isinstance(a, AxesImage)]
    assert len(im) == 1 and im[0].get_extent() == pytest.approx(list(grid.extent()))
    hall_wedges = [p for p in fig.axes[0].patches if isinstance(p, (Wedge, Circle))
                   and np.allclose(p.center, np.mean([PLACES[p] for p in ("h1", "h2", "h3")], axis=0))]
    assert hall_wedges
    # a map_server image (row 0 = top), decimated when large; plain {room: {category: p}} beliefs
    img = np.full((3000, 200), 255, np.uint8)
    fig = plot_semantic_map({"a": {"kitchen": 0.7, "hallway": 0.3}, "b": {"hallway": 1.0}},
                            {"a": (1.0, 1.0), "b": (3.0, 1.0)}, connections=[("a", "b")],
                            background=(img, 0.05, (0.0, 0.0, 0.0)), ground_truth={"a": "Kitchen"},
                            path=tmp_path / "plain")
    png_ok(tmp_path / "plain.png")
    im = next(a for a in fig.axes[0].get_children() if isinstance(a, AxesImage))
    assert im.get_extent() == pytest.approx([0.0, 10.0, 0.0, 150.0])
    assert max(im.get_array().shape) <= 1600


def test_semantic_map_bad_input_is_named(cmap, tmp_path):
    with pytest.raises(ValueError, match=r"room_positions: unknown room 'ofice1' -- did you mean 'office1'"):
        plot_semantic_map(cmap, {**POS, "ofice1": (0, 0)})
    with pytest.raises(ValueError, match=r"room_positions\['hall'\]: expected an \(x, y\)"):
        plot_semantic_map(cmap, {**POS, "hall": (0, 0, 1)})
    with pytest.raises(ValueError, match=r"no position for room\(s\) 'lab'"):
        plot_semantic_map(cmap, {"hall": (0, 0), "office1": (1, 1)})
    with pytest.raises(ValueError, match=r"ground_truth\['hall'\]: unknown category 'hallwya'.*'hallway'"):
        plot_semantic_map(cmap, POS, ground_truth={"hall": "hallwya"})
    with pytest.raises(ValueError, match="ground_truth: unknown room 'attic'"):
        plot_semantic_map(cmap, POS, ground_truth={"attic": "kitchen"})
    with pytest.raises(ValueError, match=r"room_polygons\['lab'\]: expected an \(N >= 3, 2\)"):
        plot_semantic_map(cmap, POS, room_polygons={"lab": [(0, 0), (1, 1)]})
    with pytest.raises(ValueError, match="places_xy: unknown place 'x9'"):
        plot_semantic_map(cmap, POS, places_xy={"x9": (0, 0)})
    with pytest.raises(ValueError, match="background must be"):
        plot_semantic_map(cmap, POS, background="map.png")
    with pytest.raises(ValueError, match="only PNG"):
        plot_semantic_map(cmap, POS, path=tmp_path / "map.pdf")
    with pytest.raises(ValueError, match="no rooms"):
        plot_semantic_map(ConceptualMap("office"), {})


@pytest.mark.realdata
def test_cold_floor6_figures(data_path, tmp_path):
    """COLD-Stockholm floor 6: ground-truth rooms (polygons, map image as background), each observed
    by its appearance; both figures are drawn."""
    data_path("cold", "cold-groundtruth")
    from semgraph.datasets import cold
    from semgraph.ontology.learning import COLD_TO_OFFICE

    gt = cold.load_groundtruth("Stockholm", 6)
    rooms = {rid: r for rid, r in gt.rooms.items() if r.category in COLD_TO_OFFICE}
    assert len(rooms) >= 10
    appearance = {"hallway": "hallway", "anteroom": "anteroom", "bathroom": "bathroom", "kitchen": "kitchen",
                  "meeting_room": "meeting_room", "robot_lab": "lab", "computer_lab": "lab"}
    m = ConceptualMap("office")
    truth = {}
    for rid in rooms:
        truth[rid] = COLD_TO_OFFICE[rooms[rid].category]
        m.add_room(rid, places=[f"{rid}.p"])
        m.set_place_property(f"{rid}.p", "appearance", {appearance.get(truth[rid], "office"): 1.0})
        m.infer()
    fig = plot_semantic_map(m, {r: rooms[r].polygon.mean(axis=0) for r in rooms},
                            room_polygons={r: rooms[r].polygon for r in rooms}, background=gt, ground_truth=truth,
                            path=tmp_path / "cold_map.png")
    png_ok(tmp_path / "cold_map.png")
    ax = fig.axes[0]
    x0, x1 = ax.get_xlim()
    polys = np.vstack([rooms[r].polygon for r in rooms])
    assert x0 <= polys[:, 0].min() and x1 >= polys[:, 0].max()
    assert x1 - x0 < 0.8 * gt.shape[1] * gt.resolution  # fitted to the rooms, not the whole image
    plot_belief_evolution(m, ground_truth=truth, properties=["appearance"], path=tmp_path / "cold_evo.png")
    png_ok(tmp_path / "cold_evo.png")


# ----------------------------------------------------------------------------- drawing into the caller's axes
def _pie_sweeps(ax):
    return sorted(round((w.theta2 - w.theta1) / 360.0, 6) for w in ax.patches if isinstance(w, Wedge))


def test_semantic_map_on_axes_draws_into_the_callers_axes(cmap):
    fig = Figure(figsize=(14, 6))
    left, right = fig.subplots(1, 2)
    right.plot([0, 1], [0, 1], label="the caller's own panel")
    handles = semantic_map_on_axes(left, cmap, POS, places_xy=PLACES, ground_truth=GT, top_categories=3,
                                   min_fraction=0.0, title="left panel")
    assert fig.axes == [left, right] and not fig.legends and left.get_legend() is None  # no figure, no legend
    assert len(right.get_lines()) == 1 and not right.patches  # the other panel is untouched
    assert left.get_title() == "left panel" and left.get_aspect() == 1.0
    # the same pies as the stand-alone figure: top-3 posteriors of every room (+ a thin remainder)
    ref = plot_semantic_map(cmap, POS, places_xy=PLACES, ground_truth=GT, top_categories=3, min_fraction=0.0)
    assert _pie_sweeps(left) == _pie_sweeps(ref.axes[0])
    expected = []
    for room in POS:
        top3 = [p for _, p in cmap.category(room).top(3)]
        expected += top3 + ([1.0 - sum(top3)] if 1.0 - sum(top3) > 1e-3 else [])
    assert _pie_sweeps(left) == pytest.approx(sorted(expected), abs=1e-3)
    # the legend handles the caller gets are the stand-alone figure's legend entries
    assert [h.get_label() for h in handles] == [t.get_text() for t in ref.legends[0].get_texts()]
    assert cmap.category("lab").map() in [h.get_label() for h in handles]
    with pytest.raises(ValueError, match="room_positions: unknown room 'attic'"):
        semantic_map_on_axes(right, cmap, {"attic": (0, 0)})
