"""Map file version 2: compact history, place positions and the place graph, room info; version 1
files still load."""

from __future__ import annotations

import json

import numpy as np
import pytest

from semgraph.conceptual import ConceptualMap, load_map, save_map
from semgraph.navigation.goals import semantic_goal


def corridor_map() -> ConceptualMap:
    """Three rooms along a corridor of places; the rooms are *not* linked by room connections, so
    only the stored place graph makes them reachable from each other."""
    cmap = ConceptualMap("office")
    for i, (room, app) in enumerate((("r0", "hallway"), ("r1", "office"), ("r2", "kitchen"))):
        places = [f"p{2 * i}", f"p{2 * i + 1}"]
        cmap.add_room(room, places=places)
        for j, p in enumerate(places):
            cmap.set_place_property(p, "appearance", app)
            cmap.set_place_position(p, (2.0 * i + j, 0.5 * j))
    cmap.set_placeholder("ph0", "r2", 0.9, 10.0, position=(6.0, 0.0))
    cmap.set_place_graph({}, [(f"p{k}", f"p{k + 1}") for k in range(5)] + [("p5", "ph0")])
    cmap.set_room_info("r1", label="Anna's office", position=(2.5, 0.25), description="second door left")
    cmap.infer()
    return cmap


def test_positions_place_graph_and_room_info_round_trip(tmp_path):
    cmap = corridor_map()
    path = tmp_path / "map.json"
    save_map(cmap, path)
    data = json.loads(path.read_text())
    assert data["version"] == 2 and len(data["place_edges"]) == 6
    back = load_map(path)
    assert back.places["p3"].position == (3.0, 0.5)
    assert back.placeholders["ph0"].position == (6.0, 0.0)
    assert back.place_edges == cmap.place_edges
    r1 = back.rooms["r1"]
    assert (r1.label, r1.position, r1.description) == ("Anna's office", (2.5, 0.25), "second door left")
    save_map(back, tmp_path / "again.json")
    assert json.loads((tmp_path / "again.json").read_text()) == data


def test_goto_on_a_saved_map_reaches_rooms_through_the_stored_place_graph(tmp_path):
    path = tmp_path / "map.json"
    save_map(corridor_map(), path)
    cmap = load_map(path)
    goal = semantic_goal(cmap, "kitchen", start="p0")
    assert goal.kind == "room" and goal.id == "r2"
    assert goal.path[0] == "p0" and goal.path[-1] == goal.goal_place
    pos = {p: cmap.places[p].position for p in cmap.places}
    walked = sum(float(np.hypot(*np.subtract(pos[a], pos[b]))) for a, b in zip(goal.path, goal.path[1:]))
    assert goal.length_unit == "m" and goal.path_length == pytest.approx(walked)
    assert {"p2", "p3"} <= set(goal.path)  # through the office: the corridor is the only way
    # without the stored place graph the kitchen is cut off from p0
    cmap.place_edges = set()
    cut = semantic_goal(cmap, "kitchen", start="p0", include_placeholders=False)
    assert cut.id != "r2" and not next(c for c in cut.alternatives if c.id == "r2").reachable


def test_compact_history_reconstructs_every_event_and_grows_with_changes(tmp_path):
    cmap = ConceptualMap("office", history_tolerance=0.0)
    for i in range(30):
        cmap.add_room(f"r{i}", places=[f"p{i}"])
        cmap.set_place_property(f"p{i}", "appearance", "office")
        if i:
            cmap.connect_rooms(f"r{i - 1}", f"r{i}")
    cmap.infer()
    full = [cmap.snapshot()]
    for k in range(5):
        cmap.set_place_property(f"p{k}", "appearance", "kitchen" if k % 2 else "hallway")
        cmap.infer()
        full.append(cmap.snapshot())
    cmap.remove_room("r29")
    cmap.infer()
    full.append(cmap.snapshot())
    assert len(cmap.history) == len(full)
    for ev, snap in zip(cmap.history, full):  # tolerance 0: exact reconstruction
        assert set(ev.rooms) == set(snap)
        for r in snap:
            assert ev.rooms[r]["category"] == pytest.approx(snap[r]["category"], abs=1e-12)
    assert cmap.history[-1].changes["r29"] is None
    # a coarse tolerance stores far fewer room records; every belief is within the tolerance
    coarse = ConceptualMap("office")  # default history_tolerance 1e-3
    for i in range(30):
        coarse.add_room(f"r{i}", places=[f"p{i}"])
        coarse.set_place_property(f"p{i}", "appearance", "office")
        if i:
            coarse.connect_rooms(f"r{i - 1}", f"r{i}")
    coarse.infer()
    for k in range(5):
        coarse.set_place_property(f"p{k}", "appearance", "kitchen" if k % 2 else "hallway")
        coarse.infer()
        now = coarse.snapshot()
        for r, b in coarse.history[-1].rooms.items():
            assert b["category"] == pytest.approx(now[r]["category"], abs=coarse.history_tolerance)
    assert coarse.history.stored_rooms < 30 + 5 * 30 / 2
    # saved and loaded: the same events; the next event compares against the loaded history
    path = tmp_path / "h.json"
    save_map(coarse, path)
    back = load_map(path)
    assert back.history == coarse.history
    n = back.history.stored_rooms
    back.set_place_property("p29", "appearance", "kitchen")
    back.infer()
    assert back.history.stored_rooms - n < 30


def test_version_1_files_load_and_are_written_as_version_2(tmp_path):
    cmap = corridor_map()
    cmap.set_place_property("p0", "appearance", "office")
    cmap.infer()
    v1 = {"format": "semgraph-map", "version": 1, "ontology": "office",
          "rooms": [{"id": r.id, "places": r.places, "label": "x"} for r in cmap.rooms.values()],
          "places": [{"id": p.id, "properties": {"appearance": "office"}, "position": list(p.position)}
                     for p in cmap.places.values()],
          "history": [{"index": i, "time": 0.0, "trigger": e.trigger, "rooms": e.rooms}
                      for i, e in enumerate(cmap.history)]}
    path = tmp_path / "v1.json"
    path.write_text(json.dumps(v1))
    back = load_map(path)
    assert len(back.history) == len(cmap.history)
    for a, b in zip(back.history, cmap.history):
        assert a.rooms == b.rooms
    assert back.rooms["r0"].label == "x" and back.places["p1"].position == (1.0, 0.5)
    save_map(back, tmp_path / "v2.json")
    assert json.loads((tmp_path / "v2.json").read_text())["version"] == 2


def test_saved_text_is_the_map_dict_and_reuses_unchanged_lines(tmp_path):
    """save_map writes the JSON of map_to_dict (beliefs to 10 significant digits); a second save
    after an edit reuses the unchanged places' and events' text and still equals the dict."""
    from semgraph.conceptual.mapfile import dumps_map_fast, map_to_dict

    cmap = ConceptualMap("office")
    for i in range(6):
        cmap.add_room(f"r{i}", places=[f"p{i}a", f"p{i}b"])
        cmap.set_place_property(f"p{i}a", "appearance", "kitchen" if i % 2 else "office")
        cmap.set_place_property(f"p{i}b", "size", [0.2, 0.5, 0.3])
        if i:
            cmap.connect_rooms(f"r{i - 1}", f"r{i}")
        cmap.infer()
    cmap.observe_objects("r1", "computer", 2)
    cmap.set_placeholder("ph%1", "r2", doorway=0.7, associated_space=4.0)

    def check():
        text = dumps_map_fast(cmap)
        got, ref = json.loads(text), map_to_dict(cmap)
        gb, rb = got.pop("beliefs"), ref.pop("beliefs")
        assert got == ref
        assert gb.keys() == rb.keys() and gb["placeholders"] == rb["placeholders"]
        for part in ("rooms", "expected_counts"):
            assert list(gb[part]) == list(rb[part])
        for r in rb["rooms"]:
            for sec in ("category", "objects"):
                for k, v in rb["rooms"][r][sec].items():
                    assert gb["rooms"][r][sec][k] == pytest.approx(v, rel=1e-9, abs=1e-300)
            for k, d in rb["rooms"][r]["properties"].items():
                assert gb["rooms"][r]["properties"][k] == pytest.approx(d, rel=1e-9)
            assert gb["expected_counts"][r] == pytest.approx(rb["expected_counts"][r], rel=1e-9)
        return text

    first = check()
    cmap.set_place_property("p3a", "appearance", "bathroom")
    cmap.remove_room("r5")
    cmap.infer()
    second = check()
    assert second != first and '{"id": "r5"' in first and '{"id": "r5"' not in second
    path = tmp_path / "m.json"
    save_map(cmap, path)
    back = load_map(path)
    assert back.history == cmap.history
    assert back.to_dict(beliefs=False) == cmap.to_dict(beliefs=False)


def test_category_prior_and_object_classes_survive_a_round_trip(tmp_path):
    cmap = ConceptualMap("office", category_prior="uniform", objects=["computer", "book"])
    cmap.add_room("a", places=["p0"])
    cmap.set_place_property("p0", "appearance", "office")
    cmap.observe_objects("a", "computer", 2)
    path = tmp_path / "map.json"
    save_map(cmap, path)
    settings = json.loads(path.read_text())["settings"]
    assert settings["category_prior"] == "uniform" and settings["object_classes"] == ["computer", "book"]
    back = load_map(path)
    assert back.category_prior == "uniform" and back.objects == ["computer", "book"]
    np.testing.assert_allclose(back.category("a").probabilities, cmap.category("a").probabilities, atol=1e-12)
    default = ConceptualMap("office")
    default.add_room("b")
    assert set(default.to_dict(beliefs=False)["settings"]) == {"max_count", "change_threshold",
                                                               "placeholder_space_scale"}


@pytest.mark.parametrize("settings,key", [({"category_prior": "flat"}, "settings.category_prior"),
                                          ({"object_classes": "book"}, "settings.object_classes"),
                                          ({"object_classes": ["cupp"]}, "settings.object_classes")])
def test_bad_model_settings_name_the_key(settings, key):
    from semgraph.conceptual import MapFormatError, map_from_dict

    with pytest.raises(MapFormatError, match=key.replace(".", r"\.")):
        map_from_dict({"rooms": [{"id": "a"}], "settings": settings})


def _history_bytes(cmap, tmp_path) -> int:
    """Bytes of the saved file's history section (file with history minus file without)."""
    with_h, without = tmp_path / "h.json", tmp_path / "n.json"
    save_map(cmap, with_h)
    save_map(cmap, without, history=False)
    return with_h.stat().st_size - without.stat().st_size


@pytest.mark.parametrize("events", [6])
def test_file_size_grows_with_events_not_rooms_times_events(tmp_path, events):
    """The saved history grows with the events (the rooms each one changed), not with rooms x events:
    the same local edits in a map four times larger add about as many bytes."""
    growth = {}
    for n_rooms in (20, 80):
        cmap = ConceptualMap("office")
        for i in range(n_rooms):
            cmap.add_room(f"r{i}", places=[f"p{i}"])
            cmap.set_place_property(f"p{i}", "appearance", "office" if i % 3 else "kitchen")
            if i:
                cmap.connect_rooms(f"r{i - 1}", f"r{i}")
        cmap.infer()
        first = _history_bytes(cmap, tmp_path)
        sizes = []
        for k in range(events):
            cmap.set_place_property(f"p{2 + 2 * k}", "appearance", "bathroom" if k % 2 else "lab")
            cmap.infer()
            sizes.append(_history_bytes(cmap, tmp_path))
        assert all(b > a for a, b in zip([first] + sizes, sizes))  # every event adds its records
        growth[n_rooms] = sizes[-1] - first
        back = load_map(tmp_path / "h.json")
        assert back.history == cmap.history
    assert growth[80] < 1.5 * growth[20]  # rooms x events would be 4x


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(ids=st.lists(st.text(min_size=1, max_size=6), min_size=1, max_size=6, unique=True),
       dims=st.lists(st.sampled_from([None, 2, 3]), min_size=6, max_size=6),
       seed=st.integers(0, 2**16))
def test_bulk_place_lines_equal_the_entries(ids, dims, seed):
    """The bulk formatter of place lines (one orjson call per layout) gives the JSON of each place's
    entry: the same ids (quotes, backslashes, '%', non-ASCII), positions and every digit."""
    from semgraph.conceptual.mapfile import _format_places, _place_entry

    rng = np.random.default_rng(seed)
    cmap = ConceptualMap("office")
    cmap.add_room("r")
    props = ["shape", "size", "appearance"]
    for i, pid in enumerate(ids):
        cmap.add_place(pid, "r")
        for k in props[: 1 + i % 3]:
            vec = rng.random(len(cmap._prop_values[k])) ** 8 + 1e-300
            cmap.set_place_property(pid, k, vec)
        if dims[i] is not None:
            cmap.set_place_position(pid, tuple(rng.normal(size=dims[i]) * 10.0 ** rng.integers(-5, 5)))
    places = list(cmap.places.values())
    for p, line in zip(places, _format_places(cmap, places)):
        assert json.loads(line) == json.loads(json.dumps(_place_entry(cmap, p)))
