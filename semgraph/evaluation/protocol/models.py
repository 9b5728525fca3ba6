"""The protocol's knowledge and models (ontology, laser shape/size, doorway detector) learned from the
training floors, and their file cache (skops files keyed on arguments, code and data; never unpickled)."""

from __future__ import annotations

import copy
import hashlib
import json
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from semgraph.config import PACKAGE_DIR, DataNotFoundError, data_root
from semgraph.datasets import cold
from semgraph.datasets.cold_laser import cold_laser_samples
from semgraph.evaluation.protocol.settings import (
    CONNECTIVITY_ALPHA_BY,
    CONNECTIVITY_VARIANTS,
    DEFAULT_WORLD_MODEL,
    TRAIN_BUILDING,
    TRAIN_FLOORS,
    WORLDS,
    ProtocolError,
    ProtocolModels,
    laser_floorplans_option,
)
from semgraph.evaluation.protocol.worlds import _train_sequences, training_world_rooms
from semgraph.ontology import load_ontology, ontology_from_dict, ontology_to_dict, validate_ontology
from semgraph.ontology.geometry_classes import (
    PAPER_CLASSES,
    SHAPE_CANDIDATE_FEATURES,
    SIZE_NAMES,
    GeometryClasses,
    candidate_classes,
    geometry_table,
    outline_labels,
    select_geometry_classes,
)
from semgraph.ontology.learning import (
    COLD_TO_OFFICE,
    COUNT_MODELS,
    FLOORPLAN_TO_OFFICE,
    UNSCORED_ROOMS,
    UnmappedCategoryError,
    annotated_map_from_floorplan,
    annotated_maps_from_cold,
    cold_category,
    count_cooccurrences,
    learn_appearance_objects,
    learn_connectivity,
    learn_detectors,
    learn_ontology,
    learned_detectors,
    select_connectivity_alpha,
    select_connectivity_alpha_across_buildings,
    select_count_model,
    with_connectivity,
    with_detectors,
)
from semgraph.ontology.schema import PropertySpec
from semgraph.properties.base import PropertyModelError
from semgraph.properties.doorway import DoorwayModel
from semgraph.properties.laser_features import scan_features
from semgraph.properties.laser_size import SizeClasses
from semgraph.properties.model_io import (
    ModelFileError,
    read_model_file,
    write_model_file,
)
from semgraph.properties.scan_stretch import ScanStretch, stretched_copies
from semgraph.properties.shape_size import ShapeModel, SizeModel
from semgraph.simulation.world_model import load_world_model


def train_protocol_models(
    building: str = TRAIN_BUILDING,
    floors: Sequence[str] = TRAIN_FLOORS,
    *,
    ontology_source: str = "learned",
    classifier: str = "svm",
    max_places_per_sequence: int | None = 40,
    n_beams: int = 180,
    max_range: float = 10.0,
    seed: int = 0,
    world: str = "independent",
    world_model: str = DEFAULT_WORLD_MODEL,
    size_classes: str = "selected",
    count_model: str = "selected",
    shape_classes: str = "selected",
    doorway_model: bool = True,
    room_extent: bool = True,
    room_extent_max_steps: int | None = None,
    detector_model: str = "learned",
    laser_stretch: float = 1.0,
    laser_floorplans: str | None = "auto",
    unscored_rooms: str = "pass-through",
    connectivity_alpha_by: str = "other-buildings",
    workers: int = 2,
    progress: bool = False,
) -> ProtocolModels:
    """Ontology and laser shape/size models from the COLD ``floors`` of ``building``.

    ``ontology_source``: ``"learned"`` (learn_ontology on the floors with ``office`` as base) or
    ``"office"`` (the bundled ontology unchanged).  ``classifier``: ``"rf"``, ``"svm"`` or ``"gbt"``
    (default ``svm``, the paper's; ``rf`` scores a little higher in ``benchmarks/laser_properties.py`` but
    its per-scan prediction is ten times slower, which dominates a mapping run).
    ``max_places_per_sequence`` subsamples training places (None: all).  ``n_beams`` / ``max_range``
    (metres) must match the test robot's laser.  ``world``: ``"independent"`` (the default) also learns
    the ontology's appearance table and object rates from the training floors' rooms as the world model
    ``world_model`` makes them (:func:`training_world_rooms`; with ``ontology_source="learned"``), so the
    ontology under test knows the world only through its training floors; ``"matched"`` keeps the base
    ontology's appearance and object tables (the world is then drawn from them at test time).
    ``shape_classes`` / ``size_classes``: how room outlines are discretised into the shape / size states
    the ontology's tables and the laser models' training labels use -- ``"paper"`` (the paper's fixed
    rectangle rules), ``"selected"`` (default: boundaries chosen by leave-one-floor-out on the training
    floors among the paper's rule and a grid, :func:`~semgraph.ontology.geometry_classes.select_geometry_classes`;
    for size, three or four classes) or, for size, ``"selected-3"`` (the same among three-class candidates)
    and ``"learned"`` (natural breaks of the training room areas), for shape ``"selected-equivalent"`` (the
    same choice also among boundaries on the equivalent rectangle's ratio,
    :attr:`~semgraph.properties.room_geometry.RoomGeometry.equivalent_ratio`).  Needs ``ontology_source="learned"``
    (otherwise the paper's rules).
    ``count_model``: the learned ontology's object-count model in the independent world -- ``"selected"``
    (Poisson rates or per-category count histograms, and the prior weight in rooms, by leave-one-floor-out
    held-out log-likelihood of the training rooms' counts, :func:`~semgraph.ontology.learning.select_count_model`),
    or ``"poisson"`` / ``"histogram"`` forced (prior weight still chosen).
    ``doorway_model``: also fit the learned doorway classifier (:class:`~semgraph.properties.DoorwayModel`,
    on all places with the COLD ``DW`` label) that the mapper then uses as its door detector.  The
    connectivity pseudo-count is chosen with ``connectivity_alpha_by`` (:data:`CONNECTIVITY_ALPHA_BY`):
    ``"other-buildings"`` (default) by how well the table learned on all training floors predicts the
    neighbours' categories in other buildings -- the annotated OFFICE floor plans of the data root, none of
    them a COLD building (:func:`~semgraph.ontology.learning.select_connectivity_alpha_across_buildings`;
    without them, leave-one-floor-out) -- or ``"training-floors"`` by leave-one-floor-out over the training
    floors (:func:`~semgraph.ontology.learning.select_connectivity_alpha`, the rule before 2026-12-25).
    ``connectivity_variants`` of the result: the same ontology with the other connectivity rules, for the
    ``connectivity_*`` ablations.
    ``room_extent``: also learn the room-extent shape / size models from the mapper's own final maps of
    the training sequences (:mod:`~semgraph.evaluation.protocol.extent_training`; needs
    ``ontology_source="learned"``; ``workers`` processes run those sequences; ``room_extent_max_steps``:
    only their first steps, for quick runs).
    ``detector_model``: ``"learned"`` (default; independent world with room-extent training) re-estimates
    each object class's detector model (true-positive / true-negative probabilities of a room search) from
    the object searches of those same training runs against the training rooms' true objects
    (:func:`~semgraph.ontology.learning.learn_detectors`, the base ontology's CogX detector as the prior),
    so the conceptual map's detector model is the one of the robot's own detector and data association,
    learned on the training floors; ``"base"`` keeps the base ontology's.
    ``laser_stretch``: 1 (default) trains shape / size on the real training scans; a factor > 1 adds three
    copies of every labelled scan in the training map stretched along its room's axes by factors
    log-uniform in ``[1 / laser_stretch, laser_stretch]`` (labels from the stretched outline,
    :mod:`semgraph.properties.scan_stretch`), to show the models other room proportions and sizes.
    ``laser_floorplans`` (:data:`~semgraph.evaluation.protocol.settings.LASER_FLOORPLANS`): a floor-plan building type (``"OFFICE"`` / ``"SCHOOL"``):
    shape / size are trained also on scans ray-cast in maps drawn from every floor plan of that type under the
    data root (:func:`~semgraph.simulation.floorplan_laser.floorplan_laser_samples`,
    :data:`FLOORPLAN_PLACES_PER_SPACE` places per space, labelled with the training floors' selected classes):
    other buildings than the training one, none of them a COLD building; ``"auto"`` (default) is ``"OFFICE"``
    when the data root has those plans and COLD scans only otherwise (recorded in ``info["laser_floorplans"]``);
    ``"none"`` / None: COLD scans only (the rule before 2026-12-25).  The doorway model sees the COLD scans only.
    ``unscored_rooms``: how the connectivity counts the edges of training rooms without a category
    (:data:`~semgraph.ontology.learning.UNSCORED_ROOMS`: passed through, the default, or dropped as before
    2026-12-25).
    """
    stretch = _laser_stretch(laser_stretch)  # a bad value fails before any training
    plan_type, plan_skipped = _laser_floorplan_type(laser_floorplans)  # a bad value fails before any training
    if unscored_rooms not in UNSCORED_ROOMS:
        raise ProtocolError(f"unscored_rooms must be one of {UNSCORED_ROOMS}, got {unscored_rooms!r}")
    if connectivity_alpha_by not in CONNECTIVITY_ALPHA_BY:
        raise ProtocolError(f"connectivity_alpha_by must be one of {CONNECTIVITY_ALPHA_BY}, got {connectivity_alpha_by!r}")
    conn_variants: dict[str, tuple[Any, dict]] = {}
    if detector_model not in ("learned", "base"):
        raise ProtocolError(f"detector_model must be 'learned' or 'base', got {detector_model!r}")
    if ontology_source not in ("learned", "office"):
        raise ProtocolError(f"ontology_source must be 'learned' or 'office', got {ontology_source!r}")
    if world not in WORLDS:
        raise ProtocolError(f"world must be one of {WORLDS}, got {world!r}")
    t0 = time.perf_counter()
    office = load_ontology("office")
    conn_info: dict[str, Any] = {}
    count_info: dict[str, Any] = {}
    joint = None
    if ontology_source == "learned":
        maps = annotated_maps_from_cold(building, floors=list(floors))
        try:  # every COLD code of the training floors is mapped or documented as uncategorised
            for m in maps:
                for rid, r in m.rooms.items():
                    cold_category(r.category, f"COLD {building} {m.name} room {rid}")
        except UnmappedCategoryError as exc:
            raise ProtocolError(str(exc)) from None
        oname = "office_cold457" if (building, tuple(floors)) == (TRAIN_BUILDING, TRAIN_FLOORS) else \
            f"office_cold_{str(building).lower()}"
        alpha, conn_info, conn_variants = _learned_connectivity(maps, office.category_names, unscored_rooms,
                                                                connectivity_alpha_by)
        desc = (f"office ontology with connectivity, priors and shape/size/doorway tables learned on COLD "
                f"{building} {', '.join(floors)}")
        onto = learn_ontology(maps, category_map=COLD_TO_OFFICE, base=office, name=oname,
                              description=desc, connectivity_alpha=alpha, unscored_rooms=unscored_rooms)
        joint = learn_ontology(maps, category_map=COLD_TO_OFFICE, base=office, name=oname + "_joint",
                               description=desc + " (joint-distribution connectivity, alpha 1)",
                               connectivity_model="joint", connectivity_alpha=1.0, unscored_rooms=unscored_rooms)
        if world == "independent":
            # per floor (the draws are seeded per floor, so their union is the rooms of all floors)
            by_floor = {f: training_world_rooms(building, [f], world_model, seed=seed) for f in floors}
            rooms = [r for f in floors for r in by_floor[f]]
            src = (f"world model {world_model} on COLD {building} {', '.join(floors)} "
                   f"(one draw per training room, seed {seed})")
            if count_model not in ("selected", *COUNT_MODELS):
                raise ProtocolError(f"count_model must be 'selected' or one of {COUNT_MODELS}, got {count_model!r}")
            if len(floors) >= 2:
                forced = count_model
                count_model, count_alpha, count_scores = select_count_model(
                    by_floor, office, models=COUNT_MODELS if forced == "selected" else (forced,))
                count_info = {"model": count_model, "alpha": count_alpha,
                              "selected_by": "leave-one-floor-out held-out log P(room's object counts | category)"
                                             + ("" if forced == "selected" else f" (model forced to {forced}; alpha chosen)"),
                              "heldout_loglik": count_scores}
            else:
                count_model, count_alpha = ("poisson" if count_model == "selected" else count_model), 2.0
                count_info = {"model": count_model, "alpha": count_alpha,
                              "selected_by": "default (one training floor: no held-out floor)"}
            onto = learn_appearance_objects(onto, rooms, name=onto.name, source=src,
                                            count_model=count_model, count_alpha=count_alpha)
            joint = learn_appearance_objects(joint, rooms, name=joint.name, source=src,
                                             count_model=count_model, count_alpha=count_alpha)
    else:
        onto = office
    t_onto = time.perf_counter() - t0
    seqs = _train_sequences(building, floors)
    samples = cold_laser_samples(seqs, building=building, n_beams=n_beams, max_range=max_range,
                                 max_places_per_sequence=max_places_per_sequence, rng=seed, progress=progress)
    X = scan_features(samples.ranges, samples.angles, samples.max_range)
    mask = samples.has_room_label
    classes = _geometry_classes(building, floors, maps if ontology_source == "learned" else None,
                                shape=shape_classes, size=size_classes, categories=office.category_names)
    labels = {"shape": samples.shape, "size": samples.size}
    if ontology_source == "learned":
        onto = _with_geometry_tables(onto, maps, classes)
        joint = _with_geometry_tables(joint, maps, classes)
        by_room = _room_labels(building, floors, classes)
        for prop in ("shape", "size"):
            if classes[prop] is not PAPER_CLASSES[prop]:
                labels[prop] = np.array([by_room[prop].get((f, r), "") if lab else ""
                                         for f, r, lab in zip(samples.floor, samples.room, mask)])
        mask = mask & (labels["shape"] != "") & (labels["size"] != "")
    geometry_info = {p: {**c.to_dict(), "description": c.describe()} for p, c in classes.items()}
    copies = _stretched_training_copies(samples, mask, building, classes, stretch, seed) if stretch.copies else None
    plan_rows, plan_info = (_floorplan_training_rows(plan_type, classes, n_beams, max_range, seed)
                            if plan_type is not None else (None, plan_skipped))

    def fit_laser(rows: np.ndarray) -> tuple[dict[str, Any], Any]:
        """Shape / size (and doorway) models on the training scans selected by the bool mask ``rows`` (plus
        their stretched copies with ``laser_stretch``; the doorway model sees the real scans only)."""
        fitted: dict[str, Any] = {}
        for prop, cls in (("shape", ShapeModel), ("size", SizeModel)):
            m = mask & rows
            x, y, g = X[m], labels[prop][m], samples.room[m]
            if copies is not None:
                xc, yc, src = copies
                keep = rows[src] & (yc[prop] != "")
                x, y = np.vstack([x, xc[keep]]), np.concatenate([y, yc[prop][keep]])
                g = np.concatenate([g, samples.room[src][keep]])
            if plan_rows is not None:  # other buildings: in every fold (they are no training floor)
                xp, yp, gp = plan_rows
                x, y, g = np.vstack([x, xp]), np.concatenate([y, yp[prop]]), np.concatenate([g, gp])
            fitted[prop] = cls(classifier=classifier, cv=3, random_state=seed).fit(x, y, groups=g)
        d = (DoorwayModel(classifier=classifier, cv=3, random_state=seed).fit(X[rows], samples.doorway[rows],
                                                                              groups=samples.room[rows])
             if doorway_model else None)
        return fitted, d

    with threadpool_limits(1):
        models, door = fit_laser(np.ones(len(X), dtype=bool))
    info = {
        "building": building,
        "floors": list(floors),
        "ontology_source": ontology_source,
        "ontology": onto.name,
        "classifier": classifier,
        "train_sequences": len(seqs),
        "train_scans": int(mask.sum()),
        "doorway_model": None if door is None else {"train_scans": len(samples), "doorways": int(samples.doorway.sum()),
                                                    "classifier": classifier},
        "connectivity": conn_info,
        "object_counts": count_info,
        "max_places_per_sequence": max_places_per_sequence,
        "n_beams": n_beams,
        "max_range_m": max_range,
        "world": world,
        "world_model": world_model if world == "independent" else None,
        "geometry_classes": geometry_info,
        "laser_stretch": {"max_factor": stretch.max_factor, "copies": stretch.copies, "description": stretch.describe(),
                          "train_copies": 0 if copies is None else int(len(copies[2]))},
        "laser_floorplans": plan_info,
    }
    out = ProtocolModels(onto, models, info, doorway_model=door, joint_connectivity=joint)
    if room_extent and ontology_source == "learned":
        from semgraph.evaluation.protocol.extent_training import train_room_extent_models

        t_ext = time.perf_counter()
        # cross-fitted models for the fused room models' readings: each training floor's runs read their
        # scans with laser / doorway models learned on the other training floors (same classes, ontology)
        folds: dict[str, ProtocolModels] = {}
        cross_fit_error = None if len(floors) >= 2 else "one training floor: nothing to cross-fit with"
        if len(floors) >= 2:
            try:
                with threadpool_limits(1):
                    for f in floors:
                        fold_laser, fold_door = fit_laser(np.asarray(samples.floor) != f)
                        folds[f] = ProtocolModels(onto, fold_laser, info, doorway_model=fold_door)
            except PropertyModelError as exc:   # e.g. too few samples of a class without one floor
                folds, cross_fit_error = {}, f"cross-fitted laser models could not be fitted: {exc}"
        trained = train_room_extent_models(
            out, building, seqs, seed=seed, world=world, world_model=world_model, workers=workers,
            max_steps=room_extent_max_steps, fold_models=folds or None)
        out.room_extent_models, out.fused_geometry_models = trained.extent, trained.fused
        out.room_category_models = dict(trained.category)
        detections, info["room_extent"] = trained.detections, trained.info
        if cross_fit_error:
            info["room_extent"]["no_fused_models"] = cross_fit_error
        info["room_extent"]["seconds"] = time.perf_counter() - t_ext
        if detector_model == "learned" and world == "independent" and detections:
            src = (f"object searches of {info['room_extent']['sequences']} simulated runs of COLD {building} "
                   f"{', '.join(floors)} (world model {world_model}, seed {seed}) against the training rooms' "
                   "true objects")
            out.ontology = learn_detectors(out.ontology, detections, source=src)
            if out.joint_connectivity is not None:  # the same fitted detectors (same records, same priors)
                out.joint_connectivity = with_detectors(out.joint_connectivity, learned_detectors(out.ontology),
                                                        out.ontology.provenance["detectors"])
            info["detectors"] = {"model": "learned", **out.ontology.provenance["detectors"]}
    if "detectors" not in info:
        info["detectors"] = {"model": "base", "reason": (
            "detector_model='base'" if detector_model == "base" else
            "learned only in the independent world with room-extent training runs")}
    out.connectivity_variants = {name: with_connectivity(out.ontology, conn, prov)
                                 for name, (conn, prov) in conn_variants.items()}
    info["seconds"] = {"ontology": t_onto, "total": time.perf_counter() - t0}
    return out


def _other_building_maps() -> list:
    """Annotated maps of the OFFICE floor plans of the data root (buildings other than COLD's; [] without them)."""
    from semgraph.config import DataNotFoundError
    from semgraph.datasets.floorplans import list_floorplans, load_floorplan

    try:
        return [annotated_map_from_floorplan(load_floorplan(p)) for p in list_floorplans("OFFICE")]
    except DataNotFoundError:
        return []


def _learned_connectivity(maps, categories, unscored_rooms: str, alpha_by: str) -> tuple[float, dict, dict]:
    """``(alpha, info, variants)``: the connectivity pseudo-count of :func:`train_protocol_models`, its info
    entry, and ``{name: (Connectivity, provenance)}`` of :data:`CONNECTIVITY_VARIANTS`."""
    others = _other_building_maps()
    memo: dict[tuple[str, str], tuple[float, dict, str]] = {}

    def choose(unscored: str, by: str) -> tuple[float, dict, str]:
        if (unscored, by) not in memo:
            if by == "other-buildings" and others:
                a, sc = select_connectivity_alpha_across_buildings(maps, others, COLD_TO_OFFICE, FLOORPLAN_TO_OFFICE,
                                                                   categories, unscored_rooms=unscored)
                how = (f"held-out log P(neighbour category) in {len(others)} other buildings (OFFICE floor plans), "
                       "table learned on all training floors")
            elif len(maps) >= 2:
                a, sc = select_connectivity_alpha(maps, COLD_TO_OFFICE, categories, unscored_rooms=unscored)
                how = "leave-one-floor-out held-out log P(neighbour category)" + (
                    " (no floor plans of other buildings under the data root)" if by == "other-buildings" else "")
            else:
                a, sc, how = 0.1, {}, "default (one training map, no other building: nothing held out)"
            memo[(unscored, by)] = (a, sc, how)
        return memo[(unscored, by)]

    alpha, scores, how = choose(unscored_rooms, alpha_by)
    info = {"model": "pmi", "alpha": alpha, "unscored_rooms": unscored_rooms, "alpha_by": alpha_by, "selected_by": how,
            "heldout_loglik": {str(a): v for a, v in scores.items()}}
    variants = {}
    for name, (unscored, by) in CONNECTIVITY_VARIANTS.items():
        a, sc, h = choose(unscored, by)
        conn = learn_connectivity(count_cooccurrences(maps, COLD_TO_OFFICE, categories, (), unscored_rooms=unscored),
                                  alpha=a)
        variants[name] = (conn, {"model": "pmi", "alpha": a, "unscored_rooms": unscored, "alpha_by": by,
                                 "selected_by": h, "neutral_pairs": "every same-category pair"})
        info.setdefault("variants", {})[name] = {"alpha": a, "unscored_rooms": unscored, "alpha_by": by}
    return alpha, info, variants


#: bump when what :func:`train_protocol_models` produces changes (old cache entries are then not used)
_MODELS_VERSION = 14  # 14: floor-plan laser scans by default (laser_floorplans='auto'); 13: connectivity alpha chosen on other buildings, connectivity variants; 12: connectivity passes through uncategorised rooms; 11: mean-pooled readings; 10: per-category-scatter room category models; 9: room category models; 5: the doorway model and the joint-connectivity ontology are saved too; 6: room-extent models;
# 7: extent training on cross-fitted runs, fused room-geometry models; 8: detector models learned from those runs


def _geometry_classes(building: str, floors: Sequence[str], maps, *, shape: str, size: str,
                      categories: Sequence[str]) -> dict[str, GeometryClasses]:
    """The shape and size discretisations of the run (see :func:`train_protocol_models`)."""
    for prop, how, allowed in (("shape", shape, ("paper", "selected", "selected-equivalent")),
                               ("size", size, ("paper", "selected", "selected-3", "learned"))):
        if how not in allowed:
            raise ProtocolError(f"{prop}_classes must be one of {allowed}, got {how!r}")
    out = dict(PAPER_CLASSES)
    if maps is None:
        return out
    for prop, how in (("shape", shape), ("size", size)):
        if how in ("selected", "selected-3", "selected-equivalent"):  # selected-3: three-class candidates only
            feats = ("ratio", "equivalent_ratio") if how == "selected-equivalent" else SHAPE_CANDIDATE_FEATURES
            cands = [c for c in candidate_classes(prop, shape_features=feats) if how != "selected-3" or len(c.names) == 3]
            out[prop], _scores = select_geometry_classes(maps, prop, COLD_TO_OFFICE, categories, candidates=cands)
        elif how == "learned":
            areas = [r.area for f in floors
                     for r in cold.load_groundtruth(building, cold.groundtruth_key(building, f), load_image=False).rooms.values()
                     if r.id.split("-")[1] not in ("DW", "UN")]
            sc = SizeClasses.learn(areas, source=f"natural breaks of the room areas of COLD {building} {', '.join(floors)}")
            out[prop] = GeometryClasses("size", "area", sc.thresholds, SIZE_NAMES, sc.source)
    return out


def _laser_stretch(factor: float) -> ScanStretch:
    """The training-time stretch of ``laser_stretch`` (1: none; > 1: three copies per scan, factors in
    ``[1 / factor, factor]`` per room axis; see :mod:`semgraph.properties.scan_stretch`)."""
    try:
        f = float(factor)
    except (TypeError, ValueError):
        raise ProtocolError(f"laser_stretch must be a number >= 1 (1: off), got {factor!r}") from None
    if not (np.isfinite(f) and f >= 1.0):
        raise ProtocolError(f"laser_stretch must be a number >= 1 (1: off), got {factor!r}")
    return ScanStretch(max_factor=f, copies=0 if f == 1.0 else 3)


def _laser_floorplan_type(value) -> tuple[str | None, dict | None]:
    """``(building type or None, info when "auto" found no plans)`` of a ``laser_floorplans`` value."""
    v = laser_floorplans_option(value)
    if v == "auto":
        root = data_root()
        if root is not None and any((root / "floorplans" / "OFFICE").glob("*.xml")):
            return "OFFICE", None
        return None, {"building_type": None, "skipped": f"auto: no OFFICE floor plans under the data root ({root}); "
                                                        "COLD scans only"}
    return (None, None) if v == "none" else (v, None)


#: places per floor-plan space with ``laser_floorplans`` (fixed before the first pipeline run, 2026-12-25: 1232
#: scans from the 15 OFFICE plans against the 875 of the protocol's training floors, so neither source dominates)
FLOORPLAN_PLACES_PER_SPACE = 2


def _floorplan_training_rows(building_type: str, classes: Mapping[str, GeometryClasses], n_beams: int,
                             max_range: float, seed: int):
    """``((features, {prop: labels}, room groups), info)`` of scans ray-cast in maps drawn from every floor plan
    of ``building_type`` (:mod:`semgraph.simulation.floorplan_laser`), labelled by ``classes``."""
    from semgraph.datasets.floorplans import load_floorplans
    from semgraph.simulation.floorplan_laser import floorplan_laser_samples

    try:
        plans = load_floorplans(building_type)
    except DataNotFoundError as exc:
        raise ProtocolError(f"laser_floorplans={building_type!r}: {exc}") from None
    if not plans:
        raise ProtocolError(f"laser_floorplans={building_type!r}: no floor plan of that type under the data root")
    s = floorplan_laser_samples(plans, {p: classes[p] for p in ("shape", "size")}, n_beams=n_beams,
                                max_range=max_range, places_per_space=FLOORPLAN_PLACES_PER_SPACE, rng=seed + 31)
    x = scan_features(s.ranges, s.angles, s.max_range)
    info = {"building_type": building_type, "plans": len(plans), "scans": len(s),
            "places_per_space": FLOORPLAN_PLACES_PER_SPACE,
            "description": (f"shape / size also trained on {len(s)} scans ray-cast in maps drawn from the "
                            f"{len(plans)} {building_type} floor plans (the simulator's rasteriser: walls between spaces, "
                            "doors at the portals, open between corridors; no furniture), labelled with the training "
                            "floors' classes")}
    return (x, {"shape": s.shape, "size": s.size}, s.room), info


def _stretched_training_copies(samples, mask: np.ndarray, building: str, classes: Mapping[str, GeometryClasses],
                               stretch: ScanStretch, seed: int):
    """``(features, {prop: labels}, source rows)`` of stretched copies of the labelled training scans (rows of
    ``mask``), labelled by ``classes`` on their room's stretched outline."""
    polygons: dict[tuple[str, str], np.ndarray] = {}
    for key in sorted(set(samples.floor[mask])):
        for r in cold.load_groundtruth(building, key, load_image=False).rooms.values():
            polygons[(key, r.id)] = r.polygon
    idx = np.flatnonzero(mask & np.array([(f, r) in polygons for f, r in zip(samples.floor, samples.room)], bool))

    ranges, labs, src = stretched_copies(samples.ranges[idx], samples.angles, samples.heading[idx],
                                         [polygons[(samples.floor[i], samples.room[i])] for i in idx],
                                         lambda poly: outline_labels(classes, poly),
                                         stretch, samples.max_range, rng=seed + 7)
    return scan_features(ranges, samples.angles, samples.max_range), labs, idx[src]


def _room_labels(building: str, floors: Sequence[str], classes: Mapping[str, GeometryClasses]) -> dict[str, dict]:
    """``{prop: {(map key, room id): state}}`` of the training floors' annotated rooms."""
    out: dict[str, dict] = {p: {} for p in classes}
    for f in floors:
        key = cold.groundtruth_key(building, f)
        for r in cold.load_groundtruth(building, key, load_image=False).rooms.values():
            for prop, state in outline_labels(classes, r.polygon).items():
                if state:  # a degenerate outline has no label
                    out[prop][(key, r.id)] = state
    return out


def _named_row(values: Sequence[str], p: np.ndarray) -> dict[str, float]:
    return {v: round(float(q), 6) for v, q in zip(values, p)}


def _with_geometry_tables(onto, maps, classes: Mapping[str, GeometryClasses], alpha: float = 1.0):
    """``onto`` with P(shape | category) and P(size | category) recounted from the annotated rooms with
    ``classes`` (``(count + alpha) / (n + k alpha)`` per category for k classes; default row from the
    pooled counts) wherever they are not the paper's rules (whose tables the ontology learner already
    counted).  With another number of classes than the ontology's (four sizes), the property's values
    become the classes' names."""
    if onto is None or all(classes[p] is PAPER_CLASSES[p] for p in classes):
        return onto
    out = copy.deepcopy(onto)
    cats = list(out.category_names)
    for prop, c in classes.items():
        if c is PAPER_CLASSES[prop]:
            continue
        vals = list(out.property_values(prop))
        if sorted(vals) != sorted(c.names):
            if len(c.names) == len(vals):  # same number of classes under other names: a mix-up, not a choice
                raise ProtocolError(f"ontology property {prop!r} has values {vals}, the classes give {list(c.names)}")
            vals = list(c.names)  # another number of classes (e.g. four sizes): the values are the classes'
        table, counts = geometry_table(maps, c, COLD_TO_OFFICE, cats, alpha=alpha)
        order = [c.names.index(v) for v in vals]
        pooled = counts.sum(axis=0)
        default = (pooled + alpha) / (pooled.sum() + alpha * len(vals))
        rows = {cat: _named_row(vals, table[i][order]) for i, cat in enumerate(cats) if counts[i].sum() > 0}
        out.properties[prop] = PropertySpec(prop, vals, _named_row(vals, default[order]), rows,
                                            description=f"{prop} classes {c.describe()}; (count + {alpha:g}) / row total "
                                                        "over the annotated training rooms")
    out.clear_cache()
    return validate_ontology(out)


def _cache_dir() -> Path:
    return Path(os.environ.get("SEMGRAPH_CACHE", Path.home() / ".cache" / "semgraph"))


#: ``format`` tag of a saved :class:`ProtocolModels` file.
MODELS_FORMAT = "semgraph-protocol-models"


def _tree_digest(root: Path, patterns: Sequence[str]) -> str:
    """sha256 over the relative names and contents of the files under ``root`` matching ``patterns``."""
    h = hashlib.sha256()
    if root.is_dir():
        files = sorted({f for pat in patterns for f in root.rglob(pat) if f.is_file() and "__pycache__" not in f.parts})
        for f in files:
            h.update(str(f.relative_to(root)).encode() + b"\0")
            h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def protocol_models_cache_path(cache: str | Path | None = None, **kwargs) -> Path:
    """Cache file of :func:`load_or_train_models` for ``kwargs``: keyed on the arguments, the semgraph source
    code (every ``.py`` file and bundled ontology) and the training data (the COLD folder of the data root),
    so a code or data change never reuses stale models."""
    root = data_root()
    keyed = {k: v for k, v in kwargs.items() if k not in ("progress", "workers")}
    if keyed.get("world", "independent") == "independent":  # the world model's content is part of the key
        wm_path = Path(load_world_model(keyed.get("world_model", DEFAULT_WORLD_MODEL)).path)
        keyed["world_model_sha1"] = hashlib.sha1(wm_path.read_bytes()).hexdigest()
    keyed["__version__"] = _MODELS_VERSION
    key = hashlib.sha256(json.dumps({
        "args": sorted(keyed.items()),
        "code": _tree_digest(PACKAGE_DIR, ("*.py", "*.yaml")),
        "data": _tree_digest(root / "cold", ("*",)) if root is not None else None,
        **({"floorplans": _tree_digest(root / "floorplans", ("*",)) if root is not None and (root / "floorplans").is_dir()
            else None} if str(keyed.get("laser_floorplans", "auto")).lower() != "none" else {}),
    }, default=str).encode()).hexdigest()[:16]
    folder = Path(cache) if cache is not None else _cache_dir()
    return folder / f"protocol_models_{key}.skops"


def save_protocol_models(models: ProtocolModels, path: str | Path) -> Path:
    """Write ``models`` as a skops file (ontology as its YAML data in JSON, estimators as arrays; atomic)."""
    joint = models.joint_connectivity
    payload = {"format": MODELS_FORMAT, "version": 2, "ontology_json": json.dumps(ontology_to_dict(models.ontology)),
               "laser_models": dict(models.laser_models), "info_json": json.dumps(models.info, default=str),
               # every part of the models: a cached copy must run exactly like the trained one
               "doorway_model": {} if models.doorway_model is None else {"doorway": models.doorway_model},
               "joint_ontology_json": "" if joint is None else json.dumps(ontology_to_dict(joint)),
               "room_extent_models": dict(models.room_extent_models),
               "fused_geometry_models": dict(models.fused_geometry_models),
               "room_category_models": dict(models.room_category_models),
               "connectivity_variants_json": json.dumps({k: ontology_to_dict(o)
                                                         for k, o in models.connectivity_variants.items()})}
    return write_model_file(payload, path)


def load_protocol_models(path: str | Path, *, trusted: Sequence[str] = (), allow_pickle: bool = False) -> ProtocolModels:
    """Read a file of :func:`save_protocol_models`; never runs code from the file (only trusted types are
    built, see :mod:`semgraph.properties.model_io`).  ``allow_pickle=True`` also reads a pickled
    :class:`ProtocolModels` -- only for a file you made yourself."""
    obj = read_model_file(path, trusted=trusted, allow_pickle=allow_pickle)
    if allow_pickle and isinstance(obj, ProtocolModels):
        return obj
    if not isinstance(obj, dict) or obj.get("format") != MODELS_FORMAT or obj.get("version") != 2:
        raise ModelFileError(f"{path}: not a semgraph protocol-models file (format {MODELS_FORMAT!r} version 2)")
    onto = ontology_from_dict(json.loads(obj["ontology_json"]))
    joint = obj.get("joint_ontology_json") or ""
    door = dict(obj.get("doorway_model") or {}).get("doorway")
    return ProtocolModels(onto, dict(obj["laser_models"]), json.loads(obj["info_json"]), doorway_model=door,
                          joint_connectivity=ontology_from_dict(json.loads(joint)) if joint else None,
                          room_extent_models=dict(obj.get("room_extent_models") or {}),
                          fused_geometry_models=dict(obj.get("fused_geometry_models") or {}),
                          room_category_models=dict(obj.get("room_category_models") or {}),
                          connectivity_variants={k: ontology_from_dict(d) for k, d in
                                                 json.loads(obj.get("connectivity_variants_json") or "{}").items()})


def load_or_train_models(cache: str | Path | None = None, **kwargs) -> ProtocolModels:
    """:func:`train_protocol_models` with a file cache (``cache``: a folder; default ``$SEMGRAPH_CACHE`` or
    ``~/.cache/semgraph``) keyed by :func:`protocol_models_cache_path`.  Cache files are skops files read
    with a trusted-types list, so a crafted file there cannot run code; an unreadable entry is retrained."""
    path = protocol_models_cache_path(cache, **kwargs)
    if path.exists():
        try:
            return load_protocol_models(path)
        except (OSError, PropertyModelError, ValueError, KeyError):
            pass  # a truncated, foreign or untrusted cache entry: retrain below and replace it
    models = train_protocol_models(**kwargs)
    save_protocol_models(models, path)
    return models
