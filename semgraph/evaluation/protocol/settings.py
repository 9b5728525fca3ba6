"""Settings of the protocol: training split, simulated worlds, ablation names, the paper's result,
and what in an evaluation is real and what is simulated (:func:`input_provenance`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from semgraph.simulation.world_model import load_world_model

TRAIN_BUILDING = "Stockholm"


TRAIN_FLOORS = ("floor4", "floor5", "floor7")


#: Simulated worlds: ``independent`` -- room looks, objects and detector rates from a world-model file
#: (:mod:`semgraph.simulation.world_model`), the headline; ``matched`` -- drawn from the ontology under
#: test (typical appearance per category, its Poisson object rates and detector model), an upper bound.
WORLDS = ("independent", "matched")


DEFAULT_WORLD_MODEL = "office_world"


#: Name of the matched-world test set in reports (an upper bound, never the headline).
MATCHED_TEST = "Stockholm floor 6, matched world (upper bound)"


#: The paper's appearance-classifier rate (Table II, CRFH + BOW-SURF): a simulation PARAMETER.
PAPER_APPEARANCE_RATE = 0.849


#: Map variants scored on the same final rooms (see the module docstring).
#: the model-error floors of the ``geometry_floor_*`` ablations (room shape / size factors mixed with
#: uniform, :func:`~semgraph.evaluation.protocol.ablations.floored_geometry`); not adopted by the held-out
#: rule (``benchmarks/results/heldout_floor_selection.md``, 2026-12-25), kept as reported ablations
GEOMETRY_FLOORS = (0.1, 0.25)
#: pseudo-room counts of the room category models (:class:`~semgraph.properties.room_extent.RoomCategoryModel`
#: ``shrinkage``: each category's mean pulled towards the pooled one), one model of each per training;
#: ablations ``room_category_k*`` (extent + pooled shape / size readings -> category, nothing else of the
#: laser), ``room_category_extent_and_places_k*`` (extent -> category, the place readings as usual) and
#: ``room_category_extent_only_k*`` (extent -> category, no shape / size readings at all)
CATEGORY_SHRINKAGES = (1.0, 4.0, 16.0)
#: the category models' scatter (``RoomCategoryModel.scatter_shrinkage``): None -- one pooled
#: within-category scatter; 1 -- each category's own, shrunk towards the pooled one by one pseudo-room
#: (leave-one-floor-out on the training rows of 2026-12-25 preferred it for the extent-only model,
#: 1.349 vs 1.556 nats at k = 4, and not with the readings, 2.089 vs 1.240; the held-out floors rejected
#: it in every variant, ``benchmarks/results/heldout_floor_selection.md``)
CATEGORY_SCATTERS = (None, 1.0)
#: ``(shrinkage, scatter, reading pooling)`` of every room category model the protocol learns (and scores
#: as ablations); the pooling (:func:`~semgraph.properties.room_extent.pooled_reading_features`) matters
#: only with readings, so the extent-only models exist for ``"product"`` only
CATEGORY_MODEL_VARIANTS = (*((k, sc, "product") for sc in CATEGORY_SCATTERS for k in CATEGORY_SHRINKAGES),
                           *((k, None, "mean") for k in CATEGORY_SHRINKAGES))


def _suffix(scatter: float | None, pooling: str = "product") -> str:
    return ("" if scatter is None else f"_s{scatter:g}") + ("" if pooling == "product" else f"_{pooling}")


def category_model_name(shrinkage: float, *, readings: bool, scatter: float | None = None,
                        pooling: str = "product") -> str:
    """Key of a room category model in ``ProtocolModels.room_category_models``, e.g. ``"category_k4"``
    (extent and readings), ``"category_extent_k4"`` (extent only), ``"category_extent_k4_s1"`` (extent only,
    per-category scatter with ``scatter_shrinkage`` 1), ``"category_k4_mean"`` (readings pooled by their
    geometric mean)."""
    return f"category{'' if readings else '_extent'}_k{shrinkage:g}{_suffix(scatter, pooling if readings else 'product')}"


def category_ablation_name(shrinkage: float, *, readings: bool, scatter: float | None = None,
                           pooling: str = "product") -> str:
    """The ablation scoring that model: ``room_category_k4`` / ``room_category_extent_and_places_k4`` (``_s1``...)."""
    return (f"room_category{'' if readings else '_extent_and_places'}_k{shrinkage:g}"
            f"{_suffix(scatter, pooling if readings else 'product')}")


def category_extent_only_ablation_name(shrinkage: float, scatter: float | None = None) -> str:
    """The ablation scoring the extent-only model without any shape / size reading: ``room_category_extent_only_k4``."""
    return f"room_category_extent_only_k{shrinkage:g}{_suffix(scatter)}"


#: extra shape / size training scans of :func:`~semgraph.evaluation.protocol.models.train_protocol_models`:
#: ``"auto"`` (the default since 2026-12-25: the OFFICE floor plans of the data root when it has them, chosen by
#: the held-out folds, ``benchmarks/results/heldout_laser_floorplans_office.md``), a floor-plan building type,
#: or ``"none"`` (COLD scans only, the rule before)
LASER_FLOORPLANS = ("auto", "OFFICE", "SCHOOL", "none")


def laser_floorplans_option(value) -> str:
    """The one spelling of a ``laser_floorplans`` value, as on the command line: ``auto`` / ``none`` (also for
    None) in lower case, a building type in upper case; raises :class:`ProtocolError` for anything else.

    >>> laser_floorplans_option("office"), laser_floorplans_option(None), laser_floorplans_option("AUTO")
    ('OFFICE', 'none', 'auto')
    """
    v = "none" if value is None else str(value)
    v = v.lower() if v.lower() in ("auto", "none") else v.upper()
    if v not in LASER_FLOORPLANS:
        raise ProtocolError(f"laser_floorplans must be one of {LASER_FLOORPLANS} (or None), got {value!r}")
    return v

#: how :func:`~semgraph.evaluation.protocol.models.train_protocol_models` chooses the connectivity
#: pseudo-count: on other buildings (the OFFICE floor plans; the default since 2026-12-25) or by
#: leave-one-floor-out on the training floors
CONNECTIVITY_ALPHA_BY = ("other-buildings", "training-floors")
#: the connectivity rules scored as ablations ``connectivity_<name>``: (rooms without a category, alpha
#: chosen by); ``former`` is the rule before 2026-12-25
CONNECTIVITY_VARIANTS = {"former": ("drop", "training-floors"), "alpha_floors": ("pass-through", "training-floors"),
                         "alpha_buildings": ("pass-through", "other-buildings")}

ABLATIONS = ("full", "no_connectivity", "with_connectivity", "uniform_prior", "joint_connectivity",
             *(f"connectivity_{k}" for k in CONNECTIVITY_VARIANTS), "no_appearance", "no_objects",
             "evidence_per_place", "evidence_per_room", "evidence_per_room_no_connectivity",
             "no_room_extent", "room_extent_only", "room_extent_and_places", "fused_geometry",
             *(category_ablation_name(k, readings=True, scatter=sc, pooling=pool) for k, sc, pool in CATEGORY_MODEL_VARIANTS),
             *(category_ablation_name(k, readings=False, scatter=sc) for k, sc, pool in CATEGORY_MODEL_VARIANTS
               if pool == "product"),
             *(category_extent_only_ablation_name(k, sc) for k, sc, pool in CATEGORY_MODEL_VARIANTS if pool == "product"),
             "base_detector",
             *(f"geometry_floor_{eps:g}" for eps in GEOMETRY_FLOORS), "objects_naive_bayes", "prior")

#: Where the mapper's room shape / size evidence comes from in the protocol: ``"extent_and_places"``
#: (the room-extent factor next to the places' readings) or ``"fused"`` (one factor per room from the
#: extent and the pooled readings, which then do not enter the map on their own).  Chosen by pooled log
#: loss on held-out training floors (``benchmarks/heldout_floor_selection.py``, 2026-12-24, 106 mapped
#: rooms: fused 0.674 nats / ECE 0.153 / accuracy 77.4 %, extent and places 0.698 / 0.164 / 80.2 %;
#: the ablations ``room_extent_and_places`` / ``fused_geometry`` score both on every map).
#: ``"room_category"``: one factor per room on its *category* from the extent and the pooled readings
#: (:class:`~semgraph.properties.room_extent.RoomCategoryModel`; no shape / size factors at all);
#: ``"room_category_extent_and_places"``: one factor per room on its category from the extent, the places'
#: shape / size readings as usual (no room-level shape / size factors).
ROOM_GEOMETRY_SOURCES = ("extent_and_places", "fused", "room_category", "room_category_extent_and_places")
#: Since 2026-12-25 the default is ``"room_category"`` with shrinkage 4: held-out training floors, 102 mapped
#: rooms, pooled log loss 0.562 nats / ECE 0.110 / accuracy 78.4 % against 0.604 / 0.127 / 80.4 % for the
#: fused maps; shrinkage 1 / 16: 0.723 / 0.702 (``benchmarks/results/heldout_floor_selection.md``).
#: Models without what the default needs fall back along :data:`ROOM_GEOMETRY_FALLBACK`.
DEFAULT_CATEGORY_SHRINKAGE = 4.0
#: the default source first, then its fallbacks in order for models that lack its room models (e.g. one
#: training floor: no cross-fitted readings); the last needs only the plain room-extent models
ROOM_GEOMETRY_FALLBACK = ("room_category", "fused", "extent_and_places")
DEFAULT_ROOM_GEOMETRY = ROOM_GEOMETRY_FALLBACK[0]


def room_geometry_source(models, requested: str | None = None) -> str:
    """The room-level shape / size source a run with ``models`` uses: ``requested`` (checked against
    :data:`ROOM_GEOMETRY_SOURCES`; ``"fused"`` needs fused models, ``"room_category*"`` their room category
    model), or for None the default :data:`DEFAULT_ROOM_GEOMETRY` when the models have what it needs, else
    the first of :data:`ROOM_GEOMETRY_FALLBACK` after it that they have (``"extent_and_places"`` always)."""
    has_fused = bool(getattr(models, "fused_geometry_models", None))
    source = requested if requested is not None else next(
        s for s in ROOM_GEOMETRY_FALLBACK if (s != "fused" or has_fused)
        and (not s.startswith("room_category") or source_category_model(models, s) is not None))
    if source not in ROOM_GEOMETRY_SOURCES:
        raise ProtocolError(f"room_geometry must be one of {ROOM_GEOMETRY_SOURCES}, got {source!r}")
    if source == "fused" and not has_fused:
        raise ProtocolError("room_geometry='fused' needs fused room-geometry models (trained with >= 2 training floors)")
    if source.startswith("room_category") and source_category_model(models, source) is None:
        raise ProtocolError(f"room_geometry={source!r} needs a room category model"
                            + (" with readings (trained with >= 2 training floors)" if source == "room_category" else ""))
    return source


def source_category_model(models, source: str):
    """The room category model a ``room_category*`` source uses (None: the models lack it, or another source)."""
    if not source.startswith("room_category"):
        return None
    name = category_model_name(DEFAULT_CATEGORY_SHRINKAGE, readings=source == "room_category")
    return (getattr(models, "room_category_models", None) or {}).get(name)


#: The paper's floor-6 result (Pronobis & Jensfelt 2012, Sec. VII-B).
PAPER_FLOOR6 = ("all rooms of part A classified correctly; all but one room of part B classified correctly "
                "(real robot, real sensors, floor 6 of COLD Stockholm)")


WORLD_APPEARANCES = ("typical", "sampled")


class ProtocolError(ValueError):
    """Bad protocol arguments (unknown building / sequence, bad option) -- the message names it."""


def input_provenance(world_model: str = DEFAULT_WORLD_MODEL) -> dict[str, str]:
    """Per input of the evaluation: what is real and what is simulated, and from what (for results files)."""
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
    #: ``{name: ontology}``: the same ontology with the other connectivity rules of
    #: :data:`~semgraph.evaluation.protocol.models.CONNECTIVITY_VARIANTS` (for the ``connectivity_<name>`` ablations)
    connectivity_variants: dict[str, Any] = field(default_factory=dict)
    #: ``{"shape": model, "size": model}`` of :class:`~semgraph.properties.room_extent.RoomExtentModel`
    #: (learned on the training floors' mapped rooms): one room-level shape / size factor per room
    room_extent_models: dict[str, Any] = field(default_factory=dict)
    #: the same with the room's pooled place readings as further input (``RoomExtentModel(reading_values=...)``,
    #: learned on cross-fitted runs of the training floors): one factor per room that replaces the readings
    fused_geometry_models: dict[str, Any] = field(default_factory=dict)
    #: ``{name: model}`` of :class:`~semgraph.properties.room_extent.RoomCategoryModel`, named by
    #: :func:`category_model_name` (one per variant in :data:`CATEGORY_MODEL_VARIANTS`, with and without the
    #: pooled shape / size readings; learned on the training floors' mapped rooms with their true categories,
    #: from cross-fitted runs): ONE factor per room on its category (the ``room_category*`` sources / ablations)
    room_category_models: dict[str, Any] = field(default_factory=dict)
