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
   (:func:`~semgraph.datasets.cold_laser.cold_laser_samples`) with the robot's laser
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
   rooms), ``no_appearance`` (appearance observations dropped), ``no_objects``, the two links of the
   place readings (``evidence_per_place``: each place the category's child, the paper's model;
   ``evidence_per_room``: readings of the room's one property value; one of them is the map's own)
   and ``evidence_per_room_no_connectivity``, shape / size from the places' laser readings only
   (``no_room_extent``), from the room-extent factors only (``room_extent_only``) or from both
   (``room_extent_and_places``; one of them is the map's own) -- plus ``objects_naive_bayes``: the multivariate-Bernoulli naive Bayes of Hwang et al.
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
   will be 1 m later; ``ConceptualMap.placeholder_next_room`` (the category of the first new room
   behind it) is scored against the true category, next to the prior-only baseline (the ontology's
   category prior) and the former score (the normalised ``placeholder_categories``, a category found
   in either hypothesised room).
7. **Speed**: wall time of every inference event, of the whole run, and the peak resident memory of
   the process (``resource.getrusage``; in worker processes it includes earlier jobs of that worker).

:func:`evaluate_sequence` takes one picklable job dict and returns a JSON-ready dict, so that
:func:`semgraph.evaluation.run_batch` can spread sequences over worker processes or a Ray cluster.

Modules, one concern each: :mod:`~.settings` (constants, provenance), :mod:`~.worlds` (train/test
sequences, the simulated world and robot of a sequence), :mod:`~.models` (training and the model
cache), :mod:`~.running` (test runs and placeholder probes), :mod:`~.ablations`, :mod:`~.scoring`,
:mod:`~.aggregation`, :mod:`~.report` (markdown, JSON, history) and :mod:`~.suite` (the whole
evaluation).  The run loop itself is :func:`semgraph.evaluation.runs.run_mapper`, shared with
``semgraph demo`` and ``semgraph run``.
"""

from __future__ import annotations

from semgraph.evaluation.protocol.ablations import (
    ablation_probabilities,
    naive_bayes_proba,
    object_presence_holdout,
    rebuild_map,
)
from semgraph.evaluation.protocol.aggregation import aggregate
from semgraph.evaluation.protocol.models import (
    ProtocolModels,
    load_or_train_models,
    load_protocol_models,
    protocol_models_cache_path,
    save_protocol_models,
    train_protocol_models,
)
from semgraph.evaluation.protocol.report import report_markdown
from semgraph.evaluation.protocol.running import SequenceRun, run_robot, run_sequence
from semgraph.evaluation.protocol.scoring import (
    ceiling_posteriors,
    evaluate_sequence,
    score_sequence,
    write_run_figures,
)
from semgraph.evaluation.protocol.settings import (
    ABLATIONS,
    CATEGORY_MODEL_VARIANTS,
    CATEGORY_SHRINKAGES,
    CONNECTIVITY_ALPHA_BY,
    CONNECTIVITY_VARIANTS,
    DEFAULT_WORLD_MODEL,
    LASER_FLOORPLANS,
    MATCHED_TEST,
    PAPER_APPEARANCE_RATE,
    PAPER_FLOOR6,
    TRAIN_BUILDING,
    TRAIN_FLOORS,
    WORLD_APPEARANCES,
    WORLDS,
    ProtocolError,
    category_ablation_name,
    category_extent_only_ablation_name,
    category_model_name,
    input_provenance,
)
from semgraph.evaluation.protocol.suite import run_evaluation
from semgraph.evaluation.protocol.worlds import (
    default_train_floors,
    protocol_robot,
    select_test_sequences,
    training_world_rooms,
    typical_appearances,
)

__all__ = [
    "ABLATIONS", "CATEGORY_MODEL_VARIANTS", "CONNECTIVITY_ALPHA_BY", "CONNECTIVITY_VARIANTS", "LASER_FLOORPLANS", "CATEGORY_SHRINKAGES", "DEFAULT_WORLD_MODEL", "MATCHED_TEST", "PAPER_APPEARANCE_RATE", "PAPER_FLOOR6", "TRAIN_BUILDING",
    "TRAIN_FLOORS", "WORLDS", "WORLD_APPEARANCES", "ProtocolError", "ProtocolModels", "SequenceRun",
    "ablation_probabilities", "aggregate", "category_ablation_name", "category_extent_only_ablation_name", "category_model_name", "ceiling_posteriors", "default_train_floors", "evaluate_sequence",
    "input_provenance", "load_or_train_models", "load_protocol_models", "naive_bayes_proba",
    "object_presence_holdout", "protocol_models_cache_path", "protocol_robot", "rebuild_map", "report_markdown",
    "run_evaluation", "run_robot", "run_sequence", "save_protocol_models", "score_sequence",
    "select_test_sequences", "train_protocol_models", "training_world_rooms", "typical_appearances",
    "write_run_figures",
]
