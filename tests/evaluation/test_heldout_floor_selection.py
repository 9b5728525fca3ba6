"""benchmarks/heldout_floor_selection.py: pooling of the held-out-floor folds (room-weighted) and the
lowest-log-loss rule, on fold files written here."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.benchmark_scripts import load_benchmark


def _module():
    return load_benchmark("heldout_floor_selection")


def _fold(path: Path, floor: str, n: int, per_variant: dict) -> Path:
    variants = {v: {"accuracy": a, "log_loss": ll, "ece": e, "n": n} for v, (a, ll, e) in per_variant.items()}
    data = {"tests": {"Stockholm": {"variants": variants,
                                    "per_sequence": [{"sequence": f"{floor}_cloudy_a1"}, {"sequence": f"{floor}_night_b"}]}},
            "models": {"floors": ["x", "y"], "geometry_classes": {"size": {"feature": "area", "thresholds": [9.0, 16.0, 24.0]}}},
            "mapper": {"place_evidence": "room"}}
    path.mkdir(parents=True)
    f = path / "eval_stockholm_to_stockholm.json"
    f.write_text(json.dumps(data))
    return f


def test_folds_are_pooled_by_rooms_and_the_lowest_log_loss_wins(tmp_path):
    mod = _module()
    a = _fold(tmp_path / "floor4_selected", "floor4", 10,
              {"full": (0.5, 1.0, 0.3), "evidence_per_room": (0.6, 0.8, 0.2)})
    b = _fold(tmp_path / "floor7_selected", "floor7", 30,
              {"full": (0.9, 0.4, 0.1), "evidence_per_room": (0.8, 0.5, 0.1)})
    rep = mod.summarise([a, b])
    pooled = rep["pooled"]["selected"]
    assert pooled["full"]["accuracy"] == pytest.approx((10 * 0.5 + 30 * 0.9) / 40)
    assert pooled["evidence_per_room"]["log_loss"] == pytest.approx((10 * 0.8 + 30 * 0.5) / 40)
    assert pooled["full"]["rooms"] == 40 and pooled["full"]["folds"] == ["floor4", "floor7"]
    assert rep["lowest_log_loss"]["selected"] == "full"            # 0.55 < 0.575
    md = mod.to_markdown(rep, "cmd")
    assert "| full (lowest log loss) | 40 |" in md and "area 9/16/24" in md


def test_paired_bootstrap_difference_and_standard_error():
    """The difference is the mean per-room log-loss difference; its standard error is zero for a constant
    difference and close to sd / sqrt(n) for n independent one-room clusters (analytic, not resampled)."""
    import numpy as np

    mod = _module()
    rng = np.random.default_rng(1)
    n = 400
    clusters = np.array([f"floor4/r{i}" for i in range(n)])
    base = rng.uniform(0.1, 2.0, n)                                   # log losses
    noisy = np.maximum(base + rng.normal(0.0, 1.0, n), 0.0)
    p = {"a": np.exp(-base), "b": np.exp(-(base + 0.25)), "c": np.exp(-noisy)}
    out = mod.paired_bootstrap(clusters, p, "a")
    assert out["a"] == {"difference": 0.0, "se": 0.0}
    assert out["b"]["difference"] == pytest.approx(0.25) and out["b"]["se"] == pytest.approx(0.0, abs=1e-12)
    assert out["c"]["difference"] == pytest.approx(float(np.mean(noisy - base)))
    assert out["c"]["se"] == pytest.approx(np.std(noisy - base, ddof=1) / np.sqrt(n), rel=0.15)
    # rooms of one true room move together: two clusters of 200 rooms are two draws, not 400
    two = np.array(["floor4/x"] * 200 + ["floor7/y"] * 200)
    split = mod.paired_bootstrap(two, {"a": np.exp(-base), "d": np.exp(-base - np.r_[np.full(200, 0.5), np.zeros(200)])}, "a")
    assert split["d"]["difference"] == pytest.approx(0.25) and split["d"]["se"] > 0.15
    assert mod.paired_bootstrap(clusters, {"a": np.exp(-base)}, "missing") == {}


def test_per_room_scores_are_read_from_the_sequences(tmp_path):
    mod = _module()
    f = _fold(tmp_path / "floor4_selected", "floor4", 2, {"full": (0.5, 1.0, 0.3)})
    d = json.loads(f.read_text())
    d["sequences"] = {"s / floor4_cloudy_a1": {"sequence": "floor4_cloudy_a1", "rooms": [
        {"true_room": "4-1PO-1", "p_true": {"full": 0.5, "evidence_per_room": 0.25}},
        {"true_room": "4-CR-1", "p_true": {"full": 1.0, "evidence_per_room": 0.5}},
        {"true_room": "4-CR-2"}]}}                      # written before p_true was stored: skipped
    f.write_text(json.dumps(d))
    clusters, p_true = mod._room_scores([f])
    assert clusters.tolist() == ["floor4/4-1PO-1", "floor4/4-CR-1"]
    import numpy as np
    np.testing.assert_allclose(p_true["evidence_per_room"], [0.25, 0.5])
    rep = mod.summarise([f])
    assert rep["paired_vs_lowest"]["selected"]["evidence_per_room"]["difference"] == pytest.approx(np.log(2))


def test_results_files_keep_each_variants_probability_of_the_true_category():
    from semgraph.evaluation.protocol.report import _compact

    result = {"classes": ["kitchen", "hallway"], "rooms": [
        {"room": "r1", "true_category": "hallway", "proba": {"full": [0.2, 0.8], "prior": [0.6, 0.4]}},
        {"room": "r2", "true_category": "lab", "proba": {"full": [0.5, 0.5], "prior": [0.6, 0.4]}}]}
    rows = _compact(result)["rooms"]
    assert rows[0]["p_true"] == {"full": 0.8, "prior": 0.4} and rows[0]["proba_full"] == [0.2, 0.8]
    assert rows[1]["p_true"] == {}                       # a category the map does not know: no score


def test_nested_selection_pools_the_other_sets_and_pairs_against_the_default():
    import numpy as np

    mod = load_benchmark("nested_selection")
    a = (np.array(["floor4/x", "floor4/y"]), {"full": np.array([0.5, 0.6]), "other": np.array([0.25, 1.0])})
    b = (np.array(["seq1/z"]), {"full": np.array([0.8]), "other": np.array([0.8]), "only_here": np.array([0.1])})
    ch = mod.pooled_choice([a, b])
    assert ch["rooms"] == 3 and ch["true_rooms"] == 3 and set(ch["variants"]) == {"full", "other"}
    assert ch["variants"]["full"]["log_loss"] == pytest.approx(-np.mean(np.log([0.5, 0.6, 0.8])))
    assert ch["variants"]["other"]["vs_default"] == pytest.approx(np.mean([np.log(2), np.log(0.6), 0.0]))
    assert ch["lowest"] == "full"                        # 0.476 < 0.536 nats
    report = {"sequences": {"Saarbrücken (trained on Stockholm) / seq1_cloudy1": {
        "sequence": "seq1_cloudy1", "rooms": [{"true_room": "1-CR-1", "p_true": {"full": 0.9}}, {"true_room": "1-BA-1"}]}}}
    clusters, p = mod.test_scores(report, "Saarbr")
    assert clusters.tolist() == ["seq1/1-CR-1"] and p["full"].tolist() == [0.9]


def _rooms_file(path: Path, floor: str, rows: list[tuple[str, dict]]) -> Path:
    data = {"sequences": {f"Stockholm / {floor}_a": {"sequence": f"{floor}_a",
                                                     "rooms": [{"true_room": t, "p_true": p} for t, p in rows]}}}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data))
    return path


def test_training_option_is_compared_room_by_room_and_adopted_only_beyond_2_se(tmp_path):
    import math

    mod = load_benchmark("heldout_training_option")
    base = [_rooms_file(tmp_path / f"b{i}.json", f, [("r1", {"full": 0.5}), ("r2", {"full": 0.5}), ("r3", {"full": 0.25})])
            for i, f in enumerate(("floor4", "floor5"))]
    opt = [_rooms_file(tmp_path / f"o{i}.json", f, [("r1", {"full": 0.5}), ("r2", {"full": 1.0}), ("r3", {"full": 0.5})])
           for i, f in enumerate(("floor4", "floor5"))]
    rep = mod.compare(opt, base, variants=("full",))
    full = rep["full"]
    assert full["n"] == 6 and full["clusters"] == 6  # floor/room clusters
    assert full["difference"] == pytest.approx(-(math.log(2) + math.log(2)) / 3)
    assert full["log_loss_default"] == pytest.approx((2 * math.log(2) + math.log(4)) / 3)
    md = mod.to_markdown({"command": "c", "option": "laser_stretch=1.5", "baseline_files": ["b"], "variants": rep})
    assert "| full | 6 |" in md and "Outcome: **adopt**" in md  # every true room better: SE well below the gain
    other = [_rooms_file(tmp_path / "x.json", "floor4", [("r1", {"full": 0.5})])]
    with pytest.raises(SystemExit, match="same mapped rooms"):
        mod.compare(other, base[:1], variants=("full",))


def test_a_fold_trained_in_another_building_is_its_own_group_and_pooled_with_the_floor_folds(tmp_path):
    """The building fold (trained on Saarbrücken, run on Stockholm) is not mixed into the floor folds' pool:
    it is reported alone and in a ``floors+building`` pool that weighs its rooms like the floor folds'."""
    mod = _module()
    a = _fold(tmp_path / "floor4_selected", "floor4", 10, {"full": (0.5, 1.0, 0.3), "room_extent_only": (0.6, 0.9, 0.2)})
    b = _fold(tmp_path / "building_saarbrucken", "floor4", 30, {"full": (0.4, 1.2, 0.3), "room_extent_only": (0.7, 0.6, 0.1)})
    d = json.loads(b.read_text())
    d["models"]["building"] = "Saarbrucken"
    d["tests"] = {"Stockholm (trained on Saarbrucken seq1, seq2)": d["tests"]["Stockholm"]}
    b.write_text(json.dumps(d))
    rep = mod.summarise([a, b])
    assert set(rep["pooled"]) == {"selected", "building", "floors+building"}
    assert rep["pooled"]["selected"]["full"]["rooms"] == 10 and rep["pooled"]["building"]["full"]["rooms"] == 30
    assert rep["pooled"]["floors+building"]["room_extent_only"]["log_loss"] == pytest.approx((10 * 0.9 + 30 * 0.6) / 40)
    assert rep["lowest_log_loss"] == {"selected": "room_extent_only", "building": "room_extent_only",
                                      "floors+building": "room_extent_only"}
    md = mod.to_markdown(rep, "cmd")
    assert "## Building fold: trained on Saarbrücken" in md and "| floor4 | Saarbrucken x, y |" in md


def test_tiny_probabilities_survive_the_results_files_rounding():
    """The results file rounds every float to 5 decimals; a true category given 3e-7 must still be read back as
    3e-7 (15.0 nats), not as 0 (34.5 nats under the 1e-15 floor) -- the paired comparisons between files
    depend on it."""
    import numpy as np

    from semgraph.evaluation.protocol.report import _compact, _round_floats

    mod = _module()
    result = {"classes": ["kitchen", "hallway"], "sequence": "floor4_a", "rooms": [
        {"room": "r1", "true_room": "4-CR-1", "true_category": "hallway",
         "proba": {"full": [1 - 3e-7, 3e-7], "prior": [0.6, 0.4]}}]}
    stored = _round_floats({"sequences": {"s / floor4_a": _compact(result)}})
    row = stored["sequences"]["s / floor4_a"]["rooms"][0]
    assert row["p_true"]["full"] == 0.0                         # what the rounding does to the plain value
    clusters, p = mod.report_room_scores(stored, variants=None)
    assert clusters.tolist() == ["floor4/4-CR-1"]
    np.testing.assert_allclose(p["full"], [3e-7], rtol=1e-4)
    np.testing.assert_allclose(p["prior"], [0.4], rtol=1e-4)
    old = {"sequences": {"s / floor4_a": {**_compact(result), "rooms": [{k: v for k, v in row.items() if k != "log_p_true"}]}}}
    assert mod.report_room_scores(old, variants=None)[1]["full"].tolist() == [0.0]     # older files: p_true as stored
