"""What a nested leave-one-test-set-out selection would say about the room-evidence variants.

Each test set's choice is made on every *other* scored set: the floor-6 choice on the held-out training
floors (``heldout_floor_selection.py`` fold folders) plus Saarbrücken, the Saarbrücken choice on the
held-out floors plus floor 6 (both test sets from ``results/paper_eval.json``).  Per variant: pooled
log loss and its paired difference to the default (``full``) with a standard error from a bootstrap over
true rooms (:func:`semgraph.evaluation.metrics.paired_log_loss_difference`).  SIMULATION, like its
inputs.  It reads results only; nothing is re-run.

Run::

    python benchmarks/nested_selection.py --folds heldout-floor-folds     # writes results/nested_selection.{json,md}
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import heldout_floor_selection as heldout  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
TESTS = {"floor6": "Stockholm floor 6", "saarbrucken": "Saarbrücken"}


def test_scores(report: dict, prefix: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Clusters (map / true room) and each variant's P(true category) of one test set of a
    ``paper_eval.json`` (sequences whose key starts with ``prefix``; every variant)."""
    return heldout.report_room_scores(report, prefix, variants=None)


def pooled_choice(sets: list[tuple[np.ndarray, dict[str, np.ndarray]]], reference: str = "full") -> dict:
    """Pooled log loss of every variant scored in all ``sets`` and its paired difference to ``reference``."""
    from semgraph.evaluation.metrics import paired_log_loss_difference

    clusters = np.concatenate([c for c, _ in sets])
    common = [v for v in sets[0][1] if all(v in p for _, p in sets)]
    if reference not in common:
        raise SystemExit(f"variant {reference!r} is not scored in every set")
    rows = {}
    for v in common:
        p = np.concatenate([s[v] for _, s in sets])
        ref = np.concatenate([s[reference] for _, s in sets])
        d = paired_log_loss_difference(p, ref, clusters)
        rows[v] = {"log_loss": float(-np.mean(np.log(np.maximum(p, 1e-15)))), "vs_default": d["difference"], "se": d["se"]}
    return {"rooms": int(len(clusters)), "true_rooms": int(len(set(clusters))),
            "lowest": min(rows, key=lambda v: rows[v]["log_loss"]), "variants": rows}


def main(argv=None) -> int:
    from results_io import write_results

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--folds", required=True, help="folder of heldout_floor_selection.py fold runs (floor*_selected)")
    ap.add_argument("--eval", default=str(RESULTS / "paper_eval.json"), help="semgraph eval results with p_true per room")
    ap.add_argument("-o", "--out", default=str(RESULTS))
    a = ap.parse_args(argv)
    folds = sorted(Path(a.folds).glob("floor*_selected/eval_*.json"))
    if not folds:
        raise SystemExit(f"no fold results under {a.folds} (run benchmarks/heldout_floor_selection.py first)")
    report = json.loads(Path(a.eval).read_text())
    held = heldout._room_scores(folds)
    tests = {k: test_scores(report, prefix) for k, prefix in TESTS.items()}
    for k, (c, _) in tests.items():
        if not len(c):
            raise SystemExit(f"{a.eval} has no per-room scores (p_true) for {TESTS[k]}")
    out = {"inputs": {"folds": [str(f) for f in folds], "eval": a.eval, "eval_command": report.get("command")},
           "choices": {"floor6 (held-out floors + Saarbrücken)": pooled_choice([held, tests["saarbrucken"]]),
                       "saarbrucken (held-out floors + floor 6)": pooled_choice([held, tests["floor6"]])}}
    lines = ["# Nested selection of the room-evidence variants (SIMULATION; results re-read, nothing re-run)", "",
             "Each test set's choice on every other scored set.  Log loss in nats; 'vs default': minus the default's "
             "(`full`) on the same rooms, ± SE from a bootstrap over true rooms.  A difference within 2 SE is not "
             "resolved.", "",
             f"Command: `python benchmarks/nested_selection.py --folds {a.folds}` (fold runs of "
             "`benchmarks/heldout_floor_selection.py`, see its results file; test sets from "
             f"`{Path(a.eval).name}`, made by `{report.get('command')}`).", ""]
    for name, ch in out["choices"].items():
        lines += [f"## {name}: {ch['rooms']} mapped rooms, {ch['true_rooms']} true rooms; lowest `{ch['lowest']}`", "",
                  "| variant | log loss | vs default (± SE) |", "|---|---|---|"]
        for v, r in sorted(ch["variants"].items(), key=lambda kv: kv[1]["log_loss"]):
            lines.append(f"| {v} | {r['log_loss']:.3f} | {r['vs_default']:+.3f} ± {r['se']:.3f} |")
        lines.append("")
    md = "\n".join(lines)
    write_results(a.out, "nested_selection", out, md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
