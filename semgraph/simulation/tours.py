"""Trajectories for the simulated robot: the recorded COLD route, or a tour through a floor plan.

A :class:`Trajectory` holds ``poses`` ``(n, 3)`` (map frame: metres, metres, radians; the heading is
the direction of travel) and ``times`` ``(n,)`` seconds (constant ``speed``), sampled every ``step``
metres along a collision-free polyline.

* :func:`cold_trajectory`: the non-placeholder place nodes of a COLD topological-map sequence in the
  order of their time stamps (the order the robot recorded them); consecutive nodes are joined by a
  straight leg when it is free, else by a path planned in the free space
  (:class:`~semgraph.simulation.planning.GridPlanner`).
* :func:`floorplan_tour`: the rooms of a floor plan in depth-first order over the room graph from a
  start room (default: the largest corridor); between consecutive rooms, the shortest path
  (networkx) over a graph of room interior points and door centres, each leg planned as above.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from semgraph.config import DataNotFoundError
from semgraph.datasets import cold
from semgraph.simulation.geometry import wrap_angle
from semgraph.simulation.planning import GridPlanner, NoPathError
from semgraph.simulation.world import SimulationError

__all__ = [
    "Trajectory",
    "cold_trajectory",
    "cold_waypoints",
    "floorplan_tour",
    "poses_along",
    "resample_polyline",
    "trajectory_from_waypoints",
]


@dataclass(frozen=True)
class Trajectory:
    """``poses`` ``(n, 3)`` map frame, ``times`` ``(n,)`` seconds; ``waypoints`` ``(k, 2)`` the input
    points (COLD node positions, room interior points); ``path`` the collision-free polyline."""

    poses: np.ndarray
    times: np.ndarray
    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    source: str = ""

    def __post_init__(self) -> None:
        p = np.asarray(self.poses, dtype=float)
        t = np.asarray(self.times, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
            raise SimulationError(f"trajectory {self.source!r}: poses must be (n >= 1, 3), got shape {p.shape}")
        if t.shape != (p.shape[0],) or np.any(np.diff(t) < 0):
            raise SimulationError(f"trajectory {self.source!r}: times must be (n,) non-decreasing")

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    @property
    def length(self) -> float:
        """Path length in metres."""
        return float(np.linalg.norm(np.diff(self.poses[:, :2], axis=0), axis=1).sum())

    def truncated(self, n: int) -> Trajectory:
        return Trajectory(self.poses[:n], self.times[:n], self.waypoints, self.path, self.source)


def resample_polyline(points: np.ndarray, step: float) -> np.ndarray:
    """Points every ``step`` metres along the polyline ``(m, 2)`` (first point kept; the last point is
    appended when the remainder exceeds ``step / 2``).  Zero-length legs are ignored."""
    if not step > 0:
        raise SimulationError(f"step must be a positive number of metres, got {step!r}")
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        raise SimulationError("empty path: nothing to resample")
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    pts = pts[keep]
    if len(pts) == 1:
        return pts.copy()
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    q = np.arange(0.0, s[-1] + 1e-9, step)
    if s[-1] - q[-1] > step / 2:
        q = np.append(q, s[-1])
    x = np.interp(q, s, pts[:, 0])
    y = np.interp(q, s, pts[:, 1])
    return np.stack([x, y], axis=1)


def poses_along(points: np.ndarray, initial_heading: float | None = None) -> np.ndarray:
    """``(n, 3)`` poses at ``points`` ``(n, 2)`` facing the next point (the last keeps the previous
    heading; a single point gets ``initial_heading`` or 0)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    n = len(pts)
    th = np.zeros(n)
    if n > 1:
        d = np.diff(pts, axis=0)
        th[:-1] = np.arctan2(d[:, 1], d[:, 0])
        th[-1] = th[-2]
    elif initial_heading is not None:
        th[0] = initial_heading
    return np.column_stack([pts, wrap_angle(th)])


def trajectory_from_waypoints(world, waypoints, *, step: float = 0.25, speed: float = 0.5, planner=None,
                              source: str = "") -> Trajectory:
    """Collision-free :class:`Trajectory` through ``waypoints`` ``(k, 2)`` (see the module docstring)."""

    wp = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    if len(wp) == 0:
        raise SimulationError(f"{source or 'trajectory'}: no waypoints (empty trajectory)")
    if not np.all(np.isfinite(wp)):
        raise SimulationError(f"{source or 'trajectory'}: waypoints contain NaN or inf")
    if not speed > 0:
        raise SimulationError(f"speed must be a positive number of m/s, got {speed!r}")
    planner = planner or GridPlanner(world)
    try:
        path = planner.route(wp)
    except NoPathError as exc:
        raise SimulationError(f"{source or 'trajectory'}: {exc}") from None
    pts = resample_polyline(path, step)
    poses = poses_along(pts)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return Trajectory(poses, s / speed, wp, path, source)


# ------------------------------------------------------------------------------------------ COLD
def cold_waypoints(topomap) -> tuple[np.ndarray, list[int]]:
    """``((k, 2) positions, node ids)`` of the non-placeholder nodes of a COLD topological map in
    time-stamp order (ties by id)."""
    ids = topomap.node_ids(include_placeholders=False)
    if not ids:
        raise SimulationError(f"COLD sequence {topomap.sequence!r} has no (non-placeholder) place node")
    ids = sorted(ids, key=lambda i: (topomap.nodes[i].timestamp, i))
    return np.array([[topomap.nodes[i].x, topomap.nodes[i].y] for i in ids], dtype=float), ids


def cold_trajectory(world, building: str, sequence: str, *, step: float = 0.25, speed: float = 0.5,
                    planner=None, topomap=None) -> Trajectory:
    """The recorded route of COLD ``building`` / ``sequence`` in ``world`` (see the module docstring).

    Raises :class:`SimulationError` for an unknown sequence (listing the known ones)."""

    if topomap is None:
        known = cold.list_sequences(building)
        if sequence not in known:
            raise SimulationError(f"unknown COLD sequence {sequence!r} of {building}; known: {', '.join(known)}")
        try:
            topomap = cold.load_topomap(building, sequence)
        except DataNotFoundError as exc:  # pragma: no cover - listed but unreadable
            raise SimulationError(str(exc)) from None
    wp, _ids = cold_waypoints(topomap)
    return trajectory_from_waypoints(world, wp, step=step, speed=speed, planner=planner,
                                     source=f"cold/{building}/{sequence}")


# ------------------------------------------------------------------------------------------ floor plans
def floorplan_tour(world, *, start: str | None = None, step: float = 0.25, speed: float = 0.5,
                   max_rooms: int | None = None, planner=None) -> Trajectory:
    """A tour of the rooms of a floor-plan world (needs :attr:`World.doors`), see the module docstring."""
    import networkx as nx

    rg = world.room_graph()
    if rg.number_of_edges() == 0:
        raise SimulationError(f"world {world.name!r} has no doors: cannot plan a tour through its rooms")
    if start is None:
        corridors = [r for r in world.rooms.values() if str(r.code).upper() in ("CORRIDOR", "HALL", "CR")]
        pool = corridors or list(world.rooms.values())
        pool = [r for r in pool if rg.degree(r.id) > 0] or pool
        start = max(pool, key=lambda r: r.area).id
    if start not in world.rooms:
        raise SimulationError(f"start room {start!r} is not a room of {world.name!r}")
    order = list(nx.dfs_preorder_nodes(rg, start))
    if max_rooms is not None:
        order = order[: max(int(max_rooms), 1)]
    # graph of room interior points and door centres
    interior = {}
    for rid in order:
        try:
            interior[rid] = world.interior_point(rid)
        except SimulationError:
            continue
    g = nx.Graph()
    for rid in rg.nodes:
        if rid not in interior:
            try:
                interior[rid] = world.interior_point(rid)
            except SimulationError:
                continue
        g.add_node(("room", rid), xy=interior[rid])
    for k, d in enumerate(world.doors):
        if ("room", d.a) in g and ("room", d.b) in g:
            g.add_node(("door", k), xy=np.asarray(d.centre, dtype=float))
            for r in (d.a, d.b):
                g.add_edge(("room", r), ("door", k), weight=float(np.linalg.norm(interior[r] - d.centre)))
    visit = [r for r in order if ("room", r) in g]
    if not visit:
        raise SimulationError(f"world {world.name!r}: no reachable room with free space")

    planner = planner or GridPlanner(world)
    path = [interior[visit[0]][None]]
    here = visit[0]
    skipped = []
    for b in visit[1:]:
        try:
            nodes = nx.shortest_path(g, ("room", here), ("room", b), weight="weight")
            leg = planner.route(np.array([g.nodes[n]["xy"] for n in nodes]))
        except (nx.NetworkXNoPath, NoPathError):
            skipped.append(b)
            continue
        path.append(leg[1:])
        here = b
    if skipped:
        warnings.warn(f"{world.name}: tour skips {len(skipped)} unreachable room(s): {skipped[:5]}", stacklevel=2)
    path = np.vstack(path)
    pts = resample_polyline(path, step)
    poses = poses_along(pts)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    if not speed > 0:
        raise SimulationError(f"speed must be a positive number of m/s, got {speed!r}")
    return Trajectory(poses, s / speed, np.array([interior[r] for r in visit if r not in skipped]), path,
                      f"{world.name}/tour")
