"""Model choices of the pipeline made on held-out TRAINING floors (never on the test floor 6).

SIMULATION, like ``semgraph eval``: real COLD maps, outlines and routes; simulated sensors, looks and
objects (independent world model).  For each training floor F of Stockholm (4, 5, 7) the protocol's
models and ontology are learned on the other two floors and the whole pipeline runs on sequences of
F (``semgraph eval --train Stockholm --train-floors <other two> --test Stockholm --sequences ...``).
Every final map is re-inferred with each variant (the protocol's ablations), so the variants are
compared on the same rooms:

* ``evidence_per_place`` -- the paper's link: each place's property reading the child of the room's
  category (N places count N times);
* ``evidence_per_room`` -- each reading a child of the room's one property value (identity link);
* ``evidence_per_room_no_connectivity`` -- the same without the room-room potentials;
* ``full`` / ``no_connectivity`` / ``with_connectivity`` -- the map as the mapper built it, without the
  connections, and with phi_rc on every connection;
* ``uniform_prior`` / ``joint_connectivity`` -- a uniform category prior factor (the original system's)
  instead of the learned one; the former joint-distribution phi_rc instead of the PMI one;
* ``no_room_extent`` / ``room_extent_only`` / ``room_extent_and_places`` -- shape / size from the places'
  laser readings, from the room-extent factors, or from both.

Size classes: ``--size-classes selected`` (three or four classes chosen on the two training floors)
and, with ``--compare-size``, ``selected-3`` as a second run per fold.  Pooled over the folds:
mapped-room accuracy, log loss (nats) and ECE per variant; the decision rule is the lowest pooled
log loss (a proper score; accuracy alone is too coarse on ~20 rooms per fold), and -- since
2026-12-25, fixed before the run with all eight sequences per floor -- only when the difference is
resolved: each variant's log loss minus the lowest's on the same rooms comes with a standard error
from a bootstrap over true rooms (the runs of one room are not independent), and the current default
(``full``: the map as the mapper builds it) stays unless the lowest is below it by more than 2 SE.

Building fold (``--building-fold``, 2026-12-25): leave-one-*building*-out in the direction that does not
touch the test sets -- the models and ontology are learned on every Saarbrücken map and the pipeline runs
on the same Stockholm floor 4/5/7 sequences (``semgraph eval --train Saarbrucken --test Stockholm``).
Floor 6 is not used; Saarbrücken's *labels* enter as training data of this fold only, its test runs
(Stockholm -> Saarbrücken) are not looked at.  The floor folds share a building with their training
data, which is what the test buildings do not; the building fold is reported alone and pooled with the
floor folds (``floors+building``), and the same 2-SE rule is applied to that pool.

Run::

    nice python benchmarks/heldout_floor_selection.py              # runs the folds, writes results/heldout_floor_selection.*
    nice python benchmarks/heldout_floor_selection.py --building-fold   # + the Saarbrücken -> Stockholm fold
    python benchmarks/heldout_floor_selection.py --from DIR1 DIR2 ...    # summarise (a building fold's file is found by its models)
    python benchmarks/heldout_floor_selection.py --from DIR ...    # only summarise existing fold folders
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
FLOORS = ("floor4", "floor5", "floor7")
VARIANTS = ("full", "no_connectivity", "with_connectivity", "uniform_prior", "joint_connectivity",
            "connectivity_former", "connectivity_alpha_floors", "connectivity_alpha_buildings", "evidence_per_place", "evidence_per_room",
            "evidence_per_room_no_connectivity", "no_room_extent", "room_extent_only", "room_extent_and_places",
            "fused_geometry", *(f"room_category{r}_k{k}{s}" for s in ("", "_s1")
                                 for r in ("", "_extent_and_places", "_extent_only") for k in (1, 4, 16)),
            *(f"room_category_k{k}_mean" for k in (1, 4, 16)),
            "base_detector", "geometry_floor_0.1", "geometry_floor_0.25")


def run_fold(held: str, sequences: list[str], size_classes: str, out: Path, workers: int, **training) -> Path:
    """One fold through the protocol (:func:`semgraph.evaluation.protocol.run_evaluation`; ``training``: further
    options of it, e.g. ``laser_stretch``); returns its JSON."""
    from semgraph.evaluation.protocol import run_evaluation

    train = [f for f in FLOORS if f != held]
    _report, paths = run_evaluation(out, workers=workers, train_floors=train, test_buildings=["Stockholm"],
                                    per_map=None, sequences=sequences, size_classes=size_classes, figures=False,
                                    progress=False, **training)
    return Path(paths["json"])


#: the building whose every map trains the building fold, and the test building it runs on (floors 4/5/7)
BUILDING_FOLD = ("Saarbrucken", "Stockholm")


def run_building_fold(sequences: list[str], size_classes: str, out: Path, workers: int, **training) -> Path:
    """The leave-one-building-out fold: models and ontology from every map of ``BUILDING_FOLD[0]``, the
    pipeline on ``sequences`` (floors 4/5/7 of Stockholm; ``training``: further options of the protocol);
    returns its JSON."""
    from semgraph.evaluation.protocol import run_evaluation

    train, test = BUILDING_FOLD
    _report, paths = run_evaluation(out, workers=workers, train_building=train, test_buildings=[test], per_map=None,
                                    sequences=sequences, size_classes=size_classes, figures=False, progress=False,
                                    **training)
    return Path(paths["json"])


def fold_group(fold: dict) -> str:
    """``"selected"`` / ``"selected-3"`` for a floor fold (by its size classes), ``"building"`` for a fold
    trained in another building than the one it runs on."""
    if fold["trained_building"] != fold["test_building"]:
        return "building"
    return "selected-3" if "selected-3" in fold["file"] else "selected"


def _fold_rows(path: Path) -> dict:
    d = json.loads(Path(path).read_text())
    (name, test), = d["tests"].items()
    seqs = [p["sequence"] for p in test["per_sequence"]]
    held = sorted({s.split("_")[0] for s in seqs})
    rows = {v: {k: test["variants"][v][k] for k in ("accuracy", "log_loss", "ece", "n")}
            for v in VARIANTS if v in test["variants"]}
    trained_b = d["models"].get("building", "Stockholm")
    return {"file": str(path), "held_out": held, "trained_on": d["models"]["floors"], "sequences": seqs,
            "trained_building": trained_b, "test_building": name.split(" (")[0],
            "size_classes": "{} {}".format(d["models"]["geometry_classes"]["size"]["feature"],
                                           "/".join(f"{t:g}" for t in d["models"]["geometry_classes"]["size"]["thresholds"])),
            "size_thresholds": d["models"]["geometry_classes"]["size"]["thresholds"],
            "place_evidence_of_the_map": (d.get("mapper") or {}).get("place_evidence", "place"),
            "variants": rows}


def report_room_scores(report: dict, prefix: str = "", variants=VARIANTS) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Per mapped room of a results file's sequences (keys starting with ``prefix``): its cluster (map /
    true room, the map being the sequence name's prefix: the rows of one true room in several runs are
    not independent) and each variant's probability of the true category (only ``variants``; None: all
    that every room has), from ``log_p_true`` where the file has it (``p_true`` is rounded to 5 decimals
    there, so a probability below 5e-6 reads as 0); rooms without per-variant scores (files written before
    ``p_true`` was stored) are skipped."""
    clusters, p_true = [], {}
    for key, val in report.get("sequences", {}).items():
        if not key.startswith(prefix):
            continue
        floor = val["sequence"].split("_")[0]
        for row in val.get("rooms", []):
            # log_p_true (files since 2026-12-25): p_true itself is rounded to 5 decimals in the file
            lp = row.get("log_p_true") or {}
            pt = {v: float(np.exp(x)) for v, x in lp.items()} if lp else (row.get("p_true") or {})
            if not pt:
                continue
            clusters.append(f"{floor}/{row['true_room']}")
            for v, p in pt.items():
                if variants is None or v in variants:
                    p_true.setdefault(v, []).append(float(p))
    n = len(clusters)
    return np.array(clusters), {v: np.array(x) for v, x in p_true.items() if len(x) == n}


def _room_scores(paths: list[Path]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """:func:`report_room_scores` of several fold files, concatenated (the variants every file scores)."""
    parts = [report_room_scores(json.loads(Path(path).read_text())) for path in paths]
    common = set.intersection(*(set(p) for _, p in parts)) if parts else set()
    return (np.concatenate([c for c, _ in parts]) if parts else np.array([]),
            {v: np.concatenate([p[v] for _, p in parts]) for v in VARIANTS if v in common})


def paired_bootstrap(clusters: np.ndarray, p_true: dict[str, np.ndarray], reference: str
                     ) -> dict[str, dict[str, float]]:
    """Each variant's pooled log loss minus ``reference``'s on the same rooms, with its standard error from
    a bootstrap over whole true rooms (:func:`semgraph.evaluation.metrics.paired_log_loss_difference`,
    2000 resamples, the same for every variant): ``{variant: {"difference": d, "se": s}}``."""
    from semgraph.evaluation.metrics import paired_log_loss_difference

    if reference not in p_true or not len(clusters):
        return {}
    out = {}
    for v, x in p_true.items():
        d = paired_log_loss_difference(x, p_true[reference], clusters)
        out[v] = {"difference": d["difference"], "se": d["se"]}
    return out


def summarise(paths: list[Path]) -> dict:
    folds = [_fold_rows(p) for p in paths]
    groups: dict[str, list[dict]] = {}
    for f in folds:
        groups.setdefault(fold_group(f), []).append(f)
    if "building" in groups and "selected" in groups:
        groups["floors+building"] = groups["selected"] + groups["building"]
    pooled = {}
    for key, fs in groups.items():
        out = {}
        for v in VARIANTS:
            got = [f["variants"][v] for f in fs if v in f["variants"]]
            n = np.array([g["n"] for g in got], dtype=float)
            if not got:
                continue
            out[v] = {m: float(np.sum(n * np.array([g[m] for g in got])) / n.sum()) for m in ("accuracy", "log_loss", "ece")}
            out[v]["rooms"] = int(n.sum())
            out[v]["folds"] = sorted(h for f in fs for h in f["held_out"])
        pooled[key] = out
    best = {k: min(v, key=lambda name: v[name]["log_loss"]) for k, v in pooled.items()}
    paired = {}
    for key, fs in groups.items():
        clusters, p_true = _room_scores([f["file"] for f in fs])
        paired[key] = paired_bootstrap(clusters, p_true, best[key])
    return {"folds": folds, "pooled": pooled, "lowest_log_loss": best, "paired_vs_lowest": paired,
            "paired_note": "log loss minus the lowest's on the same rooms, standard error from a bootstrap over "
                           "true rooms (2000 resamples); a difference within 2 SE is not resolved by these folds",
            "note": "ECE pooled as a room-weighted mean of the per-fold ECE (not recomputed from pooled bins)"}


def to_markdown(rep: dict, command: str) -> str:
    lines = ["# Pipeline choices on held-out training floors (SIMULATION)", "",
             f"Command: `{command}`. Real COLD maps, outlines and routes; simulated sensors, looks and objects "
             "(independent world). Each fold learns models and ontology on two of Stockholm floors 4/5/7 and runs the "
             "pipeline on sequences of the third; floor 6 (the test floor) is not used. A building fold (if any) learns "
             "them on every Saarbrücken map and runs on the same Stockholm floor 4/5/7 sequences. Variants re-infer the same "
             "final maps. Log loss in nats (lower is better).", ""]
    if rep.get("note_folds"):
        lines += [f"Fold folders: {rep['note_folds']}", ""]
    for key, pooled in rep["pooled"].items():
        paired = (rep.get("paired_vs_lowest") or {}).get(key) or {}
        title = {"building": "Building fold: trained on Saarbrücken, run on Stockholm floors 4/5/7",
                 "floors+building": "Floor folds and the building fold pooled"}.get(key, f"Size classes `{key}` (pooled over folds)")
        lines += [f"## {title}", "",
                  "| variant | rooms | mapped-room accuracy | log loss | vs lowest (± SE) | ECE |", "|---|---|---|---|---|---|"]
        for v, s in pooled.items():
            mark = " (lowest log loss)" if rep["lowest_log_loss"].get(key) == v else ""
            pv = paired.get(v)
            vs = "" if pv is None else f"{pv['difference']:+.3f} ± {pv['se']:.3f}"
            lines.append(f"| {v}{mark} | {s['rooms']} | {100 * s['accuracy']:.1f} % | {s['log_loss']:.3f} | {vs} | {s['ece']:.3f} |")
        lines.append("")
    lines += ["## Per fold", "", "| held out | trained on | size classes | variant | rooms | accuracy | log loss | ECE |",
              "|---|---|---|---|---|---|---|---|"]
    for f in rep["folds"]:
        where = "" if f.get("trained_building", "Stockholm") == "Stockholm" else f"{f['trained_building']} "
        for v, s in f["variants"].items():
            lines.append(f"| {', '.join(f['held_out'])} | {where}{', '.join(f['trained_on'])} | {f['size_classes']} | {v} | "
                         f"{s['n']} | {100 * s['accuracy']:.1f} % | {s['log_loss']:.3f} | {s['ece']:.3f} |")
    lines += ["", rep["note"] + ".", ""]
    if rep.get("paired_vs_lowest"):
        lines += ["'vs lowest': " + rep["paired_note"] + ".", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    from semgraph.atomicio import atomic_write_text

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--from", dest="from_", nargs="+", default=None, help="existing fold folders (or JSON files) to summarise")
    p.add_argument("--work", default="heldout-floor-folds", help="folder for the fold runs")
    p.add_argument("--sequences", nargs="+", default=["cloudy_a1", "night_b"], help="sequence suffixes per held-out floor")
    p.add_argument("--compare-size", action="store_true", help="also run each fold with --size-classes selected-3")
    p.add_argument("--building-fold", action="store_true",
                   help="also run the leave-one-building-out fold (trained on Saarbrücken, run on the same Stockholm "
                        "floor 4/5/7 sequences)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--note", default=None, help="with --from: how the fold folders were made (printed under the command)")
    p.add_argument("-o", "--out", default=str(RESULTS))
    a = p.parse_args(argv)
    paths: list[Path] = []
    if a.from_:
        for x in a.from_:
            x = Path(x)
            paths += sorted(x.glob("eval_*.json")) if x.is_dir() else [x]
        command = "python benchmarks/heldout_floor_selection.py --from " + " ".join(a.from_)
    else:
        for held in FLOORS:
            for sc in ("selected", "selected-3") if a.compare_size else ("selected",):
                seqs = [f"{held}_{s}" for s in a.sequences]
                paths.append(run_fold(held, seqs, sc, Path(a.work) / f"{held}_{sc}", a.workers))
        command = ("python benchmarks/heldout_floor_selection.py --sequences " + " ".join(a.sequences)
                   + (" --compare-size" if a.compare_size else ""))
    if a.building_fold and not a.from_:
        seqs = [f"{held}_{s}" for held in FLOORS for s in a.sequences]
        paths.append(run_building_fold(seqs, "selected", Path(a.work) / "building_saarbrucken", a.workers))
        command += " --building-fold"
    rep = summarise(paths)
    rep["command"] = command
    if a.note:
        rep["note_folds"] = a.note
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "heldout_floor_selection.json", json.dumps(rep, indent=1))
    md = to_markdown(rep, command)
    atomic_write_text(out / "heldout_floor_selection.md", md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
