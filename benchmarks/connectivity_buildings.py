"""How well the room connectivity learned on COLD Stockholm predicts the neighbours in OTHER buildings.

REAL annotations only (no simulation): COLD Stockholm floors 4/5/7 (room adjacency of the topological maps,
categories by ``COLD_TO_OFFICE``) and the 15 annotated OFFICE floor plans of the data root (portals between
spaces, labels by ``FLOORPLAN_TO_OFFICE``; none of them a COLD building).  For each rule for rooms without a
category (``drop``: their edges dropped, the former rule; ``pass-through``: the rooms around them adjacent)
and each pseudo-count ``alpha`` of the PMI table, it prints

* the leave-one-floor-out score on Stockholm (held-out log P(neighbour's category | room's category), the
  model's prediction prior x phi_rc; what :func:`~semgraph.ontology.learning.select_connectivity_alpha` maximises),
* the score in the other buildings (the table learned on all three floors, mean over the floor plans; what
  :func:`~semgraph.ontology.learning.select_connectivity_alpha_across_buildings` maximises),

and the category prior alone (no connectivity) on the other buildings.  Nats per adjacent pair, higher is
better.  Run::

    python benchmarks/connectivity_buildings.py
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import write_results  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def prior_only_score(train, tests) -> float:
    """Mean over ``tests`` (co-occurrence counts) of log prior(neighbour's category) per adjacent pair, with the
    prior (``rooms + 1``, normalised) of the ``train`` counts: the score of a map without connectivity."""
    prior = (train.rooms + 1.0) / (train.rooms + 1.0).sum()
    out = []
    for t in tests:
        N = t.connectivity
        if N.sum() > 0:
            out.append(float((N.sum(axis=0) * np.log(prior)).sum() / N.sum()))
    return float(np.mean(out))


def run() -> dict:
    from semgraph.datasets.floorplans import list_floorplans, load_floorplan
    from semgraph.ontology import load_ontology
    from semgraph.ontology.learning import (
        COLD_TO_OFFICE,
        CROSS_BUILDING_ALPHA_GRID,
        FLOORPLAN_TO_OFFICE,
        UNSCORED_ROOMS,
        annotated_map_from_floorplan,
        annotated_maps_from_cold,
        count_cooccurrences,
        select_connectivity_alpha,
        select_connectivity_alpha_across_buildings,
    )

    cats = load_ontology("office").category_names
    maps = annotated_maps_from_cold("Stockholm", floors=["floor4", "floor5", "floor7"])
    paths = list_floorplans("OFFICE")
    others = [annotated_map_from_floorplan(load_floorplan(p)) for p in paths]
    rep = {"training": "COLD Stockholm floor4, floor5, floor7", "other_buildings": [p.name for p in paths],
           "grid": list(CROSS_BUILDING_ALPHA_GRID), "rules": {}}
    for rule in reversed(UNSCORED_ROOMS):  # the former rule first
        floors_best, floors = select_connectivity_alpha(maps, COLD_TO_OFFICE, cats, grid=CROSS_BUILDING_ALPHA_GRID,
                                                        unscored_rooms=rule)
        best, across = select_connectivity_alpha_across_buildings(maps, others, COLD_TO_OFFICE, FLOORPLAN_TO_OFFICE,
                                                                  cats, unscored_rooms=rule)
        train = count_cooccurrences(maps, COLD_TO_OFFICE, cats, (), unscored_rooms=rule)
        tests = [count_cooccurrences([m], FLOORPLAN_TO_OFFICE, cats, (), unscored_rooms=rule) for m in others]
        rep["rules"][rule] = {"leave_one_floor_out": floors, "alpha_leave_one_floor_out": floors_best,
                              "other_buildings": across, "alpha_other_buildings": best,
                              "prior_only_other_buildings": prior_only_score(train, tests),
                              "training_pairs": int(train.connectivity.sum() // 2)}
    return rep


def to_markdown(rep: dict) -> str:
    lines = ["# Room connectivity across buildings (REAL annotations, no simulation)", "",
             f"Command: `python benchmarks/connectivity_buildings.py`. Learned on {rep['training']}; other buildings: the "
             f"{len(rep['other_buildings'])} annotated OFFICE floor plans of the data root (none of them COLD). Held-out "
             "log P(neighbour's category | room's category) in nats per adjacent pair (higher is better); the model's "
             "prediction is prior x phi_rc, the PMI table with pseudo-count alpha.", ""]
    for rule, r in rep["rules"].items():
        lines += [f"## Rooms without a category: {rule} ({r['training_pairs']} adjacent training pairs)", "",
                  "| alpha | leave one Stockholm floor out | other buildings (table from all three floors) |",
                  "|---|---|---|"]
        for a in rep["grid"]:
            mark_f = " **(chosen)**" if a == r["alpha_leave_one_floor_out"] else ""
            mark_b = " **(chosen)**" if a == r["alpha_other_buildings"] else ""
            lines.append(f"| {a:g} | {r['leave_one_floor_out'][a]:.3f}{mark_f} | {r['other_buildings'][a]:.3f}{mark_b} |")
        lines += ["", f"Category prior alone (no connectivity) on the other buildings: {r['prior_only_other_buildings']:.3f}.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-o", "--out", default=str(RESULTS))
    a = p.parse_args(argv)
    rep = run()
    md = to_markdown(rep)
    write_results(Path(a.out), "connectivity_buildings", rep, md, default=float)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
