"""Room formation from doorway beliefs: clusters of places not separated by doorways, with stable ids.

**Rooms.**  A place is a *doorway candidate* when its doorway probability is at least ``threshold``
(default 0.5); with ``separating=True`` only the candidates of door chains that separate two regions
are *doorway places* (:func:`separating_doorways`, the paper's rule), the others are ordinary places.
A *door* is a connected chain of doorway places (:func:`door_chains`); it joins the two rooms it touches
(:meth:`RoomMap.connected_pairs`; a chain touching more rooms is several doors run together, read as
the spanning tree of :func:`door_links`).  Removing the doorway places from the place graph, each connected component of the
remaining places is a room (:func:`form_rooms`).  Doorway places belong to **no** room (the
conceptual map of Pronobis & Jensfelt leaves them out as transition areas); instead each doorway
place is *attached* to the rooms of its non-doorway neighbours (:attr:`RoomMap.doorway_rooms`), and
each room lists the doorways on its border (:attr:`Room.doorways`).  Placeholders belong to the room of
their source place (:meth:`RoomMap.room_of`).

**Non-monotonic updates with stable ids** (:class:`RoomTracker`).  Doorway beliefs change as the
robot sees more, so rooms split and merge.  After each update the new components are matched to
the previous rooms: a previous room may hand its id to a component holding **at least half** of
its places (a room keeps its id when it keeps most of its places); when several previous rooms claim
the same component (a merge) the assignment maximising the total overlap wins (Hungarian algorithm on
the overlap matrix, ``scipy.optimize.linear_sum_assignment``), ties going to the lower (older) id and
then to the component with the smaller place ids.  Components without a claim
get fresh ids (never reused).

**Events.**  Every change is reported as an event dataclass, in this order: :class:`RoomCreated`
(new id with its places), :class:`PlacesMoved` (places whose room changed), :class:`PlacesRemoved`
(places that left every room: became doorways or vanished), :class:`RoomRemoved` (ids that ceased to
exist), then the summaries :class:`RoomsMerged` and :class:`RoomSplit`.  Applying the membership
events in order with :func:`apply_events` turns the previous ``place -> room`` map into the new one.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import networkx as nx
import numpy as np


# ---------------------------------------------------------------------------- events
@dataclass(frozen=True)
class RoomCreated:
    """A new room id appeared; ``places`` are assigned to it (taken from any previous room)."""

    room_id: int
    places: frozenset[int]


@dataclass(frozen=True)
class PlacesMoved:
    """``places`` now belong to existing-or-new room ``to_room``; ``from_rooms`` were their old rooms
    (``None`` for a place that had no room before)."""

    to_room: int
    places: frozenset[int]
    from_rooms: frozenset[int | None]


@dataclass(frozen=True)
class PlacesRemoved:
    """``places`` left room ``room_id`` and now belong to no room (doorway places or gone)."""

    room_id: int
    places: frozenset[int]


@dataclass(frozen=True)
class RoomRemoved:
    """Room ``room_id`` no longer exists; ``merged_into`` is the room that absorbed its majority, if any."""

    room_id: int
    merged_into: int | None = None


@dataclass(frozen=True)
class RoomsMerged:
    """Summary: rooms ``absorbed`` merged into ``room_id`` (which kept its id)."""

    room_id: int
    absorbed: tuple[int, ...]


@dataclass(frozen=True)
class RoomSplit:
    """Summary: room ``room_id`` was split; ``parts`` are the ids now holding its former places
    (``room_id`` itself among them when it survived)."""

    room_id: int
    parts: tuple[int, ...]


RoomEvent = RoomCreated | PlacesMoved | PlacesRemoved | RoomRemoved | RoomsMerged | RoomSplit


def apply_events(assignment: Mapping[int, int], events: Iterable[RoomEvent]) -> dict[int, int]:
    """Apply membership events to a ``place -> room`` map and return the new map (input untouched)."""
    out = dict(assignment)
    for ev in events:
        if isinstance(ev, RoomCreated):
            out.update({p: ev.room_id for p in ev.places})
        elif isinstance(ev, PlacesMoved):
            out.update({p: ev.to_room for p in ev.places})
        elif isinstance(ev, PlacesRemoved):
            for p in ev.places:
                out.pop(p, None)
        elif isinstance(ev, RoomRemoved):
            stale = [p for p, r in out.items() if r == ev.room_id]
            if stale:
                raise ValueError(f"RoomRemoved({ev.room_id}) while places {stale} still belong to it")
    return out


# ---------------------------------------------------------------------------- rooms
@dataclass(frozen=True)
class Room:
    """A room: ``places`` (non-doorway place ids) and the doorway places on its border."""

    id: int
    places: frozenset[int]
    doorways: frozenset[int] = frozenset()


@dataclass
class RoomMap:
    """Current rooms.

    Attributes:
        rooms: room id -> :class:`Room`.
        doorway_places: places currently believed to be doorways.
        doorway_rooms: doorway place -> ids of the rooms it connects (its non-doorway neighbours' rooms).
    """

    rooms: dict[int, Room] = field(default_factory=dict)
    doorway_places: frozenset[int] = frozenset()
    doorway_rooms: dict[int, frozenset[int]] = field(default_factory=dict)
    #: doors: connected chains of doorway places -> ids of the rooms the chain touches
    doors: dict[frozenset[int], frozenset[int]] = field(default_factory=dict)
    #: door chain -> the room pairs it joins (:func:`door_links`); chains missing here join every pair
    door_pairs: dict[frozenset[int], frozenset[frozenset[int]]] = field(default_factory=dict)

    def connected_pairs(self) -> set[frozenset[int]]:
        """Pairs of room ids joined by a door, each once: a chain touching two rooms joins them; a
        chain touching more is several doors run together and joins the rooms along its spanning tree
        (:func:`door_links`)."""
        out: set[frozenset[int]] = set()
        for chain, rids in self.doors.items():
            if chain in self.door_pairs:
                out.update(self.door_pairs[chain])
                continue
            r = sorted(rids)
            out.update(frozenset((r[i], r[j])) for i in range(len(r)) for j in range(i + 1, len(r)))
        return out

    def assignment(self) -> dict[int, int]:
        """Place id -> room id (doorway places are absent)."""
        return {p: r.id for r in self.rooms.values() for p in r.places}

    def room_of(self, node: int, graph: nx.Graph | None = None) -> int | None:
        """Room of a place, or of a placeholder via its source place (needs the topological ``graph``)."""
        a = self.assignment()
        if node in a:
            return a[node]
        if graph is not None and node in graph and graph.nodes[node].get("kind") == "placeholder":
            return a.get(graph.nodes[node]["obj"].source_place)
        return None


def _places_only(graph: nx.Graph) -> nx.Graph:
    """Drop placeholder nodes (``kind == "placeholder"``) if the full topological graph was passed."""
    if any(d.get("kind") == "placeholder" for _, d in graph.nodes(data=True)):
        return graph.subgraph([n for n, d in graph.nodes(data=True) if d.get("kind") != "placeholder"])
    return graph


#: metres: a path passing a doorway place (beside the segment) closer than this bypasses the door
#: (:func:`doorway_respecting_graph`).  Chosen 2026-12-24 on 12 protocol runs of the training floors
#: (Stockholm 4/5/7: cloudy_c, night_a1, night_b, night_c), by the fewest extra room pieces + merged
#: true rooms, ties to fewer merges: 0.6 m 20 + 12, 0.5 m 17 + 13, 0.4 / 0.3 m 16 + 14, 0.2 m 15 + 15.
DOOR_RADIUS = 0.5


def doorway_set(doorway_probability: Mapping[int, float], threshold: float = 0.5) -> frozenset[int]:
    """Places whose doorway probability is ``>= threshold``."""
    return frozenset(p for p, v in doorway_probability.items() if v >= threshold)


def door_chains(graph: nx.Graph, doorways: Iterable[int]) -> list[frozenset[int]]:
    """Doors: the connected components of the doorway places in ``graph`` (a door crossed by the
    robot is usually a chain of 2-7 doorway places), sorted by smallest id."""
    dw = [d for d in doorways if d in graph]
    return sorted((frozenset(c) for c in nx.connected_components(graph.subgraph(dw))), key=min)


def separating_doorways(graph: nx.Graph, doorways: Iterable[int]) -> frozenset[int]:
    """The doorway places that really split a room: those of the door chains whose removal (that chain
    alone) leaves their neighbouring places in different connected components (the paper's rule: a
    doorway separates two regions).  A chain that can be walked around -- e.g. a false detection in a
    corridor with a loop, or a chain at a dead end -- does not split anything and is not a door.

    Computed in linear time: every chain is contracted to one node (chains are connected and never
    adjacent to each other, so contracting the others does not change what removing one disconnects);
    a chain separates its neighbours exactly when its node is an articulation point of that graph."""
    chains = door_chains(graph, doorways)
    if not chains:
        return frozenset()
    node_of = {d: ("door", k) for k, chain in enumerate(chains) for d in chain}
    contracted = nx.Graph()
    contracted.add_nodes_from(node_of.get(n, n) for n in graph.nodes)
    contracted.add_edges_from((node_of.get(a, a), node_of.get(b, b)) for a, b in graph.edges
                              if node_of.get(a, a) != node_of.get(b, b))
    cut = set(nx.articulation_points(contracted))
    return frozenset(d for k, chain in enumerate(chains) if ("door", k) in cut for d in chain)


def door_links(graph: nx.Graph, chain: Iterable[int], rooms_of: Mapping[int, Iterable[int]]) -> frozenset[frozenset[int]]:
    """The room pairs one door chain joins.

    ``rooms_of``: doorway place -> ids of the rooms next to it.  A chain next to two rooms joins them.
    A chain next to ``k > 2`` rooms is several doors whose doorway places run together (doors less
    than a place spacing apart); a door joins two rooms, so the chain is read as the ``k - 1`` doors
    that join all its rooms with the shortest walks along the chain: the minimum spanning tree of
    the rooms, two rooms apart by the fewest chain steps between places next to each (ties: lower
    room ids).  This replaces linking every pair of the ``k`` rooms, which made e.g. all the rooms
    around a small lobby neighbours of each other.

    >>> g = nx.path_graph(5)   # doorway places 0-1-2-3-4 in a row
    >>> sorted(sorted(p) for p in door_links(g, range(5), {0: [10], 2: [11], 4: [12]}))
    [[10, 11], [11, 12]]
    """
    chain = list(chain)
    attach: dict[int, list[int]] = {}
    for d in chain:
        for r in rooms_of.get(d, ()):
            attach.setdefault(r, []).append(d)
    rooms = sorted(attach)
    if len(rooms) <= 2:
        return frozenset({frozenset(rooms)}) if len(rooms) == 2 else frozenset()
    sub = graph.subgraph(chain)
    hops = {d: nx.single_source_shortest_path_length(sub, d) for d in chain}
    # Kruskal on (chain steps, room ids): a deterministic minimum spanning tree
    candidates = sorted((min(hops[u].get(v, len(chain)) for u in attach[a] for v in attach[b]), a, b)
                        for i, a in enumerate(rooms) for b in rooms[i + 1:])
    forest = nx.utils.UnionFind(rooms)
    links = set()
    for _dist, a, b in candidates:
        if forest[a] != forest[b]:
            forest.union(a, b)
            links.add(frozenset((a, b)))
    return frozenset(links)


def room_components(graph: nx.Graph, doorways: Iterable[int]) -> list[frozenset[int]]:
    """Connected components of ``graph`` after removing the ``doorways`` nodes, sorted by smallest id."""
    dw = set(doorways)
    sub = graph.subgraph([n for n in graph.nodes if n not in dw])
    comps = [frozenset(c) for c in nx.connected_components(sub)]
    return sorted(comps, key=min)


def doorway_respecting_graph(graph: nx.Graph, positions: Mapping[int, np.ndarray], doorways: Iterable[int],
                             door_radius: float = DOOR_RADIUS) -> nx.Graph:
    """Copy of the place ``graph`` without the paths that bypass a doorway place.

    A path whose straight segment passes within ``door_radius`` metres of a doorway place it does
    not end at (e.g. a ``"visibility"`` path seen through the door) would join the rooms on both
    sides although it "passes the doorway"; such edges are dropped.  *Passes* means beside the
    segment: the doorway place's foot on the segment's line lies strictly between its ends.  A path
    that merely ends near a door -- a corridor step whose end is 0.5 m from the door place of an
    office beside the corridor -- does not pass it and is kept (counting the ends too cut corridors
    at every office door the robot entered: 27 -> 20 extra room pieces on 12 runs of the training
    floors 4/5/7 with 0.6 m, one more merge; 2026-12-24).  A path ending at any place of
    a door chain (:func:`door_chains`) goes through that door and is kept.  ``positions``: node -> (x, y).
    Recompute it whenever doorway beliefs change (room formation stays non-monotonic).

    >>> g = nx.Graph([(0, 1), (1, 2)])   # corridor 0-1, and a step 1-2 into an office past door place 3
    >>> g.add_node(3)
    >>> pos = {0: (0.0, 0.0), 1: (1.0, 0.0), 2: (1.5, 1.0), 3: (1.3, 0.45)}
    >>> sorted(doorway_respecting_graph(g, pos, [3]).edges)   # 0-1 ends 0.5 m from the door: kept
    [(0, 1)]
    """
    out = graph.copy()
    dw = [d for d in doorways if d in positions]
    if not dw or out.number_of_edges() == 0:
        return out
    edges = [(a, b) for a, b in out.edges if a in positions and b in positions]
    if not edges:
        return out
    A = np.array([positions[a] for a, _ in edges], dtype=np.float64)
    B = np.array([positions[b] for _, b in edges], dtype=np.float64)
    D = np.array([positions[d] for d in dw], dtype=np.float64)
    AB = B - A                                                             # (E, 2)
    L2 = np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-12)
    t = np.einsum("edk,ek->ed", D[None, :, :] - A[:, None, :], AB) / L2[:, None]   # (E, Dw) along the edge
    foot = A[:, None, :] + t[..., None] * AB[:, None, :]                   # (E, Dw, 2)
    beside = (t > 0.0) & (t < 1.0)
    near = beside & (np.linalg.norm(foot - D[None], axis=2) < door_radius)
    # an edge that ends in a door (any place of its chain) goes through it, it does not bypass it
    chain_of = {d: k for k, chain in enumerate(door_chains(graph, dw)) for d in chain}
    dchain = np.array([chain_of[d] for d in dw])
    ca = np.array([chain_of.get(a, -1) for a, _ in edges])
    cb = np.array([chain_of.get(b, -1) for _, b in edges])
    ends = (dchain[None, :] == ca[:, None]) | (dchain[None, :] == cb[:, None])  # (E, Dw)
    bad = np.any(near & ~ends, axis=1)
    out.remove_edges_from([e for e, x in zip(edges, bad) if x])
    return out


def form_rooms(graph: nx.Graph, doorway_probability: Mapping[int, float], threshold: float = 0.5,
               positions: Mapping[int, np.ndarray] | None = None, door_radius: float = DOOR_RADIUS,
               separating: bool = False) -> RoomMap:
    """One-shot room formation (ids 0..N-1 in order of each room's smallest place id).

    ``graph`` should be the place graph (e.g. :meth:`TopologicalMap.place_graph`); places missing
    from ``doorway_probability`` count as non-doorways.  With ``positions`` (node -> (x, y) m), paths
    bypassing a doorway place are ignored first (:func:`doorway_respecting_graph`).  With
    ``separating``, only door chains that separate two regions split rooms
    (:func:`separating_doorways`); the other doorway candidates are ordinary places of their room.
    """
    graph, dw = _room_graph(graph, doorway_probability, threshold, positions, door_radius, separating)
    comps = room_components(graph, dw)
    return _build_map(graph, dw, dict(enumerate(comps)))


def _room_graph(graph: nx.Graph, doorway_probability: Mapping[int, float], threshold: float,
                positions: Mapping[int, np.ndarray] | None, door_radius: float,
                separating: bool) -> tuple[nx.Graph, frozenset[int]]:
    """The place graph rooms are cut from (bypassing paths removed) and its doorway places (only the
    separating chains when ``separating``; with ``positions`` the bypass test uses the candidates)."""
    places = _places_only(graph)
    dw = doorway_set(doorway_probability, threshold) & set(places.nodes)
    graph = places if positions is None else doorway_respecting_graph(places, positions, dw, door_radius)
    # a candidate that does not separate is an ordinary place: the paths its bypass test dropped come
    # back, which may in turn show another chain can be walked around (a few rounds reach the fixed point)
    for _ in range(4 if separating else 0):
        sep = separating_doorways(graph, dw)
        if sep == dw:
            break
        dw = sep
        if positions is not None:
            graph = doorway_respecting_graph(places, positions, dw, door_radius)
    return graph, frozenset(dw)


def _build_map(graph: nx.Graph, doorways: frozenset[int], rooms: Mapping[int, frozenset[int]]) -> RoomMap:
    place_room = {p: rid for rid, ps in rooms.items() for p in ps}
    doorway_rooms = {}
    for d in doorways:
        doorway_rooms[d] = frozenset(place_room[n] for n in graph.neighbors(d) if n in place_room)
    room_doors: dict[int, set[int]] = {rid: set() for rid in rooms}
    for d, rs in doorway_rooms.items():
        for r in rs:
            room_doors[r].add(d)
    chains = door_chains(graph, doorways)
    doors = {chain: frozenset().union(*(doorway_rooms[d] for d in chain)) for chain in chains}
    pairs = {chain: door_links(graph, chain, doorway_rooms) for chain in chains}
    return RoomMap({rid: Room(rid, ps, frozenset(room_doors[rid])) for rid, ps in sorted(rooms.items())},
                   frozenset(doorways), doorway_rooms, doors, pairs)


def match_components(previous: Mapping[int, frozenset[int]], components: list[frozenset[int]]) -> dict[int, int]:
    """Component index -> previous room id that keeps its id there (see the module docstring).

    A previous room may only be matched to a component holding at least half of its places; among
    competing claims the Hungarian assignment maximises total overlap (ties: lower id, then the
    component with the smaller places; ``components`` are expected sorted by smallest place).
    """
    if not previous or not components:
        return {}
    from scipy.optimize import linear_sum_assignment

    old_ids = sorted(previous)
    place_comp = {p: k for k, c in enumerate(components) for p in c}
    overlap = np.zeros((len(old_ids), len(components)))
    for i, rid in enumerate(old_ids):
        for p in previous[rid]:
            k = place_comp.get(p)
            if k is not None:
                overlap[i, k] += 1
    sizes = np.array([max(len(previous[r]), 1) for r in old_ids], dtype=np.float64)
    eligible = (overlap > 0) & (overlap >= sizes[:, None] / 2.0)
    # Maximise overlap; tiny penalties break ties towards lower (older) ids, then earlier components.
    weight = np.where(eligible, overlap - 1e-6 * np.arange(len(old_ids))[:, None]
                      - 1e-9 * np.arange(len(components))[None, :], 0.0)
    rows, cols = linear_sum_assignment(weight, maximize=True)
    return {int(k): old_ids[i] for i, k in zip(rows, cols) if eligible[i, k]}


@dataclass
class RoomTracker:
    """Maintains rooms across doorway-belief and graph changes, emitting events (module docstring).

    Attributes:
        threshold: doorway probability at or above which a place is a doorway place.
        door_radius: metres; see :func:`doorway_respecting_graph` (used when positions are given).
        room_map: the current rooms.
        next_id: the next fresh room id (ids are never reused).
    """

    threshold: float = 0.5
    door_radius: float = DOOR_RADIUS
    #: only door chains that separate two regions split rooms (:func:`separating_doorways`)
    separating: bool = False
    room_map: RoomMap = field(default_factory=RoomMap)
    next_id: int = 0

    def update(self, graph: nx.Graph, doorway_probability: Mapping[int, float],
               positions: Mapping[int, np.ndarray] | None = None) -> list[RoomEvent]:
        """Recompute the rooms of place graph ``graph`` and return the events of the change.

        With ``positions`` (node -> (x, y) m), paths bypassing a doorway place within
        :attr:`door_radius` are ignored (:func:`doorway_respecting_graph`); with :attr:`separating`,
        doorway candidates that separate nothing are ordinary places.
        """
        graph, dw = _room_graph(graph, doorway_probability, self.threshold, positions, self.door_radius,
                                self.separating)
        comps = room_components(graph, dw)
        previous = {rid: r.places for rid, r in self.room_map.rooms.items()}
        kept = match_components(previous, comps)
        rooms: dict[int, frozenset[int]] = {}
        created: list[int] = []
        for k, comp in enumerate(comps):
            if k in kept:
                rid = kept[k]
            else:
                rid = self.next_id
                self.next_id += 1
                created.append(rid)
            rooms[rid] = comp
        events = self._events(previous, rooms, created)
        self.room_map = _build_map(graph, dw, rooms)
        return events

    def _events(self, previous: Mapping[int, frozenset[int]], rooms: Mapping[int, frozenset[int]],
                created: list[int]) -> list[RoomEvent]:
        old_of = {p: rid for rid, ps in previous.items() for p in ps}
        new_of = {p: rid for rid, ps in rooms.items() for p in ps}
        events: list[RoomEvent] = []
        for rid in created:
            events.append(RoomCreated(rid, rooms[rid]))
        for rid, ps in sorted(rooms.items()):
            if rid in created:
                continue
            moved = frozenset(p for p in ps if old_of.get(p) != rid)
            if moved:
                events.append(PlacesMoved(rid, moved, frozenset(old_of.get(p) for p in moved)))
        for rid, ps in sorted(previous.items()):
            gone = frozenset(p for p in ps if p not in new_of)
            if gone:
                events.append(PlacesRemoved(rid, gone))
        merged_into: dict[int, int] = {}
        for rid, ps in sorted(previous.items()):
            if rid in rooms:
                continue
            # Where did the majority of the vanished room go?
            dest = [new_of[p] for p in ps if p in new_of]
            target = None
            if dest:
                vals, counts = np.unique(dest, return_counts=True)
                cand = int(vals[np.argmax(counts)])
                if counts.max() > len(ps) / 2.0 and cand not in created:
                    target = cand
            if target is not None:
                merged_into[rid] = target
            events.append(RoomRemoved(rid, target))
        by_target: dict[int, list[int]] = {}
        for rid, tgt in merged_into.items():
            by_target.setdefault(tgt, []).append(rid)
        for tgt, absorbed in sorted(by_target.items()):
            events.append(RoomsMerged(tgt, tuple(sorted(absorbed))))
        for rid, ps in sorted(previous.items()):
            parts = sorted({new_of[p] for p in ps if p in new_of})
            # A room is split when its places now lie in several rooms, one of them new or the room gone.
            if len(parts) >= 2 and (any(part in created for part in parts) or rid not in rooms):
                events.append(RoomSplit(rid, tuple(parts)))
        return events
