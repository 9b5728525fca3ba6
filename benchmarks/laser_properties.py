"""Shape, size and doorway property models on COLD-Stockholm: train floors 4, 5, 7; test floor 6.

Protocol (Pronobis & Jensfelt, ICRA 2012, Sec. V-a / VI): 360 degree laser scans are ray-cast in the
COLD ground-truth occupancy maps at the place positions of every topological map (sequence) of a
floor, with a range limit and Gaussian range noise; shape and size labels come from the
ground-truth room outlines (minimum-area rectangle rules of
:mod:`semgraph.properties.room_geometry`), doorway labels from the COLD place category ``DW``.

* Classifier choice: calibrated RBF SVM (the paper's), random forest and gradient boosting are all
  trained on floors 4/5/7.  The one *selected* is the best by leave-one-floor-out cross-validation
  on the training floors (floor 6 is not used for the choice); the test figures of all three on
  floor 6 are reported as well, so the "best on the test split" is visible too.
* Figures: class-averaged classification rate (mean per-class recall; the paper reports shape
  84.9 %, size 84.5 %), confusion matrices, top-label expected calibration error (10 bins) and a
  reliability table; doorway precision, recall and average precision.

* Cross-building (:func:`cross_building`): trained on every floor of one building, tested on the
  other (Stockholm -> Saarbrücken and back, scans ray-cast in each building's real maps), next to the
  same-building figures; size both with the paper's 3 m / 5 m longest-edge rule and with size classes
  learned from the training building's room areas (:class:`semgraph.properties.laser_size.SizeClasses`).
  The classifier is selected by the mean of the leave-one-building-out rates and leave-one-floor-out on
  Stockholm, so the two cross-building directions took part in the choice (a third building, Freiburg,
  is held out of the shared data for a clean test).

Run (a few minutes on one core)::

    python benchmarks/laser_properties.py            # writes benchmarks/results/laser_properties.{json,md}
    python benchmarks/laser_properties.py --quick    # subsampled smoke run, no files written
    python benchmarks/laser_properties.py --cross-building-only   # only the cross-building section
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

from semgraph.datasets.cold import list_sequences
from semgraph.datasets.cold_laser import cold_laser_samples
from semgraph.ontology.geometry_classes import outline_labels
from semgraph.properties.base import (
    ViewpointAccumulator,
    class_averaged_rate_from_confusion,
    confusion_matrix,
    expected_calibration_error,
    reliability_table,
)
from semgraph.properties.doorway import DoorwayModel
from semgraph.properties.laser_features import FEATURE_NAMES, scan_features
from semgraph.properties.scan_stretch import ScanStretch, stretched_copies
from semgraph.properties.shape_size import ShapeModel, SizeModel

RESULTS = Path(__file__).resolve().parent / "results"
TRAIN_FLOORS = ("floor4", "floor5", "floor7")
TEST_FLOORS = ("floor6",)
CLASSIFIERS = ("svm", "rf", "gbt")
PAPER = {"shape": 0.849, "size": 0.845}
SCANS_PER_PLACE = 4
SIM = {"n_beams": 360, "max_range": 10.0, "noise_std": 0.01, "noise_prop": 0.005}


def _sequences(floors):
    seqs = [s for s in list_sequences("Stockholm") if s.split("_")[0] in floors]
    if not seqs:
        raise SystemExit(f"no COLD Stockholm sequences for {floors}: is the shared data present?")
    return seqs


CALIBRATION_FOLDS = 3  # fewer than the models' default 5 to keep the run short


def _model(prop: str, clf: str):
    cls = {"shape": ShapeModel, "size": SizeModel, "doorway": DoorwayModel}[prop]
    return cls(classifier=clf, cv=CALIBRATION_FOLDS)


def _targets(samples, prop):
    if prop == "doorway":
        return np.ones(len(samples), bool), samples.doorway
    y = getattr(samples, prop)
    return y != "", y


def _evaluate(model, X, y, prop) -> dict:
    p = model.predict_proba(X)
    classes = list(model.classes_)
    y = np.where(y, "doorway", "no_doorway") if prop == "doorway" else np.asarray(y).astype(str)
    pred = model.predict(X)
    cm = confusion_matrix(y, pred, classes)
    out = {
        "classes": classes,
        "n_test": len(y),
        "class_averaged_rate": class_averaged_rate_from_confusion(cm),
        "accuracy": float(np.trace(cm) / cm.sum()),
        "per_class_recall": {c: (float(cm[i, i] / cm[i].sum()) if cm[i].sum() else None) for i, c in enumerate(classes)},
        "confusion_matrix": cm.tolist(),
        "ece": expected_calibration_error(p, y, classes),
        "reliability": reliability_table(p, y, classes),
    }
    if prop == "doorway":
        from sklearn.metrics import average_precision_score

        pd = model.p_doorway(X)
        truth = y == "doorway"
        for th in (0.3, 0.5, 0.7):
            hit = pd >= th
            tp = int((hit & truth).sum())
            out[f"threshold_{th:g}"] = {
                "precision": tp / max(int(hit.sum()), 1),
                "recall": tp / max(int(truth.sum()), 1),
                "n_predicted": int(hit.sum()),
            }
        out["precision"] = out["threshold_0.5"]["precision"]
        out["recall"] = out["threshold_0.5"]["recall"]
        out["average_precision"] = float(average_precision_score(truth, pd))
        out["n_doorways"] = int(truth.sum())
    return out


def _lofo(prop, clf, X, samples) -> float:
    """Mean class-averaged rate of leave-one-floor-out CV on the training floors."""
    mask, y = _targets(samples, prop)
    rates = []
    for floor in TRAIN_FLOORS:
        tr = mask & (samples.floor != floor)
        te = mask & (samples.floor == floor)
        m = _model(prop, clf).fit(X[tr], y[tr])
        rates.append(_evaluate(m, X[te], y[te], prop)["class_averaged_rate"])
    return float(np.mean(rates))


def _accumulation(models, seed, cap) -> dict:
    """Per-place accumulation on floor 6: several scans per place (random heading, 0.15 m position
    jitter: the robot moving about in the place), combined with :class:`ViewpointAccumulator`."""
    multi = cold_laser_samples(
        _sequences(TEST_FLOORS), rng=seed + 2, max_places_per_sequence=cap,
        scans_per_place=SCANS_PER_PLACE, position_jitter=0.15, **SIM,
    )
    X = scan_features(multi.ranges, multi.angles, multi.max_range)
    keys = np.array([f"{s}/{n}" for s, n in zip(multi.sequence, multi.node)])
    out = {"scans_per_place": SCANS_PER_PLACE, "position_jitter_m": 0.15, "n_places": int(np.unique(keys).size)}
    for prop, model in models.items():
        mask, y = _targets(multi, prop)
        y = np.where(y, "doorway", "no_doorway") if prop == "doorway" else np.asarray(y).astype(str)
        p = model.predict_proba(X[mask])
        acc = ViewpointAccumulator(model.classes_, threshold=0.05, n_heading_bins=8)
        n_sig = sum(acc.update(k, pk, h) for k, pk, h in zip(keys[mask], p, multi.heading[mask]))
        places = acc.places()
        truth = {k: t for k, t in zip(keys[mask], y[mask])}
        pred = [model.classes_[int(np.argmax(acc.distribution(k)))] for k in places]
        cm_place = confusion_matrix([truth[k] for k in places], pred, model.classes_)
        cm_scan = confusion_matrix(y[mask], model.classes_[p.argmax(axis=1)], model.classes_)
        out[prop] = {
            "single_scan_class_averaged_rate": class_averaged_rate_from_confusion(cm_scan),
            "accumulated_place_class_averaged_rate": class_averaged_rate_from_confusion(cm_place),
            "n_places": len(places),
            "significant_updates": int(n_sig),
            "n_updates": int(mask.sum()),
        }
        print(f"accumulated {prop}: scan rate {out[prop]['single_scan_class_averaged_rate']:.3f} -> "
              f"place rate {out[prop]['accumulated_place_class_averaged_rate']:.3f}", flush=True)
    return out


def run(quick: bool = False, seed: int = 0) -> dict:
    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()
    cap = 25 if quick else None
    train = cold_laser_samples(_sequences(TRAIN_FLOORS), rng=seed, max_places_per_sequence=cap, progress=True, **SIM)
    test = cold_laser_samples(_sequences(TEST_FLOORS), rng=seed + 1, max_places_per_sequence=cap, progress=True, **SIM)
    t_sim = time.perf_counter() - t0
    Xtr = scan_features(train.ranges, train.angles, train.max_range)
    Xte = scan_features(test.ranges, test.angles, test.max_range)
    t_feat = time.perf_counter() - t0 - t_sim
    report: dict = {
        "protocol": {
            "train_floors": list(TRAIN_FLOORS),
            "test_floors": list(TEST_FLOORS),
            "n_train_sequences": int(np.unique(train.sequence).size),
            "n_test_sequences": int(np.unique(test.sequence).size),
            "n_train_scans": len(train),
            "n_test_scans": len(test),
            "scans_per_place": 1,
            "simulation": SIM,
            "features": list(FEATURE_NAMES),
            "seed": seed,
            "quick": quick,
            "label_counts": {
                split: {
                    "shape": {str(k): int(v) for k, v in zip(*np.unique(s.shape[s.shape != ""], return_counts=True))},
                    "size": {str(k): int(v) for k, v in zip(*np.unique(s.size[s.size != ""], return_counts=True))},
                    "doorway": int(s.doorway.sum()),
                }
                for split, s in (("train", train), ("test", test))
            },
        },
        "paper": {"shape_class_averaged_rate": PAPER["shape"], "size_class_averaged_rate": PAPER["size"]},
        "timing_s": {"ray_casting": t_sim, "features": t_feat},
        "properties": {},
    }
    models = {}
    with threadpool_limits(1):  # the machine is shared; also makes timings comparable
        for prop in ("shape", "size", "doorway"):
            mask_tr, ytr = _targets(train, prop)
            mask_te, yte = _targets(test, prop)
            per_clf = {}
            fitted = {}
            for clf in CLASSIFIERS:
                t = time.perf_counter()
                lofo = _lofo(prop, clf, Xtr, train)
                t_cv = time.perf_counter() - t
                t = time.perf_counter()
                model = _model(prop, clf).fit(Xtr[mask_tr], ytr[mask_tr])
                t_fit = time.perf_counter() - t
                fitted[clf] = model
                res = _evaluate(model, Xte[mask_te], yte[mask_te], prop)
                res.update({"lofo_class_averaged_rate": lofo, "fit_s": t_fit, "lofo_s": t_cv})
                per_clf[clf] = res
                print(
                    f"{prop:8s} {clf:4s} LOFO {lofo:.3f}  test rate {res['class_averaged_rate']:.3f}  "
                    f"ECE {res['ece']:.3f}  fit {t_fit:.1f}s",
                    flush=True,
                )
            selected = max(CLASSIFIERS, key=lambda c: per_clf[c]["lofo_class_averaged_rate"])
            best_test = max(CLASSIFIERS, key=lambda c: per_clf[c]["class_averaged_rate"])
            report["properties"][prop] = {"selected_by_lofo": selected, "best_on_test": best_test, "classifiers": per_clf}
            models[prop] = fitted[selected]
        report["accumulation"] = _accumulation(models, seed, cap)
    report["timing_s"]["total"] = time.perf_counter() - t0
    report["environment"] = {"python": sys.version.split()[0], "platform": platform.platform()}
    return report


CROSS_CLASSIFIERS = ("svm",)  # rf is ten times slower to fit; it did not help in the trial runs
CROSS_CAP = 25  # places per sequence in the cross-building section (both buildings, every sequence)


def _room_areas(building: str) -> dict:
    from semgraph.datasets.cold import list_groundtruth, load_groundtruth

    out = {}
    for key in list_groundtruth(building):
        for r in load_groundtruth(building, key, load_image=False).rooms.values():
            out[(key, r.id)] = r.area
    return out


def _selected_labels(buildings) -> tuple[dict, dict]:
    """Per building: the shape / size classes that the evaluation protocol would choose on its annotated maps
    (:func:`~semgraph.ontology.geometry_classes.select_geometry_classes`, leave one map out), and every
    room's polygon ``{(map key, room id): (N, 2) outline}``."""
    from semgraph.datasets.cold import list_groundtruth, load_groundtruth
    from semgraph.ontology import load_ontology
    from semgraph.ontology.geometry_classes import candidate_classes, select_geometry_classes
    from semgraph.ontology.learning import COLD_TO_OFFICE, annotated_maps_from_cold

    cats = load_ontology("office").category_names
    chosen, polygons = {}, {}
    for b in buildings:
        keys = list_groundtruth(b)
        maps = annotated_maps_from_cold(b, floors=keys)
        chosen[b] = {p: select_geometry_classes(maps, p, COLD_TO_OFFICE, cats)[0] for p in ("shape", "size")}
        both = candidate_classes("shape", shape_features=("ratio", "equivalent_ratio"))
        chosen[b]["shape_equivalent"] = select_geometry_classes(maps, "shape", COLD_TO_OFFICE, cats, candidates=both)[0]
        polygons[b] = {(k, r.id): r.polygon for k in keys for r in load_groundtruth(b, k, load_image=False).rooms.values()}
    return chosen, polygons


def _rate(model, X, y) -> float:
    pred = model.classes_[np.argmax(model.predict_proba(X), axis=1)]
    return class_averaged_rate_from_confusion(confusion_matrix(y, pred, list(model.classes_)))


#: diagnostic only: rooms whose outline fills less of its minimum-area rectangle (an L- or U-shaped corridor)
#: get a shape label from a rectangle that is mostly not the room; rates without them are shown beside
FILL_MIN = 0.6


def _outline_fill(s, polygons: dict) -> np.ndarray:
    """``(n,)`` area of each scan's room outline over the area of its minimum-area rectangle (1 for no outline)."""
    from semgraph.properties.room_geometry import fit_room_rectangle

    cache: dict = {}
    out = np.ones(len(s.floor))
    for i, key in enumerate(zip(s.floor, s.room)):
        if key in polygons:
            if key not in cache:
                try:
                    g = fit_room_rectangle(polygons[key])
                    cache[key] = g.area / (g.long * g.short)
                except ValueError:  # degenerate outline: no label either
                    cache[key] = 1.0
            out[i] = cache[key]
    return out


#: training-time stretch of the ``*_stretched`` variants (fixed before their first run, not tuned)
STRETCH = ScanStretch(max_factor=1.5, copies=3)


def _stretched_rows(s, polygons: dict, chosen: dict, seed: int):
    """Features ``(c n, n_features)`` of :data:`STRETCH` copies of every scan of ``s`` whose room has an
    outline, their labels ``{prop: (c n,)}`` under the building's ``chosen`` classes, and the source rows."""
    has = np.array([bool(lab) and (f, r) in polygons for f, r, lab in zip(s.floor, s.room, s.size)])
    idx = np.flatnonzero(has)

    polys = [polygons[(s.floor[i], s.room[i])] for i in idx]
    classes = {p: chosen[p] for p in ("shape", "size")}
    ranges, labs, src = stretched_copies(s.ranges[idx], s.angles, s.heading[idx], polys,
                                         lambda poly: outline_labels(classes, poly), STRETCH,
                                         s.max_range, rng=seed + 20)
    return scan_features(ranges, s.angles, s.max_range), labs, idx[src]


#: places per floor-plan space of the ``*_floorplans`` variants (the protocol's value)
FLOORPLAN_PLACES = 2


def _floorplan_rows(chosen: dict, seed: int) -> dict | None:
    """Per training building ``b``: features, ``{prop: labels}`` under ``b``'s selected classes, room groups and
    the number of plans of scans ray-cast in maps drawn from the OFFICE floor plans of the data root
    (:func:`semgraph.simulation.floorplan_laser.floorplan_laser_samples`; other buildings, none of them a COLD
    one); None when the data root has no floor plans."""
    from semgraph.config import DataNotFoundError
    from semgraph.datasets.floorplans import load_floorplans
    from semgraph.simulation.floorplan_laser import floorplan_laser_samples

    try:
        plans = load_floorplans("OFFICE")
    except DataNotFoundError:
        return None
    out = {}
    for b, c in chosen.items():
        s = floorplan_laser_samples(plans, {p: c[p] for p in ("shape", "size")}, places_per_space=FLOORPLAN_PLACES,
                                    rng=seed + 30, **SIM)
        out[b] = (scan_features(s.ranges, s.angles, s.max_range), {"shape": s.shape, "size": s.size}, s.room, len(plans))
    return out


def cross_building(seed: int = 0, cap: int | None = CROSS_CAP) -> dict:
    """Leave-one-building-out (Stockholm <-> Saarbrücken) class-averaged rates of shape and size, plus
    leave-one-floor-out on Stockholm; see the module docstring."""
    from threadpoolctl import threadpool_limits

    from semgraph.properties.laser_size import SizeClasses

    t0 = time.perf_counter()
    bld = ("Stockholm", "Saarbrucken")
    samples = {b: cold_laser_samples(list_sequences(b), building=b, rng=seed + 10 + i, max_places_per_sequence=cap,
                                     progress=True, **SIM) for i, b in enumerate(bld)}
    t_sim = time.perf_counter() - t0
    X = {b: scan_features(s.ranges, s.angles, s.max_range) for b, s in samples.items()}
    areas = {b: _room_areas(b) for b in bld}
    classes = {b: SizeClasses.learn([a for (k, rid), a in areas[b].items() if rid.split("-")[1] not in ("DW", "UN")],
                                    source=f"natural breaks of the {b} room areas") for b in bld}
    chosen, polygons = _selected_labels(bld)

    def labels(prop, b, train_b):
        s = samples[b]
        if prop == "size_learned":
            sc = classes[train_b]
            return np.array([sc.label(areas[b][(f, r)]) if lab else "" for f, r, lab in zip(s.floor, s.room, s.size)])
        if prop.endswith(("_selected", "_equivalent")):  # the classes chosen on the TRAINING building's maps
            c = chosen[train_b][prop if prop.endswith("_equivalent") else prop.split("_")[0]]
            return np.array([outline_labels({"p": c}, polygons[b][(f, r)])["p"] if lab and (f, r) in polygons[b] else ""
                             for f, r, lab in zip(s.floor, s.room, s.size)])
        return getattr(s, prop)

    out = {"n_scans": {b: len(s) for b, s in samples.items()}, "places_per_sequence": cap, "simulation": SIM,
           "size_classes_m2": {b: list(classes[b].thresholds) for b in bld},
           "selected_classes": {b: {p: c.describe() for p, c in chosen[b].items()} for b in bld}, "properties": {},
           "stretch": STRETCH.describe()}
    stretched = {b: _stretched_rows(samples[b], polygons[b], chosen[b], seed) for b in bld}
    plans = _floorplan_rows(chosen, seed)
    if plans:
        out["floorplans"] = {b: {"scans": len(plans[b][2]), "plans": plans[b][3]} for b in bld}

    def training_rows(prop, b, rows):
        """Features, labels and room groups of building ``b``'s scans selected by ``rows`` (bool), plus their
        stretched copies for the ``*_stretched`` variants."""
        y = labels(prop.replace("_stretched", "_selected").replace("_floorplans", "_selected"), b, b)
        xs, ys, gs = [X[b][rows]], [y[rows]], [samples[b].room[rows]]
        if prop.endswith("_floorplans"):  # other buildings' rows, labelled with b's classes, in every fold
            xp, yp, gp, _n = plans[b]
            xs.append(xp), ys.append(yp[prop.split("_")[0]]), gs.append(gp)
        if prop.endswith("_stretched"):
            xc, yc, src = stretched[b]
            keep = rows[src]
            xs.append(xc[keep]), ys.append(yc[prop.split("_")[0]][keep]), gs.append(samples[b].room[src][keep])
        xa, ya, ga = np.vstack(xs), np.concatenate(ys), np.concatenate(gs)
        m = ya != ""
        return xa[m], ya[m], ga[m]

    fill = {b: _outline_fill(samples[b], polygons[b]) for b in bld}
    convex: dict[str, dict[str, float]] = {}
    out["convex_only"] = {"fill_min": FILL_MIN, "rates": convex,
                          "excluded_rooms": {b: sorted({f"{f} {r} ({v:.2f})" for f, r, v in
                                                        zip(samples[b].floor, samples[b].room, fill[b]) if v < FILL_MIN})
                                             for b in bld}}
    with threadpool_limits(1):
        for prop in ("shape", "size", "size_learned", "shape_selected", "size_selected", "shape_stretched",
                     "size_stretched", "shape_equivalent", *(("shape_floorplans", "size_floorplans") if plans else ())):
            cls = ShapeModel if prop.startswith("shape") else SizeModel
            test_prop = prop.replace("_stretched", "_selected").replace("_floorplans", "_selected")
            res = {}
            for clf in CROSS_CLASSIFIERS:
                r = {}
                for tr, te in (bld, bld[::-1]):
                    xtr, ytr, gtr = training_rows(prop, tr, np.ones(len(samples[tr]), bool))
                    yte = labels(test_prop, te, tr)
                    mte = yte != ""
                    m = cls(classifier=clf, cv=CALIBRATION_FOLDS).fit(xtr, ytr, groups=gtr)
                    r[f"{tr}->{te}"] = _rate(m, X[te][mte], yte[mte])
                    if prop != test_prop or prop.endswith(("_selected", "_equivalent")):  # diagnostic (see FILL_MIN)
                        keep = mte & (fill[te] >= FILL_MIN)
                        convex.setdefault(prop, {})[f"{tr}->{te}"] = _rate(m, X[te][keep], yte[keep])
                s = samples["Stockholm"]
                y = labels(test_prop, "Stockholm", "Stockholm")
                lofo = []
                for f in np.unique(s.floor):
                    te_ = (y != "") & (s.floor == f)
                    m = cls(classifier=clf, cv=CALIBRATION_FOLDS).fit(*training_rows(prop, "Stockholm", s.floor != f))
                    lofo.append(_rate(m, X["Stockholm"][te_], y[te_]))
                r["lofo_stockholm"] = float(np.mean(lofo))
                r["selection_score"] = float(np.mean([r["Stockholm->Saarbrucken"], r["Saarbrucken->Stockholm"],
                                                      r["lofo_stockholm"]]))
                res[clf] = r
                print(f"cross {prop:12s} {clf}: " + ", ".join(f"{k} {v:.3f}" for k, v in r.items()), flush=True)
            sel = max(res, key=lambda c: res[c]["selection_score"])
            out["properties"][prop] = {"selected": sel, "classifiers": res}
    out["timing_s"] = {"ray_casting": t_sim, "total": time.perf_counter() - t0}
    return out


def _cross_markdown(c: dict, same: dict | None) -> list[str]:
    lines = ["## Cross-building (leave one building out)", "",
             (f"Every sequence of both buildings, {c['places_per_sequence']} places per sequence, one simulated scan "
              f"per place ({c['n_scans']['Stockholm']} Stockholm / {c['n_scans']['Saarbrucken']} Saarbrücken scans), "
              "trained on every floor of one building and tested on the other. `size` uses the paper's 3 m / 5 m "
              "longest-edge rule; `size_learned` uses size classes learned from the *training* building's room "
              "areas (natural breaks; Stockholm: small < {:.1f} m² <= medium < {:.1f} m² <= large), applied to both "
              "buildings' labels; `shape_selected` / `size_selected` use the classes the evaluation protocol chooses "
              "on the *training* building's annotated maps (leave one map out; {}); `shape_stretched` / `size_stretched` "
              "are trained on the same labels plus " + c.get("stretch", "stretched copies") + " and tested on the real "
              "scans; `shape_equivalent` uses the shape classes chosen the same way among boundaries on the side "
              "ratio *and* on the equivalent rectangle's ratio (the rectangle with the outline's area and perimeter; "
              + "; ".join(f"{b}: {d.get('shape_equivalent', '?')}" for b, d in c.get("selected_classes", {}).items())
              + ")" + ("; `shape_floorplans` / `size_floorplans` are trained on the same labels plus " + ", ".join(
                  f"{v['scans']} scans ({b}'s classes)" for b, v in c["floorplans"].items())
                  + f" ray-cast in maps drawn from the {next(iter(c['floorplans'].values()))['plans']} OFFICE floor plans "
                  "of the data root (other buildings, none of them a COLD one; the simulator's rasteriser: walls "
                  "between spaces, doors at the portals, open between corridors; no furniture; "
                  f"{FLOORPLAN_PLACES} places per space)" if c.get("floorplans") else "")
              + ". Selection of the classifier: "
              "mean of both cross-building rates and Stockholm leave-one-floor-out (LOFO), so the cross-building "
              "rates took part in the choice.").format(*c["size_classes_m2"]["Stockholm"],
                                                       "; ".join(f"{b}: {', '.join(v for k, v in d.items() if k in ('shape', 'size'))}"
                                                                 for b, d in c.get("selected_classes", {}).items())),
             "", "| property | classifier | Stockholm -> Saarbrücken | Saarbrücken -> Stockholm | LOFO Stockholm | "
             "same building (floor 6, above) | paper (Table II, same building) |", "|---|---|---|---|---|---|---|"]
    for prop, r in c["properties"].items():
        for clf, v in r["classifiers"].items():
            base = prop if prop in ("shape", "size") else None
            sb = "–"
            if same and base in same and clf in same[base]["classifiers"]:
                sb = _fmt(same[base]["classifiers"][clf]["class_averaged_rate"])
            paper = _fmt(PAPER.get(base)) if base in PAPER else "–"
            lines.append(f"| {prop} | {clf}{' (selected)' if clf == r['selected'] else ''} | "
                         f"{_fmt(v['Stockholm->Saarbrucken'])} | {_fmt(v['Saarbrucken->Stockholm'])} | "
                         f"{_fmt(v['lofo_stockholm'])} | {sb} | {paper} |")
    lines += ["", ("Paper figures are the paper's (real scans, one building), not measured here. The issue-10 target "
                   "is >= 80 % class-averaged for shape and size trained on Stockholm and tested on Saarbrücken."), ""]
    cv = c.get("convex_only")
    if cv and cv.get("rates"):
        ex = "; ".join(f"{b}: {', '.join(v) or 'none'}" for b, v in cv["excluded_rooms"].items())
        lines += [(f"Diagnostic, not a result: the same models scored only on rooms whose outline fills at least "
                   f"{100 * cv['fill_min']:.0f} % of its minimum-area rectangle (excluded: {ex}; an L- or U-shaped room "
                   "gets its shape label from a rectangle that is mostly not the room): "
                   + "; ".join(f"{p} " + ", ".join(f"{d} {_fmt(v)}" for d, v in r.items()) for p, r in cv["rates"].items())
                   + "."), ""]
    return lines


def _seeds_markdown(runs: dict) -> list[str]:
    """The stretched-copies variants against the same labels without them, over several seeds (places,
    headings, noise and stretch factors drawn anew per seed)."""
    pairs = tuple((a, b) for a, b in (("shape_selected", "shape_stretched"), ("size_selected", "size_stretched"),
                                       ("shape_selected", "shape_floorplans"), ("size_selected", "size_floorplans"))
                  if all(b in r["properties"] for r in runs.values()))
    cols = ("Stockholm->Saarbrucken", "Saarbrucken->Stockholm", "lofo_stockholm")
    lines = ["### Stretched training copies and floor-plan scans over seeds", "",
             f"Same section re-run with seeds {', '.join(sorted(runs))} (`--extra-seeds`); svm; class-averaged rates. "
             "`score` is the selection score above (mean of the three); `score w/o test` leaves out the "
             "Stockholm -> Saarbrücken direction, the one the issue's target is measured on.", "",
             "| variant | seed | Stockholm -> Saarbrücken | Saarbrücken -> Stockholm | LOFO Stockholm | score | score w/o test |",
             "|---|---|---|---|---|---|---|"]
    shown = set()
    for pair in pairs:
        for prop in pair:
            if prop in shown:
                continue
            shown.add(prop)
            vals = []
            for seed in sorted(runs, key=int):
                v = runs[seed]["properties"][prop]["classifiers"]["svm"]
                row = [v[c] for c in cols]
                vals.append(row)
                lines.append(f"| {prop} | {seed} | " + " | ".join(_fmt(x) for x in row)
                             + f" | {_fmt(float(np.mean(row)))} | {_fmt(float(np.mean(row[1:])))} |")
            m = np.mean(vals, axis=0)
            lines.append(f"| **{prop}** | mean | " + " | ".join(_fmt(float(x)) for x in m)
                         + f" | {_fmt(float(np.mean(m)))} | {_fmt(float(np.mean(m[1:])))} |")
    means = {}
    for prop in (q for pair in pairs for q in pair):
        rows = [[runs[sd]["properties"][prop]["classifiers"]["svm"][c] for c in cols] for sd in runs]
        means[prop] = np.mean(rows, axis=0)
    lines += ["", "Variant minus the same labels without it, mean over the seeds (percentage points): " + "; ".join(
        f"{b}: Stockholm -> Saarbrücken {100 * (means[b][0] - means[a][0]):+.1f}, "
        f"Saarbrücken -> Stockholm {100 * (means[b][1] - means[a][1]):+.1f}, LOFO {100 * (means[b][2] - means[a][2]):+.1f}, "
        f"score w/o test {100 * (np.mean(means[b][1:]) - np.mean(means[a][1:])):+.1f}" for a, b in pairs) + "."]
    return lines + [""]


def _fmt(v) -> str:
    return "–" if v is None else f"{100 * v:.1f} %"


def to_markdown(rep: dict) -> str:
    p = rep["protocol"]
    lines = [
        "# Laser property models on COLD-Stockholm (train floors 4, 5, 7; test floor 6)",
        "",
        f"Scans: {p['n_train_scans']} training scans from {p['n_train_sequences']} sequences, "
        f"{p['n_test_scans']} test scans from {p['n_test_sequences']} floor-6 sequences; one simulated 360° scan "
        f"({p['simulation']['n_beams']} beams, range limit {p['simulation']['max_range']} m, noise "
        f"{p['simulation']['noise_std']} m + {p['simulation']['noise_prop']}·range) per place node, ray-cast in the "
        "ground-truth map. Shape/size labels: minimum-area rectangle of the ground-truth room outline; doorway "
        "places (category DW) carry no shape/size label. Classifier *selected* by leave-one-floor-out CV on "
        "floors 4/5/7 (LOFO); all classifiers' floor-6 figures shown. Calibration: Platt sigmoid on "
        f"{CALIBRATION_FOLDS} stratified folds. Generated by "
        "`python benchmarks/laser_properties.py`" + (" (--quick: subsampled)" if p["quick"] else "") + ".",
        "",
        f"Label counts (train / test): {json.dumps(p['label_counts'])}",
        "",
        "| property | classifier | LOFO rate (train floors) | floor-6 class-averaged rate | accuracy | ECE | paper |",
        "|---|---|---|---|---|---|---|",
    ]
    for prop, r in rep["properties"].items():
        for clf, c in r["classifiers"].items():
            tag = " (selected)" if clf == r["selected_by_lofo"] else ""
            paper = _fmt(PAPER.get(prop)) if prop in PAPER else "–"
            lines.append(
                f"| {prop} | {clf}{tag} | {_fmt(c['lofo_class_averaged_rate'])} | {_fmt(c['class_averaged_rate'])} | "
                f"{_fmt(c['accuracy'])} | {c['ece']:.3f} | {paper} |"
            )
    lines += ["", "## Doorway (P(doorway) >= threshold)", "",
              "| classifier | threshold | precision | recall | predicted | average precision |", "|---|---|---|---|---|---|"]
    d = rep["properties"]["doorway"]
    for clf, c in d["classifiers"].items():
        for th in ("0.3", "0.5", "0.7"):
            t = c[f"threshold_{th}"]
            lines.append(
                f"| {clf}{' (selected)' if clf == d['selected_by_lofo'] else ''} | {th} | {_fmt(t['precision'])} | "
                f"{_fmt(t['recall'])} | {t['n_predicted']} / {c['n_doorways']} true | {c['average_precision']:.3f} |"
            )
    lines += ["", "## Confusion matrices of the selected classifiers (rows: truth, columns: prediction)", ""]
    for prop, r in rep["properties"].items():
        c = r["classifiers"][r["selected_by_lofo"]]
        lines += [f"**{prop}** ({r['selected_by_lofo']})", "", "| truth \\ predicted | " + " | ".join(c["classes"]) + " |",
                  "|---" * (len(c["classes"]) + 1) + "|"]
        for name, row in zip(c["classes"], c["confusion_matrix"]):
            lines.append(f"| {name} | " + " | ".join(str(v) for v in row) + " |")
        lines.append("")
    lines += ["## Reliability of the selected classifiers (top-label confidence bins)", ""]
    for prop, r in rep["properties"].items():
        c = r["classifiers"][r["selected_by_lofo"]]
        lines += [f"**{prop}** ({r['selected_by_lofo']}, ECE {c['ece']:.3f})", "",
                  "| confidence bin | scans | mean confidence | accuracy |", "|---|---|---|---|"]
        for b in c["reliability"]:
            if b["count"]:
                lines.append(f"| [{b['lo']:.1f}, {b['hi']:.1f}) | {b['count']} | {b['confidence']:.3f} | {b['accuracy']:.3f} |")
        lines.append("")
    acc = rep["accumulation"]
    lines += ["## Spatio-temporal accumulation per place (floor 6, selected classifiers)", "",
              (f"{acc['scans_per_place']} scans per place (random heading, {acc['position_jitter_m']} m position "
               "jitter), combined per place by `ViewpointAccumulator` (8 heading bins, mean over viewpoints, "
               "threshold 0.05)."), "",
              "| property | single-scan rate | accumulated per-place rate | places | significant updates / updates |",
              "|---|---|---|---|---|"]
    for prop in ("shape", "size", "doorway"):
        a = acc[prop]
        lines.append(f"| {prop} | {_fmt(a['single_scan_class_averaged_rate'])} | "
                     f"{_fmt(a['accumulated_place_class_averaged_rate'])} | {a['n_places']} | "
                     f"{a['significant_updates']} / {a['n_updates']} |")
    lines.append("")
    lines += [
        "## Caveats",
        "",
        ("* The scans are simulated from the ground-truth occupancy maps (static walls and furniture, no people, "
        "Gaussian noise), not the robot's real scans; the paper's figures come from real laser scans, "
        "so the comparison with 84.9 % / 84.5 % is indicative only."),
        ("* All four floors are in one building with near-identical office layouts, so floor 6 resembles the "
        "training floors; the leave-one-floor-out rates on floors 4/5/7 (size: about 70 %) show how much the "
        "figure depends on the floor held out."),
        ("* The 18 floor-6 sequences revisit the same 15 non-doorway rooms: test scans are not independent, and "
        "one mislabelled room moves the rates by several points."),
        ("* Many offices measure 4.8-5.1 m along their long side, right at the 5 m medium/large boundary; most "
        "size errors fall in those rooms (e.g. 6-1PO-1 at 4.94 m is 'medium', 6-1PO-3 at 5.06 m 'large')."),
        "",
    ]
    if rep.get("cross_building"):
        lines += _cross_markdown(rep["cross_building"], rep.get("properties"))
    if rep.get("cross_building_seeds"):
        lines += _seeds_markdown(rep["cross_building_seeds"])
    t = rep["timing_s"]
    lines += [(f"Timing: ray casting {t['ray_casting']:.1f} s, features {t['features']:.1f} s, total {t['total']:.1f} s "
               f"(one thread; Python {rep['environment']['python']})."), ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    from semgraph.atomicio import atomic_write_text

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="subsample places (25 per sequence); do not write results")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cross-building-only", action="store_true",
                    help="only (re)compute the cross-building section and merge it into the saved results")
    ap.add_argument("--extra-seeds", type=int, nargs="*", default=[1, 2],
                    help="with --cross-building-only: also re-run the section with these seeds and tabulate the "
                    "stretched-copies variants over all seeds (default: 1 2)")
    args = ap.parse_args(argv)
    if args.cross_building_only:
        path = RESULTS / "laser_properties.json"
        rep = json.loads(path.read_text())
        rep["cross_building"] = cross_building(seed=args.seed)
        rep["cross_building_seeds"] = {str(args.seed): rep["cross_building"],
                                       **{str(sd): cross_building(seed=sd) for sd in args.extra_seeds if sd != args.seed}}
        md = to_markdown(rep)
        print(md)
        atomic_write_text(path, json.dumps(rep, indent=1))
        atomic_write_text(RESULTS / "laser_properties.md", md)
        return 0
    rep = run(quick=args.quick, seed=args.seed)
    if not args.quick:
        rep["cross_building"] = cross_building(seed=args.seed)
    md = to_markdown(rep)
    print(md)
    if not args.quick:
        RESULTS.mkdir(parents=True, exist_ok=True)
        atomic_write_text(RESULTS / "laser_properties.json", json.dumps(rep, indent=1))
        atomic_write_text(RESULTS / "laser_properties.md", md)
        print(f"wrote {RESULTS / 'laser_properties.json'} and .md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
