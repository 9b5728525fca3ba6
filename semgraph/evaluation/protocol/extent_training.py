"""The room-extent models of the protocol (:mod:`semgraph.properties.room_extent`), learned from the
mapper's own maps of the training floors.

Each training sequence is run through the whole pipeline (simulated robot on the real COLD map, the
protocol's laser and doorway models, no room-extent factors); on the final map every mapped room's
extent features are paired with the shape / size class of the annotated outline of the true room most
of its places lie in.  So the models learn what a furnished, partly explored room of each class looks
like on the laser map -- including the pieces that over-segmentation leaves -- from the training floors
only.  Sequences whose route cannot be driven in the simulation are skipped and listed.

The *fused* models (:class:`~semgraph.properties.room_extent.RoomExtentModel` with ``reading_values``)
also take the room's pooled place readings.  Those readings must look like the ones at test time, where
the laser models have never seen the building: so each training floor's sequences are run with
*cross-fitted* models (``fold_models``: laser and doorway models learned without that floor), never with
models that were trained on the very scans being read.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from semgraph.evaluation.protocol.settings import CATEGORY_MODEL_VARIANTS, ProtocolModels, category_model_name
from semgraph.ontology.geometry_classes import GeometryClasses
from semgraph.ontology.learning import DetectionRecord
from semgraph.properties.room_extent import EXTENT_FEATURES, RoomCategoryModel, RoomExtentModel


class RoomModels(NamedTuple):
    """What :func:`train_room_extent_models` learns: ``extent`` / ``fused`` ``{property: RoomExtentModel}``,
    the room category models ``category`` ``{name: RoomCategoryModel}`` (names of
    :func:`~semgraph.evaluation.protocol.settings.category_model_name`), the object searches'
    ``detections`` and ``info`` (JSON-ready)."""

    extent: dict[str, RoomExtentModel]
    fused: dict[str, RoomExtentModel]
    category: dict[str, RoomCategoryModel]
    detections: list[DetectionRecord]
    info: dict


def extent_samples(job: Mapping[str, Any]) -> list[dict]:
    """The room rows of :func:`training_samples` (one sequence through the pipeline)."""
    return training_samples(job)["rooms"]


def detection_records(run, truth: Mapping[str, tuple] | None = None) -> list[DetectionRecord]:
    """What the object searches of a finished run saw against the world's truth: for every true room
    with an ontology category, its *main* mapped room (the mapped room with most places among those whose
    places lie mostly in it -- the room the protocol scores for it) and every object class searched
    there, a :class:`~semgraph.ontology.learning.DetectionRecord` of the true room's instances and the
    distinct instances the conceptual map was told were seen in the mapped room.  ``truth``: the run's
    :func:`~semgraph.evaluation.runs.room_ground_truth` when already computed."""
    from semgraph.evaluation.runs import room_ground_truth

    cmap = run.cmap
    main: dict[str, str] = {}
    for room, (tid, cat) in (truth if truth is not None else room_ground_truth(run)).items():
        if tid is None or cat is None or room not in cmap.rooms:
            continue
        if tid not in main or len(cmap.rooms[room].places) > len(cmap.rooms[main[tid]].places):
            main[tid] = room
    out = []
    for tid, room in sorted(main.items()):
        counts = run.world.object_counts(tid)
        for o in cmap.objects:
            ob = cmap.object_observations.get((room, o))
            if ob is not None:
                out.append(DetectionRecord(o, int(counts.get(o, 0)), int(ob.detected)))
    return out


def training_samples(job: Mapping[str, Any]) -> dict[str, list]:
    """One training sequence through the pipeline (``job``: ``building``, ``sequence``, ``models``,
    ``seed``, ``world``, ``world_model``, optional ``max_steps``); returns ``{"rooms": rows, "detections":
    records}``: the object searches' :func:`detection_records` and the room rows ``[{"room", "true_room",
    "category", "features", "labels", "values", "place_log_likelihood", "reading_features"}]`` for every mapped room
    with an extent and a true room with an annotated outline.  ``place_log_likelihood[prop]``: the sum
    over the room's places of the log of their laser readings of ``prop`` over ``values[prop]`` (the
    ontology's values; None when no place of the room has a reading), for comparing the two sources;
    ``reading_features[prop]``: the fused models' input
    (:meth:`~semgraph.mapper.SemanticMapper.room_reading_features`, same value order);
    ``reading_features_mean[prop]``: the same pooled by the readings' geometric mean."""
    from semgraph.evaluation.protocol.running import run_sequence
    from semgraph.evaluation.runs import room_ground_truth

    models: ProtocolModels = job["models"]
    classes = {p: GeometryClasses.from_dict(d) for p, d in models.info.get("geometry_classes", {}).items()}
    out = run_sequence(job["building"], job["sequence"], models, seed=int(job.get("seed", 0)), probe_placeholders=False,
                       world=job.get("world", "independent"), world_model=job["world_model"],
                       max_steps=job.get("max_steps"), room_geometry="extent_and_places")
    run = out.run
    cmap = run.cmap
    truth = room_ground_truth(run)
    readings = run.mapper.place_readings(tuple(classes))
    values = {p: list(cmap.ontology.property_values(p)) for p in classes if p in cmap.ontology.property_names}
    pooled_feats = {prop: run.mapper.room_reading_features(prop, vals) for prop, vals in values.items()}
    mean_feats = {prop: run.mapper.room_reading_features(prop, vals, "mean") for prop, vals in values.items()}
    rows = []
    for room, feats in run.mapper.room_extent_features().items():
        tid = truth.get(room, (None, None))[0]
        true_room = run.world.rooms.get(tid) if tid is not None else None
        if true_room is None:
            continue
        labels = {}
        for prop, cls in classes.items():
            try:
                labels[prop] = cls.label(np.asarray(true_room.polygon, dtype=float))
            except ValueError:  # a degenerate outline has no class
                continue
        if labels:
            pooled = {}
            for prop, vals in values.items():
                per_place = [readings[p][prop] for p in cmap.rooms[room].places if prop in readings.get(p, {})]
                pooled[prop] = (np.sum([np.log(np.maximum([d[v] for v in vals], 1e-12)) for d in per_place], axis=0).tolist()
                                if per_place else None)
            rows.append({"sequence": job["sequence"], "room": room, "true_room": tid, "category": true_room.category,
                         "features": [float(x) for x in feats], "labels": labels, "values": values,
                         "place_log_likelihood": pooled,
                         "reading_features": {p: pooled_feats[p][room].tolist() for p in values},
                         "reading_features_mean": {p: mean_feats[p][room].tolist() for p in values}})
    return {"rooms": rows, "detections": detection_records(run, truth)}


def _lofo(rows: list[dict], X: np.ndarray, y: np.ndarray, model, groups: np.ndarray | None = None
          ) -> dict[str, dict[str, float]]:
    """Leave-one-floor-out class-averaged accuracy and log loss (nats) of clones of ``model`` (classes of
    the held-out floor that the other floors lack are left out and listed; ``groups``: passed to ``fit``)."""
    from sklearn.base import clone

    floors = np.array([r["sequence"].split("_")[0] for r in rows])
    held = {}
    for f in sorted(set(floors)):
        tr, te = floors != f, floors == f
        if len(np.unique(y[tr])) < 2:
            continue
        m = clone(model)
        m = m.fit(X[tr], y[tr]) if groups is None else m.fit(X[tr], y[tr], groups=groups[tr])
        P = m.predict_proba(X[te])
        classes = list(m.classes_)
        accs, losses, unseen = [], [], []
        for c in np.unique(y[te]):
            if c not in classes:
                unseen.append(str(c))
                continue
            sel = y[te] == c
            accs.append(float(np.mean(m.classes_[np.argmax(P[sel], axis=1)] == c)))
            losses.append(float(np.mean(-np.log(np.maximum(P[sel, classes.index(c)], 1e-12)))))
        if accs:
            held[f] = {"class_averaged": float(np.mean(accs)), "class_averaged_log_loss": float(np.mean(losses))}
            if unseen:
                held[f]["classes_not_in_training"] = unseen
    return held


def train_room_extent_models(models: ProtocolModels, building: str, sequences: Sequence[str], *, seed: int = 0,
                             world: str = "independent", world_model: str, workers: int = 2,
                             C: float = 1.0, max_steps: int | None = None,
                             fold_models: Mapping[str, ProtocolModels] | None = None
                             ) -> RoomModels:
    """The room models (:class:`RoomModels`) learned from the final maps of
    ``sequences`` (training floors; ``max_steps``: only the first steps of each, e.g. for a quick smoke
    run).  ``fold_models`` ``{floor: models learned without that floor}`` runs each sequence (floor =
    the name's prefix before ``_``) with its floor's cross-fitted models (module docstring); without
    them every sequence runs with ``models`` and no fused models are fitted (their readings would come
    from laser models trained on the same scans), nor the room category model with readings.

    The room category models (:class:`~semgraph.properties.room_extent.RoomCategoryModel`, one per
    (shrinkage, scatter, pooling) in :data:`~semgraph.evaluation.protocol.settings.CATEGORY_MODEL_VARIANTS`) learn each mapped
    room's true category (rooms whose true room has an ontology category) from its extent
    (``category_extent_k*``) or its extent and pooled readings of the room-measured properties
    (``category_k*``; cross-fitted runs only).

    ``detections``: the object searches of all runs (:func:`detection_records`), for learning the
    detector models (:func:`~semgraph.ontology.learning.learn_detectors`).
    ``info``: sample counts per class, skipped sequences (with the reason) and the leave-one-floor-out
    class-averaged accuracy and log loss of each model."""
    from sklearn.base import clone

    from semgraph.evaluation import batch

    def models_for(q: str) -> ProtocolModels:
        return (fold_models or {}).get(q.split("_")[0], models)

    jobs = [{"building": building, "sequence": q, "models": models_for(q), "seed": seed, "world": world,
             "world_model": world_model, "max_steps": max_steps} for q in sequences]
    results = batch.run_batch(training_samples, jobs, workers=workers, progress=False)
    rows = [r for res in results if res.ok for r in res.value["rooms"]]
    detections = [d for res in results if res.ok for d in res.value["detections"]]
    skipped = {res.job["sequence"]: res.error for res in results if not res.ok}
    fitted: dict[str, RoomExtentModel] = {}
    fused: dict[str, RoomExtentModel] = {}
    info: dict[str, Any] = {"features": list(EXTENT_FEATURES), "model": f"RoomExtentModel(C={C:g})",
                            "sequences": len(sequences) - len(skipped), "skipped_sequences": skipped,
                            "max_steps": max_steps, "cross_fitted": sorted(fold_models or {}),
                            "rooms": len(rows), "per_property": {}}
    props = sorted({p for r in rows for p in r["labels"]})
    for prop in props:
        sel = [r for r in rows if prop in r["labels"]]
        X = np.array([r["features"] for r in sel], dtype=float)
        y = np.array([r["labels"][prop] for r in sel])
        if len(np.unique(y)) < 2:
            continue
        fitted[prop] = RoomExtentModel(C=C).fit(X, y)
        entry = {"classes": {str(c): int((y == c).sum()) for c in np.unique(y)},
                 "leave_one_floor_out": _lofo(sel, X, y, RoomExtentModel(C=C))}
        if fold_models:
            values = tuple(sel[0]["values"][prop])
            Xf = np.hstack([X, np.array([r["reading_features"][prop] for r in sel], dtype=float)])
            fused[prop] = RoomExtentModel(C=C, reading_values=values).fit(Xf, y)
            entry["fused_leave_one_floor_out"] = _lofo(sel, Xf, y, RoomExtentModel(C=C, reading_values=values))
        info["per_property"][prop] = entry
    cat_rows = [r for r in rows if r.get("category") is not None]
    y = np.array([str(r["category"]) for r in cat_rows])
    category: dict[str, RoomCategoryModel] = {}
    if len(np.unique(y)) >= 2:
        X = np.array([r["features"] for r in cat_rows], dtype=float)
        groups = np.array([f"{r['sequence'].split('_')[0]}/{r['true_room']}" for r in cat_rows])
        entry: dict[str, Any] = {"classes": {str(c): int((y == c).sum()) for c in np.unique(y)},
                                 "true_rooms": {str(c): len(set(groups[y == c])) for c in np.unique(y)},
                                 "leave_one_floor_out": {}}
        reading = tuple((p, tuple(cat_rows[0]["values"][p])) for p in props) if fold_models and props else ()
        Xf = {pool: np.hstack([X] + [np.array([r[key][p] for r in cat_rows], dtype=float) for p, _ in reading])
              for pool, key in (("product", "reading_features"), ("mean", "reading_features_mean"))} if reading else {}
        for k, sc, pool in CATEGORY_MODEL_VARIANTS:
            for with_readings in (False, True):
                if (with_readings and not Xf) or (not with_readings and pool != "product"):
                    continue
                name = category_model_name(k, readings=with_readings, scatter=sc, pooling=pool)
                proto = RoomCategoryModel(shrinkage=k, reading_properties=reading if with_readings else (),
                                          scatter_shrinkage=sc, reading_pooling=pool)
                Xm = Xf[pool] if with_readings else X
                category[name] = clone(proto).fit(Xm, y, groups=groups)
                entry["leave_one_floor_out"][name] = _lofo(cat_rows, Xm, y, proto, groups=groups)
        entry["reading_properties"] = [p for p, _ in reading]
        info["room_category"] = entry
    return RoomModels(fitted, fused, category, detections, info)
