"""g2o and TORO pose-graph files: parsing, information layouts, errors with line numbers, round trips."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from semgraph.slam.graph_io import (
    Edge2D,
    GraphFormatError,
    PoseGraphData,
    format_g2o,
    format_toro,
    g2o_upper_to_matrix,
    matrix_to_g2o_upper,
    matrix_to_toro,
    parse_graph_lines,
    read_g2o,
    read_graph,
    read_toro,
    toro_to_matrix,
    write_graph,
)

G2O = """# a comment
VERTEX_SE2 0 0 0 0
VERTEX_SE2 1 1.0 0.0 0.5
VERTEX_SE2 2 1.5 1.0 1.0
FIX 0
EDGE_SE2 0 1 1.0 0.0 0.5 10 1 2 20 3 30
EDGE_SE2 1 2 0.9 0.6 0.5 10 0 0 10 0 10
EDGE_SE2 0 2 1.4 1.1 1.0 5 0 0 5 0 5
"""

TORO = """VERTEX2 0 0 0 0
VERTEX2 1 1.0 0.0 0.5
EDGE2 0 1 1.0 0.0 0.5 10 1 20 30 2 3
"""


def test_g2o_information_layout():
    d = parse_graph_lines(G2O.splitlines(), "t.g2o")
    assert sorted(d.vertices) == [0, 1, 2] and d.fixed == {0}
    assert len(d.edges) == 3 and d.n_loop_closures == 1
    info = d.edges[0].information
    np.testing.assert_array_equal(info, [[10, 1, 2], [1, 20, 3], [2, 3, 30]])
    np.testing.assert_array_equal(d.edges[0].measurement, [1.0, 0.0, 0.5])
    assert d.edges[0].line == 6 and d.edges[0].is_odometry and not d.edges[2].is_odometry


def test_toro_information_layout_is_xx_xy_yy_tt_xt_yt():
    d = parse_graph_lines(TORO.splitlines(), "t.graph")
    np.testing.assert_array_equal(d.edges[0].information, [[10, 1, 2], [1, 20, 3], [2, 3, 30]])
    # the same matrix in both layouts
    m = d.edges[0].information
    np.testing.assert_array_equal(toro_to_matrix(matrix_to_toro(m)), m)
    np.testing.assert_array_equal(g2o_upper_to_matrix(matrix_to_g2o_upper(m)), m)
    assert matrix_to_toro(m) == [10, 1, 20, 30, 2, 3]


@pytest.mark.parametrize(
    "line, match",
    [
        ("EDGE_SE2 0 1 1.0 0.0 0.5 10 1 2 20 3", "needs 11 fields"),
        ("EDGE_SE2 0 1 1.0 zero 0.5 10 1 2 20 3 30", "'zero' is not a number"),
        ("EDGE_SE2 0 1 1.0 nan 0.5 10 1 2 20 3 30", "not finite"),
        ("EDGE_SE2 0 x 1.0 0 0.5 10 1 2 20 3 30", "not an integer"),
        ("EDGE_SE2 0 1 1.0 0 0.5 1 0 0 -1 0 1", "not positive definite"),
        ("EDGE_SE2 1 1 1.0 0 0.5 1 0 0 1 0 1", "itself"),
        ("VERTEX_SE2 1 2 3", "needs 4 fields"),
        ("VERTEX_SE2 0 2 3 4", "duplicate vertex id 0 \\(first defined on line 1\\)"),
        ("EDGE_SE2 0 7 1.0 0 0.5 1 0 0 1 0 1", "undefined vertex 7"),
    ],
)
def test_malformed_lines_name_file_and_line(line, match):
    text = ["VERTEX_SE2 0 0 0 0", "VERTEX_SE2 1 1 0 0", "", line]
    with pytest.raises(GraphFormatError, match=match) as info:
        parse_graph_lines(text, "bad.g2o")
    assert str(info.value).startswith("bad.g2o:4: ")
    assert info.value.line == 4 and isinstance(info.value, ValueError)


def test_unknown_tags_are_skipped_with_warning_or_error():
    text = ["VERTEX_SE2 0 0 0 0", "VERTEX_XY 5 1 2", "EDGE_SE2_XY 0 5 1 2 1 0 1", "VERTEX_SE2 1 1 0 0"]
    with pytest.warns(UserWarning, match="VERTEX_XY x1"):
        d = parse_graph_lines(text, "lm.g2o")
    assert d.skipped == {"VERTEX_XY": 1, "EDGE_SE2_XY": 1} and sorted(d.vertices) == [0, 1]
    with pytest.raises(GraphFormatError, match="lm.g2o:2: unsupported record type 'VERTEX_XY'"):
        parse_graph_lines(text, "lm.g2o", unknown="error")
    # in a strict dialect the other family's tags are unknown
    d = parse_graph_lines(TORO.splitlines(), "t", dialect="g2o", unknown="ignore")
    assert not d.vertices and d.skipped["EDGE2"] == 1


def test_round_trip_g2o_and_toro(tmp_path):
    d = parse_graph_lines(G2O.splitlines(), "t.g2o")
    for name in ("out.g2o", "out.graph"):
        p = tmp_path / name
        write_graph(d, p)
        back = read_graph(p)
        assert back.vertices.keys() == d.vertices.keys()
        for k in d.vertices:
            np.testing.assert_array_equal(back.vertices[k], d.vertices[k])
        for a, b in zip(back.edges, d.edges):
            assert (a.i, a.j) == (b.i, b.j)
            np.testing.assert_array_equal(a.measurement, b.measurement)
            np.testing.assert_array_equal(a.information, b.information)
    assert "FIX 0" in format_g2o(d) and "FIX" not in format_toro(d)
    assert read_toro(tmp_path / "out.graph").edges[0].information[0, 1] == 1
    assert read_g2o(tmp_path / "out.g2o").fixed == {0}


def test_gzip_input(tmp_path):
    p = tmp_path / "g.g2o.gz"
    with gzip.open(p, "wt") as fh:
        fh.write(G2O)
    assert len(read_graph(p).edges) == 3


def test_writer_rejects_dangling_edges():
    d = PoseGraphData(vertices={0: np.zeros(3)}, edges=[Edge2D(0, 1, np.zeros(3), np.eye(3))])
    with pytest.raises(ValueError, match="0->1"):
        format_g2o(d)


def test_vertex_id_beyond_64_bits_is_a_format_error():
    with pytest.raises(GraphFormatError, match=r"x\.g2o:2: .*out of range"):
        parse_graph_lines(["VERTEX_SE2 0 0 0 0", f"VERTEX_SE2 {2**64} 1 0 0"], source="x.g2o")
    data = parse_graph_lines([f"VERTEX_SE2 {2**64 - 1} 1 0 0"], source="x.g2o")
    assert 2**64 - 1 in data.vertices


@pytest.mark.parametrize("damage", ["truncate", "garble"])
def test_corrupt_gzip_names_file_and_line(tmp_path, damage):
    raw = gzip.compress("".join(f"VERTEX_SE2 {i} {i} 0 0\n" for i in range(3000)).encode())
    path = tmp_path / "broken.g2o.gz"
    path.write_bytes(raw[: len(raw) // 2] if damage == "truncate" else raw[:12] + b"\xff" * 40 + raw[52:])
    with pytest.raises(GraphFormatError, match=r"broken\.g2o\.gz:\d+: corrupt or truncated file") as exc:
        read_graph(path)
    assert exc.value.line >= 1
