"""The semantic-mapping pipeline: one object that consumes a timestamped message stream and keeps
every layer up to date.

``SemanticMapper.process(message)`` takes the messages of :mod:`semgraph.messages`
(real data converted to them works the same way):

* :class:`Odometry` -> a new pose-graph key with a ``BetweenFactorPose2`` (GTSAM, iSAM2 updates);
* :class:`LaserScan` -> registered against the recent local map and checked for loop closures
  (:class:`~semgraph.slam.scan_slam.ScanSLAM`: scan-matching and robust loop-closure factors, iSAM2
  after every scan, every pose re-read after a closure so places / doorways / placeholders anchored
  to pose keys move with them); every keyframe scan is ray-cast into a submap (a local grid of
  ``grid_submap_keyframes`` consecutive keyframes, :mod:`semgraph.slam.submaps`); the occupancy grid is
  composed from the submaps at their anchors' optimised poses when it is read (after a loop closure
  only moved submaps are re-placed, bent ones re-ray-cast); the laser doorway
  detector's score; a place every ``place_spacing`` metres (anchored to the pose key); the laser
  property models (shape, size, ... -- any fitted :class:`~semgraph.properties.PropertyModel` whose
  input is the scan's geometric features), accumulated per place over viewpoints; room formation
  (places connected without crossing a doorway place) with stable room ids; placeholders on the
  frontier every ``placeholder_every`` scans (the set at once, their properties -- associated space,
  doorway probability, the costly part -- spread over the next scans, ``placeholder_budget`` per scan);
* :class:`AppearanceObservation` -> the appearance property of the current place (accumulated);
* :class:`ObjectDetections` -> object instances (temporal + spatial data association) counted per
  room; a room in which the detector ran ``searched_after`` times counts as searched;
* :class:`HumanAssertion` -> an assertion about the current room;
* :class:`GroundTruth` -> ignored (an evaluation side channel).

The conceptual map (:class:`~semgraph.conceptual.ConceptualMap`) is edited as rooms appear, merge
and split, and inference runs (warm-started) only after significant changes. The same object runs
live (call :meth:`process` per message) or offline over a log (:meth:`run`).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from semgraph.conceptual import ConceptualMap

PLACE_PREFIX = "p"
ROOM_PREFIX = "room"
PLACEHOLDER_PREFIX = "ph"


@dataclass
class MapperConfig:
    """Settings of :class:`SemanticMapper` (units: metres, radians, m^2)."""

    ontology: Any = "office"
    place_spacing: float = 1.0
    grid_resolution: float = 0.1
    grid_bounds: tuple[float, float, float, float] | None = None  # (xmin, ymin, xmax, ymax); default +-40 m
    #: keyframes per local grid (submap) of the occupancy grid (:mod:`semgraph.slam.submaps`)
    grid_submap_keyframes: int = 10
    #: submaps re-placed / re-ray-cast into the global grid per scan (newest first), so that the work
    #: after a loop closure or a long stretch without a grid read is spread over the scans; the
    #: placeholder refresh then reads the grid as composed so far.  0: the grid is composed in full
    #: when it is read (the former behaviour).  :attr:`SemanticMapper.grid` is always composed in full.
    grid_updates_per_scan: int = 1
    doorway_threshold: float = 0.5
    #: a scan's doorway score raises only the place the robot is at (False) or also every place within
    #: 0.5 m (True, the former behaviour, which grows doors into the rooms around them)
    doorway_spread: bool = False
    #: only door chains that separate two regions split rooms (the paper's rule); False: every
    #: doorway candidate cuts the place graph
    separating_doorways: bool = True
    change_threshold: float = 0.05
    placeholder_every: int = 50
    #: placeholders whose properties are (re)computed per scan after a periodic refresh, on the grid of
    #: that refresh (each costs a 360-beam virtual scan and a visibility cast); 0: all of them in the
    #: refresh's own scan (the former behaviour, a 0.3-0.7 s spike every ``placeholder_every`` scans).
    #: :meth:`SemanticMapper.finish` always computes every one on the final grid.
    placeholder_budget: int = 2
    #: in a scan whose front end searched for a loop closure (its costliest scans), the deferrable work
    #: -- a due placeholder refresh, queued placeholder evaluations, the grid's incremental composition --
    #: waits for the next scan, so the two costs do not add up in one scan (False: the former behaviour)
    defer_on_loop_search: bool = True
    searched_after: int = 5
    object_association: str = "full"
    object_room_radius: float = 3.0
    object_min_observations: int = 3  # instances seen fewer times are treated as false alarms
    infer_every: int = 1  # infer (if something changed) every n-th scan
    #: shape/size of each room measured on the laser map (rectangle fit, soft paper boundaries) as ONE
    #: soft factor per room; off by default: it is computed from the same scans as the per-place laser
    #: models, and on partly explored rooms it is the weaker source (docs/model_factors.md)
    room_geometry: bool = False
    room_geometry_confidence: float = 0.6
    #: fitted room-extent models ``{property: RoomExtentModel}`` (:mod:`semgraph.properties.room_extent`):
    #: each room's free space on the laser map (geodesically nearest to its places) gives ONE soft
    #: factor per room and property, replaced when re-measured (every placeholder refresh and at the end)
    room_extent_models: Mapping[str, Any] = field(default_factory=dict)
    #: a fitted :class:`~semgraph.properties.room_extent.RoomCategoryModel` (None: none): each room's
    #: extent and pooled place readings of the model's properties give ONE soft factor on the room's
    #: *category* (:meth:`ConceptualMap.set_room_category_evidence`), replaced when re-measured; the
    #: places' readings of those properties then enter the map only through it (docs/model_factors.md)
    room_category_model: Any = None
    #: whether the places' own laser readings of the properties the room-extent models measure also
    #: enter the map (True: both sources; False: the room extent replaces them; docs/model_factors.md).
    #: Both by default: on held-out training floors (``benchmarks/heldout_floor_selection.py``,
    #: 2026-12-24, 106 mapped rooms) log loss 0.712 nats with both, 0.729 places only, 0.769 room extent only
    place_geometry_readings: bool = True
    laser_models: Mapping[str, Any] = field(default_factory=dict)
    #: feed the laser models' outputs to the map as likelihoods (``predict_likelihood``: the posterior
    #: with the models' training state frequencies divided out, so the training prior is not applied
    #: again at every place); False: the posteriors as they are (the former behaviour)
    property_likelihoods: bool = True
    #: how the places' property readings are linked in the conceptual map
    #: (:attr:`semgraph.conceptual.ConceptualMap.place_evidence`): ``"room"`` (default: readings of the
    #: room's one property value, so a room's places count as one room-level observation) or ``"place"``
    #: (the paper's per-place links: N places, N independent draws; docs/model_factors.md)
    place_evidence: str = "room"
    #: whether connected rooms' categories are linked by the connectivity potential phi_rc
    #: (:attr:`semgraph.conceptual.ConceptualMap.connectivity_factors`; False: connections are topology
    #: only).  On by default again since the room category model (2026-12-25): on held-out training
    #: floors (Stockholm 4/5/7, ``benchmarks/heldout_floor_selection.py``, 102 mapped rooms) the maps with
    #: them have the lower pooled log loss (0.549 vs 0.562 nats; accuracy 80.4 vs 78.4 %, ECE 0.134 vs
    #: 0.110; better on floors 4 and 5, worse on 7).  Off from 2026-12-24 (room-extent factors: 0.689 vs
    #: 0.712 nats without them) to 2026-12-25; on before the room extent (0.674 vs 0.708)
    room_connectivity_factors: bool = True
    #: a fitted doorway classifier on scan features (e.g. :class:`semgraph.properties.DoorwayModel`)
    #: used instead of the hand-designed laser template of :func:`semgraph.topology.detect_doorway`
    doorway_model: Any = None
    appearance_map: Mapping[str, str] | None = None  # sensor class -> ontology appearance value
    #: after a loop closure, merge places that now lie within ``PlaceTracker.merge_radius`` of each
    #: other (False: keep them apart, the former behaviour)
    merge_places: bool = True
    #: pose-graph front end (scan matching, loop closures); ``ScanSLAMConfig(scan_matching=False)``
    #: is the odometry-only graph
    slam: Any = None


class SemanticMapper:
    """Runs the four layers over a message stream (see the module docstring)."""

    def __init__(self, config: MapperConfig | None = None, **overrides) -> None:
        from semgraph.properties import ObjectMapper, ViewpointAccumulator
        from semgraph.slam.occupancy_grid import OccupancyGrid
        from semgraph.slam.scan_slam import ScanSLAM, ScanSLAMConfig
        from semgraph.slam.scan_update import InverseSensorModel
        from semgraph.slam.submaps import SubmapGrid
        from semgraph.topology import PlaceTracker, RoomTracker

        cfg = config or MapperConfig()
        for k, v in overrides.items():
            if not hasattr(cfg, k):
                raise TypeError(f"unknown mapper setting {k!r}")
            setattr(cfg, k, v)
        self.config = cfg
        self.cmap = ConceptualMap(cfg.ontology, change_threshold=cfg.change_threshold,
                                  place_evidence=cfg.place_evidence, connectivity_factors=cfg.room_connectivity_factors)
        self._geometry_skipped: set[str] = set()  # properties the room-geometry rule cannot express
        self.ontology = self.cmap.ontology
        self.slam = ScanSLAM(cfg.slam if cfg.slam is not None else ScanSLAMConfig())
        self._dr = self.slam.poses  # current pose estimates: the same dict, refreshed in place from iSAM2
        xmin, ymin, xmax, ymax = cfg.grid_bounds or (-40.0, -40.0, 40.0, 40.0)
        self._submaps = SubmapGrid(OccupancyGrid.empty(xmax - xmin, ymax - ymin, cfg.grid_resolution, (xmin, ymin, 0.0)),
                                   keyframes_per_submap=cfg.grid_submap_keyframes)
        self.sensor_model = InverseSensorModel()
        self.tracker = PlaceTracker(spacing=cfg.place_spacing, door_threshold=cfg.doorway_threshold,
                                    spread_scores=cfg.doorway_spread)
        self.rooms = RoomTracker(threshold=cfg.doorway_threshold, separating=cfg.separating_doorways)
        self.objects = ObjectMapper(association=cfg.object_association)
        self.accumulators: dict[str, Any] = {}
        for prop in list(cfg.laser_models) + ["appearance"]:
            if prop in self.ontology.property_names:
                self.accumulators[prop] = ViewpointAccumulator(self.ontology.property_values(prop),
                                                               threshold=cfg.change_threshold)
        self.current_place: int | None = None
        self.scans = 0
        self._feats: tuple[int, Any] | None = None  # (scan index, features of that scan)
        self.messages = 0
        self.room_events: list = []
        self._detector_runs: dict[str, int] = {}
        self._searched: set[str] = set()
        self._object_counts: dict[tuple[str, str], int] = {}
        self._n_topology_changes = 0
        self.inference_events = 0
        self._merged_revision = 0
        #: placeholder properties still to compute: (view of the refresh, place positions, [(id, xy, digest)])
        self._placeholder_queue: tuple[Any, np.ndarray, list] | None = None
        self._refresh_due = False  # a periodic placeholder refresh is due (deferred by a loop-search scan)
        self.place_merges: list[tuple[int, int]] = []  # (kept, absorbed) place ids after loop closures

    # ------------------------------------------------------------------ helpers
    @property
    def pose_graph(self):
        """The GTSAM pose graph (:class:`~semgraph.slam.pose_graph.PoseGraph`) of the SLAM front end."""
        return self.slam.pose_graph

    @property
    def key(self) -> int:
        """Pose-graph key of the current pose."""
        return self.slam.key

    @property
    def grid(self):
        """The occupancy grid (:class:`~semgraph.slam.occupancy_grid.OccupancyGrid`, the same object
        updated in place), consistent with the optimised poses: composed from the keyframe submaps at
        their current poses (a submap whose keyframes moved by more than half a cell or 0.01 rad is
        re-placed or re-ray-cast, :meth:`SubmapGrid.compose <semgraph.slam.submaps.SubmapGrid.compose>`)."""
        return self._submaps.compose(self._dr)

    @property
    def poses(self) -> dict[int, np.ndarray]:
        return self._dr

    def pose(self) -> np.ndarray:
        return self._dr[self.key]

    @staticmethod
    def place_name(pid: int) -> str:
        return f"{PLACE_PREFIX}{pid}"

    @staticmethod
    def room_name(rid: int) -> str:
        return f"{ROOM_PREFIX}{rid}"

    def current_room(self) -> str | None:
        if self.current_place is None:
            return None
        rid = self.rooms.room_map.assignment().get(self.current_place)
        return None if rid is None else self.room_name(rid)

    # ------------------------------------------------------------------ dispatch
    def run(self, messages: Iterable, progress: bool = False) -> ConceptualMap:
        """Process a whole stream (offline); returns the conceptual map."""
        it = messages
        if progress:
            from tqdm import tqdm

            it = tqdm(messages, desc="mapping", unit="msg")
        for msg in it:
            self.process(msg)
        self.finish()
        return self.cmap

    def process(self, msg) -> None:
        kind = getattr(msg, "kind", None)
        handler = {
            "odometry": self._odometry,
            "laser_scan": self._laser,
            "appearance": self._appearance,
            "object_detections": self._objects,
            "human_assertion": self._assertion,
            "ground_truth": lambda m: None,
        }.get(kind)
        if handler is None:
            raise TypeError(f"SemanticMapper cannot process {type(msg).__name__} (kind {kind!r})")
        handler(msg)
        self.messages += 1
        # one (warm-started) inference per step at most, when a significant change happened
        if kind == "laser_scan" and self.cmap.needs_inference and self.scans % max(1, self.config.infer_every) == 0:
            if self.cmap.rooms:
                self.cmap.infer()
                self.inference_events += 1

    def finish(self) -> None:
        """Final placeholder refresh, pose-graph update and inference (end of a run)."""
        self._update_poses(force=True)
        self._refresh_placeholders()
        self.store_place_graph()
        if self.config.room_geometry:
            self._room_geometry()
        if self._measures_rooms():
            self._room_extents()
        if self.cmap.rooms:
            self.cmap.infer()

    # ------------------------------------------------------------------ SLAM
    def _odometry(self, msg) -> None:
        cov = np.asarray(msg.covariance, dtype=float)
        if cov.shape != (3, 3) or np.linalg.det(cov) <= 0:
            cov = np.diag([1e-4, 1e-4, 1e-4])
        self.slam.add_odometry(np.array([msg.dx, msg.dy, msg.dtheta]), cov)

    def _update_poses(self, force: bool = False) -> None:
        """iSAM2 update of the pose graph (the front end updates after every scan; ``force``: also
        when odometry arrived after the last scan) and every pose re-read."""
        if force:
            self.pose_graph.update(compute_error=False)
            self.slam.refresh()

    def _laser(self, msg) -> None:
        from dataclasses import replace

        ranges = np.asarray(msg.ranges, dtype=float)
        angles = np.asarray(msg.angles, dtype=float)
        self.slam.add_scan(ranges, angles, msg.max_range, msg.min_range)
        if self.config.merge_places and self.slam.revision != self._merged_revision:  # a closure moved the poses
            self._merged_revision = self.slam.revision
            self._merge_places()
        pose = self.pose()
        if self.slam.last_is_keyframe:  # into the current submap (the grid is composed when read)
            self._submaps.add_scan(self.key, pose, np.minimum(ranges, msg.max_range), angles,
                                   replace(self.sensor_model, max_range=msg.max_range))
        score = self._doorway_score(ranges, angles, msg.max_range)
        n_before = len(self.tracker.tmap.places())
        old_doorways = self.tracker.tmap.doorway_probabilities()
        pid = self.tracker.observe(self.key, self._dr, score)
        self.current_place = pid
        name = self.place_name(pid)
        if name not in self.cmap.places:
            self.cmap.add_place(name)
        new_doorways = self.tracker.tmap.doorway_probabilities()
        changed = len(self.tracker.tmap.places()) != n_before or any(
            (old_doorways.get(k, 0.0) >= self.config.doorway_threshold) != (v >= self.config.doorway_threshold)
            for k, v in new_doorways.items())
        if changed:
            self._update_rooms()
        # laser property models
        if self.config.laser_models:
            feats = self._scan_features(ranges, angles, msg.max_range)
            if feats is not None:
                for prop, model in self.config.laser_models.items():
                    if self.config.property_likelihoods and hasattr(model, "predict_likelihood"):
                        proba = np.asarray(model.predict_likelihood(feats))[0]
                    else:
                        proba = np.asarray(model.predict_proba(feats))[0]
                    dist = dict(zip([str(c) for c in model.classes_], proba))
                    self._accumulate(prop, pid, dist, pose[2], publish=self._publishes(prop))
        self.scans += 1
        if self.config.placeholder_every and self.scans % self.config.placeholder_every == 0:
            self._refresh_due = True
        if self.config.defer_on_loop_search and self.slam.last_loop_search:
            return  # deferrable work waits for the next scan
        if self.config.grid_updates_per_scan:
            self._submaps.compose(self._dr, max_updates=self.config.grid_updates_per_scan)
        if self._refresh_due:
            self._refresh_due = False
            self._refresh_placeholders(budget=self.config.placeholder_budget)
            if self.config.room_geometry:
                self._room_geometry()
            if self._measures_rooms():
                self._room_extents(final=False)
        elif self._placeholder_queue is not None:
            self._evaluate_queued_placeholders(self.config.placeholder_budget)

    def _scan_features(self, ranges: np.ndarray, angles: np.ndarray, max_range: float) -> np.ndarray | None:
        """``(1, F)`` geometric features of the current scan (computed once per scan; None if invalid)."""
        if self._feats is not None and self._feats[0] == self.scans:
            return self._feats[1]
        from semgraph.properties.laser_features import scan_features

        try:
            feats = scan_features(ranges[None, :], angles, max_range)
        except ValueError:
            feats = None
        self._feats = (self.scans, feats)
        return feats

    def _doorway_score(self, ranges: np.ndarray, angles: np.ndarray, max_range: float) -> float:
        """P(the scan was taken in a doorway): the configured doorway model, else the laser template."""
        from semgraph.topology import detect_doorway

        model = self.config.doorway_model
        if model is None:
            return float(detect_doorway(ranges, angles, max_range=max_range).probability)
        feats = self._scan_features(ranges, angles, max_range)
        if feats is None:
            return 0.0
        if hasattr(model, "p_doorway"):
            p = model.p_doorway(feats)[0]
        else:
            classes = [str(c) for c in model.classes_]
            p = np.asarray(model.predict_proba(feats))[0][classes.index("doorway")]
        return float(np.clip(p, 0.0, 1.0))

    def _measures_rooms(self) -> bool:
        """Whether a room-level laser model (room extent, fused, or room category) measures the rooms."""
        return bool(self.config.room_extent_models) or self.config.room_category_model is not None

    def _publishes(self, prop: str) -> bool:
        """Whether the places' readings of ``prop`` enter the conceptual map (not when a room-extent
        model measures ``prop`` per room and ``place_geometry_readings`` is off; they are still
        accumulated, see :meth:`place_readings`), and never when the room-level model of ``prop`` is a
        fused one or the room category model takes them: it takes the readings as its input, so they enter
        the map once, through it."""
        cat_model = self.config.room_category_model
        if cat_model is not None and prop in cat_model.properties:
            return False
        model = self.config.room_extent_models.get(prop)
        if model is not None and getattr(model, "fused", False):
            return False
        return self.config.place_geometry_readings or model is None

    def place_readings(self, props=None) -> dict[str, dict[str, dict[str, float]]]:
        """``{place name: {property: {value: p}}}``: the accumulated per-place readings of ``props``
        (default: every accumulated property) of the places in the conceptual map -- including readings
        that do not enter the map (:meth:`_publishes`), e.g. for ablations."""
        out: dict[str, dict[str, dict[str, float]]] = {}
        for prop, acc in self.accumulators.items():
            if props is not None and prop not in props:
                continue
            values = self.ontology.property_values(prop)
            for place in self.tracker.tmap.places():
                name = self.place_name(place.id)
                if place.id in acc and name in self.cmap.places:
                    out.setdefault(name, {})[prop] = dict(zip(values, map(float, acc.distribution(place.id))))
        return out

    def _accumulate(self, prop: str, pid: int, dist: Mapping[str, float], heading: float, publish: bool = True) -> None:
        acc = self.accumulators.get(prop)
        if acc is None:
            return
        values = self.ontology.property_values(prop)
        vec = np.array([float(dist.get(v, 0.0)) for v in values])
        if not vec.sum() > 0:
            return
        significant = acc.update(pid, vec / vec.sum(), heading)
        if significant and publish:  # a doorway place is in no room: its observation waits, unlinked, until it is in one
            self.cmap.set_place_property(self.place_name(pid), prop, acc.distribution(pid), force=True)

    # ------------------------------------------------------------------ rooms
    def _merge_places(self) -> None:
        """Places that coincide at the optimised poses become one
        (:meth:`~semgraph.topology.PlaceTracker.merge_coincident`): the absorbed place's viewpoint
        observations join the kept place's, it leaves the conceptual map, and the rooms are recomputed."""
        merged = self.tracker.merge_coincident(self._dr)
        if not merged:
            return
        for keep, absorb in merged:
            for acc in self.accumulators.values():
                acc.merge(keep, absorb)
            name = self.place_name(absorb)
            if name in self.cmap.places:
                self.cmap.remove_place(name)
            if self.current_place == absorb:
                self.current_place = keep
        for keep in sorted({k for k, _ in merged}):
            name = self.place_name(keep)
            if name not in self.cmap.places:
                self.cmap.add_place(name)
            for prop, acc in self.accumulators.items():
                if keep in acc and self._publishes(prop):
                    self.cmap.set_place_property(name, prop, acc.distribution(keep), force=True)
        self.place_merges.extend(merged)
        self._update_rooms()

    def _update_rooms(self) -> None:
        tmap = self.tracker.tmap
        ids = [p.id for p in tmap.places()]
        events = self.rooms.update(tmap.place_graph(), tmap.doorway_probabilities(),
                                   positions=tmap.positions(self._dr, ids))
        self.room_events.extend(events)
        self._sync_rooms(events)

    def _sync_rooms(self, events) -> None:
        from semgraph.topology.rooms import RoomRemoved

        cmap = self.cmap
        rm = self.rooms.room_map
        for rid in rm.rooms:
            if self.room_name(rid) not in cmap.rooms:
                cmap.add_room(self.room_name(rid))
        assignment = rm.assignment()
        for pid in [p.id for p in self.tracker.tmap.places()]:
            name = self.place_name(pid)
            if name not in cmap.places:
                cmap.add_place(name)
            target = assignment.get(pid)
            target_name = None if target is None else self.room_name(target)
            if cmap.places[name].room != target_name:
                cmap.move_place(name, target_name)
        merged_into = {ev.room_id: ev.merged_into for ev in events if isinstance(ev, RoomRemoved)}
        for room in [r for r in cmap.rooms if int(r[len(ROOM_PREFIX):]) not in rm.rooms]:
            keep = merged_into.get(int(room[len(ROOM_PREFIX):]))
            if keep is not None and self.room_name(keep) in cmap.rooms:
                cmap.merge_rooms(self.room_name(keep), room)
            else:
                cmap.remove_room(room)
        # rooms are connected when a door -- a chain of doorway places -- touches both (however many
        # places the door has), or when a path between them was cut because it passes a doorway
        wanted: set[frozenset[str]] = {frozenset(self.room_name(r) for r in pair) for pair in rm.connected_pairs()
                                       if all(r in rm.rooms for r in pair)}
        for a, b in self.tracker.tmap.place_graph().edges:
            ra, rb = assignment.get(a), assignment.get(b)
            if ra is not None and rb is not None and ra != rb:
                wanted.add(frozenset((self.room_name(ra), self.room_name(rb))))
        # in sorted order: the factor graph (and the history's triggers) must not depend on string hashing
        for c in sorted(cmap.connections - wanted, key=sorted):
            cmap.disconnect_rooms(*sorted(c))
        for c in sorted(wanted - cmap.connections, key=sorted):
            cmap.connect_rooms(*sorted(c))
        self._n_topology_changes += 1

    def _room_geometry(self) -> None:
        """Shape and size of each room from the laser map, as one soft factor per room.

        The free cells nearest to the room's places (within 2.5 m) are fitted with a minimum-area
        rectangle; its side ratio times the fraction of the rectangle the room's cells fill (so a bent
        corridor is elongated, not square) and its longest edge give soft likelihoods over the shape / size values
        (the paper's boundaries as logistic edges, :func:`~semgraph.properties.room_geometry.soft_shape_likelihood`
        / ``soft_size_likelihood``), tempered towards uniform by ``room_geometry_confidence`` and set
        on the room-level property variable (:meth:`ConceptualMap.set_room_geometry`: replaced on
        re-measurement).  The places' own property-model outputs are left untouched."""
        import cv2
        from scipy.spatial import cKDTree

        from semgraph.properties.room_geometry import (
            SHAPE_CLASSES,
            SIZE_CLASSES,
            soft_shape_likelihood,
            soft_size_likelihood,
        )

        ids, xy = self.tracker.tmap.place_positions(self._dr)
        if len(ids) < 2:
            return
        assignment = self.rooms.room_map.assignment()
        free = np.argwhere(self.grid.free_mask())
        if len(free) == 0:
            return
        cells = self.grid.cell_to_world(free)
        d, k = cKDTree(xy).query(cells, distance_upper_bound=2.5)
        ok = np.isfinite(d)
        cells, k = cells[ok], k[ok]
        room_of_cell = np.array([assignment.get(int(ids[i]), -1) for i in k])
        conf = float(np.clip(self.config.room_geometry_confidence, 0.0, 1.0))
        for rid in set(assignment.values()):
            room = self.room_name(rid)
            pts = cells[room_of_cell == rid]
            if len(pts) < 10 or room not in self.cmap.rooms:
                continue
            (_, _), (w, h), _ = cv2.minAreaRect(pts.astype(np.float32))
            long_edge, short_edge = max(w, h) + self.grid.resolution, min(w, h) + self.grid.resolution
            # side ratio scaled by how much of the rectangle the room fills: a corridor with a bend
            # (L / T shaped) fills little of its near-square rectangle and so comes out elongated
            fill = min(1.0, len(pts) * self.grid.resolution ** 2 / (long_edge * short_edge))
            ratio = short_edge / long_edge * fill
            liks = {"shape": (SHAPE_CLASSES, soft_shape_likelihood(ratio)),
                    "size": (SIZE_CLASSES, soft_size_likelihood(long_edge))}
            for prop, (states, lik) in liks.items():
                if prop not in self.ontology.property_names:
                    continue
                if sorted(self.ontology.property_values(prop)) != sorted(states):
                    # the rectangle rule knows the paper's three classes only (e.g. not four learned sizes)
                    if prop not in self._geometry_skipped:
                        self._geometry_skipped.add(prop)
                        warnings.warn(f"room geometry: the ontology's {prop} values {self.ontology.property_values(prop)} "
                                      f"are not the rule's {list(states)}; no room-level {prop} factor", stacklevel=2)
                    continue
                lik = dict(zip(states, conf * lik / lik.sum() + (1.0 - conf) / len(lik)))
                self.cmap.set_room_geometry(room, prop, lik)

    def room_extent_features(self, max_distance: float = 3.0, final: bool = True) -> dict[str, np.ndarray]:
        """``{room name: features}`` of each room's extent on the laser map
        (:data:`semgraph.properties.room_extent.EXTENT_FEATURES`).

        The free cells within ``max_distance`` metres (through free space) of the places, each given to
        the room of its geodesically nearest place (:func:`semgraph.properties.room_extent.room_extents`),
        on the part of the grid around the places only; rooms with too few free cells are left out.
        ``final=False`` (during the run, with incremental grid composition): the grid as composed so far,
        like the placeholder refresh."""
        from semgraph.properties.room_extent import room_extents

        ids, xy = self.tracker.tmap.place_positions(self._dr)
        if len(ids) == 0:
            return {}
        grid = self._submaps.grid if not final and self.config.grid_updates_per_scan else self.grid
        free = grid.free_mask()
        cells = grid.world_to_cell(xy)
        pad = int(np.ceil(max_distance / grid.resolution)) + 2
        lo = np.maximum(cells.min(axis=0) - pad, 0)
        hi = np.minimum(cells.max(axis=0) + pad + 1, free.shape)
        if np.any(hi <= lo):
            return {}
        assignment = self.rooms.room_map.assignment()
        rooms_of = [assignment.get(int(i)) for i in ids]
        ext = room_extents(free[lo[0]:hi[0], lo[1]:hi[1]], cells - lo, rooms_of, resolution=grid.resolution,
                           max_distance=max_distance)
        return {self.room_name(rid): f for rid, f in ext.items()}

    def room_reading_features(self, prop: str, values: Sequence[str], pooling: str = "product") -> dict[str, np.ndarray]:
        """``{room name: (len(values),)}`` pooled place readings of ``prop`` per room of the conceptual map
        (:func:`semgraph.properties.room_extent.pooled_reading_features` with ``pooling`` over the
        accumulated readings of the room's places, columns in ``values`` order; a room without readings
        gets the uniform row)."""
        from semgraph.properties.room_extent import pooled_reading_features

        acc = self.accumulators.get(prop)
        own = list(self.ontology.property_values(prop)) if prop in self.ontology.property_names else []
        missing = [v for v in values if v not in own]
        if missing:
            raise ValueError(f"room readings of {prop!r}: values {missing} are not the ontology's {own}")
        order = [own.index(v) for v in values]
        id_of = {self.place_name(p.id): p.id for p in self.tracker.tmap.places()} if acc is not None else {}
        out = {}
        for room, r in self.cmap.rooms.items():
            rows = [np.asarray(acc.distribution(id_of[pl]))[order] for pl in r.places if pl in id_of and id_of[pl] in acc]
            out[room] = pooled_reading_features(np.array(rows).reshape(len(rows), len(values)), pooling)
        return out

    def room_geometry_likelihoods(self, models: Mapping[str, Any], final: bool = True,
                                  extents: Mapping[str, np.ndarray] | None = None
                                  ) -> dict[str, dict[str, dict[str, float]]]:
        """``{room: {property: {value: likelihood}}}`` of the room-extent ``models`` (``{property: fitted
        RoomExtentModel}``) on each measured room: extent features (:meth:`room_extent_features`, or the
        given ``extents`` of that method, e.g. to score several model sets on one measurement), and for
        a fused model also the room's pooled readings (:meth:`room_reading_features`).  Values the model
        never saw get its least likely class's likelihood; every likelihood is at least 1e-6."""
        if extents is None:
            extents = self.room_extent_features(final=final)
        extents = {r: f for r, f in extents.items() if r in self.cmap.rooms}
        out: dict[str, dict[str, dict[str, float]]] = {}
        if not extents:
            return out
        rooms = list(extents)
        X = np.stack([extents[r] for r in rooms])
        for prop, model in models.items():
            if prop not in self.ontology.property_names:
                continue
            Xm = X
            if getattr(model, "fused", False):
                feats = self.room_reading_features(prop, list(model.reading_values))
                Xm = np.hstack([X, np.stack([feats[r] for r in rooms])])
            classes = [str(c) for c in model.classes_]
            for room, row in zip(rooms, np.asarray(model.predict_likelihood(Xm))):
                lik = dict(zip(classes, row))
                floor = min(lik.values())
                out.setdefault(room, {})[prop] = {v: max(float(lik.get(v, floor)), 1e-6)
                                                  for v in self.ontology.property_values(prop)}
        return out

    def room_category_likelihoods(self, model: Any, final: bool = True,
                                  extents: Mapping[str, np.ndarray] | None = None) -> dict[str, dict[str, float]]:
        """``{room: {category: likelihood}}`` of a fitted
        :class:`~semgraph.properties.room_extent.RoomCategoryModel` on each measured room: the room's
        extent features (:meth:`room_extent_features`, or the given ``extents``) and its pooled readings
        of the model's properties (:meth:`room_reading_features`), over the ontology's categories
        (:meth:`~semgraph.properties.room_extent.RoomCategoryModel.likelihood_over`: a category the model
        never saw gets the neutral level)."""
        if extents is None:
            extents = self.room_extent_features(final=final)
        rooms = [r for r in extents if r in self.cmap.rooms]
        if not rooms:
            return {}
        blocks = [np.stack([extents[r] for r in rooms])]
        for prop, values in model.reading_properties:
            feats = self.room_reading_features(str(prop), [str(v) for v in values],
                                               getattr(model, "reading_pooling", "product"))
            blocks.append(np.stack([feats[r] for r in rooms]))
        cats = list(self.cmap.categories)
        L = model.likelihood_over(np.hstack(blocks), cats)
        return {room: dict(zip(cats, map(float, row))) for room, row in zip(rooms, L)}

    def _room_extents(self, final: bool = True) -> None:
        """Each room's extent through the room-extent models (:meth:`room_geometry_likelihoods`), as ONE
        soft factor per room and property (:meth:`ConceptualMap.set_room_geometry`, replaced on
        re-measurement), and through the room category model (:meth:`room_category_likelihoods`) as ONE
        soft factor on the room's category (:meth:`ConceptualMap.set_room_category_evidence`; the final
        measurement replaces the factor even when it changed by less than the map's change threshold: a
        likelihood over many categories can change several-fold in its small entries below that threshold)."""
        extents = self.room_extent_features(final=final)
        if self.config.room_extent_models:
            for room, liks in self.room_geometry_likelihoods(self.config.room_extent_models, extents=extents).items():
                for prop, lik in liks.items():
                    self.cmap.set_room_geometry(room, prop, lik)
        if self.config.room_category_model is not None:
            for room, lik in self.room_category_likelihoods(self.config.room_category_model, extents=extents).items():
                self.cmap.set_room_category_evidence(room, lik, force=final)

    def _refresh_placeholders(self, budget: int = 0) -> None:
        """Placeholders against the current grid: the set now; the properties of new or changed ones
        now (``budget`` 0) or queued, ``budget`` per later scan from the next one on
        (:meth:`_evaluate_queued_placeholders`, on this refresh's grid).  A placeholder enters the
        conceptual map once its properties exist."""
        from semgraph.topology import GridView, stale_placeholders, update_placeholder_set

        tmap = self.tracker.tmap
        if not tmap.places():
            return
        # periodic refresh with incremental composition: the grid as composed so far (its backlog is
        # being worked off scan by scan); otherwise (and at the end of a run) composed in full
        grid = self._submaps.grid if budget > 0 and self.config.grid_updates_per_scan else self.grid
        view = GridView.from_occupancy_grid(grid)
        update_placeholder_set(tmap, self._dr, view)
        place_xy = tmap.place_positions(self._dr)[1]
        self._placeholder_queue = (view, place_xy, stale_placeholders(tmap, self._dr, view, place_xy))
        if budget <= 0:  # all now; with a budget none in this scan (computing the set is its share)
            self._evaluate_queued_placeholders(0)
        self._publish_placeholders()

    def _evaluate_queued_placeholders(self, budget: int) -> None:
        """Compute the properties of up to ``budget`` queued placeholders (0: all), then publish."""
        from semgraph.topology import evaluate_placeholder

        view, place_xy, queue = self._placeholder_queue
        n = len(queue) if budget <= 0 else min(budget, len(queue))
        for ph_id, xy, digest in queue[:n]:
            evaluate_placeholder(self.tracker.tmap, ph_id, xy, view, place_xy, digest=digest)
        del queue[:n]
        if not queue:
            self._placeholder_queue = None
        if n and budget > 0:
            self._publish_placeholders()

    def _publish_placeholders(self) -> None:
        """The conceptual map's placeholders := the topological map's placeholders whose properties are
        computed and whose source place is in a room of the map."""
        tmap = self.tracker.tmap
        assignment = self.rooms.room_map.assignment()
        current = set()
        for ph in tmap.placeholders():
            rid = assignment.get(ph.source_place)
            if ph.inputs is None or rid is None or self.room_name(rid) not in self.cmap.rooms:
                continue
            name = f"{PLACEHOLDER_PREFIX}{ph.id}"
            current.add(name)
            self.cmap.set_placeholder(name, self.room_name(rid), float(np.clip(ph.doorway_probability, 0, 1)),
                                      float(max(ph.associated_space, 0.0)))
        for name in [h for h in self.cmap.placeholders if h not in current]:
            self.cmap.remove_placeholder(name)

    # ------------------------------------------------------------------ appearance, objects, humans
    def _appearance(self, msg) -> None:
        if self.current_place is None or "appearance" not in self.accumulators:
            return
        mapping = self.config.appearance_map or {}
        values = self.ontology.property_values("appearance")
        dist: dict[str, float] = {}
        for cls, p in zip(msg.classes, np.asarray(msg.probabilities, dtype=float)):
            value = mapping.get(cls, cls)
            if value not in values:
                try:
                    value = values[self.ontology.value_index("appearance", value)]
                except KeyError:
                    continue
            dist[value] = dist.get(value, 0.0) + float(p)
        self._accumulate("appearance", self.current_place, dist, self.pose()[2])

    def _objects(self, msg) -> None:
        from semgraph.properties.object_detections import locate_with_depth

        room = self.current_room()
        pose = self.pose()
        located = []
        for det, depth in zip(msg.detections, np.asarray(msg.depths, dtype=float)):
            if det.object_class not in self.cmap.objects or not np.isfinite(depth):
                continue
            try:
                located.append(locate_with_depth(det, float(depth), pose, msg.intrinsics, msg.extrinsics))
            except ValueError:
                continue
        self.objects.process_frame(located, pose)
        if room is None:
            return
        self._detector_runs[room] = self._detector_runs.get(room, 0) + 1
        if self._detector_runs[room] >= self.config.searched_after:
            self._searched.add(room)
        if room in self._searched:
            self._update_object_counts(room)

    def _update_object_counts(self, room: str) -> None:
        """Count the confirmed object instances of each class whose nearest place is in ``room``."""
        ids, xy = self.tracker.tmap.place_positions(self._dr)
        if len(ids) == 0:
            return
        assignment = self.rooms.room_map.assignment()
        counts = {o: 0 for o in self.cmap.objects}
        for inst in self.objects.instances(min_observations=self.config.object_min_observations):
            if inst.object_class not in counts:
                continue
            d = np.linalg.norm(xy - np.asarray(inst.position)[None, :2], axis=1)
            k = int(np.argmin(d))
            if d[k] > self.config.object_room_radius:
                continue
            rid = assignment.get(int(ids[k]))
            if rid is not None and self.room_name(rid) == room:
                counts[inst.object_class] += 1
        for obj, n in counts.items():
            if self._object_counts.get((room, obj)) != n:
                self._object_counts[(room, obj)] = n
                self.cmap.observe_objects(room, obj, n)

    def _assertion(self, msg) -> None:
        room = self.current_room()
        if room is None:
            return
        kind = msg.assertion_kind
        if kind == "category" and msg.value:
            self.cmap.assert_category(room, msg.value)
        elif kind == "object" and msg.object_class in self.cmap.objects and msg.count is not None:
            self.cmap.assert_objects(room, msg.object_class, int(msg.count))
        elif kind == "property" and msg.property in self.cmap.properties and msg.value:
            self.cmap.assert_property(room, msg.property, msg.value)

    # ------------------------------------------------------------------ outputs
    def store_place_graph(self) -> None:
        """Copy place / placeholder positions and the topological edges into the conceptual map (saved
        with it, so a map file alone can be navigated)."""
        g = self.tracker.tmap.graph
        name = {n: self.place_name(n) if d.get("kind") == "place" else f"{PLACEHOLDER_PREFIX}{n}"
                for n, d in g.nodes(data=True)}
        pos = {name[n]: xy for n, xy in self.tracker.tmap.positions(self._dr).items()}
        self.cmap.set_place_graph(pos, [(name[a], name[b]) for a, b in g.edges])

    def place_positions(self) -> dict[str, np.ndarray]:
        ids, xy = self.tracker.tmap.place_positions(self._dr)
        return {self.place_name(int(i)): xy[k] for k, i in enumerate(ids)}

    def room_positions(self) -> dict[str, np.ndarray]:
        pos = self.place_positions()
        out = {}
        for r, room in self.cmap.rooms.items():
            pts = [pos[p] for p in room.places if p in pos]
            if pts:
                out[r] = np.mean(pts, axis=0)
        return out

    def summary(self) -> dict:
        return {"messages": self.messages, "scans": self.scans, "poses": self.key + 1,
                "places": len(self.tracker.tmap.places()), "rooms": len(self.cmap.rooms),
                "connections": len(self.cmap.connections), "placeholders": len(self.cmap.placeholders),
                "room_events": len(self.room_events), "inference_events": len(self.cmap.history),
                "place_merges": len(self.place_merges),
                "object_instances": len(self.objects.instances())}
