"""Shape / size classes of room outlines and their leave-one-map-out selection."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.ontology.geometry_classes import (
    PAPER_CLASSES,
    GeometryClasses,
    candidate_classes,
    geometry_table,
    heldout_score,
    select_geometry_classes,
)
from semgraph.ontology.learning import AnnotatedMap, AnnotatedRoom, shape_of, size_of


def _rect(w: float, h: float, angle: float = 0.0) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    pts = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=float)
    return pts @ np.array([[c, s], [-s, c]])


@settings(max_examples=60, deadline=None)
@given(st.floats(0.5, 12.0), st.floats(0.5, 12.0), st.floats(0.0, 3.1))
def test_paper_classes_are_the_paper_rules(w, h, angle):
    poly = _rect(w, h, angle)
    assert PAPER_CLASSES["shape"].label(poly) == shape_of(poly)
    assert PAPER_CLASSES["size"].label(poly) == size_of(poly)


def _maps(ratios_a, ratios_b, n_maps=3):
    """Maps whose 'a' rooms (5 m long) have side ratios ``ratios_a`` and 'b' rooms ``ratios_b``."""
    out = []
    for k in range(n_maps):
        rooms = {}
        for i, r in enumerate(ratios_a):
            rooms[f"a{i}"] = AnnotatedRoom(f"a{i}", "a", _rect(5.0, 5.0 * r))
        for i, r in enumerate(ratios_b):
            rooms[f"b{i}"] = AnnotatedRoom(f"b{i}", "b", _rect(5.0, 5.0 * r))
        out.append(AnnotatedMap(f"m{k}", rooms))
    return out


def test_selection_moves_a_boundary_that_cuts_through_a_category():
    # 'a' rooms around ratio 0.5, 'b' rooms 0.7-0.85: the paper's 0.8 splits the b rooms and joins
    # most of them with the a rooms
    maps = _maps([0.48, 0.5, 0.52], [0.7, 0.74, 0.78, 0.84])
    best, _scores = select_geometry_classes(maps, "shape", None, ["a", "b"])
    assert best is not PAPER_CLASSES["shape"]
    assert 0.52 < best.thresholds[1] <= 0.7
    assert heldout_score(maps, best, None, ["a", "b"]) > heldout_score(maps, PAPER_CLASSES["shape"], None, ["a", "b"])
    table, counts = geometry_table(maps, best, None, ["a", "b"])
    assert counts[1, best.names.index("square")] == 12 and np.allclose(table.sum(axis=1), 1)


def test_selection_keeps_the_paper_rule_when_nothing_is_better_or_with_one_map():
    maps = _maps([0.2, 0.25], [0.9, 0.95])           # the paper's classes separate them already
    assert select_geometry_classes(maps, "shape", None, ["a", "b"])[0] is PAPER_CLASSES["shape"]
    one = _maps([0.48, 0.5], [0.7, 0.74], n_maps=1)
    assert select_geometry_classes(one, "shape", None, ["a", "b"])[0] is PAPER_CLASSES["shape"]


def test_candidates_and_errors():
    assert candidate_classes("size")[0] is PAPER_CLASSES["size"]
    assert all(c.thresholds[0] < c.thresholds[1] for c in candidate_classes("shape"))
    with pytest.raises(ValueError, match="shape' and 'size"):
        candidate_classes("colour")
    with pytest.raises(ValueError, match="0 < t1 < t2"):
        GeometryClasses("shape", "ratio", (0.7, 0.5))
    with pytest.raises(ValueError, match="feature"):
        GeometryClasses("size", "volume", (1.0, 2.0))
    c = GeometryClasses("size", "area", (9.0, 24.0))
    assert c.names == ("small", "medium", "large") and GeometryClasses.from_dict(c.to_dict()) == c
    assert c.label(_rect(4.0, 3.0)) == "medium" and c.label(_rect(2.0, 2.0)) == "small"


def _area_maps(areas_by_category, n_maps=3):
    """Maps with square rooms of the given floor areas (m²) per category."""
    out = []
    for k in range(n_maps):
        rooms = {}
        for cat, areas in areas_by_category.items():
            for i, a in enumerate(areas):
                rooms[f"{cat}{i}"] = AnnotatedRoom(f"{cat}{i}", cat, _rect(np.sqrt(a), np.sqrt(a)))
        out.append(AnnotatedMap(f"m{k}", rooms))
    return out


def test_four_size_classes():
    c = GeometryClasses("size", "area", (9.0, 16.0, 24.0))
    assert c.names == ("small", "medium", "large", "very_large")
    assert [c.label_value(v) for v in (5.0, 9.0, 12.0, 18.0, 24.0, 60.0)] == [
        "small", "medium", "medium", "large", "very_large", "very_large"]
    assert GeometryClasses.from_dict(c.to_dict()) == c and c.name == "area 9/16/24 m²"
    assert "medium < 16 m² <= large < 24 m² <= very_large" in c.describe()
    with pytest.raises(ValueError, match="0 < t1 < t2"):
        GeometryClasses("size", "area", (9.0, 24.0, 16.0))
    with pytest.raises(ValueError, match="names"):
        GeometryClasses("shape", "ratio", (0.3, 0.5, 0.7))          # no default names for 4 shapes
    with pytest.raises(ValueError, match="3 distinct names"):
        GeometryClasses("size", "area", (9.0, 16.0), ("a", "b"))
    assert any(len(c.thresholds) == 3 for c in candidate_classes("size"))
    assert all(len(c.thresholds) == 2 for c in candidate_classes("shape"))


def test_a_fourth_size_class_is_chosen_only_when_it_predicts_the_category_better():
    # bathrooms 4-6 m², one-person offices 11-13, two-person offices 18-20, corridors 40-60: three
    # classes cannot keep all four apart, four can (held out on every map)
    four = {"bath": [4.0, 5.0, 6.0], "single": [11.0, 12.0, 13.0], "double": [18.0, 19.0, 20.0],
            "hall": [40.0, 60.0]}
    cats = list(four)
    best, scores = select_geometry_classes(_area_maps(four), "size", None, cats)
    assert len(best.thresholds) == 3 and best.feature == "area"
    assert 6.0 < best.thresholds[0] <= 11.0 and 13.0 < best.thresholds[1] <= 18.0 and 20.0 < best.thresholds[2] <= 40.0
    table, counts = geometry_table(_area_maps(four), best, None, cats)
    assert table.shape == (4, 4) and np.allclose(table.sum(axis=1), 1)
    assert counts.sum(axis=0).tolist() == [9, 9, 9, 6]
    # three categories that three classes separate: the tie keeps three classes
    three = {"bath": [4.0, 5.0, 6.0], "single": [11.0, 12.0, 13.0], "hall": [40.0, 60.0]}
    best3, _ = select_geometry_classes(_area_maps(three), "size", None, list(three))
    assert len(best3.thresholds) == 2


# ------------------------------------------------------------------ equivalent-rectangle ratio
def _u_corridor(length: float = 10.0, depth: float = 8.0, width: float = 2.0) -> np.ndarray:
    """A U-shaped corridor ``width`` m wide: a ``length`` m base and two ``depth`` m arms."""
    return np.array([[0, 0], [length, 0], [length, depth], [length - width, depth], [length - width, width],
                     [width, width], [width, depth], [0, depth]], dtype=float)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.5, 12.0), st.floats(0.5, 12.0), st.floats(0.0, 3.1))
def test_equivalent_ratio_is_the_rectangle_ratio_on_rectangles(w, h, angle):
    poly = _rect(w, h, angle)
    eq = GeometryClasses("shape", "equivalent_ratio", (0.4, 0.8))
    assert eq.value(poly) == pytest.approx(min(w, h) / max(w, h), rel=1e-6, abs=1e-9)
    assert eq.label(poly) == GeometryClasses("shape", "ratio", (0.4, 0.8)).label(poly)


def test_equivalent_ratio_calls_a_u_shaped_corridor_elongated():
    poly = _u_corridor()  # 44 m² of corridor in a 10 x 8 m box
    assert PAPER_CLASSES["shape"].label(poly) == "square"  # the minimum-area rectangle: 0.8
    eq = GeometryClasses("shape", "equivalent_ratio", (0.4, 0.8))
    # area 44, perimeter 48: sides 22 and 2 -- the corridor's width over its length
    assert eq.value(poly) == pytest.approx(2.0 / 22.0)
    assert eq.label(poly) == "elongated"
    assert "equivalent ratio" in eq.describe() and eq.name.startswith("equivalent_ratio ")


def test_candidates_hold_the_ratio_families_asked_for_in_order():
    assert {c.feature for c in candidate_classes("shape")[1:]} == {"ratio"}  # the default
    feats = [c.feature for c in candidate_classes("shape", shape_features=("ratio", "equivalent_ratio"))[1:]]
    assert set(feats) == {"ratio", "equivalent_ratio"}
    assert feats.index("equivalent_ratio") > max(i for i, f in enumerate(feats) if f == "ratio")
    with pytest.raises(ValueError, match="shape_features"):
        candidate_classes("shape", shape_features=("area",))


def test_selection_takes_the_equivalent_ratio_when_it_predicts_the_category_better():
    # hallways are U-shaped with the same minimum-area rectangles (ratios 0.8-0.9) as the rooms
    maps = []
    for k in range(3):
        rooms = {f"h{i}": AnnotatedRoom(f"h{i}", "h", _u_corridor(10.0, 8.0 + 0.5 * i)) for i in range(3)}
        rooms.update({f"r{i}": AnnotatedRoom(f"r{i}", "r", _rect(10.0, 8.0 + 0.5 * i)) for i in range(3)})
        maps.append(AnnotatedMap(f"m{k}", rooms))
    both = candidate_classes("shape", shape_features=("ratio", "equivalent_ratio"))
    best, scores = select_geometry_classes(maps, "shape", None, ["h", "r"], candidates=both)
    assert best.feature == "equivalent_ratio"
    assert select_geometry_classes(maps, "shape", None, ["h", "r"])[0].feature == "ratio"  # not offered by default
    assert max(v for n, v in scores.items() if n.startswith("equivalent_ratio")) > max(
        v for n, v in scores.items() if not n.startswith("equivalent_ratio"))
