"""A conceptual map built room by room (inference after every room) stays incremental: the engine
extends its compiled arrays instead of recompiling, the beliefs equal exact inference, and the
history records exactly the rooms whose beliefs moved by more than the tolerance (checked against a
brute-force comparison of full snapshots)."""

from __future__ import annotations

import numpy as np
import pytest
from test_conceptual_map import add_observed_room

from semgraph.chaingraph import BeliefPropagation, exact_infer
from semgraph.conceptual import ConceptualMap, QueryError

SHAPES = ("square", "elongated", "rectangular")
SIZES = ("small", "medium", "large")
APPEARANCES = ("office", "kitchen", "hallway", "meeting_room")


def _flat(beliefs: dict) -> np.ndarray:
    """A room's snapshot beliefs as one vector (category, properties, object presence)."""
    out = list(beliefs["category"].values())
    for values in beliefs["properties"].values():
        out += list(values.values())
    out += list(beliefs["objects"].values())
    return np.array(out)


def test_map_built_room_by_room_is_incremental_exact_and_records_the_right_rooms():
    rng = np.random.default_rng(4)
    cmap = ConceptualMap("office")
    cmap.exact_max_rooms = 0  # incremental BP on a loopy map is what this test is about
    recorded: dict[str, np.ndarray] = {}  # brute-force reference: last recorded beliefs per room
    rooms: list[str] = []
    for i in range(9):
        room = f"r{i}"
        add_observed_room(cmap, room, [f"{room}.p{j}" for j in range(1 + i % 2)],
                          shape=SHAPES[i % 3], size=SIZES[int(rng.integers(3))],
                          appearance=APPEARANCES[int(rng.integers(4))])
        for other in rng.permutation(rooms)[: 1 + (i % 3 == 2)] if rooms else []:
            cmap.connect_rooms(room, str(other))  # from the third link on, the room graph has loops
        if i % 4 == 1:
            cmap.observe_objects(room, "computer", int(rng.integers(3)))
        if i == 6:
            cmap.assert_category(rooms[0], "kitchen")  # evidence on an old room
        rooms.append(room)
        res = cmap.infer()
        assert res.converged
        # history: the event holds exactly the rooms that moved by more than the tolerance
        snap = cmap.snapshot()
        expect = {r for r in rooms if r not in recorded
                  or np.abs(_flat(snap[r]) - recorded[r]).max() > cmap.history_tolerance}
        assert set(cmap.history.changes(len(cmap.history) - 1)) == expect
        for r in expect:
            recorded[r] = _flat(snap[r])
    assert cmap.engine.incremental_compiles >= 7  # every added room after the first compile
    exact = exact_infer(cmap.graph)
    for r in rooms:
        # BP on the loopy room graph is approximate; it is close to exact on these weakly coupled maps
        np.testing.assert_allclose(cmap.category(r).probabilities, exact.marginals[cmap.category_var(r)], atol=0.02)
    # the incrementally compiled engine and a fresh compilation of the same graph agree to BP's tolerance
    ref = BeliefPropagation(cmap.graph).run(tol=1e-12, max_iter=5000)
    for r in rooms:
        np.testing.assert_allclose(cmap.category(r).probabilities, ref.marginals[cmap.category_var(r)], atol=1e-8)


def test_tree_map_built_room_by_room_equals_exact_inference():
    """Rooms linked as a tree: BP is exact, so the incremental result equals exact inference."""
    rng = np.random.default_rng(9)
    cmap = ConceptualMap("office")
    for i in range(7):
        add_observed_room(cmap, f"t{i}", [f"t{i}.p"], shape=SHAPES[i % 3], size=SIZES[i % 3],
                          appearance=APPEARANCES[int(rng.integers(4))])
        if i:
            cmap.connect_rooms(f"t{i}", f"t{int(rng.integers(i))}")
        cmap.infer()
        exact = exact_infer(cmap.graph)
        for r in cmap.rooms:
            np.testing.assert_allclose(cmap.category(r).probabilities, exact.marginals[cmap.category_var(r)],
                                       atol=1e-9)
            np.testing.assert_allclose(cmap.room_property(r, "size").probabilities,
                                       exact.marginals[cmap.room_property_var(r, "size")], atol=1e-9)
    assert cmap.engine.incremental_compiles == 6
    # a what-if view warm-started from the incrementally compiled engine equals exact inference
    view = cmap.given({"t3": "kitchen", "t5.size": "large"})
    g = cmap.graph.copy()
    g.set_evidence(cmap.category_var("t3"), cmap.categories.index("kitchen"))
    g.set_evidence(cmap.room_property_var("t5", "size"), cmap.ontology.value_index("size", "large"))
    exact = exact_infer(g)
    for r in cmap.rooms:
        np.testing.assert_allclose(view.category(r).probabilities, exact.marginals[cmap.category_var(r)], atol=1e-9)
    # the view refuses to answer once the map's structure changed under it
    add_observed_room(cmap, "late", ["late.p"])
    cmap.connect_rooms("late", "t0")
    with pytest.raises(QueryError):
        view.query("P(t0)")


def test_belief_arrays_of_a_few_rooms_equal_the_rows_of_all_rooms():
    """The history reads the beliefs of the few rooms a warm update moved by looking their
    observations and assertions up (instead of scanning every observation); same numbers as the
    all-rooms computation, and the recorded history stays within tolerance of the beliefs."""
    cmap = ConceptualMap("office")
    cmap.exact_max_rooms = 0
    rooms = [f"r{i}" for i in range(24)]
    for i, r in enumerate(rooms):
        add_observed_room(cmap, r, [f"{r}p"], appearance=("office", "kitchen", "lab")[i % 3])
        if i:
            cmap.connect_rooms(rooms[i - 1], r)
        for j, o in enumerate(cmap.objects):
            cmap.observe_objects(r, o, (i + j) % 3)
    cmap.assert_property("r3", "size", "large")
    cmap.assert_objects("r5", cmap.objects[0], 2)
    cmap.infer()
    assert len(cmap.object_observations) > 4 * len(cmap.objects)  # the look-up path is taken below
    full = cmap._belief_arrays(rooms)
    for few in (["r3"], ["r5", "r0"], ["r7", "r3", "r5", "r11"]):
        part = cmap._belief_arrays(few)
        rows = [rooms.index(r) for r in few]
        assert part.keys() == full.keys()
        for k in full:
            np.testing.assert_allclose(part[k], full[k][rows], rtol=0, atol=1e-15, err_msg=k)
    for step in range(6):
        cmap.set_place_property(f"r{4 * step}p", "appearance", ("bathroom", "office")[step % 2])
        cmap.infer()
        now = cmap.snapshot()
        for r, b in cmap.history[-1].rooms.items():
            assert b["category"] == pytest.approx(now[r]["category"], abs=cmap.history_tolerance)
            assert b["objects"] == pytest.approx(now[r]["objects"], abs=cmap.history_tolerance)


def _cold_place_beliefs(cmap) -> dict[str, np.ndarray]:
    """Place-observation marginals (leaf variables) of the map rebuilt from its data, inferred cold."""
    from semgraph.conceptual import map_from_dict

    fresh = map_from_dict(cmap.to_dict(beliefs=False, history=False))
    fresh.exact_max_rooms = 0
    res = fresh.infer()
    return {v: np.array(res.marginals[v]) for v in fresh.graph.variable_names if ".p" in v}


def test_incrementally_built_and_updated_map_equals_a_fresh_build():
    """A map grown room by room and edited with warm updates (inference after every edit: extended
    compilations, partial belief refreshes, in-place evidence edits) gives every marginal -- room
    categories, room-level properties, object counts and place observations -- of the same map built
    afresh from its file data and inferred cold; results read after later edits keep their values."""
    from semgraph.conceptual import map_from_dict

    rng = np.random.default_rng(21)
    cmap = ConceptualMap("office")
    cmap.exact_max_rooms = 0
    rooms: list[str] = []
    kept = []
    for i in range(14):
        room = f"r{i}"
        add_observed_room(cmap, room, [f"{room}.p{j}" for j in range(2)], shape=SHAPES[i % 3],
                          size=SIZES[int(rng.integers(3))], appearance=APPEARANCES[int(rng.integers(4))])
        for other in rng.permutation(rooms)[: 1 + (i % 3 == 2)] if rooms else []:
            cmap.connect_rooms(room, str(other))
        if i % 4 == 1:
            cmap.observe_objects(room, "computer", int(rng.integers(3)))
        rooms.append(room)
        kept.append((cmap.infer(), _cold_place_beliefs(cmap)))
        if i >= 3:  # a warm update of an old place
            old = rooms[int(rng.integers(len(rooms) - 1))]
            cmap.set_place_property(f"{old}.p0", "appearance", APPEARANCES[int(rng.integers(4))])
            kept.append((cmap.infer(), _cold_place_beliefs(cmap)))
    assert cmap.engine.incremental_compiles >= 12
    fresh = map_from_dict(cmap.to_dict(beliefs=False, history=False))
    fresh.exact_max_rooms = 0
    fresh.infer()
    for r in rooms:
        np.testing.assert_allclose(cmap.category(r).probabilities, fresh.category(r).probabilities, atol=1e-8)
        for k in cmap.properties:
            np.testing.assert_allclose(cmap.room_property(r, k).probabilities,
                                       fresh.room_property(r, k).probabilities, atol=1e-8)
        np.testing.assert_allclose(cmap.object_count(r, "computer").probabilities,
                                   fresh.object_count(r, "computer").probabilities, atol=1e-8)
        for p in cmap.rooms[r].places:
            np.testing.assert_allclose(cmap.place_property(p, "appearance").probabilities,
                                       fresh.place_property(p, "appearance").probabilities, atol=1e-8)
    for res, values in kept:  # earlier results, first read now (leaves: lazily), equal a cold build of then
        for v, p in values.items():
            np.testing.assert_allclose(res.marginals[v], p, atol=1e-8)
