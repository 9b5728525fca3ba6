"""The scripts in examples/ run and report what they promise (each is run as a user would run it)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(script: str, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(EXAMPLES.parent) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def test_every_example_is_run_by_this_file():
    tested = {"pose_graph_intel.py", "conceptual_map_session.py", "bp_on_uai.py"}
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested


@pytest.mark.realdata
def test_pose_graph_intel_example(data_path):
    data_path("posegraphs", "python-graphslam", "input_INTEL.g2o")  # skips with a reason when absent
    r = _run("pose_graph_intel.py")
    assert r.returncode == 0, r.stderr
    assert "converged: yes" in r.stdout
    rms = float(r.stdout.split("optimum:")[1].split("m")[0])
    assert rms < 0.01  # metres, against python-graphslam's optimum (an independent optimiser)


def test_conceptual_map_session_example(tmp_path):
    r = _run("conceptual_map_session.py", str(tmp_path))
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "room1: most likely hallway" in out and "room3: most likely kitchen" in out
    assert "reloaded map gives the same posteriors: yes" in out
    assert (tmp_path / "session_map.json").is_file()


def test_bp_on_uai_example_reports_bp_against_exact():
    r = _run("bp_on_uai.py")
    assert r.returncode == 0, r.stderr
    assert "converged yes" in r.stdout
    err = float(r.stdout.split("over all variables and states:")[1].split()[0])
    assert 0.0 < err < 0.1  # loopy BP on a 4 x 4 grid is close to, but not exactly, the exact marginals


def test_bp_on_uai_example_names_a_missing_file(tmp_path):
    r = _run("bp_on_uai.py", str(tmp_path / "missing.uai"))
    assert r.returncode == 2 and "cannot read" in r.stderr and "Traceback" not in r.stderr
