"""Annotated school and office floor plans (``<data>/floorplans/{SCHOOL,OFFICE}/*.xml``).

One XML ``<building>`` per file (generativeCMLgraphs format, see ``../shared/data/README.md``): a
``<scale>`` (``represented_distance`` pixels correspond to ``real_distance`` cm), a ``building_type``, and
one ``floor`` whose ``spaces/space`` elements carry ``labels/type`` (``R`` room, ``C`` corridor, ``E``
entrance / connective space), ``labels/label`` (function, e.g. ``OFFICE``), a centroid, bounding box and
polygon in pixels, wall / portal line segments, ``portals/portal`` (two target space ids per door) and
optional ``features`` (area, perimeter, ... as computed by the source).

Frame: coordinates are converted from pixels to **metres** by multiplying with :attr:`FloorPlan.scale`
(metres per pixel).  The axes are the image axes (x right, y *down*); nothing is flipped, so polygons keep
the image orientation (shape and size measures are unaffected).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from semgraph.config import DataNotFoundError, require_data
from semgraph.datasets import DatasetFormatError

if TYPE_CHECKING:  # pragma: no cover
    import networkx as nx

__all__ = ["BUILDING_TYPES", "FloorPlan", "Space", "Portal", "list_floorplans", "load_floorplan", "load_floorplans"]

BUILDING_TYPES = ("SCHOOL", "OFFICE")

_UNIT_TO_M = {"mm": 0.001, "cm": 0.01, "dm": 0.1, "m": 1.0, "km": 1000.0, "in": 0.0254, "ft": 0.3048}


@dataclass(frozen=True)
class Space:
    """One space (room, corridor, entrance) of a floor plan.

    ``polygon`` is ``(N, 2)`` metres (closing vertex not repeated), ``centroid`` ``(2,)`` metres,
    ``bbox`` ``(min_x, min_y, max_x, max_y)`` metres; ``kind`` is ``R`` / ``C`` / ``E``; ``label`` the room
    function (``OFFICE``, ``CORRIDOR``, ...); ``features`` the source's per-space scores (source units).
    """

    id: str
    kind: str
    label: str
    centroid: np.ndarray
    polygon: np.ndarray
    bbox: tuple[float, float, float, float]
    features: dict[str, float] = field(default_factory=dict)

    @property
    def area(self) -> float:
        """Polygon area in m² (shoelace)."""
        x, y = self.polygon[:, 0], self.polygon[:, 1]
        return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))

    @property
    def degenerate(self) -> bool:
        """True when the polygon has fewer than 3 distinct points or zero area (a few source spaces are)."""
        return len(np.unique(self.polygon, axis=0)) < 3 or self.area <= 0.0


@dataclass(frozen=True)
class Portal:
    """A door between two spaces (ids sorted); ``segment`` is the portal line ``(2, 2)`` in metres when known."""

    a: str
    b: str
    segment: np.ndarray | None = None


@dataclass
class FloorPlan:
    """A parsed floor-plan XML.

    ``scale`` is metres per pixel; ``spaces`` maps space id -> :class:`Space` (file order); ``portals`` is the
    list of distinct doors; ``groups`` maps a group index to ``(name, type, [space ids])``.
    """

    path: Path
    id: str
    name: str
    building_type: str
    scale: float
    spaces: dict[str, Space]
    portals: list[Portal]
    groups: list[tuple[str, str, list[str]]] = field(default_factory=list)

    @property
    def labels(self) -> list[str]:
        """Space labels in file order."""
        return [s.label for s in self.spaces.values()]

    @cached_property
    def graph(self) -> nx.Graph:
        """Room adjacency graph (networkx): one node per space (attributes ``label``, ``kind``, ``area`` m²,
        ``centroid`` (2,) m) and one edge per pair of spaces joined by at least one portal (attribute
        ``n_portals``)."""
        import networkx as nx

        g = nx.Graph()
        for s in self.spaces.values():
            g.add_node(s.id, label=s.label, kind=s.kind, area=s.area, centroid=s.centroid)
        for p in self.portals:
            if g.has_edge(p.a, p.b):
                g.edges[p.a, p.b]["n_portals"] += 1
            else:
                g.add_edge(p.a, p.b, n_portals=1)
        return g

    def room_graph(self) -> nx.Graph:
        """Alias of :attr:`graph` (same API as :meth:`semgraph.datasets.cold.ColdTopoMap.room_graph`)."""
        return self.graph


def _float(el: ET.Element, attr: str, path: Path, what: str) -> float:
    v = el.get(attr)
    try:
        return float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise DatasetFormatError(f"{what}: attribute {attr}={v!r} is not a number", path) from None


def _points(el: ET.Element | None, path: Path, what: str) -> np.ndarray:
    if el is None:
        raise DatasetFormatError(f"{what}: missing", path)
    pts = [(_float(p, "x", path, what), _float(p, "y", path, what)) for p in el.findall("point")]
    return np.array(pts, dtype=float).reshape(-1, 2)


def _text(el: ET.Element, tag: str, path: Path, what: str) -> str:
    node = el.find(tag)
    if node is None or node.text is None or not node.text.strip():
        raise DatasetFormatError(f"{what}: missing <{tag}>", path)
    return node.text.strip()


def _scale(root: ET.Element, path: Path) -> float:
    sc = root.find("scale")
    if sc is None:
        raise DatasetFormatError("missing <scale>", path)
    try:
        px = float(_text(sc, "represented_distance/value", path, "scale"))
        px_unit = _text(sc, "represented_distance/um", path, "scale").lower()
        real = float(_text(sc, "real_distance/value", path, "scale"))
        unit = _text(sc, "real_distance/um", path, "scale").lower()
    except ValueError as exc:
        if isinstance(exc, DatasetFormatError):
            raise
        raise DatasetFormatError("scale: value is not a number", path) from None
    if px_unit != "pixel":
        raise DatasetFormatError(f"scale: represented distance unit must be 'pixel', got {px_unit!r}", path)
    if unit not in _UNIT_TO_M:
        raise DatasetFormatError(f"scale: unknown real-distance unit {unit!r}", path)
    if px <= 0 or real <= 0:
        raise DatasetFormatError("scale: distances must be > 0", path)
    return real * _UNIT_TO_M[unit] / px


def load_floorplan(path: str | Path) -> FloorPlan:
    """Parse one floor-plan XML into a :class:`FloorPlan` (coordinates in metres, see module doc).

    Raises :class:`DatasetFormatError` naming the file (and the space id) on malformed content, e.g. a
    portal whose target is not a space of the file.
    """
    path = Path(path)
    if not path.is_file():
        raise DataNotFoundError(f"{path} does not exist")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        line = exc.position[0] if getattr(exc, "position", None) else None
        raise DatasetFormatError(f"invalid XML: {exc}", path, line) from None
    if root.tag != "building":
        raise DatasetFormatError(f"root element is <{root.tag}>, expected <building>", path)
    scale = _scale(root, path)
    btype_el = root.find("building_type/main_type")
    btype = btype_el.text.strip() if btype_el is not None and btype_el.text else ""
    name_el = root.find("name")
    name = Path(name_el.text.strip()).name if name_el is not None and name_el.text else path.stem
    spaces_el = root.find("floor/spaces")
    if spaces_el is None:
        raise DatasetFormatError("missing <floor><spaces>", path)

    spaces: dict[str, Space] = {}
    raw_portals: list[tuple[str, list[str], np.ndarray | None]] = []
    for k, sp in enumerate(spaces_el.findall("space")):
        sid = sp.get("id")
        if not sid:
            raise DatasetFormatError(f"space #{k + 1}: missing id attribute", path)
        what = f"space {sid}"
        if sid in spaces:
            raise DatasetFormatError(f"{what}: duplicate id", path)
        kind = _text(sp, "labels/type", path, what)
        label = _text(sp, "labels/label", path, what)
        c = _points(sp.find("centroid"), path, what + " centroid")
        if len(c) != 1:
            raise DatasetFormatError(f"{what}: centroid must have one point", path)
        poly = _points(sp.find("bounding_polygon"), path, what + " bounding_polygon")
        if len(poly) > 3 and np.allclose(poly[0], poly[-1]):
            poly = poly[:-1]
        if len(poly) == 0:
            raise DatasetFormatError(f"{what}: bounding_polygon has no points", path)
        # A few spaces of the source are degenerate (all points equal); they are kept, see Space.degenerate.
        poly_m = poly * scale
        bbox = (float(poly_m[:, 0].min()), float(poly_m[:, 1].min()), float(poly_m[:, 0].max()), float(poly_m[:, 1].max()))
        feats: dict[str, float] = {}
        fe = sp.find("features")
        if fe is not None:
            for f in fe:
                raw = f.get("value", f.text or "")
                try:
                    feats[f.tag] = float(str(raw).strip())
                except ValueError:
                    continue  # non-numeric descriptors are not features
        segments = {}
        for ls in sp.findall("space_representation/linesegment"):
            pts = _points(ls, path, what + " linesegment")
            if len(pts) == 2:
                segments[ls.get("id")] = pts * scale
        for p in sp.findall("portals/portal"):
            targets = [e.text.strip() for e in p.findall("target/id") if e.text]
            seg_ref = p.find("linesegment")
            seg = segments.get(seg_ref.text.strip()) if seg_ref is not None and seg_ref.text else None
            raw_portals.append((sid, targets, seg))
        spaces[sid] = Space(sid, kind, label, c[0] * scale, poly_m, bbox, feats)

    # Each door is listed by both spaces it joins; keep one Portal per door: per space pair, as many
    # portals as the larger of the two spaces' lists.
    per_space: dict[tuple[str, str], dict[str, list]] = {}
    for sid, targets, seg in raw_portals:
        if len(targets) != 2:
            raise DatasetFormatError(f"space {sid}: portal has {len(targets)} targets, expected 2", path)
        for t in targets:
            if t not in spaces:
                raise DatasetFormatError(f"space {sid}: portal target {t} is not a space of this file", path)
        if targets[0] == targets[1]:
            raise DatasetFormatError(f"space {sid}: portal joins space {targets[0]} to itself", path)
        pair = tuple(sorted(targets))
        per_space.setdefault(pair, {}).setdefault(sid, []).append(seg)  # type: ignore[arg-type]
    portals = []
    for (a, b), by in per_space.items():
        segs = max(by.values(), key=len)
        portals.extend(Portal(a, b, s) for s in segs)

    groups = []
    for grp in root.findall("floor/groups/group_features"):
        gname = (grp.findtext("name") or "").strip()
        gtype = (grp.findtext("type") or "").strip()
        groups.append((gname, gtype, [e.text.strip() for e in grp.findall("space") if e.text]))
    return FloorPlan(path, root.get("id") or path.stem, name, btype, scale, spaces, portals, groups)


def list_floorplans(building_type: str = "OFFICE") -> list[Path]:
    """Sorted XML paths of ``SCHOOL`` or ``OFFICE`` floor plans under the data root."""
    bt = str(building_type).upper()
    if bt not in BUILDING_TYPES:
        raise ValueError(f"unknown floor-plan building type {building_type!r}; expected SCHOOL or OFFICE")
    return sorted(require_data("floorplans", bt).glob("*.xml"))


def load_floorplans(building_type: str = "OFFICE") -> list[FloorPlan]:
    """All floor plans of one building type (see :func:`list_floorplans`)."""
    return [load_floorplan(p) for p in list_floorplans(building_type)]
