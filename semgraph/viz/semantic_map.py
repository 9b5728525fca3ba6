"""Fig. 6 of Pronobis & Jensfelt (ICRA 2012, Sec. VIII): the semantic map with a category pie on every room.

* :func:`semantic_map_on_axes` draws the map onto a caller's matplotlib Axes and returns the legend
  handles (compose it with other panels);
* :func:`plot_semantic_map` makes the Figure, draws the map, adds the legend and, with ``path``,
  writes a PNG.

The drawing: the metric map (:mod:`semgraph.viz.background`), room polygons, the robot trajectory,
links between connected rooms, places coloured by room and, on every room, a pie chart of its category
distribution (ground truth marked by a ring).  Positions are world metres ``(x, y)`` with x to the right
and y up (the map frame of :mod:`semgraph.slam.occupancy_grid`); probabilities lie in [0, 1].

>>> from matplotlib.figure import Figure
>>> from semgraph.conceptual import ConceptualMap
>>> cmap = ConceptualMap("office")
>>> cmap.add_room("r1", places=["p1"])
>>> _ = cmap.set_place_property("p1", "appearance", {"office": 1.0})
>>> fig = plot_semantic_map(cmap, {"r1": (0.0, 0.0)})
>>> ax = Figure().add_subplot()
>>> handles = semantic_map_on_axes(ax, {"r1": {"kitchen": 0.7, "bathroom": 0.3}}, {"r1": (1.0, 2.0)})
>>> [h.get_label() for h in handles]
['kitchen', 'bathroom']
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Polygon, Rectangle, Wedge

from semgraph.viz._figure import new_figure, save_png
from semgraph.viz._map_inputs import _WHERE, _check_inputs, _MapInputs
from semgraph.viz.background import background_on_axes
from semgraph.viz.colours import _OTHER, OTHER_COLOUR, category_colours, room_colours
from semgraph.viz.layout import label_boxes, spread_boxes
from semgraph.viz.layout import pie_radius as _default_pie_radius

__all__ = ["plot_semantic_map", "semantic_map_on_axes"]

_LABEL_FS = 8  # points, room labels


def _content_bounds(inp: _MapInputs) -> tuple[np.ndarray, np.ndarray]:
    """Lower-left and upper-right corners (metres) of everything drawn but the background."""
    pts = [np.array(list(inp.pos.values()))]
    pts += [np.array(list(inp.pxy.values()))] if inp.pxy else []
    pts += list(inp.polys.values())
    pts += [np.array(list(inp.phs.values()))] if inp.phs else []
    if inp.traj is not None and len(inp.traj):
        pts.append(inp.traj)
    allp = np.vstack(pts)
    return allp.min(axis=0), allp.max(axis=0)


def _draw_layers(ax, inp: _MapInputs, cmap, radius: float, rcol, ccol) -> None:
    """Polygons, trajectory, connections, places and placeholders (everything under the pies)."""
    for r, poly in inp.polys.items():
        ax.add_patch(Polygon(poly, closed=True, facecolor=(*rcol[r], 0.25), edgecolor=(*rcol[r], 0.9), lw=1.2,
                             zorder=1))
    if inp.traj is not None and len(inp.traj) > 1:
        ax.plot(inp.traj[:, 0], inp.traj[:, 1], color="black", lw=0.8, alpha=0.8, zorder=2)
    for a, b in inp.conns:
        (xa, ya), (xb, yb) = inp.pos[a], inp.pos[b]
        ax.plot([xa, xb], [ya, yb], color="0.2", lw=1.5, ls="--", zorder=3)
    for p, (x, y) in inp.pxy.items():
        r = inp.place_room.get(p)
        ax.add_patch(Circle((x, y), radius * 0.22, facecolor=rcol.get(r, "white"), edgecolor="0.15", lw=0.6,
                            zorder=4))
    for h, (x, y) in inp.phs.items():
        room = cmap.placeholders[h].room
        p_room = cmap.placeholder_room_probability(h)
        best, p_best = max(cmap.placeholder_categories(h).items(), key=lambda kv: kv[1])
        ax.plot([inp.pos[room][0], x], [inp.pos[room][1], y], color="0.35", lw=1.0, ls=":", zorder=3)
        side = radius * 0.7
        ax.add_patch(Rectangle((x - side / 2, y - side / 2), side, side, facecolor="white", edgecolor=ccol[best],
                               lw=2.0, zorder=6))
        ax.text(x, y - side, f"{h}\np(room) {p_room:.2f}\n{best} {p_best:.2f}", ha="center", va="top",
                fontsize=8, color="0.2", zorder=7)


def _map_category(dist: Mapping[str, float]) -> str:
    return max(dist.items(), key=lambda kv: kv[1])[0]


def _room_labels(inp: _MapInputs, detailed: bool) -> dict[str, str]:
    """Room name (with the MAP category and its probability when ``detailed``), plus the missed truth."""
    labels: dict[str, str] = {}
    for r in inp.rooms:
        map_cat = _map_category(inp.beliefs[r])
        labels[r] = f"{r}\n{map_cat} {inp.beliefs[r][map_cat]:.2f}" if detailed else r
        if r in inp.gt and inp.gt[r] != map_cat:
            labels[r] += f"\ntruth: {inp.gt[r]}"
    return labels


def _spread_pies(ax, inp: _MapInputs, labels, radius: float, rcol, lo, hi):
    """Pie centres moved apart where pie + label boxes would overlap (a leader line back to the room);
    returns ``(centres, lo, hi)`` with the bounds grown to hold the boxes."""
    fig = ax.get_figure()
    box = ax.get_position(original=True)
    ax_w_in, ax_h_in = box.width * fig.get_figwidth(), box.height * fig.get_figheight()
    view = np.maximum(hi - lo + 2 * radius * 2.5, 1e-9)
    m_per_pt = float(max(view[0] / ax_w_in, view[1] / ax_h_in)) / 72.0
    half_w, up, down = label_boxes([labels[r] for r in inp.rooms], radius, m_per_pt, _LABEL_FS)
    anchor = np.array([inp.pos[r] for r in inp.rooms], dtype=float)
    spread = spread_boxes(anchor, half_w, up, down)
    for i, r in enumerate(inp.rooms):
        if np.hypot(*(spread[i] - anchor[i])) > 0.3 * radius:
            ax.plot([anchor[i, 0], spread[i, 0]], [anchor[i, 1], spread[i, 1]], color=rcol[r], lw=1.2, zorder=5)
            ax.add_patch(Circle(tuple(anchor[i]), radius * 0.3, facecolor=rcol[r], edgecolor="0.15", lw=0.6,
                                zorder=5))
    lo = np.minimum(lo, (spread - np.stack([half_w, down], axis=1)).min(axis=0) + 2.5 * radius)
    hi = np.maximum(hi, (spread + half_w[:, None]).max(axis=0) - 2.5 * radius)
    centres = {r: (float(spread[i, 0]), float(spread[i, 1])) for i, r in enumerate(inp.rooms)}
    return centres, lo, hi


def _pie_slices(dist: Mapping[str, float], top: int, min_fraction: float) -> list[tuple[str, float]]:
    """The ``top`` most probable categories with at least ``min_fraction``, the rest merged as "other"."""
    items = sorted(dist.items(), key=lambda kv: -kv[1])
    total = sum(p for _, p in items)
    items = [(c, p / total) for c, p in items]
    keep = [(c, p) for c, p in items[:top] if p >= min_fraction] or items[:1]
    kept = sum(p for _, p in keep)
    if 1.0 - kept > 1e-3:
        keep.append((_OTHER, 1.0 - kept))
    else:  # a remainder too thin to draw: spread over the shown slices
        keep = [(c, p / kept) for c, p in keep]
    return keep


def _draw_pie(ax, xy, slices, radius: float, ccol) -> None:
    angle = 90.0
    for c, frac in slices:
        col = OTHER_COLOUR if c == _OTHER else ccol[c]
        sweep = 360.0 * frac
        if frac >= 1.0 - 1e-9:
            ax.add_patch(Circle(xy, radius, facecolor=col, edgecolor="white", lw=0.8, zorder=6))
        else:
            ax.add_patch(Wedge(xy, radius, angle, angle + sweep, facecolor=col, edgecolor="white", lw=0.8, zorder=6))
        angle += sweep


def _draw_pies(ax, inp: _MapInputs, centres, labels, radius: float, rcol, ccol, top: int, min_fraction: float):
    """Pies, ground-truth rings and room labels; returns ``(categories shown, whether "other" is shown)``."""
    shown: list[str] = []
    has_other = False
    for r in inp.rooms:
        x, y = centres[r]
        slices = _pie_slices(inp.beliefs[r], top, min_fraction)
        _draw_pie(ax, (x, y), slices, radius, ccol)
        has_other |= any(c == _OTHER for c, _ in slices)
        shown += [c for c, _ in slices if c != _OTHER and c not in shown]
        colour = "black"
        if r in inp.gt:
            ax.add_patch(Circle((x, y), radius * 1.18, facecolor="none", edgecolor=ccol[inp.gt[r]], lw=3.0, zorder=6))
            colour = "darkgreen" if inp.gt[r] == _map_category(inp.beliefs[r]) else "firebrick"
            if inp.gt[r] not in shown:
                shown.append(inp.gt[r])
        # the label's frame has the room's colour: the same colour as its place dots
        ax.text(x, y - radius * 1.3, labels[r], ha="center", va="top", fontsize=_LABEL_FS, color=colour, zorder=7,
                bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "edgecolor": rcol[r], "lw": 1.5,
                      "alpha": 0.9})
    return shown, has_other


def _legend_handles(inp: _MapInputs, ccol, shown: Sequence[str], has_other: bool) -> list:
    handles: list = [Patch(facecolor=ccol[c], edgecolor="white", label=c) for c in inp.cats if c in shown]
    if has_other:
        handles.append(Patch(facecolor=OTHER_COLOUR, edgecolor="white", label="other categories"))
    if inp.gt:
        handles.append(Line2D([], [], marker="o", ls="none", markersize=11, markerfacecolor="none",
                              markeredgecolor="0.3", markeredgewidth=2.5, label="ring: ground truth"))
    if inp.conns:
        handles.append(Line2D([], [], color="0.2", ls="--", lw=1.5, label="connected rooms"))
    if inp.traj is not None:
        handles.append(Line2D([], [], color="black", lw=0.8, label="trajectory"))
    if inp.pxy:
        handles.append(Line2D([], [], marker="o", ls="none", markerfacecolor="0.7", markeredgecolor="0.15",
                              label="places (colour = room,\nas the room label's frame)"))
        handles.append(Line2D([], [], color="0.5", lw=1.2, marker="o", markersize=4, markevery=[0],
                              label="pie moved off its room:\nline to the room's centre"))
    if inp.phs:
        handles.append(Line2D([], [], marker="s", ls="none", markerfacecolor="white", markeredgecolor="0.3",
                              markeredgewidth=2.0, label="placeholder (edge = likely category)"))
    return handles


def semantic_map_on_axes(
    ax,
    cmap,
    room_positions: Mapping[str, Sequence[float]] | None = None,
    *,
    places_xy: Mapping[str, Sequence[float]] | None = None,
    place_room: Mapping[str, str] | None = None,
    room_polygons: Mapping[str, Any] | None = None,
    background=None,
    ground_truth: Mapping[str, str] | None = None,
    trajectory=None,
    connections: Iterable[Sequence[str]] | None = None,
    placeholders_xy: Mapping[str, Sequence[float]] | None = None,
    pie_radius: float | None = None,
    top_categories: int = 4,
    min_fraction: float = 0.03,
    title: str | None = None,
    max_background_px: int = 1600,
    max_detailed_labels: int = 10,
) -> list:
    """Draw Fig. 6 onto the matplotlib Axes ``ax`` (arguments as :func:`plot_semantic_map`).

    Sets the view limits, an equal aspect, the axis labels and the title of ``ax``; adds no legend but
    returns its handles (category patches, then the marks used), e.g. for ``ax.legend(handles=...)``.
    The label layout uses the axes' size on the page, so size the figure before calling.
    """
    inp = _check_inputs(cmap, room_positions, places_xy=places_xy, place_room=place_room,
                        room_polygons=room_polygons, ground_truth=ground_truth, trajectory=trajectory,
                        connections=connections, placeholders_xy=placeholders_xy)
    if top_categories < 1:
        raise ValueError(f"{_WHERE}: top_categories must be >= 1, got {top_categories}")
    if not 0.0 <= min_fraction < 1.0:
        raise ValueError(f"{_WHERE}: min_fraction must lie in [0, 1), got {min_fraction}")
    lo, hi = _content_bounds(inp)
    span = float(max(hi[0] - lo[0], hi[1] - lo[1], 1.0))
    radius = float(pie_radius) if pie_radius is not None else _default_pie_radius(
        np.array([inp.pos[r] for r in inp.rooms]), span)
    if not radius > 0:
        raise ValueError(f"{_WHERE}: pie_radius must be > 0 metres, got {pie_radius!r}")
    background_on_axes(ax, background, max_background_px)  # the view is fitted to the map content
    rcol, ccol = room_colours(inp.rooms), category_colours(inp.cats)
    _draw_layers(ax, inp, cmap, radius, rcol, ccol)
    labels = _room_labels(inp, len(inp.rooms) <= max_detailed_labels)
    centres, lo, hi = _spread_pies(ax, inp, labels, radius, rcol, lo, hi)
    shown, has_other = _draw_pies(ax, inp, centres, labels, radius, rcol, ccol, top_categories, min_fraction)
    pad = radius * 2.5
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad * 1.6, hi[1] + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or "Semantic map: room category distributions")
    return _legend_handles(inp, ccol, shown, has_other)


def plot_semantic_map(cmap, room_positions: Mapping[str, Sequence[float]] | None = None, *,
                      figsize: tuple[float, float] | None = None, dpi: int = 120, path=None, **kwargs):
    """Fig. 6: the semantic map with a pie chart of the category distribution on every room.

    Args:
        cmap: a :class:`~semgraph.conceptual.ConceptualMap` (its posteriors are read with
            ``cmap.category(room)``, which runs inference if an input changed), or a plain mapping
            ``{room: {category: p}}`` / ``{room: Distribution}``.
        room_positions: ``{room: (x, y)}`` in metres, where the pie of each room is drawn. Rooms
            missing here are placed at the mean of their places (``places_xy``) or at the vertex
            mean of their polygon. Every key must be a room of the map.
        places_xy: ``{place: (x, y)}`` metres; drawn as circles coloured by room.
        place_room: ``{place: room}``; defaults to the map's own assignment (ConceptualMap).
        room_polygons: ``{room: (N, 2) vertices}`` metres; filled lightly in the room colour.
        background: an :class:`~semgraph.slam.occupancy_grid.OccupancyGrid`, an object with
            ``map_image`` / ``resolution`` / ``origin`` (e.g. :class:`~semgraph.datasets.cold.ColdGroundTruth`)
            or a tuple ``(image, resolution, origin)`` (see :mod:`semgraph.viz.background`).
        ground_truth: ``{room: category}``; drawn as a ring in the true category's colour and a
            label that is green when the MAP category is right and red (naming the truth) when wrong.
        trajectory: optional ``(T, 2)`` robot positions (m), drawn as a thin black line.
        connections: room pairs to link; defaults to the map's connections.
        placeholders_xy: ``{placeholder: (x, y)}`` metres (ConceptualMap only): each placeholder is
            drawn as a hollow square linked to its room, labelled with p(new room behind it) and the
            most likely category of that room (:meth:`ConceptualMap.placeholder_categories`).
        pie_radius: pie radius in metres; default 4 % of the drawn area's larger side
            (:func:`semgraph.viz.layout.pie_radius`).
        top_categories, min_fraction: each pie shows at most ``top_categories`` slices of at least
            ``min_fraction``; the remainder is one grey "other" slice.
        max_detailed_labels: with at most this many rooms each label also gives the MAP category and
            its probability; otherwise only the room name (and the truth when it is missed).
        max_background_px: larger background images are shown decimated (every k-th pixel) so that
            neither side exceeds this many pixels.
        title: the axes title (default "Semantic map: room category distributions").
        figsize: inches, default ``(11, 8.5)``.
        path: if given, the figure is also written there as PNG (``dpi``).

    Returns the :class:`matplotlib.figure.Figure` (pyplot-free; nothing to close).  To draw into your
    own axes, use :func:`semantic_map_on_axes`.

    Raises ValueError naming the offending key for unknown rooms or places, malformed
    coordinates, polygons, background or ground-truth labels, and for rooms without any position.
    """
    fig = new_figure(figsize or (11.0, 8.5))
    ax = fig.add_axes((0.05, 0.06, 0.68, 0.88))
    handles = semantic_map_on_axes(ax, cmap, room_positions, **kwargs)
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.75, 0.94), fontsize=9, frameon=False,
               title="room category", title_fontsize=10)
    save_png(fig, path, dpi)
    return fig
