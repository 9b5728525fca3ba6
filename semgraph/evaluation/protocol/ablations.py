"""Ablations of the final map (point 4 of the protocol): the same rooms and evidence re-inferred with one
component removed, the objects-only naive Bayes baseline, and object presence with the room's object
observations held out (point 5)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from semgraph.conceptual import map_from_dict
from semgraph.evaluation.naive_bayes import BernoulliRoomClassifier
from semgraph.evaluation.protocol.settings import (
    CATEGORY_MODEL_VARIANTS,
    GEOMETRY_FLOORS,
    category_ablation_name,
    category_extent_only_ablation_name,
    category_model_name,
)
from semgraph.ontology.learning import with_prior_detectors


def rebuild_map(cmap, *, connectivity: bool = True, properties: Sequence[str] | None = None, objects: bool = True,
                assertions: bool = True, skip_objects_of: Sequence[str] = (), category_prior: str | None = None,
                place_evidence: str | None = None, ontology=None, connectivity_factors: bool | None = None,
                place_properties: Sequence[str] | None = None, room_geometry: bool = True,
                add_place_properties: Mapping[str, Mapping[str, Mapping[str, float]]] | None = None,
                replace_room_geometry: Mapping[str, Mapping[str, Mapping[str, float]]] | None = None,
                category_evidence: Mapping[str, Mapping[str, float]] | None = None):
    """A fresh :class:`~semgraph.conceptual.ConceptualMap` over ``cmap``'s ontology with the same rooms,
    places and evidence, minus what is switched off: room connections (``connectivity=False``:
    independent rooms), place property observations and room geometry not in ``properties`` (None:
    all), object observations (all, or those of the rooms in ``skip_objects_of``), human assertions;
    ``place_properties`` further limits the places' readings (None: as ``properties``) and
    ``room_geometry=False`` drops the room-level shape / size factors (room extent / rectangle rule) and
    the rooms' category evidence (the laser room model); ``category_evidence`` ``{room: {category:
    likelihood}}`` replaces every room's category evidence (a room not in it gets none; None: as the map);
    ``add_place_properties`` ``{place: {property: {value: p}}}`` adds readings the map does not hold
    (e.g. the mapper's accumulated shape / size readings when the room extent replaced them), after
    the filters; ``replace_room_geometry`` ``{room: {property: {value: likelihood}}}`` replaces every room's
    room-level factors by the given ones (a room not in it gets none), e.g. those of other room models.
    ``connectivity_factors`` (phi_rc on the connections or not, default: as ``cmap``),
    ``category_prior`` ("ontology" / "uniform", default: as ``cmap``), ``place_evidence`` ("place" /
    "room", default: as ``cmap``) and ``ontology`` (same categories, e.g. another connectivity table)
    swap the room prior factor, the links of the place readings or the tables.  Not yet inferred.

    Built like a loaded map file: :meth:`~semgraph.conceptual.ConceptualMap.to_dict` with the switched-off
    parts removed, then :func:`~semgraph.conceptual.map_from_dict` (one rebuilding route)."""
    data = cmap.to_dict(beliefs=False, history=False)
    if properties is not None:
        keep = set(properties)
        for place in data["places"]:
            place["properties"] = {k: v for k, v in place.get("properties", {}).items() if k in keep}
        for room in data["rooms"]:
            if "geometry" in room:
                room["geometry"] = {k: v for k, v in room["geometry"].items() if k in keep}
    if place_properties is not None:
        keep_places = set(place_properties)
        for place in data["places"]:
            place["properties"] = {k: v for k, v in place.get("properties", {}).items() if k in keep_places}
    if not room_geometry:
        for room in data["rooms"]:
            room.pop("geometry", None)
            room.pop("category_evidence", None)
    if category_evidence is not None:
        for room in data["rooms"]:
            room.pop("category_evidence", None)
            if category_evidence.get(room["id"]):
                room["category_evidence"] = dict(category_evidence[room["id"]])
    if replace_room_geometry is not None:
        for room in data["rooms"]:
            room.pop("geometry", None)
            given = replace_room_geometry.get(room["id"])
            if given:
                room["geometry"] = {k: dict(v) for k, v in given.items()}
    if add_place_properties:
        for place in data["places"]:
            extra = add_place_properties.get(place["id"])
            if extra:
                place["properties"] = {**place.get("properties", {}), **{k: dict(v) for k, v in extra.items()}}
    if not connectivity:
        data["connections"] = []
    skip = set(skip_objects_of)
    data["objects"] = [o for o in data["objects"] if objects and o["room"] not in skip]
    if not assertions:
        data["assertions"] = []
    if category_prior is not None:
        data["settings"]["category_prior"] = category_prior
    if place_evidence is not None:
        data["settings"]["place_evidence"] = place_evidence
    if connectivity_factors is not None:
        data["settings"]["connectivity_factors"] = bool(connectivity_factors)
    return map_from_dict(data, ontology=ontology if ontology is not None else cmap.ontology,
                         bp_options=cmap.bp_options)


def naive_bayes_proba(cmap, rooms: Sequence[str], *, use_detector: bool = True) -> np.ndarray:
    """``(len(rooms), n_categories)`` posterior of the objects-only multivariate-Bernoulli naive Bayes
    (Hwang et al.) from the map's object observations: detected > 0 = present, 0 = searched and
    absent, unsearched = unknown (its factor left out).  Columns in ``cmap.categories`` order."""
    nb = BernoulliRoomClassifier.from_ontology(cmap.ontology, objects=list(cmap.objects), use_detector=use_detector)
    obs = [{o: cmap.object_observations[(r, o)].detected for o in cmap.objects if (r, o) in cmap.object_observations}
           for r in rooms]
    P = nb.predict_proba_objects(obs, missing="unknown")
    order = [list(nb.classes_).index(c) for c in cmap.categories]
    return P[:, order]


def _category_matrix(cmap, rooms: Sequence[str]) -> np.ndarray:
    cmap.infer()
    return np.array([cmap.category(r).probabilities for r in rooms], dtype=float).reshape(len(rooms), -1)


def floored_geometry(geometry: Mapping[str, Mapping[str, Mapping[str, float]]], floor: float
                     ) -> dict[str, dict[str, dict[str, float]]]:
    """Room-level factors ``{room: {property: {value: likelihood}}}`` with a model-error floor: each
    likelihood normalised over its values, then mixed with the uniform distribution,
    ``(1 - floor) * L / sum(L) + floor / k`` for ``k`` values, so one room reading can move a category
    by at most ``log((1 - floor + floor / k) / (floor / k))`` nats against another (the readings of a
    model trained in one building stay informative but cannot be certain in another).

    >>> floored_geometry({"r": {"shape": {"a": 1.0, "b": 0.0}}}, 0.2)
    {'r': {'shape': {'a': 0.9, 'b': 0.1}}}
    """
    if not 0.0 <= floor <= 1.0:
        raise ValueError(f"geometry floor must lie in [0, 1], got {floor}")
    out: dict[str, dict[str, dict[str, float]]] = {}
    for room, props in geometry.items():
        out[room] = {}
        for prop, lik in props.items():
            vals = np.array([float(v) for v in lik.values()])
            if not (np.all(np.isfinite(vals)) and np.all(vals >= 0) and vals.max() > 0):
                raise ValueError(f"room {room!r} property {prop!r}: likelihood must be finite, >= 0, not all 0 "
                                 f"(got {dict(lik)})")
            norm = vals / vals.max()          # scaled first: no underflow / overflow for extreme likelihoods
            mixed = (1.0 - floor) * (norm / norm.sum()) + floor / len(vals)
            out[room][prop] = {k: float(m) for k, m in zip(lik, mixed)}
    return out


def _room_measured(cmap) -> set[str]:
    """Properties some room of ``cmap`` has a room-level (geometry) factor of."""
    return {p for r in cmap.rooms.values() for p in r.geometry}


def ablation_probabilities(cmap, rooms: Sequence[str], joint_ontology=None,
                           place_geometry: Mapping[str, Mapping[str, Mapping[str, float]]] | None = None,
                           room_geometry: Mapping[str, Mapping[str, Mapping[str, Mapping[str, float]]]] | None = None,
                           room_categories: Mapping[str, Mapping[str, Mapping[str, float]]] | None = None,
                           connectivity_ontologies: Mapping[str, object] | None = None,
                           ) -> dict[str, np.ndarray]:
    """Category posteriors of every :data:`ABLATIONS` variant for ``rooms`` (same column order).
    ``joint_ontology``: the ontology with the former joint-distribution phi_rc (default: the map's own).
    ``place_geometry``: the places' accumulated readings of the room-measured properties (they count as
    room-measured)
    (:meth:`~semgraph.mapper.SemanticMapper.place_readings`), for the variants with place readings
    when the map itself left them out (None: the map's own readings only).  ``room_geometry``
    ``{"extent": {room: {prop: likelihood}}, "fused": {...}}``: the room-level factors of the plain and
    the fused room models (:meth:`~semgraph.mapper.SemanticMapper.room_geometry_likelihoods`) for the
    variants built on them, whichever the map holds (None or a missing key: the map's own factors for
    the extent variants, no ``fused_geometry`` variant).  ``room_categories`` ``{model name: {room:
    {category: likelihood}}}`` (names of :func:`~semgraph.evaluation.protocol.settings.category_model_name`):
    the room category models' factors (:meth:`~semgraph.mapper.SemanticMapper.room_category_likelihoods`)
    for the ``room_category_k*`` / ``room_category_extent_and_places_k*`` / ``room_category_extent_only_k*``
    variants (a missing model: no such variant).  ``connectivity_ontologies`` ``{name: ontology}``: the
    map's ontology with other connectivity rules, each scored as ``connectivity_<name>`` with the links
    on (None: no such variants).  The variants of other
    room-level laser sources leave the map's own category evidence out (each source alone)."""
    geo_models = room_geometry or {}
    cat_models = room_categories or {}
    measured = (_room_measured(cmap) | {p for liks in geo_models.values() for d in liks.values() for p in d}
                | {p for d in (place_geometry or {}).values() for p in d})   # e.g. the room category model's
    others = [p for p in cmap.properties if p not in measured]
    extent = geo_models.get("extent")
    geo = {pl: {k: v for k, v in d.items() if k in measured} for pl, d in (place_geometry or {}).items()}
    props_no_app = [p for p in cmap.properties if p != "appearance"]
    out = {"full": _category_matrix(cmap, rooms),
           "no_connectivity": _category_matrix(rebuild_map(cmap, connectivity=False), rooms),
           "uniform_prior": _category_matrix(rebuild_map(cmap, category_prior="uniform"), rooms),
           "with_connectivity": _category_matrix(rebuild_map(cmap, connectivity_factors=True), rooms),
           "joint_connectivity": _category_matrix(rebuild_map(cmap, ontology=joint_ontology, connectivity_factors=True),
                                                  rooms),
           "no_appearance": _category_matrix(rebuild_map(cmap, properties=props_no_app), rooms),
           "no_objects": _category_matrix(rebuild_map(cmap, objects=False), rooms),
           # the two links of the place readings (one of them is the map's own, i.e. "full")
           "evidence_per_place": _category_matrix(rebuild_map(cmap, place_evidence="place"), rooms),
           "evidence_per_room": _category_matrix(rebuild_map(cmap, place_evidence="room"), rooms),
           "evidence_per_room_no_connectivity": _category_matrix(
               rebuild_map(cmap, place_evidence="room", connectivity=False), rooms),
           # shape / size from the places' readings, the room extent, or both
           "no_room_extent": _category_matrix(rebuild_map(cmap, room_geometry=False, add_place_properties=geo), rooms),
           "room_extent_only": _category_matrix(rebuild_map(cmap, place_properties=others, replace_room_geometry=extent,
                                                            category_evidence={}), rooms),
           "room_extent_and_places": _category_matrix(rebuild_map(cmap, place_properties=others, add_place_properties=geo,
                                                                  replace_room_geometry=extent, category_evidence={}),
                                                      rooms),
           # the base ontology's (CogX) object-detector models instead of the ones learned on the training runs
           "base_detector": _category_matrix(rebuild_map(cmap, ontology=with_prior_detectors(cmap.ontology)), rooms),
           "objects_naive_bayes": naive_bayes_proba(cmap, rooms)}
    for name, onto in (connectivity_ontologies or {}).items():
        out[f"connectivity_{name}"] = _category_matrix(rebuild_map(cmap, ontology=onto, connectivity_factors=True), rooms)
    own = {r["id"]: r["geometry"] for r in cmap.to_dict(beliefs=False, history=False)["rooms"] if r.get("geometry")}
    for eps in GEOMETRY_FLOORS:
        out[f"geometry_floor_{eps:g}"] = _category_matrix(
            rebuild_map(cmap, replace_room_geometry=floored_geometry(own, eps)), rooms)
    if geo_models.get("fused"):
        out["fused_geometry"] = _category_matrix(rebuild_map(cmap, place_properties=others, category_evidence={},
                                                             replace_room_geometry=geo_models["fused"]), rooms)
    # the laser's room-level evidence as ONE factor on the category (no shape / size factors)
    for k, sc, pool in CATEGORY_MODEL_VARIANTS:
        with_readings = cat_models.get(category_model_name(k, readings=True, scatter=sc, pooling=pool))
        if with_readings:
            out[category_ablation_name(k, readings=True, scatter=sc, pooling=pool)] = _category_matrix(
                rebuild_map(cmap, place_properties=others, room_geometry=False, category_evidence=with_readings), rooms)
        extent_only = cat_models.get(category_model_name(k, readings=False, scatter=sc)) if pool == "product" else None
        if extent_only:
            out[category_ablation_name(k, readings=False, scatter=sc)] = _category_matrix(
                rebuild_map(cmap, place_properties=others, add_place_properties=geo, room_geometry=False,
                            category_evidence=extent_only), rooms)
            out[category_extent_only_ablation_name(k, sc)] = _category_matrix(
                rebuild_map(cmap, place_properties=others, room_geometry=False, category_evidence=extent_only), rooms)
    prior = np.asarray(cmap.ontology.category_prior(), dtype=float)
    out["prior"] = np.tile(prior / prior.sum(), (len(rooms), 1))
    return out


def object_presence_holdout(cmap, rooms: Sequence[str], true_counts: Mapping[str, Mapping[str, int]]) -> list[dict]:
    """Per scored room and object class: hide the room's object observations, re-infer, and return
    ``{"room", "object", "present", "p_map", "p_prior", "observed"}`` (``present``: the true room holds
    at least one; ``p_prior``: P(present) under the category prior alone)."""
    onto = cmap.ontology
    prior = np.asarray(onto.category_prior(), dtype=float)
    prior = prior / prior.sum()
    p_prior = {o: float(prior @ np.asarray(onto.object_probability(o), dtype=float)) for o in cmap.objects}
    out = []
    for room in rooms:
        held = {o: cmap.object_observations[(room, o)].detected for o in cmap.objects if (room, o) in cmap.object_observations}
        for o in held:
            cmap.forget_objects(room, o)
        cmap.infer(record=False)
        for o in cmap.objects:
            out.append({"room": room, "object": o, "present": int(true_counts[room].get(o, 0) > 0),
                        "p_map": cmap.object_presence(room, o), "p_prior": p_prior[o], "observed": o in held})
        for o, d in held.items():
            cmap.observe_objects(room, o, d)
    if rooms:
        cmap.infer(record=False)
    return out
