"""Room shape / size per mapped room: the room-extent model against the places' laser readings, same
building and across buildings.

SIMULATION, like ``semgraph eval``: real COLD maps, outlines and routes; simulated odometry and laser
(ray-cast in the real maps); the protocol's models are trained on Stockholm floors 4/5/7 (the same
cache entry as ``semgraph eval``).  Each test sequence runs through the whole pipeline; on the final
map every mapped room whose true room (the one most of its places lie in) has an annotated outline
is scored against that outline's shape / size class (the classes the protocol chose on the training
floors):

* ``room extent`` -- arg-max of the room-extent model's likelihood
  (:mod:`semgraph.properties.room_extent`: the room's free space on the laser map);
* ``place readings`` -- arg-max of the product of the room's places' laser likelihoods (what the
  ``evidence_per_room`` link makes of them);
* ``both`` -- arg-max of their product (the protocol's ``extent_and_places`` room geometry);
* ``fused`` -- arg-max of the fused room model (extent features and the pooled place readings as its
  input, learned on cross-fitted training runs; the protocol's ``fused`` room geometry).

Class-averaged accuracy (the mean of the per-class recalls) and plain accuracy, per test set.  A mapped
room is the unit here (the laser_properties benchmark scores single scans).

Run::

    python benchmarks/room_extent.py                  # Stockholm floor 6 and Saarbrücken, writes results/room_extent.*
    python benchmarks/room_extent.py --per-map 1      # fewer Saarbrücken sequences
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
SOURCES = ("room extent", "place readings", "both", "fused")


def score_sequence(job: dict) -> list[dict]:
    """One test sequence through the pipeline (:func:`~semgraph.evaluation.protocol.extent_training.extent_samples`);
    per scored mapped room and property the true class, the room-extent likelihood and the pooled place readings."""
    from semgraph.evaluation.protocol.extent_training import extent_samples

    models = job["models"]
    rows = []
    for r in extent_samples(job):
        feats = np.asarray(r["features"], dtype=float)[None, :]
        for prop, label in r["labels"].items():
            model = models.room_extent_models.get(prop)
            if model is None or prop not in r["values"]:
                continue
            values = r["values"][prop]
            lik = dict(zip((str(c) for c in model.classes_), model.predict_likelihood(feats)[0]))
            ext = np.array([max(lik.get(v, 0.0), 1e-12) for v in values])
            row = {"sequence": r["sequence"], "room": r["room"], "true_room": r["true_room"], "property": prop,
                   "true": label, "values": values, "room_extent": (ext / ext.sum()).tolist(),
                   "place_log_likelihood": r["place_log_likelihood"][prop]}
            fused = getattr(models, "fused_geometry_models", {}).get(prop)
            if fused is not None:
                order = [values.index(v) for v in fused.reading_values]
                x = np.hstack([feats[0], np.asarray(r["reading_features"][prop])[order]])[None, :]
                flik = dict(zip((str(c) for c in fused.classes_), fused.predict_likelihood(x)[0]))
                row["fused"] = [max(flik.get(v, 0.0), 1e-12) for v in values]
            rows.append(row)
    return rows


def _summary(rows: list[dict]) -> dict:
    out: dict = {}
    for prop in sorted({r["property"] for r in rows}):
        sel = [r for r in rows if r["property"] == prop and r["place_log_likelihood"] is not None]
        y = [r["true"] for r in sel]
        preds = {}
        for r in sel:
            v = r["values"]
            ext = np.log(np.asarray(r["room_extent"]))
            pl = np.asarray(r["place_log_likelihood"])
            scores = [("room extent", ext), ("place readings", pl), ("both", ext + pl)]
            if "fused" in r:
                scores.append(("fused", np.log(np.asarray(r["fused"]))))
            for name, score in scores:
                preds.setdefault(name, []).append(v[int(np.argmax(score))])
        out[prop] = {"rooms": len(sel), "classes": dict(Counter(y))}
        for name, p in preds.items():
            rec = [np.mean([a == c for a, t in zip(p, y) if t == c]) for c in sorted(set(y))]
            out[prop][name] = {"class_averaged": float(np.mean(rec)), "accuracy": float(np.mean([a == t for a, t in zip(p, y)]))}
    return out


def main(argv=None) -> int:
    from results_io import write_results

    from semgraph.evaluation import batch
    from semgraph.evaluation.protocol import load_or_train_models, select_test_sequences
    from semgraph.evaluation.protocol.settings import DEFAULT_WORLD_MODEL, TRAIN_BUILDING, TRAIN_FLOORS

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--per-map", type=int, default=None, help="Saarbrücken sequences per map (default: all)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("-o", "--out", default=str(RESULTS))
    a = p.parse_args(argv)
    t0 = time.perf_counter()
    # the same arguments as `semgraph eval` (so the same cache entry)
    models = load_or_train_models(building=TRAIN_BUILDING, floors=tuple(TRAIN_FLOORS), ontology_source="learned",
                                  max_places_per_sequence=40, world="independent", world_model=DEFAULT_WORLD_MODEL,
                                  size_classes="selected", shape_classes="selected", count_model="selected",
                                  room_extent_max_steps=None, workers=a.workers)
    sets = {"Stockholm floor 6 (same building)": ("Stockholm", select_test_sequences("Stockholm")),
            "Saarbrücken (trained on Stockholm)": ("Saarbrucken", select_test_sequences("Saarbrucken", floor=None,
                                                                                         limit_per_map=a.per_map))}
    report: dict = {"command": "python benchmarks/room_extent.py" + (f" --per-map {a.per_map}" if a.per_map else ""),
                    "simulation": "real COLD maps, outlines and routes; simulated odometry and laser",
                    "training": models.info.get("room_extent"), "tests": {}}
    for name, (building, seqs) in sets.items():
        jobs = [{"building": building, "sequence": q, "models": models, "seed": 0, "world": "independent",
                 "world_model": DEFAULT_WORLD_MODEL} for q in seqs]
        res = batch.run_batch(score_sequence, jobs, workers=a.workers, progress=False)
        rows = [r for x in res if x.ok for r in x.value]
        report["tests"][name] = {"sequences": [x.job["sequence"] for x in res if x.ok],
                                 "failed": {x.job["sequence"]: x.error for x in res if not x.ok},
                                 "summary": _summary(rows)}
    report["seconds"] = time.perf_counter() - t0
    lines = ["# Room shape / size per mapped room: room extent vs place readings (SIMULATION)", "",
             f"Command: `{report['command']}` ({report['seconds']:.0f} s). Real COLD maps, outlines and routes; simulated "
             "odometry and laser. Models trained on Stockholm floors 4/5/7 (the `semgraph eval` cache entry). Unit: a mapped "
             "room, scored against the shape / size class of its true room's annotated outline (the classes chosen on the "
             "training floors). `both` = the product, as in the map.", ""]
    tr = report["training"] or {}
    for prop, d in (tr.get("per_property") or {}).items():
        for key, what in (("leave_one_floor_out", "Room-extent"), ("fused_leave_one_floor_out", "Fused room")):
            if key not in d:
                continue
            held = ", ".join(f"{k} {100 * v['class_averaged']:.1f} % / {v['class_averaged_log_loss']:.3f} nats"
                             for k, v in d[key].items())
            lines.append(f"{what} {prop} model, leave-one-floor-out on the training floors' mapped rooms "
                         f"(class-averaged accuracy / log loss): {held}.")
    lines.append("")
    for name, t in report["tests"].items():
        lines += [f"## {name}", "", f"{len(t['sequences'])} sequences" + (f"; failed: {t['failed']}" if t["failed"] else "")
                  + ".", "", "| property | rooms | source | class-averaged | accuracy |", "|---|---|---|---|---|"]
        for prop, s in t["summary"].items():
            for src in SOURCES:
                if src in s:
                    lines.append(f"| {prop} | {s['rooms']} | {src} | {100 * s[src]['class_averaged']:.1f} % | "
                                 f"{100 * s[src]['accuracy']:.1f} % |")
        lines.append("")
    md = "\n".join(lines)
    write_results(a.out, "room_extent", report, md, default=str)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
