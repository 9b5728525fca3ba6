"""Pure parts of benchmarks/laser_properties.py: the outline-fill diagnostic and the over-seeds table."""

from types import SimpleNamespace

import numpy as np

from tests.benchmark_scripts import load_benchmark

lp = load_benchmark("laser_properties")


def test_outline_fill_is_one_for_a_rectangle_and_less_for_an_l_shape():
    rect = np.array([[0, 0], [4, 0], [4, 2], [0, 2]], float)
    ell = np.array([[0, 0], [10, 0], [10, 2], [2, 2], [2, 10], [0, 10]], float)  # 36 m² in a 10 x 10 box
    s = SimpleNamespace(floor=np.array(["f", "f", "f"]), room=np.array(["r", "l", "none"]))
    fill = lp._outline_fill(s, {("f", "r"): rect, ("f", "l"): ell})
    np.testing.assert_allclose(fill, [1.0, 0.36, 1.0], atol=1e-6)


def test_seeds_table_reports_means_and_differences():
    def run(a, b):
        v = {"Stockholm->Saarbrucken": a, "Saarbrucken->Stockholm": 0.5, "lofo_stockholm": 0.8}
        w = {**v, "Stockholm->Saarbrucken": b}
        return {"properties": {p: {"classifiers": {"svm": v if p.endswith("_selected") else w}}
                               for p in ("shape_selected", "shape_stretched", "size_selected", "size_stretched")}}

    md = "\n".join(lp._seeds_markdown({"0": run(0.5, 0.6), "1": run(0.7, 0.6)}))
    assert "| **size_stretched** | mean | 60.0 % |" in md
    assert "size_stretched: Stockholm -> Saarbrücken +0.0" in md and "score w/o test +0.0" in md
    assert "floorplans" not in md                       # runs without floor-plan variants: no such rows


def test_seeds_table_shows_the_floor_plan_variants_against_the_same_labels():
    def run(a):
        v = {"Stockholm->Saarbrucken": 0.5, "Saarbrucken->Stockholm": 0.5, "lofo_stockholm": 0.9}
        w = {**v, "Stockholm->Saarbrucken": a, "lofo_stockholm": 0.8}
        props = ("shape_selected", "shape_stretched", "size_selected", "size_stretched", "shape_floorplans", "size_floorplans")
        return {"properties": {p: {"classifiers": {"svm": v if p.endswith("_selected") else w}} for p in props}}

    md = "\n".join(lp._seeds_markdown({"0": run(0.6), "1": run(0.7)}))
    assert md.count("| **shape_selected** | mean |") == 1       # the shared baseline row once
    assert "| **shape_floorplans** | mean | 65.0 % | 50.0 % | 80.0 % |" in md
    assert "shape_floorplans: Stockholm -> Saarbrücken +15.0, Saarbrücken -> Stockholm +0.0, LOFO -10.0" in md
