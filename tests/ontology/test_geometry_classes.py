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
