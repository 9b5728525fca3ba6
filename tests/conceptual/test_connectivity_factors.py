"""ConceptualMap(connectivity_factors=False): connections kept as topology, no phi_rc factor."""

from __future__ import annotations

import json

import numpy as np
import pytest

from semgraph.conceptual import ConceptualMap, load_map, map_from_dict
from semgraph.conceptual.mapfile import save_map
from semgraph.evaluation.protocol.ablations import rebuild_map


def _two_rooms(**kw) -> ConceptualMap:
    cmap = ConceptualMap("office", **kw)
    cmap.add_room("a", places=["a1"])
    cmap.add_room("b", places=["b1"])
    cmap.assert_category("a", "hallway")
    cmap.connect_rooms("a", "b")
    return cmap


def _phi_factors(cmap) -> int:
    return sum(1 for _, f in cmap.graph.iter_factors()
               if {getattr(v, "name", v) for v in f.scope} == {cmap.category_var("a"), cmap.category_var("b")})


def test_without_factors_rooms_are_independent_but_connected():
    off, on, alone = _two_rooms(connectivity_factors=False), _two_rooms(), ConceptualMap("office")
    alone.add_room("b", places=["b1"])
    assert _phi_factors(off) == 0 and _phi_factors(on) == 1
    assert off.neighbours("b") == ["a"] and off.connections == on.connections
    # b's belief is its prior alone (an unconnected room), not moved by a's assertion as with phi_rc
    np.testing.assert_allclose(off.category("b").probabilities, alone.category("b").probabilities, atol=1e-12)
    assert np.abs(on.category("b").probabilities - alone.category("b").probabilities).max() > 1e-3
    assert all(r.kind != "connectivity" for r in off.explain("b").rows)
    off.disconnect_rooms("a", "b")
    assert off.neighbours("b") == []
    with pytest.raises(Exception, match="not connected"):
        off.disconnect_rooms("a", "b")


def test_setting_round_trips_through_map_files_and_rebuild(tmp_path):
    off = _two_rooms(connectivity_factors=False)
    path = tmp_path / "m.json"
    save_map(off, path)
    assert json.loads(path.read_text())["settings"]["connectivity_factors"] is False
    back = load_map(path)
    assert back.connectivity_factors is False and _phi_factors(back) == 0 and back.neighbours("a") == ["b"]
    # a default map writes no such key, and rebuild_map can switch the factors on for an ablation
    save_map(_two_rooms(), tmp_path / "d.json")
    assert "connectivity_factors" not in json.loads((tmp_path / "d.json").read_text())["settings"]
    with_phi = rebuild_map(off, connectivity_factors=True)
    assert _phi_factors(with_phi) == 1
    np.testing.assert_allclose(with_phi.category("b").probabilities, _two_rooms().category("b").probabilities, atol=1e-9)
    data = json.loads(path.read_text())
    data["settings"]["connectivity_factors"] = "no"
    with pytest.raises(Exception, match="settings.connectivity_factors"):
        map_from_dict(data)
