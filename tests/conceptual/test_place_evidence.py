"""How place property readings enter the map (``place_evidence``): per place (the paper's links, each
place the category's child) or per room (readings of the room's one property value)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.conceptual import ConceptualMap, load_map
from semgraph.evaluation.protocol.ablations import rebuild_map


def _room_with_readings(how: str, readings: list[np.ndarray], prop: str = "shape") -> ConceptualMap:
    cmap = ConceptualMap("office", place_evidence=how, change_threshold=0.0)
    cmap.add_room("r", places=[f"p{i}" for i in range(len(readings))])
    for i, lik in enumerate(readings):
        cmap.set_place_property(f"p{i}", prop, lik)
    return cmap


def _brute_force(cmap: ConceptualMap, readings, prop: str, how: str) -> np.ndarray:
    """P(category) by direct sums over the ontology's tables (independent of the factor graph)."""
    onto = cmap.ontology
    prior = np.asarray(onto.category_prior(), dtype=float)
    table = np.asarray(onto.property_table(prop), dtype=float)          # (n_categories, n_values)
    L = np.array(readings, dtype=float)
    L = L / L.sum(axis=1, keepdims=True)
    if how == "place":   # prod_p sum_v P(v | c) L_p(v)
        post = prior * np.prod(table @ L.T, axis=1)
    else:                # sum_v P(v | c) prod_p L_p(v)
        post = prior * (table @ np.prod(L, axis=0))
    return post / post.sum()


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 6), st.sampled_from(["place", "room"]), st.integers(0, 2**31 - 1))
def test_category_posterior_equals_the_direct_sum(n, how, seed):
    rng = np.random.default_rng(seed)
    readings = [rng.dirichlet(np.ones(3) * 0.5) + 1e-3 for _ in range(n)]
    cmap = _room_with_readings(how, readings)
    cmap.infer()
    assert np.allclose(cmap.category("r").probabilities, _brute_force(cmap, readings, "shape", how), atol=1e-9)


def test_room_readings_weigh_at_most_as_much_as_knowing_the_value():
    reading = np.array([0.05, 0.9, 0.05])   # "rectangular"
    onto = ConceptualMap("office").ontology
    table = np.asarray(onto.property_table("shape"), dtype=float)
    prior = np.asarray(onto.category_prior(), dtype=float)
    k = onto.value_index("shape", "rectangular")
    known = prior * table[:, k] / np.sum(prior * table[:, k])            # P(category | shape = rectangular)
    per_place, per_room = [], []
    for n in (1, 5, 40):
        for how, out in (("place", per_place), ("room", per_room)):
            cmap = _room_with_readings(how, [reading] * n)
            cmap.infer()
            out.append(cmap.category("r").probabilities)
    assert np.allclose(per_place[0], per_room[0], atol=1e-12)            # one place: the same model
    assert np.allclose(per_room[-1], known, atol=1e-6)                    # many readings -> the value is known
    # per place: 40 independent draws, 40 times the evidence -- far past what knowing the value says
    assert per_place[-1].max() > known.max() + 0.05 and np.abs(per_place[-1] - known).max() > 0.05


def test_factor_count_links_and_moves():
    cmap = ConceptualMap("office", place_evidence="room")
    cmap.add_room("a", places=["p1", "p2"])
    cmap.add_room("b")
    cmap.set_place_property("p1", "size", {"small": 0.8, "medium": 0.1, "large": 0.1})
    cmap.set_place_property("p2", "size", {"small": 0.8, "medium": 0.1, "large": 0.1})
    assert len(cmap._place_factors) == 2                                  # one factor per reading
    fid = cmap._place_factors[("p1", "size")]
    assert cmap.room_property_var("a", "size") in [v.name for v in cmap.graph.factor(fid).scope]
    assert cmap.category_var("a") not in [v.name for v in cmap.graph.factor(fid).scope]
    cmap.move_place("p2", "b")                                            # follows its new room
    fid = cmap._place_factors[("p2", "size")]
    assert cmap.room_property_var("b", "size") in [v.name for v in cmap.graph.factor(fid).scope]
    cmap.infer()
    fresh = rebuild_map(cmap)
    fresh.infer()
    for r in ("a", "b"):
        assert np.allclose(fresh.category(r).probabilities, cmap.category(r).probabilities, atol=1e-9)
    assert "size of the room (1 place)" in cmap.explain("a").table()


def test_setting_is_saved_and_checked(tmp_path):
    cmap = _room_with_readings("room", [np.array([0.1, 0.8, 0.1])] * 3)
    path = tmp_path / "m.json"
    cmap.save(path)
    back = load_map(path)
    assert back.place_evidence == "room"
    cmap.infer()
    back.infer()
    assert np.allclose(back.category("r").probabilities, cmap.category("r").probabilities, atol=1e-12)
    default = _room_with_readings("place", [np.array([0.1, 0.8, 0.1])])
    default.save(tmp_path / "d.json")
    assert "place_evidence" not in (tmp_path / "d.json").read_text()     # default maps stay as before
    text = path.read_text().replace('"place_evidence": "room"', '"place_evidence": "rooms"')
    (tmp_path / "bad.json").write_text(text)
    with pytest.raises(Exception, match="settings.place_evidence"):
        load_map(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="place_evidence"):
        ConceptualMap("office", place_evidence="nowhere")
