"""Loopy BP on real external factor graphs (skipped when the shared data folder is absent):
libDAI's regression graph, the UAI 2014 MAR instances and the ROCS conceptual maps."""

from __future__ import annotations

import warnings
from collections import defaultdict

import numpy as np
import pytest

from semgraph.chaingraph import NonConvergenceWarning, exact_infer, loopy_bp, read_fg, read_uai, read_uai_evidence
from semgraph.chaingraph.formats import read_libdai_out, read_mar

pytestmark = pytest.mark.realdata


def _errors(result, reference: dict[str, np.ndarray]) -> np.ndarray:
    return np.array([np.max(np.abs(np.asarray(result.marginals[n]) - reference[n])) for n in reference])


@pytest.mark.parametrize("schedule", ["parallel", "sequential", "residual"])
def test_libdai_testfast_bp_reaches_libdais_fixed_point(data_path, schedule):
    """libDAI's BP (tol 1e-9, all schedules) has max/mean marginal errors 0.008924 / 0.00348 and a
    log Z error of 0.0007187 on testfast.fg; ours must reproduce them to 1e-5."""
    graph = read_fg(data_path("libdai", "testfast.fg"))
    ref = read_libdai_out(data_path("libdai", "testfast.out"))
    exact = exact_infer(graph)
    exact_beliefs = {k: np.asarray(v) for k, v in ref["EXACT"]["beliefs"].items()}
    # our exact answer equals libDAI's EXACT beliefs as printed (4+ digits)
    for name, p in exact_beliefs.items():
        np.testing.assert_allclose(exact.marginals[name], p, atol=1e-4)
    res = loopy_bp(graph, schedule=schedule, tol=1e-9)
    assert res.converged
    errs = _errors(res, {n: np.asarray(exact.marginals[n]) for n in graph.variable_names})
    for alias in ("BP_SEQFIX", "BP_SEQRND", "BP_SEQMAX", "BP_PARALL", "BP_PARALL_LOG"):
        assert errs.max() == pytest.approx(ref[alias]["maxerr"], abs=1e-5)
        assert errs.mean() == pytest.approx(ref[alias]["meanerr"], abs=1e-5)
        assert abs(res.log_z - exact.log_z) == pytest.approx(ref[alias]["logzerr"], abs=1e-5)


@pytest.mark.parametrize("sample", [1, 2])
def test_rocs_conceptual_graphs_bp_equals_exact_in_every_schedule(data_path, sample):
    folder = data_path("cogx", "rocs", "ConceptualGraph", f"sample{sample}")
    graph = read_fg(folder / "conceptual.fg", info=folder / "conceptual.info")
    assert "room0_category" in graph
    exact = exact_infer(graph)
    for schedule in ("parallel", "sequential", "residual"):
        res = loopy_bp(graph, schedule=schedule)
        assert res.converged
        assert res.max_abs_difference(exact) < 1e-9
        assert res.log_z == pytest.approx(exact.log_z, abs=1e-8)


def test_uai2014_bp_runs_without_nan_on_every_instance(shared_data):
    """Every UAI 2014 MAR instance: BP (bounded iterations, to keep the suite fast) gives finite,
    normalised marginals; where BP converges, its error against the reference is reported."""
    folder = shared_data / "uai2014"
    models = sorted(folder.glob("*.uai"))
    if not models:
        pytest.skip(f"no .uai files in {folder}")
    worst: dict[str, float] = defaultdict(float)
    for path in models:
        graph = read_uai(path)
        evid = path.with_name(path.name + ".evid")
        if evid.exists():
            for name, state in read_uai_evidence(evid, graph).items():
                graph.set_evidence(name, state)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NonConvergenceWarning)
            res = loopy_bp(graph, max_iter=60, schedule="sequential")
        flat = np.asarray(res.marginals.flat if hasattr(res.marginals, "flat") else
                          np.concatenate([res.marginals[n] for n in graph.variable_names]))
        assert np.all(np.isfinite(flat)), path.name
        sums = np.array([np.sum(res.marginals[n]) for n in graph.variable_names])
        np.testing.assert_allclose(sums, 1.0, atol=1e-9, err_msg=path.name)
        ref = read_mar(path.with_name(path.name + ".MAR"), graph)
        err = max(float(np.max(np.abs(np.asarray(res.marginals[n]) - r))) for n, r in zip(graph.variable_names, ref))
        family = path.stem.rsplit("_", 1)[0]
        worst[family] = max(worst[family], err)
    print("\nBP (60 sequential sweeps) max marginal error per family:", dict(worst))
    assert set(worst) >= {"Grids", "Segmentation", "DBN", "CSP", "Promedus", "ObjectDetection"}
