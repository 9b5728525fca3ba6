"""COLD topological maps and ground truth in the GraphSPN layout (``<data>/cold``).

Files (see the *cold* section of ``../shared/data/README.md``)::

    cold/cold-topomaps/<building>/<seq>/nodes.dat    one place node per line (34 fields)
    cold/cold-topomaps/<building>/<seq>/rooms.dat    "node_id room_id" per line
    cold/cold-groundtruth/<building>/groundtruth/<map>/{labels.json,map.png,map.yaml}

Any building folder of this layout works (Stockholm and Saarbrücken ship; :func:`list_buildings`
finds the others); the sequence -> map naming is read from the folders (:func:`groundtruth_key`).
    cold/categories/{full,simple,binary,six_stockholm,seven_stockholm,ten_stockholm}.yaml

Coordinate frames (verified on the real data, see ``tests/test_datasets_cold.py``):

* **Map frame** -- metres, x to the right, y up.  The node coordinates of ``nodes.dat`` (node x, y; label
  pose x, y; anchor x, y), the room outlines of ``labels.json`` and the ``origin`` of ``map.yaml`` are
  all in this one frame, per ground-truth map (``floorN`` for Stockholm, ``seqN`` for Saarbrücken).
* **Image frame** -- ``map.png`` pixels ``(row, col)``, ROS map_server convention: ``origin`` is the
  world position of the *lower-left* pixel, so ``col = (x - origin_x) / resolution`` and
  ``row = (H - 1) - (y - origin_y) / resolution`` (image row 0 is the top = the largest y).
  Pixel values follow map_server with ``negate: 0``: occupancy ``p = (255 - v) / 255``; free when
  ``p < free_thresh`` (254 in these maps), occupied when ``p > occupied_thresh`` (0), unknown otherwise (205).

Room ids are ``<floor>-<category code>-<n>`` (``4-CR-1``, ``6-DW-3``, ``0-EV-1``); doorways are rooms of
their own (category ``DW``).  ``0-UN-0`` collects nodes without a room.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from semgraph.config import DataNotFoundError, require_data
from semgraph.datasets import DatasetFormatError

if TYPE_CHECKING:  # pragma: no cover
    import networkx as nx

__all__ = [
    "BUILDINGS",
    "CODE_NAMES",
    "ColdCategories",
    "ColdGroundTruth",
    "ColdNode",
    "ColdRoom",
    "ColdTopoMap",
    "RoomId",
    "assemble_outline",
    "groundtruth_key",
    "list_buildings",
    "list_groundtruth",
    "list_sequences",
    "load_categories",
    "load_groundtruth",
    "load_topo_map_yaml",
    "load_topomap",
    "parse_room_id",
    "sequence_dir",
]

#: The building folders of the shared data (Freiburg is held out).  Any other folder of the COLD
#: layout under the data root works too (:func:`list_buildings`).
BUILDINGS = ("Stockholm", "Saarbrucken")

#: Human-readable names of the COLD place / room category codes (from the comments of ``full.yaml``
#: and the COLD documentation).
CODE_NAMES: dict[str, str] = {
    "OC": "occluded",
    "DW": "doorway",
    "CR": "corridor",
    "AT": "anteroom",
    "ST": "stairs",
    "EV": "elevator",
    "1PO": "one-person office",
    "2PO": "two-person office",
    "PRO": "professor's office",
    "MPO": "multi-person office",
    "LO": "large office",
    "OF": "office",
    "LAB": "lab",
    "RL": "robot lab",
    "LR": "living room",
    "TR": "terminal room",
    "BA": "bathroom",
    "KT": "kitchen",
    "MR": "meeting room",
    "LMR": "large meeting room",
    "CF": "conference room",
    "UT": "utility room",
    "WS": "workshop",
    "PT": "printer room",
    "PA": "printer area",
    "UN": "unknown",
}

_N_FIELDS = 34
_N_VIEWS = 8


# --------------------------------------------------------------------------------------------------
# paths


def _fold(name: str) -> str:
    """Case- and accent-folded building name (``"Saarbrücken"`` / ``"saarbruecken"`` -> ``"saarbrucken"``)."""
    import unicodedata

    key = str(name).strip().lower().replace("ue", "u").replace("oe", "o").replace("ae", "a")
    key = unicodedata.normalize("NFKD", key)
    return "".join(c for c in key if not unicodedata.combining(c))


def list_buildings() -> list[str]:
    """Building folders of the COLD layout under the data root: every folder of ``cold/cold-topomaps``
    holding at least one ``<sequence>/nodes.dat``, or of ``cold/cold-groundtruth`` holding a
    ``groundtruth`` folder (sorted).  Empty when the data is absent."""
    from semgraph.config import data_root

    root = data_root()
    if root is None:
        return []
    out = set()
    topo, gt = root / "cold" / "cold-topomaps", root / "cold" / "cold-groundtruth"
    if topo.is_dir():
        out |= {p.name for p in topo.iterdir() if p.is_dir() and any((q / "nodes.dat").is_file() for q in p.iterdir() if q.is_dir())}
    if gt.is_dir():
        out |= {p.name for p in gt.iterdir() if (p / "groundtruth").is_dir()}
    return sorted(out)


def _building(name: str) -> str:
    """The folder name of a COLD building, matched case- and accent-insensitively against the folders
    found under the data root (:func:`list_buildings`; the two shipped names when the data is absent)."""
    found = list_buildings() or list(BUILDINGS)
    key = _fold(name)
    for b in found:
        if _fold(b) == key:
            return b
    raise ValueError(f"unknown COLD building {name!r}; found under the data root: {', '.join(found)}")


def list_sequences(building: str) -> list[str]:
    """Sorted names of the topological-map sequences of ``building`` (any folder of the COLD layout).

    >>> list_sequences("Stockholm")[:2]    # doctest: +SKIP
    ['floor4_cloudy_a1', 'floor4_cloudy_a2']
    """
    root = require_data("cold", "cold-topomaps", _building(building))
    return sorted(p.name for p in root.iterdir() if p.is_dir() and (p / "nodes.dat").is_file())


def sequence_dir(building: str, sequence: str) -> Path:
    """Folder ``cold/cold-topomaps/<building>/<sequence>`` (raises :class:`DataNotFoundError` if absent)."""
    return require_data("cold", "cold-topomaps", _building(building), str(sequence))


def _maps_or_none(building: str) -> list[str] | None:
    try:
        return list_groundtruth(building)
    except DataNotFoundError:
        return None


def groundtruth_key(building: str, floor_or_seq: str | int) -> str:
    """Name of the ground-truth map of a floor, map number or sequence name, found from the data.

    The map of a sequence is the ground-truth folder whose name is the sequence name or its prefix up to
    an underscore (``floor6_base_cloudy_a1`` -> ``floor6``, ``seq3_sunny2`` -> ``seq3``, ``lab_part1_run2``
    -> ``lab_part1`` when that folder exists); a bare number ``n`` (or ``"4"``, ``"floor4"``) names the
    map whose name ends in that number.  Without the data on disk the shipped buildings' conventions
    (``floorN`` for Stockholm, ``seqN`` for Saarbrücken) are used.
    """
    b = _building(building)
    s = str(floor_or_seq).strip()
    maps = _maps_or_none(b)
    if maps is None:  # no data: the two shipped buildings' naming
        prefix = "floor" if b == "Stockholm" else "seq"
        maps = [f"{prefix}{i}" for i in range(1, 10)]
    if s in maps:
        return s
    parts = s.split("_")
    for k in range(len(parts) - 1, 0, -1):
        head = "_".join(parts[:k])
        if head in maps:
            return head
    m = re.fullmatch(r"[A-Za-z]*(\d+)(?:_.*)?", s)
    if m:
        hits = [g for g in maps if re.fullmatch(rf"[A-Za-z_]*0*{int(m.group(1))}", g)]
        if len(hits) == 1:
            return hits[0]
    raise ValueError(f"cannot tell the {b} ground-truth map from {floor_or_seq!r}; maps: {', '.join(maps)}")


def list_groundtruth(building: str) -> list[str]:
    """Sorted ground-truth map names of ``building`` (``floor4`` ... / ``seq1`` ...)."""
    root = require_data("cold", "cold-groundtruth", _building(building), "groundtruth")
    return sorted(p.name for p in root.iterdir() if (p / "labels.json").is_file())


# --------------------------------------------------------------------------------------------------
# room ids


@dataclass(frozen=True)
class RoomId:
    """A parsed COLD room id ``<floor>-<category>-<index>``, e.g. ``4-CR-1`` -> floor 4, category ``CR``, index 1."""

    floor: int
    category: str
    index: int

    def __str__(self) -> str:
        return f"{self.floor}-{self.category}-{self.index}"


_ROOM_RE = re.compile(r"(\d+)-([A-Z0-9]+)-(\d+)")


def parse_room_id(room_id: str) -> RoomId:
    """Parse ``"4-CR-1"`` into :class:`RoomId` ``(floor=4, category="CR", index=1)``; :class:`ValueError` if malformed."""
    m = _ROOM_RE.fullmatch(str(room_id).strip())
    if not m:
        raise ValueError(f"malformed COLD room id {room_id!r} (expected <floor>-<CODE>-<n>, e.g. 4-CR-1)")
    return RoomId(int(m.group(1)), m.group(2), int(m.group(3)))


# --------------------------------------------------------------------------------------------------
# topological maps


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


# --------------------------------------------------------------------------------------------------
# ground truth


@dataclass(frozen=True)
class ColdRoom:
    """A ground-truth room: ``polygon`` is ``(N, 2)`` vertices in metres (map frame), ordered along the outline
    (the closing vertex is not repeated)."""

    id: str
    polygon: np.ndarray
    category: str
    floor: int

    def contains(self, xy) -> np.ndarray:
        """Boolean ``(M,)``: which of the ``(M, 2)`` points lie inside (or on) the polygon."""
        from matplotlib.path import Path as MplPath

        pts = np.atleast_2d(np.asarray(xy, dtype=float))
        return MplPath(self.polygon).contains_points(pts, radius=1e-9)

    @property
    def area(self) -> float:
        """Polygon area in m² (shoelace)."""
        x, y = self.polygon[:, 0], self.polygon[:, 1]
        return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def assemble_outline(segments, tol: float = 0.05, where: str = "outline") -> np.ndarray:
    """Order line segments ``[[x1, y1, z], [x2, y2, z]]`` into a polygon ``(N, 2)`` (metres).

    Segments are chained end-to-start (a segment may also be reversed) by nearest endpoint; the labels
    of COLD leave small gaps (a few cm) between the last and the first segment, which ``tol`` (m) is not
    applied to: the polygon is simply closed.  Chaining gaps larger than ``max(tol, 10 %`` of the outline's
    extent``)`` raise :class:`ValueError` naming ``where``.
    """
    segs = np.asarray(segments, dtype=float)
    if segs.ndim != 3 or segs.shape[1] != 2 or segs.shape[2] < 2:
        raise ValueError(f"{where}: expected a list of segments [[x1,y1,z],[x2,y2,z]], got shape {segs.shape}")
    segs = segs[:, :, :2]
    if len(segs) < 3:
        raise ValueError(f"{where}: a polygon needs at least 3 segments, got {len(segs)}")
    extent = float(np.ptp(segs.reshape(-1, 2), axis=0).max())
    limit = max(tol, 0.1 * extent)
    remaining = list(range(1, len(segs)))
    order = [segs[0]]
    while remaining:
        end = order[-1][1]
        starts = np.array([segs[i][0] for i in remaining])
        ends = np.array([segs[i][1] for i in remaining])
        ds = np.linalg.norm(starts - end, axis=1)
        de = np.linalg.norm(ends - end, axis=1)
        k_s, k_e = int(ds.argmin()), int(de.argmin())
        if ds[k_s] <= de[k_e]:
            k, seg, gap = k_s, segs[remaining[k_s]], ds[k_s]
        else:
            k, seg, gap = k_e, segs[remaining[k_e]][::-1], de[k_e]
        if gap > limit:
            raise ValueError(f"{where}: segments do not form a chain (gap of {gap:.2f} m)")
        order.append(seg)
        remaining.pop(k)
    return np.array([s[0] for s in order], dtype=float)


@dataclass
class ColdGroundTruth:
    """Ground truth of one COLD map (``floorN`` / ``seqN``).

    * ``map_image`` -- ``(H, W)`` uint8 occupancy grid from ``map.png`` (``map.yaml`` names ``map.pgm``, which
      is absent; ``map.png`` is the same grid).
    * ``resolution`` -- metres per pixel; ``origin`` -- ``(x, y, yaw)`` of the lower-left pixel in the map frame.
    * ``rooms`` -- room id -> :class:`ColdRoom` (polygons in metres, map frame).

    See the module docstring for the frame conventions; :meth:`world_to_pixel` implements them.
    """

    building: str
    key: str
    path: Path
    map_image: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    rooms: dict[str, ColdRoom]
    free_thresh: float = 0.196
    occupied_thresh: float = 0.65
    negate: bool = False

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.map_image.shape[:2])  # type: ignore[return-value]

    def world_to_pixel(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """``(M, 2)`` map-frame points (m) -> integer ``(rows, cols)`` of ``map_image`` (not clipped)."""
        pts = np.atleast_2d(np.asarray(xy, dtype=float))
        h = self.map_image.shape[0]
        cols = np.floor((pts[:, 0] - self.origin[0]) / self.resolution).astype(int)
        rows = (h - 1) - np.floor((pts[:, 1] - self.origin[1]) / self.resolution).astype(int)
        return rows, cols

    def pixel_to_world(self, rows, cols) -> np.ndarray:
        """Pixel centres ``(rows, cols)`` -> ``(M, 2)`` map-frame points in metres."""
        rows = np.asarray(rows, dtype=float)
        cols = np.asarray(cols, dtype=float)
        h = self.map_image.shape[0]
        x = self.origin[0] + (cols + 0.5) * self.resolution
        y = self.origin[1] + ((h - 1 - rows) + 0.5) * self.resolution
        return np.stack([x, y], axis=-1).reshape(-1, 2)

    def occupancy(self) -> np.ndarray:
        """``(H, W)`` float occupancy probability per pixel, map_server convention."""
        v = self.map_image.astype(float) / 255.0
        return v if self.negate else 1.0 - v

    def free_mask(self) -> np.ndarray:
        """``(H, W)`` bool, pixels with occupancy below ``free_thresh``."""
        return self.occupancy() < self.free_thresh

    def occupied_mask(self) -> np.ndarray:
        """``(H, W)`` bool, pixels with occupancy above ``occupied_thresh``."""
        return self.occupancy() > self.occupied_thresh

    def is_free(self, xy) -> np.ndarray:
        """Boolean ``(M,)``: points (m) that fall on free pixels (False outside the image)."""
        rows, cols = self.world_to_pixel(xy)
        h, w = self.map_image.shape[:2]
        ok = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        out = np.zeros(len(rows), dtype=bool)
        v = self.map_image[rows[ok], cols[ok]].astype(float) / 255.0
        occ = v if self.negate else 1.0 - v
        out[ok] = occ < self.free_thresh
        return out

    def room_at(self, xy) -> list[str | None]:
        """Room id containing each of the ``(M, 2)`` points, or ``None`` (doorway rooms win over the rooms they
        overlap, since they are the smaller polygons)."""
        pts = np.atleast_2d(np.asarray(xy, dtype=float))
        out: list[str | None] = [None] * len(pts)
        best = np.full(len(pts), np.inf)
        for rid, room in self.rooms.items():
            inside = room.contains(pts)
            area = room.area
            for i in np.nonzero(inside & (area < best))[0]:
                out[i] = rid
                best[i] = area
        return out

    def room_graph(self, touch_tol: float = 0.15) -> nx.Graph:
        """Rooms adjacent when their polygons come within ``touch_tol`` metres of each other (doorway rooms
        included).  This is *geometric* adjacency: rooms sharing a wall are linked too, so use
        :meth:`ColdTopoMap.room_graph` for connectivity through doors.  Node attributes ``category``, ``floor``."""
        import networkx as nx

        g = nx.Graph()
        for rid, r in self.rooms.items():
            g.add_node(rid, category=r.category, floor=r.floor)
        ids = sorted(self.rooms)
        for i, a in enumerate(ids):
            for b in ids[i + 1 :]:
                if _polygon_distance(self.rooms[a].polygon, self.rooms[b].polygon) <= touch_tol:
                    g.add_edge(a, b)
        return g


def _polygon_distance(p: np.ndarray, q: np.ndarray) -> float:
    """Smallest distance (m) between the boundaries of two polygons, 0 when they overlap."""
    from matplotlib.path import Path as MplPath

    if MplPath(p).contains_points(q).any() or MplPath(q).contains_points(p).any():
        return 0.0

    def seg_point(a, b, pts):
        ab = b - a
        t = np.clip(((pts - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        return np.linalg.norm(pts - (a + t[:, None] * ab), axis=1).min()

    best = np.inf
    for poly, other in ((p, q), (q, p)):
        for i in range(len(poly)):
            best = min(best, seg_point(poly[i], poly[(i + 1) % len(poly)], other))
    return float(best)


def _read_map_yaml(path: Path) -> dict:
    import yaml

    try:
        meta = yaml.safe_load(path.read_text())
    except FileNotFoundError as exc:
        raise DataNotFoundError(f"{path} does not exist") from exc
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise DatasetFormatError(f"invalid YAML: {exc}", path, mark.line + 1 if mark else None) from None
    if not isinstance(meta, dict):
        raise DatasetFormatError("expected a mapping", path)
    for key in ("resolution", "origin"):
        if key not in meta:
            raise DatasetFormatError(f"missing key '{key}'", path)
    try:
        res = float(meta["resolution"])
        origin = tuple(float(v) for v in meta["origin"])
    except (TypeError, ValueError):
        raise DatasetFormatError("'resolution' must be a number and 'origin' a list of 3 numbers", path) from None
    if res <= 0 or len(origin) != 3:
        raise DatasetFormatError("'resolution' must be > 0 and 'origin' have 3 numbers", path)
    meta["resolution"], meta["origin"] = res, origin
    return meta


def load_groundtruth(building: str, floor_or_seq: str | int, load_image: bool = True) -> ColdGroundTruth:
    """Load the ground truth (map image, metadata, room polygons) of a COLD floor / sequence.

    ``floor_or_seq``: see :func:`groundtruth_key` (a full sequence name works too).  With
    ``load_image=False`` the (large, ~100 ms to decode) ``map.png`` is not read and ``map_image`` is an empty
    ``(0, 0)`` array; use it when only the room polygons are needed.
    """
    b = _building(building)
    key = groundtruth_key(b, floor_or_seq)
    d = require_data("cold", "cold-groundtruth", b, "groundtruth", key)
    meta = _read_map_yaml(d / "map.yaml")
    if load_image:
        import cv2

        png = d / "map.png"
        if not png.is_file():
            raise DataNotFoundError(f"{png} does not exist")
        image = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise DatasetFormatError("cannot decode image", png)
    else:
        image = np.zeros((0, 0), dtype=np.uint8)
    labels = d / "labels.json"
    try:
        data = json.loads(labels.read_text())
    except FileNotFoundError as exc:
        raise DataNotFoundError(f"{labels} does not exist") from exc
    except json.JSONDecodeError as exc:
        raise DatasetFormatError(f"invalid JSON: {exc.msg}", labels, exc.lineno) from None
    if not isinstance(data, dict) or not isinstance(data.get("rooms"), dict):
        raise DatasetFormatError("expected {'rooms': {room_id: {'outline': [...]}}}", labels)
    rooms: dict[str, ColdRoom] = {}
    for rid, entry in data["rooms"].items():
        where = f"{labels}: rooms.{rid}"
        try:
            r = parse_room_id(rid)
        except ValueError as exc:
            raise DatasetFormatError(f"rooms.{rid}: {exc}", labels) from None
        if not isinstance(entry, dict) or "outline" not in entry:
            raise DatasetFormatError(f"rooms.{rid}: missing 'outline'", labels)
        try:
            poly = assemble_outline(entry["outline"], where=where)
        except ValueError as exc:
            raise DatasetFormatError(str(exc).removeprefix(f"{labels}: "), labels) from None
        rooms[rid] = ColdRoom(rid, poly, r.category, r.floor)
    return ColdGroundTruth(
        building=b,
        key=key,
        path=d,
        map_image=image,
        resolution=meta["resolution"],
        origin=meta["origin"],  # type: ignore[arg-type]
        rooms=rooms,
        free_thresh=float(meta.get("free_thresh", 0.196)),
        occupied_thresh=float(meta.get("occupied_thresh", 0.65)),
        negate=bool(meta.get("negate", 0)),
    )


# --------------------------------------------------------------------------------------------------
# categories


@dataclass(frozen=True)
class ColdCategories:
    """A COLD category table (``categories/<name>.yaml``).

    ``code_to_index`` (FW) maps place codes to class indices (several codes may share a class; ``OC`` is -1),
    ``index_to_code`` (BW) maps class indices to the class's representative code, ``colours`` (CL) maps
    indices to ``#rrggbb``.  ``extra`` keeps any other top-level keys (e.g. ``regular_swaps``).
    """

    name: str
    code_to_index: dict[str, int]
    index_to_code: dict[int, str]
    colours: dict[int, str]
    extra: dict = field(default_factory=dict)

    @property
    def n_classes(self) -> int:
        """Number of classes with index >= 0."""
        return len([i for i in self.index_to_code if i >= 0])

    @property
    def class_codes(self) -> list[str]:
        """Representative codes of classes ``0 .. n_classes-1`` in index order."""
        return [self.index_to_code[i] for i in sorted(i for i in self.index_to_code if i >= 0)]

    def index(self, code: str) -> int:
        """Class index of a place / room code (``"PRO"`` -> the ``2PO`` class in ``full``)."""
        try:
            return self.code_to_index[code]
        except KeyError:
            raise KeyError(f"category code {code!r} not in COLD table '{self.name}'") from None

    def code(self, index: int) -> str:
        try:
            return self.index_to_code[int(index)]
        except KeyError:
            raise KeyError(f"class index {index} not in COLD table '{self.name}'") from None

    def name_of(self, code_or_index: str | int) -> str:
        """Human-readable name: ``"KT"`` -> ``"kitchen"``; an index is mapped through ``index_to_code``."""
        code = self.code(code_or_index) if isinstance(code_or_index, (int, np.integer)) else str(code_or_index)
        return CODE_NAMES.get(code, code)


def load_categories(name_or_path: str | Path = "full") -> ColdCategories:
    """Load ``categories/<name>.yaml`` (``full``, ``simple``, ``binary``, ``six_stockholm``, ...) or a path."""
    import yaml

    p = Path(name_or_path)
    if p.suffix not in (".yaml", ".yml"):
        p = require_data("cold", "categories", f"{name_or_path}.yaml")
    try:
        data = yaml.safe_load(p.read_text())
    except FileNotFoundError as exc:
        raise DataNotFoundError(f"{p} does not exist") from exc
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise DatasetFormatError(f"invalid YAML: {exc}", p, mark.line + 1 if mark else None) from None
    if not isinstance(data, dict) or "FW" not in data:
        raise DatasetFormatError("expected a mapping with keys FW (codes -> index), BW, CL", p)

    def _map(key, kf, vf):
        raw = data.get(key, {}) or {}
        if not isinstance(raw, dict):
            raise DatasetFormatError(f"'{key}' must be a mapping", p)
        try:
            return {kf(k): vf(v) for k, v in raw.items()}
        except (TypeError, ValueError):
            raise DatasetFormatError(f"'{key}' has a malformed entry", p) from None

    fw = _map("FW", str, int)
    bw = _map("BW", int, str)
    if not bw:  # derive: first code per index
        for c, i in fw.items():
            bw.setdefault(i, c)
    for c, i in fw.items():
        if i not in bw:
            raise DatasetFormatError(f"FW maps {c!r} to {i}, which BW does not name", p)
    cl = _map("CL", int, str)
    extra = {k: v for k, v in data.items() if k not in ("FW", "BW", "CL")}
    return ColdCategories(p.stem, fw, bw, cl, extra)
