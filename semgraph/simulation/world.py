"""A simulated world built from a real floor: an occupancy image, room polygons with categories and
appearances, and objects placed in the rooms (the data types; :mod:`semgraph.simulation.builders`
makes worlds from COLD maps and floor plans).

Frames: everything is in the **map frame** (metres, x right, y up).  The occupancy image follows the
ROS ``map_server`` convention of :class:`semgraph.slam.scan_simulation.OccupancyImage` (row 0 at the
top, ``origin`` = world position of the bottom-left corner).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from semgraph.ontology import load_ontology
from semgraph.ontology.schema import Ontology
from semgraph.slam.scan_simulation import OccupancyImage

if TYPE_CHECKING:  # pragma: no cover
    import networkx as nx

    from semgraph.ontology.schema import Ontology

__all__ = ["Door", "SimulationError", "World", "WorldObject", "WorldRoom", "resolve_ontology"]


class SimulationError(ValueError):
    """Bad input to the simulator (the message names the argument, sequence or room)."""


@dataclass(frozen=True)
class WorldRoom:
    """A room: ``polygon`` ``(N, 2)`` map-frame metres; ``code`` the data set's label (``"CR"``,
    ``"OFFICE"``); ``category`` the ontology category or ``None``; ``appearance`` the value of the
    ontology's appearance property sampled for this room, or ``None``."""

    id: str
    polygon: np.ndarray
    code: str
    category: str | None = None
    appearance: str | None = None

    @property
    def area(self) -> float:
        x, y = self.polygon[:, 0], self.polygon[:, 1]
        return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))

    def contains(self, xy) -> np.ndarray:
        """Bool ``(M,)`` for ``(M, 2)`` points (on the boundary counts as inside)."""
        from matplotlib.path import Path as MplPath

        return MplPath(self.polygon).contains_points(np.atleast_2d(np.asarray(xy, dtype=float)), radius=1e-9)


@dataclass(frozen=True)
class WorldObject:
    """An object instance: ``position`` ``(2,)`` map metres, in room ``room_id``; ``id`` unique in the world."""

    id: int
    object_class: str
    position: np.ndarray
    room_id: str


@dataclass(frozen=True)
class Door:
    """A door between rooms ``a`` and ``b`` centred at ``centre`` ``(2,)`` (map metres)."""

    a: str
    b: str
    centre: np.ndarray


@dataclass
class World:
    """The simulated floor.  See the module docstring for frames; ``occupancy`` is the ray-casting map
    (unknown space counts as an obstacle), ``rooms`` id -> :class:`WorldRoom`, ``objects`` the placed
    objects, ``doors`` the known doors (floor plans), ``ontology`` the ontology the categories belong to."""

    name: str
    occupancy: OccupancyImage
    rooms: dict[str, WorldRoom]
    objects: tuple[WorldObject, ...] = ()
    doors: tuple[Door, ...] = ()
    source: str = ""
    ontology: Ontology | None = field(default=None, repr=False)
    #: The :class:`~semgraph.simulation.world_model.WorldModel` the looks and objects were drawn from
    #: (``None``: the *matched* world, drawn from the ontology).
    world_model: Any = field(default=None, repr=False)
    #: Object class -> P(detected | visible) of the simulated detector (``None``: the ontology's detector model).
    detection_rates: dict[str, float] | None = None

    def __post_init__(self) -> None:
        if not self.rooms:
            raise SimulationError(f"world {self.name!r} has no rooms")
        for rid, r in self.rooms.items():
            if rid != r.id:
                raise SimulationError(f"world {self.name!r}: room key {rid!r} != room id {r.id!r}")
        self.objects = tuple(self.objects)
        ids = [o.id for o in self.objects]
        if len(set(ids)) != len(ids):
            raise SimulationError(f"world {self.name!r}: duplicate object ids")
        for o in self.objects:
            if o.room_id not in self.rooms:
                raise SimulationError(f"object {o.id} ({o.object_class}) is in unknown room {o.room_id!r}")

    # ---- geometry --------------------------------------------------------------------------
    @property
    def resolution(self) -> float:
        return self.occupancy.resolution

    def is_free(self, xy) -> np.ndarray:
        """Bool ``(M,)``: points inside the image and not on an obstacle."""
        return np.atleast_1d(self.occupancy.is_free(np.atleast_2d(np.asarray(xy, dtype=float))))

    @cached_property
    def clearance(self) -> np.ndarray:
        """``(H, W)`` float32 distance (metres) from each pixel centre to the nearest obstacle pixel."""
        import cv2

        free = (~self.occupancy.occupied).astype(np.uint8)
        return cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float32) * self.resolution

    def clearance_at(self, xy) -> np.ndarray:
        """``(M,)`` clearance (m) at points; 0 outside the image."""
        cr = np.floor(self.occupancy.world_to_pixel(np.atleast_2d(np.asarray(xy, dtype=float)))).astype(int)
        h, w = self.occupancy.shape
        ok = (cr[:, 0] >= 0) & (cr[:, 0] < w) & (cr[:, 1] >= 0) & (cr[:, 1] < h)
        out = np.zeros(len(cr), dtype=float)
        out[ok] = self.clearance[cr[ok, 1], cr[ok, 0]]
        return out

    def room_at(self, xy) -> list[str | None]:
        """Room id containing each ``(M, 2)`` point (the smallest containing polygon wins, so COLD doorway
        rooms win over the rooms they overlap), ``None`` outside every room."""
        pts = np.atleast_2d(np.asarray(xy, dtype=float))
        out: list[str | None] = [None] * len(pts)
        best = np.full(len(pts), np.inf)
        for rid, room in self.rooms.items():
            lo, hi = room.polygon.min(axis=0), room.polygon.max(axis=0)
            cand = np.flatnonzero(np.all((pts >= lo - 1e-6) & (pts <= hi + 1e-6), axis=1) & (room.area < best))
            if cand.size == 0:
                continue
            inside = cand[room.contains(pts[cand])]
            for i in inside:
                out[i] = rid
                best[i] = room.area
        return out

    def room_pixels(self, room_id: str) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, cols)`` of the occupancy pixels whose centre lies inside the room polygon (free or not)."""
        import cv2

        room = self._room(room_id)
        cr = self.occupancy.world_to_pixel(room.polygon)  # continuous (col, row)
        h, w = self.occupancy.shape
        c0 = max(int(np.floor(cr[:, 0].min())) - 1, 0)
        r0 = max(int(np.floor(cr[:, 1].min())) - 1, 0)
        c1 = min(int(np.ceil(cr[:, 0].max())) + 1, w)
        r1 = min(int(np.ceil(cr[:, 1].max())) + 1, h)
        if c1 <= c0 or r1 <= r0:
            return np.zeros(0, int), np.zeros(0, int)
        mask = np.zeros((r1 - r0, c1 - c0), dtype=np.uint8)
        # pixel (r, c) has its centre at continuous (c + .5, r + .5): shift the outline by -0.5 px
        pts = np.round((cr - [c0 + 0.5, r0 + 0.5]) * 16).astype(np.int32)
        cv2.fillPoly(mask, [pts], 1, lineType=cv2.LINE_8, shift=4)
        rr, cc = np.nonzero(mask)
        return rr + r0, cc + c0

    def pixel_centres(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """``(M, 2)`` map-frame centres of pixels."""
        return self.occupancy.pixel_to_world(np.stack([np.asarray(cols) + 0.5, np.asarray(rows) + 0.5], axis=-1))

    # ---- rooms and objects ------------------------------------------------------------------
    def _room(self, room_id: str) -> WorldRoom:
        try:
            return self.rooms[room_id]
        except KeyError:
            raise SimulationError(f"world {self.name!r} has no room {room_id!r}") from None

    def category_of(self, room_id: str | None) -> str | None:
        return None if room_id is None else self._room(room_id).category

    def objects_in(self, room_id: str) -> list[WorldObject]:
        self._room(room_id)
        return [o for o in self.objects if o.room_id == room_id]

    def object_counts(self, room_id: str) -> dict[str, int]:
        """Object class -> number of instances in the room."""
        out: dict[str, int] = {}
        for o in self.objects_in(room_id):
            out[o.object_class] = out.get(o.object_class, 0) + 1
        return out

    def object_positions(self) -> np.ndarray:
        """``(n_objects, 2)`` object positions (map metres), in :attr:`objects` order."""
        return np.array([o.position for o in self.objects], dtype=float).reshape(-1, 2)

    def with_objects(self, objects) -> World:
        """A copy of the world holding ``objects`` instead."""
        return dataclasses.replace(self, objects=tuple(objects))

    def room_graph(self) -> nx.Graph:
        """Rooms linked by :attr:`doors` (node attributes ``code``, ``category``; edge attribute ``doors``,
        the list of door centres)."""
        import networkx as nx

        g = nx.Graph()
        for r in self.rooms.values():
            g.add_node(r.id, code=r.code, category=r.category)
        for d in self.doors:
            if g.has_edge(d.a, d.b):
                g.edges[d.a, d.b]["doors"].append(d.centre)
            else:
                g.add_edge(d.a, d.b, doors=[d.centre])
        return g

    def interior_point(self, room_id: str) -> np.ndarray:
        """A point well inside the room's free space: the room's free pixel farthest from obstacles
        (ties broken towards the polygon centroid).  Raises :class:`SimulationError` if it has no free pixel."""
        rr, cc = self.room_pixels(room_id)
        if rr.size:
            cl = self.clearance[rr, cc]
            keep = cl > 0
            rr, cc, cl = rr[keep], cc[keep], cl[keep]
        if rr.size == 0:
            raise SimulationError(f"room {room_id!r} of world {self.name!r} has no free space")
        pts = self.pixel_centres(rr, cc)
        centroid = self._room(room_id).polygon.mean(axis=0)
        score = np.minimum(cl, 1.0) - 1e-3 * np.linalg.norm(pts - centroid, axis=1)
        return pts[int(np.argmax(score))]


# ------------------------------------------------------------------------------------------ helpers
def resolve_ontology(ontology) -> Ontology | None:
    """An :class:`~semgraph.ontology.schema.Ontology`, a name / path for ``load_ontology``, or ``None``."""
    if ontology is None:
        return None

    if isinstance(ontology, Ontology):
        return ontology
    return load_ontology(ontology)
