"""The topological map over the occupancy grid: places coloured by room, doorway places, the place graph,
placeholders and the trajectory (``benchmarks/intel_topology.py``).

Positions are world metres ``(x, y)``.  :func:`topology_on_axes` draws onto a caller's matplotlib Axes and
returns the legend handles; :func:`plot_topology` makes the Figure, adds the legend and writes a PNG.

>>> from matplotlib.figure import Figure
>>> ax = Figure().add_subplot()
>>> places = {1: (0.0, 0.0), 2: (1.0, 0.0), 3: (2.0, 0.5)}
>>> handles = topology_on_axes(ax, places, edges=[(1, 2), (2, 3)], place_room={1: "r1", 3: "r2"})
>>> [h.get_label() for h in handles]
['places (colour = room)', 'doorway places']
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping

import numpy as np
from matplotlib.lines import Line2D

from semgraph.viz._checks import _did_you_mean, _pairs, _xy
from semgraph.viz._figure import new_figure, save_png
from semgraph.viz.background import background_on_axes
from semgraph.viz.colours import room_colours

__all__ = ["plot_topology", "topology_on_axes"]

_WHERE = "plot_topology"


def _checked_places(places_xy, edges, place_room):
    if not places_xy:
        raise ValueError(f"{_WHERE}: no places given")
    pxy = {p: _xy(xy, f"{_WHERE}: places_xy[{p!r}]") for p, xy in places_xy.items()}
    checked = _pairs(edges, pxy, "place", f"{_WHERE}: edges")
    for p in place_room:
        if p not in pxy:
            raise _did_you_mean("place", p, [str(q) for q in pxy], f"{_WHERE}: place_room")
    return pxy, checked


def topology_on_axes(ax, places_xy: Mapping[Hashable, Iterable[float]], *, edges: Iterable = (),
                     place_room: Mapping[Hashable, Hashable] | None = None,
                     placeholders_xy: Mapping[Hashable, Iterable[float]] | None = None, grid=None,
                     trajectory=None) -> list:
    """Draw the topological map onto the matplotlib Axes ``ax``: ``grid`` (optional background), the place
    graph ``edges`` (pairs of places, grey), ``places_xy`` ``{place: (x, y)}`` as dots coloured by their room
    in ``place_room`` (:func:`~semgraph.viz.colours.room_colours`; places without a room -- doorway places --
    as black crosses), ``placeholders_xy`` as hollow red circles and the ``(T, 2)`` ``trajectory``.  Sets an
    equal aspect; returns the legend handles.  Raises ValueError naming a malformed position or an edge / room
    entry of an unknown place."""
    place_room = dict(place_room or {})
    pxy, edges = _checked_places(places_xy, list(edges), place_room)
    phs = {h: _xy(xy, f"{_WHERE}: placeholders_xy[{h!r}]") for h, xy in (placeholders_xy or {}).items()}
    background_on_axes(ax, grid, where=_WHERE)
    for a, b in edges:
        ax.plot([pxy[a][0], pxy[b][0]], [pxy[a][1], pxy[b][1]], "-", color="0.6", lw=0.5, zorder=1)
    rooms = list(dict.fromkeys(r for r in place_room.values() if r is not None))
    rcol = room_colours(rooms)
    in_room = [p for p in pxy if place_room.get(p) is not None]
    doorway = [p for p in pxy if place_room.get(p) is None]
    handles = []
    if in_room:
        xy = np.array([pxy[p] for p in in_room])
        handles.append(ax.scatter(xy[:, 0], xy[:, 1], c=[rcol[place_room[p]] for p in in_room], s=20, zorder=3,
                                  label="places (colour = room)"))
    if doorway:
        xy = np.array([pxy[p] for p in doorway])
        handles.append(ax.scatter(xy[:, 0], xy[:, 1], c="k", marker="x", s=30, zorder=3, label="doorway places"))
    if phs:
        xy = np.array(list(phs.values()))
        handles.append(ax.scatter(xy[:, 0], xy[:, 1], facecolors="none", edgecolors="r", s=20, zorder=3,
                                  label="placeholders"))
    if trajectory is not None:
        traj = np.asarray(trajectory, dtype=float)
        if traj.ndim != 2 or traj.shape[1] < 2 or not np.all(np.isfinite(traj[:, :2])):
            raise ValueError(f"{_WHERE}: trajectory must be a (T, 2) array of finite positions in metres, "
                             f"got shape {traj.shape}")
        ax.plot(traj[:, 0], traj[:, 1], "-", color="tab:blue", lw=0.3, alpha=0.5, zorder=2)
        handles.append(Line2D([], [], color="tab:blue", lw=0.8, alpha=0.5, label="trajectory"))
    ax.set_aspect("equal")
    return handles


def plot_topology(places_xy, *, edges=(), place_room=None, placeholders_xy=None, grid=None, trajectory=None,
                  title: str | None = None, figsize=(10.0, 10.0), dpi: int = 80, path=None):
    """The Figure of :func:`topology_on_axes` with ``title`` and a legend (lower right); written as PNG to
    ``path`` when given.  Returns the :class:`matplotlib.figure.Figure` (pyplot-free)."""
    fig = new_figure(figsize)
    ax = fig.add_subplot()
    handles = topology_on_axes(ax, places_xy, edges=edges, place_room=place_room, placeholders_xy=placeholders_xy,
                               grid=grid, trajectory=trajectory)
    if title:
        ax.set_title(title)
    ax.legend(handles=handles, loc="lower right")
    save_png(fig, path, dpi)
    return fig
