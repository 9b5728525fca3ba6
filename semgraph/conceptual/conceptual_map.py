"""The probabilistic conceptual map (Pronobis & Jensfelt, ICRA 2012, Sec. VI, Fig. 4).

(Length: one public class, the API users program against -- edits, evidence, inference, queries and
history of one map; its parts that stand alone live next to it: query, explain, history, mapfile.)

Model
-----
For every room ``r``: a category variable ``r.category`` (the ontology's concrete categories) with
the category prior, linked to the categories of connected rooms by the connectivity potential
``phi_rc`` (undirected links: the room categories form one chain component without parents, so the
chain-graph factorisation needs no normaliser). Children of a room's category (directed links,
conditional tables from the ontology):

* per property ``k``: a room-level ``r.k`` with p(value | category) (the property value of the room,
  where human assertions about properties and room-level geometry attach);
* per place ``p`` of the room and per observed property ``k``: ``p.k`` with the property model's
  distribution as soft evidence (the categorical layer's output), linked by ``place_evidence``:
  ``"place"`` (default, the paper's model) -- the child of the room's category with p(value | category),
  so each place is an independent draw and n places count n times; ``"room"`` -- the child of ``r.k``
  through an identity table, so the places of one room are readings of its one value and together
  weigh at most as much as knowing that value (docs/model_factors.md);
* per object class ``o``: a count ``r.count.o`` (0 .. ``max_count``-or-more) with a Poisson prior
  given the category; a search of the room that found ``d`` instances is soft evidence through the
  detector model (:func:`~semgraph.conceptual.observation_models.detection_likelihood`);
* human assertions: an observed assertion variable with the potential ``phi_ha`` (0.8 on the match,
  0.2 spread) on the room's category, a room-level property or an object count.

The factor graph is edited in place when rooms appear, merge or split, places are added or move and
observations change, and loopy BP (:class:`~semgraph.chaingraph.BeliefPropagation`) warm-starts from
the previous messages. Property updates smaller than ``change_threshold`` (max absolute change of the
distribution) are not fed in -- the paper's *significant-change* events -- and :meth:`infer` does
nothing when no input changed.

Unexplored space: each placeholder has a doorway probability ``p(d)`` and associated free space, from
which ``p(ph)`` and ``p(r) = p(ph)(1 - p(d)) + p(d)`` follow; the map is extended behind it with
hypothesised rooms for the configurations "no new room" (1 - p(r)), "one new room" and "a new room
connected to another new room" (p(r) / 2 each), and the probability that the placeholder leads to a
room of each category is summed over the configurations.
"""

from __future__ import annotations

import copy
import time
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from semgraph.chaingraph import (
    BeliefPropagation,
    FactorError,
    InferenceResult,
    NonConvergenceWarning,
    exact_is_cheap,
)
from semgraph.chaingraph.bp_results import FlatMarginals
from semgraph.chaingraph.compiled import edges_form_forest
from semgraph.chaingraph.distribution import Distribution, QueryError, did_you_mean
from semgraph.chaingraph.incremental import _grown
from semgraph.chaingraph.live_chain_graph import LiveChainGraph
from semgraph.conceptual import mapfile
from semgraph.conceptual.history import BeliefHistory, HistoryEvent  # noqa: F401 - HistoryEvent re-exported (mapfile, users)
from semgraph.conceptual.observation_models import (
    DEFAULT_MAX_COUNT,
    check_max_count,
    count_assertion_likelihood,
    count_state_names,
    count_values,
    detection_likelihood,
    hypothesised_room_categories,
    next_room_categories,
    placeholder_room_probability,
    placeholder_space_probability,
)


# ----------------------------------------------------------------------------- state records
@dataclass
class Place:
    """A place: its room and its property observations ``{property: distribution over values}``."""

    id: str
    room: str | None = None
    properties: dict[str, np.ndarray] = field(default_factory=dict)
    #: (x, y) metres in the map frame, when known (navigation, export)
    position: tuple[float, ...] | None = None


@dataclass
class Room:
    """A room: its places and optional informational ``label`` (e.g. "Anna's office"),
    ``position`` ((x, y) metres) and ``description``, kept in map files; and its room-level geometry observations
    ``{property: likelihood over values}`` (at most one per property: e.g. shape / size measured on the
    laser map, one soft factor on the room-level property variable, never copied onto the places), and
    ``category_evidence``: at most one room-level likelihood over the map's categories (e.g. the laser's
    room model, :meth:`ConceptualMap.set_room_category_evidence`), a soft factor on the category variable."""

    id: str
    places: list[str] = field(default_factory=list)
    label: str | None = None
    position: tuple[float, ...] | None = None
    description: str | None = None
    geometry: dict[str, np.ndarray] = field(default_factory=dict)
    category_evidence: np.ndarray | None = None


@dataclass
class ObjectObservation:
    """The room was searched for ``object`` and ``detected`` distinct instances were found
    (``detected = 0``: searched but not seen)."""

    room: str
    object: str
    detected: int


@dataclass
class Assertion:
    """A human assertion about a room: ``kind`` is "category" (``value`` a category name or
    synonym), "object" (``target`` an object class, ``value`` a count, "present" or "absent") or
    "property" (``target`` a property, ``value`` one of its values)."""

    id: str
    room: str
    kind: str
    value: Any
    target: str | None = None


@dataclass
class Placeholder:
    """A frontier placeholder in ``room``: doorway probability and associated free space (m^2)."""

    id: str
    room: str
    doorway: float
    associated_space: float
    position: tuple[float, ...] | None = None


def _as_position(value, where: str) -> tuple[float, ...] | None:
    """``None`` or a tuple of 2 or 3 finite floats (metres)."""
    if value is None:
        return None
    try:
        a = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"position of {where} must be [x, y] or [x, y, z] in metres, got {value!r}") from None
    if len(a) not in (2, 3) or not all(np.isfinite(a)):
        raise ValueError(f"position of {where} must be [x, y] or [x, y, z] finite metres, got {value!r}")
    return a


def _row_map(old: tuple[str, ...], new: tuple[str, ...]) -> np.ndarray:
    """Row of each of ``new`` in ``old`` (-1 when absent); fast when ``new`` extends ``old``."""
    n = len(old)
    if new[:n] == old:
        return np.concatenate([np.arange(n, dtype=np.int64), np.full(len(new) - n, -1, dtype=np.int64)])
    pos = {r: i for i, r in enumerate(old)}
    return np.array([pos.get(r, -1) for r in new], dtype=np.int64)



#: How a place's property reading enters the model (:attr:`ConceptualMap.place_evidence`).
PLACE_EVIDENCE = ("place", "room")

#: Default :attr:`ConceptualMap.exact_max_rooms`.  Measured (2 loaded cores, 5 places and one object class
#: observed per room): exact on the room graph costs ~40 ms per inference at 10 rooms and ~170 ms at 30,
#: warm-started BP ~10 ms; beyond a dozen rooms the loopy-BP error is accepted for speed.
EXACT_MAX_ROOMS = 12
#: Largest junction tree (table entries) of the room graph solved exactly on a loopy map.
EXACT_MAX_ENTRIES = 200_000

def _read_only(table) -> np.ndarray:
    arr = np.array(table, dtype=np.float64)
    arr.setflags(write=False)
    return arr


class ConceptualMap:
    """A conceptual map over an ontology; see the module docstring for the model.

    >>> from semgraph.conceptual import ConceptualMap
    >>> cmap = ConceptualMap("office")
    >>> cmap.add_room("room1", places=["p1"])
    >>> cmap.set_place_property("p1", "appearance", {"office-like": 0.9, "lab-like": 0.1})  # doctest: +SKIP
    >>> cmap.query("P(single_office | room1)")                                            # doctest: +SKIP
    """

    def __init__(
        self,
        ontology="office",
        *,
        max_count: int = DEFAULT_MAX_COUNT,
        change_threshold: float = 0.05,
        placeholder_space_scale: float = 5.0,
        objects: Sequence[str] | None = None,
        bp_options: Mapping[str, Any] | None = None,
        history_tolerance: float = 1e-3,
        category_prior: str = "ontology",
        place_evidence: str = "place",
        connectivity_factors: bool = True,
    ) -> None:
        from semgraph.ontology import Ontology, load_ontology

        self.ontology: Ontology = ontology if isinstance(ontology, Ontology) else load_ontology(ontology)
        #: how the ontology was named when the map was made ("office", a path...), written to map files
        self.ontology_ref: str | None = str(ontology) if not isinstance(ontology, Ontology) else None
        self.categories: list[str] = self.ontology.category_names
        self.properties: list[str] = self.ontology.property_names
        self.objects: list[str] = list(objects) if objects is not None else self.ontology.object_names
        for o in self.objects:
            self.ontology.resolve_object(o)
        self.max_count = check_max_count(max_count)
        self.change_threshold = float(change_threshold)
        self.placeholder_space_scale = float(placeholder_space_scale)
        self.bp_options = dict(bp_options or {})
        #: an inference event records a room only when one of its beliefs (category, room-level
        #: property, object presence) moved by more than this since the room was last recorded
        self.history_tolerance = float(history_tolerance)
        if not 0.0 <= self.history_tolerance < 1.0:
            raise ValueError(f"history_tolerance must be in [0, 1), got {history_tolerance}")
        # tables (n_categories first)
        if category_prior not in ("ontology", "uniform"):
            raise ValueError(f"category_prior must be 'ontology' or 'uniform', got {category_prior!r}")
        #: the room prior factor: the ontology's category prior, or uniform (the original system's choice)
        self.category_prior = category_prior
        if place_evidence not in PLACE_EVIDENCE:
            raise ValueError(f"place_evidence must be one of {PLACE_EVIDENCE}, got {place_evidence!r}")
        #: how a place's property reading is linked (see :data:`PLACE_EVIDENCE`): ``"place"`` -- the
        #: child of the room's category through P(value | category), as in the paper; ``"room"`` -- a
        #: reading of the room's own property variable (identity link), so the places of a room jointly
        #: measure its one shape / size / appearance and together count as one room-level observation
        self.place_evidence = place_evidence
        #: whether a connection between two rooms adds the connectivity potential phi_rc between their
        #: categories (the paper's chain graph); False: connections are topology only (neighbours,
        #: navigation, map files) and the rooms' categories are inferred independently -- the ontology's
        #: connectivity still predicts the rooms behind placeholders
        self.connectivity_factors = bool(connectivity_factors)
        # read-only copies: the model checks each table once and shares it between the rooms' factors
        self._prior = _read_only(self.ontology.category_prior())
        if category_prior == "uniform":
            self._prior = _read_only(np.full(len(self._prior), 1.0 / len(self._prior)))
        self._connectivity = _read_only(self.ontology.connectivity_matrix())
        self._prop_tables = {k: _read_only(self.ontology.property_table(k)) for k in self.properties}
        self._prop_values = {k: self.ontology.property_values(k) for k in self.properties}
        self._identity = {k: _read_only(np.eye(len(v))) for k, v in self._prop_values.items()}
        self._count_tables = {o: _read_only(self.ontology.object_count_table(o, self.max_count))
                              for o in self.objects}
        # state
        self.rooms: dict[str, Room] = {}
        self.places: dict[str, Place] = {}
        self.connections: set[frozenset[str]] = set()
        #: the place graph (paths between places, and place -- placeholder links): undirected edges
        #: used for navigation; not part of the probabilistic model
        self.place_edges: set[frozenset[str]] = set()
        self.object_observations: dict[tuple[str, str], ObjectObservation] = {}
        self.assertions: dict[str, Assertion] = {}
        self.placeholders: dict[str, Placeholder] = {}
        self.history = BeliefHistory()
        self._history_last: tuple | None = None  # (rooms, stacked belief arrays) last recorded
        self._history_dirty: set[str] = set()  # rooms whose room-level evidence changed since then
        self._cat_index: tuple | None = None  # ((structure version, rooms), category variable indices)
        self._history_seen: tuple | None = None  # (rooms, category beliefs) at the last inference event
        self._room_pos: tuple | None = None  # (rooms, {room: row}) cache
        # the model: a chain graph (room categories linked by undirected potentials; every property,
        # count, place-property and assertion variable the child of one conditional on a room's category)
        # whose factor graph is kept in step edit by edit (semgraph.chaingraph.live_chain_graph); BP runs on it
        self.model = LiveChainGraph()
        self.graph = self.model.factor_graph
        self.engine = BeliefPropagation(self.graph)
        self._room_factors: dict[str, list[int]] = {}
        self._place_factors: dict[tuple[str, str], int] = {}
        self._conn_factors: dict[frozenset[str], int] = {}
        self._assert_factors: dict[str, tuple[int, str]] = {}
        self._dirty: list[str] = []
        self._result: InferenceResult | None = None
        #: maps with a loop in their room graph and at most this many rooms get exact posteriors when a
        #: junction tree is small (loopy BP is approximate there; on a forest it is exact); 0 = always BP
        self.exact_max_rooms = EXACT_MAX_ROOMS
        self._exact_choice: tuple | None = None
        self._n_assertions = 0

    # ================================================================= naming
    @staticmethod
    def category_var(room: str) -> str:
        return f"{room}.category"

    @staticmethod
    def count_var(room: str, obj: str) -> str:
        return f"{room}.count.{obj}"

    @staticmethod
    def place_var(place: str, prop: str) -> str:
        return f"{place}.{prop}"

    @staticmethod
    def room_property_var(room: str, prop: str) -> str:
        return f"{room}.property.{prop}"

    def _room(self, room: str) -> Room:
        try:
            return self.rooms[room]
        except KeyError:
            raise did_you_mean("room", room, self.rooms) from None

    def _place(self, place: str) -> Place:
        try:
            return self.places[place]
        except KeyError:
            raise did_you_mean("place", place, self.places) from None

    def _property_name(self, prop: str) -> str:
        if prop in self._prop_values:
            return prop
        for k in self.properties:
            if k.lower() == prop.lower():
                return k
        raise did_you_mean("property", prop, self.properties)

    def resolve_object(self, obj: str) -> str:
        try:
            name = self.ontology.resolve_object(obj)
        except KeyError:
            raise did_you_mean("object", obj, self.objects) from None
        if name not in self.objects:
            raise did_you_mean("object", obj, self.objects)
        return name

    def resolve_category(self, name: str) -> str:
        """A single concrete category from a name, label or synonym (close matches on error)."""
        from semgraph.ontology import OntologyError

        try:
            cats = self.ontology.resolve_category(name)
        except OntologyError:
            raise did_you_mean("category", name, self.categories) from None
        if len(cats) != 1:
            raise QueryError(f"{name!r} names {len(cats)} categories ({', '.join(cats)}); name one of them")
        return cats[0]

    def _mark(self, why: str) -> None:
        self._dirty.append(why)

    # ================================================================= structure
    def add_room(self, room: str, places: Iterable[str] = ()) -> None:
        """Add a room (its category, room-level property and object-count variables) and its places."""
        room = str(room)
        if room in self.rooms:
            raise ValueError(f"room {room!r} already exists")
        self.rooms[room] = Room(room)
        m = self.model
        cat = m.add_variable(self.category_var(room), self.categories)
        fids = [m.add_potential([cat], self._prior, name=f"prior({room})")]
        for k in self.properties:
            v = m.add_variable(self.room_property_var(room, k), self._prop_values[k])
            fids.append(m.add_conditional(v, [cat], self._prop_tables[k], name=f"p({k}|{room})"))
        for o in self.objects:
            v = m.add_variable(self.count_var(room, o), count_state_names(self.max_count))
            fids.append(m.add_conditional(v, [cat], self._count_tables[o], name=f"p(n_{o}|{room})"))
        self._room_factors[room] = fids
        for p in places:
            self.add_place(p, room)
        self._mark(f"room {room} added")

    def remove_room(self, room: str) -> None:
        """Remove a room; its places stay in the map without a room; its connections, object
        observations, assertions and placeholders go."""
        r = self._room(room)
        for p in list(r.places):
            self._detach_place(p)
        for conn in sorted((c for c in self.connections if room in c), key=sorted):
            self.disconnect_rooms(*sorted(conn))
        for aid in [a for a, s in self.assertions.items() if s.room == room]:
            self.retract_assertion(aid)
        for key in [k for k in self.object_observations if k[0] == room]:
            del self.object_observations[key]
        for ph in [h for h, s in self.placeholders.items() if s.room == room]:
            del self.placeholders[ph]
        for fid in self._room_factors.pop(room):
            self.model.remove_factor(fid)
        self.model.remove_variable(self.category_var(room))
        for k in self.properties:
            self.model.remove_variable(self.room_property_var(room, k))
        for o in self.objects:
            self.model.remove_variable(self.count_var(room, o))
        del self.rooms[room]
        self._mark(f"room {room} removed")

    def add_place(self, place: str, room: str | None = None) -> None:
        place = str(place)
        if place in self.places:
            raise ValueError(f"place {place!r} already exists")
        self.places[place] = Place(place)
        if room is not None:
            self.move_place(place, room)

    def move_place(self, place: str, room: str | None) -> None:
        """Assign a place to a room (or to none); its property variables follow it."""
        pl = self._place(place)
        if room is not None:
            self._room(room)
        if pl.room == room:
            return
        self._detach_place(place)
        if room is not None:
            pl.room = room
            self.rooms[room].places.append(place)
            for k in pl.properties:
                self._attach_place_property(place, k)
        self._mark(f"place {place} moved to {room}")

    def remove_place(self, place: str) -> None:
        self._place(place)  # unknown id -> QueryError with close matches
        self._detach_place(place)
        for k in list(self._place(place).properties):
            if self.place_var(place, k) in self.graph:
                self.model.remove_variable(self.place_var(place, k), cascade=True)
        del self.places[place]
        self.place_edges = {e for e in self.place_edges if place not in e}
        self._mark(f"place {place} removed")

    def _detach_place(self, place: str) -> None:
        pl = self.places[place]
        if pl.room is None:
            return
        for k in pl.properties:
            fid = self._place_factors.pop((place, k), None)
            if fid is not None:
                self.model.remove_factor(fid)
        self.rooms[pl.room].places.remove(place)
        pl.room = None

    def _attach_place_property(self, place: str, prop: str) -> None:
        pl = self.places[place]
        var = self.place_var(place, prop)
        m = self.model
        v = m.add_variable(var, self._prop_values[prop])
        m.set_likelihood(var, pl.properties[prop])
        if pl.room is not None and (place, prop) not in self._place_factors:
            if self.place_evidence == "room":  # a reading of the room's property (identity link)
                parent, table = m.variable(self.room_property_var(pl.room, prop)), self._identity[prop]
            else:  # the paper's link: the place's own value drawn from P(value | room category)
                parent, table = m.variable(self.category_var(pl.room)), self._prop_tables[prop]
            self._place_factors[(place, prop)] = m.add_conditional(v, [parent], table, name=f"p({prop}|{place})")

    # ----------------------------------------------------------------- geometry for navigation
    def set_place_position(self, place: str, position: Sequence[float] | None) -> None:
        """The place's (x, y) position in metres (``None``: unknown); used by navigation and export."""
        self._place(place).position = _as_position(position, f"place {place!r}")

    def set_room_info(self, room: str, *, label: str | None = None, position: Sequence[float] | None = None,
                      description: str | None = None) -> None:
        """Informational fields of a room (kept in map files; no effect on the beliefs)."""
        r = self._room(room)
        r.label = None if label is None else str(label)
        r.position = _as_position(position, f"room {room!r}")
        r.description = None if description is None else str(description)

    def connect_places(self, a: str, b: str) -> None:
        """An edge of the place graph (a path between places, or a place and a placeholder)."""
        known = set(self.places) | set(self.placeholders)
        for x in (a, b):
            if x not in known:
                raise did_you_mean("place or placeholder", x, known)
        if a == b:
            raise ValueError(f"cannot connect place {a!r} to itself")
        self.place_edges.add(frozenset((str(a), str(b))))

    def set_place_graph(self, positions: Mapping[str, Sequence[float]], edges: Iterable[tuple[str, str]]) -> None:
        """Replace the place graph: positions of places / placeholders and the edges between them
        (edges naming unknown nodes are skipped: the topology may run ahead of the map)."""
        for n, xy in positions.items():
            if n in self.places:
                self.places[n].position = _as_position(xy, f"place {n!r}")
            elif n in self.placeholders:
                self.placeholders[n].position = _as_position(xy, f"placeholder {n!r}")
        known = set(self.places) | set(self.placeholders)
        self.place_edges = {frozenset((str(a), str(b))) for a, b in edges if a in known and b in known and a != b}

    def connect_rooms(self, a: str, b: str) -> None:
        """Undirected link between two rooms' categories with the connectivity potential phi_rc."""
        self._room(a)
        self._room(b)
        if a == b:
            raise ValueError(f"cannot connect room {a!r} to itself")
        key = frozenset((a, b))
        if key in self.connections:
            return
        self.connections.add(key)
        if self.connectivity_factors:
            self._conn_factors[key] = self.model.add_potential(
                [self.category_var(a), self.category_var(b)], self._connectivity, name=f"phi_rc({a},{b})")
            self._mark(f"rooms {a} and {b} connected")

    def disconnect_rooms(self, a: str, b: str) -> None:
        key = frozenset((a, b))
        if key not in self.connections:
            raise QueryError(f"rooms {a!r} and {b!r} are not connected")
        self.connections.remove(key)
        if key in self._conn_factors:
            self.model.remove_factor(self._conn_factors.pop(key))
            self._mark(f"rooms {a} and {b} disconnected")

    def neighbours(self, room: str) -> list[str]:
        self._room(room)
        return sorted(next(iter(c - {room})) for c in self.connections if room in c)

    def merge_rooms(self, keep: str, absorb: str) -> None:
        """Room ``absorb`` joins ``keep``: places, connections, observations and assertions move."""
        self._room(keep)
        r = self._room(absorb)
        if keep == absorb:
            raise ValueError(f"cannot merge room {keep!r} into itself")
        places = list(r.places)
        neigh = [n for n in self.neighbours(absorb) if n != keep]
        obs = [o for k, o in self.object_observations.items() if k[0] == absorb]
        asserts = [a for a in self.assertions.values() if a.room == absorb]
        phs = [h for h in self.placeholders.values() if h.room == absorb]
        for a in asserts:
            self.retract_assertion(a.id)
        self.remove_room(absorb)
        for p in places:
            self.move_place(p, keep)
        for n in neigh:
            self.connect_rooms(keep, n)
        for o in obs:
            prev = self.object_observations.get((keep, o.object))
            self.observe_objects(keep, o.object, o.detected + (prev.detected if prev else 0))
        for a in asserts:
            self._add_assertion(Assertion(a.id, keep, a.kind, a.value, a.target))
        for h in phs:
            self.placeholders[h.id] = Placeholder(h.id, keep, h.doorway, h.associated_space)
        self._mark(f"room {absorb} merged into {keep}")

    def split_room(self, room: str, new_room: str, places: Iterable[str]) -> None:
        """Move ``places`` of ``room`` into a new room ``new_room`` connected to ``room``."""
        r = self._room(room)
        places = list(places)
        missing = [p for p in places if p not in r.places]
        if missing:
            raise QueryError(f"places {missing} are not in room {room!r}")
        self.add_room(new_room)
        for p in places:
            self.move_place(p, new_room)
        self.connect_rooms(room, new_room)
        self._mark(f"room {room} split into {new_room}")

    # ================================================================= observations
    def set_place_property(self, place: str, prop: str, distribution, *, force: bool = False) -> bool:
        """Update a place's property distribution (the property model's output).

        ``distribution`` is a vector over the property's values or a ``{value: probability}`` mapping
        (missing values get 0; it is normalised). Returns True when the change was *significant*
        (max absolute change > ``change_threshold``, or a new observation) and was fed into the map.
        """
        prop = self._property_name(prop)
        pl = self._place(place)
        vec = self._as_distribution(prop, distribution)
        old = pl.properties.get(prop)
        if old is not None and not force and float(np.max(np.abs(old - vec))) <= self.change_threshold:
            return False
        pl.properties[prop] = vec
        if old is None:
            self._attach_place_property(place, prop)
        else:
            self.graph.set_likelihood(self.place_var(place, prop), vec)
        self._mark(f"{prop} of place {place} changed")
        return True

    def set_room_geometry(self, room: str, prop: str, likelihood) -> bool:
        """Room-level observation of ``prop`` (e.g. shape / size measured on the map): ONE soft factor
        on the room's property variable ``room.prop`` -- replaced, never added up, when it is measured
        again. ``likelihood``: vector or ``{value: weight}`` over the property's values. Returns True
        when it changed by more than ``change_threshold``."""
        prop = self._property_name(prop)
        r = self._room(room)
        vec = self._as_distribution(prop, likelihood)
        old = r.geometry.get(prop)
        if old is not None and float(np.max(np.abs(old - vec))) <= self.change_threshold:
            return False
        r.geometry[prop] = vec
        self.graph.set_likelihood(self.room_property_var(room, prop), vec)
        self._history_dirty.add(room)
        self._mark(f"{prop} of room {room} measured")
        return True

    def set_room_category_evidence(self, room: str, likelihood, *, force: bool = False) -> bool:
        """Room-level observation that bears on the category directly (e.g. the laser room model's
        likelihood of the room's measured extent and pooled readings under each category,
        :class:`~semgraph.properties.room_extent.RoomCategoryModel`): ONE soft factor on the room's
        category variable -- replaced, never added up, when it is measured again.  ``likelihood``: a
        vector over :attr:`categories` or a ``{category: weight}`` mapping (every category named;
        weights >= 0, not all 0; scaled to sum to 1).  Returns True when it changed by more than
        ``change_threshold`` (or ``force``: replaced whatever the change, e.g. the final measurement).

        >>> from semgraph.ontology import load_ontology
        >>> m = ConceptualMap(load_ontology("office"))
        >>> m.add_room("r1")
        >>> _ = m.infer(); before = m.category("r1")["kitchen"]
        >>> lik = {c: (4.0 if c == "kitchen" else 1.0) for c in m.categories}   # 4x more likely in a kitchen
        >>> m.set_room_category_evidence("r1", lik)
        True
        >>> _ = m.infer(); after = m.category("r1")["kitchen"]
        >>> round(after / (1 - after) / (before / (1 - before)), 6)   # the posterior odds grow 4x
        4.0
        """
        r = self._room(room)
        if isinstance(likelihood, Mapping):
            unknown = sorted(str(k) for k in likelihood if str(k) not in self.categories)
            if unknown:
                raise did_you_mean("category", unknown[0], self.categories)
            missing = [c for c in self.categories if c not in likelihood]
            if missing:
                raise QueryError(f"room {room!r} category evidence: no weight for {missing} "
                                 f"(give every category, 1 = neutral)")
            vals = []
            for c in self.categories:
                w = likelihood[c]
                if isinstance(w, bool) or not isinstance(w, (int, float, np.number)):
                    raise QueryError(f"room {room!r} category evidence for {c!r} must be a number, got {w!r}")
                vals.append(float(w))
            vec = np.array(vals, dtype=float)
        else:
            vec = np.array(likelihood, dtype=float).reshape(-1)
            if vec.shape[0] != len(self.categories):
                raise QueryError(f"room {room!r} category evidence: {len(self.categories)} categories, "
                                 f"got {vec.shape[0]} numbers")
        if not np.all(np.isfinite(vec)) or np.any(vec < 0) or not vec.sum() > 0:
            raise QueryError(f"room {room!r} category evidence must be finite, non-negative and not all zero: {vec}")
        total = vec.sum()
        vec = vec if abs(total - 1.0) <= 1e-12 else vec / total
        vec.setflags(write=False)
        old = r.category_evidence
        if old is not None and not force and float(np.max(np.abs(old - vec))) <= self.change_threshold:
            return False
        if old is not None and np.array_equal(old, vec):
            return False
        r.category_evidence = vec
        self.graph.set_likelihood(self.category_var(room), vec)
        self._history_dirty.add(room)
        self._mark(f"category evidence of room {room} measured")
        return True

    def clear_room_category_evidence(self, room: str) -> None:
        """Forget the room's category evidence (:meth:`set_room_category_evidence`); no-op without one."""
        r = self._room(room)
        if r.category_evidence is None:
            return
        r.category_evidence = None
        self.graph.clear_evidence(self.category_var(room))
        self._history_dirty.add(room)
        self._mark(f"category evidence of room {room} removed")

    def clear_place_property(self, place: str, prop: str) -> None:
        """Forget a place's observation of a property (its variable and link leave the map)."""
        prop = self._property_name(prop)
        pl = self._place(place)
        if prop not in pl.properties:
            raise QueryError(f"place {place!r} has no {prop!r} observation")
        fid = self._place_factors.pop((place, prop), None)
        if fid is not None:
            self.model.remove_factor(fid)
        self.model.remove_variable(self.place_var(place, prop))
        del pl.properties[prop]
        self._mark(f"{prop} of place {place} removed")

    def _as_distribution(self, prop: str, distribution) -> np.ndarray:
        values = self._prop_values[prop]
        if isinstance(distribution, Mapping):
            vec = np.zeros(len(values))
            for k, p in distribution.items():
                try:
                    i = self.ontology.value_index(prop, str(k))
                except KeyError:
                    raise did_you_mean(f"value of property {prop!r}", str(k), values) from None
                if isinstance(p, bool) or not isinstance(p, (int, float, np.number)):
                    raise QueryError(f"probability of {prop} = {k!r} must be a number, got {p!r}")
                vec[i] = float(p)
        elif isinstance(distribution, str):
            i = self.ontology.value_index(prop, distribution)
            vec = np.full(len(values), 0.1 / max(1, len(values) - 1))
            vec[i] = 0.9
        else:
            vec = np.array(distribution, dtype=float).reshape(-1)  # a copy: the map's own, read-only below
            if vec.shape[0] != len(values):
                raise QueryError(f"property {prop!r} has {len(values)} values {values}, got {vec.shape[0]} numbers")
        if not np.all(np.isfinite(vec)) or np.any(vec < 0) or not vec.sum() > 0:
            raise QueryError(f"distribution for property {prop!r} must be non-negative and not all zero: {vec}")
        total = vec.sum()
        # already normalised (e.g. read back from a saved map): keep the numbers as given so that a
        # save -> load -> save round trip is bit-identical (re-dividing drifts the last digits)
        out = vec if abs(total - 1.0) <= 1e-12 else vec / total
        out.setflags(write=False)  # stored observations never change in place (the map file caches their text)
        return out

    def observe_objects(self, room: str, obj: str, detected: int) -> None:
        """The room was searched for ``obj`` and ``detected`` distinct instances were found
        (0 = searched but not seen). Replaces an earlier observation of the same room and class."""
        self._room(room)
        obj = self.resolve_object(obj)
        if int(detected) < 0:
            raise QueryError(f"detected count must be >= 0, got {detected}")
        det = self.ontology.detector(obj)
        lik = detection_likelihood(int(detected), det.true_positive, det.true_negative, self.max_count)
        self.object_observations[(room, obj)] = ObjectObservation(room, obj, int(detected))
        self.graph.set_likelihood(self.count_var(room, obj), lik)
        self._history_dirty.add(room)
        self._mark(f"{detected} x {obj} seen in {room}")

    def forget_objects(self, room: str, obj: str) -> None:
        self._room(room)
        obj = self.resolve_object(obj)
        if self.object_observations.pop((room, obj), None) is not None:
            self.graph.clear_evidence(self.count_var(room, obj))
            self._history_dirty.add(room)
            self._mark(f"{obj} observation in {room} removed")

    def assert_category(self, room: str, name: str) -> str:
        """A human says the room is a ``name`` (category, synonym or abstract class like "office")."""
        self._room(room)
        try:
            self.ontology.assertion_likelihood(name)
        except KeyError:
            raise did_you_mean("category", name, self.categories) from None
        return self._add_assertion(Assertion(self._new_assertion_id(), room, "category", name))

    def assert_objects(self, room: str, obj: str, value: int | str) -> str:
        """A human says the room holds ``value`` (a count, "present" or "absent") objects ``obj``."""
        self._room(room)
        obj = self.resolve_object(obj)
        count_assertion_likelihood(value, max_count=self.max_count)  # validate
        return self._add_assertion(Assertion(self._new_assertion_id(), room, "object", value, obj))

    def assert_property(self, room: str, prop: str, value: str) -> str:
        """A human says the room's ``prop`` is ``value`` (e.g. size = large)."""
        self._room(room)
        prop = self._property_name(prop)
        self.ontology.value_index(prop, value)
        return self._add_assertion(Assertion(self._new_assertion_id(), room, "property", value, prop))

    def _new_assertion_id(self) -> str:
        self._n_assertions += 1
        while f"assertion{self._n_assertions}" in self.assertions:
            self._n_assertions += 1
        return f"assertion{self._n_assertions}"

    def _add_assertion(self, a: Assertion) -> str:
        g = self.graph
        match = self.ontology.assertions.match if self.ontology.assertions else 0.8
        if a.kind == "category":
            target = g.variable(self.category_var(a.room))
            lik = self.ontology.assertion_likelihood(str(a.value))
        elif a.kind == "object":
            target = g.variable(self.count_var(a.room, a.target))
            lik = count_assertion_likelihood(a.value, match, self.max_count)
        elif a.kind == "property":
            target = g.variable(self.room_property_var(a.room, a.target))
            lik = self.ontology.value_assertion_likelihood(a.target, str(a.value))
        else:
            raise QueryError(f"unknown assertion kind {a.kind!r}; use category, object or property")
        # an observed utterance variable, the child of its target: p(said | target) = phi_ha (<= 1 by
        # construction), p(something else said | target) = 1 - phi_ha; clamped to what was said
        lik = np.asarray(lik, dtype=float).reshape(-1)
        var = self.model.add_variable(a.id, [f"said: {a.value}", "said something else"])
        fid = self.model.add_conditional(var, [target], np.stack([lik, 1.0 - lik], axis=1), name=f"phi_ha({a.id})")
        g.set_evidence(var.name, 0)
        self.assertions[a.id] = a
        self._assert_factors[a.id] = (fid, target.name)
        self._history_dirty.add(a.room)
        self._mark(f"assertion {a.id}: {a.kind} {a.target or ''} {a.value} in {a.room}".replace("  ", " "))
        return a.id

    def retract_assertion(self, assertion_id: str) -> None:
        if assertion_id not in self.assertions:
            raise did_you_mean("assertion", assertion_id, self.assertions)
        fid, _ = self._assert_factors.pop(assertion_id)
        self._history_dirty.add(self.assertions[assertion_id].room)
        self.model.remove_factor(fid)
        self.model.remove_variable(assertion_id)
        del self.assertions[assertion_id]
        self._mark(f"assertion {assertion_id} retracted")

    def set_placeholder(self, ph: str, room: str, doorway: float, associated_space: float,
                        position: Sequence[float] | None = None) -> None:
        """Add or update a placeholder (frontier) of ``room``: doorway probability, free space m^2 and
        optionally its (x, y) position in metres (kept from an earlier call when not given)."""
        self._room(room)
        placeholder_room_probability(float(doorway), placeholder_space_probability(float(associated_space),
                                                                                  self.placeholder_space_scale))
        old = self.placeholders.get(str(ph))
        self.placeholders[str(ph)] = Placeholder(str(ph), room, float(doorway), float(associated_space),
                                                 _as_position(position, f"placeholder {ph!r}") if position is not None
                                                 else old.position if old is not None else None)

    def remove_placeholder(self, ph: str) -> None:
        if ph not in self.placeholders:
            raise did_you_mean("placeholder", ph, self.placeholders)
        del self.placeholders[ph]
        self.place_edges = {e for e in self.place_edges if ph not in e}

    # ================================================================= inference
    @property
    def needs_inference(self) -> bool:
        return bool(self._dirty) or self._result is None

    def infer(self, *, force: bool = False, record: bool = True) -> InferenceResult | None:
        """Run (warm-started) inference if an input changed since the last run (or ``force``);
        records a :class:`HistoryEvent`. Returns the result (the cached one when nothing changed)."""
        if not self.rooms:
            self._result = None
            self._dirty.clear()
            return None
        if not force and not self.needs_inference:
            return self._result
        opts = {"tol": 1e-9, "max_iter": 2000, **self.bp_options}
        if "damping" in self.bp_options or "schedule" in self.bp_options:
            self._result = self.engine.run(**opts)
        else:
            # undamped parallel BP can oscillate on dense loopy room graphs: then continue with
            # damping 0.5 (same fixed points); a failure of that run is reported as usual
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", NonConvergenceWarning)
                self._result = self.engine.run(**opts)
            if not self._result.converged:
                # restart from uniform messages: a run from the non-converged messages with
                # unchanged evidence would stop at once (the frontier is empty) and claim convergence
                self.engine.reset()
                self._result = self.engine.run(**{**opts, "damping": 0.5})
        if self._exact_is_better():
            self._result = self._exact_result(self._result)
        trigger = "; ".join(self._dirty[-3:]) + (f" (+{len(self._dirty) - 3} more)" if len(self._dirty) > 3 else "")
        self._dirty.clear()
        if record:
            self.history.record(time.time(), trigger or "forced", self._history_changes())
        return self._result

    def _exact_is_better(self) -> bool:
        """Whether this map gets exact posteriors: its room graph has a loop (on a forest BP is already
        exact), at most :attr:`exact_max_rooms` rooms, and a small junction tree of its room graph with the
        leaves summed out (:meth:`~semgraph.chaingraph.live_chain_graph.LiveChainGraph.core_graph`).
        Decided once per structure version."""
        if self.exact_max_rooms <= 0 or len(self.rooms) > self.exact_max_rooms or not self.connections:
            return False
        key = self.graph.structure_version
        if self._exact_choice is not None and self._exact_choice[0] == key:
            return self._exact_choice[1]
        index = {r: i for i, r in enumerate(self.rooms)}
        pairs = np.array([[index[r] for r in c] for c in self.connections], dtype=np.int64)
        loopy = not edges_form_forest(pairs[:, 0], pairs[:, 1], len(index))
        choice = loopy and exact_is_cheap(self.model.core_graph(self.graph)[0], max_total_entries=EXACT_MAX_ENTRIES)
        self._exact_choice = (key, choice)
        return choice

    def _exact_result(self, bp: InferenceResult) -> InferenceResult:
        """Exact marginals in the layout the map reads (:class:`~semgraph.chaingraph.bp_results.FlatMarginals`);
        BP's run stays in ``details["bp"]`` and its messages in the engine (used by :meth:`explain`)."""
        t0 = time.perf_counter()
        exact = self.model.exact_marginals(self.graph)  # the map's evidence (a what-if view: with its conditions)
        names = list(exact)
        parts = [exact[n] for n in names]
        offset = np.concatenate([[0], np.cumsum([len(q) for q in parts])]).astype(np.int64)
        flat = np.concatenate(parts) if parts else np.zeros(0)
        marginals = FlatMarginals(flat, offset, {n: i for i, n in enumerate(names)})
        return InferenceResult(marginals, iterations=0, residual=0.0, converged=True, method="exact",
                               seconds=time.perf_counter() - t0, states=self.graph.variables_by_name,
                               details={"bp": {"iterations": bp.iterations, "converged": bp.converged,
                                               "residual": bp.residual, "method": bp.method},
                                        "why": "loopy room graph with a small junction tree: exact on the room "
                                               "graph, leaves summed out exactly"})

    def _history_changes(self) -> dict[str, dict | None]:
        """Rooms whose beliefs moved by more than ``history_tolerance`` since last recorded (full
        beliefs of each), new rooms, and ``None`` for rooms removed since the last record.

        Incremental: the category beliefs ``b`` of all rooms are read in one gather. Without evidence
        on its room-level variables, a room's other recorded beliefs (room-level properties, object
        presence) are ``b`` times stochastic tables, so none moved by more than ``|b - b_recorded|_1``:
        only rooms above the tolerance in that bound, new rooms and rooms with room-level evidence
        (object searches, property and count assertions, or edited since the last event) have their
        full beliefs computed and compared."""
        rooms = tuple(self.rooms)
        R = len(rooms)
        C = len(self.categories)
        b_all = self._result.marginals.stack(self._category_indices(rooms))
        last = self._history_last
        removed: list[str] = []
        if last is None:
            rows = np.full(R, -1, dtype=np.int64)
            prev = None
        else:
            last_rooms, prev = last
            rows = _row_map(last_rooms, rooms)
            if len(last_rooms) != int((rows >= 0).sum()):
                present = set(rooms)
                removed = [r for r in last_rooms if r not in present]
        known = rows >= 0
        # the same rooms in the same order as at the last record (the common case): rows is the identity
        same = prev is not None and R == prev.shape[0] and bool(known.all()) and last[0] == rooms
        # rooms were only added since (building a map room by room)
        appended = (not same and prev is not None and R > prev.shape[0] == len(last[0])
                    and rooms[:prev.shape[0]] == last[0])
        candidates = ~known
        if same:
            candidates |= np.abs(b_all - prev[:, :C]).sum(axis=1) > self.history_tolerance
        elif prev is not None:
            bound = np.abs(b_all[known] - prev[rows[known], :C]).sum(axis=1)
            candidates[known] |= bound > self.history_tolerance
        # rooms with room-level evidence: checked when edited or when b moved at all since the last
        # event (their other beliefs follow from b, the unchanged evidence and messages that change b)
        seen = self._history_seen
        moved = np.ones(R, dtype=bool)
        if seen is not None:
            if same and seen[0] is last[0]:
                moved = (seen[1] != b_all).any(axis=1)
            else:
                seen_rows = rows if last is not None and seen[0] is last[0] else _row_map(seen[0], rooms)
                ok = seen_rows >= 0
                moved[ok] = (seen[1][seen_rows[ok]] != b_all[ok]).any(axis=1)
        moved_idx = np.nonzero(moved & ~candidates)[0]
        obs = self.object_observations
        asserted = {a.room for a in self.assertions.values() if a.kind != "category"}
        if moved_idx.size * len(self.objects) < len(obs):
            # few rooms moved (a warm update): look their evidence up instead of listing every room's
            for i in moved_idx.tolist():
                r = rooms[i]
                if r in asserted or any((r, o) in obs for o in self.objects):
                    candidates[i] = True
            evidence_rooms: set[str] = set()
        else:
            evidence_rooms = {r for r, _ in obs} | asserted
        for group, need_move in ((self._history_dirty, False), (evidence_rooms, True)):
            if not group:
                continue
            pos = self._room_positions(rooms) if len(group) > 32 else None
            for r in group:
                i = pos.get(r) if pos is not None else (rooms.index(r) if r in self.rooms else None)
                if i is not None and (not need_move or moved[i]):
                    candidates[i] = True
        self._history_dirty = set()
        self._history_seen = (rooms, b_all)
        cand = np.nonzero(candidates)[0]
        cand_rooms = [rooms[i] for i in cand]
        if cand.size == 0:  # no room can have moved (and none is new)
            self._history_last = (rooms, prev if same else prev[rows])
            self._history_seen = (rooms, b_all)
            return {r: None for r in removed}
        arrays = self._belief_arrays(cand_rooms)
        stacked = np.concatenate([a.reshape(len(cand), -1) for a in arrays.values()], axis=1)
        old = prev[np.where(known[cand], rows[cand], 0)] if prev is not None else np.zeros_like(stacked)
        changed = ~known[cand] | (np.abs(stacked - old).max(axis=1, initial=0.0) > self.history_tolerance)
        # the reference keeps the last *recorded* values of unchanged rooms (updated in place when
        # the rooms are the same: an event costs time in the rooms it records, not in all rooms)
        if same:
            ref = prev
        elif appended:  # grown in a buffer with spare capacity: the new rooms' rows are written below
            ref = _grown(self.__dict__.setdefault("_history_grow", {}), "ref", prev,
                         np.zeros((R - prev.shape[0], prev.shape[1])))
        else:
            ref = np.empty((R, stacked.shape[1]))
            if prev is not None:
                ref[known] = prev[rows[known]]
        ref[cand[changed]] = stacked[changed]
        self._history_last = (rooms, ref)
        self._history_seen = (rooms, b_all)
        idx = np.nonzero(changed)[0]
        out: dict[str, dict | None] = {r: None for r in removed}
        out.update(self._beliefs_from_arrays([cand_rooms[i] for i in idx], {k: a[idx] for k, a in arrays.items()}))
        return out

    def _room_positions(self, rooms: tuple[str, ...]) -> dict[str, int]:
        """``{room: row}`` for the rooms tuple (cached with the category indices)."""
        cached = self._room_pos
        if cached is None or cached[0] is not rooms and cached[0] != rooms:
            n = 0 if cached is None else len(cached[0])
            if n and rooms[:n] == cached[0]:  # rooms were added: extend a copy of the index
                pos = dict(cached[1])
                pos.update(zip(rooms[n:], range(n, len(rooms))))
            else:
                pos = {r: i for i, r in enumerate(rooms)}
            cached = (rooms, pos)
            self._room_pos = cached
        return cached[1]

    def _category_indices(self, rooms: tuple[str, ...]) -> np.ndarray:
        """Positions of the rooms' category variables in the inference results (cached while the
        graph's structure is unchanged)."""
        marg = self._result.marginals
        key = (self.graph.structure_version, len(rooms), self._result.method == "exact")  # two layouts
        cached = self._cat_index
        if cached is None or cached[0] != key:
            index = getattr(marg, "_index", None)
            if (cached is not None and len(cached) == 4 and index is not None and cached[2] is index
                    and cached[0][2] == key[2]
                    and rooms[:len(cached[3])] == cached[3]):
                # an extended compilation appends variables to the same index: only the new rooms are looked up
                n = len(cached[3])
                idx = np.concatenate([cached[1], marg.indices([self.category_var(r) for r in rooms[n:]])])
            else:
                idx = marg.indices([self.category_var(r) for r in rooms])
            cached = (key, idx, index, rooms)
            self._cat_index = cached
        return cached[1]

    def _marginal(self, var: str) -> np.ndarray:
        res = self.infer()
        if res is None:
            raise QueryError("the map has no rooms")
        return np.asarray(res.marginals[var])

    # ================================================================= beliefs
    def category(self, room: str) -> Distribution:
        """Posterior over the room's category."""
        self._room(room)
        return Distribution(tuple(self.categories), self._marginal(self.category_var(room)), f"{room}.category")

    def room_property(self, room: str, prop: str) -> Distribution:
        """Predicted value of a property for the room (given all evidence)."""
        self._room(room)
        prop = self._property_name(prop)
        return Distribution(tuple(self._prop_values[prop]), self._marginal(self.room_property_var(room, prop)),
                            f"{room}.{prop}")

    def place_property(self, place: str, prop: str) -> Distribution:
        prop = self._property_name(prop)
        pl = self._place(place)
        if prop not in pl.properties:
            raise QueryError(f"place {place!r} has no {prop!r} observation")
        return Distribution(tuple(self._prop_values[prop]), self._marginal(self.place_var(place, prop)),
                            f"{place}.{prop}")

    def object_count(self, room: str, obj: str) -> Distribution:
        """Posterior over the number of ``obj`` in the room (last state: max_count or more)."""
        self._room(room)
        obj = self.resolve_object(obj)
        return Distribution(tuple(count_state_names(self.max_count)), self._marginal(self.count_var(room, obj)),
                            f"{room}.count.{obj}")

    def object_presence(self, room: str, obj: str) -> float:
        """P(at least one ``obj`` in the room), observed or not."""
        return float(1.0 - self.object_count(room, obj).probabilities[0])

    def expected_count(self, room: str, obj: str) -> float:
        return float(self.object_count(room, obj).probabilities @ count_values(self.max_count))

    def object_predictions(self) -> dict[str, dict[str, dict[str, float]]]:
        """``{room: {object: {"expected_count": .., "p_present": ..}}}`` for every room and object."""
        out = {}
        for r in self.rooms:
            out[r] = {o: {"expected_count": self.expected_count(r, o), "p_present": self.object_presence(r, o)}
                      for o in self.objects}
        return out

    def map_labels(self) -> dict[str, str]:
        """Most probable category of every room."""
        return {r: self.category(r).map() for r in self.rooms}

    def placeholder_room_probability(self, ph: str) -> float:
        """p(r): probability that the placeholder leads to at least one new room."""
        h = self._placeholder(ph)
        return placeholder_room_probability(h.doorway, placeholder_space_probability(h.associated_space,
                                                                                    self.placeholder_space_scale))

    def _placeholder(self, ph: str) -> Placeholder:
        try:
            return self.placeholders[ph]
        except KeyError:
            raise did_you_mean("placeholder", ph, self.placeholders) from None

    def placeholder_categories(self, ph: str) -> dict[str, float]:
        """P(the placeholder leads to a room of category c), summed over the configurations
        (1) no new room, (2) one new room, (3) a new room connected to another new room; (2) and (3)
        share p(r) equally. Values do not sum to 1 (no room, or two rooms of different kinds)."""
        h = self._placeholder(ph)
        p_r = self.placeholder_room_probability(ph)
        anchor = self.category(h.room).probabilities
        p_one, p_two = hypothesised_room_categories(anchor, self._connectivity, self._prior)
        probs = 0.5 * p_r * p_one + 0.5 * p_r * p_two
        return {c: float(p) for c, p in zip(self.categories, probs)}

    def placeholder_next_room(self, ph: str) -> dict[str, float]:
        """P(the first new room behind the placeholder is of category c | it leads to a new room), summing
        to 1: the room a robot crossing that frontier would enter first
        (:func:`~semgraph.conceptual.observation_models.next_room_categories`);
        :meth:`placeholder_categories` instead counts a category found in either hypothesised room."""
        h = self._placeholder(ph)
        anchor = self.category(h.room).probabilities
        probs = next_room_categories(anchor, self._connectivity, self._prior)
        return {c: float(p) for c, p in zip(self.categories, probs)}

    def snapshot(self) -> dict[str, dict]:
        """Current beliefs of every room: category, room-level properties, object presence."""
        if self._result is None:
            return {}
        rooms = list(self.rooms)
        return self._beliefs_from_arrays(rooms, self._belief_arrays(rooms))

    def _beliefs_from_arrays(self, rooms: list[str], arrays: dict[str, np.ndarray]) -> dict[str, dict]:
        cats = arrays["category"].tolist()
        props = {k: arrays["p:" + k].tolist() for k in self.properties}
        present = {o: arrays["o:" + o].tolist() for o in self.objects}
        out = {}
        for i, r in enumerate(rooms):
            out[r] = {
                "category": dict(zip(self.categories, cats[i])),
                "properties": {k: dict(zip(self._prop_values[k], props[k][i])) for k in self.properties},
                "objects": {o: present[o][i] for o in self.objects},
            }
        return out

    def _belief_arrays(self, rooms: Sequence[str], *, expected: bool = False) -> dict[str, np.ndarray]:
        """Current beliefs of ``rooms`` as arrays: ``"category"`` (R, C), ``"p:<property>"`` (R, K)
        and ``"o:<object>"`` (R,) P(present); with ``expected`` also ``"e:<object>"`` (R,) the
        expected count.

        The room-level property and count variables are children of the room's category only
        (tree-attached leaves), so their marginals follow exactly from the category belief ``b``:
        without evidence ``P(v) = sum_c b(c) T(c, v)``; with soft evidence ``L`` (object searches)
        ``P(v) ∝ L(v) sum_c b(c) / m(c) T(c, v)`` with ``m(c) = sum_v T(c, v) L(v)`` (the child's
        message to the category). Variables with an assertion or hard evidence take the engine's
        marginal. All rooms are computed in a few vectorised operations.
        """
        res = self._result
        marg = res.marginals
        R = len(rooms)
        g = self.graph
        if R == 0:
            return {"category": np.zeros((0, len(self.categories))),
                    **{"p:" + k: np.zeros((0, len(self._prop_values[k]))) for k in self.properties},
                    **{"o:" + o: np.zeros(0) for o in self.objects}}
        b = marg.stack([self.category_var(r) for r in rooms])
        out = {"category": b}
        for k in self.properties:
            out["p:" + k] = b @ self._prop_tables[k]
        row = {r: i for i, r in enumerate(rooms)}
        by_object: dict[str, list[str]] = {}
        obs = self.object_observations
        if R * len(self.objects) < len(obs):  # a few rooms (history updates): look their searches up
            for r in rooms:
                for o in self.objects:
                    if (r, o) in obs:
                        by_object.setdefault(o, []).append(r)
        else:
            for (r, o) in obs:
                if r in row:
                    by_object.setdefault(o, []).append(r)
        values = count_values(self.max_count)
        for o in self.objects:
            T = self._count_tables[o]
            absent = b @ T[:, 0]
            mean = b @ (T @ values) if expected else None
            observed = by_object.get(o)
            if observed:
                rows = np.array([row[r] for r in observed])
                L = np.stack([g.likelihoods[self.count_var(r, o)] for r in observed])  # (K, N+1)
                m = L @ T.T  # (K, C): message of each observed count to its room's category
                cav = b[rows] / np.where(m > 0, m, 1.0)
                post = L * (cav @ T)
                post /= post.sum(axis=1, keepdims=True)
                absent[rows] = post[:, 0]
                if expected:
                    mean[rows] = post @ values
            out["o:" + o] = absent
            if expected:
                out["e:" + o] = mean
        # variables that are not plain leaves: asserted ones and (in what-if views) clamped ones
        special = {t for _, t in self._assert_factors.values()} | set(g.evidence)
        if R * (len(self.properties) + len(self.objects)) < len(special):  # a few rooms: their variables
            special = {v for r in rooms for v in (*(self.room_property_var(r, k) for k in self.properties),
                                                  *(self.count_var(r, o) for o in self.objects))
                       if v in special}
        for var in special:
            for sep, kind in ((".property.", "p:"), (".count.", "o:")):
                room, _, name = var.rpartition(sep)
                if room in row and (kind + name) in out:
                    if kind == "p:":
                        out[kind + name][row[room]] = marg[var]
                    else:
                        out[kind + name][row[room]] = marg[var][0]
                        if expected:
                            out["e:" + name][row[room]] = float(marg[var] @ values)
        for o in self.objects:
            out["o:" + o] = 1.0 - out["o:" + o]
        return out

    # ================================================================= queries & explanations
    def query(self, text: str | None = None, *, variables: Sequence[str] | None = None,
              evidence: Mapping[str, Any] | None = None):
        """Answer a query.

        Textual: ``"P(kitchen | room3)"``, ``"P(office | room3)"`` (an abstract class sums its
        categories), ``"P(room3)"``, ``"P(cereal_box in room3)"``, ``"E(computer in room3)"``,
        ``"P(placeholder7 leads_to kitchen)"``, ``"MAP"``, ``"P(room3 = kitchen | room3.computer = 1)"``;
        see :mod:`semgraph.conceptual.query`.

        pgmpy style: ``query(variables=["room3", "room3.size"], evidence={"room2": "kitchen"})``
        -- the marginal :class:`Distribution` of each variable (a room's category, ``ROOM.PROPERTY``
        or ``ROOM.OBJECT`` count) given the evidence (what-if conditions; the map is unchanged);
        one variable gives its Distribution, several a ``{variable: Distribution}`` dict.
        """
        if text is not None:
            if variables is not None or evidence is not None:
                raise QueryError("give a query string or variables=/evidence=, not both")
            from semgraph.conceptual.query import evaluate

            return evaluate(self, text)
        if variables is None:
            raise QueryError("query() needs a query string or variables=[...]")
        if isinstance(variables, str):
            variables = [variables]
        target = self.given(evidence) if evidence else self
        out = {v: target._variable_distribution(str(v)) for v in variables}
        if not out:
            raise QueryError("query(variables=[]): name at least one variable")
        return next(iter(out.values())) if len(out) == 1 else out

    def _variable_distribution(self, name: str) -> Distribution:
        """The Distribution of ``ROOM`` / ``ROOM.category`` / ``ROOM.PROPERTY`` / ``ROOM.OBJECT``."""
        if "." not in name or name in self.rooms:
            return self.category(name)
        room, attr = name.split(".", 1)
        if attr == "category":
            return self.category(room)
        self._room(room)
        try:
            obj = self.resolve_object(attr)
        except QueryError:
            obj = None
        return self.object_count(room, obj) if obj is not None else self.room_property(room, attr)

    def what_if(self, conditions: Mapping[str, Any] | Iterable[tuple[str, Any]]) -> ConceptualMap:
        """A copy of the map with extra hard evidence (``{"room3.computer": 1, "room2": "kitchen",
        "room3.size": "large"}``) for what-if questions; the map itself is unchanged."""
        other = copy.copy(self)
        # own state records, so that editing the copy never touches this map
        for name in ("rooms", "places", "object_observations", "assertions", "placeholders"):
            setattr(other, name, copy.deepcopy(getattr(self, name)))
        other.connections = set(self.connections)
        other._room_factors = {k: list(v) for k, v in self._room_factors.items()}
        other._place_factors = dict(self._place_factors)
        other._conn_factors = dict(self._conn_factors)
        other._assert_factors = dict(self._assert_factors)
        other.model = self.model.copy()
        other.graph = other.model.factor_graph
        other.engine = BeliefPropagation(other.graph)
        other.history = BeliefHistory()
        other._history_last = other._cat_index = other._history_seen = other._room_pos = None
        other._history_dirty = set()
        other._dirty = ["what-if"]
        other._result = None
        for var, state in self._resolve_conditions(conditions).items():
            other.graph.set_evidence(var, state)
        return other

    def given(self, conditions: Mapping[str, Any] | Iterable[tuple[str, Any]]) -> ConceptualMap:
        """A read-only view of the map with extra hard evidence (same conditions as :meth:`what_if`),
        for what-if queries: inference on the view warm-starts from this map's current messages
        (:func:`semgraph.chaingraph.fork.fork_engine`), so only the part of the map the conditions
        reach is updated. The map itself is unchanged; the view refuses edits (use
        :meth:`what_if` for an editable copy)."""
        from semgraph.chaingraph.fork import fork_engine

        targets = self._resolve_conditions(conditions)
        if self.infer() is None:
            raise QueryError("the map has no rooms")
        view = copy.copy(self)
        view.__class__ = _ConditionedMap
        view.engine = fork_engine(self.engine)
        view.graph = view.engine.graph
        for var, state in targets.items():
            view.graph.set_evidence(var, state)
        view.history = BeliefHistory()
        view._dirty = ["what-if"]
        view._result = None
        view._history_last = view._history_seen = None
        view._history_dirty = set()
        return view

    def _resolve_conditions(self, conditions) -> dict[str, int]:
        """``{variable: state index}`` of what-if conditions (a mapping or ``(key, value)`` pairs);
        two conditions giving one variable different values raise :class:`QueryError`."""
        pairs = conditions.items() if isinstance(conditions, Mapping) else conditions
        out: dict[str, int] = {}
        said: dict[str, str] = {}
        for key, value in pairs:
            var, state = self._condition_target(str(key), value)
            if var in out and out[var] != state:
                raise QueryError(f"conflicting conditions on {var}: {said[var]} and {key} = {value} "
                                 "(a variable can be given one value only)")
            out[var] = state
            said.setdefault(var, f"{key} = {value}")
        return out

    def _condition_target(self, key: str, value) -> tuple[str, int]:
        if "." not in key:
            room = key
            self._room(room)
            return self.category_var(room), self.categories.index(self.resolve_category(str(value)))
        room, attr = key.split(".", 1)
        self._room(room)
        if attr in ("category",):
            return self.category_var(room), self.categories.index(self.resolve_category(str(value)))
        try:
            obj = self.resolve_object(attr)
        except QueryError:
            obj = None
        if obj is not None:
            try:
                n = int(str(value).strip())
            except ValueError:
                raise QueryError(f"object count must be a whole number >= 0, got {value!r}") from None
            if n < 0:
                raise QueryError(f"object count must be >= 0, got {value}")
            return self.count_var(room, obj), min(n, self.max_count)
        try:
            prop = self._property_name(attr)
        except QueryError:
            raise did_you_mean("object or property", attr, [*self.objects, *self.properties]) from None
        return self.room_property_var(room, prop), self.ontology.value_index(prop, str(value))

    def explain(self, room: str):
        """How much each source of evidence moves the room's category posterior.

        Each row is one source -- the prior, every place property observation, the object counts,
        every assertion and every neighbouring room -- with the likelihood it contributes over the
        categories (the BP message it sends to the room's category variable; exact for the
        leaf-compiled sources) and the log-likelihood ratio between the MAP category and the
        runner-up.
        """
        from semgraph.conceptual.explain import explain

        return explain(self, room)

    # ================================================================= persistence
    def to_dict(self, *, beliefs: bool = True, history: bool = True) -> dict:
        return mapfile.map_to_dict(self, beliefs=beliefs, history=history)

    def save(self, path, **kwargs) -> None:
        mapfile.save_map(self, path, **kwargs)

    @classmethod
    def load(cls, path, **kwargs) -> ConceptualMap:
        return mapfile.read_map(path, cls, **kwargs)

    def __repr__(self) -> str:
        return (f"ConceptualMap({self.ontology.name!r}: {len(self.rooms)} rooms, {len(self.places)} places, "
                f"{len(self.connections)} connections, {len(self.assertions)} assertions, "
                f"{len(self.placeholders)} placeholders)")


class _ConditionedMap(ConceptualMap):
    """A read-only what-if view made by :meth:`ConceptualMap.given` (it shares the map's records)."""

    def infer(self, *, force: bool = False, record: bool = True) -> InferenceResult | None:
        try:
            self.graph.structure_version  # noqa: B018 - raises once the map's structure changed under the view
            return super().infer(force=force, record=False)
        except FactorError as exc:
            raise QueryError(f"this what-if view is out of date: {exc}") from None

    def _read_only(self, *args, **kwargs):
        raise QueryError("a what-if view (ConceptualMap.given) is read-only; use what_if() for an editable copy")

    (add_room, remove_room, add_place, move_place, remove_place, connect_rooms, disconnect_rooms, merge_rooms,
     split_room, set_place_property, clear_place_property, observe_objects, forget_objects, assert_category,
     assert_objects, assert_property, retract_assertion, set_placeholder, remove_placeholder, save,
     what_if, given) = (_read_only,) * 22


def map_from_dict(data: dict, *, path=None, ontology=None, bp_options=None) -> ConceptualMap:
    """A :class:`ConceptualMap` from the JSON data of a map file (errors name the key); see
    :mod:`semgraph.conceptual.mapfile`. ``ontology`` overrides the file's; ``bp_options`` as for
    :class:`ConceptualMap`. This is the one way a map is rebuilt from its content (loading, and the
    evaluation's ablations, which filter :meth:`ConceptualMap.to_dict` first)."""
    return mapfile.build_map(data, ConceptualMap, path=path, ontology=ontology, bp_options=bp_options)


def load_map(path, *, ontology=None) -> ConceptualMap:
    """Read a semantic-map JSON file (format: ``docs/semantic_map_format.md``)."""
    return mapfile.read_map(path, ConceptualMap, ontology=ontology)
