"""Which COLD sequences a protocol trains and tests on, and the simulated robot and world of a test
sequence (real map, room outlines and route; simulated looks, objects, sensors)."""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Sequence

import numpy as np

from semgraph.datasets import cold
from semgraph.evaluation.protocol.settings import (
    DEFAULT_WORLD_MODEL,
    PAPER_APPEARANCE_RATE,
    TRAIN_BUILDING,
    TRAIN_FLOORS,
    WORLD_APPEARANCES,
    WORLDS,
    ProtocolError,
    ProtocolModels,
)
from semgraph.ontology.learning import COLD_TO_OFFICE, RoomObservation, cold_category
from semgraph.simulation import (
    AssertionModel,
    RobotConfig,
    SimulatedRobot,
    world_from_cold,
)
from semgraph.simulation.world_model import load_world_model


def default_train_floors(building: str) -> list[str]:
    """Training maps of ``building``: the paper's floors 4, 5, 7 for Stockholm, every ground-truth map otherwise."""
    b = cold._building(building)
    return list(TRAIN_FLOORS) if b == TRAIN_BUILDING else cold.list_groundtruth(b)


def _train_sequences(building: str, floors: Sequence[str]) -> list[str]:
    keys = {cold.groundtruth_key(building, f) for f in floors}
    seqs = [s for s in cold.list_sequences(building) if cold.groundtruth_key(building, s) in keys]
    if not seqs:
        raise ProtocolError(f"no COLD {building} sequences on floors {list(floors)}")
    return seqs


def select_test_sequences(building: str = "Stockholm", *, floor: str | None = "floor6", limit_per_map: int | None = None) -> list[str]:
    """Test sequences: every ``floor`` sequence of Stockholm, or (Saarbrücken, ``floor=None``) every
    sequence, optionally at most ``limit_per_map`` per ground-truth map (first by name)."""
    seqs = cold.list_sequences(building)
    if floor is not None:
        key = cold.groundtruth_key(building, floor)
        seqs = [s for s in seqs if cold.groundtruth_key(building, s) == key]
    if limit_per_map is not None:
        by_map: dict[str, list[str]] = {}
        for s in seqs:
            by_map.setdefault(cold.groundtruth_key(building, s), []).append(s)
        seqs = [s for v in by_map.values() for s in sorted(v)[: int(limit_per_map)]]
    if not seqs:
        raise ProtocolError(f"no COLD {building} test sequences for floor {floor!r}")
    return seqs


def typical_appearances(world, ontology):
    """The world with every categorised room given its category's most probable appearance value (the
    paper's setting: the appearance classifier was trained on images labelled by room category), instead
    of a value drawn from the ontology's P(appearance | category) row."""
    if "appearance" not in ontology.property_names:
        return world
    values = ontology.property_values("appearance")
    table = np.asarray(ontology.property_table("appearance"), dtype=float)
    rooms = {}
    for rid, r in world.rooms.items():
        if r.category is not None:
            r = dataclasses.replace(r, appearance=values[int(np.argmax(table[ontology.category_index(r.category)]))])
        rooms[rid] = r
    world.rooms = rooms
    return world


def training_world_rooms(building: str, floors: Sequence[str], world_model: str = "office_world", *,
                         seed: int = 0) -> list:
    """The training floors' annotated rooms as the world model makes them: one
    :class:`~semgraph.ontology.learning.RoomObservation` (ontology category, look, object counts) per
    categorised ground-truth room, drawn with a generator seeded from ``seed`` and the floor (never the
    test seed's streams).  Rooms whose COLD code has no category in the office ontology are skipped."""
    model = load_world_model(world_model)
    out = []
    for f in floors:
        key = cold.groundtruth_key(building, f)
        gt = cold.load_groundtruth(building, key, load_image=False)
        rng = np.random.default_rng([int(seed), 7919, int(hashlib.sha1(f"{building}/{key}".encode()).hexdigest()[:8], 16)])
        for rid in sorted(gt.rooms):
            code = gt.rooms[rid].category
            where = f"COLD {building} {key} room {rid}"
            look = model.sample_look(code, rng, where)
            counts = model.sample_counts(code, rng, where)
            cat = cold_category(code, where)
            if cat is not None:
                out.append(RoomObservation(cat, look, counts))
    return out


def protocol_robot(building: str, sequence: str, models: ProtocolModels, *, seed: int, max_steps: int | None,
           assertion_probability: float, appearance_rate: float | None, n_beams: int, max_range: float,
           world_appearance: str = "typical", world: str = "independent", world_model: str = DEFAULT_WORLD_MODEL):
    known = cold.list_sequences(building)
    if sequence not in known:
        raise ProtocolError(f"unknown COLD sequence {sequence!r} of {building}; known: {', '.join(known)}")
    if world_appearance not in WORLD_APPEARANCES:
        raise ProtocolError(f"world_appearance must be one of {WORLD_APPEARANCES}, got {world_appearance!r}")
    if world not in WORLDS:
        raise ProtocolError(f"world must be one of {WORLDS}, got {world!r}")
    if world == "independent":
        model = load_world_model(world_model)
        w = world_from_cold(building, sequence, models.ontology, category_map=COLD_TO_OFFICE, seed=seed,
                            world_model=model)
        rate = model.appearance_rate if appearance_rate is None else appearance_rate
    else:
        w = world_from_cold(building, sequence, models.ontology, category_map=COLD_TO_OFFICE, seed=seed)
        if world_appearance == "typical":
            w = typical_appearances(w, models.ontology)
        rate = PAPER_APPEARANCE_RATE if appearance_rate is None else appearance_rate
    config = RobotConfig(n_beams=n_beams, max_range=max_range, appearance_rate=rate,
                         assertions=AssertionModel(category_probability=assertion_probability))
    return SimulatedRobot.from_cold(building, sequence, config=config, seed=seed, max_steps=max_steps, world=w)
