"""The evaluation protocol of Pronobis & Jensfelt (ICRA 2012, Sec. VII) on COLD, end to end.

SIMULATION: the maps, room outlines and robot routes are real (COLD ground truth and topological
maps); odometry, laser scans, the appearance classifier (84.9 % recognition rate), the objects and
their detections are simulated (:mod:`semgraph.simulation`).

Protocol (:func:`train_protocol_models` + :func:`evaluate_sequence`):

1. **Knowledge and models from COLD Stockholm floors 4, 5 and 7.**  The ontology's connectivity,
   category priors and shape / size / doorway tables are learned with
   :func:`~semgraph.ontology.learning.learn_ontology` on those floors (``base`` = the bundled
   ``office`` ontology, which keeps its categories, appearance table, objects and assertion model,
   for which COLD has no labels).  ``ontology_source="office"`` uses ``ontology/office.yaml`` as it
   is (CogX connectivity and property tables, COLD 4/5/7 priors).  The laser shape and size models
   (:class:`~semgraph.properties.ShapeModel` / :class:`~semgraph.properties.SizeModel`) are fitted
   on scans ray-cast at the place nodes of the floor 4/5/7 sequences
   (:func:`~semgraph.properties.room_geometry.cold_laser_samples`) with the robot's laser
   settings (beams, range).
2. **Test run per sequence.**  The simulated robot follows the recorded route of one test sequence
   (floor 6 of Stockholm, or Saarbrücken with COLD codes mapped by ``COLD_TO_OFFICE``) in the real
   ground-truth map; its messages go through :class:`~semgraph.mapper.SemanticMapper`.  Each room
   shows the appearance most probable for its category (``world_appearance="typical"``, the paper's
   setting: its classifier was trained on images labelled by room category); ``"sampled"`` draws it
   from the ontology's P(appearance | category) row instead (the simulator's default, a harder case
   where e.g. a meeting room may look like an anteroom).
3. **Scores** (:func:`score_sequence`): each mapped room gets the true category of the true room most
   of its places lie in.  Room-category accuracy at the end of the run (mapped rooms, and true rooms
   judged by their largest mapped room), accuracy after every inference event, probabilities for
   per-class rates, ECE and Brier score (pooled over sequences by :func:`aggregate`).
4. **Ablations on the final map** (:func:`rebuild_map`): the final map's rooms, places, property
   observations, object observations and assertions are copied into a fresh conceptual map with one
   component removed and re-inferred -- ``no_connectivity`` (no room-room potentials: independent
   rooms), ``no_appearance`` (appearance observations dropped), ``no_objects`` -- plus
   ``objects_naive_bayes``: the multivariate-Bernoulli naive Bayes of Hwang et al.
   (:class:`~semgraph.evaluation.naive_bayes.BernoulliRoomClassifier`, tables from the ontology
   through the detector model) on the rooms' object observations alone, and ``prior`` (the category
   prior).  All variants are scored on exactly the same rooms.
5. **Object presence** (:func:`object_presence_holdout`): for every scored room, its object
   observations are removed, the map re-inferred, and P(at least one object of class o) compared with
   the true presence of o in the true room (AUROC pooled over rooms and classes, and per class),
   against the prior-only prediction (the presence probability marginalised over the category prior).
6. **Placeholder prediction** (probes during the run): whenever the robot is about to enter a
   categorised true room for the first time, the map *truncated at that moment* (placeholders
   refreshed) is asked for the category of the room behind the placeholder nearest to where the robot
   will be 1 m later; the normalised ``ConceptualMap.placeholder_categories`` is scored against the
   true category, next to the prior-only baseline (the ontology's category prior).
7. **Speed**: wall time of every inference event, of the whole run, and the peak resident memory of
   the process (``resource.getrusage``; in worker processes it includes earlier jobs of that worker).

:func:`evaluate_sequence` takes one picklable job dict and returns a JSON-ready dict, so that
:func:`semgraph.evaluation.run_batch` can spread sequences over worker processes or a Ray cluster.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from semgraph.atomicio import atomic_write_text

__all__ = [
    "ABLATIONS",
    "PAPER_FLOOR6",
    "TRAIN_FLOORS",
    "WORLD_APPEARANCES",
    "ProtocolError",
    "ProtocolModels",
    "SequenceRun",
    "aggregate",
    "evaluate_sequence",
    "load_or_train_models",
    "load_protocol_models",
    "protocol_models_cache_path",
    "save_protocol_models",
    "naive_bayes_proba",
    "object_presence_holdout",
    "plot_summary",
    "rebuild_map",
    "report_markdown",
    "run_evaluation",
    "run_robot",
    "run_sequence",
    "score_sequence",
    "test_sequences",
    "train_protocol_models",
    "typical_appearances",
]

TRAIN_BUILDING = "Stockholm"
TRAIN_FLOORS = ("floor4", "floor5", "floor7")
#: Simulated worlds: ``independent`` -- room looks, objects and detector rates from a world-model file
#: (:mod:`semgraph.simulation.world_model`), the headline; ``matched`` -- drawn from the ontology under
#: test (typical appearance per category, its Poisson object rates and detector model), an upper bound.
WORLDS = ("independent", "matched")
DEFAULT_WORLD_MODEL = "office_world"
#: Name of the matched-world test set in reports (an upper bound, never the headline).
MATCHED_TEST = "Stockholm floor 6, matched world (upper bound)"


def input_provenance(world_model: str = DEFAULT_WORLD_MODEL) -> dict[str, str]:
    """Per input of the evaluation: what is real and what is simulated, and from what (for results files)."""
    from semgraph.simulation.world_model import load_world_model

    wm = load_world_model(world_model)
    return {
        "maps": "REAL: COLD ground-truth occupancy maps (map.png / map.yaml)",
        "room outlines and categories": "REAL: COLD labels.json annotations (categories mapped by COLD_TO_OFFICE)",
        "routes": "REAL: the recorded COLD topological-map routes (nodes.dat order)",
        "laser scans": "SIMULATED: ray-cast in the real maps (range noise, max-range beams)",
        "odometry": "SIMULATED: true increments of the route plus Gaussian noise",
        "room appearance (looks)": f"SIMULATED: one look per room drawn from {wm.describe()}; matched world: "
                                   "the ontology's most probable appearance per category",
        "appearance classifier": ("SIMULATED: per frame, a draw from the world model's classifier confusion (rows = the "
                                  "room's look, errors to similar-looking appearances)" if wm.classifier_confusion is not None
                                  else "SIMULATED: reports the room's look, uniform errors")
                                 + f"; recognition rate {wm.appearance_rate:g} is a PARAMETER "
                                   f"({wm.classifier_source or 'set in the world model'}), not a measurement; matched "
                                   "world: the same rate with uniform errors",
        "objects": f"SIMULATED: count distributions of {wm.describe()}; matched world: the ontology's Poisson rates",
        "object detections": f"SIMULATED: pinhole camera, occlusion by the real walls, per-class detector rates of "
                             f"world model `{wm.name}`; matched world: the ontology's detector model",
        "ontology under test": "LEARNED from the training floors only (connectivity, priors, shape/size/doorway "
                               "tables from the COLD annotations; appearance table and object rates from the "
                               "training floors' rooms of the independent world, CogX/office tables as prior)",
    }


#: The paper's appearance-classifier rate (Table II, CRFH + BOW-SURF): a simulation PARAMETER.
PAPER_APPEARANCE_RATE = 0.849

#: Map variants scored on the same final rooms (see the module docstring).
ABLATIONS = ("full", "no_connectivity", "uniform_prior", "joint_connectivity", "no_appearance", "no_objects",
             "objects_naive_bayes", "prior")
#: The paper's floor-6 result (Pronobis & Jensfelt 2012, Sec. VII-B).
PAPER_FLOOR6 = ("all rooms of part A classified correctly; all but one room of part B classified correctly "
                "(real robot, real sensors, floor 6 of COLD Stockholm)")


class ProtocolError(ValueError):
    """Bad protocol arguments (unknown building / sequence, bad option) -- the message names it."""


# ------------------------------------------------------------------------------------------ models
@dataclass
class ProtocolModels:
    """Knowledge and property models of one protocol: ``ontology`` (an
    :class:`~semgraph.ontology.Ontology`), ``laser_models`` ``{"shape": model, "size": model}``
    (fitted, scikit-learn protocol on laser features), ``info`` (how they were made, JSON-ready)."""

    ontology: Any
    laser_models: dict[str, Any]
    info: dict[str, Any] = field(default_factory=dict)
    #: learned P(doorway | scan) (:class:`~semgraph.properties.DoorwayModel`), the mapper's door detector
    doorway_model: Any = None
    #: the same ontology with the former joint-distribution connectivity (for the comparison ablation)
    joint_connectivity: Any = None


def default_train_floors(building: str) -> list[str]:
    """Training maps of ``building``: the paper's floors 4, 5, 7 for Stockholm, every ground-truth map otherwise."""
    from semgraph.datasets import cold

    b = cold._building(building)
    return list(TRAIN_FLOORS) if b == TRAIN_BUILDING else cold.list_groundtruth(b)


def _train_sequences(building: str, floors: Sequence[str]) -> list[str]:
    from semgraph.datasets import cold

    keys = {cold.groundtruth_key(building, f) for f in floors}
    seqs = [s for s in cold.list_sequences(building) if cold.groundtruth_key(building, s) in keys]
    if not seqs:
        raise ProtocolError(f"no COLD {building} sequences on floors {list(floors)}")
    return seqs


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
    size_classes: str = "paper",
    doorway_model: bool = True,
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
    ``doorway_model``: also fit the learned doorway classifier (:class:`~semgraph.properties.DoorwayModel`,
    on all places with the COLD ``DW`` label) that the mapper then uses as its door detector.  The
    connectivity pseudo-count is chosen by leave-one-floor-out over the training floors
    (:func:`~semgraph.ontology.learning.select_connectivity_alpha`).
    """
    from semgraph.ontology import load_ontology
    from semgraph.ontology.learning import (
        COLD_TO_OFFICE,
        annotated_maps_from_cold,
        learn_ontology,
        select_connectivity_alpha,
    )
    from semgraph.properties.laser_features import scan_features
    from semgraph.properties.room_geometry import cold_laser_samples
    from semgraph.properties.shape_size import ShapeModel, SizeModel

    if ontology_source not in ("learned", "office"):
        raise ProtocolError(f"ontology_source must be 'learned' or 'office', got {ontology_source!r}")
    if world not in WORLDS:
        raise ProtocolError(f"world must be one of {WORLDS}, got {world!r}")
    t0 = time.perf_counter()
    office = load_ontology("office")
    conn_info: dict[str, Any] = {}
    joint = None
    if ontology_source == "learned":
        maps = annotated_maps_from_cold(building, floors=list(floors))
        from semgraph.ontology.learning import UnmappedCategoryError, cold_category

        try:  # every COLD code of the training floors is mapped or documented as uncategorised
            for m in maps:
                for rid, r in m.rooms.items():
                    cold_category(r.category, f"COLD {building} {m.name} room {rid}")
        except UnmappedCategoryError as exc:
            raise ProtocolError(str(exc)) from None
        oname = "office_cold457" if (building, tuple(floors)) == (TRAIN_BUILDING, TRAIN_FLOORS) else \
            f"office_cold_{str(building).lower()}"
        if len(maps) >= 2:
            alpha, scores = select_connectivity_alpha(maps, COLD_TO_OFFICE, office.category_names)
            conn_info = {"model": "pmi", "alpha": alpha,
                         "selected_by": "leave-one-floor-out held-out log P(neighbour category)",
                         "heldout_loglik": {str(a): v for a, v in scores.items()}}
        else:
            alpha = 0.1
            conn_info = {"model": "pmi", "alpha": alpha, "selected_by": "default (one training map: no held-out floor)"}
        desc = (f"office ontology with connectivity, priors and shape/size/doorway tables learned on COLD "
                f"{building} {', '.join(floors)}")
        onto = learn_ontology(maps, category_map=COLD_TO_OFFICE, base=office, name=oname,
                              description=desc, connectivity_alpha=alpha)
        joint = learn_ontology(maps, category_map=COLD_TO_OFFICE, base=office, name=oname + "_joint",
                               description=desc + " (joint-distribution connectivity, alpha 1)",
                               connectivity_model="joint", connectivity_alpha=1.0)
        if world == "independent":
            from semgraph.ontology.learning import learn_appearance_objects

            rooms = training_world_rooms(building, floors, world_model, seed=seed)
            src = (f"world model {world_model} on COLD {building} {', '.join(floors)} "
                   f"(one draw per training room, seed {seed})")
            onto = learn_appearance_objects(onto, rooms, name=onto.name, source=src)
            joint = learn_appearance_objects(joint, rooms, name=joint.name, source=src)
    else:
        onto = office
    t_onto = time.perf_counter() - t0
    seqs = _train_sequences(building, floors)
    samples = cold_laser_samples(seqs, building=building, n_beams=n_beams, max_range=max_range,
                                 max_places_per_sequence=max_places_per_sequence, rng=seed, progress=progress)
    X = scan_features(samples.ranges, samples.angles, samples.max_range)
    mask = samples.has_room_label
    size_labels = samples.size
    size_info = {"rule": "paper", "description": "longest edge of the fitted rectangle: small < 3 m <= medium < 5 m <= large"}
    if size_classes not in ("paper", "learned"):
        raise ProtocolError(f"size_classes must be 'paper' or 'learned', got {size_classes!r}")
    if size_classes == "learned" and ontology_source == "learned":
        sc, areas = _learned_size_classes(building, floors)
        size_labels = np.array([sc.label(areas[(f, r)]) if lab else "" for f, r, lab in
                                zip(samples.floor, samples.room, samples.size)])
        onto = _with_size_table(onto, maps, sc)
        size_info = {"rule": "learned", "thresholds_m2": list(sc.thresholds), "description": sc.source}
    models: dict[str, Any] = {}
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        for prop, cls in (("shape", ShapeModel), ("size", SizeModel)):
            y = (size_labels if prop == "size" else samples.shape)[mask]
            models[prop] = cls(classifier=classifier, cv=3, random_state=seed).fit(X[mask], y, groups=samples.room[mask])
        door = None
        if doorway_model:
            from semgraph.properties.doorway import DoorwayModel

            door = DoorwayModel(classifier=classifier, cv=3, random_state=seed).fit(X, samples.doorway,
                                                                                    groups=samples.room)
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
        "max_places_per_sequence": max_places_per_sequence,
        "n_beams": n_beams,
        "max_range_m": max_range,
        "world": world,
        "world_model": world_model if world == "independent" else None,
        "size_classes": size_info,
        "seconds": {"ontology": t_onto, "total": time.perf_counter() - t0},
    }
    return ProtocolModels(onto, models, info, doorway_model=door, joint_connectivity=joint)


#: bump when what :func:`train_protocol_models` produces changes (old cache entries are then not used)
_MODELS_VERSION = 2


def _learned_size_classes(building: str, floors: Sequence[str]):
    """``(SizeClasses, {(map key, room id): area m²})`` from the training maps' room outlines."""
    from semgraph.datasets import cold
    from semgraph.properties.laser_size import SizeClasses

    areas = {}
    for f in floors:
        key = cold.groundtruth_key(building, f)
        for r in cold.load_groundtruth(building, key, load_image=False).rooms.values():
            areas[(key, r.id)] = r.area
    sc = SizeClasses.learn([a for (k, rid), a in areas.items() if rid.split("-")[1] not in ("DW", "UN")],
                           source=f"natural breaks of the room areas of COLD {building} {', '.join(floors)}")
    return sc, areas


def _with_size_table(onto, maps, sc, alpha: float = 1.0):
    """``onto`` with P(size | category) recounted from the annotated rooms with the classes ``sc``
    (``(count + alpha) / (n + 3 alpha)`` per category; default row from the pooled counts)."""
    import copy

    from semgraph.ontology.learning import cold_category
    from semgraph.ontology.schema import PropertySpec

    vals = list(onto.property_values("size"))
    counts: dict[str, np.ndarray] = {}
    for m in maps:
        for r in m.rooms.values():
            cat = cold_category(r.category)
            if cat is None or r.polygon is None or len(r.polygon) < 3:
                continue
            x, y = np.asarray(r.polygon, dtype=float).T
            area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
            counts.setdefault(cat, np.zeros(len(vals)))[vals.index(sc.label(area))] += 1

    def row(c):
        p = (c + alpha) / (c.sum() + alpha * len(vals))
        return {v: round(float(q), 6) for v, q in zip(vals, p)}

    out = copy.deepcopy(onto)
    pooled = sum(counts.values()) if counts else np.zeros(len(vals))
    out.properties["size"] = PropertySpec("size", vals, row(pooled), {c: row(v) for c, v in counts.items()},
                                          description=f"learned size classes (floor area < {sc.thresholds[0]:.1f} m² "
                                                      f"small, < {sc.thresholds[1]:.1f} m² medium, else large; "
                                                      f"{sc.source}); (count + {alpha:g}) / row total")
    out.clear_cache()
    return out.validate()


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
    from semgraph.config import PACKAGE_DIR, data_root

    root = data_root()
    keyed = {k: v for k, v in kwargs.items() if k != "progress"}
    if keyed.get("world", "independent") == "independent":  # the world model's content is part of the key
        from semgraph.simulation.world_model import load_world_model

        wm_path = Path(load_world_model(keyed.get("world_model", DEFAULT_WORLD_MODEL)).path)
        keyed["world_model_sha1"] = hashlib.sha1(wm_path.read_bytes()).hexdigest()
    keyed["__version__"] = _MODELS_VERSION
    key = hashlib.sha256(json.dumps({
        "args": sorted(keyed.items()),
        "code": _tree_digest(PACKAGE_DIR, ("*.py", "*.yaml")),
        "data": _tree_digest(root / "cold", ("*",)) if root is not None else None,
    }, default=str).encode()).hexdigest()[:16]
    folder = Path(cache) if cache is not None else _cache_dir()
    return folder / f"protocol_models_{key}.skops"


def save_protocol_models(models: ProtocolModels, path: str | Path) -> Path:
    """Write ``models`` as a skops file (ontology as its YAML data in JSON, estimators as arrays; atomic)."""
    from semgraph.ontology import ontology_to_dict
    from semgraph.properties.model_io import write_model_file

    payload = {"format": MODELS_FORMAT, "version": 1, "ontology_json": json.dumps(ontology_to_dict(models.ontology)),
               "laser_models": dict(models.laser_models), "info_json": json.dumps(models.info, default=str)}
    return write_model_file(payload, path)


def load_protocol_models(path: str | Path, *, trusted: Sequence[str] = (), allow_pickle: bool = False) -> ProtocolModels:
    """Read a file of :func:`save_protocol_models`; never runs code from the file (only trusted types are
    built, see :mod:`semgraph.properties.model_io`).  ``allow_pickle=True`` also reads a pickled
    :class:`ProtocolModels` -- only for a file you made yourself."""
    from semgraph.ontology import ontology_from_dict
    from semgraph.properties.model_io import ModelFileError, read_model_file

    obj = read_model_file(path, trusted=trusted, allow_pickle=allow_pickle)
    if allow_pickle and isinstance(obj, ProtocolModels):
        return obj
    if not isinstance(obj, dict) or obj.get("format") != MODELS_FORMAT or obj.get("version") != 1:
        raise ModelFileError(f"{path}: not a semgraph protocol-models file (format {MODELS_FORMAT!r} version 1)")
    onto = ontology_from_dict(json.loads(obj["ontology_json"]))
    return ProtocolModels(onto, dict(obj["laser_models"]), json.loads(obj["info_json"]))


def load_or_train_models(cache: str | Path | None = None, **kwargs) -> ProtocolModels:
    """:func:`train_protocol_models` with a file cache (``cache``: a folder; default ``$SEMGRAPH_CACHE`` or
    ``~/.cache/semgraph``) keyed by :func:`protocol_models_cache_path`.  Cache files are skops files read
    with a trusted-types list, so a crafted file there cannot run code; an unreadable entry is retrained."""
    from semgraph.properties.base import PropertyModelError

    path = protocol_models_cache_path(cache, **kwargs)
    if path.exists():
        try:
            return load_protocol_models(path)
        except (OSError, PropertyModelError, ValueError, KeyError):
            pass  # a truncated, foreign or untrusted cache entry: retrain below and replace it
    models = train_protocol_models(**kwargs)
    save_protocol_models(models, path)
    return models


def test_sequences(building: str = "Stockholm", *, floor: str | None = "floor6", limit_per_map: int | None = None) -> list[str]:
    """Test sequences: every ``floor`` sequence of Stockholm, or (Saarbrücken, ``floor=None``) every
    sequence, optionally at most ``limit_per_map`` per ground-truth map (first by name)."""
    from semgraph.datasets import cold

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


# ------------------------------------------------------------------------------------------ running
@dataclass
class SequenceRun:
    """A mapping run with what the protocol measured on the way: ``run`` (the
    :class:`~semgraph.experiments.MappingRun`), ``infer_seconds`` (wall time of every inference
    event), ``placeholder_probes`` (JSON-ready dicts, see the module docstring), ``seconds``."""

    run: Any
    building: str
    sequence: str
    infer_seconds: list[float] = field(default_factory=list)
    placeholder_probes: list[dict] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    #: the ontology with the former joint phi_rc, for the ``joint_connectivity`` ablation (None: the map's)
    joint_ontology: Any = None
    #: how the world's rooms got their appearance ("typical" / "sampled"), for the Bayes ceiling
    world_appearance: str = "typical"


WORLD_APPEARANCES = ("typical", "sampled")


def typical_appearances(world, ontology):
    """The world with every categorised room given its category's most probable appearance value (the
    paper's setting: the appearance classifier was trained on images labelled by room category), instead
    of a value drawn from the ontology's P(appearance | category) row."""
    import dataclasses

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
    from semgraph.datasets import cold
    from semgraph.ontology.learning import RoomObservation, cold_category
    from semgraph.simulation.world_model import load_world_model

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


def _robot(building: str, sequence: str, models: ProtocolModels, *, seed: int, max_steps: int | None,
           assertion_probability: float, appearance_rate: float | None, n_beams: int, max_range: float,
           world_appearance: str = "typical", world: str = "independent", world_model: str = DEFAULT_WORLD_MODEL):
    from semgraph.datasets import cold
    from semgraph.ontology.learning import COLD_TO_OFFICE
    from semgraph.simulation import (
        AssertionModel,
        RobotConfig,
        SimulatedRobot,
        world_from_cold,
    )

    known = cold.list_sequences(building)
    if sequence not in known:
        raise ProtocolError(f"unknown COLD sequence {sequence!r} of {building}; known: {', '.join(known)}")
    if world_appearance not in WORLD_APPEARANCES:
        raise ProtocolError(f"world_appearance must be one of {WORLD_APPEARANCES}, got {world_appearance!r}")
    if world not in WORLDS:
        raise ProtocolError(f"world must be one of {WORLDS}, got {world!r}")
    if world == "independent":
        from semgraph.simulation.world_model import load_world_model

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


def _probe_placeholder(mapper, robot, k_next: int, probe_distance: float, max_distance: float) -> dict | None:
    """Predict the category behind the frontier the robot crosses at step ``k_next`` (see module doc)."""
    from semgraph.simulation.geometry import between, compose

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
    pred = {c: v / total for c, v in raw.items()} if total > 0 else None
    return {"step": int(k_next), "true_room": rid, "true_category": robot.world.rooms[rid].category,
            "placeholder": best, "distance_m": best_d, "p_room": cmap.placeholder_room_probability(best),
            "categories": pred}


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
) -> SequenceRun:
    """Drive the simulated robot along COLD ``sequence`` through the mapper (with ``models``) and
    record inference times and placeholder probes (:func:`run_robot`).  ``assertion_probability``:
    chance of a (correct) human category assertion on entering a room.  ``world``: ``"independent"``
    (looks, objects, detector rates from the world model ``world_model``; the headline) or ``"matched"``
    (drawn from the ontology under test, an upper bound), where ``world_appearance`` is ``"typical"``
    (each room shows its category's most probable appearance, :func:`typical_appearances`) or
    ``"sampled"`` (drawn from the ontology's appearance row).  ``appearance_rate``: per-frame rate of the
    simulated appearance classifier (default: the world model's, or the paper's 0.849 -- a parameter)."""
    n_beams = int(n_beams or models.info.get("n_beams", 180))
    max_range = float(max_range or models.info.get("max_range_m", 10.0))
    t0 = time.perf_counter()
    robot = _robot(building, sequence, models, seed=seed, max_steps=max_steps, n_beams=n_beams, max_range=max_range,
                   assertion_probability=assertion_probability, appearance_rate=appearance_rate,
                   world_appearance=world_appearance, world=world, world_model=world_model)
    out = run_robot(robot, models, probe_placeholders=probe_placeholders, progress=progress,
                    label=(building, sequence))
    out.seconds["setup"] = time.perf_counter() - t0 - out.seconds["run"]
    # the ceiling's appearance term: an indicator in the matched "typical" world, P(value | category) elsewhere
    out.world_appearance = world_appearance if world == "matched" else "sampled"
    return out


def run_robot(robot, models: ProtocolModels, *, probe_placeholders: bool = True, probe_distance: float = 1.0,
              probe_max_distance: float = 3.0, progress: bool = False, label: tuple[str, str] = ("", "")) -> SequenceRun:
    """Run any :class:`~semgraph.simulation.SimulatedRobot` (COLD route or floor-plan tour) through
    the mapper with the protocol's ontology and laser models; see :func:`run_sequence`.  Lengths in metres."""
    from semgraph.experiments import MappingRun, world_bounds
    from semgraph.mapper import MapperConfig, SemanticMapper

    building, sequence = label
    x0, y0, _ = robot.true_poses[0]
    xmin, ymin, xmax, ymax = world_bounds(robot.world)
    r = max(abs(xmin - x0), abs(xmax - x0), abs(ymin - y0), abs(ymax - y0)) + 2.0
    # the room geometry (paper's size rule, soft) is off by default (docs/model_factors.md) and must stay
    # off when the size classes are learned
    cfg = MapperConfig(ontology=models.ontology, laser_models=dict(models.laser_models), grid_bounds=(-r, -r, r, r),
                       doorway_model=getattr(models, "doorway_model", None), room_geometry=False)
    mapper = SemanticMapper(cfg)
    out = SequenceRun(None, building, sequence, joint_ontology=getattr(models, "joint_connectivity", None))
    cmap = mapper.cmap
    inner = cmap.infer

    def timed_infer(*args, **kwargs):
        n = len(cmap.history)
        t = time.perf_counter()
        res = inner(*args, **kwargs)
        if len(cmap.history) > n:
            out.infer_seconds.append(time.perf_counter() - t)
        return res

    cmap.infer = timed_infer  # instance attribute: the mapper's calls go through the timer
    truth: dict[int, tuple] = {}
    visited: set[str] = set()
    n = 0
    stream = robot.run()
    if progress:
        from tqdm import tqdm

        stream = tqdm(stream, desc=f"{building} {sequence}", unit="msg", leave=False)
    t1 = time.perf_counter()
    t_probe = 0.0
    for msg in stream:
        mapper.process(msg)
        n += 1
        if msg.kind != "ground_truth":
            continue
        truth[msg.step] = (msg.room_id, msg.room_category)
        if msg.room_id is not None:
            visited.add(msg.room_id)
        k = msg.step + 1
        if probe_placeholders and k < robot.steps:
            rid = robot.room_ids[k]
            if rid is not None and rid not in visited and robot.world.rooms[rid].category is not None and mapper.cmap.rooms:
                tp = time.perf_counter()
                probe = _probe_placeholder(mapper, robot, k, probe_distance, probe_max_distance)
                t_probe += time.perf_counter() - tp
                if probe is not None:
                    out.placeholder_probes.append(probe)
            if rid is not None:
                visited.add(rid)
    mapper.finish()
    del cmap.infer  # back to the class method
    t_run = time.perf_counter() - t1
    out.run = MappingRun(mapper, robot.world, truth, {"mapping": t_run}, n)
    out.seconds = {"setup": 0.0, "run": t_run, "placeholder_probes": t_probe,
                   "inference_total": float(sum(out.infer_seconds))}
    return out


# ------------------------------------------------------------------------------------------ ablations
def rebuild_map(cmap, *, connectivity: bool = True, properties: Sequence[str] | None = None, objects: bool = True,
                assertions: bool = True, skip_objects_of: Sequence[str] = (), category_prior: str | None = None,
                ontology=None):
    """A fresh :class:`~semgraph.conceptual.ConceptualMap` over ``cmap``'s ontology with the same rooms,
    places and evidence, minus what is switched off: room connections (``connectivity=False``:
    independent rooms), place property observations not in ``properties`` (None: all), object
    observations (all, or those of the rooms in ``skip_objects_of``), human assertions.  ``category_prior``
    ("ontology" / "uniform", default: as ``cmap``) and ``ontology`` (same categories, e.g. another
    connectivity table) swap the room prior factor or the tables.  Not yet inferred."""
    from semgraph.conceptual import ConceptualMap

    new = ConceptualMap(ontology if ontology is not None else cmap.ontology, max_count=cmap.max_count,
                        change_threshold=cmap.change_threshold,
                        placeholder_space_scale=cmap.placeholder_space_scale, objects=list(cmap.objects),
                        bp_options=cmap.bp_options,
                        category_prior=category_prior or getattr(cmap, "category_prior", "ontology"))
    keep = None if properties is None else set(properties)
    for r, room in cmap.rooms.items():
        new.add_room(r, places=list(room.places))
        for prop, vec in room.geometry.items():
            if keep is None or prop in keep:
                new.set_room_geometry(r, prop, vec)
    for p, pl in cmap.places.items():
        if p not in new.places:
            new.add_place(p, pl.room)
        for prop, vec in pl.properties.items():
            if keep is None or prop in keep:
                new.set_place_property(p, prop, vec, force=True)
    if connectivity:
        for c in sorted(cmap.connections, key=sorted):
            new.connect_rooms(*sorted(c))
    if objects:
        skip = set(skip_objects_of)
        for (room, obj), ob in cmap.object_observations.items():
            if room not in skip:
                new.observe_objects(room, obj, ob.detected)
    if assertions:
        for a in cmap.assertions.values():
            if a.kind == "category":
                new.assert_category(a.room, a.value)
            elif a.kind == "object":
                new.assert_objects(a.room, a.target, a.value)
            else:
                new.assert_property(a.room, a.target, a.value)
    for ph in cmap.placeholders.values():
        new.set_placeholder(ph.id, ph.room, ph.doorway, ph.associated_space)
    return new


def naive_bayes_proba(cmap, rooms: Sequence[str], *, use_detector: bool = True) -> np.ndarray:
    """``(len(rooms), n_categories)`` posterior of the objects-only multivariate-Bernoulli naive Bayes
    (Hwang et al.) from the map's object observations: detected > 0 = present, 0 = searched and
    absent, unsearched = unknown (its factor left out).  Columns in ``cmap.categories`` order."""
    from semgraph.evaluation.naive_bayes import BernoulliRoomClassifier

    nb = BernoulliRoomClassifier.from_ontology(cmap.ontology, objects=list(cmap.objects), use_detector=use_detector)
    obs = [{o: cmap.object_observations[(r, o)].detected for o in cmap.objects if (r, o) in cmap.object_observations}
           for r in rooms]
    P = nb.predict_proba_objects(obs, missing="unknown")
    order = [list(nb.classes_).index(c) for c in cmap.categories]
    return P[:, order]


def _category_matrix(cmap, rooms: Sequence[str]) -> np.ndarray:
    cmap.infer()
    return np.array([cmap.category(r).probabilities for r in rooms], dtype=float).reshape(len(rooms), -1)


def ablation_probabilities(cmap, rooms: Sequence[str], joint_ontology=None) -> dict[str, np.ndarray]:
    """Category posteriors of every :data:`ABLATIONS` variant for ``rooms`` (same column order).
    ``joint_ontology``: the ontology with the former joint-distribution phi_rc (default: the map's own)."""
    props_no_app = [p for p in cmap.properties if p != "appearance"]
    out = {"full": _category_matrix(cmap, rooms),
           "no_connectivity": _category_matrix(rebuild_map(cmap, connectivity=False), rooms),
           "uniform_prior": _category_matrix(rebuild_map(cmap, category_prior="uniform"), rooms),
           "joint_connectivity": _category_matrix(rebuild_map(cmap, ontology=joint_ontology), rooms),
           "no_appearance": _category_matrix(rebuild_map(cmap, properties=props_no_app), rooms),
           "no_objects": _category_matrix(rebuild_map(cmap, objects=False), rooms),
           "objects_naive_bayes": naive_bayes_proba(cmap, rooms)}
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


# ------------------------------------------------------------------------------------------ scoring
def _ground_truth(run) -> dict[str, tuple[str | None, str | None]]:
    from semgraph.experiments import room_ground_truth

    return room_ground_truth(run)


def ceiling_posteriors(world, ontology, true_rooms: Sequence[str], *, appearance: str = "typical") -> np.ndarray:
    """``(n, n_categories)`` Bayes posteriors of the categories of ``true_rooms`` given everything the
    protocol's world generated for them, observed perfectly, under the ontology's model: the room's
    true object counts (Poisson rates), its appearance value (``"typical"`` world: the category's most
    probable value, i.e. an indicator; ``"sampled"``: P(value | category)) and its outline's shape /
    size (rectangle rules, the ontology's tables).  Its accuracy is the protocol's Bayes ceiling: no
    classifier of the simulated evidence can do better on average when the world is drawn from this
    model; with an independent world it is the ontology's own reference, not a bound."""
    from scipy.stats import poisson

    from semgraph.evaluation.metrics import bayes_posterior
    from semgraph.ontology.learning import shape_of, size_of

    cats = ontology.category_names
    prior = np.asarray(ontology.category_prior(), dtype=float)
    props = ontology.property_names
    objs = ontology.object_names
    rates = {o: np.asarray(ontology.object_rate(o), dtype=float) for o in objs}
    L = np.zeros((len(true_rooms), len(cats)))
    for i, tr in enumerate(true_rooms):
        room = world.rooms[tr]
        counts = world.object_counts(tr)
        for o in objs:
            L[i] += poisson.logpmf(int(counts.get(o, 0)), np.maximum(rates[o], 1e-12))
        if room.appearance is not None and "appearance" in props:
            table = np.asarray(ontology.property_table("appearance"), dtype=float)
            k = ontology.value_index("appearance", room.appearance)
            if appearance == "typical" and np.any(np.argmax(table, axis=1) == k):
                L[i] += np.where(np.argmax(table, axis=1) == k, 0.0, -np.inf)
            else:
                L[i] += np.log(np.maximum(table[:, k], 1e-300))
        for prop, rule in (("shape", shape_of), ("size", size_of)):
            if prop not in props:
                continue
            try:
                value = rule(room.polygon)
            except ValueError:
                continue
            table = np.asarray(ontology.property_table(prop), dtype=float)
            L[i] += np.log(np.maximum(table[:, ontology.value_index(prop, value)], 1e-300))
    return bayes_posterior(np.log(np.maximum(prior, 1e-300)), L)


def _room_level_scores(run, rows: list[dict], P_full: np.ndarray, rooms: Sequence[str], *,
                       appearance: str = "typical") -> dict:
    """Place-level accuracy, every visited true room (judged by the mapped room holding most of its
    places; not mapped = wrong), segmentation counts and the Bayes ceiling (module docstring, point 3)."""
    from semgraph.evaluation.metrics import segmentation_counts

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
    ceil = ceiling_posteriors(world, cmap.ontology, visited, appearance=appearance) if visited else np.zeros((0, len(cats)))
    vrows = []
    for i, tr in enumerate(visited):
        holders = [(cnt.get(tr, 0), r) for r, cnt in overlap.items() if cnt.get(tr, 0) > 0]
        r = max(holders, key=lambda t: (t[0], t[1]))[1] if holders else None
        cat = world.rooms[tr].category
        vrows.append({"true_room": tr, "true_category": cat, "mapped_room": r, "map": None if r is None else pred[r],
                      "correct": r is not None and pred[r] == cat,
                      "ceiling_map": cats[int(np.argmax(ceil[i]))], "ceiling_p_true": float(ceil[i, cats.index(cat)])})
    scored_true = {row["true_room"] for row in rows}
    ceil_mapped = ceiling_posteriors(world, cmap.ontology, sorted(scored_true), appearance=appearance) if scored_true else None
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


def score_sequence(srun: SequenceRun, *, object_holdout: bool = True) -> dict:
    """JSON-ready scores of one run (module docstring, points 3-7)."""
    import resource

    from semgraph.evaluation.metrics import accuracy_over_time

    run = srun.run
    cmap = run.cmap
    world = run.world
    gt = _ground_truth(run)
    rooms = [r for r, (_, c) in gt.items() if c is not None and c in cmap.categories]
    truth = {r: gt[r][1] for r in rooms}
    t0 = time.perf_counter()
    probs = ablation_probabilities(cmap, rooms, joint_ontology=getattr(srun, "joint_ontology", None))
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
    extra = _room_level_scores(run, rows, probs["full"], rooms, appearance=srun.world_appearance)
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
    from semgraph.experiments import write_figures

    out.mkdir(parents=True, exist_ok=True)
    truth = {room: cat for room, (_, cat) in _ground_truth(srun.run).items() if cat is not None}
    paths = write_figures(srun.run, truth, out)
    if not prefix:
        return paths
    renamed = []
    for p in paths:
        q = p.with_name(prefix + p.name)
        p.replace(q)
        renamed.append(q)
    return renamed


# ------------------------------------------------------------------------------------------ aggregation
def _part(sequence: str, building: str = "Stockholm") -> str:
    """Part of the floor a sequence covers: COLD Stockholm ``..._a1``/``_a2`` -> A, ``_b`` -> B, ``_c`` -> C;
    elsewhere the ground-truth map of the sequence (Saarbrücken ``seq3_cloudy1`` -> ``seq3``)."""
    if building != "Stockholm":
        return sequence.split("_")[0]
    tail = sequence.split("_")[-1]
    return tail[0].upper() if tail and tail[0].isalpha() else "?"


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _presence_scores(pairs: list[dict]) -> dict:
    from semgraph.evaluation.metrics import auroc

    if not pairs:
        return {"n": 0}
    y = np.array([p["present"] for p in pairs])
    out = {"n": len(pairs), "n_present": int(y.sum()),
           "auroc_map": _clean(auroc(y, [p["p_map"] for p in pairs], single_class="nan")),
           "auroc_prior": _clean(auroc(y, [p["p_prior"] for p in pairs], single_class="nan")),
           "brier_map": float(np.mean((np.array([p["p_map"] for p in pairs]) - y) ** 2)),
           "brier_prior": float(np.mean((np.array([p["p_prior"] for p in pairs]) - y) ** 2)),
           "per_object": {}}
    for o in sorted({p["object"] for p in pairs}):
        sel = [p for p in pairs if p["object"] == o]
        yo = np.array([p["present"] for p in sel])
        out["per_object"][o] = {"n": len(sel), "n_present": int(yo.sum()),
                                "auroc_map": _clean(auroc(yo, [p["p_map"] for p in sel], single_class="nan")),
                                "auroc_prior": _clean(auroc(yo, [p["p_prior"] for p in sel], single_class="nan"))}
    return out


def _placeholder_scores(probes: list[dict], classes: list[str], prior: np.ndarray) -> dict:
    scored = [p for p in probes if p.get("categories") and p["true_category"] in classes]
    out = {"probes": len(probes), "with_placeholder": len(scored)}
    if not scored:
        return out
    P = np.array([[p["categories"][c] for c in classes] for p in scored])
    y = np.array([classes.index(p["true_category"]) for p in scored])
    Q = np.tile(prior / prior.sum(), (len(scored), 1))
    onehot = np.eye(len(classes))[y]
    for name, M in (("map", P), ("prior", Q)):
        out[f"accuracy_{name}"] = float((M.argmax(axis=1) == y).mean())
        out[f"p_true_mean_{name}"] = float(M[np.arange(len(y)), y].mean())
        out[f"log_loss_{name}"] = float(-np.log(np.maximum(M[np.arange(len(y)), y], 1e-15)).mean())
        out[f"brier_{name}"] = float(((M - onehot) ** 2).sum(axis=1).mean())
    return out


def _resample_curve(acc: list, n_points: int = 11) -> list[float | None]:
    a = np.array([np.nan if v is None else v for v in acc], dtype=float)
    if a.size == 0:
        return [None] * n_points
    idx = np.clip(np.round(np.linspace(0, a.size - 1, n_points)).astype(int), 0, a.size - 1)
    return [_clean(float(v)) for v in a[idx]]


def _sequence_room_level(r: dict) -> dict:
    """Per-sequence place / visited-true-room / ceiling / segmentation figures (empty when absent)."""
    if "visited_true_rooms" not in r:
        return {}
    v = r["visited_true_rooms"]
    seg = r["segmentation"]
    return {"places_scored": r["places_scored"], "places_correct": r["places_correct"],
            "visited_true_rooms": len(v), "visited_true_rooms_correct": int(sum(t["correct"] for t in v)),
            "visited_ceiling_correct": int(sum(t["ceiling_map"] == t["true_category"] for t in v)),
            "mapped_rooms_ceiling_correct": r["mapped_rooms_ceiling_correct"],
            "mapped_per_true": _clean(seg["mapped_per_true"]), "over_segmented": seg["over_segmented"],
            "extra_pieces": seg["extra_pieces"], "under_segmented": seg["under_segmented"],
            "wrong_visited_true_rooms": [f"{t['true_room']} ({t['true_category']} -> {t['map']})" for t in v
                                         if not t["correct"]]}


def _pooled_room_level(results: Sequence[dict], per_seq: Sequence[dict]) -> dict:
    """Pooled figures of :func:`_sequence_room_level` and the per-true-room record over runs (the
    paper's way: is each room of a part right in each run?)."""
    sel = [p for p in per_seq if "visited_true_rooms" in p]
    if not sel:
        return {}

    def frac(a, b):
        na, nb = sum(p[a] for p in sel), sum(p[b] for p in sel)
        return na / nb if nb else None

    mapped = sum(r["segmentation"]["mapped_rooms"] for r in results if "segmentation" in r)
    true = sum(r["segmentation"]["true_rooms"] for r in results if "segmentation" in r)
    per_room: dict[str, dict[str, dict]] = {}
    for r in results:
        part = _part(r["sequence"], r.get("building", "Stockholm"))
        for t in r.get("visited_true_rooms", []):
            rec = per_room.setdefault(part, {}).setdefault(t["true_room"], {"category": t["true_category"],
                                                                          "runs": 0, "correct": 0, "ceiling_correct": 0})
            rec["runs"] += 1
            rec["correct"] += int(t["correct"])
            rec["ceiling_correct"] += int(t["ceiling_map"] == t["true_category"])
    parts = {}
    for part, rooms in sorted(per_room.items()):
        parts[part] = {"true_rooms": len(rooms),
                       "right_in_at_least_80pc_of_runs": int(sum(v["correct"] >= 0.8 * v["runs"] for v in rooms.values())),
                       "ceiling_right_in_at_least_80pc_of_runs": int(sum(v["ceiling_correct"] >= 0.8 * v["runs"]
                                                                         for v in rooms.values())),
                       "rooms": dict(sorted(rooms.items()))}
    return {"place_accuracy": frac("places_correct", "places_scored"),
            "visited_true_room_accuracy": frac("visited_true_rooms_correct", "visited_true_rooms"),
            "visited_true_rooms": int(sum(p["visited_true_rooms"] for p in sel)),
            "visited_ceiling_accuracy": frac("visited_ceiling_correct", "visited_true_rooms"),
            "mapped_room_ceiling_accuracy": frac("mapped_rooms_ceiling_correct", "rooms_scored"),
            "mapped_rooms_per_true_room": (mapped / true) if true else None,
            "over_segmented_true_rooms": int(sum(p["over_segmented"] for p in sel)),
            "under_segmented_mapped_rooms": int(sum(p["under_segmented"] for p in sel)),
            "per_true_room": parts}


def aggregate(results: Sequence[dict], *, prior: np.ndarray | None = None) -> dict:
    """Pool per-sequence :func:`score_sequence` results: per-variant metrics (H9's
    :func:`~semgraph.evaluation.metrics.summarize` over all scored rooms), per-sequence and per-part
    accuracy, true-room accuracy, accuracy over (normalised) time, object presence, placeholders, speed."""
    from semgraph.evaluation.metrics import summarize

    results = [r for r in results if r and r.get("rooms")]
    if not results:
        raise ProtocolError("no sequence produced a scored room")
    classes = results[0]["classes"]
    y = [row["true_category"] for r in results for row in r["rooms"]]
    variants = {}
    for v in ABLATIONS:
        if not all(v in row["proba"] for r in results for row in r["rooms"]):
            continue
        P = np.array([row["proba"][v] for r in results for row in r["rooms"]], dtype=float)
        P = P / P.sum(axis=1, keepdims=True)
        s = summarize(P, y, classes)
        s.pop("reliability", None)
        variants[v] = s
    per_seq = []
    for r in results:
        cor = [int(np.argmax(row["proba"]["full"]) == classes.index(row["true_category"])) for row in r["rooms"]]
        tr = r["true_rooms"]
        per_seq.append({"sequence": r["sequence"], "part": _part(r["sequence"], r.get("building", "Stockholm")), "rooms_scored": len(cor),
                        "accuracy": float(np.mean(cor)),
                        "true_rooms": len(tr), "true_rooms_correct": sum(t["map"] == t["true_category"] for t in tr),
                        "wrong_true_rooms": [f"{t['true_room']} ({t['true_category']} -> {t['map']})"
                                             for t in tr if t["map"] != t["true_category"]],
                        "rooms_mapped": r["map_summary"]["rooms"], "true_rooms_visited": r["true_rooms_visited"],
                        **{f"accuracy_{v}": float(np.mean([int(np.argmax(row["proba"][v]) == classes.index(row["true_category"]))
                                                             for row in r["rooms"] if v in row["proba"]] or [np.nan]))
                           for v in ABLATIONS if v != "full"},
                        **_sequence_room_level(r)})
    parts = {}
    for part in sorted({p["part"] for p in per_seq}):
        sel = [p for p in per_seq if p["part"] == part]
        parts[part] = {"sequences": len(sel), "mapped_room_accuracy": float(np.mean([p["accuracy"] for p in sel])),
                       "true_rooms_correct": int(sum(p["true_rooms_correct"] for p in sel)),
                       "true_rooms": int(sum(p["true_rooms"] for p in sel)),
                       "sequences_all_true_rooms_correct": int(sum(p["true_rooms_correct"] == p["true_rooms"] for p in sel))}
    curves = [_resample_curve(r["accuracy_over_events"]["accuracy"]) for r in results if r.get("accuracy_over_events")]
    curve_mean = []
    for j in range(11):
        vals = [c[j] for c in curves if c[j] is not None]
        curve_mean.append(float(np.mean(vals)) if vals else None)
    pairs = [p for r in results for p in r["object_presence"]]
    probes = [p for r in results for p in r["placeholder_probes"]]
    if prior is None:
        from semgraph.ontology import load_ontology

        prior = np.asarray(load_ontology("office").category_prior(), dtype=float)
    speeds = [r["speed"] for r in results]

    def mean_of(key):
        vals = [s[key] for s in speeds if s.get(key) is not None]
        return float(np.mean(vals)) if vals else None

    return {
        "classes": classes,
        "sequences": len(results),
        "rooms_scored": len(y),
        "room_level": _pooled_room_level(results, per_seq),
        "variants": variants,
        "per_sequence": per_seq,
        "parts": parts,
        "accuracy_over_time": {"fraction_of_events": np.linspace(0, 1, 11).round(2).tolist(), "mean_accuracy": curve_mean,
                               "n_sequences": len(curves)},
        "object_presence": _presence_scores(pairs),
        "placeholders": _placeholder_scores(probes, classes, np.asarray(prior, dtype=float)),
        "speed": {"inference_ms_mean": mean_of("inference_ms_mean"), "inference_ms_median": mean_of("inference_ms_median"),
                  "inference_ms_p95": mean_of("inference_ms_p95"),
                  "inference_ms_max": max((s["inference_ms_max"] or 0.0) for s in speeds),
                  "inference_events_mean": mean_of("inference_events"), "run_s_mean": mean_of("run_s"),
                  "steps_mean": mean_of("steps"), "peak_rss_mb_max": max(s["peak_rss_mb"] for s in speeds)},
    }


# ------------------------------------------------------------------------------------------ report
def _pct(v) -> str:
    return "–" if v is None else f"{100 * v:.1f} %"


def _num(v, fmt="{:.3f}") -> str:
    return "–" if v is None else fmt.format(v)


def report_markdown(report: Mapping[str, Any]) -> str:
    """Markdown tables of a :func:`aggregate`-style report with ``"tests"`` ``{name: aggregate}``."""
    lines = ["# Paper evaluation protocol (Pronobis & Jensfelt, ICRA 2012) on COLD", "",
             "SIMULATION: real COLD maps, room outlines and recorded routes; simulated odometry, laser, appearance "
             "classifier, objects and detections. " + report.get("command_note", ""), ""]
    worlds = report.get("worlds") or {}
    if worlds:
        head = [n for n, w in worlds.items() if w == "independent"]
        up = [n for n, w in worlds.items() if w == "matched"]
        lines += ["**Headline: the independent world** (" + ", ".join(head) + "): room looks, objects and detector "
                  "rates come from a world-model file that is not the ontology under test, and the ontology is learned "
                  "from the training floors only."
                  + (" **Upper bound, not a result:** " + ", ".join(up) + " -- the matched world, drawn from the "
                     "ontology under test itself (typical appearance per category, its object rates and detector "
                     "model), so it partly measures the ontology agreeing with itself." if up else ""), ""]
    inputs = report.get("inputs") or {}
    if inputs:
        lines += ["| input | real or simulated, and from what |", "|---|---|"]
        lines += [f"| {k} | {v} |" for k, v in inputs.items()]
        lines.append("")
    m = report.get("models", {})
    if m:
        lines += [f"Knowledge and models: ontology `{m.get('ontology')}` ({m.get('ontology_source')}: learned tables "
                  f"from COLD {m.get('building')} {', '.join(m.get('floors', []))} on top of `office`), laser shape/size "
                  f"`{m.get('classifier')}` models on {m.get('train_scans')} simulated scans of {m.get('train_sequences')} "
                  f"training sequences ({m.get('n_beams')} beams, {m.get('max_range_m')} m).", ""]
    lines.append(f"Paper (floor 6): {PAPER_FLOOR6}.")
    lines += ["", "How rooms are scored: a *mapped room* (the pipeline's own segmentation, so the corridor comes out in "
              "several pieces) gets the category of the true room most of its places lie in; *true rooms* are judged "
              "by the mapped room holding most of their places. Ablations re-infer the final map of each run with one "
              "component removed, so every variant is scored on the same rooms.", "",
              "Caveats: COLD has no object or appearance labels, so the independent world's looks and object "
              "counts are a hand-set world model (see its provenance), and the ontology learns them from that world's "
              "training floors; the laser models see simulated scans of the ground-truth maps; the room segmentation "
              "comes from the simulated run (doorway detection on the laser), not from the COLD annotation.", ""]
    for name, agg in report["tests"].items():
        kind = worlds.get(name)
        tag = {"independent": " -- independent world (headline)", "matched": " -- UPPER BOUND (world drawn from the ontology under test)"}.get(kind, "")
        lines += [f"## {name}{tag}", "", f"{agg['sequences']} sequences, {agg['rooms_scored']} scored mapped rooms.", ""]
        if "A" in agg["parts"] or "B" in agg["parts"]:
            bits = [f"part {p}: {s['true_rooms_correct']} / {s['true_rooms']} true rooms correct over {s['sequences']} "
                    f"sequences, every true room correct in {s['sequences_all_true_rooms_correct']} of them"
                    for p, s in agg["parts"].items()]
            lines += ["**Against the paper** (which classified every room of part A and all but one of part B): "
                      + "; ".join(bits) + ".", ""]
        rl = agg.get("room_level") or {}
        if rl:
            ceil_note = ("Bayes ceiling = accuracy of the Bayes classifier that sees everything the simulated world "
                         "generated for the room (its true object counts, its appearance value, its outline's "
                         "shape/size), perfectly, under the ontology's model: a true ceiling in the matched world "
                         "(drawn from that model); in the independent world the ontology's own reference")
            lines += ["### Room categories at the end of each run", "",
                      "| measure | value | Bayes ceiling |", "|---|---|---|",
                      f"| mapped rooms right | {_pct(agg['variants']['full']['accuracy'])} | {_pct(rl['mapped_room_ceiling_accuracy'])} |",
                      f"| places right (category of their mapped room) | {_pct(rl['place_accuracy'])} | – |",
                      f"| visited true rooms right ({rl['visited_true_rooms']}; judged by the mapped room holding most of "
                      f"their places, unmapped = wrong) | {_pct(rl['visited_true_room_accuracy'])} | {_pct(rl['visited_ceiling_accuracy'])} |",
                      f"| mapped rooms per true room | {_num(rl['mapped_rooms_per_true_room'], '{:.2f}')} | – |",
                      f"| true rooms split in several mapped rooms / mapped rooms merging true rooms | "
                      f"{rl['over_segmented_true_rooms']} / {rl['under_segmented_mapped_rooms']} | – |", "",
                      ceil_note + ".", ""]
            for part, pr in rl["per_true_room"].items():
                cells = "; ".join(f"{tr} ({v['category']}) {v['correct']}/{v['runs']}" for tr, v in pr["rooms"].items())
                lines += [f"**Per true room over runs, part {part}** ({pr['right_in_at_least_80pc_of_runs']} of "
                          f"{pr['true_rooms']} rooms right in at least 80 % of the runs; Bayes ceiling "
                          f"{pr['ceiling_right_in_at_least_80pc_of_runs']}): {cells}.", ""]
        lines += ["### Ablations (final maps; all variants on the same rooms)", "",
                  "| variant | accuracy | class-averaged rate | ECE | Brier | log loss |", "|---|---|---|---|---|---|"]
        for v, s in agg["variants"].items():
            lines.append(f"| {v} | {_pct(s['accuracy'])} | {_pct(s['class_averaged_rate'])} | {_num(s['ece'])} | "
                         f"{_num(s['brier'])} | {_num(s['log_loss'])} |")
        lines += ["", "### Per-class rates (full chain graph)", "", "| category | rate |", "|---|---|"]
        for c, r in agg["variants"]["full"]["per_class_rates"].items():
            if r is not None:
                lines.append(f"| {c} | {_pct(r)} |")
        lines += ["", "### Per sequence (full chain graph)", "",
                  "| sequence | part | mapped rooms scored | accuracy | visited true rooms right (ceiling) | wrong visited true rooms | "
                  "mapped per true room | over- / under-segmented | places right | no connectivity | objects NB |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for p in agg["per_sequence"]:
            if "visited_true_rooms" in p:
                vis = (f"{p['visited_true_rooms_correct']} / {p['visited_true_rooms']} ({p['visited_ceiling_correct']})",
                       "; ".join(p["wrong_visited_true_rooms"]) or "–", _num(p["mapped_per_true"], "{:.2f}"),
                       f"{p['over_segmented']} / {p['under_segmented']}",
                       _pct(p["places_correct"] / p["places_scored"] if p["places_scored"] else None))
            else:
                vis = (f"{p['true_rooms_correct']} / {p['true_rooms']}", "; ".join(p["wrong_true_rooms"]) or "–", "–", "–", "–")
            lines.append(f"| {p['sequence']} | {p['part']} | {p['rooms_scored']} | {_pct(p['accuracy'])} | " + " | ".join(vis)
                         + f" | {_pct(p.get('accuracy_no_connectivity'))} | {_pct(p.get('accuracy_objects_naive_bayes'))} |")
        lines += ["", "| part | sequences | mapped-room accuracy | true rooms correct | sequences with every true room correct |",
                  "|---|---|---|---|---|"]
        for part, s in agg["parts"].items():
            lines.append(f"| {part} | {s['sequences']} | {_pct(s['mapped_room_accuracy'])} | {s['true_rooms_correct']} / "
                         f"{s['true_rooms']} | {s['sequences_all_true_rooms_correct']} / {s['sequences']} |")
        t = agg["accuracy_over_time"]
        lines += ["", "### Accuracy over time (mean over sequences; x = fraction of the run's inference events)", "",
                  "| " + " | ".join(f"{x:.1f}" for x in t["fraction_of_events"]) + " |",
                  "|" + "---|" * len(t["fraction_of_events"]),
                  "| " + " | ".join(_pct(v) for v in t["mean_accuracy"]) + " |"]
        o = agg["object_presence"]
        if o.get("n"):
            lines += ["", "### Object presence (room's object observations held out)", "",
                      f"{o['n']} (room, object) pairs, {o['n_present']} present. AUROC chain graph {_num(o['auroc_map'])} vs "
                      f"prior only {_num(o['auroc_prior'])}; Brier {_num(o['brier_map'])} vs {_num(o['brier_prior'])}.", "",
                      "| object | pairs | present | AUROC map | AUROC prior |", "|---|---|---|---|---|"]
            for obj, s in o["per_object"].items():
                lines.append(f"| {obj} | {s['n']} | {s['n_present']} | {_num(s['auroc_map'])} | {_num(s['auroc_prior'])} |")
        ph = agg["placeholders"]
        lines += ["", "### Placeholder prediction (map truncated where the robot enters a new room)", ""]
        if ph.get("with_placeholder"):
            lines += [f"{ph['with_placeholder']} of {ph['probes']} frontier crossings had a placeholder within 3 m of the "
                      "robot's position 1 m later.", "",
                      "| predictor | top-1 accuracy | mean P(true) | log loss | Brier |", "|---|---|---|---|---|",
                      f"| chain graph | {_pct(ph['accuracy_map'])} | {_num(ph['p_true_mean_map'])} | {_num(ph['log_loss_map'])} | {_num(ph['brier_map'])} |",
                      f"| prior only | {_pct(ph['accuracy_prior'])} | {_num(ph['p_true_mean_prior'])} | {_num(ph['log_loss_prior'])} | {_num(ph['brier_prior'])} |"]
        else:
            lines.append(f"no frontier crossing had a placeholder nearby ({ph.get('probes', 0)} probes).")
        s = agg["speed"]
        lines += ["", "### Speed", "",
                  f"Mean per run: {_num(s['steps_mean'], '{:.0f}')} steps, {_num(s['inference_events_mean'], '{:.0f}')} "
                  f"inference events, {_num(s['run_s_mean'], '{:.1f}')} s for the whole run (simulation + mapping). "
                  f"Inference event: mean {_num(s['inference_ms_mean'], '{:.2f}')} ms, median "
                  f"{_num(s['inference_ms_median'], '{:.2f}')} ms, p95 {_num(s['inference_ms_p95'], '{:.2f}')} ms, max "
                  f"{_num(s['inference_ms_max'], '{:.1f}')} ms. Peak resident memory of a worker process "
                  f"{_num(s['peak_rss_mb_max'], '{:.0f}')} MB.", ""]
    hist = report.get("history") or []
    if hist:
        lines += ["## History (earlier figures of this file and why they changed)", ""]
        for i, h in enumerate(reversed(hist)):
            lines.append(f"* **Earlier run {len(hist) - i}** (`{h.get('command')}`) -- superseded because: "
                         f"{h.get('superseded_because')}")
            for name, row in (h.get("headline") or {}).items():
                bits = ", ".join(f"{k} {_pct(v) if isinstance(v, float) and k not in ('ece', 'mapped_rooms_per_true_room') else v}"
                                 for k, v in row.items())
                lines.append(f"  * {name}: {bits}")
        lines.append("")
    failed = report.get("failed_jobs") or []
    if failed:
        lines += ["## Failed jobs", ""] + [f"* {f['building']} {f['sequence']}: {f['error']}" for f in failed] + [""]
    t = report.get("timing_s")
    if t:
        env = report.get("environment", {})
        lines += [f"Timing: models {t['models']:.1f} s (cached after the first run), batch {t['batch']:.1f} s, total "
                  f"{t['total']:.1f} s with {env.get('workers')} worker(s); Python {env.get('python')}.", ""]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------ the whole evaluation
def _round_floats(obj, digits: int = 5):
    """``obj`` (JSON-ready) with every float rounded to ``digits`` decimals (keeps the files small)."""
    if isinstance(obj, float):
        return round(obj, digits) if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _round_floats(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_round_floats(v, digits) for v in obj]
    if isinstance(obj, np.generic):
        return _round_floats(obj.item(), digits)
    if isinstance(obj, np.ndarray):
        return _round_floats(obj.tolist(), digits)
    return obj


def _compact(result: dict) -> dict:
    """A per-sequence result for the JSON file: full-map probabilities only (4 decimals), no presence pairs."""
    out = {k: v for k, v in result.items() if k not in ("rooms", "object_presence")}
    out["rooms"] = [{**{k: v for k, v in row.items() if k != "proba"},
                     "proba_full": [round(float(x), 4) for x in row["proba"]["full"]]} for row in result["rooms"]]
    out["object_presence_pairs"] = len(result.get("object_presence", []))
    if "figures" in out:  # file names only: the folder moves with the results
        out["figures"] = [Path(f).name for f in out["figures"]]
    return out


def plot_summary(report: Mapping[str, Any], path: str | Path) -> Path:
    """PNG: accuracy over the run (mean over sequences) per test set, and the ablation accuracies."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    for name, agg in report["tests"].items():
        t = agg["accuracy_over_time"]
        y = [np.nan if v is None else v for v in t["mean_accuracy"]]
        a1.plot(t["fraction_of_events"], y, marker="o", label=f"{name} ({agg['sequences']} runs)")
    a1.set_xlabel("fraction of the run's inference events")
    a1.set_ylabel("room-category accuracy (mapped rooms)")
    a1.set_ylim(0, 1.05)
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8)
    a1.set_title("accuracy over time (full chain graph)")
    names = list(report["tests"])
    width = 0.8 / max(1, len(names))
    shown = [v for v in ABLATIONS if all(v in report["tests"][n]["variants"] for n in names)]
    x = np.arange(len(shown))
    for i, name in enumerate(names):
        acc = [report["tests"][name]["variants"][v]["accuracy"] for v in shown]
        a2.bar(x + i * width, acc, width, label=name)
    a2.set_xticks(x + width * (len(names) - 1) / 2)
    a2.set_xticklabels([v.replace("_", "\n") for v in shown], fontsize=8)
    a2.set_ylim(0, 1.0)
    a2.set_ylabel("accuracy (final maps)")
    a2.set_title("ablations")
    a2.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _default_suite_jobs(models, out: Path, stem: str, *, quick: bool, seed: int, max_steps: int | None,
                        sequences, saarbrucken_per_map: int, matched_world: bool, figures: bool, indep: dict) -> list[dict]:
    """Jobs of the paper's suite: Stockholm floor 6 and Saarbrücken (independent world) and floor 6 again in
    the matched world (see :func:`run_evaluation`)."""
    floor6 = list(sequences) if sequences else test_sequences("Stockholm", floor="floor6")
    if quick:
        floor6 = floor6[:1] if sequences else ["floor6_cloudy_a1"]
        max_steps = max_steps or 150
        saarbrucken_per_map = 0
        matched_world = False
    known = set(test_sequences("Stockholm", floor="floor6"))
    bad = [s for s in floor6 if s not in known]
    if bad:
        raise ProtocolError(f"not Stockholm floor-6 sequences: {bad}; known: {sorted(known)}")
    jobs = [{"building": "Stockholm", "sequence": s, "models": models, "seed": seed, "max_steps": max_steps,
             "test": "Stockholm floor 6", **indep} for s in floor6]
    fig_seq = "floor6_cloudy_a1" if "floor6_cloudy_a1" in floor6 else floor6[0]
    if figures:
        for j in jobs:
            if j["sequence"] == fig_seq:
                j["figures_dir"] = str(out)
                j["figure_prefix"] = f"{stem}_{fig_seq}_"
    if saarbrucken_per_map:
        jobs += [{"building": "Saarbrucken", "sequence": s, "models": models, "seed": seed, "max_steps": max_steps,
                  "test": "Saarbrücken (trained on Stockholm)", **indep}
                 for s in test_sequences("Saarbrucken", floor=None, limit_per_map=saarbrucken_per_map)]
    if matched_world:
        jobs += [{"building": "Stockholm", "sequence": s, "models": models, "seed": seed, "max_steps": max_steps,
                  "world": "matched", "world_appearance": "typical", "test": MATCHED_TEST} for s in floor6]
    return jobs


def run_evaluation(
    out: str | Path,
    *,
    quick: bool = False,
    workers: int = 2,
    ray_address: str | None = None,
    seed: int = 0,
    max_steps: int | None = None,
    sequences: Sequence[str] | None = None,
    saarbrucken_per_map: int = 2,
    matched_world: bool = True,
    world_model: str = DEFAULT_WORLD_MODEL,
    ontology_source: str = "learned",
    figures: bool = True,
    progress: bool = True,
    train_building: str = TRAIN_BUILDING,
    train_floors: Sequence[str] | None = None,
    test_buildings: Sequence[str] | None = None,
    per_map: int | None = 2,
    size_classes: str = "paper",
    history_note: str | None = None,
) -> tuple[dict, dict[str, Path | None]]:
    """The whole protocol: models, batch of test sequences (:func:`semgraph.evaluation.run_batch`),
    aggregation, ``paper_eval.json`` / ``paper_eval.md`` and PNGs in ``out`` (``paper_eval_quick.*``
    with ``quick``: one floor-6 sequence truncated to 150 steps, 8 training places per sequence, no
    Saarbrücken, no matched-world set).  Test sets, all but the last in the *independent* world (room
    looks, objects and detector rates from the world model ``world_model``, the headline): Stockholm
    floor 6, Saarbrücken (``saarbrucken_per_map`` sequences per map, 0 skips), and -- with
    ``matched_world`` -- Stockholm floor 6 in the *matched* world (drawn from the ontology under test:
    an upper bound, not a result).  ``train_building`` / ``train_floors`` / ``test_buildings`` choose
    another split (any COLD-layout building under the data root; training maps default to the paper's
    floors for Stockholm and all maps elsewhere; test sequences are every sequence of a test building
    not on a training map, at most ``per_map`` per map); the files are then ``eval_<train>_to_<test>.*``.
    The headline figures of the results file this run replaces are kept in its ``history`` with
    ``history_note`` (why they changed).
    Returns ``(report, {"json": .., "md": .., "summary_png": .., ...})``."""
    import platform
    import sys

    from semgraph.evaluation import run_batch

    from semgraph.datasets import cold

    t0 = time.perf_counter()
    out = Path(out)
    try:
        train_b = cold._building(train_building)
        test_bs = None if test_buildings is None else [cold._building(b) for b in test_buildings]
    except ValueError as exc:
        raise ProtocolError(str(exc)) from None
    floors = list(train_floors) if train_floors else default_train_floors(train_b)
    custom = test_bs is not None or train_b != TRAIN_BUILDING or train_floors is not None
    if custom and not test_bs:
        raise ProtocolError(f"training on {train_b} {floors}: name the test building(s) (--test BUILDING)")
    out.mkdir(parents=True, exist_ok=True)
    stem = "paper_eval_quick" if quick else "paper_eval"
    if custom:
        stem = (f"eval_{train_b}_to_{'_'.join(test_bs)}" + ("_quick" if quick else "")).lower()
    train_places = 8 if quick else 40
    models = load_or_train_models(building=train_b, floors=tuple(floors), ontology_source=ontology_source,
                                  max_places_per_sequence=train_places, world="independent", world_model=world_model,
                                  size_classes=size_classes, progress=progress)
    t_models = time.perf_counter() - t0
    indep = {"world": "independent", "world_model": world_model}
    if custom:
        if quick:
            max_steps = max_steps or 150
        train_keys = {cold.groundtruth_key(train_b, f) for f in floors}
        jobs = []
        for b in test_bs:
            seqs = test_sequences(b, floor=None, limit_per_map=None if quick else per_map)
            if b == train_b:
                seqs = [q for q in seqs if cold.groundtruth_key(b, q) not in train_keys]
            if sequences:
                seqs = [q for q in seqs if q in set(sequences)]
            if quick:
                seqs = seqs[:1]
            if not seqs:
                raise ProtocolError(f"no {b} test sequences left (training maps {sorted(train_keys)} excluded)")
            name = f"{b} (trained on {train_b} {', '.join(sorted(train_keys))})"
            jobs += [{"building": b, "sequence": q, "models": models, "seed": seed, "max_steps": max_steps,
                      "test": name, **indep} for q in seqs]
        if figures and jobs:
            jobs[0]["figures_dir"] = str(out)
            jobs[0]["figure_prefix"] = f"{stem}_{jobs[0]['sequence']}_"
        matched_world = False
    else:
        jobs = _default_suite_jobs(models, out, stem, quick=quick, seed=seed, max_steps=max_steps, sequences=sequences,
                                   saarbrucken_per_map=saarbrucken_per_map, matched_world=matched_world,
                                   figures=figures, indep=indep)
        if quick:
            max_steps = max_steps or 150
    t1 = time.perf_counter()
    results = run_batch(evaluate_sequence, jobs, workers=workers, ray_address=ray_address, progress=progress)
    t_batch = time.perf_counter() - t1
    failed = [{"sequence": r.job["sequence"], "building": r.job["building"], "error": r.error} for r in results if not r.ok]
    prior = np.asarray(models.ontology.category_prior(), dtype=float)
    tests: dict[str, dict] = {}
    per_test: dict[str, list[dict]] = {}
    for r in results:
        if r.ok:
            per_test.setdefault(r.job["test"], []).append(r.value)
    for name, vals in per_test.items():
        try:
            tests[name] = aggregate(vals, prior=prior)
        except ProtocolError as exc:
            failed.append({"sequence": name, "building": "", "error": str(exc)})
    if not tests:
        raise ProtocolError("every evaluation job failed: " + "; ".join(f"{f['sequence']}: {f['error']}" for f in failed))
    cmd = "semgraph eval" + (" --quick" if quick else "") + f" --workers {workers}" + (f" --ray {ray_address}" if ray_address else "")
    if custom:
        cmd += f" --train {train_b}" + (f" --train-floors {' '.join(train_floors)}" if train_floors else "") + \
            f" --test {' '.join(test_bs)}"
    report = {
        "command": cmd,
        "command_note": f"Generated by `{cmd}` (equivalently `python benchmarks/paper_eval.py`).",
        "quick": quick,
        "seed": seed,
        "max_steps": max_steps,
        "paper_floor6": PAPER_FLOOR6,
        "inputs": input_provenance(world_model),
        "worlds": {name: ("matched" if name == MATCHED_TEST else "independent") for name in tests},
        "models": models.info,
        "tests": tests,
        "failed_jobs": failed,
        "sequences": {f"{r.job['test']} / {r.job['sequence']}": _compact(r.value) for r in results if r.ok},
        "timing_s": {"models": t_models, "batch": t_batch, "total": time.perf_counter() - t0,
                     "per_job": {f"{r.job['test']} / {r.job['sequence']}": r.duration_s for r in results}},
        "environment": {"python": sys.version.split()[0], "platform": platform.platform(), "workers": workers,
                        "ray": ray_address},
    }
    paths: dict[str, Path | None] = {"json": out / f"{stem}.json", "md": out / f"{stem}.md"}
    report["history"] = _history(paths["json"], history_note)
    if figures:
        paths["summary_png"] = plot_summary(report, out / f"{stem}_summary.png")
        for r in results:
            if r.ok and r.value.get("figures"):
                for i, f in enumerate(r.value["figures"]):
                    paths[f"run_png_{i}"] = Path(f)
    md = report_markdown(report)
    atomic_write_text(paths["json"], json.dumps(_round_floats(report), indent=1))
    atomic_write_text(paths["md"], md)
    return report, paths


def _headline(report: Mapping[str, Any]) -> dict:
    """The headline figures of a results file (per test set), for the history."""
    out = {}
    for name, agg in (report.get("tests") or {}).items():
        v = agg.get("variants", {})
        row = {k: v[k]["accuracy"] for k in ("full", "no_connectivity") if k in v}
        if "full" in v:
            row["ece"] = v["full"].get("ece")
        rl = agg.get("room_level") or {}
        for k in ("visited_true_room_accuracy", "visited_ceiling_accuracy", "mapped_rooms_per_true_room", "place_accuracy"):
            if rl.get(k) is not None:
                row[k] = rl[k]
        parts = agg.get("parts", {})
        for part, ps in parts.items():
            row[f"part_{part}_true_rooms_correct"] = f"{ps['true_rooms_correct']} / {ps['true_rooms']}"
        out[name] = row
    return out


def _history(previous_json: Path, note: str | None) -> list[dict]:
    """History of a results file: the previous file's own history plus its headline figures, with
    ``note`` saying why they were superseded.  An unreadable previous file is skipped."""
    try:
        prev = json.loads(previous_json.read_text())
    except (OSError, ValueError):
        return []
    if not isinstance(prev, dict) or "tests" not in prev:
        return []
    hist = [h for h in prev.get("history", []) if isinstance(h, dict)]
    hist.append({"command": prev.get("command"), "headline": _round_floats(_headline(prev)),
                 "superseded_because": note or "re-run (no reason given)"})
    return hist
