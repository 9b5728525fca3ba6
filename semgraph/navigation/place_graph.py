"""The topological place graph navigation goals are planned on, and the small graph helpers.

A *place graph* is an undirected :class:`networkx.Graph` whose nodes are place ids (and optionally
placeholder ids).  Optional node attribute ``pos = (x, y)`` in metres; optional edge attribute
``length`` in metres.  :class:`semgraph.topology.TopologicalMap` is accepted too (its ``graph`` is
used; pass ``positions=tmap.positions(poses)`` to give it metric positions).

Node ids of the conceptual map are strings; graphs built by the topology layer use integers.  A
conceptual-map id ``"7"`` matches graph node ``7`` when the graph has no node ``"7"``
(:func:`graph_node`).

Edge length convention (:func:`edge_length`): the edge's ``length`` attribute if present, else the
Euclidean distance between the end nodes' ``pos`` when both have one, else 1 (one hop).  A path
length is reported in metres only when every edge on it had a metric length, otherwise in hops
(:func:`path_length`).

:func:`build_place_graph` makes a default graph from a :class:`~semgraph.conceptual.ConceptualMap`
alone so that plain JSON maps can be navigated: the places of a room form a complete graph; two
connected rooms are linked through their *representative places* (:func:`room_goal_place`), or,
when all their places have positions, through their closest pair of places (a stand-in for the
door between them); each placeholder is a node hung off the representative place of its room (or
the nearest place of its room when positions are known).  Without positions every edge is one hop.
Positions stored in the map (``Place.position``, ``Placeholder.position``) are used unless
overridden, and the map's own place graph (``ConceptualMap.place_edges``: the paths the robot
travelled, saved in map files) is added as edges of kind "path".
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from itertools import pairwise

import networkx as nx
import numpy as np

Position = tuple[float, float]

#: node attribute ``kind`` values (the same as :mod:`semgraph.topology.places`)
PLACE = "place"
PLACEHOLDER = "placeholder"


def as_graph(place_graph) -> nx.Graph:
    """The networkx graph of ``place_graph`` (an ``nx.Graph`` or an object with a ``graph`` attribute)."""
    if isinstance(place_graph, nx.Graph):
        return place_graph
    g = getattr(place_graph, "graph", None)
    if isinstance(g, nx.Graph):
        return g
    raise TypeError(f"place_graph must be a networkx.Graph or a TopologicalMap, got {type(place_graph).__name__}")


def graph_node(graph: nx.Graph, ident: Hashable) -> Hashable | None:
    """The node of ``graph`` that ``ident`` names (``"7"`` also matches node ``7``), or ``None``."""
    if ident in graph:
        return ident
    if isinstance(ident, str):
        s = ident.strip()
        if s.lstrip("-").isdigit() and int(s) in graph:
            return int(s)
    elif isinstance(ident, (int, np.integer)) and str(int(ident)) in graph:
        return str(int(ident))
    return None


def _as_position(value, where: str) -> Position:
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.shape[0] < 2 or not np.all(np.isfinite(a[:2])):
        raise ValueError(f"position of {where} must be finite (x, y) metres, got {value!r}")
    return float(a[0]), float(a[1])


def node_positions(graph: nx.Graph, positions: Mapping[Hashable, Sequence[float]] | None = None) -> dict:
    """Node -> ``(x, y)``: the nodes' ``pos`` attributes, overridden by ``positions`` (whose keys are
    matched with :func:`graph_node`; keys naming no node are kept as they are)."""
    out: dict = {}
    for n, d in graph.nodes(data=True):
        if d.get("pos") is not None:
            out[n] = _as_position(d["pos"], f"node {n!r}")
    for k, v in (positions or {}).items():
        node = graph_node(graph, k)
        out[k if node is None else node] = _as_position(v, f"{k!r}")
    return out


def edge_length(graph: nx.Graph, u, v, pos: Mapping | None = None) -> tuple[float, bool]:
    """``(length, metric)`` of edge ``(u, v)``: ``length`` attribute, else Euclidean distance of the
    end positions (metres), else 1 hop (``metric`` False)."""
    d = graph.edges[u, v]
    if d.get("length") is not None:
        return float(d["length"]), True
    pos = pos or {}
    if u in pos and v in pos:
        return float(np.hypot(pos[u][0] - pos[v][0], pos[u][1] - pos[v][1])), True
    return 1.0, False


def path_length(graph: nx.Graph, path: Sequence, pos: Mapping | None = None) -> tuple[float, str]:
    """Length of a node path and its unit: ``"m"`` when every edge is metric, else ``"hops"`` (the
    number of edges)."""
    if len(path) < 2:
        return 0.0, ("m" if path and path[0] in (pos or {}) else "hops")
    total, metric = 0.0, True
    for u, v in pairwise(path):
        length, m = edge_length(graph, u, v, pos)
        total += length
        metric &= m
    return (total, "m") if metric else (float(max(len(path) - 1, 0)), "hops")


def weighted_graph(graph: nx.Graph, pos: Mapping | None = None) -> nx.Graph:
    """A copy of ``graph`` with every edge's ``weight`` = :func:`edge_length` (for shortest paths)."""
    g = nx.Graph()
    g.add_nodes_from(graph.nodes)
    for u, v in graph.edges:
        g.add_edge(u, v, weight=edge_length(graph, u, v, pos)[0])
    return g


def shortest_paths_from(graph: nx.Graph, start, pos: Mapping | None = None) -> tuple[dict, dict]:
    """``(distances, paths)`` from ``start`` to every reachable node (Dijkstra on :func:`edge_length`;
    on an all-hop graph that is breadth-first order)."""
    g = weighted_graph(graph, pos)
    dist, paths = nx.single_source_dijkstra(g, start, weight="weight")
    return dist, paths


def room_places(graph: nx.Graph, cmap, room: str) -> list:
    """Graph nodes of the places of ``room`` (in the room's place order; places not in the graph skipped)."""
    out = []
    for p in cmap.rooms[room].places:
        node = graph_node(graph, p)
        if node is not None:
            out.append(node)
    return out


def room_goal_place(graph: nx.Graph, cmap, room: str, pos: Mapping | None = None):
    """The goal place of a room: with positions for all of its places, the place closest to their
    centroid; otherwise the place of highest closeness centrality within the room's induced subgraph
    (ties: the first in the room's place order).  ``None`` when the room has no place in the graph."""
    nodes = room_places(graph, cmap, room)
    if not nodes:
        return None
    pos = pos or {}
    if all(n in pos for n in nodes):
        xy = np.array([pos[n] for n in nodes], dtype=float)
        d = np.linalg.norm(xy - xy.mean(axis=0), axis=1)
        return nodes[int(np.argmin(d))]
    sub = graph.subgraph(nodes)
    if sub.number_of_edges() == 0:
        return nodes[0]
    cent = nx.closeness_centrality(weighted_graph(sub, pos), distance="weight")
    best = max(cent[n] for n in nodes)
    return next(n for n in nodes if cent[n] >= best - 1e-12)


def build_place_graph(cmap, positions: Mapping[Hashable, Sequence[float]] | None = None) -> nx.Graph:
    """A default place graph from a conceptual map (see the module docstring).

    Args:
        cmap: a :class:`~semgraph.conceptual.ConceptualMap`.
        positions: optional ``{place or placeholder id: (x, y)}`` in metres, stored as ``pos``.

    Nodes carry ``kind`` ("place" / "placeholder"), ``room`` and ``pos`` when known; edges carry
    ``kind``: "room" (within a room), "connection" (between connected rooms) or "frontier"
    (place -> placeholder).
    """
    g = nx.Graph()
    stored = {pid: pl.position for pid, pl in cmap.places.items() if getattr(pl, "position", None) is not None}
    stored.update({hid: h.position for hid, h in cmap.placeholders.items() if getattr(h, "position", None) is not None})
    positions = {**{k: _as_position(v, f"{k!r}") for k, v in stored.items()},
                 **{str(k): _as_position(v, f"{k!r}") for k, v in (positions or {}).items()}}
    for pid, pl in cmap.places.items():
        g.add_node(pid, kind=PLACE, room=pl.room)
        if pid in positions:
            g.nodes[pid]["pos"] = positions[pid]
    reps = {}
    for rid, room in cmap.rooms.items():
        ps = list(room.places)
        for i, a in enumerate(ps):
            for b in ps[i + 1:]:
                g.add_edge(a, b, kind="room")
        reps[rid] = room_goal_place(g, cmap, rid, positions)
    for conn in sorted(sorted(c) for c in cmap.connections):
        a, b = reps.get(conn[0]), reps.get(conn[1])
        pa, pb = cmap.rooms[conn[0]].places, cmap.rooms[conn[1]].places
        if pa and pb and all(p in positions for p in [*pa, *pb]):
            xa = np.array([positions[p] for p in pa])
            xb = np.array([positions[p] for p in pb])
            i, j = np.unravel_index(np.argmin(np.linalg.norm(xa[:, None] - xb[None], axis=2)), (len(pa), len(pb)))
            a, b = pa[int(i)], pb[int(j)]
        if a is not None and b is not None:
            g.add_edge(a, b, kind="connection")
    for hid, h in cmap.placeholders.items():
        g.add_node(hid, kind=PLACEHOLDER, room=h.room)
        anchor = reps.get(h.room)
        if hid in positions:
            g.nodes[hid]["pos"] = positions[hid]
            nodes = [p for p in cmap.rooms[h.room].places if p in positions]
            if nodes:
                xy = np.array([positions[p] for p in nodes])
                anchor = nodes[int(np.argmin(np.linalg.norm(xy - np.array(positions[hid]), axis=1)))]
        if anchor is not None:
            g.add_edge(anchor, hid, kind="frontier")
    # the map's own place graph (paths the robot travelled, place -- placeholder links)
    for edge in getattr(cmap, "place_edges", ()):
        a, b = sorted(edge)
        if a in g and b in g and not g.has_edge(a, b):
            g.add_edge(a, b, kind="path")
    return g


def placeholder_anchor(graph: nx.Graph, cmap, ph: str, pos: Mapping | None = None):
    """Where a placeholder is reached in ``graph``: its own node if the graph has one, else the place of
    its room nearest to it (positions known) or the room's goal place; ``None`` if nothing fits."""
    node = graph_node(graph, ph)
    if node is not None:
        return node
    room = cmap.placeholders[ph].room
    pos = pos or {}
    nodes = room_places(graph, cmap, room)
    if ph in pos and nodes and all(n in pos for n in nodes):
        xy = np.array([pos[n] for n in nodes])
        return nodes[int(np.argmin(np.linalg.norm(xy - np.array(pos[ph]), axis=1)))]
    return room_goal_place(graph, cmap, room, pos)
