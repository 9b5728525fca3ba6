"""`semgraph query` and `semgraph explain` on semantic-map JSON files (through semgraph.cli.main)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from semgraph.cli import main
from semgraph.conceptual import load_map

STORY = str(Path(__file__).resolve().parents[2] / "semgraph" / "data" / "maps" / "office_story.json")


def test_query_text(capsys):
    assert main(["query", STORY, "P(kitchen | room2)"]) == 0
    out = capsys.readouterr().out.strip()
    expected = load_map(STORY).query("P(kitchen | room2)")
    assert out.startswith("P(kitchen | room2) = ")
    assert float(out.split("=")[-1]) == pytest.approx(expected, rel=1e-5)
    assert expected > 0.4


def test_query_several_and_distributions(capsys):
    assert main(["query", STORY, "P(room3)", "MAP", "E(computer in room3)"]) == 0
    out = capsys.readouterr().out
    assert "P(room3):\n" in out and "professors_office" in out
    assert "MAP:\n" in out and "room2" in out and "kitchen" in out
    assert "E(computer in room3) = " in out


def test_query_json(capsys):
    assert main(["query", STORY, "--json", "P(kitchen | room2)", "P(room3)", "MAP",
                 "P(ph1 leads_to single_office)"]) == 0
    data = json.loads(capsys.readouterr().out)
    cmap = load_map(STORY)
    assert [d["query"] for d in data] == ["P(kitchen | room2)", "P(room3)", "MAP", "P(ph1 leads_to single_office)"]
    assert data[0]["value"] == pytest.approx(cmap.query("P(kitchen | room2)"))
    assert data[1]["map"] == "professors_office" and data[1]["variable"] == "room3.category"
    assert sum(data[1]["distribution"].values()) == pytest.approx(1.0)
    assert data[2]["map_labels"] == cmap.map_labels()
    assert data[3]["value"] == pytest.approx(cmap.placeholder_categories("ph1")["single_office"])


def test_what_if_query_does_not_change_the_file(capsys, tmp_path):
    f = tmp_path / "m.json"
    f.write_text(Path(STORY).read_text())
    before = f.read_text()
    assert main(["query", str(f), "--json", "P(room3 = professors_office | room3.computer = 3)"]) == 0
    assert 0.0 <= json.loads(capsys.readouterr().out)[0]["value"] <= 1.0
    assert f.read_text() == before


@pytest.mark.parametrize("query, fragment", [
    ("P(kitchn | room2)", "did you mean 'kitchen'"),
    ("P(kitchen | room22)", "no room 'room22'"),
    ("P(kitchen room2", "cannot parse"),
    ("P(room3.size = huge)", "no value of property 'size' 'huge'"),
])
def test_bad_query_exits_2_with_one_line(capsys, query, fragment):
    assert main(["query", STORY, query]) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("semgraph query: error: ") and fragment in lines[0]


def test_query_bad_file_exits_2(capsys, tmp_path):
    f = tmp_path / "bad.json"
    f.write_text('{"rooms": [{"id": "r1"}, {"id": "r1"}]}')
    assert main(["query", str(f), "P(r1)"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.json: rooms[1].id: duplicate room id 'r1'" in err
    assert main(["query", str(tmp_path / "none.json"), "P(r1)"]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_query_with_ontology_override(capsys, tmp_path):
    f = tmp_path / "home.json"
    f.write_text(json.dumps({"rooms": [{"id": "r"}], "objects": [{"room": "r", "class": "bed", "detected": 1}]}))
    assert main(["query", str(f), "--ontology", "home", "P(bedroom | r)", "MAP"]) == 0
    out = capsys.readouterr().out
    assert float(out.splitlines()[0].split("=")[-1]) > 1.5 / 8  # above the uniform prior of 8 categories
    assert out.splitlines()[1].startswith("MAP = r") and out.splitlines()[1].split()[-1] == "bedroom"


def test_explain_text_and_json(capsys):
    assert main(["explain", STORY, "room3"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("room room3: professors_office")
    assert "computer (asserted)" in out and "neighbour hall" in out and "category prior" in out
    assert main(["explain", STORY, "room1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["room"] == "room1" and data["map"] == load_map(STORY).map_labels()["room1"]
    assert {s["kind"] for s in data["sources"]} >= {"prior", "property", "object", "connectivity"}


def test_explain_unknown_room_exits_2(capsys):
    assert main(["explain", STORY, "room9"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no room 'room9'" in err and "did you mean" in err
