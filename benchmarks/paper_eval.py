"""The paper's evaluation protocol on COLD (Pronobis & Jensfelt, ICRA 2012, Sec. VII), end to end.

SIMULATION: real COLD maps, room outlines and recorded routes; simulated odometry, laser scans,
appearance classifier (84.9 %), objects and detections.  Knowledge (ontology tables) and laser
shape/size models come from Stockholm floors 4, 5, 7; the tests are every floor-6 sequence (rooms
showing their category's typical appearance, and again with appearances sampled from the ontology)
and one sequence per Saarbrücken map (a different building).  Reported: room-category accuracy per
room at the end of the run and over time, per-class rates, ECE, Brier, object-presence AUROC with
each room's object observations held out, placeholder prediction vs the prior, ablations (no
connectivity, no appearance, no objects, objects-only naive Bayes of Hwang et al., prior), time per
inference event and per run, peak memory.  See :mod:`semgraph.evaluation.protocol`.

Run (several minutes with 2 workers; the same as ``semgraph eval``)::

    python benchmarks/paper_eval.py                 # writes results/paper_eval.{json,md} + PNGs
    python benchmarks/paper_eval.py --quick         # one short sequence -> results/paper_eval_quick.*
"""

from __future__ import annotations

import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def main(argv=None) -> int:
    from semgraph.cli import main as cli_main

    argv = list(sys.argv[1:] if argv is None else argv)
    if "-o" not in argv and "--out" not in argv:
        argv += ["-o", str(RESULTS)]
    return cli_main(["eval", *argv])


if __name__ == "__main__":
    raise SystemExit(main())
