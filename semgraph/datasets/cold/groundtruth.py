"""COLD ground-truth maps: occupancy image (``map.png`` / ``map.yaml``) and room outlines (``labels.json``).

Part of :mod:`semgraph.datasets.cold` (frames and file layout in its docstring).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from semgraph.config import DataNotFoundError, require_data
from semgraph.datasets import DatasetFormatError
from semgraph.datasets.cold.layout import _building, groundtruth_key, parse_room_id

if TYPE_CHECKING:  # pragma: no cover
    import networkx as nx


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
