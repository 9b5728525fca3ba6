"""Figures of the semantic map (paper Fig. 6) and of the belief evolution (Fig. 7)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib.image import AxesImage
from matplotlib.patches import Circle, Rectangle, Wedge

from semgraph.conceptual import ConceptualMap
from semgraph.slam.occupancy_grid import OccupancyGrid
from semgraph.viz.figures import (
    belief_table,
    category_colours,
    plot_belief_evolution,
    plot_semantic_map,
    significant_columns,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
GT = {"hall": "hallway", "office1": "professors_office", "lab": "robot_lab"}
POS = {"hall": (2.0, 0.0), "office1": (0.0, 3.0), "lab": (4.0, 3.0)}
PLACES = {"h1": (0.5, 0.0), "h2": (2.0, 0.0), "h3": (3.5, 0.0), "o1": (-0.5, 3.0), "o2": (0.5, 3.3), "l1": (4.0, 3.0)}
POLYS = {"hall": [(-1, -1), (5, -1), (5, 1), (-1, 1)], "office1": [(-1, 1.2), (1.5, 1.2), (1.5, 5), (-1, 5)],
         "lab": [(2.5, 1.2), (5, 1.2), (5, 5), (2.5, 5)]}


@pytest.fixture(scope="module")
def cmap() -> ConceptualMap:
    """Three rooms explored one after the other: a hallway, an office told to hold one computer
    (-> professor's office), a lab where a robot is seen; six recorded inference events."""
    m = ConceptualMap("office")
    m.add_room("hall", places=["h1", "h2", "h3"])
    for p in ("h1", "h2", "h3"):
        m.set_place_property(p, "shape", {"elongated": 1.0})
        m.set_place_property(p, "appearance", {"hallway": 0.9, "office": 0.1})
    m.infer()
    m.add_room("office1", places=["o1", "o2"])
    m.connect_rooms("hall", "office1")
    for p in ("o1", "o2"):
        m.set_place_property(p, "size", {"medium": 1.0})
        m.set_place_property(p, "shape", {"square": 1.0})
    m.infer()
    m.set_place_property("o1", "appearance", {"office": 1.0})
    m.infer()
    m.add_room("lab", places=["l1"])
    m.connect_rooms("hall", "lab")
    m.set_place_property("l1", "appearance", {"lab": 1.0})
    m.infer()
    m.observe_objects("lab", "robot", 1)
    m.infer()
    m.assert_objects("office1", "computer", 1)
    m.infer()
    assert len(m.history) == 6
    return m


def _png_ok(path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 5000


# ----------------------------------------------------------------------------- colours
def test_category_colours_are_stable_distinct_and_subset_independent():
    cats = ConceptualMap("office").categories
    full = category_colours(cats)
    assert list(full) == cats
    assert len(set(full.values())) == len(cats)
    assert all(len(c) == 3 and all(0.0 <= v <= 1.0 for v in c) for c in full.values())
    sub = category_colours(["kitchen", "hallway"])
    assert sub["kitchen"] == full["kitchen"] and sub["hallway"] == full["hallway"]
    assert category_colours(list(reversed(cats))) == {c: full[c] for c in reversed(cats)}
    assert category_colours(["Single Office"])["Single Office"] == full["single_office"]
    # unknown names: deterministic, and distinct from each other within one call
    odd = ["printer_area", "elevator", "lounge", "server_room"]
    a, b = category_colours(odd), category_colours(list(reversed(odd)))
    assert a == {k: b[k] for k in odd}
    assert len(set(a.values())) == len(odd)
    with pytest.raises(ValueError, match="twice"):
        category_colours(["kitchen", "kitchen"])
    with pytest.raises(ValueError, match=r"categories\[1\]"):
        category_colours(["kitchen", ""])


# ----------------------------------------------------------------------------- Fig. 6
def test_semantic_map_pies_follow_the_category_posteriors(cmap, tmp_path):
    out = tmp_path / "map.png"
    fig = plot_semantic_map(cmap, POS, places_xy=PLACES, room_polygons=POLYS, ground_truth=GT,
                            trajectory=[(0, 0), (2, 0), (0, 3), (2, 0), (4, 3)], top_categories=3,
                            min_fraction=0.0, path=out)
    _png_ok(out)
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
    _png_ok(tmp_path / "plain.png")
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


# ----------------------------------------------------------------------------- Fig. 7
def test_belief_table_matches_the_history(cmap):
    labels, idx, mat = belief_table(cmap.history, "lab")
    assert labels == cmap.categories
    assert idx == [3, 4, 5]  # the lab appears at the fourth event
    for j, i in enumerate(idx):
        assert mat[:, j] == pytest.approx([cmap.history[i].rooms["lab"]["category"][c] for c in labels])
    assert mat[labels.index("robot_lab"), 1] > mat[labels.index("robot_lab"), 0]  # the robot was seen
    vals, _, size = belief_table(cmap.history, "office1", "property", "size")
    assert vals == ["small", "medium", "large"] and size.shape == (3, 5)
    objs, _, pres = belief_table(cmap.history, "office1", "objects")
    assert pres[objs.index("computer"), -1] > 0.95  # asserted: one computer
    with pytest.raises(ValueError, match="unknown room 'kitchen1'"):
        belief_table(cmap.history, "kitchen1")
    with pytest.raises(ValueError, match="unknown property 'colour'"):
        belief_table(cmap.history, "lab", "property", "colour")


def test_belief_evolution_heatmap_shows_the_history(cmap, tmp_path):
    out = tmp_path / "evolution.png"
    fig = plot_belief_evolution(cmap.history, ground_truth=GT, path=out)
    _png_ok(out)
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
    _png_ok(tmp_path / "lines.png")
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


def test_significant_columns_keep_changes_first_and_last():
    m = np.array([[0.5, 0.51, 0.6, 0.6, 0.605, np.nan, 0.2, 0.2],
                  [0.5, 0.49, 0.4, 0.4, 0.395, np.nan, 0.8, 0.8]])
    assert significant_columns(m, 0.0) == list(range(8))
    assert significant_columns(m, 0.05) == [0, 2, 5, 6, 7]  # 0.51 and 0.605 are not significant
    assert significant_columns(m[:, :0], 0.05) == []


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


# ----------------------------------------------------------------------------- real data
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
    _png_ok(tmp_path / "cold_map.png")
    ax = fig.axes[0]
    x0, x1 = ax.get_xlim()
    polys = np.vstack([rooms[r].polygon for r in rooms])
    assert x0 <= polys[:, 0].min() and x1 >= polys[:, 0].max()
    assert x1 - x0 < 0.8 * gt.shape[1] * gt.resolution  # fitted to the rooms, not the whole image
    plot_belief_evolution(m, ground_truth=truth, properties=["appearance"], path=tmp_path / "cold_evo.png")
    _png_ok(tmp_path / "cold_evo.png")
