"""Guard rails of the model readers: absurd declared sizes fail fast with a FormatError naming the
file and line, before anything large is allocated."""

from __future__ import annotations

import pytest

from semgraph.chaingraph import FormatError, read_fg, read_uai
from semgraph.chaingraph.formats._tokens import MAX_CARDINALITY
from semgraph.cli import main


def test_uai_with_five_million_state_variables_fails_fast(tmp_path):
    text = "MARKOV\n5\n1000000 1000000 1000000 1000000 1000000\n0\n"
    assert len(text) == 51
    p = tmp_path / "huge.uai"
    p.write_text(text)
    with pytest.raises(FormatError) as info:
        read_uai(p)
    msg = str(info.value)
    assert "huge.uai" in msg and ":3" in msg and f"<= {MAX_CARDINALITY}" in msg


def test_uai_total_states_limit(tmp_path):
    n = 120
    p = tmp_path / "many.uai"
    p.write_text(f"MARKOV\n{n}\n" + " ".join([str(MAX_CARDINALITY)] * n) + "\n0\n")
    with pytest.raises(FormatError, match="states in all") as info:
        read_uai(p)
    assert "many.uai" in str(info.value)


def test_uai_huge_table_rejected_before_reading_entries(tmp_path):
    p = tmp_path / "t.uai"
    p.write_text("MARKOV\n2\n10000 10000\n1\n2 0 1\n100000000\n0.5\n")
    with pytest.raises(FormatError, match="limit of") as info:
        read_uai(p)
    assert info.value.line == 6


def test_tiny_fg_claiming_a_huge_table_fails_fast(tmp_path):
    p = tmp_path / "huge.fg"
    p.write_text("1\n\n2\n0 1\n10000 10000\n0\n")
    assert len(p.read_text()) < 30
    with pytest.raises(FormatError, match="limit of") as info:
        read_fg(p)
    assert "huge.fg" in str(info.value) and info.value.line == 5


def test_fg_total_table_entries_limit(tmp_path, monkeypatch):
    from semgraph.chaingraph.formats import libdai

    monkeypatch.setattr(libdai, "MAX_TOTAL_TABLE_ENTRIES", 250)  # the rule, at a size a test can afford
    k = 3
    blocks = [f"2\n{2 * i} {2 * i + 1}\n10 10\n0\n" for i in range(k)]
    p = tmp_path / "many.fg"
    p.write_text(f"{k}\n\n" + "\n".join(blocks))
    with pytest.raises(FormatError, match="in all"):
        read_fg(p)


def test_cli_reports_the_limit_as_one_error_line(tmp_path, capsys):
    p = tmp_path / "huge.uai"
    p.write_text("MARKOV\n5\n1000000 1000000 1000000 1000000 1000000\n0\n")
    rc = main(["infer", str(p), "-o", str(tmp_path / "o.MAR")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert err[-1].startswith("semgraph infer: error:") and "huge.uai" in err[-1]
    assert not (tmp_path / "o.MAR").exists()
