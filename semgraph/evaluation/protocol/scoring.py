"""Scores of one protocol run (points 3-7 of the protocol): mapped and true rooms, places, the Bayes
ceiling, segmentation counts, ablations, object presence, placeholder probes and speed; and
:func:`evaluate_sequence`, one picklable job for :func:`semgraph.evaluation.run_batch`."""

from __future__ import annotations

import resource
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from semgraph.evaluation.metrics import (
    accuracy_over_time,
    bayes_posterior,
    segmentation_counts,
)
from semgraph.evaluation.protocol.ablations import (
    ablation_probabilities,
    object_presence_holdout,
)
from semgraph.evaluation.protocol.models import load_protocol_models
from semgraph.evaluation.protocol.running import SequenceRun, run_sequence
from semgraph.evaluation.protocol.settings import DEFAULT_WORLD_MODEL, ProtocolError
from semgraph.evaluation.runs import room_ground_truth, write_figures
from semgraph.ontology.geometry_classes import PAPER_CLASSES, GeometryClasses


def ceiling_posteriors(world, ontology, true_rooms: Sequence[str], *, appearance: str = "typical",
                       geometry_classes: Mapping[str, GeometryClasses] | None = None) -> np.ndarray:
    """``(n, n_categories)`` Bayes posteriors of the categories of ``true_rooms`` given everything the
    protocol's world generated for them, observed perfectly, under the ontology's model: the room's
    true object counts (its count model), its appearance value (``"typical"`` world: the category's most
    probable value, i.e. an indicator; ``"sampled"``: P(value | category)) and its outline's shape /
    size (``geometry_classes``, default the paper's rectangle rules; the ontology's tables).  Its accuracy is the protocol's Bayes ceiling: no
    classifier of the simulated evidence can do better on average when the world is drawn from this
    model; with an independent world it is the ontology's own reference, not a bound."""

    classes = {**PAPER_CLASSES, **dict(geometry_classes or {})}
    cats = ontology.category_names
    prior = np.asarray(ontology.category_prior(), dtype=float)
    props = ontology.property_names
    objs = ontology.object_names
    L = np.zeros((len(true_rooms), len(cats)))
    for i, tr in enumerate(true_rooms):
        room = world.rooms[tr]
        counts = world.object_counts(tr)
        for o in objs:  # the ontology's count model (Poisson rates or explicit count distributions)
            n = int(counts.get(o, 0))
            L[i] += np.log(np.maximum(ontology.object_count_table(o, max(16, n + 1))[:, n], 1e-300))
        if room.appearance is not None and "appearance" in props:
            table = np.asarray(ontology.property_table("appearance"), dtype=float)
            k = ontology.value_index("appearance", room.appearance)
            if appearance == "typical" and np.any(np.argmax(table, axis=1) == k):
                L[i] += np.where(np.argmax(table, axis=1) == k, 0.0, -np.inf)
            else:
                L[i] += np.log(np.maximum(table[:, k], 1e-300))
        for prop in ("shape", "size"):
            if prop not in props:
                continue
            try:
                value = classes[prop].label(room.polygon)
            except ValueError:
                continue
            table = np.asarray(ontology.property_table(prop), dtype=float)
            L[i] += np.log(np.maximum(table[:, ontology.value_index(prop, value)], 1e-300))
    return bayes_posterior(np.log(np.maximum(prior, 1e-300)), L)


def _room_level_scores(run, rows: list[dict], P_full: np.ndarray, rooms: Sequence[str], *,
                       appearance: str = "typical", geometry_classes=None) -> dict:
    """Place-level accuracy, every visited true room (judged by the mapped room holding most of its
    places; not mapped = wrong), segmentation counts and the Bayes ceiling (module docstring, point 3)."""
    cmap, world, m = run.cmap, run.world, run.mapper
    cats = cmap.categories
    key_of = {m.place_name(p.id): p.pose_key for p in m.tracker.tmap.places()}
    pred = {r: cats[int(np.argmax(P_full[i]))] for i, r in enumerate(rooms)}
    for r in cmap.rooms:
        if r not in pred:
            pred[r] = cmap.category(r).map()
    overlap: dict[str, dict[str, int]] = {}
    n_places = n_places_ok = 0
    for r, room in cmap.rooms.items():
        cnt: dict[str, int] = {}
        for p in room.places:
            tr, cat = run.truth_by_step.get(key_of.get(p, -1), (None, None))
            if tr is None or cat is None or cat not in cats:
                continue
            cnt[tr] = cnt.get(tr, 0) + 1
            n_places += 1
            n_places_ok += int(pred[r] == cat)
        overlap[r] = cnt
    visited = sorted({v[0] for v in run.truth_by_step.values() if v[0] is not None
                      and world.rooms[v[0]].category is not None and world.rooms[v[0]].category in cats})
    ceil = ceiling_posteriors(world, cmap.ontology, visited, appearance=appearance,
                              geometry_classes=geometry_classes) if visited else np.zeros((0, len(cats)))
    vrows = []
    for i, tr in enumerate(visited):
        holders = [(cnt.get(tr, 0), r) for r, cnt in overlap.items() if cnt.get(tr, 0) > 0]
        r = max(holders, key=lambda t: (t[0], t[1]))[1] if holders else None
        cat = world.rooms[tr].category
        vrows.append({"true_room": tr, "true_category": cat, "mapped_room": r, "map": None if r is None else pred[r],
                      "correct": r is not None and pred[r] == cat,
                      "ceiling_map": cats[int(np.argmax(ceil[i]))], "ceiling_p_true": float(ceil[i, cats.index(cat)])})
    scored_true = {row["true_room"] for row in rows}
    ceil_mapped = ceiling_posteriors(world, cmap.ontology, sorted(scored_true), appearance=appearance,
                                     geometry_classes=geometry_classes) if scored_true else None
    ceil_of = {} if ceil_mapped is None else {tr: cats[int(np.argmax(ceil_mapped[k]))] for k, tr in enumerate(sorted(scored_true))}
    return {"places_scored": n_places, "places_correct": n_places_ok,
            "visited_true_rooms": vrows,
            "mapped_rooms_ceiling_correct": int(sum(ceil_of[row["true_room"]] == row["true_category"] for row in rows)),
            "segmentation": segmentation_counts(overlap)}


def _uncategorised_visited(run) -> dict[str, int]:
    world = run.world
    ids = {v[0] for v in run.truth_by_step.values() if v[0] is not None and world.rooms[v[0]].category is None}
    out: dict[str, int] = {}
    for rid in sorted(ids):
        code = world.rooms[rid].code
        out[code] = out.get(code, 0) + 1
    return out


def _room_geometry(mapper, room_models: dict, category_models: dict | None = None) -> tuple[dict | None, dict | None]:
    """``({model set: {room: {prop: likelihood}}}, {category model: {room: {category: likelihood}}})`` of
    each set of room models and each room category model on the final map, the rooms' extents measured
    once (None: no such models)."""
    if not room_models and not category_models:
        return None, None
    extents = mapper.room_extent_features()
    geo = {k: mapper.room_geometry_likelihoods(v, extents=extents) for k, v in room_models.items()} if room_models else None
    cats = ({k: mapper.room_category_likelihoods(m, extents=extents) for k, m in category_models.items()}
            if category_models else None)
    return geo, cats


def score_sequence(srun: SequenceRun, *, object_holdout: bool = True) -> dict:
    """JSON-ready scores of one run (module docstring, points 3-7)."""

    run = srun.run
    cmap = run.cmap
    world = run.world
    gt = room_ground_truth(run)
    rooms = [r for r, (_, c) in gt.items() if c is not None and c in cmap.categories]
    truth = {r: gt[r][1] for r in rooms}
    t0 = time.perf_counter()
    room_models = {k: v for k, v in (getattr(srun, "room_models", None) or {}).items() if v}
    category_models = {k: v for k, v in (getattr(srun, "category_models", None) or {}).items() if v is not None}
    extent_props = tuple(sorted(set(run.mapper.config.room_extent_models).union(
        *room_models.values(), *(m.properties for m in category_models.values()))))
    geo, cats = _room_geometry(run.mapper, room_models, category_models)
    probs = ablation_probabilities(cmap, rooms, joint_ontology=getattr(srun, "joint_ontology", None),
                                   connectivity_ontologies=getattr(srun, "connectivity_ontologies", None),
                                   place_geometry=run.mapper.place_readings(extent_props) if extent_props else None,
                                   room_geometry=geo, room_categories=cats)
    t_abl = time.perf_counter() - t0
    rows = []
    for i, r in enumerate(rooms):
        rows.append({"room": r, "true_room": gt[r][0], "true_category": truth[r], "places": len(cmap.rooms[r].places),
                     "true_appearance": world.rooms[gt[r][0]].appearance,
                     "proba": {v: probs[v][i].tolist() for v in probs}})
    # true rooms judged by the mapped room holding most of their places
    by_true: dict[str, tuple[int, str]] = {}
    for row in rows:
        cur = by_true.get(row["true_room"])
        if cur is None or row["places"] > cur[0]:
            by_true[row["true_room"]] = (row["places"], row["room"])
    true_room_rows = []
    for tr, (_, r) in sorted(by_true.items()):
        p = probs["full"][rooms.index(r)]
        true_room_rows.append({"true_room": tr, "true_category": truth[r], "mapped_room": r,
                               "map": cmap.categories[int(np.argmax(p))], "p_true": float(p[cmap.categories.index(truth[r])])})
    extra = _room_level_scores(run, rows, probs["full"], rooms, appearance=srun.world_appearance,
                               geometry_classes=srun.geometry_classes)
    curve = accuracy_over_time(cmap.history, truth, cmap.categories, atol=1e-3) if cmap.history and truth else None
    presence = []
    t_obj = 0.0
    if object_holdout and rooms:
        t0 = time.perf_counter()
        true_counts = {r: world.object_counts(gt[r][0]) for r in rooms}
        presence = object_presence_holdout(cmap, rooms, true_counts)
        t_obj = time.perf_counter() - t0
    inf = np.asarray(srun.infer_seconds, dtype=float)
    summary = run.mapper.summary()
    speed = {
        "steps": len(run.truth_by_step),
        "messages": int(run.messages),
        "inference_events": int(inf.size),
        "inference_ms_mean": float(inf.mean() * 1e3) if inf.size else None,
        "inference_ms_median": float(np.median(inf) * 1e3) if inf.size else None,
        "inference_ms_p95": float(np.percentile(inf, 95) * 1e3) if inf.size else None,
        "inference_ms_max": float(inf.max() * 1e3) if inf.size else None,
        "run_s": srun.seconds.get("run"),
        "setup_s": srun.seconds.get("setup"),
        "inference_total_s": srun.seconds.get("inference_total"),
        "placeholder_probe_s": srun.seconds.get("placeholder_probes"),
        "ablations_s": t_abl,
        "object_holdout_s": t_obj,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }
    return {
        "building": srun.building,
        "sequence": srun.sequence,
        "classes": list(cmap.categories),
        "map_summary": summary,
        "true_rooms_visited": len({v[0] for v in run.truth_by_step.values() if v[0] is not None
                                   and world.rooms[v[0]].category is not None}),
        # visited rooms without an ontology category (COLD_UNCATEGORISED: doorways, printer rooms, ...), per code
        "uncategorised_rooms_visited": _uncategorised_visited(run),
        "rooms": rows,
        "true_rooms": true_room_rows,
        **extra,
        "accuracy_over_events": None if curve is None else {"accuracy": curve.to_dict()["accuracy"],
                                                            "n_rooms": curve.n_rooms.tolist()},
        "object_presence": presence,
        "placeholder_probes": srun.placeholder_probes,
        "speed": speed,
    }


def evaluate_sequence(job: Mapping[str, Any]) -> dict:
    """One protocol job (picklable, for :func:`~semgraph.evaluation.run_batch`).

    ``job`` keys: ``building``, ``sequence``, ``models`` (a :class:`ProtocolModels`) or ``models_path``
    (a file of :func:`save_protocol_models`; read without running code from it), optional ``seed`` (0), ``max_steps``, ``assertion_probability`` (0),
    ``probe_placeholders`` (True), ``world`` ("independent" / "matched"), ``world_model`` ("office_world"),
    ``world_appearance`` ("typical", matched world only), ``object_holdout`` (True), ``figures_dir`` (write the Fig. 6 / 7
    PNGs of this run there), ``map_path`` (save the map JSON there)."""
    for key in ("building", "sequence"):
        if key not in job:
            raise ProtocolError(f"job is missing key {key!r}: {dict(job)}")
    models = job.get("models")
    if models is None:
        path = job.get("models_path")
        if path is None:
            raise ProtocolError("job needs 'models' or 'models_path'")
        models = load_protocol_models(path)
    srun = run_sequence(job["building"], job["sequence"], models, seed=int(job.get("seed", 0)),
                        max_steps=job.get("max_steps"), assertion_probability=float(job.get("assertion_probability", 0.0)),
                        probe_placeholders=bool(job.get("probe_placeholders", True)),
                        world_appearance=str(job.get("world_appearance", "typical")),
                        world=str(job.get("world", "independent")),
                        world_model=str(job.get("world_model", DEFAULT_WORLD_MODEL)))
    result = score_sequence(srun, object_holdout=bool(job.get("object_holdout", True)))
    if job.get("figures_dir"):
        result["figures"] = [str(p) for p in write_run_figures(srun, Path(job["figures_dir"]),
                                                               prefix=job.get("figure_prefix", ""))]
    if job.get("map_path"):
        srun.run.cmap.save(job["map_path"])
    return result


def write_run_figures(srun: SequenceRun, out: Path, prefix: str = "") -> list[Path]:
    """Fig. 6 (map with category pies) and Fig. 7 (belief evolution) of one run, as PNGs in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    truth = {room: cat for room, (_, cat) in room_ground_truth(srun.run).items() if cat is not None}
    paths = write_figures(srun.run, truth, out)
    if not prefix:
        return paths
    renamed = []
    for p in paths:
        q = p.with_name(prefix + p.name)
        p.replace(q)
        renamed.append(q)
    return renamed
