"""Learned size classes (semgraph.properties.laser_size) and no-return gap filling of laser features."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.properties.laser_features import fill_short_gaps, scan_features
from semgraph.properties.laser_size import SizeClasses, natural_breaks
from semgraph.properties.room_geometry import RoomGeometryError


def _brute_breaks(x, k=3):
    x = np.sort(x)
    best, arg = np.inf, None
    for cut in itertools.combinations(range(1, len(x)), k - 1):
        parts = np.split(x, cut)
        v = sum(((p - p.mean()) ** 2).sum() for p in parts)
        if v < best - 1e-12:
            best, arg = v, list(cut)
    return arg, best


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.5, 200.0), min_size=3, max_size=9))
def test_natural_breaks_match_brute_force(vals):
    x = np.log(np.array(vals))
    cut = natural_breaks(x, 3)
    parts = np.split(np.sort(x), cut)
    got = sum(((p - p.mean()) ** 2).sum() for p in parts)
    _, best = _brute_breaks(x, 3)
    assert got == pytest.approx(best, abs=1e-9)


def test_size_classes_fall_in_the_gaps():
    areas = [3, 4, 4.5, 6.8, 11.5, 12, 15, 18, 20, 27, 30, 38]
    sc = SizeClasses.learn(areas)
    assert 6.8 < sc.thresholds[0] < 11.5 and 20 < sc.thresholds[1] < 27
    assert sc.thresholds[0] == pytest.approx(np.sqrt(6.8 * 11.5))
    assert list(sc.labels([2, 12, 100])) == ["small", "medium", "large"]
    with pytest.raises(RoomGeometryError, match="positive"):
        sc.label(0)
    with pytest.raises(RoomGeometryError, match="at least 3"):
        SizeClasses.learn([1, 2])


def _loop_fill(r, valid, max_gap):
    """Reference: walk each scan's runs of invalid beams cyclically."""
    out = r.copy()
    m = r.shape[1]
    for s in range(r.shape[0]):
        v = valid[s]
        for i in range(m):
            if v[i]:
                continue
            p = next(d for d in range(1, m + 1) if v[(i - d) % m])
            q = next(d for d in range(1, m + 1) if v[(i + d) % m])
            if p + q - 1 <= max_gap:
                a, b = r[s, (i - p) % m], r[s, (i + q) % m]
                out[s, i] = a + p / (p + q) * (b - a)
    return out


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(0, 5))
def test_fill_short_gaps_matches_a_loop(seed, max_gap):
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.5, 9.0, size=(3, 24))
    valid = rng.random((3, 24)) > 0.35
    valid[:, rng.integers(24)] = True
    r = np.where(valid, r, 10.0)
    np.testing.assert_allclose(fill_short_gaps(r, valid, max_gap), _loop_fill(r, valid, max_gap))


def test_gap_filling_removes_isolated_max_range_beams_from_the_area():
    a = np.linspace(-np.pi, np.pi, 180, endpoint=False)
    room = np.full(180, 2.0)
    holed = room.copy()
    holed[[10, 11, 50, 90, 91, 92]] = 10.0  # drop-outs / glass: no return
    i_area = 0
    f0 = scan_features(np.stack([room, holed]), a, 10.0, fill_gaps_deg=0.0)
    f8 = scan_features(np.stack([room, holed]), a, 10.0, fill_gaps_deg=8.0)
    from semgraph.properties.laser_features import FEATURE_NAMES

    i_area = FEATURE_NAMES.index("area")
    i_nr = FEATURE_NAMES.index("frac_no_return")
    assert f0[1, i_area] > 1.2 * f0[0, i_area]
    assert f8[1, i_area] == pytest.approx(f8[0, i_area], rel=1e-6)
    assert f8[1, i_nr] == pytest.approx(6 / 180)  # still counted


def test_protocol_size_table_is_recounted_with_the_learned_classes():
    from semgraph.evaluation.protocol.models import _with_geometry_tables
    from semgraph.ontology import load_ontology
    from semgraph.ontology.geometry_classes import PAPER_CLASSES, SIZE_NAMES, GeometryClasses
    from semgraph.ontology.learning import AnnotatedMap, AnnotatedRoom

    def box(w, h):
        return np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=float)

    rooms = {"1-BA-1": AnnotatedRoom("1-BA-1", "BA", box(2, 2)), "1-1PO-1": AnnotatedRoom("1-1PO-1", "1PO", box(2.4, 5)),
             "1-1PO-2": AnnotatedRoom("1-1PO-2", "1PO", box(2.5, 5.1)), "1-KT-1": AnnotatedRoom("1-KT-1", "KT", box(5, 6)),
             "1-PT-1": AnnotatedRoom("1-PT-1", "PT", box(4, 4))}
    sc = SizeClasses((9.0, 22.0))
    classes = {"shape": PAPER_CLASSES["shape"], "size": GeometryClasses("size", "area", sc.thresholds, SIZE_NAMES)}
    onto = _with_geometry_tables(load_ontology("office"), [AnnotatedMap("m", rooms)], classes)
    vals = onto.property_values("size")
    row = onto.property_table("size")[onto.category_index("single_office")]
    # two single offices of 12 / 12.75 m²: both medium, (2 + 1) / (2 + 3)
    assert row[vals.index("medium")] == pytest.approx(3 / 5, abs=1e-5)
    assert onto.property_table("size")[onto.category_index("kitchen")][vals.index("large")] == pytest.approx(2 / 4, abs=1e-5)
    assert "9 m²" in onto.properties["size"].description


def test_four_size_classes_give_a_four_valued_ontology_and_size_model():
    from semgraph.evaluation.protocol.models import _with_geometry_tables
    from semgraph.ontology import load_ontology
    from semgraph.ontology.geometry_classes import PAPER_CLASSES, GeometryClasses
    from semgraph.ontology.learning import AnnotatedMap, AnnotatedRoom
    from semgraph.properties import SizeModel
    from semgraph.properties.laser_features import FEATURE_NAMES

    def box(w, h):
        return np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=float)

    rooms = {"1-BA-1": AnnotatedRoom("1-BA-1", "BA", box(2, 2)), "1-1PO-1": AnnotatedRoom("1-1PO-1", "1PO", box(2.4, 5)),
             "1-2PO-1": AnnotatedRoom("1-2PO-1", "2PO", box(3.8, 5)), "1-KT-1": AnnotatedRoom("1-KT-1", "KT", box(5, 6))}
    classes = {"shape": PAPER_CLASSES["shape"], "size": GeometryClasses("size", "area", (9.0, 16.0, 24.0))}
    onto = _with_geometry_tables(load_ontology("office"), [AnnotatedMap("m", rooms)], classes)
    assert onto.property_values("size") == ["small", "medium", "large", "very_large"]
    table = onto.property_table("size")
    assert table[onto.category_index("double_office")][2] == pytest.approx(2 / 5, abs=1e-5)   # 19 m²: large
    assert table[onto.category_index("single_office")][1] == pytest.approx(2 / 5, abs=1e-5)   # 12 m²: medium
    assert table[onto.category_index("kitchen")][3] == pytest.approx(2 / 5, abs=1e-5)         # 30 m²: very large
    # the laser size model takes the four labels and keeps their order
    rng = np.random.default_rng(0)
    X = rng.normal(size=(80, len(FEATURE_NAMES)))
    y = np.array(["small", "medium", "large", "very_large"])[np.argmax(X[:, :4], axis=1)]
    model = SizeModel(cv=2).fit(X, y)
    assert list(model.classes_) == ["small", "medium", "large", "very_large"]
    # a three-class table under other names is a mix-up, not another number of classes
    wrong = {"shape": PAPER_CLASSES["shape"], "size": GeometryClasses("size", "area", (9.0, 16.0), ("s", "m", "l"))}
    from semgraph.evaluation.protocol.settings import ProtocolError
    with pytest.raises(ProtocolError, match="values"):
        _with_geometry_tables(load_ontology("office"), [AnnotatedMap("m", rooms)], wrong)
