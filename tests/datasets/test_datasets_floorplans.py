"""Tests of the floor-plan XML loader (semgraph.datasets.floorplans)."""

from __future__ import annotations

import collections

import networkx as nx
import numpy as np
import pytest

from semgraph.datasets import DatasetFormatError
from semgraph.datasets import floorplans as fp


def _space(sid, kind, label, poly, portals=(), feats=""):
    pts = "".join(f'<point x="{x}" y="{y}"/>' for x, y in poly)
    cx, cy = np.mean(poly, axis=0)
    segs = "".join(
        f'<linesegment id="{sid}-p{k}"><point x="{a[0]}" y="{a[1]}"/><point x="{b[0]}" y="{b[1]}"/>'
        f"<class>PORTAL</class></linesegment>"
        for k, (a, b, _t) in enumerate(portals)
    )
    ports = "".join(
        f"<portal><linesegment>{sid}-p{k}</linesegment><target><id>{sid}</id><id>{t}</id></target></portal>"
        for k, (_a, _b, t) in enumerate(portals)
    )
    return (
        f'<space id="{sid}"><labels><type>{kind}</type><label>{label}</label></labels>'
        f'<centroid><point x="{cx}" y="{cy}"/></centroid><bounding_polygon>{pts}</bounding_polygon>'
        f"<space_representation>{segs}</space_representation><portals>{ports}</portals>{feats}</space>"
    )


def _plan(spaces, scale=("20", "100", "cm")):
    px, real, unit = scale
    return (
        '<?xml version="1.0"?><building id="b1"><name>/x/y/Tiny plan</name>'
        f"<scale><represented_distance><value>{px}</value><um>pixel</um></represented_distance>"
        f"<real_distance><value>{real}</value><um>{unit}</um></real_distance></scale>"
        "<building_type><main_type>OFFICE</main_type></building_type>"
        f"<floor><spaces>{''.join(spaces)}</spaces>"
        "<groups><group_features id='g'><name>office</name><type>functional_area</type><space>o1</space>"
        "<space>o2</space></group_features></groups></floor></building>"
    )


@pytest.fixture
def tiny_xml(tmp_path):
    # 20 px = 1 m.  corridor 0..200 x 0..40 px (10 m x 2 m); two offices above it, each with one door;
    # office o1 has a second door to the corridor.
    corridor = [(0, 0), (200, 0), (200, 40), (0, 40), (0, 0)]
    o1 = [(0, 40), (80, 40), (80, 100), (0, 100)]
    o2 = [(80, 40), (160, 40), (160, 100), (80, 100)]
    spaces = [
        _space("c", "C", "CORRIDOR", corridor, [((10, 40), (30, 40), "o1"), ((50, 40), (70, 40), "o1"),
                                                 ((90, 40), (110, 40), "o2")]),
        _space("o1", "R", "OFFICE", o1, [((10, 40), (30, 40), "c"), ((50, 40), (70, 40), "c")],
               feats='<features><area value="4800"/><circularity value="0.7"/><note>abc</note></features>'),
        _space("o2", "R", "SHARED OFFICE", o2, [((90, 40), (110, 40), "c")]),
    ]
    p = tmp_path / "tiny.xml"
    p.write_text(_plan(spaces))
    return p


def test_tiny_plan(tiny_xml):
    plan = fp.load_floorplan(tiny_xml)
    assert plan.scale == pytest.approx(0.05)
    assert plan.building_type == "OFFICE" and plan.name == "Tiny plan" and plan.id == "b1"
    assert list(plan.spaces) == ["c", "o1", "o2"]
    assert plan.labels == ["CORRIDOR", "OFFICE", "SHARED OFFICE"]
    c = plan.spaces["c"]
    assert c.kind == "C" and c.polygon.shape == (4, 2)  # closing vertex dropped
    assert c.area == pytest.approx(10.0 * 2.0)
    assert c.bbox == pytest.approx((0.0, 0.0, 10.0, 2.0))
    np.testing.assert_allclose(plan.spaces["o1"].centroid, [2.0, 3.5])
    assert plan.spaces["o1"].features == {"area": 4800.0, "circularity": 0.7}
    assert len(plan.portals) == 3
    g = plan.graph
    assert set(g.nodes) == {"c", "o1", "o2"}
    assert g.edges["c", "o1"]["n_portals"] == 2 and g.edges["c", "o2"]["n_portals"] == 1
    assert not g.has_edge("o1", "o2")
    assert g.nodes["o2"]["label"] == "SHARED OFFICE" and g.nodes["o1"]["area"] == pytest.approx(12.0)
    seg = [p for p in plan.portals if p.b == "o2"][0].segment
    np.testing.assert_allclose(seg, [[4.5, 2.0], [5.5, 2.0]])
    assert plan.groups == [("office", "functional_area", ["o1", "o2"])]
    assert plan.room_graph() is g


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda s: s.replace('<id>o2</id>', '<id>zz</id>', 1), "portal target zz is not a space"),
        (lambda s: s.replace("<label>OFFICE</label>", "<label></label>", 1), "space o1: missing <labels/label>"),
        (lambda s: s.replace('<point x="80" y="100"/>', '<point x="8a" y="100"/>', 1), "is not a number"),
        (lambda s: s.replace("<um>cm</um>", "<um>furlong</um>"), "unknown real-distance unit"),
        (lambda s: s.replace("<scale>", "<scalx>").replace("</scale>", "</scalx>"), "missing <scale>"),
        (lambda s: s.replace('<space id="o2">', '<space id="o1">'), "space o1: duplicate id"),
        (lambda s: s.replace("</building>", ""), "invalid XML"),
    ],
)
def test_malformed(tiny_xml, mutate, message):
    tiny_xml.write_text(mutate(tiny_xml.read_text()))
    with pytest.raises(DatasetFormatError, match=message) as info:
        fp.load_floorplan(tiny_xml)
    assert "tiny.xml" in str(info.value)


def test_missing_file_and_bad_type(tmp_path):
    with pytest.raises(FileNotFoundError):
        fp.load_floorplan(tmp_path / "none.xml")
    with pytest.raises(ValueError, match="SCHOOL or OFFICE"):
        fp.list_floorplans("HOSPITAL")


@pytest.mark.realdata
@pytest.mark.parametrize("btype, n_files, n_spaces, n_labels", [("SCHOOL", 40, 1336, 23), ("OFFICE", 15, 641, 25)])
def test_real_floorplans_all_parse(data_path, btype, n_files, n_spaces, n_labels):
    data_path("floorplans", btype)
    plans = fp.load_floorplans(btype)
    assert len(plans) == n_files
    assert sum(len(p.spaces) for p in plans) == n_spaces
    labels = collections.Counter(lab for p in plans for lab in p.labels)
    assert len(labels) == n_labels
    assert all(p.building_type == btype for p in plans)
    in_biggest = 0
    for p in plans:
        assert 0.001 < p.scale < 1.0  # metres per pixel
        g = p.graph
        assert g.number_of_nodes() == len(p.spaces) and g.number_of_edges() > 0
        in_biggest += len(max(nx.connected_components(g), key=len))
        areas = np.array([s.area for s in p.spaces.values() if not s.degenerate])
        assert np.median(areas) > 2.0 and np.median(areas) < 500.0  # m², plausible rooms
    # portals connect buildings: > 95 % of all spaces lie in their building's largest connected component
    # (one office plan, PineCondos, is two unconnected halves)
    assert in_biggest > 0.95 * n_spaces
    if btype == "OFFICE":
        assert labels["OFFICE"] == 146 and labels["CORRIDOR"] == 95
    else:
        assert labels["CLASSROOM"] == 329
        # the pixel -> metre scale gives classroom areas of a plausible size (median ~ 67 m²)
        areas = [s.area for p in plans for s in p.spaces.values() if s.label == "CLASSROOM" and not s.degenerate]
        assert 40.0 < float(np.median(areas)) < 120.0
