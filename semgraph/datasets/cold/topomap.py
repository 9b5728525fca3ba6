"""COLD topological maps: place nodes (``nodes.dat``), their rooms (``rooms.dat``), the place graph.

Part of :mod:`semgraph.datasets.cold` (frames and file layout in its docstring).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from semgraph.config import DataNotFoundError
from semgraph.datasets import DatasetFormatError
from semgraph.datasets.cold.layout import _building, parse_room_id, sequence_dir

if TYPE_CHECKING:  # pragma: no cover
    import networkx as nx


_N_FIELDS = 34


_N_VIEWS = 8


@dataclass(frozen=True)
class ColdNode:
    """One place node of ``nodes.dat``.  All coordinates are metres in the map frame (see module doc).

    ``neighbours`` holds ``(neighbour id, edge weight, view index)`` for the view sectors that have an edge;
    view 0 points along +x and views go counter-clockwise in 45° steps (7 = -45°).  The weight is GraphSPN's
    "affordance", correlated with but not equal to the distance between the nodes.
    """

    id: int
    is_placeholder: bool
    x: float
    y: float
    pose_x: float
    pose_y: float
    anchor_x: float
    anchor_y: float
    category: str
    timestamp: float
    neighbours: tuple[tuple[int, float, int], ...]

    @property
    def xy(self) -> tuple[float, float]:
        return (self.x, self.y)


def _parse_nodes(path: Path) -> dict[int, ColdNode]:
    nodes: dict[int, ColdNode] = {}
    try:
        text = path.read_text()
    except FileNotFoundError as exc:
        raise DataNotFoundError(f"{path} does not exist") from exc
    for lineno, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split()
        if len(parts) != _N_FIELDS:
            raise DatasetFormatError(f"expected {_N_FIELDS} fields, got {len(parts)}", path, lineno)
        try:
            nid = int(parts[0])
            flag = int(parts[1])
            x, y, px, py, ax, ay = (float(v) for v in parts[2:8])
            code = parts[8]
            ts = float(parts[9])
            neigh = []
            views_seen = set()
            for k in range(_N_VIEWS):
                n, w, v = int(parts[10 + 3 * k]), float(parts[11 + 3 * k]), int(parts[12 + 3 * k])
                if not 0 <= v < _N_VIEWS:
                    raise DatasetFormatError(f"view index {v} outside 0..7 in triple {k}", path, lineno)
                if v in views_seen:
                    raise DatasetFormatError(f"view index {v} appears twice", path, lineno)
                views_seen.add(v)
                if n >= 0:
                    neigh.append((n, w, v))
                elif n != -1:
                    raise DatasetFormatError(f"negative neighbour id {n} (only -1 means 'no edge')", path, lineno)
        except DatasetFormatError:
            raise
        except ValueError as exc:
            raise DatasetFormatError(f"cannot parse number ({exc})", path, lineno) from None
        if flag not in (0, 1):
            raise DatasetFormatError(f"placeholder flag must be 0 or 1, got {flag}", path, lineno)
        if not all(math.isfinite(v) for v in (x, y, px, py, ax, ay)):
            raise DatasetFormatError("non-finite coordinate", path, lineno)
        if nid in nodes:
            raise DatasetFormatError(f"duplicate node id {nid}", path, lineno)
        nodes[nid] = ColdNode(nid, bool(flag), x, y, px, py, ax, ay, code, ts, tuple(neigh))
    if not nodes:
        raise DatasetFormatError("no nodes", path)
    return nodes


def _parse_rooms(path: Path, nodes: dict[int, ColdNode]) -> dict[int, str]:
    out: dict[int, str] = {}
    try:
        text = path.read_text()
    except FileNotFoundError as exc:
        raise DataNotFoundError(f"{path} does not exist") from exc
    for lineno, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split()
        if len(parts) != 2:
            raise DatasetFormatError(f"expected 'node_id room_id', got {len(parts)} fields", path, lineno)
        try:
            nid = int(parts[0])
            parse_room_id(parts[1])
        except ValueError as exc:
            raise DatasetFormatError(str(exc), path, lineno) from None
        if nid not in nodes:
            raise DatasetFormatError(f"node {nid} is not in nodes.dat", path, lineno)
        if nid in out:
            raise DatasetFormatError(f"node {nid} assigned to a room twice", path, lineno)
        out[nid] = parts[1]
    missing = sorted(set(nodes) - set(out))
    if missing:
        raise DatasetFormatError(f"{len(missing)} nodes of nodes.dat have no room (first: {missing[:5]})", path)
    return out


@dataclass
class ColdTopoMap:
    """A COLD topological map: place nodes, their rooms and the place graph.

    ``nodes`` maps node id -> :class:`ColdNode`; ``node_room`` maps node id -> room id (``"4-CR-1"``).
    Coordinates are metres in the map frame of the matching ground truth (:func:`groundtruth_key`).
    """

    building: str
    sequence: str
    path: Path
    nodes: dict[int, ColdNode]
    node_room: dict[int, str]
    #: Number of directed neighbour entries whose reverse entry is missing in ``nodes.dat`` (the graph
    #: is symmetrised anyway; the source data has a few such one-sided edges).
    n_one_sided_edges: int = 0

    # ---- place graph -------------------------------------------------------------------------
    @cached_property
    def graph(self) -> nx.Graph:
        """Undirected place graph (networkx).  Node attributes: ``x, y`` (m), ``category``, ``room``,
        ``placeholder``; edge attributes: ``weight`` (affordance; the mean when both ends list the edge)."""
        import networkx as nx

        g = nx.Graph()
        for n in self.nodes.values():
            g.add_node(n.id, x=n.x, y=n.y, category=n.category, room=self.node_room[n.id], placeholder=n.is_placeholder)
        for n in self.nodes.values():
            for m, w, _v in n.neighbours:
                if g.has_edge(n.id, m):
                    d = g.edges[n.id, m]
                    d["weight"] = 0.5 * (d["weight"] + w)
                else:
                    g.add_edge(n.id, m, weight=w)
        return g

    def node_ids(self, include_placeholders: bool = True) -> list[int]:
        """Sorted node ids (optionally without placeholders)."""
        return sorted(i for i, n in self.nodes.items() if include_placeholders or not n.is_placeholder)

    def positions(self, include_placeholders: bool = True) -> np.ndarray:
        """``(N, 2)`` node positions (x, y) in metres, in the order of :meth:`node_ids`."""
        ids = self.node_ids(include_placeholders)
        return np.array([[self.nodes[i].x, self.nodes[i].y] for i in ids], dtype=float).reshape(-1, 2)

    # ---- rooms -------------------------------------------------------------------------------
    def rooms(self, include_placeholders: bool = True) -> dict[str, set[int]]:
        """Room id -> set of node ids."""
        out: dict[str, set[int]] = {}
        for nid, rid in self.node_room.items():
            if include_placeholders or not self.nodes[nid].is_placeholder:
                out.setdefault(rid, set()).add(nid)
        return out

    @staticmethod
    def room_category(room_id: str) -> str:
        """Category code of a room id: ``"4-CR-1"`` -> ``"CR"``."""
        return parse_room_id(room_id).category

    @staticmethod
    def room_floor(room_id: str) -> int:
        """Floor / part number of a room id: ``"4-CR-1"`` -> ``4``."""
        return parse_room_id(room_id).floor

    def room_graph(
        self,
        merge_doorways: bool = False,
        include_placeholders: bool = True,
        exclude: Iterable[str] = ("UN",),
    ) -> nx.Graph:
        """Room adjacency graph: rooms are adjacent when a place edge joins nodes of the two rooms.

        With ``merge_doorways=False`` doorway rooms (``DW``) stay nodes of the graph; with ``True`` they are
        removed and the rooms they join are connected directly (rooms "connected via doorway rooms"; chains
        of doorways are followed).  Rooms whose category is in ``exclude`` (default the ``UN`` catch-all
        room) are left out.  Node attributes: ``category``, ``floor``, ``nodes`` (set of node ids); edge
        attributes: ``n_edges`` (number of place edges joining the two rooms, 0 for doorway-merged links)
        and ``via`` (set of doorway room ids, only with ``merge_doorways``).
        """
        import networkx as nx

        exclude = set(exclude)
        g = nx.Graph()
        for rid, ids in self.rooms(include_placeholders).items():
            r = parse_room_id(rid)
            if r.category in exclude:
                continue
            g.add_node(rid, category=r.category, floor=r.floor, nodes=set(ids))
        pg = self.graph
        for a, b in pg.edges():
            if not include_placeholders and (self.nodes[a].is_placeholder or self.nodes[b].is_placeholder):
                continue
            ra, rb = self.node_room[a], self.node_room[b]
            if ra == rb or ra not in g or rb not in g:
                continue
            if g.has_edge(ra, rb):
                g.edges[ra, rb]["n_edges"] += 1
            else:
                g.add_edge(ra, rb, n_edges=1)
        if not merge_doorways:
            return g
        doors = [r for r, d in g.nodes(data=True) if d["category"] == "DW"]
        merged = g.subgraph([r for r in g if r not in set(doors)]).copy()
        for e in merged.edges:
            merged.edges[e].setdefault("via", set())
        door_graph = g.subgraph(doors)
        for comp in nx.connected_components(door_graph):
            ends = sorted({n for d in comp for n in g.neighbors(d) if n not in comp})
            for i, a in enumerate(ends):
                for b in ends[i + 1 :]:
                    if merged.has_edge(a, b):
                        merged.edges[a, b]["via"] |= set(comp)
                    else:
                        merged.add_edge(a, b, n_edges=0, via=set(comp))
        return merged


def load_topomap(seq_dir_or_building: str | Path, sequence: str | None = None) -> ColdTopoMap:
    """Load a COLD topological map.

    ``load_topomap(path_to_seq_dir)`` or ``load_topomap("Stockholm", "floor4_cloudy_a1")``.
    Reads ``nodes.dat`` and ``rooms.dat`` (``topo_map.yaml`` holds the same graph; see :func:`load_topo_map_yaml`).
    Raises :class:`DatasetFormatError` naming file and line on a malformed line, and
    :class:`DataNotFoundError` when a file is missing.
    """
    if sequence is None:
        d = Path(seq_dir_or_building)
        if not d.is_dir():
            raise DataNotFoundError(f"{d} is not a COLD sequence folder")
        building, seq = d.parent.name, d.name
    else:
        d = sequence_dir(str(seq_dir_or_building), sequence)
        building, seq = _building(str(seq_dir_or_building)), sequence
    nodes = _parse_nodes(d / "nodes.dat")
    node_room = _parse_rooms(d / "rooms.dat", nodes)
    directed = {(n.id, m) for n in nodes.values() for m, _w, _v in n.neighbours}
    for a, b in directed:
        if b not in nodes:
            raise DatasetFormatError(f"node {a} lists neighbour {b}, which is not a node", d / "nodes.dat")
    one_sided = sum(1 for a, b in directed if (b, a) not in directed)
    return ColdTopoMap(building, seq, d, nodes, node_room, one_sided)


def _topo_yaml_loader():
    """A safe YAML loader that also understands the two ROS tags of ``topo_map.yaml`` (and nothing else):
    ``!!python/tuple`` -> tuple, ``!!python/object/new:geometry_msgs.msg._Pose2D.Pose2D`` -> ``(x, y, theta)``."""
    import yaml

    base = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

    class TopoMapLoader(base):  # type: ignore[misc, valid-type]
        pass

    def tuple_ctor(loader, node):
        return tuple(loader.construct_sequence(node, deep=True))

    def pose_ctor(loader, node):
        data = loader.construct_mapping(node, deep=True)
        state = data.get("state")
        if not isinstance(state, (list, tuple)) or len(state) != 3:
            raise yaml.constructor.ConstructorError(None, None, "Pose2D needs 'state: [x, y, theta]'", node.start_mark)
        return tuple(float(v) for v in state)

    TopoMapLoader.add_constructor("tag:yaml.org,2002:python/tuple", tuple_ctor)
    TopoMapLoader.add_constructor("tag:yaml.org,2002:python/object/new:geometry_msgs.msg._Pose2D.Pose2D", pose_ctor)
    return TopoMapLoader


def load_topo_map_yaml(path: str | Path) -> dict[int, dict]:
    """Read a GraphSPN ``topo_map.yaml`` (the same graph as ``nodes.dat``, with 8 views per node).

    Returns node id -> ``{"placeholder": bool, "pose": (x, y, theta), "anchor": (x, y, theta),
    "edges": [(neighbour id, weight), ...], "views": [dict, ...]}`` (metres / radians, map frame).  Only the
    two ROS tags of these files are accepted (no ``yaml.unsafe_load``); anything else raises
    :class:`DatasetFormatError`.
    """
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError as exc:
        raise DataNotFoundError(f"{path} does not exist") from exc
    try:
        data = yaml.load(text, Loader=_topo_yaml_loader())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise DatasetFormatError(f"invalid topo_map YAML: {getattr(exc, 'problem', exc)}", path,
                                 mark.line + 1 if mark else None) from None
    if not isinstance(data, dict) or not isinstance(data.get("nodes"), list):
        raise DatasetFormatError("expected a mapping with a 'nodes' list", path)
    out: dict[int, dict] = {}
    for k, n in enumerate(data["nodes"]):
        try:
            nid = int(n["id"])
            out[nid] = {
                "placeholder": bool(n.get("placeholder", 0)),
                "pose": tuple(n["pose"]),
                "anchor": tuple(n["anchor_pose"]),
                "edges": [(int(e[0]), float(e[1])) for e in (n.get("edges") or [])],
                "views": list(n.get("views") or []),
            }
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise DatasetFormatError(f"node #{k}: malformed entry ({exc!r})", path) from None
    return out
