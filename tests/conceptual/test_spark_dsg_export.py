"""The Spark-DSG export loads in the real ``spark_dsg`` package with nodes, edges, layers, positions."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_conceptual_mapfile_v2 import corridor_map

from semgraph.conceptual import to_spark_dsg

dsg = pytest.importorskip("spark_dsg", reason="spark_dsg (test extra) is not installed")


def test_export_loads_in_spark_dsg_with_positions_and_attributes(tmp_path):
    cmap = corridor_map()
    cmap.observe_objects("r1", "computer", 2)
    cmap.connect_rooms("r0", "r1")
    data = to_spark_dsg(cmap)
    path = tmp_path / "scene_graph.json"
    path.write_text(json.dumps(data))
    g = dsg.DynamicSceneGraph.load(str(path))
    assert g.num_nodes() == len(cmap.rooms) + len(cmap.places) + 2
    # room-place membership (6) + one room connection + the corridor's 5 place-place edges + 2 objects
    assert g.num_edges() == 6 + 1 + 5 + 2
    assert g.get_layer(dsg.DsgLayers.ROOMS).num_nodes() == 3
    assert g.get_layer(dsg.DsgLayers.PLACES).num_nodes() == 6
    assert g.get_layer(dsg.DsgLayers.OBJECTS).num_nodes() == 2
    ids = {n["attributes"]["name"]: n["id"] for n in data["nodes"] if n["layer"] in (3, 4)}
    for p, pl in cmap.places.items():
        node = g.get_node(ids[p])
        np.testing.assert_allclose(node.attributes.position[:2], pl.position)
        assert node.layer.layer == 3 if hasattr(node.layer, "layer") else True
    room = g.get_node(ids["r1"]).attributes
    assert room.name == "r1"
    np.testing.assert_allclose(room.position[:2], cmap.rooms["r1"].position)  # the stored room position
    probs = room.semantic_class_probabilities
    assert set(probs) == set(cmap.categories)
    assert probs[cmap.category("r1").map()] == pytest.approx(max(probs.values()))
    assert room.semantic_label == cmap.categories.index(cmap.category("r1").map())
    # a room without a stored position sits at the mean of its places
    np.testing.assert_allclose(g.get_node(ids["r2"]).attributes.position[:2],
                               np.mean([cmap.places[p].position for p in cmap.rooms["r2"].places], axis=0))
    assert g.has_edge(ids["r0"], ids["r1"]) and g.has_edge(ids["p2"], ids["p3"]) and g.has_edge(ids["r1"], ids["p2"])
