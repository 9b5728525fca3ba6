"""Tests of the COLD loaders (semgraph.datasets.cold): synthetic files for parsing / errors, and the real
data for counts and the coordinate frames."""

from __future__ import annotations

import json

import numpy as np
import pytest

from semgraph.datasets import DatasetFormatError, cold


def _node_line(nid, x, y, code="CR", placeholder=0, neighbours=()):
    triples = list(neighbours)
    used = {v for _n, _w, v in triples}
    free = [v for v in range(8) if v not in used]
    triples += [(-1, -1.0, v) for v in free[: 8 - len(triples)]]
    fields = [nid, placeholder, x, y, x + 0.01, y - 0.01, x, y, code, 1205846275.5]
    for n, w, v in triples:
        fields += [n, w, v]
    return " ".join(str(f) for f in fields)


def _write_seq(tmp_path, lines, rooms):
    d = tmp_path / "Stockholm" / "floor9_test"
    d.mkdir(parents=True)
    (d / "nodes.dat").write_text("\n".join(lines) + "\n")
    (d / "rooms.dat").write_text("\n".join(f"{n} {r}" for n, r in rooms.items()) + "\n")
    return d


@pytest.fixture
def tiny_seq(tmp_path):
    # corridor (0,1) -- doorway (2) -- office (3,4); corridor -- doorway(5) -- doorway(6) -- kitchen(7)
    lines = [
        _node_line(0, 0.0, 0.0, "CR", neighbours=[(1, 0.5, 0), (5, 0.4, 2)]),
        _node_line(1, 1.0, 0.0, "CR", neighbours=[(0, 0.5, 4), (2, 0.3, 0)]),
        _node_line(2, 2.0, 0.0, "DW", neighbours=[(1, 0.3, 4), (3, 0.3, 0)]),
        _node_line(3, 3.0, 0.0, "1PO", neighbours=[(2, 0.3, 4), (4, 0.6, 0)]),
        _node_line(4, 4.0, 0.0, "1PO", placeholder=1, neighbours=[(3, 0.6, 4)]),
        _node_line(5, 0.0, 1.0, "DW", neighbours=[(0, 0.4, 6), (6, 0.2, 2)]),
        _node_line(6, 0.0, 2.0, "DW", neighbours=[(5, 0.2, 6), (7, 0.2, 2)]),
        # one-sided edge 7 -> 0 is not listed by node 0's reverse... (0 lists 1 and 5 only)
        _node_line(7, 0.0, 3.0, "KT", neighbours=[(6, 0.2, 6), (0, 0.9, 5)]),
    ]
    rooms = {0: "9-CR-1", 1: "9-CR-1", 2: "9-DW-1", 3: "9-1PO-1", 4: "9-1PO-1", 5: "9-DW-2", 6: "9-DW-3", 7: "9-KT-1"}
    return _write_seq(tmp_path, lines, rooms)


def test_parse_room_id():
    r = cold.parse_room_id("4-CR-1")
    assert (r.floor, r.category, r.index) == (4, "CR", 1)
    assert str(cold.parse_room_id("6-2PO-3")) == "6-2PO-3"
    with pytest.raises(ValueError, match="malformed COLD room id"):
        cold.parse_room_id("kitchen")


def test_groundtruth_key():
    assert cold.groundtruth_key("Stockholm", 4) == "floor4"
    assert cold.groundtruth_key("stockholm", "floor6_base_cloudy_a1") == "floor6"
    assert cold.groundtruth_key("Saarbrucken", "seq3_sunny2") == "seq3"
    assert cold.groundtruth_key("Saarbrücken", "2") == "seq2"
    with pytest.raises(ValueError):
        cold.groundtruth_key("Stockholm", "kitchen")
    with pytest.raises(ValueError, match="unknown COLD building"):
        cold.groundtruth_key("Freiburgg", 1)


def test_load_tiny_topomap(tiny_seq):
    m = cold.load_topomap(tiny_seq)
    assert m.building == "Stockholm" and m.sequence == "floor9_test"
    assert len(m.nodes) == 8
    n3 = m.nodes[3]
    assert n3.category == "1PO" and not n3.is_placeholder and n3.xy == (3.0, 0.0)
    assert n3.pose_x == pytest.approx(3.01) and n3.pose_y == pytest.approx(-0.01)
    assert (2, 0.3, 4) in n3.neighbours
    assert m.nodes[4].is_placeholder
    assert m.n_one_sided_edges == 1  # 7 -> 0
    g = m.graph
    assert g.number_of_nodes() == 8 and g.has_edge(0, 7) and g.has_edge(7, 0)
    assert g.number_of_edges() == 8
    assert g.edges[0, 1]["weight"] == pytest.approx(0.5)
    assert m.rooms()["9-1PO-1"] == {3, 4}
    assert m.rooms(include_placeholders=False)["9-1PO-1"] == {3}
    assert m.room_category("9-KT-1") == "KT" and m.room_floor("9-KT-1") == 9
    assert m.positions().shape == (8, 2) and m.positions(False).shape == (7, 2)

    rg = m.room_graph()
    assert set(rg.nodes) == {"9-CR-1", "9-DW-1", "9-1PO-1", "9-DW-2", "9-DW-3", "9-KT-1"}
    assert set(map(frozenset, rg.edges)) == {
        frozenset(e)
        for e in [("9-CR-1", "9-DW-1"), ("9-DW-1", "9-1PO-1"), ("9-CR-1", "9-DW-2"), ("9-DW-2", "9-DW-3"),
                  ("9-DW-3", "9-KT-1"), ("9-CR-1", "9-KT-1")]
    }
    assert rg.nodes["9-1PO-1"]["category"] == "1PO"

    merged = m.room_graph(merge_doorways=True)
    assert set(merged.nodes) == {"9-CR-1", "9-1PO-1", "9-KT-1"}
    assert merged.has_edge("9-CR-1", "9-1PO-1") and merged.edges["9-CR-1", "9-1PO-1"]["via"] == {"9-DW-1"}
    # the kitchen is linked both directly (one-sided edge 7-0) and through the doorway chain DW-2, DW-3
    assert merged.edges["9-CR-1", "9-KT-1"]["via"] == {"9-DW-2", "9-DW-3"}
    assert merged.edges["9-CR-1", "9-KT-1"]["n_edges"] == 1
    assert not merged.has_edge("9-1PO-1", "9-KT-1")


@pytest.mark.parametrize(
    "bad, message",
    [
        ("0 0 1.0 2.0", "expected 34 fields, got 4"),
        (_node_line(0, 0.0, 0.0).replace("CR 1205846275.5", "CR notanumber"), "cannot parse number"),
        (_node_line(0, 0.0, 0.0, placeholder=3), "placeholder flag must be 0 or 1"),
        (_node_line(0, 0.0, 0.0, neighbours=[(1, 0.2, 9)]), "view index 9 outside 0..7"),
    ],
)
def test_malformed_nodes_line(tmp_path, bad, message):
    d = _write_seq(tmp_path, [_node_line(1, 1.0, 0.0), bad], {0: "9-CR-1", 1: "9-CR-1"})
    with pytest.raises(DatasetFormatError, match=message) as info:
        cold.load_topomap(d)
    assert info.value.line == 2 and info.value.path.name == "nodes.dat"
    assert "nodes.dat:2:" in str(info.value)


def test_malformed_rooms(tmp_path):
    d = _write_seq(tmp_path, [_node_line(0, 0.0, 0.0), _node_line(1, 1.0, 0.0)], {0: "9-CR-1", 1: "bogus"})
    with pytest.raises(DatasetFormatError, match=r"rooms.dat:2: malformed COLD room id"):
        cold.load_topomap(d)
    (d / "rooms.dat").write_text("0 9-CR-1\n")
    with pytest.raises(DatasetFormatError, match="1 nodes of nodes.dat have no room"):
        cold.load_topomap(d)
    (d / "rooms.dat").write_text("0 9-CR-1\n1 9-CR-1\n5 9-CR-1\n")
    with pytest.raises(DatasetFormatError, match=r"rooms.dat:3: node 5 is not in nodes.dat"):
        cold.load_topomap(d)


def test_unknown_neighbour_and_missing_files(tmp_path):
    d = _write_seq(tmp_path, [_node_line(0, 0.0, 0.0, neighbours=[(42, 0.3, 1)])], {0: "9-CR-1"})
    with pytest.raises(DatasetFormatError, match="neighbour 42"):
        cold.load_topomap(d)
    (d / "rooms.dat").unlink()
    with pytest.raises(FileNotFoundError, match="rooms.dat"):
        cold.load_topomap(d)
    with pytest.raises(FileNotFoundError):
        cold.load_topomap(tmp_path / "nowhere")


def test_assemble_outline_orders_and_reverses():
    square = [[[0, 0, 0], [2, 0, 0]], [[2, 1, 0], [0, 1, 0]], [[2, 0, 0], [2, 1, 0]], [[0, 0.98, 0], [0, 0.02, 0]]]
    poly = cold.assemble_outline(square)
    assert poly.shape == (4, 2)
    np.testing.assert_allclose(poly, [[0, 0], [2, 0], [2, 1], [0, 0.98]])  # start points, in chain order
    shuffled_reversed = [[[2, 0, 0], [0, 0, 0]], [[0, 1, 0], [2, 1, 0]], [[2, 0, 0], [2, 1, 0]], [[0, 0, 0], [0, 1, 0]]]
    p2 = cold.assemble_outline(shuffled_reversed)
    assert len(p2) == 4
    room = cold.ColdRoom("9-KT-1", poly, "KT", 9)
    assert room.area == pytest.approx(2.0 - 0.5 * 2 * 0.02)
    assert room.contains([[1, 0.5], [3, 0.5]]).tolist() == [True, False]
    with pytest.raises(ValueError, match="at least 3 segments"):
        cold.assemble_outline(square[:2])
    with pytest.raises(ValueError, match="do not form a chain"):
        cold.assemble_outline(square[:3] + [[[50, 50, 0], [60, 60, 0]]])


def test_groundtruth_pixel_frame_synthetic():
    img = np.full((10, 20), 205, np.uint8)
    img[0, 0] = 254  # top-left pixel = smallest x, largest y
    gt = cold.ColdGroundTruth("Stockholm", "floor9", None, img, 0.5, (-1.0, -2.0, 0.0), {})
    rows, cols = gt.world_to_pixel([[-1.0 + 0.25, -2.0 + 10 * 0.5 - 0.25]])
    assert (rows[0], cols[0]) == (0, 0)
    rows, cols = gt.world_to_pixel([[-0.9, -1.9]])  # lower-left pixel
    assert (rows[0], cols[0]) == (9, 0)
    np.testing.assert_allclose(gt.pixel_to_world([0], [0]), [[-0.75, 2.75]])
    assert gt.is_free([[-0.75, 2.75], [0.0, 0.0], [100, 100]]).tolist() == [True, False, False]
    assert gt.free_mask().sum() == 1 and gt.occupied_mask().sum() == 0


def test_labels_json_errors(tmp_path, monkeypatch):
    root = tmp_path / "data"
    d = root / "cold" / "cold-groundtruth" / "Stockholm" / "groundtruth" / "floor9"
    d.mkdir(parents=True)
    (d / "map.yaml").write_text("image: map.pgm\nresolution: 0.5\norigin: [-1.0, -2.0, 0.0]\n")
    (d / "labels.json").write_text(json.dumps({"rooms": {"9-CR-1": {"outline": [[[0, 0, 0], [1, 0, 0]]]}}}))
    monkeypatch.setenv("SEMGRAPH_DATA", str(root))
    with pytest.raises(DatasetFormatError, match=r"labels.json: rooms.9-CR-1: a polygon needs at least 3"):
        cold.load_groundtruth("Stockholm", 9, load_image=False)
    (d / "labels.json").write_text('{"rooms": {')
    with pytest.raises(DatasetFormatError, match=r"labels.json:1: invalid JSON"):
        cold.load_groundtruth("Stockholm", 9, load_image=False)
    sq = [[[0, 0, 0], [2, 0, 0]], [[2, 0, 0], [2, 1, 0]], [[2, 1, 0], [0, 1, 0]], [[0, 1, 0], [0, 0, 0]]]
    (d / "labels.json").write_text(json.dumps({"rooms": {"9-CR-1": {"outline": sq}}}))
    gt = cold.load_groundtruth("Stockholm", "floor9_x", load_image=False)
    assert gt.rooms["9-CR-1"].category == "CR" and gt.resolution == 0.5 and gt.origin == (-1.0, -2.0, 0.0)
    assert gt.room_at([[1, 0.5], [5, 5]]) == ["9-CR-1", None]
    with pytest.raises(FileNotFoundError, match="map.png"):
        cold.load_groundtruth("Stockholm", 9)
    (d / "map.yaml").write_text("resolution: 0.5\n")
    with pytest.raises(DatasetFormatError, match="map.yaml: missing key 'origin'"):
        cold.load_groundtruth("Stockholm", 9, load_image=False)


# ---------------------------------------------------------------------------------------------- real data


@pytest.mark.realdata
def test_real_sequences_counts(data_path):
    data_path("cold", "cold-topomaps")
    stock = cold.list_sequences("Stockholm")
    saar = cold.list_sequences("Saarbrucken")
    assert len(stock) == 42 and len(saar) == 32
    n_nodes = n_ph = n_rooms = n_dw = 0
    codes = set()
    for b, seqs in (("Stockholm", stock),):
        for s in seqs:
            m = cold.load_topomap(b, s)
            n_nodes += len(m.nodes)
            n_ph += sum(n.is_placeholder for n in m.nodes.values())
            rooms = m.rooms()
            n_rooms += len(rooms)
            n_dw += sum(m.room_category(r) == "DW" for r in rooms)
            codes |= {n.category for n in m.nodes.values()}
    # counts documented in shared/data/README.md
    assert (n_nodes, n_ph, n_rooms, n_dw) == (5966, 1299, 916, 425)
    assert len(codes) == 17
    saar_nodes = sum(len(cold.load_topomap("Saarbrucken", s).nodes) for s in saar)
    assert saar_nodes == 3104


@pytest.mark.realdata
def test_real_groundtruth_room_counts(data_path):
    data_path("cold", "cold-groundtruth")
    counts = {k: len(cold.load_groundtruth("Stockholm", k, load_image=False).rooms) for k in (4, 5, 6, 7)}
    assert counts == {4: 18, 5: 20, 6: 28, 7: 27}
    counts = {k: len(cold.load_groundtruth("Saarbrucken", k, load_image=False).rooms) for k in (1, 2, 3, 4)}
    assert counts == {1: 7, 2: 15, 3: 8, 4: 10}
    assert cold.list_groundtruth("Stockholm") == ["floor4", "floor5", "floor6", "floor7"]


@pytest.mark.realdata
@pytest.mark.parametrize("building", ["Stockholm", "Saarbrucken"])
def test_real_frames_agree(data_path, building):
    """nodes.dat x, y, the labels.json polygons and map.yaml/map.png share one metric map frame.

    For every sequence, > 90 % of the non-placeholder nodes lie inside the polygon of their room (rooms.dat)
    and > 95 % on free pixels of map.png with row 0 = largest y; reading the image the other way up (row 0 =
    smallest y) must be clearly worse, which pins the vertical flip."""
    data_path("cold", "cold-groundtruth")
    gts = {k: cold.load_groundtruth(building, k) for k in cold.list_groundtruth(building)}
    worst_inside, worst_free, flipped_free = 1.0, 1.0, []
    for seq in cold.list_sequences(building):
        m = cold.load_topomap(building, seq)
        gt = gts[cold.groundtruth_key(building, seq)]
        ids = m.node_ids(include_placeholders=False)
        xy = m.positions(include_placeholders=False)
        inside = [
            gt.rooms[m.node_room[i]].contains(p[None])[0] if m.node_room[i] in gt.rooms else False
            for i, p in zip(ids, xy)
        ]
        worst_inside = min(worst_inside, float(np.mean(inside)))
        worst_free = min(worst_free, float(gt.is_free(xy).mean()))
        rows, cols = gt.world_to_pixel(xy)
        up = (gt.shape[0] - 1) - rows
        flipped_free.append(float((gt.map_image[up, cols] == 254).mean()))
    assert worst_inside > 0.9, worst_inside
    assert worst_free > 0.95, worst_free
    assert np.mean(flipped_free) < 0.85


@pytest.mark.realdata
def test_real_categories(data_path):
    data_path("cold", "categories")
    full = cold.load_categories("full")
    assert full.n_classes == 11 and full.class_codes[:3] == ["DW", "CR", "1PO"]
    assert full.index("PRO") == full.index("2PO") == 3
    assert full.name_of("KT") == "kitchen" and full.name_of(7) == "kitchen"
    assert full.code_to_index["OC"] == -1
    ten = cold.load_categories("ten_stockholm")
    assert ten.extra["regular_swaps"][0] == ["LAB", "KT"]
    with pytest.raises(KeyError, match="not in COLD table 'full'"):
        full.index("XX")
    # every node code of the topological maps has a class in the full table
    m = cold.load_topomap("Stockholm", "floor7_cloudy_a1")
    assert all(n.category in full.code_to_index for n in m.nodes.values())


def test_categories_errors(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("{'FW': {'CR': 0, 'KT': 1}, 'BW': {0: 'CR'}}")
    with pytest.raises(DatasetFormatError, match="FW maps 'KT' to 1, which BW does not name"):
        cold.load_categories(p)
    p.write_text("{'FW': {'CR': 0,\n 'KT': [}")
    with pytest.raises(DatasetFormatError, match=r"bad.yaml:\d+: invalid YAML"):
        cold.load_categories(p)


def test_topo_map_yaml_safe_constructors(tmp_path):
    p = tmp_path / "topo_map.yaml"
    p.write_text(
        "id: 0\nnodes:\n- anchor_pose: !!python/object/new:geometry_msgs.msg._Pose2D.Pose2D\n"
        "    state: [1.0, 2.0, 0.0]\n  edges:\n  - !!python/tuple [3, 0.5]\n  id: 7\n  placeholder: 1\n"
        "  pose: !!python/object/new:geometry_msgs.msg._Pose2D.Pose2D\n    state: [1.1, 2.1, 0.0]\n  views: []\n"
    )
    nodes = cold.load_topo_map_yaml(p)
    assert nodes[7]["pose"] == (1.1, 2.1, 0.0) and nodes[7]["anchor"] == (1.0, 2.0, 0.0)
    assert nodes[7]["edges"] == [(3, 0.5)] and nodes[7]["placeholder"] is True
    # any other python tag is refused (no unsafe loading)
    p.write_text("nodes: !!python/object/apply:os.system ['echo hi']\n")
    with pytest.raises(DatasetFormatError, match="invalid topo_map YAML"):
        cold.load_topo_map_yaml(p)


@pytest.mark.realdata
def test_real_topo_map_yaml_agrees_with_nodes_dat(data_path):
    d = data_path("cold", "cold-topomaps", "Stockholm", "floor5_night_b")
    m = cold.load_topomap(d)
    y = cold.load_topo_map_yaml(d / "topo_map.yaml")
    assert set(y) == set(m.nodes)
    for nid, n in m.nodes.items():
        e = y[nid]
        assert e["placeholder"] == n.is_placeholder
        assert e["pose"][:2] == pytest.approx((n.x, n.y)) and e["anchor"][:2] == pytest.approx((n.anchor_x, n.anchor_y))
        assert {a for a, _w in e["edges"]} == {a for a, _w, _v in n.neighbours}
        assert len(e["views"]) == 8


def test_groundtruth_room_graph_geometric():
    sq = lambda x0, y0: np.array([[x0, y0], [x0 + 2, y0], [x0 + 2, y0 + 2], [x0, y0 + 2]], float)  # noqa: E731
    rooms = {
        "9-1PO-1": cold.ColdRoom("9-1PO-1", sq(0, 0), "1PO", 9),
        "9-1PO-2": cold.ColdRoom("9-1PO-2", sq(2.1, 0), "1PO", 9),  # 10 cm gap: adjacent (shared wall)
        "9-KT-1": cold.ColdRoom("9-KT-1", sq(10, 10), "KT", 9),
        "9-DW-1": cold.ColdRoom("9-DW-1", np.array([[1.5, 0.5], [2.5, 0.5], [2.5, 1.0], [1.5, 1.0]]), "DW", 9),
    }
    gt = cold.ColdGroundTruth("Stockholm", "floor9", None, np.zeros((0, 0), np.uint8), 0.05, (0.0, 0.0, 0.0), rooms)
    g = gt.room_graph(touch_tol=0.15)
    assert g.has_edge("9-1PO-1", "9-1PO-2") and g.has_edge("9-1PO-1", "9-DW-1") and g.has_edge("9-DW-1", "9-1PO-2")
    assert g.degree("9-KT-1") == 0 and g.nodes["9-KT-1"]["category"] == "KT"
    assert not gt.room_graph(touch_tol=0.05).has_edge("9-1PO-1", "9-1PO-2")
    # the smaller doorway polygon wins where it overlaps a room
    assert gt.room_at([[1.8, 0.7], [0.5, 0.5]]) == ["9-DW-1", "9-1PO-1"]
