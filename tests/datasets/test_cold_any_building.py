"""A new building of the COLD layout dropped into the data root works without code changes (issue 10)."""

from __future__ import annotations

import json

import pytest

from semgraph.cli import main
from semgraph.datasets import cold
from semgraph.ontology.learning import COLD_TO_OFFICE, COLD_UNCATEGORISED, UnmappedCategoryError, cold_category
from tests.cold_synthetic import write_building


@pytest.fixture(scope="module")
def synroot(tmp_path_factory):
    return write_building(tmp_path_factory.mktemp("data"))


@pytest.fixture
def use_root(synroot, monkeypatch, tmp_path):
    monkeypatch.setenv("SEMGRAPH_DATA", str(synroot))
    monkeypatch.setenv("SEMGRAPH_CACHE", str(synroot / "cache"))
    return synroot


def test_loaders_find_the_building_and_its_map_naming_from_the_folders(use_root):
    assert cold.list_buildings() == ["Testville"]
    assert cold.list_sequences("testville") == ["partA_run1", "partA_run2", "partB_run1", "partB_run2"]
    assert cold.list_groundtruth("Testville") == ["partA", "partB"]
    assert cold.groundtruth_key("Testville", "partB_run2") == "partB"
    assert cold.groundtruth_key("Testville", "partA") == "partA"
    with pytest.raises(ValueError, match="maps: partA, partB"):
        cold.groundtruth_key("Testville", "partC_run1")
    with pytest.raises(ValueError, match="found under the data root: Testville"):
        cold.list_sequences("Stockholm")
    m = cold.load_topomap("Testville", "partA_run1")
    gt = cold.load_groundtruth("Testville", "partA")
    assert set(m.node_room.values()) <= set(gt.rooms) | {"0-UN-0"}


def test_every_cold_code_is_mapped_or_documented():
    for code in cold.CODE_NAMES:
        assert (code in COLD_TO_OFFICE) != (code in COLD_UNCATEGORISED), code
    assert cold_category("LO") == "double_office" and cold_category("PT") is None
    with pytest.raises(UnmappedCategoryError, match="'XYZ'.*COLD_TO_OFFICE"):
        cold_category("XYZ", "somewhere")


@pytest.mark.slow
def test_run_and_eval_on_the_new_building(use_root, tmp_path, capsys):
    out = tmp_path / "run"
    args = ["--train", "Testville", "--train-floors", "partA", "--quiet", "--no-figures"]
    assert main(["run", *args, "--building", "Testville", "--sequence", "partB_run1", "--max-steps", "60",
                 "--train-places", "40", "-o", str(out)]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["models"]["building"] == "Testville" and rep["models"]["floors"] == ["partA"]
    assert rep["sequence"]["rooms"], "the first 60 steps map the corridor at least"
    assert rep["inputs"]["maps"].startswith("REAL")
    res = tmp_path / "eval"
    assert main(["eval", "--max-steps", "60", "--per-map", "1", "--workers", "1", *args, "--test", "Testville",
                 "-o", str(res)]) == 0
    stem = "eval_testville_to_testville"
    data = json.loads((res / f"{stem}.json").read_text())
    (name,) = data["tests"]
    assert name.startswith("Testville (trained on Testville partA)")
    assert all(k.split(" / ")[1].startswith("partB") for k in data["sequences"])  # training map left out
    assert data["worlds"][name] == "independent"
    assert "--train Testville" in data["command"] and "--test Testville" in data["command"]
    capsys.readouterr()


def test_an_unmapped_code_fails_loudly_naming_it(use_root, tmp_path, capsys):
    labels = use_root / "cold" / "cold-groundtruth" / "Testville" / "groundtruth" / "partB" / "labels.json"
    data = json.loads(labels.read_text())
    backup = labels.read_text()
    data["rooms"]["2-XQ-1"] = data["rooms"]["2-BA-1"]
    labels.write_text(json.dumps(data))
    try:
        code = main(["run", "--train", "Testville", "--train-floors", "partA", "--building", "Testville",
                     "--sequence", "partB_run1", "--max-steps", "5", "--train-places", "40", "--quiet", "--no-figures",
                     "-o", str(tmp_path / "x")])
        err = capsys.readouterr().err
        assert code == 2 and "'XQ'" in err and "2-XQ-1" in err
    finally:
        labels.write_text(backup)
