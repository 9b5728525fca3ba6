"""benchmarks/intel_raw_log.py: the JSON -> CARMEN FLASER conversion, read back by semgraph.robot_logs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from semgraph.robot_logs import read_log
from tests.benchmark_scripts import load_benchmark

STAMPS = ("976052890.5", "976052890.25", "976052891.75")  # not in time order in the file
RAW = {"976052890.25": (0.0, 0.0, 0.0), "976052890.5": (0.4, 0.1, 0.2), "976052891.75": (0.9, 0.3, 0.5)}
COR = {"976052890.25": (0.1, -0.1, 0.05), "976052890.5": (0.45, 0.0, 0.3), "976052891.75": (1.0, 0.2, 0.7)}


def _ranges(k: int) -> list[float]:
    return [round(1.0 + 0.01 * i + 0.1 * k, 3) for i in range(180)]


def _write(tmp_path, *, raw_name="intel_gfs", cor_name="intel_corrected_log.json", bad_range=None):
    def doc(poses):
        out = {}
        for k, s in enumerate(STAMPS):
            x, y, t = poses[s]
            out[s] = {"range": _ranges(k), "theta": t, "x": x, "y": y}
        return {"map": out}

    cor = doc(COR)
    if bad_range is not None:
        cor["map"][bad_range]["range"][5] += 0.5
    (tmp_path / raw_name).write_text(json.dumps(doc(RAW)))
    (tmp_path / cor_name).write_text(json.dumps(cor))


def test_conversion_reads_back_with_corrected_reference_and_raw_odometry(tmp_path):
    mod = load_benchmark("intel_raw_log")
    _write(tmp_path)
    path = mod.write_carmen_log(tmp_path, tmp_path / "out.log")
    flaser = [ln for ln in path.read_text().splitlines() if ln.startswith("FLASER")]
    assert len(flaser) == 3
    log = read_log(path, min_distance=0.0, min_rotation=0.0)
    order = sorted(STAMPS, key=float)
    assert log.n_scans == 3
    np.testing.assert_allclose(log.scan_times, [float(s) for s in order])
    np.testing.assert_allclose(log.odometry_poses, [RAW[s] for s in order])
    np.testing.assert_allclose(log.reference_poses, [COR[s] for s in order])
    scans = [m for m in log.messages if m.kind == "laser_scan"]
    np.testing.assert_allclose(scans[0].ranges, _ranges(STAMPS.index(order[0])))
    assert len(scans[0].angles) == 180


def test_mismatched_ranges_raise(tmp_path):
    mod = load_benchmark("intel_raw_log")
    _write(tmp_path, bad_range="976052890.5")
    with pytest.raises(mod.SourceError, match=r"scan 976052890.5: the range arrays .* differ"):
        mod.write_carmen_log(tmp_path, tmp_path / "out.log")


def test_missing_file_and_bad_structure_raise(tmp_path):
    mod = load_benchmark("intel_raw_log")
    (tmp_path / "intel_gfs.json").write_text(json.dumps({"map": {}}))
    with pytest.raises(mod.SourceError, match="no intel_corrected_log"):
        mod.write_carmen_log(tmp_path, tmp_path / "out.log")
    assert mod.main(["--source", str(tmp_path), "-o", str(tmp_path / "res")]) == 2
    (tmp_path / "intel_corrected_log").write_text(json.dumps({"map": {"1.0": {"x": 0, "y": 0, "theta": 0}}}))
    with pytest.raises(mod.SourceError, match="non-empty object 'map'"):
        mod.write_carmen_log(tmp_path, tmp_path / "out.log")
    (tmp_path / "intel_gfs.json").write_text(json.dumps({"map": {"1.0": {"x": 0, "y": 0, "theta": 0, "range": [1.0]}}}))
    with pytest.raises(mod.SourceError, match=r"intel_corrected_log: scan 1.0: 'range' must be"):
        mod.write_carmen_log(tmp_path, tmp_path / "out.log")
