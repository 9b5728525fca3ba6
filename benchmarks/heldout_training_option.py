"""A training option of the protocol against the default, on held-out TRAINING floors (never floor 6).

SIMULATION, like ``semgraph eval``.  Each fold of :mod:`heldout_floor_selection` (models learned on two of
Stockholm floors 4/5/7, the pipeline run on sequences of the third) is run once more with the option
(``--laser-stretch FACTOR``, ``--shape-classes selected-equivalent`` or ``--unscored-rooms RULE``); the default's fold files come
from an earlier run (``--baseline FOLDS``, the folder ``heldout_floor_selection.py --work`` wrote) or are
run here.  Both runs map the same rooms (the option changes only the laser shape / size models or the
shape classes, not the doorway model that segments the rooms), so each variant's log loss is compared
room by room: the option's minus the default's, with a standard error from a bootstrap over true rooms.

With ``--building-fold`` the leave-one-building-out fold of :mod:`heldout_floor_selection` (trained on
Saarbrücken, run on the same Stockholm floor 4/5/7 sequences) is run with the option too, its default's
file from ``--baseline-building``; the difference is then reported for the floor folds, the building fold
and both pooled, and the rule below is applied to the pool.

Decision rule, fixed before the first run (2026-12-25): the option becomes the default only if the
``full`` map's pooled log loss is below the default's by more than 2 SE.  With ``--correction`` (the option
corrects how the training data are read, and the baseline folds ran the former rule), it is adopted unless
``full`` is higher by more than 2 SE.

Run::

    nice python benchmarks/heldout_training_option.py --laser-stretch 1.5 --baseline FOLDS --work DIR \\
        --sequences cloudy_a1 cloudy_a2 cloudy_b cloudy_c night_a1 night_a2 night_b night_c
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from heldout_floor_selection import FLOORS, report_room_scores, run_building_fold, run_fold  # noqa: E402
from results_io import write_results  # noqa: E402

from semgraph.evaluation.metrics import paired_log_loss_difference  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
COMPARED = ("full", "no_connectivity", "room_extent_only", "fused_geometry", "no_room_extent")


def _fold_file(folder: Path) -> Path:
    files = sorted(Path(folder).glob("eval_*.json"))
    if len(files) != 1:
        raise SystemExit(f"{folder}: expected one eval_*.json fold file, found {len(files)}")
    return files[0]


def compare(option_files: list[Path], baseline_files: list[Path], variants=COMPARED) -> dict:
    """Pooled over folds: per variant, the option's log loss minus the default's on the same mapped rooms."""
    clusters, p_opt, p_base = [], {}, {}
    for fo, fb in zip(option_files, baseline_files):
        co, po = report_room_scores(json.loads(Path(fo).read_text()), variants=variants)
        cb, pb = report_room_scores(json.loads(Path(fb).read_text()), variants=variants)
        if len(co) != len(cb) or not np.all(co == cb):
            raise SystemExit(f"{fo} and {fb} do not score the same mapped rooms: not comparable room by room")
        clusters.append(co)
        for v in variants:
            if v in po and v in pb:
                p_opt.setdefault(v, []).append(po[v])
                p_base.setdefault(v, []).append(pb[v])
    cl = np.concatenate(clusters)
    out = {}
    for v in p_opt:
        a, b = np.concatenate(p_opt[v]), np.concatenate(p_base[v])
        d = paired_log_loss_difference(a, b, cl)
        out[v] = {"log_loss_option": float(np.mean(-np.log(np.maximum(a, 1e-15)))),
                  "log_loss_default": float(np.mean(-np.log(np.maximum(b, 1e-15)))), **d}
    return out


def _table(variants: dict) -> list[str]:
    """Markdown rows of :func:`compare`'s ``{variant: figures}``."""
    return ["| variant | rooms | log loss, default | log loss, option | difference (± SE) |", "|---|---|---|---|---|",
            *(f"| {v} | {r['n']} | {r['log_loss_default']:.3f} | {r['log_loss_option']:.3f} | "
              f"{r['difference']:+.3f} ± {r['se']:.3f} ({r['clusters']} true rooms) |" for v, r in variants.items())]


def to_markdown(rep: dict) -> str:
    full = rep["variants"].get("full", {})
    correction = bool(rep.get("correction"))
    if correction:  # a correction stays unless the held-out floors show it harmful
        adopted = bool(full) and not full["difference"] > 2 * full["se"]
    else:
        adopted = bool(full) and full["difference"] < -2 * full["se"]
    lines = ["# A training option against the default on held-out training floors (SIMULATION)", "",
             f"Command: `{rep['command']}`. Option: `{rep['option']}`. Folds: models learned on two of Stockholm floors "
             "4/5/7, the pipeline run on sequences of the third (floor 6 not used); the default's fold files: "
             f"{', '.join(rep['baseline_files'])}. Log loss in nats over the mapped rooms of all folds; difference = "
             "option minus default on the same rooms, SE from a bootstrap over true rooms.", "", *_table(rep["variants"])]
    for title, key in (("Floor folds only", "floor_folds"), ("Building fold only (trained on Saarbrücken, run on "
                                                             "Stockholm floors 4/5/7)", "building_fold")):
        if rep.get(key):
            lines += ["", f"{title}:", "", *_table(rep[key])]
    if correction:
        lines += ["", "Rule (fixed before the run): the option corrects how the training data are read, and the "
                  "baseline folds ran the former rule; it is adopted unless `full` is higher by more than 2 SE. "
                  f"Outcome: **{'adopt' if adopted else 'keep the former rule'}**.", ""]
    else:
        lines += ["", "Rule (fixed before the first run): the option becomes the default only if `full` is lower by more "
                  f"than 2 SE. Outcome: **{'adopt' if adopted else 'keep the default'}**.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--laser-stretch", type=float, help="the option: train shape / size also on stretched copies")
    g.add_argument("--shape-classes", choices=("selected-equivalent",), help="the option: shape classes")
    g.add_argument("--laser-floorplans", choices=("OFFICE", "SCHOOL", "none"),
                   help="the option: train shape / size also on scans in maps drawn from the floor plans of this type "
                   "(none: COLD scans only -- the former rule, now that the default uses the OFFICE plans)")
    g.add_argument("--unscored-rooms", choices=("pass-through", "drop"),
                   help="the option: connectivity through training rooms without a category")
    p.add_argument("--correction", action="store_true",
                   help="the option corrects how the training data are read (the baseline folds ran the former "
                   "rule): it is adopted unless full is HIGHER by more than 2 SE")
    p.add_argument("--baseline", default=None, help="folder of the default's fold runs (heldout_floor_selection.py --work)")
    p.add_argument("--building-fold", action="store_true",
                   help="also the leave-one-building-out fold (trained on Saarbrücken, run on Stockholm 4/5/7)")
    p.add_argument("--baseline-building", default=None,
                   help="folder of the default's building-fold run (heldout_floor_selection.py --building-fold)")
    p.add_argument("--work", default="heldout-option-folds", help="folder for the option's fold runs")
    p.add_argument("--sequences", nargs="+", default=["cloudy_a1", "night_b"], help="sequence suffixes per held-out floor")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("-o", "--out", default=str(RESULTS))
    a = p.parse_args(argv)
    if a.laser_stretch is not None:
        training, name, flag = {"laser_stretch": a.laser_stretch}, "laser_stretch", f"--laser-stretch {a.laser_stretch:g}"
    elif a.unscored_rooms is not None:
        training, name, flag = ({"unscored_rooms": a.unscored_rooms}, f"unscored_{a.unscored_rooms.replace('-', '_')}",
                                f"--unscored-rooms {a.unscored_rooms}")
    elif a.laser_floorplans is not None:
        training, name, flag = ({"laser_floorplans": a.laser_floorplans}, f"laser_floorplans_{a.laser_floorplans.lower()}",
                                f"--laser-floorplans {a.laser_floorplans}")
    else:
        training, name, flag = {"shape_classes": a.shape_classes}, "shape_equivalent", f"--shape-classes {a.shape_classes}"
    option_files, baseline_files = [], []
    for held in FLOORS:
        seqs = [f"{held}_{s}" for s in a.sequences]
        option_files.append(run_fold(held, seqs, "selected", Path(a.work) / f"{held}_{name}", a.workers, **training))
        base = Path(a.baseline) / f"{held}_selected" if a.baseline else None
        baseline_files.append(_fold_file(base) if base else run_fold(held, seqs, "selected", Path(a.work) / f"{held}_default",
                                                                     a.workers))
    floor_cmp = compare(option_files, baseline_files)
    building_cmp = None
    if a.building_fold:
        seqs = [f"{held}_{s}" for held in FLOORS for s in a.sequences]
        option_files.append(run_building_fold(seqs, "selected", Path(a.work) / f"building_{name}", a.workers, **training))
        baseline_files.append(_fold_file(Path(a.baseline_building)) if a.baseline_building else
                              run_building_fold(seqs, "selected", Path(a.work) / "building_default", a.workers))
        building_cmp = compare(option_files[-1:], baseline_files[-1:])
    option = " ".join(f"{k}={v}" for k, v in training.items())
    command = (f"python benchmarks/heldout_training_option.py {flag} --sequences {' '.join(a.sequences)}"
               + (" --baseline FOLDS" if a.baseline else "") + (" --correction" if a.correction else "")
               + (" --building-fold" + (" --baseline-building DIR" if a.baseline_building else "") if a.building_fold else ""))
    rep = {"command": command, "option": option, "correction": bool(a.correction),
           "baseline_files": [str(f) for f in baseline_files],
           "option_files": [str(f) for f in option_files], "variants": compare(option_files, baseline_files)}
    if building_cmp is not None:
        rep["floor_folds"], rep["building_fold"] = floor_cmp, building_cmp
    md = to_markdown(rep)
    write_results(Path(a.out), f"heldout_{name}", rep, md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
