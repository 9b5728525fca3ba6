"""``semgraph infer``: the UAI-style solver command (file IO, errors, summary, exit codes)."""

from __future__ import annotations

import string
import subprocess
import sys
import types

import numpy as np
import pytest

from semgraph.chaingraph.factor_graph import FactorGraph
from semgraph.chaingraph.formats import read_fg, read_libdai_out, read_mar, read_uai, write_fg, write_uai
from semgraph.chaingraph.result import InconsistentEvidenceError, InferenceResult, NonConvergenceWarning
from semgraph.cli import main

# A chain x0 - x1 - x2 (a tree, so BP is exact) with asymmetric tables.
CHAIN_UAI = """MARKOV
3
2 3 2
4
1 0
2 0 1
2 1 2
1 2

2 0.3 0.7
6 0.2 0.5 0.3 0.6 0.1 0.3
6 0.9 0.1 0.4 0.6 0.25 0.75
2 0.5 1.5
"""

# A frustrated binary 3-cycle with strong couplings (loopy BP oscillates without damping).
LOOP_UAI = """MARKOV
3
2 2 2
6
1 0
1 1
1 2
2 0 1
2 1 2
2 0 2
2 0.8 0.2
2 0.3 0.7
2 0.6 0.4
4 0.01 1 1 0.01
4 0.01 1 1 0.01
4 0.01 1 1 0.01
"""


def brute_force(graph: FactorGraph, mode: str = "sum") -> dict[str, np.ndarray]:
    """Marginals by enumerating the joint (tiny graphs only)."""
    names = graph.variable_names
    letters = {n: string.ascii_letters[i] for i, n in enumerate(names)}
    ops, subs = [], []
    for f in graph.factors.values():
        ops.append(f.table)
        subs.append("".join(letters[v] for v in f.variable_names))
    for n in names:
        vec = graph.unary_evidence(n)
        if vec is not None:
            ops.append(vec)
            subs.append(letters[n])
    joint = np.einsum(",".join(subs) + "->" + "".join(letters[n] for n in names), *ops)
    if joint.sum() == 0:
        raise InconsistentEvidenceError("zero probability")
    out = {}
    for i, n in enumerate(names):
        axes = tuple(j for j in range(len(names)) if j != i)
        m = joint.max(axis=axes) if mode == "max" else joint.sum(axis=axes)
        out[n] = m / m.sum()
    return out


@pytest.fixture
def brute_engine(monkeypatch):
    """Install a brute-force ``semgraph.chaingraph.inference.infer`` (same signature as the engine) so
    the command's plumbing is tested independently of BP. ``calls`` records the keyword arguments;
    ``converged`` sets the flag the fake reports."""
    state = types.SimpleNamespace(calls=[], converged=True)

    def infer(graph, method="auto", *, mode="sum", schedule="parallel", damping=0.0, tol=1e-9,
              max_iter=10000, time_limit=None, init=None):
        state.calls.append({"method": method, "mode": mode, "schedule": schedule, "damping": damping, "tol": tol,
                            "max_iter": max_iter, "time_limit": time_limit})
        marg = brute_force(graph, mode)
        if not state.converged:
            import warnings

            warnings.warn("did not converge", NonConvergenceWarning, stacklevel=2)
        return InferenceResult(marginals=marg, iterations=7 if method != "exact" else 1,
                               residual=1e-3 if not state.converged else 0.0, converged=state.converged,
                               method="bp" if method != "exact" else "exact")

    module = types.ModuleType("semgraph.chaingraph.inference")
    module.infer = infer
    monkeypatch.setitem(sys.modules, "semgraph.chaingraph.inference", module)
    return state


@pytest.fixture
def engine():
    """The real inference engine (a failing import is a test failure, not a skip)."""
    import semgraph.chaingraph.inference as inference

    return inference


def _model(tmp_path, text=CHAIN_UAI, name="chain.uai"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _run(capsys, *argv):
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _assert_one_line_error(rc, err, *fragments):
    assert rc == 2
    lines = err.strip().splitlines()
    errors = [line for line in lines if "error:" in line]
    assert len(errors) == 1 and errors[0] == lines[-1], err  # one error line, last (after any summary)
    assert lines[-1].startswith("semgraph infer: error: "), err
    assert "Traceback" not in err
    for frag in fragments:
        assert frag in lines[-1], err


# ====================================================================== bad input -> exit 2
def test_help_lists_options(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["infer", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--evid", "--method", "--schedule", "--mode", "--damping", "--tol", "--max-iter", "--time-limit", "-o"):
        assert opt in out


def test_missing_model(tmp_path, capsys):
    rc, _, err = _run(capsys, "infer", tmp_path / "nope.uai", "-o", tmp_path / "o.MAR")
    _assert_one_line_error(rc, err, "model file not found", "nope.uai")


def test_malformed_model_names_file_and_line(tmp_path, capsys):
    bad = _model(tmp_path, CHAIN_UAI.replace("6 0.2 0.5 0.3 0.6 0.1 0.3", "5 0.2 0.5 0.3 0.6 0.1"), "bad.uai")
    rc, _, err = _run(capsys, "infer", bad, "-o", tmp_path / "o.MAR")
    _assert_one_line_error(rc, err, "bad.uai:11:", "expected 6 table entries for factor 1")
    assert not (tmp_path / "o.MAR").exists()


def test_malformed_fg(tmp_path, capsys):
    p = tmp_path / "bad.fg"
    p.write_text("1\n\n2\n0 1\n2 2\n1\n9 1.0\n")
    rc, _, err = _run(capsys, "infer", p, "-o", tmp_path / "o.MAR")
    _assert_one_line_error(rc, err, "bad.fg:7:", "out of range")


def test_unknown_extension(tmp_path, capsys):
    p = tmp_path / "model.bif"
    p.write_text("network x {}")
    rc, _, err = _run(capsys, "infer", p, "-o", tmp_path / "o.MAR")
    _assert_one_line_error(rc, err, "unknown model format '.bif'")


def test_bad_evidence(tmp_path, capsys):
    model = _model(tmp_path)
    (tmp_path / "chain.uai.evid").write_text("1 1 3\n")  # x1 has 3 states: value 3 is out of range
    rc, _, err = _run(capsys, "infer", model, "-o", tmp_path / "o.MAR")
    _assert_one_line_error(rc, err, "chain.uai.evid:1:", "value of variable 1 must be <= 2")
    rc, _, err = _run(capsys, "infer", model, "--evid", tmp_path / "missing.evid", "-o", tmp_path / "o.MAR")
    _assert_one_line_error(rc, err, "evidence file not found")


@pytest.mark.parametrize(
    "option,value,fragment",
    [("--damping", "1.0", "--damping"), ("--damping", "-0.1", "--damping"), ("--damping", "nan", "--damping"),
     ("--tol", "0", "--tol"), ("--max-iter", "0", "--max-iter"), ("--time-limit", "-1", "--time-limit")],
)
def test_bad_options(tmp_path, capsys, option, value, fragment):
    rc, _, err = _run(capsys, "infer", _model(tmp_path), option, value, "-o", tmp_path / "o.MAR")
    _assert_one_line_error(rc, err, fragment)


@pytest.mark.parametrize("option", ["--exact-budget", "--exact-work"])
@pytest.mark.parametrize("value", ["-1", "inf", "nan", "1e30"])
def test_bad_exact_budget(tmp_path, capsys, option, value):
    rc, _, err = _run(capsys, "infer", _model(tmp_path), option, value, "-o", tmp_path / "o.MAR")
    _assert_one_line_error(rc, err, option)


def test_evid_and_no_evid_conflict(tmp_path, capsys):
    model = _model(tmp_path)
    (tmp_path / "e").write_text("0")
    rc, _, err = _run(capsys, "infer", model, "--evid", tmp_path / "e", "--no-evid", "-o", tmp_path / "o.MAR")
    _assert_one_line_error(rc, err, "--no-evid")


def test_unwritable_output(tmp_path, capsys, brute_engine):
    rc, _, err = _run(capsys, "infer", _model(tmp_path), "-o", tmp_path / "no" / "dir" / "o.MAR")
    _assert_one_line_error(rc, err, "o.MAR")


# ====================================================================== plumbing (brute-force engine)
def test_writes_mar_and_summary(tmp_path, capsys, brute_engine):
    model = _model(tmp_path)
    (tmp_path / "chain.uai.evid").write_text("1 2 1\n")  # default evidence file is picked up
    out = tmp_path / "chain.MAR"
    rc, stdout, err = _run(capsys, "infer", model, "--schedule", "residual", "--damping", "0.3", "--tol", "1e-7",
                           "--max-iter", "50", "--time-limit", "9", "-o", out)
    assert rc == 0 and stdout == ""
    g = read_uai(model)
    g.set_evidence("x2", 1)
    ref = brute_force(g)
    got = read_mar(out, g)
    for name, p in zip(g.variable_names, got):
        np.testing.assert_allclose(p, ref[name], atol=1e-12)
    np.testing.assert_array_equal(got[2], [0.0, 1.0])
    assert brute_engine.calls == [{"method": "auto", "mode": "sum", "schedule": "residual", "damping": 0.3,
                                   "tol": 1e-7, "max_iter": 50, "time_limit": 9.0}]
    assert "3 variables, 4 factors, 1 observed" in err
    for frag in ("time ", "iterations 7", "final residual 0", "converged yes", f"wrote {out}"):
        assert frag in err, err
    assert "warning" not in err


def test_no_evid_and_explicit_evid(tmp_path, capsys, brute_engine):
    model = _model(tmp_path)
    (tmp_path / "chain.uai.evid").write_text("1 2 1\n")
    other = tmp_path / "other.evid"
    other.write_text("2\n1 0 0\n1 0 1\n")  # 2010 form, two samples: the first is used
    rc, _, err = _run(capsys, "infer", model, "--no-evid", "-o", tmp_path / "a.MAR")
    assert rc == 0 and "0 observed" in err
    rc, _, err = _run(capsys, "infer", model, "--evid", other, "-o", tmp_path / "b.MAR")
    assert rc == 0 and "1 observed" in err and "2 evidence samples; using the first" in err
    np.testing.assert_array_equal(read_mar(tmp_path / "b.MAR")[0], [1.0, 0.0])


def test_not_converged_is_flagged_and_exit_3(tmp_path, capsys, brute_engine):
    brute_engine.converged = False
    rc, _, err = _run(capsys, "infer", _model(tmp_path), "--method", "bp", "-o", tmp_path / "o.MAR")
    assert rc == 3
    assert "converged no" in err
    flag = [line for line in err.splitlines() if "NOT CONVERGED" in line]
    assert len(flag) == 1 and "7 iterations" in flag[0]
    assert (tmp_path / "o.MAR").exists()
    rc, _, err = _run(capsys, "infer", _model(tmp_path), "--method", "bp", "--allow-nonconvergence",
                      "-o", tmp_path / "o.MAR")
    assert rc == 0 and "NOT CONVERGED" in err


def test_inconsistent_evidence_is_exit_2(tmp_path, capsys, brute_engine):
    text = CHAIN_UAI.replace("2 0.3 0.7", "2 0.0 1.0")
    model = _model(tmp_path, text)
    (tmp_path / "e").write_text("1 0 0")
    rc, _, err = _run(capsys, "infer", model, "--evid", tmp_path / "e", "-o", tmp_path / "o.MAR")
    _assert_one_line_error(rc, err, "zero probability")


def test_stdout_output_and_fg_input(tmp_path, capsys, brute_engine):
    g = read_uai(_model(tmp_path))
    write_fg(g, tmp_path / "chain.fg")
    rc, stdout, err = _run(capsys, "infer", tmp_path / "chain.fg", "--mode", "max", "-o", "-")
    assert rc == 0 and stdout.startswith("MAR\n3 2 ")
    assert "wrote" not in err and "converged yes" in err  # the summary stays on stderr
    (tmp_path / "o.MAR").write_text(stdout)
    ref = brute_force(read_fg(tmp_path / "chain.fg"), "max")
    for name, p in zip(g.variable_names, read_mar(tmp_path / "o.MAR")):
        np.testing.assert_allclose(p, ref[name], atol=1e-12)
    assert brute_engine.calls[-1]["mode"] == "max"


# ====================================================================== the real engine
@pytest.mark.parametrize("method", ["auto", "bp", "exact"])
@pytest.mark.parametrize("schedule", ["parallel", "sequential", "residual"])
def test_engine_on_tree_matches_brute_force(tmp_path, capsys, engine, method, schedule):
    model = _model(tmp_path)
    (tmp_path / "chain.uai.evid").write_text("1 1 2\n")
    out = tmp_path / "o.MAR"
    rc, _, err = _run(capsys, "infer", model, "--method", method, "--schedule", schedule, "-o", out)
    assert rc == 0, err
    g = read_uai(model)
    g.set_evidence("x1", 2)
    ref = brute_force(g)
    for name, p in zip(g.variable_names, read_mar(out, g)):
        np.testing.assert_allclose(p, ref[name], atol=1e-8)
    assert "converged yes" in err


def test_engine_fg_max_mode(tmp_path, capsys, engine):
    g = read_uai(_model(tmp_path))
    write_uai(g, tmp_path / "copy.uai")
    write_fg(g, tmp_path / "chain.fg")
    rc, _, err = _run(capsys, "infer", tmp_path / "chain.fg", "--mode", "max", "--method", "bp", "-o", tmp_path / "o.MAR")
    assert rc == 0, err
    ref = brute_force(read_fg(tmp_path / "chain.fg"), "max")
    for name, p in zip(read_fg(tmp_path / "chain.fg").variable_names, read_mar(tmp_path / "o.MAR")):
        np.testing.assert_allclose(p, ref[name], atol=1e-8)


def test_engine_nonconvergence_warning(tmp_path, capsys, engine):
    rc, _, err = _run(capsys, "infer", _model(tmp_path, LOOP_UAI, "loop.uai"), "--method", "bp", "--max-iter", "1",
                      "-o", tmp_path / "o.MAR")
    assert rc == 3, err
    assert "converged no" in err and "NOT CONVERGED" in err
    assert "Traceback" not in err
    for p in read_mar(tmp_path / "o.MAR"):
        assert abs(p.sum() - 1) < 1e-9


def test_console_entry_point_end_to_end(tmp_path, engine):
    model = _model(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "semgraph", "infer", str(model), "-o", str(tmp_path / "o.MAR")],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "converged yes" in proc.stderr
    bad = _model(tmp_path, "MARKOV\n1\n2\n1\n1 0\n2 0.5\n", "bad.uai")
    proc = subprocess.run([sys.executable, "-m", "semgraph", "infer", str(bad), "-o", str(tmp_path / "b.MAR")],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "bad.uai:6:" in proc.stderr


@pytest.mark.realdata
def test_engine_testfast_matches_libdai(tmp_path, capsys, engine, data_path):
    fg = data_path("libdai", "testfast.fg")
    ref = read_libdai_out(data_path("libdai", "testfast.out"))
    names = read_fg(fg).variable_names
    for method, alias in (("exact", "EXACT"), ("bp", "BP_PARALL")):
        out = tmp_path / f"{method}.MAR"
        rc, _, err = _run(capsys, "infer", fg, "--method", method, "-o", out)
        assert rc == 0, err
        for name, p in zip(names, read_mar(out)):
            np.testing.assert_allclose(p, ref[alias]["beliefs"][name], atol=1e-4)  # printed to 4 digits


@pytest.mark.realdata
def test_engine_uai_instance_with_evidence(tmp_path, capsys, engine, data_path):
    model = data_path("uai2014", "Promedus_11.uai")
    out = tmp_path / "p.MAR"
    rc, _, err = _run(capsys, "infer", model, "--method", "bp", "--time-limit", "60", "-o", out)
    assert rc == 0, err
    assert "observed (evidence" in err
    g = read_uai(model)
    marg = read_mar(out, g)
    for p in marg:
        assert np.all(np.isfinite(p)) and abs(p.sum() - 1) < 1e-9


def test_engine_exact_too_large_is_exit_2(tmp_path, capsys, engine):
    n = 28  # a complete graph of 28 binary variables: one clique of 2**28 entries
    g = FactorGraph()
    xs = [g.add_variable(f"x{i}", 2) for i in range(n)]
    for i in range(n):
        for j in range(i + 1, n):
            g.add_factor([xs[i], xs[j]], [[1.0, 0.5], [0.5, 1.0]])
    write_uai(g, tmp_path / "dense.uai")
    rc, _, err = _run(capsys, "infer", tmp_path / "dense.uai", "--method", "exact", "-o", tmp_path / "o.MAR")
    _assert_one_line_error(rc, err)
    assert not (tmp_path / "o.MAR").exists()


@pytest.mark.parametrize("method", ["bp", "exact"])
def test_engine_inconsistent_evidence_is_exit_2(tmp_path, capsys, engine, method):
    model = _model(tmp_path, CHAIN_UAI.replace("2 0.3 0.7", "2 0.0 1.0"))
    (tmp_path / "e").write_text("1 0 0")
    rc, _, err = _run(capsys, "infer", model, "--evid", tmp_path / "e", "--method", method, "-o", tmp_path / "o.MAR")
    _assert_one_line_error(rc, err, "zero probability")
    assert not (tmp_path / "o.MAR").exists()


# A binary 3-cycle with weak couplings: loopy BP converges, to an approximation.
WEAK_LOOP_UAI = LOOP_UAI.replace("4 0.01 1 1 0.01", "4 1.2 1 1 1.2")


def test_engine_loopy_bp_answer_is_labelled_approximate(tmp_path, capsys, engine):
    """A converged BP answer on a model with cycles says it is an approximation; on a tree it does not;
    auto on the small loop answers exactly (no such line)."""
    model = _model(tmp_path, WEAK_LOOP_UAI, "weak.uai")
    rc, _, err = _run(capsys, "infer", model, "--method", "bp", "-o", tmp_path / "o.MAR")
    assert rc == 0 and "converged yes" in err, err
    assert "approximate: loopy BP fixed point on a model with cycles (--method bp)" in err
    g = read_uai(model)
    ref = brute_force(g)
    got = read_mar(tmp_path / "o.MAR", g)
    assert max(float(np.abs(p - ref[n]).max()) for n, p in zip(g.variable_names, got)) > 1e-6  # not exact
    rc, _, err = _run(capsys, "infer", model, "-o", tmp_path / "a.MAR")
    assert rc == 0 and "method exact" in err and "approximate" not in err, err
    rc, _, err = _run(capsys, "infer", _model(tmp_path), "--method", "bp", "-o", tmp_path / "t.MAR")
    assert rc == 0 and "approximate" not in err, err


def test_method_exact_says_when_it_streamed(tmp_path, capsys, monkeypatch):
    """Above ``STREAM_ABOVE_ENTRIES`` exact inference runs without clique tables and the summary says so;
    the marginals are those of the stored calibration."""
    from semgraph.chaingraph import exact as exact_module
    from semgraph.chaingraph.formats import read_mar, read_uai

    model = _model(tmp_path)
    rc, _, err = _run(capsys, "infer", model, "--method", "exact", "-o", tmp_path / "stored.MAR")
    assert rc == 0 and "streamed" not in err
    monkeypatch.setattr(exact_module, "STREAM_ABOVE_ENTRIES", 0)
    rc, _, err = _run(capsys, "infer", model, "--method", "exact", "-o", tmp_path / "streamed.MAR")
    assert rc == 0 and "exact inference streamed:" in err
    g = read_uai(model)
    for a, b in zip(read_mar(tmp_path / "stored.MAR", g), read_mar(tmp_path / "streamed.MAR", g)):
        np.testing.assert_allclose(a, b, atol=1e-9)
