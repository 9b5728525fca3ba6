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
