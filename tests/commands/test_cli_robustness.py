"""The CLI turns every library error into one clear line and a non-zero exit (``--debug``: traceback);
default output names next to the input; the segmentation colour preview."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from semgraph.cli import main, output_next_to


def _huge_png(path, side=60000):
    """A tiny PNG whose header declares side x side pixels (3.6e9 > OpenCV's 2^30 limit)."""
    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", side, side, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64))
                     + chunk(b"IEND", b""))
    return path


def test_segment_huge_image_header_is_one_clear_line(tmp_path, capsys):
    png = _huge_png(tmp_path / "huge.png")
    assert main(["segment", str(png), "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "huge.png" in err and "too large" in err


def test_unexpected_error_one_line_and_debug_traceback(tmp_path, capsys, monkeypatch):
    import semgraph.commands.query as q

    def boom(args):
        raise TypeError("unsupported operand")

    monkeypatch.setattr(q, "run", boom)
    mp = tmp_path / "m.json"
    mp.write_text("{}")
    assert main(["query", str(mp), "P(x)"]) == 2
    err = capsys.readouterr().err
    assert "semgraph query: error: TypeError: unsupported operand" in err and "Traceback" not in err
    assert "--debug" in err
    with pytest.raises(TypeError):
        main(["--debug", "query", str(mp), "P(x)"])


@pytest.mark.parametrize("exc, text", [(MemoryError(), "out of memory"),
                                       (RecursionError("maximum recursion depth exceeded"), "nested too deeply"),
                                       (KeyError("rooms"), "missing key 'rooms'")])
def test_error_kinds(exc, text, tmp_path, capsys, monkeypatch):
    import semgraph.commands.query as q

    def boom(args):
        raise exc

    monkeypatch.setattr(q, "run", boom)
    assert main(["query", str(tmp_path / "m.json"), "P(x)"]) == 2
    err = capsys.readouterr().err
    assert text in err and "Traceback" not in err


def test_huge_ontology_is_refused_naming_the_key(tmp_path, capsys):
    from semgraph.ontology import OntologyError, load_ontology

    cats = "\n".join(f"  c{i}: {{}}" for i in range(20000))
    f = tmp_path / "huge.yaml"
    f.write_text(f"name: huge\ncategories:\n{cats}\n")
    with pytest.raises(OntologyError, match=r"huge.yaml:\d+: categories: 20000 categories .* limit of 2000"):
        load_ontology(f)
    vals = ", ".join(f"v{i}" for i in range(1500))
    g = tmp_path / "vals.yaml"
    g.write_text(f"name: v\ncategories: {{a: {{}}, b: {{}}}}\nproperties:\n  shape:\n    values: [{vals}]\n"
                 "    default: {}\n")
    with pytest.raises(OntologyError, match=r"properties.shape.values: 1500 values exceed the limit"):
        load_ontology(g)


def test_output_next_to():
    assert str(output_next_to("/d/intel.g2o", "optimised")) == "/d/intel_optimised.g2o"
    assert str(output_next_to("/d/intel.g2o.gz", "optimised")) == "/d/intel_optimised.g2o"
    assert str(output_next_to("/d/m.yaml", "rooms", ".png")) == "/d/m_rooms.png"
    assert str(output_next_to("/d/model", "x", ".MAR")) == "/d/model_x.MAR"


def test_segment_default_output_and_colour_preview(tmp_path, capsys):
    import cv2

    img = np.zeros((80, 120), np.uint8)
    img[5:75, 5:55] = 255
    img[5:75, 65:115] = 255
    img[35:45, 55:65] = 255  # a door between the two rooms
    png = tmp_path / "plan.png"
    cv2.imwrite(str(png), img)
    assert main(["segment", str(png), "--resolution", "0.1"]) == 0
    labels = cv2.imread(str(tmp_path / "plan_rooms.png"), cv2.IMREAD_UNCHANGED)
    prev = cv2.imread(str(tmp_path / "plan_rooms_preview.png"), cv2.IMREAD_COLOR)
    assert labels.dtype == np.uint16 and labels.max() >= 2
    assert prev.shape == (80, 120, 3)
    # each room one colour, different rooms different colours; obstacles dark
    colours = {lab: {tuple(c) for c in prev[labels == lab]} for lab in range(1, int(labels.max()) + 1)}
    assert all(len(c) == 1 for c in colours.values())
    assert len({next(iter(c)) for c in colours.values()}) == len(colours)
    assert tuple(prev[0, 0]) == (60, 60, 60)
    assert "plan_rooms_preview.png" in capsys.readouterr().out


def test_slam_and_infer_default_outputs(tmp_path, capsys):
    g = tmp_path / "tiny.g2o"
    g.write_text("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_SE2 2 2 0 0\n"
                 "EDGE_SE2 0 1 1 0 0 100 0 0 100 0 100\nEDGE_SE2 1 2 1 0 0 100 0 0 100 0 100\n"
                 "EDGE_SE2 0 2 2 0 0 100 0 0 100 0 100\n")
    assert main(["slam", str(g)]) == 0
    assert (tmp_path / "tiny_optimised.g2o").is_file()
    assert f"wrote {tmp_path / 'tiny_optimised.g2o'}" in capsys.readouterr().out
    u = tmp_path / "m.uai"
    u.write_text("MARKOV\n2\n2 2\n2\n1 0\n2 0 1\n2\n 0.4 0.6\n4\n 0.9 0.1 0.2 0.8\n")
    assert main(["infer", str(u), "--no-evid"]) == 0
    assert (tmp_path / "m_semgraph.MAR").read_text().startswith("MAR")


def test_eval_default_output_is_a_fresh_folder(tmp_path, monkeypatch):
    from semgraph.cli import fresh_folder

    monkeypatch.chdir(tmp_path)
    a = fresh_folder("semgraph-eval")
    a.mkdir()
    b = fresh_folder("semgraph-eval")
    assert a != b and not b.exists() and a.parent == b.parent == type(a)(".")
    assert a.name.startswith("semgraph-eval-")
