"""Object goals: "go to chair 1" (object-oriented navigation paper, Alg. 1) and object search.

Known instance -> approach endpoint
-----------------------------------
An object instance has a map position ``p = (x, y)`` (metres) and optionally an orientation
``theta`` (radians, map frame): the direction its **front** faces (the side a person sits down from
on a chair or sofa; for a bed, the direction from its head to its foot end).  An endpoint in
direction ``phi`` from the object is ``p + d (cos phi, sin phi)`` with the robot heading
``phi + pi``, i.e. **facing the object** as the paper asks.  The side fixes ``phi``:

=========  ==============================================  ==================================
side       directions ``phi`` tried in order               paper (Alg. 1)
=========  ==============================================  ==================================
front      ``theta``                                       chair, sofa: pose rotated by 180 deg,
                                                           ``loc + 0.5 * obj_dir``
side       ``theta - pi/2`` (right), ``theta + pi/2``      bed: pose rotated by 90 deg,
                                                           ``loc - 0.5 * goal_dir``
back       ``theta + pi``                                  --
any        16 directions, starting towards the robot       --
=========  ==============================================  ==================================

:data:`DEFAULT_APPROACH` holds the paper's table (chair and sofa from the front, bed from the side,
all at the paper's safe distance of 0.5 m from the object's position) plus ``couch`` (the home
ontology's name for sofa); other classes use :data:`DEFAULT_RULE` (any side at 0.5 m).  Pass your
own ``approach`` mapping ``{class: ApproachRule}`` to change it (a ``"default"`` entry replaces
:data:`DEFAULT_RULE`; class names are matched case-insensitively, spaces = underscores).  Without an orientation, front / side / back are undefined
and all 16 directions are tried, starting with the one towards the start position when known.

**Occupancy check.**  With an occupancy grid (:class:`~semgraph.topology.GridView` or
:class:`~semgraph.slam.occupancy_grid.OccupancyGrid`) an endpoint is valid when its cell is known
free and no occupied cell lies within ``clearance`` metres (the robot's radius).  The ideal endpoints
of the rule's directions are tried in order; if none is valid, the valid cell nearest to any of them
within ``search_radius`` metres is taken (the heading re-aimed at the object); then the 16 directions
of "any" side are tried the same way; else :class:`NoEndpointError`.  A replacement cell is never
closer to the object than the rule's distance (the safe distance) nor farther than
``distance + search_radius``.

Unseen object class -> the room predicted to hold it
----------------------------------------------------
With no known instance, the goal is the room with the highest ``P(at least one object in the room)``
from the conceptual map (:meth:`ConceptualMap.object_presence`), its goal place and the path to it.
:func:`object_search` ranks rooms **and placeholders** by that probability divided by the path length
(the issue's object search); behind a placeholder the probability follows the conceptual map's
model of unexplored space (:func:`placeholder_object_probability`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from semgraph.chaingraph.distribution import did_you_mean
from semgraph.navigation import place_graph as pg
from semgraph.navigation.goals import (
    PLACEHOLDER,
    ROOM,
    Candidate,
    NavigationError,
    UnreachableGoalError,
    _fmt_length,
    _jsonable,
    make_candidate,
    navigation_context,
    rank,
)

SIDES = ("front", "side", "back", "any")
N_ANY_DIRECTIONS = 16


class NoEndpointError(NavigationError):
    """No collision-free approach endpoint near the object."""


@dataclass(frozen=True)
class ApproachRule:
    """How to approach an object class: ``side`` (front / side / back / any) at ``distance`` metres
    from the object's position; ``source`` says where the numbers come from."""

    side: str
    distance: float
    source: str = ""

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise ValueError(f"approach side must be one of {SIDES}, got {self.side!r}")
        if not (math.isfinite(self.distance) and self.distance > 0):
            raise ValueError(f"approach distance must be a positive number of metres, got {self.distance!r}")


_PAPER = "object-oriented navigation paper, Alg. 1 (safe distance 0.5 m)"
#: per-class approach rules (class names normalised: lower case, spaces -> underscores)
DEFAULT_APPROACH: dict[str, ApproachRule] = {
    "chair": ApproachRule("front", 0.5, _PAPER),
    "sofa": ApproachRule("front", 0.5, _PAPER),
    "couch": ApproachRule("front", 0.5, _PAPER + "; couch = sofa in the home ontology"),
    "bed": ApproachRule("side", 0.5, _PAPER),
}
#: rule for classes not in the table
DEFAULT_RULE = ApproachRule("any", 0.5, "default: any free side at the paper's safe distance")


def normalise_class(name: str) -> str:
    return re.sub(r"[\s\-]+", "_", str(name).strip().lower())


def approach_rule(object_class: str, approach: Mapping[str, ApproachRule] | None = None) -> ApproachRule:
    """The rule for a class from ``approach`` (default :data:`DEFAULT_APPROACH`), else :data:`DEFAULT_RULE`."""
    table = {normalise_class(k): v for k, v in (DEFAULT_APPROACH if approach is None else approach).items()}
    return table.get(normalise_class(object_class), table.get("default", DEFAULT_RULE))


@dataclass(frozen=True)
class KnownObject:
    """An object instance in the map.

    Attributes:
        object_class: class name; ``instance_id``: per-class index in order of discovery (0, 1, ...).
        position: ``(x, y)`` in metres (map frame).
        orientation: direction its front faces, radians (``None``: unknown).
        room: the conceptual-map room it is in, if known.
    """

    object_class: str
    instance_id: int
    position: tuple[float, float]
    orientation: float | None = None
    room: str | None = None

    def __post_init__(self) -> None:
        p = np.asarray(self.position, dtype=float).reshape(-1)
        if p.shape[0] < 2 or not np.all(np.isfinite(p[:2])):
            raise ValueError(f"object {self.label}: position must be finite (x, y) metres, got {self.position!r}")
        object.__setattr__(self, "position", (float(p[0]), float(p[1])))
        if self.orientation is not None and not math.isfinite(float(self.orientation)):
            raise ValueError(f"object {self.label}: orientation must be finite radians, got {self.orientation!r}")
        if int(self.instance_id) < 0:
            raise ValueError(f"object {self.object_class}: instance id must be >= 0, got {self.instance_id!r}")

    @property
    def label(self) -> str:
        return f"{self.object_class}#{self.instance_id}"

    @classmethod
    def from_instance(cls, inst, orientation: float | None = None, room: str | None = None) -> KnownObject:
        """From a :class:`~semgraph.properties.object_association.ObjectInstance` (its fused position)."""
        return cls(inst.object_class, int(inst.instance_id), tuple(np.asarray(inst.position, float)[:2]),
                   orientation, room)


@dataclass(frozen=True)
class ApproachPose:
    """An approach endpoint: ``(x, y)`` metres and heading ``theta`` radians (facing the object).

    ``side``: the side used ("front", "side", "back", "any"); ``distance``: metres from the object;
    ``adjusted``: the ideal endpoint was blocked and a nearby free cell was taken (``displacement``
    metres away from it)."""

    x: float
    y: float
    theta: float
    side: str
    distance: float
    adjusted: bool = False
    displacement: float = 0.0


def _wrap(a: float) -> float:
    return float((a + math.pi) % (2 * math.pi) - math.pi)


def approach_directions(rule: ApproachRule, orientation: float | None, toward: float | None = None) -> list[float]:
    """Directions ``phi`` (radians, from the object to the endpoint) to try, in order (module table)."""
    if orientation is not None and rule.side != "any":
        th = float(orientation)
        dirs = {"front": [th], "side": [th - math.pi / 2, th + math.pi / 2], "back": [th + math.pi]}[rule.side]
        return [_wrap(d) for d in dirs]
    base = toward if toward is not None else (float(orientation) if orientation is not None else 0.0)
    # the start direction first, then alternately either side of it
    steps = [0]
    for k in range(1, N_ANY_DIRECTIONS // 2 + 1):
        steps += [k, -k] if k < N_ANY_DIRECTIONS // 2 else [k]
    return [_wrap(base + 2 * math.pi * k / N_ANY_DIRECTIONS) for k in steps]


def _grid_view(grid):
    from semgraph.topology.grid import GridView

    if grid is None or isinstance(grid, GridView):
        return grid
    if hasattr(grid, "free_mask") and hasattr(grid, "occupied_mask"):
        return GridView.from_occupancy_grid(grid)
    raise TypeError(f"grid must be a GridView or an OccupancyGrid, got {type(grid).__name__}")


class _Clearance:
    """Valid endpoint cells (known free, ``clearance`` m from any occupied cell) in a window of the grid."""

    def __init__(self, view, centre: Sequence[float], radius: float, clearance: float) -> None:
        from scipy.ndimage import distance_transform_edt

        self.view = view
        res = view.resolution
        pad = math.ceil((radius + clearance) / res) + 2
        rc = view.world_to_cell(np.asarray(centre, float))[0]
        rows, cols = view.shape
        self.r0, self.c0 = max(rc[0] - pad, 0), max(rc[1] - pad, 0)
        r1, c1 = min(rc[0] + pad + 1, rows), min(rc[1] + pad + 1, cols)
        if self.r0 >= r1 or self.c0 >= c1:
            self.ok = np.zeros((0, 0), bool)
            return
        occ = view.occupied[self.r0:r1, self.c0:c1]
        free = view.free[self.r0:r1, self.c0:c1]
        dist = distance_transform_edt(~occ) * res if occ.any() else np.full(occ.shape, np.inf)
        self.ok = free & (dist > clearance)

    def valid(self, xy: Sequence[float]) -> bool:
        r, c = self.view.world_to_cell(np.asarray(xy, float))[0]
        r, c = r - self.r0, c - self.c0
        return bool(0 <= r < self.ok.shape[0] and 0 <= c < self.ok.shape[1] and self.ok[r, c])

    def nearest(self, xy: Sequence[float], radius: float, centre: Sequence[float], ring: tuple[float, float]
                ) -> tuple[np.ndarray, float] | None:
        """Centre of the valid cell nearest to ``xy`` within ``radius`` metres whose distance to
        ``centre`` lies in ``ring = (min, max)`` metres, and its distance to ``xy``."""
        rr, cc = np.nonzero(self.ok)
        if len(rr) == 0:
            return None
        pts = self.view.cell_to_world(np.stack([rr + self.r0, cc + self.c0], axis=1))
        rc = np.linalg.norm(pts - np.asarray(centre, float), axis=1)
        keep = (rc >= ring[0] - 1e-9) & (rc <= ring[1] + 1e-9)
        if not keep.any():
            return None
        pts = pts[keep]
        d = np.linalg.norm(pts - np.asarray(xy, float), axis=1)
        i = int(np.argmin(d))
        return (pts[i], float(d[i])) if d[i] <= radius else None


def approach_pose(
    obj: KnownObject,
    rule: ApproachRule | None = None,
    grid=None,
    toward: Sequence[float] | None = None,
    clearance: float = 0.2,
    search_radius: float = 0.5,
) -> ApproachPose:
    """The approach endpoint of an object instance (module docstring: sides, occupancy check).

    Args:
        obj: the instance; rule: default :func:`approach_rule` of its class.
        grid: optional occupancy grid (GridView / OccupancyGrid) to check the endpoint against.
        toward: ``(x, y)`` of the robot (or its start), used to order the directions of "any" side.
        clearance: robot radius in metres (free space needed around the endpoint).
        search_radius: how far (metres) from an ideal endpoint a replacement cell may lie.
    """
    rule = rule or approach_rule(obj.object_class)
    if clearance < 0 or search_radius < 0:
        raise ValueError(f"clearance and search_radius must be >= 0 metres, got {clearance!r}, {search_radius!r}")
    p = np.asarray(obj.position, float)
    toward_dir = None
    if toward is not None:
        t = np.asarray(toward, float).reshape(-1)[:2]
        if np.linalg.norm(t - p) > 1e-9:
            toward_dir = math.atan2(t[1] - p[1], t[0] - p[0])
    sides = [rule] if rule.side == "any" or obj.orientation is None else [rule, ApproachRule("any", rule.distance)]
    view = _grid_view(grid)
    clear = _Clearance(view, p, rule.distance + search_radius, clearance) if view is not None else None
    for r in sides:
        dirs = approach_directions(r, obj.orientation, toward_dir)
        ideals = [p + r.distance * np.array([math.cos(d), math.sin(d)]) for d in dirs]
        side = r.side if obj.orientation is not None else "any"
        for d, q in zip(dirs, ideals):
            if clear is None or clear.valid(q):
                return ApproachPose(float(q[0]), float(q[1]), _wrap(d + math.pi), side, r.distance)
        best = None
        for q in ideals:  # rule order wins ties
            hit = clear.nearest(q, search_radius, p, (r.distance, r.distance + search_radius))
            if hit is not None and (best is None or hit[1] < best[1] - 1e-9):
                best = hit
        if best is not None:
            c = best[0]
            theta = math.atan2(p[1] - c[1], p[0] - c[0])
            return ApproachPose(float(c[0]), float(c[1]), _wrap(theta), side, float(np.linalg.norm(c - p)),
                                adjusted=True, displacement=best[1])
    raise NoEndpointError(
        f"no free endpoint around {obj.label} at ({p[0]:.2f}, {p[1]:.2f}) m: every cell within "
        f"{search_radius:g} m of the {rule.distance:g} m approach ring is occupied, unknown or closer than "
        f"{clearance:g} m to an obstacle")


# ----------------------------------------------------------------------------- target parsing
_TARGET = re.compile(r"^\s*(?P<cls>.*?)(?:\s*(?:#|\s)\s*(?P<id>\d+))?\s*$")


def parse_object_target(target) -> tuple[str, int | None]:
    """``"chair 1"``, ``"chair#1"``, ``"chair"`` or ``("chair", 1)`` -> ``(class, instance id or None)``."""
    if isinstance(target, tuple):
        cls, idx = target
        return str(cls), None if idx is None else int(idx)
    m = _TARGET.match(str(target))
    if not m or not m.group("cls"):
        raise NavigationError(f"cannot read an object target from {target!r}; write e.g. 'chair 1' or 'chair#1'")
    return m.group("cls"), None if m.group("id") is None else int(m.group("id"))


def _class_matcher(cmap):
    """Normalised name -> canonical name via the ontology's object synonyms (when a map is given)."""

    def canon(name: str) -> str:
        if cmap is not None:
            try:
                return normalise_class(cmap.ontology.resolve_object(str(name)))
            except (KeyError, ValueError):
                pass
        return normalise_class(name)

    return canon


# ----------------------------------------------------------------------------- results
@dataclass
class ObjectGoal:
    """The answer to "go to <object>".

    Attributes:
        query: as asked; ``object_class``: the class; ``kind``: "instance" (a known instance, with an
            approach ``pose``) or "room" (no instance known: the room predicted to hold one).
        instance_id: the instance's discovery index (kind "instance").
        pose: the approach endpoint (kind "instance"); ``room``: the instance's room or the predicted room.
        probability: P(at least one in the room) for kind "room"; 1.0 for a known instance.
        goal_place: graph node to drive to (the nearest place to the endpoint when positions are
            known, else the goal place of the room); ``goal_position``: the endpoint or the place's (x, y).
        start, path, path_length, length_unit: as in :class:`~semgraph.navigation.NavigationGoal`.
        reason: why this target; ``alternatives``: other instances (as "instance" candidates with
            probability 1) or rooms ranked by probability.
    """

    query: str
    object_class: str
    kind: str
    instance_id: int | None
    pose: ApproachPose | None
    room: str | None
    probability: float
    goal_place: Hashable | None
    goal_position: tuple[float, float] | None
    start: Hashable | None
    path: list = field(default_factory=list)
    path_length: float | None = None
    length_unit: str = "hops"
    reason: str = ""
    alternatives: list[Candidate] = field(default_factory=list)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["goal_position"] = None if self.goal_position is None else list(self.goal_position)
        return _jsonable(d)

    def summary(self, n_alternatives: int = 5) -> str:
        if self.kind == "instance":
            p = self.pose
            head = (f"goal for {self.query!r}: {self.object_class}#{self.instance_id}, approach from the {p.side} "
                    f"at {p.distance:.2f} m: pose ({p.x:.2f}, {p.y:.2f}) m, heading {math.degrees(p.theta):.0f} deg"
                    + (f" (moved {p.displacement:.2f} m to free space)" if p.adjusted else ""))
        else:
            head = (f"goal for {self.query!r}: no {self.object_class} known; room {self.room} most likely holds one "
                    f"(P = {self.probability:.3f})")
        lines = [head, f"  reason: {self.reason}", f"  goal place: {self.goal_place}"]
        if self.start is not None and self.path:
            lines.append(f"  path from {self.start}: {' -> '.join(str(n) for n in self.path)} "
                         f"({_fmt_length(self.path_length, self.length_unit)})")
        if self.alternatives:
            lines.append("  candidates:")
            for c in self.alternatives[:n_alternatives]:
                extra = "" if c.path_length is None else f", {_fmt_length(c.path_length, c.length_unit)}"
                lines.append(f"    {c.kind:<11} {c.id:<12} P = {c.probability:.3f}{extra}"
                             + ("" if c.reachable else ", unreachable"))
        return "\n".join(lines)


def _nearest_node(ctx, xy, nodes=None):
    nodes = [n for n in (ctx.graph.nodes if nodes is None else nodes) if n in ctx.pos]
    if not nodes:
        return None
    pts = np.array([ctx.pos[n] for n in nodes], float)
    return nodes[int(np.argmin(np.linalg.norm(pts - np.asarray(xy, float), axis=1)))]


def _place_nodes(ctx):
    return [n for n, d in ctx.graph.nodes(data=True) if d.get("kind", pg.PLACE) == pg.PLACE]


def object_goal(
    target,
    objects: Sequence[KnownObject] = (),
    cmap=None,
    place_graph=None,
    start: Hashable | None = None,
    positions: Mapping[Hashable, Sequence[float]] | None = None,
    grid=None,
    approach: Mapping[str, ApproachRule] | None = None,
    clearance: float = 0.2,
    search_radius: float = 0.5,
) -> ObjectGoal:
    """Where to go for "go to <object> [id]".

    A known instance of the class (``objects``; instance ids count per class in order of
    discovery) gives an approach endpoint (:func:`approach_pose`).  Without an id and with several
    instances, the one nearest (Euclidean) to the start position is taken when that is known, else
    instance 0.  With no known instance, the room with the highest
    :meth:`~semgraph.conceptual.ConceptualMap.object_presence` among the reachable rooms of ``cmap``.

    Args:
        target: ``"chair 1"``, ``"chair#1"``, ``"chair"`` or ``("chair", 1)``; class names may be
            ontology synonyms ("sofa" -> "couch") when ``cmap`` is given.
        objects: known instances; cmap: conceptual map (for rooms, places and predictions).
        place_graph, start, positions: as in :func:`~semgraph.navigation.semantic_goal`.
        grid, approach, clearance, search_radius: see :func:`approach_pose`.

    Raises:
        NavigationError: unknown instance id, unknown class (close matches), no map to predict from.
        NoEndpointError: no free endpoint; UnreachableGoalError: no reachable room / goal place.
    """
    cls_name, idx = parse_object_target(target)
    canon = _class_matcher(cmap)
    key = canon(cls_name)
    instances = sorted((o for o in objects if canon(o.object_class) == key), key=lambda o: o.instance_id)
    have_graph = cmap is not None or place_graph is not None
    ctx = navigation_context(cmap, place_graph, start, positions) if have_graph else None
    start_xy = ctx.pos.get(ctx.start) if ctx is not None and ctx.start is not None else None
    if instances:
        if idx is not None:
            inst = next((o for o in instances if o.instance_id == idx), None)
            if inst is None:
                raise NavigationError(f"no {instances[0].object_class} with instance id {idx}; known ids: "
                                      f"{', '.join(str(o.instance_id) for o in instances)}")
            reason = f"instance {idx} as asked"
        elif len(instances) == 1:
            inst, reason = instances[0], "the only known instance"
        elif start_xy is not None:
            d = [np.hypot(o.position[0] - start_xy[0], o.position[1] - start_xy[1]) for o in instances]
            inst = instances[int(np.argmin(d))]
            reason = f"no id given: the nearest of {len(instances)} instances to the start ({min(d):.2f} m)"
        else:
            inst, reason = instances[0], f"no id given: the first discovered of {len(instances)} instances"
        rule = approach_rule(inst.object_class, approach)
        pose = approach_pose(inst, rule, grid, toward=start_xy, clearance=clearance, search_radius=search_radius)
        reason += f"; approach rule {rule.side} at {rule.distance:g} m ({rule.source or 'user table'})"
        goal_place = None
        path, length, unit = [], None, "hops"
        if ctx is not None:
            room_nodes = pg.room_places(ctx.graph, cmap, inst.room) if (cmap is not None and inst.room in cmap.rooms) else []
            goal_place = _nearest_node(ctx, (pose.x, pose.y), room_nodes or _place_nodes(ctx))
            if goal_place is None and room_nodes:
                goal_place = pg.room_goal_place(ctx.graph, cmap, inst.room, ctx.pos)
            if ctx.start is not None and goal_place is not None:
                if goal_place not in ctx.paths:
                    raise UnreachableGoalError(f"the place {goal_place!r} next to {inst.label} is not connected "
                                               f"to the start {ctx.start!r}")
                path = list(ctx.paths[goal_place])
                length, unit = pg.path_length(ctx.graph, path, ctx.pos)
        others = [Candidate("instance", o.label, 1.0, None, None, "hops", True) for o in instances if o is not inst]
        return ObjectGoal(str(target), inst.object_class, "instance", inst.instance_id, pose, inst.room, 1.0,
                          goal_place, (pose.x, pose.y), None if ctx is None else ctx.start, path, length, unit,
                          reason, others)
    if cmap is None:
        known = sorted({o.object_class for o in objects})
        raise NavigationError(str(did_you_mean("object class", cls_name, known))
                              + "; give a conceptual map to predict where an unseen class is")
    obj = cmap.resolve_object(cls_name)
    if not cmap.rooms:
        raise NavigationError("the map has no rooms: nowhere to look for " + obj)
    cands = rank([make_candidate(ctx, ROOM, r, cmap.object_presence(r, obj),
                                 pg.room_goal_place(ctx.graph, cmap, r, ctx.pos)) for r in cmap.rooms])
    chosen = next((c for c in cands if c.reachable), None)
    if chosen is None:
        raise UnreachableGoalError(f"no room that may hold {obj} can be reached"
                                   + (f" from {ctx.start!r}" if ctx.start is not None else ""))
    reason = (f"no {obj} instance known: the room with the highest P({obj} present) from the conceptual map"
              + ("" if idx is None else f" (instance id {idx} ignored)"))
    path = list(ctx.paths[chosen.goal_place]) if ctx.start is not None else []
    gp = ctx.pos.get(chosen.goal_place)
    return ObjectGoal(str(target), obj, "room", None, None, chosen.id, chosen.probability, chosen.goal_place,
                      None if gp is None else (float(gp[0]), float(gp[1])), ctx.start, path, chosen.path_length,
                      chosen.length_unit, reason, cands)


# ----------------------------------------------------------------------------- object search
@dataclass(frozen=True)
class SearchCandidate:
    """A room or placeholder to search for an object class: ``probability`` of finding at least one
    there, ``path_length`` from the start (``length_unit``), ``score = probability / max(path_length,
    min_length)`` (``probability`` alone without a start)."""

    kind: str
    id: str
    probability: float
    goal_place: Hashable | None
    path_length: float | None
    length_unit: str
    reachable: bool
    score: float


def placeholder_object_probability(cmap, ph: str, obj: str) -> float:
    """P(at least one ``obj`` in the new room(s) behind placeholder ``ph``).

    Under the conceptual map's unexplored-space model: ``p(r)/2 * (sum_c P(H1 = c) q_c +
    1 - sum_{c1,c2} P(H1 = c1, H2 = c2) (1 - q_c1)(1 - q_c2))`` with ``q_c`` the ontology's
    P(at least one ``obj`` | category c) (no detections there yet).
    """
    obj = cmap.resolve_object(obj)
    h = cmap.placeholders[ph]
    p_r = cmap.placeholder_room_probability(ph)
    b = np.asarray(cmap.category(h.room).probabilities, float)
    b = b / b.sum()
    conn = np.asarray(cmap.ontology.connectivity_matrix(), float)
    prior = np.asarray(cmap.ontology.category_prior(), float)
    q = np.asarray(cmap.ontology.object_probability(obj), float)
    w1 = (b @ conn) * prior
    p_one = w1 / w1.sum()
    joint = w1[:, None] * conn * prior[None, :]
    joint = joint / joint.sum()
    p_two = 1.0 - float(((1 - q)[:, None] * joint * (1 - q)[None, :]).sum())
    return float(np.clip(0.5 * p_r * (float(p_one @ q) + p_two), 0.0, 1.0))


def object_search(
    cmap,
    obj: str,
    place_graph=None,
    start: Hashable | None = None,
    positions: Mapping[Hashable, Sequence[float]] | None = None,
    min_length: float = 1.0,
    include_placeholders: bool = True,
) -> list[SearchCandidate]:
    """Rooms and placeholders ranked for searching an object class: P(finding one there) divided by
    the path length from ``start`` (floored at ``min_length``, in the path's unit, so that the room
    the robot is in does not divide by zero).  Unreachable targets come last with score 0."""
    if not min_length > 0:
        raise NavigationError(f"min_length must be > 0, got {min_length!r}")
    obj = cmap.resolve_object(obj)
    if not cmap.rooms:
        raise NavigationError(f"the map has no rooms: nowhere to look for {obj}")
    ctx = navigation_context(cmap, place_graph, start, positions)
    cands = [make_candidate(ctx, ROOM, r, cmap.object_presence(r, obj),
                            pg.room_goal_place(ctx.graph, cmap, r, ctx.pos)) for r in cmap.rooms]
    if include_placeholders:
        cands += [make_candidate(ctx, PLACEHOLDER, h, placeholder_object_probability(cmap, h, obj),
                                 pg.placeholder_anchor(ctx.graph, cmap, h, ctx.pos)) for h in cmap.placeholders]
    out = []
    for c in cands:
        if not c.reachable:
            score = 0.0
        elif c.path_length is None:
            score = c.probability
        else:
            score = c.probability / max(c.path_length, min_length)
        out.append(SearchCandidate(c.kind, c.id, c.probability, c.goal_place, c.path_length, c.length_unit,
                                   c.reachable, float(score)))
    return sorted(out, key=lambda s: (-s.score, -s.probability, s.kind != ROOM, s.id))
