"""The end-to-end pipeline: SemanticMapper over a simulated robot's message stream, and the demo."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from semgraph.cli import main
from semgraph.evaluation.runs import (
    DEMO_FLOORPLAN,
    demo_robot,
    room_ground_truth,
    run_mapper,
    score_run,
)
from semgraph.mapper import MapperConfig, SemanticMapper


@pytest.fixture(scope="module")
def short_run():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        robot = demo_robot(seed=1, max_steps=260)
    return run_mapper(robot, MapperConfig(placeholder_every=60, room_geometry=True))


def test_bundled_floorplan_ships_with_its_licence():
    assert DEMO_FLOORPLAN.exists()
    assert (DEMO_FLOORPLAN.parent / "LICENSE").read_text().startswith("MIT License")


def test_pipeline_builds_places_rooms_and_beliefs(short_run):
    m = short_run.mapper
    s = m.summary()
    assert s["poses"] == 260 and s["places"] >= 20 and s["rooms"] >= 2
    assert s["inference_events"] >= 1
    cmap = short_run.cmap
    # every room has places, every place of a room is known to the topology
    for room, r in cmap.rooms.items():
        assert r.places, room
        d = cmap.category(room)
        assert d.probabilities.sum() == pytest.approx(1.0)
    # property observations came from the sensors (appearance, per place) and the laser map
    # (shape/size, one room-level observation per room, never copied onto the places)
    props = {k for p in cmap.places.values() for k in p.properties}
    assert "appearance" in props and not {"shape", "size"} & props
    assert any({"shape", "size"} <= set(r.geometry) for r in cmap.rooms.values())
    # place positions follow the pose graph estimates
    pos = m.place_positions()
    assert len(pos) == s["places"] and all(np.all(np.isfinite(v)) for v in pos.values())


def test_ground_truth_scoring(short_run):
    gt = room_ground_truth(short_run)
    assert set(gt) == set(short_run.cmap.rooms)
    scores = score_run(short_run)
    assert scores["rooms_scored"] >= 1
    # the accuracy is the fraction of scored rooms whose MAP label is the truth (counted here directly)
    right = sum(r["map"] == r["true_category"] for r in scores["rows"])
    assert scores["accuracy"] == pytest.approx(right / scores["rooms_scored"])
    assert 0.0 <= scores["ece"] <= 1.0
    # accuracy floor on this fixed seed (measured 6 of 7 mapped rooms right since the corridor stays whole,
    # 2026-12-24; 6 of 8 before; the one miss: the 27-place corridor, read as a conference hall from its
    # pooled appearance): a regression below 3 of 4 fails
    assert scores["rooms_scored"] >= 6 and scores["accuracy"] >= 0.75, scores["rows"]
    assert scores["accuracy_over_events"], "belief history gives an accuracy curve"
    # better than guessing the prior's favourite for every room would be a weak bar; at least one right
    assert any(r["map"] == r["true_category"] for r in scores["rows"])


def test_room_events_keep_the_conceptual_map_in_sync(short_run):
    m = short_run.mapper
    assignment = m.rooms.room_map.assignment()
    for pid, rid in assignment.items():
        assert m.cmap.places[m.place_name(pid)].room == m.room_name(rid)
    assert set(m.cmap.rooms) == {m.room_name(r) for r in m.rooms.room_map.rooms}
    assert m.room_events, "room formation emitted events"


def test_mapper_rejects_unknown_messages_and_settings():
    mapper = SemanticMapper()
    with pytest.raises(TypeError, match="cannot process"):
        mapper.process(object())
    with pytest.raises(TypeError, match="unknown mapper setting"):
        SemanticMapper(no_such_setting=1)


def test_demo_command_writes_map_figures_and_report(tmp_path, capsys):
    out = tmp_path / "demo"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(["demo", "-o", str(out), "--max-steps", "150", "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    assert "room-category accuracy" in text
    for name in ("semantic_map.json", "scene_graph.json", "semantic_map.png", "belief_evolution.png",
                 "report.txt", "report.json"):
        assert (out / name).stat().st_size > 0, name
    data = json.loads((out / "semantic_map.json").read_text())
    assert data["format"] == "semgraph-map" and data["rooms"]
    report = json.loads((out / "report.json").read_text())
    assert report["steps"] == 150
    # the written map answers queries through the CLI
    room = data["rooms"][0]["id"]
    assert main(["query", str(out / "semantic_map.json"), f"P({room})", "--json"]) == 0


class _AlwaysDoorway:
    """A stand-in doorway classifier (sklearn protocol) that calls every scan a doorway."""

    classes_ = np.array(["doorway", "no_doorway"])

    def predict_proba(self, X):
        return np.tile([0.9, 0.1], (len(X), 1))


def test_mapper_uses_a_configured_doorway_model():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        robot = demo_robot(seed=2, max_steps=60)
    run = run_mapper(robot, MapperConfig(doorway_model=_AlwaysDoorway(), placeholder_every=0,
                                        separating_doorways=False))
    probs = run.mapper.tracker.tmap.doorway_probabilities()
    assert probs and min(probs.values()) >= 0.9 - 1e-9  # every place scored by the model
    assert run.mapper.rooms.room_map.doorway_places  # and they became doorway places
    # with the paper's rule a "door" that separates nothing (every place) is no door at all
    run = run_mapper(demo_robot(seed=2, max_steps=60), MapperConfig(doorway_model=_AlwaysDoorway(), placeholder_every=0))
    assert not run.mapper.rooms.room_map.doorway_places and len(run.mapper.rooms.room_map.rooms) == 1


class _FixedLaserModel:
    """A stand-in per-place laser classifier (sklearn protocol) with a fixed output."""

    def __init__(self, classes, proba):
        self.classes_ = np.array(classes)
        self._p = np.asarray(proba, dtype=float)

    def predict_proba(self, X):
        return np.tile(self._p, (len(X), 1))


def test_each_property_source_enters_the_map_once():
    """Per place: one factor p(k | category) per observed property, carrying the property model's own
    output (not overwritten by the room geometry); per room: at most one geometry likelihood per
    property on the room-level variable. Counted on the factor graph itself."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        robot = demo_robot(seed=3, max_steps=220)
    shape_p, size_p = [0.7, 0.2, 0.1], [0.1, 0.3, 0.6]
    models = {"shape": _FixedLaserModel(["elongated", "rectangular", "square"], shape_p),
              "size": _FixedLaserModel(["small", "medium", "large"], size_p)}
    run = run_mapper(robot, MapperConfig(laser_models=models, room_geometry=True, placeholder_every=50))
    cmap = run.cmap
    g = cmap.graph
    names = [f.name for f in g.factors.values()]
    n_place_props = 0
    for room in cmap.rooms.values():
        for place in room.places:
            for prop, vec in cmap.places[place].properties.items():
                n_place_props += 1
                assert names.count(f"p({prop}|{place})") == 1, (place, prop)
                assert len(g.factors_of(cmap.place_var(place, prop))) == 1
                if prop in models:  # the model's output, unchanged by the room-level geometry
                    assert np.allclose(vec, shape_p if prop == "shape" else size_p), (place, prop, vec)
    assert n_place_props >= 2 * sum(len(r.places) for r in cmap.rooms.values())
    # no place factor outside the rooms' places, none twice
    place_factors = [n for n in names if n.startswith("p(") and "|p" in n]
    assert len(place_factors) == len(set(place_factors)) == n_place_props
    # room level: one structural p(k | room) factor per property and at most one geometry likelihood
    measured = 0
    for r, room in cmap.rooms.items():
        for prop in ("shape", "size"):
            assert names.count(f"p({prop}|{r})") == 1
            var = cmap.room_property_var(r, prop)
            assert (var in g.likelihoods) == (prop in room.geometry)
            measured += prop in room.geometry
    assert measured >= 2
    # with the room geometry off (the default) no room-level likelihood exists at all
    off = run_mapper(demo_robot(seed=3, max_steps=120), MapperConfig(laser_models=models, placeholder_every=50))
    assert not any(r.geometry for r in off.cmap.rooms.values())


def test_room_geometry_rule_is_skipped_with_a_warning_for_other_size_classes():
    """The rectangle rule knows three sizes: with a four-size ontology it sets no room-level size factor
    (instead of a likelihood that gives 'very_large' zero) and says so once."""
    from semgraph.evaluation.protocol.models import _with_geometry_tables
    from semgraph.ontology import load_ontology
    from semgraph.ontology.geometry_classes import PAPER_CLASSES, GeometryClasses
    from semgraph.ontology.learning import AnnotatedMap, AnnotatedRoom

    box = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], dtype=float)
    onto = _with_geometry_tables(load_ontology("office"), [AnnotatedMap("m", {"1-KT-1": AnnotatedRoom("1-KT-1", "KT", box)})],
                                 {"shape": PAPER_CLASSES["shape"], "size": GeometryClasses("size", "area", (9.0, 16.0, 24.0))})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        robot = demo_robot(seed=3, max_steps=120)
    with pytest.warns(UserWarning, match="no room-level size factor") as rec:
        run = run_mapper(robot, MapperConfig(ontology=onto, room_geometry=True, placeholder_every=50))
    assert sum("no room-level size factor" in str(w.message) for w in rec) == 1
    rooms = run.cmap.rooms.values()
    assert not any("size" in r.geometry for r in rooms) and any("shape" in r.geometry for r in rooms)


def test_places_that_coincide_after_a_loop_closure_are_merged_in_the_mapper():
    """Dead reckoning drifts on the second lap, so the mapper drops new places there; when the poses
    move onto the truth (what a loop closure does, in place) the next scan merges them into the
    first lap's places: observations are pooled and the conceptual map follows."""
    from semgraph.messages import AppearanceObservation, LaserScan, Odometry
    from semgraph.slam.scan_slam import ScanSLAMConfig, between

    corners = np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 4.0], [0.0, 4.0], [0.0, 0.0]])
    pts = np.vstack([a + s * (b - a) for a, b in zip(corners[:-1], corners[1:]) for s in np.linspace(0, 1, 15, endpoint=False)])
    pts = np.vstack([pts, pts])  # two laps
    heading = np.arctan2(np.diff(pts[:, 1], append=pts[0, 1]), np.diff(pts[:, 0], append=pts[0, 0]))
    truth = np.column_stack([pts, heading])
    angles = np.linspace(-np.pi, np.pi, 90, endpoint=False)
    classes = ("anteroom", "bathroom", "hallway", "kitchen", "lab", "meeting_room", "office")
    mapper = SemanticMapper(MapperConfig(slam=ScanSLAMConfig(scan_matching=False), placeholder_every=0))
    t = 0.0
    for k, pose in enumerate(truth):
        if k:
            d = between(truth[k - 1], pose)
            mapper.process(Odometry(t, d[0], d[1], d[2] + 0.06 * np.hypot(d[0], d[1])))  # heading bias
        mapper.process(LaserScan(t, ranges=np.full(90, 3.0), angles=angles, max_range=10.0))
        mapper.process(AppearanceObservation(t, probabilities=np.full(7, 1 / 7), classes=classes))
        t += 0.1
    n_before = len(mapper.tracker.tmap.places())
    acc = mapper.accumulators["appearance"]
    total = sum(acc.n_observations(p.id) for p in mapper.tracker.tmap.places())
    for k in range(len(truth)):  # the closure: every pose onto the truth, in place
        mapper.slam.poses[k] = truth[k].copy()
    mapper.slam.revision += 1
    mapper.process(LaserScan(t, ranges=np.full(90, 3.0), angles=angles, max_range=10.0))
    merged = mapper.place_merges
    assert merged and len(mapper.tracker.tmap.places()) == n_before - len(merged)
    ids, xy = mapper.tracker.tmap.place_positions(mapper.poses)
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)[np.triu_indices(len(ids), 1)]
    assert d.min() >= mapper.tracker.merge_radius
    assert set(mapper.cmap.places) == {mapper.place_name(int(i)) for i in ids}
    assert {p for r in mapper.cmap.rooms.values() for p in r.places} <= set(mapper.cmap.places)
    # the absorbed places' observations were pooled into the kept ones (one more scan: +1 at most)
    assert total <= sum(acc.n_observations(int(i)) for i in ids) <= total + 1
    assert all(a not in acc for _, a in merged)
    assert mapper.summary()["place_merges"] == len(merged)


def test_placeholder_properties_are_spread_over_scans_and_end_the_same():
    """placeholder_budget: a periodic refresh adds the placeholders at once but computes at most
    ``budget`` of their properties per scan (no spike); finish() computes all on the final grid, so the
    published placeholders equal those of the all-at-once refresh."""
    from semgraph.evaluation.runs import grid_bounds_for
    from semgraph.topology import GridView, refresh_placeholders

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        robot = demo_robot(seed=4, max_steps=120)
    steps = list(robot.run())
    mappers = {}
    for budget in (0, 1):
        mapper = SemanticMapper(MapperConfig(placeholder_every=20, placeholder_budget=budget,
                                             grid_bounds=grid_bounds_for(robot)))
        for msg in steps:
            mapper.process(msg)
            if msg.kind == "laser_scan" and mapper.scans == 80:
                # right after a refresh: budget 1 computes none in the refresh's scan, one per later scan
                tmap = mapper.tracker.tmap
                done = [ph for ph in tmap.placeholders() if ph.inputs is not None]
                if budget == 1:  # 7 placeholders; the 2 of the refresh at scan 60 were done in 61-63
                    assert len(tmap.placeholders()) >= 5 and len(done) < len(tmap.placeholders())
                    queued = len(mapper._placeholder_queue[2])
                    queued_ids = {q[0] for q in mapper._placeholder_queue[2]}
                    assert 3 <= queued <= len(tmap.placeholders())
                    assert {ph.id for ph in tmap.placeholders() if ph.inputs is None} <= queued_ids
                    assert len(mapper.cmap.placeholders) <= len(done)  # only computed ones are published
                else:
                    assert len(done) == len(tmap.placeholders()) and mapper._placeholder_queue is None
        mapper.finish()
        mappers[budget] = mapper
    a, b = mappers[0].cmap.placeholders, mappers[1].cmap.placeholders
    assert a and sorted(a) == sorted(b)
    for name in a:
        assert (a[name].room, a[name].doorway, a[name].associated_space) == \
            (b[name].room, b[name].doorway, b[name].associated_space)
    # and the final values are those of a fresh full refresh on the final grid (nothing left stale)
    m = mappers[1]
    tmap = m.tracker.tmap
    before = {ph.id: (ph.doorway_probability, ph.associated_space) for ph in tmap.placeholders()}
    refresh_placeholders(tmap, m.poses, GridView.from_occupancy_grid(m.grid))
    assert before == {ph.id: (ph.doorway_probability, ph.associated_space) for ph in tmap.placeholders()}


def test_deferrable_work_waits_while_the_front_end_searches_for_loop_closures():
    """defer_on_loop_search: in a scan whose front end matched loop-closure candidates, a due
    placeholder refresh and the queued placeholder evaluations move to the next scan (they used to add
    up with the closure search in the slowest scans); without the option they run in that scan."""
    from semgraph.evaluation.runs import grid_bounds_for

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        robot = demo_robot(seed=4, max_steps=120)
    steps = list(robot.run())
    busy = {80, 81, 83}  # scan counts (after the scan) flagged as loop-search scans
    trace = {}
    for defer in (True, False):
        mapper = SemanticMapper(MapperConfig(placeholder_every=20, placeholder_budget=1, defer_on_loop_search=defer,
                                             grid_bounds=grid_bounds_for(robot)))
        add_scan = mapper.slam.add_scan

        def flagged(*args, _m=mapper, _add=add_scan, **kwargs):
            out = _add(*args, **kwargs)
            _m.slam.last_loop_search = _m.scans + 1 in busy
            return out

        mapper.slam.add_scan = flagged
        rows = {}
        for msg in steps:
            mapper.process(msg)
            if msg.kind == "laser_scan":
                tmap = mapper.tracker.tmap
                queue = mapper._placeholder_queue
                rows[mapper.scans] = (len(tmap.placeholders()), sum(ph.inputs is not None for ph in tmap.placeholders()),
                                      None if queue is None else len(queue[2]))
        trace[defer] = rows
    on, off = trace[True], trace[False]
    # without deferring: the refresh due at scan 80 adds placeholders and queues their properties there
    assert off[80][0] > off[79][0] and off[80][2]
    # deferring: nothing in the two busy scans, the refresh at scan 82, none of its queue in busy scan 83
    assert on[80] == on[79] and on[81] == on[79]
    assert on[82][0] > on[79][0] and on[82][2] and on[83][2] == on[82][2]
    assert on[84][2] == (on[83][2] - 1 or None)  # ... and one (the budget) in scan 84


def test_same_seed_gives_the_same_map_whatever_the_string_hashing(tmp_path):
    """Reproducibility: two processes with different PYTHONHASHSEED build the same map, history included
    (wall-clock times aside); room connections used to be applied in set order, so the history's
    triggers (and the factor order) depended on string hashing."""
    import os
    import subprocess
    import sys

    maps = []
    for h in ("1", "2"):
        out = tmp_path / f"h{h}"
        env = {**os.environ, "PYTHONHASHSEED": h}
        subprocess.run([sys.executable, "-m", "semgraph", "demo", "-o", str(out), "--max-steps", "200",
                        "--no-figures", "--quiet"], check=True, env=env, capture_output=True, timeout=600)
        data = json.loads((out / "semantic_map.json").read_text())
        for event in data.get("history", []):
            event.pop("time", None)
        maps.append(data)
    assert maps[0]["rooms"] and maps[0]["connections"]
    assert maps[0] == maps[1]
