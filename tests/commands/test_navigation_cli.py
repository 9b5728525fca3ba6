"""``semgraph goto`` on semantic-map JSON files."""

from __future__ import annotations

import json

import pytest

from semgraph.cli import main

MAP = {
    "format": "semgraph-map", "version": 1, "ontology": "office",
    "rooms": [{"id": "hall", "places": ["h1", "h2"]}, {"id": "kit", "places": ["k1", "k2"]},
              {"id": "off", "places": ["o1"]}],
    "connections": [["hall", "kit"], ["hall", "off"]],
    "places": [
        {"id": "h1", "position": [0.0, 0.0], "properties": {"appearance": "hallway", "shape": "elongated"}},
        {"id": "h2", "position": [4.0, 0.0], "properties": {"appearance": "hallway"}},
        {"id": "k1", "position": [4.0, 3.0], "properties": {"appearance": "kitchen"}},
        {"id": "k2", "position": [5.0, 3.0], "properties": {"appearance": "kitchen"}},
        {"id": "o1", "position": [-3.0, 0.0], "properties": {"appearance": "office"}},
    ],
    "placeholders": [{"id": "ph1", "room": "hall", "doorway": 0.9, "associated_space": 8.0, "position": [6.0, 0.0]}],
}


@pytest.fixture()
def map_file(tmp_path):
    path = tmp_path / "floor.json"
    path.write_text(json.dumps(MAP))
    return path


def _run(capsys, *argv):
    rc = main(["goto", *map(str, argv)])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_goto_kitchen_json_with_metric_path(map_file, capsys):
    rc, out, _ = _run(capsys, map_file, "kitchenette", "--from", "o1", "--json")
    assert rc == 0
    goal = json.loads(out)
    assert (goal["kind"], goal["id"]) == ("room", "kit")
    assert goal["path"][0] == "o1" and goal["path"][-1] == goal["goal_place"]
    assert goal["length_unit"] == "m"
    # default graph: o1 - h1 (3 m), then h1 is the hall's place nearest its centroid ... on to the kitchen
    pos = {p["id"]: p["position"] for p in MAP["places"]}
    expect = sum(((pos[a][0] - pos[b][0]) ** 2 + (pos[a][1] - pos[b][1]) ** 2) ** 0.5
                 for a, b in zip(goal["path"][:-1], goal["path"][1:]))
    assert goal["path_length"] == pytest.approx(expect)


def test_goto_text_and_object_prediction(map_file, capsys):
    rc, out, _ = _run(capsys, map_file, "kitchen")
    assert rc == 0 and "room kit" in out and "candidates" in out
    rc, out, _ = _run(capsys, map_file, "cereal box", "--from", "h1")
    assert rc == 0 and "room kit most likely holds one" in out


def test_goto_search(map_file, capsys):
    rc, out, _ = _run(capsys, map_file, "cereal box", "--search", "--from", "h1", "--json")
    assert rc == 0
    ranked = json.loads(out)
    assert {r["id"] for r in ranked} == {"hall", "kit", "off", "ph1"}
    assert [r["score"] for r in ranked] == sorted((r["score"] for r in ranked), reverse=True)


def test_goto_known_object_instance(map_file, tmp_path, capsys):
    objects = tmp_path / "objects.json"
    objects.write_text(json.dumps([{"class": "chair", "position": [-3.0, 1.0], "orientation": -1.5707963, "room": "off"},
                                   {"class": "chair", "position": [4.5, 3.5]}]))
    rc, out, _ = _run(capsys, map_file, "chair 0", "--objects", objects, "--from", "k1", "--json")
    assert rc == 0
    goal = json.loads(out)
    assert goal["kind"] == "instance" and goal["instance_id"] == 0
    assert goal["pose"]["x"] == pytest.approx(-3.0) and goal["pose"]["y"] == pytest.approx(0.5)
    assert goal["goal_place"] == "o1" and goal["path"][0] == "k1"


def test_goto_errors(map_file, tmp_path, capsys):
    rc, _, err = _run(capsys, map_file, "kitchn")
    assert rc == 2 and "did you mean 'kitchen'" in err
    rc, _, err = _run(capsys, map_file, "kitchen", "--from", "nowhere")
    assert rc == 2 and "start place" in err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**MAP, "places": [{"id": "h1", "position": "here"}]}))
    rc, _, err = _run(capsys, bad, "kitchen")
    assert rc == 2 and "places[0].position" in err
    objs = tmp_path / "o.json"
    objs.write_text(json.dumps([{"class": "chair"}]))
    rc, _, err = _run(capsys, map_file, "chair", "--objects", objs)
    assert rc == 2 and "[0]" in err and "position" in err


def test_goto_object_endpoint_checked_against_a_grid(map_file, tmp_path, capsys):
    import numpy as np

    from semgraph.slam.map_io import write_map
    from semgraph.slam.occupancy_grid import OccupancyGrid

    values = np.zeros((100, 100), dtype=np.int8)  # 5 m x 5 m, 0.05 m cells, origin (-5, -2.5)
    values[:, int(2.2 / 0.05):] = 100  # wall at x >= -2.8 m: just behind the chair's front endpoint
    write_map(OccupancyGrid.from_ros(values, 0.05, (-5.0, -2.5, 0.0)), tmp_path / "grid.yaml")
    objects = tmp_path / "objects.json"
    objects.write_text(json.dumps([{"class": "chair", "position": [-3.2, 0.0], "orientation": 0.0}]))
    rc, out, _ = _run(capsys, map_file, "chair", "--objects", objects, "--json")
    assert rc == 0 and json.loads(out)["pose"]["x"] == pytest.approx(-2.7)  # no grid: straight in front
    rc, out, _ = _run(capsys, map_file, "chair", "--objects", objects, "--grid", tmp_path / "grid.yaml", "--json")
    assert rc == 0
    pose = json.loads(out)["pose"]
    assert pose["x"] < -2.8 - 0.2 and pose["side"] == "any"
    assert np.hypot(pose["x"] + 3.2, pose["y"]) == pytest.approx(0.5)
