"""Places, placeholders and the topological map that holds them (a networkx graph).

A **place** is a discrete location the robot has visited.  It is *anchored* to a pose-graph key: its
world position is always read from the current pose estimates (``poses[key][:2]``), so after a loop
closure re-optimises the poses, every place moves with them.  Nothing here depends on gtsam: poses
are given as ``Mapping[int, np.ndarray]`` from key to ``(x, y, theta)`` in metres / radians.

A **placeholder** is a hypothesised place on the frontier of unexplored space.  It is anchored to
the pose of the place it was generated from (``source_place``) with an ``offset`` expressed in that
pose's frame, so it follows re-optimisation too.  When the robot visits it, :meth:`TopologicalMap.promote`
turns it into a place *with the same node id* (so the layers above keep their references).

Places and placeholders share one id space and are the nodes of :attr:`TopologicalMap.graph`
(attribute ``kind`` = ``"place"`` or ``"placeholder"``).  Edges are **paths** with attribute
``kind``: ``"sequence"`` (visited one after the other), ``"visibility"`` (close and mutually visible,
see :mod:`semgraph.topology.paths`) or ``"frontier"`` (place -> placeholder).

:class:`PlaceTracker` drops places along a trajectory: a new place is created whenever the robot is
farther than ``spacing`` (default 1 m) from every existing place; otherwise the robot is *at* the
nearest place.  A ``"sequence"`` path joins consecutive places the robot is at.  Given per-pose
doorway scores, it also drops a place in each detected door and keeps the places' doorway
probabilities (:meth:`PlaceTracker.observe`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

Poses = Mapping[int, np.ndarray]

PLACE = "place"
PLACEHOLDER = "placeholder"


@dataclass
class Place:
    """A visited place.

    Attributes:
        id: node id in the topological map.
        pose_key: pose-graph key the place is anchored to (its position is ``poses[pose_key][:2]``).
        doorway_probability: current belief in [0, 1] that the place lies in a doorway.
    """

    id: int
    pose_key: int
    doorway_probability: float = 0.0


@dataclass
class Placeholder:
    """A hypothesised place on the frontier between known free and unknown space.

    Attributes:
        id: node id in the topological map (kept when promoted to a place).
        source_place: id of the place it was generated from (its anchor).
        offset: ``(2,)`` position in metres in the frame of the source place's pose.
        associated_space: free area in m^2 visible from the placeholder and not yet assigned to a place.
        doorway_probability: doorway score at the placeholder's location, in [0, 1].
        inputs: digest of what ``associated_space`` and ``doorway_probability`` were computed from
            (:func:`semgraph.topology.placeholders.refresh_placeholders` skips the recomputation
            while it is unchanged); ``None``: not computed yet.
    """

    id: int
    source_place: int
    offset: np.ndarray
    associated_space: float = 0.0
    doorway_probability: float = 0.0
    inputs: bytes | None = field(default=None, repr=False, compare=False)


def _pose(poses: Poses, key: int) -> np.ndarray:
    try:
        p = np.asarray(poses[key], dtype=np.float64).ravel()
    except KeyError:
        raise KeyError(f"pose key {key!r} is not in the poses mapping") from None
    if p.shape != (3,):
        raise ValueError(f"pose {key!r} must be (x, y, theta), got shape {p.shape}")
    return p


def to_pose_frame(pose: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """World point ``xy`` (2,) -> coordinates in the frame of ``pose`` = (x, y, theta)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    d = np.asarray(xy, dtype=np.float64) - pose[:2]
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def from_pose_frame(pose: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Point ``offset`` (2,) in the frame of ``pose`` -> world coordinates."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return pose[:2] + np.array([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]])


@dataclass
class TopologicalMap:
    """Places, placeholders and paths (see the module docstring).

    Attributes:
        graph: undirected networkx graph; nodes carry ``kind`` and ``obj`` (the :class:`Place` or
            :class:`Placeholder`), edges carry ``kind``.
    """

    graph: nx.Graph = field(default_factory=nx.Graph)
    _next_id: int = 0

    # ------------------------------------------------------------------ building
    def add_place(self, pose_key: int, doorway_probability: float = 0.0) -> Place:
        """Add a place anchored to ``pose_key`` and return it."""
        place = Place(self._next_id, int(pose_key), float(doorway_probability))
        self._next_id += 1
        self.graph.add_node(place.id, kind=PLACE, obj=place)
        return place

    def add_placeholder(self, source_place: int, offset: np.ndarray, associated_space: float = 0.0,
                        doorway_probability: float = 0.0) -> Placeholder:
        """Add a placeholder anchored to ``source_place`` (offset in its pose frame) with a frontier path."""
        self.place(source_place)
        ph = Placeholder(self._next_id, int(source_place), np.asarray(offset, dtype=np.float64).reshape(2),
                         float(associated_space), float(doorway_probability))
        self._next_id += 1
        self.graph.add_node(ph.id, kind=PLACEHOLDER, obj=ph)
        self.graph.add_edge(source_place, ph.id, kind="frontier")
        return ph

    def add_path(self, a: int, b: int, kind: str = "sequence") -> None:
        """Add (or relabel) the path between nodes ``a`` and ``b``."""
        if a == b:
            return
        for n in (a, b):
            if n not in self.graph:
                raise KeyError(f"node {n} is not in the topological map")
        if self.graph.has_edge(a, b) and self.graph.edges[a, b]["kind"] == "sequence":
            return  # a traversed path stays a traversed path
        self.graph.add_edge(a, b, kind=kind)

    def remove_placeholder(self, node: int) -> None:
        self.placeholder(node)
        self.graph.remove_node(node)

    def promote(self, node: int, pose_key: int, doorway_probability: float | None = None) -> Place:
        """Turn placeholder ``node`` into a place anchored to ``pose_key`` (the id is kept).

        Its ``frontier`` path to the source place becomes a ``sequence`` path (the robot went there).
        The doorway probability defaults to the placeholder's own estimate.
        """
        ph = self.placeholder(node)
        p = ph.doorway_probability if doorway_probability is None else float(doorway_probability)
        place = Place(node, int(pose_key), p)
        self.graph.nodes[node]["kind"] = PLACE
        self.graph.nodes[node]["obj"] = place
        for nb in list(self.graph.neighbors(node)):
            if self.graph.edges[node, nb]["kind"] == "frontier":
                self.graph.edges[node, nb]["kind"] = "sequence"
        return place

    def merge_places(self, keep: int, absorb: int, poses: Poses) -> None:
        """Place ``absorb`` becomes part of place ``keep`` (after a loop closure showed they are one spot).

        ``keep`` inherits ``absorb``'s paths (a ``"sequence"`` path stays one; a path between the two
        disappears), the larger doorway probability, and the placeholders generated from ``absorb``:
        they are re-anchored to ``keep`` with their offsets recomputed under ``poses`` so that they stay
        where they are.  ``absorb`` is removed from the graph.
        """
        if keep == absorb:
            raise ValueError(f"cannot merge place {keep} into itself")
        k, a = self.place(keep), self.place(absorb)
        k.doorway_probability = max(k.doorway_probability, a.doorway_probability)
        anchor = _pose(poses, k.pose_key)
        for nb in list(self.graph.neighbors(absorb)):
            kind = self.graph.edges[absorb, nb]["kind"]
            if nb == keep:
                continue
            if self.graph.nodes[nb]["kind"] == PLACEHOLDER:
                ph = self.graph.nodes[nb]["obj"]
                if ph.source_place == absorb:
                    ph.offset = to_pose_frame(anchor, self.position(nb, poses))
                    ph.source_place = keep
            if self.graph.has_edge(keep, nb):
                if kind == "sequence":
                    self.graph.edges[keep, nb]["kind"] = "sequence"
            else:
                self.graph.add_edge(keep, nb, kind=kind)
        self.graph.remove_node(absorb)

    # ------------------------------------------------------------------ access
    def place(self, node: int) -> Place:
        if node not in self.graph or self.graph.nodes[node]["kind"] != PLACE:
            raise KeyError(f"node {node} is not a place of the topological map")
        return self.graph.nodes[node]["obj"]

    def placeholder(self, node: int) -> Placeholder:
        if node not in self.graph or self.graph.nodes[node]["kind"] != PLACEHOLDER:
            raise KeyError(f"node {node} is not a placeholder of the topological map")
        return self.graph.nodes[node]["obj"]

    def places(self) -> list[Place]:
        return [d["obj"] for _, d in self.graph.nodes(data=True) if d["kind"] == PLACE]

    def placeholders(self) -> list[Placeholder]:
        return [d["obj"] for _, d in self.graph.nodes(data=True) if d["kind"] == PLACEHOLDER]

    def place_graph(self) -> nx.Graph:
        """Subgraph view of the places only (no placeholders)."""
        return self.graph.subgraph([n for n, d in self.graph.nodes(data=True) if d["kind"] == PLACE])

    def set_doorway_probability(self, node: int, p: float) -> None:
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"doorway probability of node {node} must lie in [0, 1], got {p}")
        self.graph.nodes[node]["obj"].doorway_probability = float(p)

    def doorway_probabilities(self) -> dict[int, float]:
        """Place id -> doorway probability."""
        return {p.id: p.doorway_probability for p in self.places()}

    # ------------------------------------------------------------------ geometry
    def position(self, node: int, poses: Poses) -> np.ndarray:
        """World ``(x, y)`` in metres of a place or placeholder under the given pose estimates."""
        obj = self.graph.nodes[node]["obj"] if node in self.graph else None
        if obj is None:
            raise KeyError(f"node {node} is not in the topological map")
        if isinstance(obj, Place):
            return _pose(poses, obj.pose_key)[:2].copy()
        src = self.place(obj.source_place)
        return from_pose_frame(_pose(poses, src.pose_key), obj.offset)

    def positions(self, poses: Poses, nodes: Iterable[int] | None = None) -> dict[int, np.ndarray]:
        """Node id -> world ``(x, y)`` for ``nodes`` (default all places and placeholders)."""
        nodes = list(self.graph.nodes) if nodes is None else list(nodes)
        return {n: self.position(n, poses) for n in nodes}

    def place_positions(self, poses: Poses) -> tuple[np.ndarray, np.ndarray]:
        """``(ids (N,), xy (N, 2))`` of all places, in graph order."""
        ids = np.array([p.id for p in self.places()], dtype=np.int64)
        xy = np.array([_pose(poses, p.pose_key)[:2] for p in self.places()], dtype=np.float64).reshape(-1, 2)
        return ids, xy


@dataclass
class PlaceTracker:
    """Drops places along a trajectory and links consecutively visited places.

    Attributes:
        tmap: the topological map being built.
        spacing: a new place is created when the robot is farther than this (metres) from all places.
        promote_radius: when a new place is due and a placeholder lies within this distance
            (metres), that placeholder is promoted instead (anchored to the current pose key).
        door_threshold, door_spacing: door places (see :meth:`observe`); metres for the spacing.
        spread_scores: a scan's doorway score also raises every place within ``door_spacing`` (True,
            the original behaviour), or only the place the robot is at (False: door scores stay on
            the door places, so a door does not grow into the rooms on both sides).
        merge_radius: :meth:`merge_coincident` merges places closer than this (metres); below
            ``door_spacing``, so a door place beside a room place is kept apart on a consistent map.
        current: id of the place the robot is at (``None`` before the first pose).
    """

    tmap: TopologicalMap = field(default_factory=TopologicalMap)
    spacing: float = 1.0
    promote_radius: float = 0.5
    door_threshold: float = 0.5
    door_spacing: float = 0.5
    spread_scores: bool = True
    merge_radius: float = 0.4
    current: int | None = None

    def __post_init__(self) -> None:
        if not self.spacing > 0:
            raise ValueError(f"place spacing must be positive (metres), got {self.spacing}")

    def observe(self, key: int, poses: Poses, doorway_score: float | None = None) -> int:
        """The robot is at pose ``key``; returns the id of the place it is at (created if needed).

        ``doorway_score`` (optional, in [0, 1]) is the doorway detector's score of the scan taken at
        this pose.  A score ``>= door_threshold`` creates a *door place* right here unless a place
        already lies within ``door_spacing`` (so doorway places sit in the doors, as in Zender et
        al.); every place's doorway probability is the maximum score of the scans taken within
        ``door_spacing`` of it (``spread_scores``), or of the scans taken at it.
        """
        xy = _pose(poses, key)[:2]
        if doorway_score is not None and not 0.0 <= doorway_score <= 1.0:
            raise ValueError(f"doorway score at pose {key} must lie in [0, 1], got {doorway_score}")
        ids, pts = self.tmap.place_positions(poses)
        d = np.linalg.norm(pts - xy, axis=1) if len(ids) else np.zeros(0)
        i = int(np.argmin(d)) if len(ids) else -1
        door = doorway_score is not None and doorway_score >= self.door_threshold
        if len(ids) and (d[i] <= self.spacing and not (door and d[i] > self.door_spacing)):
            self._arrive(int(ids[i]))
            if self.spread_scores:
                self._score(ids, d, doorway_score)
            elif doorway_score is not None:
                here = self.tmap.place(int(ids[i]))
                here.doorway_probability = max(here.doorway_probability, float(doorway_score))
            return self.current  # type: ignore[return-value]
        # A placeholder reached before any other place becomes a place (its id is kept).
        phs = self.tmap.placeholders()
        place = None
        if phs:
            ph_xy = np.array([self.tmap.position(ph.id, poses) for ph in phs])
            dp = np.linalg.norm(ph_xy - xy, axis=1)
            j = int(np.argmin(dp))
            if dp[j] <= self.promote_radius:
                place = self.tmap.promote(phs[j].id, key)
        if place is None:
            place = self.tmap.add_place(key)
        self._arrive(place.id)
        if doorway_score is not None:
            place.doorway_probability = max(place.doorway_probability, float(doorway_score))
            if self.spread_scores:
                self._score(ids, d, doorway_score)
        return place.id

    def observe_trajectory(self, keys: Iterable[int], poses: Poses,
                           doorway_scores: Mapping[int, float] | None = None) -> list[int]:
        """:meth:`observe` every key in order (with its doorway score if given); place id per key."""
        scores = doorway_scores or {}
        return [self.observe(k, poses, scores.get(k)) for k in keys]

    def merge_coincident(self, poses: Poses) -> list[tuple[int, int]]:
        """Merge places that now lie within ``merge_radius`` of each other (e.g. the places dropped on a
        revisit before the loop closure that put them onto the earlier ones).

        The older place (smaller id) is kept, the newer one absorbed (:meth:`TopologicalMap.merge_places`);
        a chain of close places collapses into its oldest.  Returns the ``(keep, absorbed)`` pairs in
        the order they were merged; the robot's current place follows its merge.
        """
        from scipy.spatial import cKDTree

        ids, xy = self.tmap.place_positions(poses)
        if len(ids) < 2:
            return []
        pairs = sorted(cKDTree(xy).query_pairs(self.merge_radius))
        if not pairs:
            return []
        parent = {int(i): int(i) for i in ids}

        def root(n: int) -> int:
            while parent[n] != n:
                n = parent[n]
            return n

        for a, b in pairs:  # union-find; the smaller id is the root
            ra, rb = root(int(ids[a])), root(int(ids[b]))
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
        merged = []
        for n in sorted(parent):
            r = root(n)
            if r != n:
                self.tmap.merge_places(r, n, poses)
                merged.append((r, n))
                if self.current == n:
                    self.current = r
        return merged

    def _score(self, ids: np.ndarray, d: np.ndarray, score: float | None) -> None:
        if score is None or len(ids) == 0:
            return
        for pid in ids[d <= self.door_spacing]:
            place = self.tmap.place(int(pid))
            place.doorway_probability = max(place.doorway_probability, float(score))

    def _arrive(self, node: int) -> None:
        if self.current is not None and self.current != node:
            self.tmap.add_path(self.current, node, kind="sequence")
        self.current = node
