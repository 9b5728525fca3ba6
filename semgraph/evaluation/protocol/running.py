"""Test runs of the protocol: the simulated robot of a COLD sequence (or any robot) through the mapper
with the protocol's models (:func:`semgraph.evaluation.runs.run_mapper`), with placeholder probes on
the way (point 6 of the protocol)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from semgraph.evaluation.protocol.settings import (
    DEFAULT_WORLD_MODEL,
    ProtocolModels,
    room_geometry_source,
    source_category_model,
)
from semgraph.evaluation.protocol.worlds import protocol_robot
from semgraph.evaluation.runs import grid_bounds_for, run_mapper
from semgraph.mapper import MapperConfig
from semgraph.ontology.geometry_classes import GeometryClasses
from semgraph.simulation.geometry import between, compose


@dataclass
class SequenceRun:
    """A mapping run with what the protocol measured on the way: ``run`` (the
    :class:`~semgraph.evaluation.runs.MappingRun`), ``infer_seconds`` (wall time of every inference
    event), ``placeholder_probes`` (JSON-ready dicts, see the module docstring), ``seconds``."""

    run: Any
    building: str
    sequence: str
    infer_seconds: list[float] = field(default_factory=list)
    placeholder_probes: list[dict] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    #: the ontology with the former joint phi_rc, for the ``joint_connectivity`` ablation (None: the map's)
    joint_ontology: Any = None
    #: ``{name: ontology}`` with the other connectivity rules, for the ``connectivity_<name>`` ablations
    connectivity_ontologies: dict = field(default_factory=dict)
    #: how the world's rooms got their appearance ("typical" / "sampled"), for the Bayes ceiling
    world_appearance: str = "typical"
    #: the shape / size classes of the models (prop -> GeometryClasses), for the Bayes ceiling (None: the paper's)
    geometry_classes: Any = None
    #: the protocol's room-level shape / size models ``{"extent": {...}, "fused": {...}}``, for the ablations
    room_models: dict = field(default_factory=dict)
    #: the protocol's room category models ``{name: RoomCategoryModel}`` (``category_model_name``), for the ablations
    category_models: dict = field(default_factory=dict)
    #: the room-level shape / size source the mapper used (``ROOM_GEOMETRY_SOURCES``)
    room_geometry: str = "extent_and_places"


def _probe_placeholder(mapper, robot, k_next: int, probe_distance: float, max_distance: float) -> dict | None:
    """Predict the category behind the frontier the robot crosses at step ``k_next`` (see module doc)."""
    mapper._refresh_placeholders()
    cmap = mapper.cmap
    if not cmap.placeholders or not cmap.rooms:
        return None
    poses = robot.true_poses
    k_last = k_next - 1
    target = k_next
    rid = robot.room_ids[k_next]
    while (target + 1 < len(poses) and robot.room_ids[target + 1] == rid
           and np.linalg.norm(poses[target, :2] - poses[k_last, :2]) < probe_distance):
        target += 1
    rel = between(poses[k_last], poses[target])
    goal = compose(mapper.poses[mapper.key], rel)[:2]
    tmap = mapper.tracker.tmap
    best, best_d = None, math.inf
    for ph in tmap.placeholders():
        name = f"ph{ph.id}"
        if name not in cmap.placeholders:
            continue
        d = float(np.linalg.norm(np.asarray(tmap.position(ph.id, mapper.poses))[:2] - goal))
        if d < best_d:
            best, best_d = name, d
    if best is None or best_d > max_distance:
        return {"step": int(k_next), "true_room": rid, "true_category": robot.world.rooms[rid].category,
                "placeholder": None, "distance_m": None if best is None else best_d}
    cmap.infer()
    raw = cmap.placeholder_categories(best)
    total = sum(raw.values())
    pred_any = {c: v / total for c, v in raw.items()} if total > 0 else None
    return {"step": int(k_next), "true_room": rid, "true_category": robot.world.rooms[rid].category,
            "placeholder": best, "distance_m": best_d, "p_room": cmap.placeholder_room_probability(best),
            "categories": cmap.placeholder_next_room(best), "categories_any_room": pred_any}


def run_sequence(
    building: str,
    sequence: str,
    models: ProtocolModels,
    *,
    seed: int = 0,
    max_steps: int | None = None,
    assertion_probability: float = 0.0,
    appearance_rate: float | None = None,
    n_beams: int | None = None,
    max_range: float | None = None,
    probe_placeholders: bool = True,
    world_appearance: str = "typical",
    world: str = "independent",
    world_model: str = DEFAULT_WORLD_MODEL,
    progress: bool = False,
    room_geometry: str | None = None,
) -> SequenceRun:
    """Drive the simulated robot along COLD ``sequence`` through the mapper (with ``models``) and
    record inference times and placeholder probes (:func:`run_robot`).  ``assertion_probability``:
    chance of a (correct) human category assertion on entering a room.  ``world``: ``"independent"``
    (looks, objects, detector rates from the world model ``world_model``; the headline) or ``"matched"``
    (drawn from the ontology under test, an upper bound), where ``world_appearance`` is ``"typical"``
    (each room shows its category's most probable appearance, :func:`typical_appearances`) or
    ``"sampled"`` (drawn from the ontology's appearance row).  ``appearance_rate``: per-frame rate of the
    simulated appearance classifier (default: the world model's, or the paper's 0.849 -- a parameter).
    ``room_geometry``: the room-level shape / size source (:func:`run_robot`)."""
    n_beams = int(n_beams or models.info.get("n_beams", 180))
    max_range = float(max_range or models.info.get("max_range_m", 10.0))
    t0 = time.perf_counter()
    robot = protocol_robot(building, sequence, models, seed=seed, max_steps=max_steps, n_beams=n_beams, max_range=max_range,
                   assertion_probability=assertion_probability, appearance_rate=appearance_rate,
                   world_appearance=world_appearance, world=world, world_model=world_model)
    out = run_robot(robot, models, probe_placeholders=probe_placeholders, progress=progress,
                    label=(building, sequence), room_geometry=room_geometry)
    out.seconds["setup"] = time.perf_counter() - t0 - out.seconds["run"]
    # the ceiling's appearance term: an indicator in the matched "typical" world, P(value | category) elsewhere
    out.world_appearance = world_appearance if world == "matched" else "sampled"
    return out


def run_robot(robot, models: ProtocolModels, *, probe_placeholders: bool = True, probe_distance: float = 1.0,
              probe_max_distance: float = 3.0, progress: bool = False, label: tuple[str, str] = ("", ""),
              room_geometry: str | None = None) -> SequenceRun:
    """Run any :class:`~semgraph.simulation.SimulatedRobot` (COLD route or floor-plan tour) through
    the mapper with the protocol's ontology and laser models (:func:`~semgraph.evaluation.runs.run_mapper`);
    see :func:`run_sequence`.  Lengths in metres.  ``room_geometry``: the room-level shape / size source
    (:data:`~semgraph.evaluation.protocol.settings.ROOM_GEOMETRY_SOURCES`; None: the default
    :data:`~semgraph.evaluation.protocol.settings.DEFAULT_ROOM_GEOMETRY` if the models have what it
    needs, else ``"extent_and_places"``; the source used is :attr:`SequenceRun.room_geometry`)."""
    building, sequence = label
    # the room geometry (paper's size rule, soft) is off by default (docs/model_factors.md) and must stay
    # off when the size classes are learned
    room_models = {"extent": dict(getattr(models, "room_extent_models", {}) or {}),
                   "fused": dict(getattr(models, "fused_geometry_models", {}) or {})}
    category_models = dict(getattr(models, "room_category_models", {}) or {})
    room_geometry = room_geometry_source(models, room_geometry)
    cfg = MapperConfig(ontology=models.ontology, laser_models=dict(models.laser_models),
                       grid_bounds=grid_bounds_for(robot), doorway_model=getattr(models, "doorway_model", None),
                       room_geometry=False,
                       room_extent_models={} if room_geometry.startswith("room_category")
                       else room_models["fused" if room_geometry == "fused" else "extent"],
                       room_category_model=source_category_model(models, room_geometry))
    out = SequenceRun(None, building, sequence, joint_ontology=getattr(models, "joint_connectivity", None),
                      connectivity_ontologies=dict(getattr(models, "connectivity_variants", None) or {}),
                      geometry_classes={p: GeometryClasses.from_dict(d)
                                        for p, d in models.info.get("geometry_classes", {}).items()},
                      room_models=room_models, category_models=category_models, room_geometry=room_geometry)
    visited: set[str] = set()
    t_probe = 0.0

    def probe(mapper, msg) -> None:
        nonlocal t_probe
        if msg.room_id is not None:
            visited.add(msg.room_id)
        k = msg.step + 1
        if not probe_placeholders or k >= robot.steps:
            return
        rid = robot.room_ids[k]
        if rid is not None and rid not in visited and robot.world.rooms[rid].category is not None and mapper.cmap.rooms:
            tp = time.perf_counter()
            found = _probe_placeholder(mapper, robot, k, probe_distance, probe_max_distance)
            t_probe += time.perf_counter() - tp
            if found is not None:
                out.placeholder_probes.append(found)
        if rid is not None:
            visited.add(rid)

    run = run_mapper(robot, cfg, progress=progress, label=f"{building} {sequence}".strip() or "mapping",
                     on_ground_truth=probe)
    out.run = run
    out.infer_seconds = run.infer_seconds
    out.seconds = {"setup": 0.0, "run": run.seconds["mapping"], "placeholder_probes": t_probe,
                   "inference_total": float(sum(run.infer_seconds))}
    return out
