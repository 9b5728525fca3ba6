"""Fig. 7 of Pronobis & Jensfelt (ICRA 2012, Sec. VIII): the development of every room's beliefs.

For every room, the beliefs over the inference events of :attr:`ConceptualMap.history
<semgraph.conceptual.ConceptualMap.history>` -- room category, room-level property values and object
presence -- as heat maps (darker = more probable, white dots = MAP value, thick dashed box =
ground-truth category; the paper's style) or as line plots.

* :func:`belief_panel_on_axes` draws one panel (one room, one kind of belief) onto a caller's Axes;
* :func:`plot_belief_evolution` makes the Figure: a grid of rooms, each a column of panels.

The matrices come from :mod:`semgraph.viz.belief_tables`.

>>> from matplotlib.figure import Figure
>>> history = [{"index": i, "trigger": f"event {i}",
...             "rooms": {"r1": {"category": {"kitchen": 0.5 + 0.2 * i, "bathroom": 0.5 - 0.2 * i}}}}
...            for i in range(3)]
>>> fig = plot_belief_evolution(history, ground_truth={"r1": "kitchen"})
>>> ax = Figure().add_subplot()
>>> [h.get_label() for h in belief_panel_on_axes(ax, history, "r1", style="lines", truth="kitchen")]
['bathroom', 'kitchen']
>>> ax.get_title()
'r1: kitchen'
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import Colormap
from matplotlib.gridspec import GridSpec
from matplotlib.patches import Patch, Rectangle

from semgraph.viz._checks import _did_you_mean, _resolve_label, _select
from semgraph.viz._figure import new_figure, save_png
from semgraph.viz.belief_tables import (
    _events,
    _ordered_union,
    _room_matrix,
    _short,
    belief_table,
    significant_columns,
)
from semgraph.viz.colours import FONT, category_colours

__all__ = ["belief_panel_on_axes", "plot_belief_evolution"]

_WHERE = "plot_belief_evolution"
_STYLES = ("heatmap", "lines")


@dataclass
class _PanelStyle:
    """What all panels of one figure share."""

    style: str
    ccol: dict  # category -> colour
    used_cats: list[str]  # categories in the lines-style legend
    col_w: float  # inches per room column (sets the tick spacing)
    compressed: bool  # some room skips events
    greys: Colormap


def _greys() -> Colormap:
    return colormaps["Greys"].with_extremes(bad=(1.0, 1.0, 0.85))


def _draw_heatmap(ax, kind: str, labels: list[str], idx: list[int], full: np.ndarray, truth, greys) -> None:
    ax.imshow(full, cmap=greys, vmin=0.0, vmax=1.0, aspect="auto", interpolation="nearest",
              extent=(-0.5, len(idx) - 0.5, len(labels) - 0.5, -0.5))
    if kind == "objects":
        rows_, cols_ = np.nonzero(np.nan_to_num(full, nan=0.0) > 0.5)
    elif len(idx) and full.size:
        cols_ = np.nonzero(np.any(np.isfinite(full), axis=0))[0]
        rows_ = np.array([int(np.nanargmax(full[:, j])) for j in cols_], dtype=int)
    else:
        rows_ = cols_ = np.zeros(0, dtype=int)
    dot = float(np.clip(9.0 * 40.0 / max(len(idx), 1), 1.0, 9.0))  # smaller dots in narrow cells
    ax.scatter(cols_, rows_, s=dot, c="white", edgecolors="0.45", linewidths=0.4 if dot > 3 else 0.0, zorder=3)
    if kind == "category" and truth is not None:
        i = labels.index(truth)
        ax.add_patch(Rectangle((-0.5, i - 0.5), len(idx), 1.0, fill=False, ls="--", lw=2.0, edgecolor="tab:red",
                               zorder=4, clip_on=False))
    ax.set_yticks(range(len(labels)))
    ax.set_ylim(len(labels) - 0.5, -0.5)
    for j in np.nonzero(np.diff(np.asarray(idx)) > 1)[0]:  # skipped events: a thin gap marker
        ax.axvline(j + 0.5, color="tab:blue", lw=0.8, alpha=0.6, zorder=2)


def _draw_lines(ax, kind: str, labels: list[str], idx: list[int], full: np.ndarray, truth, st: _PanelStyle) -> list:
    """Stacked category probabilities or one line per value / object; returns the legend handles."""
    x = np.arange(len(idx))
    if kind == "category":
        data = np.nan_to_num(full, nan=0.0)
        xs = x if len(x) > 1 else np.array([-0.4, 0.4])
        data = data if len(x) > 1 else np.repeat(data, 2, axis=1)
        ax.stackplot(xs, data, colors=[st.ccol[c] for c in labels], labels=labels)
        if truth is not None:
            ax.plot(xs, data[labels.index(truth)], color="black", ls="--", lw=2.2, zorder=4)
        ax.set_ylim(0.0, 1.0)
        handles = [Patch(facecolor=st.ccol[c], label=c) for c in reversed(st.used_cats)]
    else:
        cm = colormaps["tab10"]
        handles = [ax.plot(x, full[i], marker="o", ms=2.5, lw=1.2, color=cm(i % 10), label=lab)[0]
                   for i, lab in enumerate(labels)]
        ax.set_ylim(-0.03, 1.03)
    ax.set_xlim(-0.5, max(len(idx) - 0.5, 0.5))
    ax.grid(alpha=0.3, lw=0.5)
    return handles


def _label_axes(ax, kind: str, name, labels: list[str], idx: list[int], st: _PanelStyle, *, y_labels: bool,
                x_labels: bool) -> None:
    heatmap = st.style == "heatmap"
    section = {"category": "category", "property": str(name), "objects": "P(object)"}[kind]
    if y_labels:
        if heatmap:
            ax.set_yticklabels(labels, fontsize=FONT)
            if kind == "category":
                for tick, lab in zip(ax.get_yticklabels(), labels):
                    tick.set_color(tuple(0.75 * np.asarray(st.ccol[lab])))
        ax.set_ylabel(section, fontsize=FONT + 1, rotation=0 if heatmap else 90, ha="right", va="center",
                      labelpad=78 if heatmap else 4)
    elif heatmap:
        ax.set_yticklabels([])
    ax.tick_params(axis="both", labelsize=FONT, length=2)
    if not heatmap and not y_labels:
        ax.set_yticklabels([])
    step = max(1, math.ceil(len(idx) / max(2, int(st.col_w / 0.45))))
    x = np.arange(len(idx))
    ax.set_xticks(x[::step])
    if x_labels:
        ax.set_xticklabels([str(v) for v in idx[::step]], fontsize=FONT)
        ax.set_xlabel("inference event" + (" (compressed)" if st.compressed else ""), fontsize=FONT + 1)
    else:
        ax.tick_params(axis="x", labelbottom=False)


def _room_title(ax, room: str, final: str | None, truth: str | None) -> None:
    head = room if final is None else f"{room}: {final}"
    colour = "black"
    if truth is not None:
        ok = final == truth
        head += "" if ok else f"\n(truth: {truth})"
        colour = "darkgreen" if ok else "firebrick"
    ax.set_title(head, fontsize=FONT + 2, color=colour)


def _draw_panel(ax, room: str, kind: str, name, labels: list[str], idx: list[int], full: np.ndarray,
                truth: str | None, st: _PanelStyle, *, y_labels: bool, x_labels: bool, title: bool) -> list:
    """One panel; returns its legend handles (none for heat maps)."""
    if st.style == "heatmap":
        _draw_heatmap(ax, kind, labels, idx, full, truth, st.greys)
        handles: list = []
    else:
        handles = _draw_lines(ax, kind, labels, idx, full, truth, st)
    _label_axes(ax, kind, name, labels, idx, st, y_labels=y_labels, x_labels=x_labels)
    if title:
        final = None
        if kind == "category" and len(idx) and np.any(np.isfinite(full[:, -1])):
            final = labels[int(np.nanargmax(full[:, -1]))]
        _room_title(ax, room, final, truth)
    return handles


def _legend(ax, handles: list) -> None:
    ax.legend(handles=handles, fontsize=FONT, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)


def _used_categories(events, rooms, categories, truths) -> list[str]:
    """Categories that are a ground truth or reach 0.02 in some shown room at some event."""
    return [c for c in categories if c in truths or any(
        float(e["rooms"][r]["category"].get(c, 0.0)) >= 0.02 for e in events for r in rooms if r in e["rooms"])]


def _compressed(idx_lists) -> bool:
    return any(len(idx) > 1 and np.any(np.diff(idx) > 1) for idx in idx_lists)


def belief_panel_on_axes(ax, history, room: str, kind: str = "category", name: str | None = None, *,
                         style: str = "heatmap", truth: str | None = None, min_change: float = 0.0,
                         legend: bool = True, title: bool = True) -> list:
    """Draw one panel of Fig. 7 -- room ``room``'s beliefs of ``kind`` (``"category"``, ``"property"``
    with ``name``, or ``"objects"``; see :func:`~semgraph.viz.belief_tables.belief_table`) over the inference
    events -- onto the matplotlib Axes ``ax``, in the look of :func:`plot_belief_evolution`.

    ``truth``: the room's true category (category panel: dashed box / line; the title says whether the
    final MAP category is right).  ``min_change``: only events that moved this panel's beliefs by more than
    this are columns (:func:`~semgraph.viz.belief_tables.significant_columns`).  With ``legend`` (lines
    style) a legend is placed right of the axes; with ``title`` the room (and its final MAP category) is the
    title.  Returns the legend handles (empty for heat maps).  Raises ValueError for an unknown room, kind,
    property, truth category or style.
    """
    if style not in _STYLES:
        raise ValueError(f"belief_panel_on_axes: style must be 'heatmap' or 'lines', got {style!r}")
    if not 0.0 <= float(min_change) < 1.0:
        raise ValueError(f"belief_panel_on_axes: min_change must lie in [0, 1), got {min_change}")
    events = _events(history)
    labels, idx, full = belief_table(events, room, kind, name)
    cats = _ordered_union(e["rooms"][room]["category"] for e in events if room in e["rooms"])
    if truth is not None:
        truth = _resolve_label(str(truth), cats, None, f"belief_panel_on_axes: truth of room {room!r}")
    keep = significant_columns(full, float(min_change))
    idx, full = [idx[j] for j in keep], full[:, keep]
    box = ax.get_position(original=True)
    st = _PanelStyle(style, category_colours(cats), _used_categories(events, [room], cats, {truth}),
                     col_w=box.width * ax.get_figure().get_figwidth(), compressed=_compressed([idx]),
                     greys=_greys())
    handles = _draw_panel(ax, room, kind, name, labels, idx, full, truth, st, y_labels=True, x_labels=True,
                          title=title)
    if legend and handles:
        _legend(ax, handles)
    return handles


@dataclass
class _Selection:
    """The checked inputs of Fig. 7: events, rooms shown, panels ``(kind, name, row labels)`` per room."""

    events: list[dict]
    rooms: list[str]
    panels: list[tuple[str, str | None, list[str]]]
    gt: dict[str, str]
    categories: list[str]


def _select_inputs(history, ground_truth, rooms, objects, properties) -> _Selection:
    events = _events(history)
    all_rooms = _ordered_union(e["rooms"] for e in events)
    if not all_rooms:
        raise ValueError(f"{_WHERE}: no event of the history has any room")
    sel_rooms = _select(rooms, all_rooms, "room", f"{_WHERE}: rooms")
    if not sel_rooms:
        raise ValueError(f"{_WHERE}: rooms is empty")
    room_beliefs = [b for e in events for b in e["rooms"].values()]
    all_cats = _ordered_union(b["category"] for b in room_beliefs)
    sel_props = _select(properties, _ordered_union(b.get("properties", {}) for b in room_beliefs), "property",
                        f"{_WHERE}: properties")
    sel_objs = _select(objects, _ordered_union(b.get("objects", {}) for b in room_beliefs), "object",
                       f"{_WHERE}: objects")
    gt: dict[str, str] = {}
    for r, label in (ground_truth or {}).items():
        if r not in all_rooms:
            raise _did_you_mean("room", r, all_rooms, f"{_WHERE}: ground_truth")
        gt[r] = _resolve_label(str(label), all_cats, None, f"{_WHERE}: ground_truth[{r!r}]")
    prop_values = {k: _ordered_union(b.get("properties", {}).get(k, {}) for b in room_beliefs) for k in sel_props}
    panels: list[tuple[str, str | None, list[str]]] = [("category", None, all_cats)]
    panels += [("property", k, prop_values[k]) for k in sel_props if prop_values[k]]
    if sel_objs:
        panels.append(("objects", None, sel_objs))
    return _Selection(events, sel_rooms, panels, gt, all_cats)


def _room_columns(sel: _Selection, min_change: float) -> dict[str, tuple[list[int], list[np.ndarray]]]:
    """Per room: the event indices shown (events that moved any of its panels by > ``min_change``) and
    each panel's ``(n_labels, n_shown)`` matrix."""
    out = {}
    for r in sel.rooms:
        mats = []
        for kind, name, labels in sel.panels:
            idx, full = _room_matrix(sel.events, r, kind, name, labels)
            mats.append(full)
        keep = significant_columns(np.vstack(mats), min_change)
        out[r] = ([idx[j] for j in keep], [m[:, keep] for m in mats])
    return out


@dataclass
class _Layout:
    """Sizes in inches of the room grid, the trigger list and the whole figure."""

    n_cols: int
    n_rows: int
    heights: list[float]
    col_w: float
    block_h: float
    gap_h: float
    trig_lines: list[str]
    trig_cols: int
    trig_rows: int
    trig_h: float
    fig_w: float
    fig_h: float


def _layout(sel: _Selection, n_events_shown: int, style: str, max_columns: int, show_triggers: bool) -> _Layout:
    heights = [max(len(lab), 2) if style == "heatmap" else 4.0 for _, _, lab in sel.panels]
    if style == "lines":
        heights[0] = 6.0
    n_cols = min(max_columns, len(sel.rooms))
    n_rows = math.ceil(len(sel.rooms) / n_cols)
    col_w = min(1.4 + 0.2 * max(n_events_shown, 6), 7.5)  # inches per room column
    row_unit = 0.19 if style == "heatmap" else 0.32
    block_h = row_unit * sum(heights) + 0.42 * (len(sel.panels) - 1) + 0.25  # one room's panels (inches)
    gap_h = 1.25  # x label of a grid row + the (two-line) titles of the next one
    trig_lines = [f"{e['index']}: {_short(e['trigger'], 70)}" for e in sel.events] if show_triggers else []
    trig_cols = max(1, min(3, int((2.4 + col_w * n_cols) // 6.0)))
    trig_rows = math.ceil(len(trig_lines) / trig_cols) if trig_lines else 0
    trig_h = 0.2 * trig_rows + (0.5 if trig_lines else 0.0)
    fig_w = 2.4 + col_w * n_cols
    fig_h = block_h * n_rows + gap_h * (n_rows - 1) + trig_h + 1.9
    return _Layout(n_cols, n_rows, heights, col_w, block_h, gap_h, trig_lines, trig_cols, trig_rows, trig_h,
                   fig_w, fig_h)


def _draw_rooms(fig, sel: _Selection, room_data, lay: _Layout, st: _PanelStyle) -> None:
    outer = GridSpec(lay.n_rows, lay.n_cols, figure=fig, left=2.2 / lay.fig_w, right=1.0 - 0.15 / lay.fig_w,
                     top=1.0 - 1.25 / lay.fig_h, bottom=(lay.trig_h + 0.75) / lay.fig_h,
                     hspace=lay.gap_h / lay.block_h, wspace=0.14)
    for k, r in enumerate(sel.rooms):
        gr, gc = divmod(k, lay.n_cols)
        inner = outer[gr, gc].subgridspec(len(sel.panels), 1, height_ratios=lay.heights, hspace=0.42)
        first_ax = None
        for pi, (kind, name, labels) in enumerate(sel.panels):
            ax = fig.add_subplot(inner[pi, 0], sharex=first_ax)
            first_ax = first_ax or ax
            idx, full = room_data[r][0], room_data[r][1][pi]
            handles = _draw_panel(ax, r, kind, name, labels, idx, full, sel.gt.get(r), st, y_labels=gc == 0,
                                  x_labels=pi == len(sel.panels) - 1, title=pi == 0)
            if handles and (gc == lay.n_cols - 1 or k == len(sel.rooms) - 1):
                _legend(ax, handles)


def _draw_notes(fig, lay: _Layout, style: str, gt, compressed: bool, min_change: float, title) -> None:
    """The trigger list under the plots, the figure title and the reading note."""
    if lay.trig_lines:
        per = lay.trig_rows
        for c in range(lay.trig_cols):
            chunk = lay.trig_lines[c * per:(c + 1) * per]
            if chunk:
                fig.text(0.02 + c * 0.96 / lay.trig_cols, (lay.trig_h - 0.15) / lay.fig_h, "\n".join(chunk),
                         fontsize=FONT, va="top", ha="left", family="monospace")
        fig.text(0.02, (lay.trig_h - 0.05) / lay.fig_h, "events (index: trigger)", fontsize=FONT + 1, va="bottom",
                 ha="left")
    note = ("darker = more probable, white dots = MAP value" if style == "heatmap" else
            "stacked category probabilities; one line per value / object")
    if gt:
        note += "; dashed = ground-truth category"
    if compressed:
        note += (f"\ncompressed time axis: per room only the events that changed its beliefs by more than "
                 f"{min_change:g} are columns (ticks = event index; blue line = events skipped)")
    fig.suptitle(f"{title or 'Belief evolution over inference events'}\n", fontsize=FONT + 4,
                 y=1.0 - 0.08 / lay.fig_h, va="top")
    fig.text(0.5, 1.0 - 0.45 / lay.fig_h, note, fontsize=FONT, ha="center", va="top", color="0.3")


def plot_belief_evolution(
    history,
    *,
    ground_truth: Mapping[str, str] | None = None,
    rooms: Sequence[str] | None = None,
    objects: Sequence[str] | None = None,
    properties: Sequence[str] | None = None,
    style: str = "heatmap",
    min_change: float | None = None,
    max_columns: int = 4,
    show_triggers: bool | None = None,
    title: str | None = None,
    dpi: int = 110,
    path=None,
):
    """Fig. 7: the development of every room's beliefs over the inference events.

    Args:
        history: :attr:`ConceptualMap.history` (a list of ``HistoryEvent``), the ``"history"`` list
            of a map JSON file, or the map itself. Events are columns, x = event index.
        ground_truth: ``{room: category}``; the true category's row is boxed with a thick dashed
            line (heat map) or drawn as a thick dashed line (lines), and the room's title says
            whether the final MAP category is right.
        rooms: rooms to show, in this order (default: all, by first appearance).
        objects, properties: object classes / properties to show (default all; ``[]`` hides the
            panel).
        style: ``"heatmap"`` -- the paper's cells (darker = more probable, white dots = MAP value;
            for objects, a dot where P(present) > 0.5) -- or ``"lines"`` -- stacked category
            probabilities and one line per property value / object.
        min_change: per room, only events that moved one of its shown beliefs by more than this
            (max absolute change since the last shown event) are columns -- the paper's
            significant-change events seen from that room; the first and last events are always
            shown. Default: 0.02 for histories longer than 60 events, else 0 (every event).
            Tick labels are the true event indices, so columns may skip indices.
        max_columns: rooms per row of the figure grid.
        show_triggers: list "event index: trigger" under the plots (default: when <= 40 events).
        path: if given, the figure is also written there as PNG (``dpi``).

    Each room's panels only span the events in which the room exists (a room added later starts
    later; a merged room stops). Returns the :class:`matplotlib.figure.Figure`.  One panel alone, in a
    caller's axes: :func:`belief_panel_on_axes`.

    Raises ValueError for an empty or malformed history (naming ``history[i]...``), and for
    unknown rooms, objects, properties, ground-truth rooms or categories.
    """
    if style not in _STYLES:
        raise ValueError(f"{_WHERE}: style must be 'heatmap' or 'lines', got {style!r}")
    if max_columns < 1:
        raise ValueError(f"{_WHERE}: max_columns must be >= 1, got {max_columns}")
    sel = _select_inputs(history, ground_truth, rooms, objects, properties)
    if min_change is None:
        min_change = 0.02 if len(sel.events) > 60 else 0.0
    if not 0.0 <= float(min_change) < 1.0:
        raise ValueError(f"{_WHERE}: min_change must lie in [0, 1), got {min_change}")
    room_data = _room_columns(sel, float(min_change))
    compressed = _compressed(room_data[r][0] for r in sel.rooms)
    show_triggers = len(sel.events) <= 40 if show_triggers is None else bool(show_triggers)
    lay = _layout(sel, max(len(room_data[r][0]) for r in sel.rooms), style, max_columns, show_triggers)
    st = _PanelStyle(style, category_colours(sel.categories),
                     _used_categories(sel.events, sel.rooms, sel.categories, set(sel.gt.values())), lay.col_w,
                     compressed, _greys())
    fig = new_figure((lay.fig_w, lay.fig_h))
    _draw_rooms(fig, sel, room_data, lay, st)
    _draw_notes(fig, lay, style, sel.gt, compressed, float(min_change), title)
    save_png(fig, path, dpi)
    return fig
