"""``semgraph slam``: optimise a g2o / TORO file, batch or incremental, robust kernels, errors."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from semgraph.commands import slam as slam_cmd
from semgraph.slam.alignment import rms_position_difference, wrap_angle
from semgraph.slam.graph_io import GraphFormatError, read_graph


def _run(argv):
    parser = argparse.ArgumentParser(prog="semgraph")
    sub = parser.add_subparsers(dest="command")
    slam_cmd.register(sub)
    args = parser.parse_args(["slam", *argv])
    return args.func(args)


def _rel(a, b):
    c, s = np.cos(a[2]), np.sin(a[2])
    d = b[:2] - a[:2]
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], wrap_angle(b[2] - a[2])])


@pytest.fixture()
def noisy_loop(tmp_path):
    """A 16-pose circle written as g2o with noisy odometry initial values, one loop closure and FIX 0."""
    rng = np.random.default_rng(1)
    n = 16
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    truth = np.column_stack([3 * np.cos(th), 3 * np.sin(th), wrap_angle(th + np.pi / 2)])
    lines = []
    pose = truth[0].copy()
    est = [pose.copy()]
    odo = []
    for i in range(n - 1):
        z = _rel(truth[i], truth[i + 1]) + rng.normal(0, [0.05, 0.05, 0.03])
        odo.append(z)
        c, s = np.cos(pose[2]), np.sin(pose[2])
        pose = np.array([pose[0] + c * z[0] - s * z[1], pose[1] + s * z[0] + c * z[1], wrap_angle(pose[2] + z[2])])
        est.append(pose)
    for i, p in enumerate(est):
        lines.append(f"VERTEX_SE2 {i} {p[0]} {p[1]} {p[2]}")
    lines.append("FIX 0")
    info = "400 0 0 400 0 1111"
    for i, z in enumerate(odo):
        lines.append(f"EDGE_SE2 {i} {i + 1} {z[0]} {z[1]} {z[2]} {info}")
    zl = _rel(truth[n - 1], truth[0])
    lines.append(f"EDGE_SE2 {n - 1} 0 {zl[0]} {zl[1]} {zl[2]} {info}")
    path = tmp_path / "loop.g2o"
    path.write_text("\n".join(lines) + "\n")
    return path, truth, np.array(est)


@pytest.mark.parametrize("extra", [[], ["--incremental"], ["--robust", "cauchy", "--method", "lm"]])
def test_cli_optimises_and_reports(noisy_loop, tmp_path, capsys, extra):
    path, truth, init = noisy_loop
    out = tmp_path / "out.g2o"
    assert _run([str(path), "-o", str(out), *extra]) == 0
    text = capsys.readouterr().out
    assert "16 poses, 16 edges (1 loop closures)" in text
    initial = float(text.split("initial error:")[1].split()[0])
    final = float(text.split("final error:")[1].split()[0])
    assert final < 0.2 * initial
    assert "time:" in text and f"wrote {out}" in text
    result = read_graph(out)
    assert result.fixed == {0} and len(result.edges) == 16
    _, est = result.poses_array()
    assert rms_position_difference(est, truth) < 0.5 * rms_position_difference(init, truth)


def test_cli_writes_toro_and_rejects_bad_files(noisy_loop, tmp_path):
    path, _, _ = noisy_loop
    out = tmp_path / "out.graph"
    assert _run([str(path), "-o", str(out)]) == 0
    assert out.read_text().startswith("VERTEX2 0 ")
    bad = tmp_path / "bad.g2o"
    bad.write_text("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0\n")
    with pytest.raises(GraphFormatError, match="bad.g2o:2:"):
        _run([str(bad), "-o", str(tmp_path / "x.g2o")])


@pytest.mark.parametrize("extra", [[], ["--incremental"]])
def test_cli_empty_graph_is_a_clear_error(tmp_path, extra):
    from semgraph.cli import CLIError

    empty = tmp_path / "empty.g2o"
    empty.write_text("# nothing here\n")
    with pytest.raises(CLIError, match="empty.g2o: the graph has no vertices"):
        _run([str(empty), "-o", str(tmp_path / "x.g2o"), *extra])
