"""Robot trajectories over the occupancy grid (``semgraph run --log`` and the SLAM benchmarks).

A :class:`Track` is one labelled ``(T, >= 2)`` array of positions in world metres (only x, y are drawn);
:func:`trajectories_on_axes` draws tracks, an optional grid (:mod:`semgraph.viz.background`) and loop
closures (orange segments) onto a caller's matplotlib Axes; :func:`plot_trajectories` makes the Figure,
adds the legend and writes a PNG.

>>> import numpy as np
>>> from matplotlib.figure import Figure
>>> ax = Figure().add_subplot()
>>> est = Track("estimate", np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]]))
>>> [h.get_label() for h in trajectories_on_axes(ax, [est], margin=1.0)]
['estimate']
>>> [float(v) for v in (*ax.get_xlim(), *ax.get_ylim())]
[-1.0, 5.0, -1.0, 4.0]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from semgraph.viz._figure import new_figure, save_png
from semgraph.viz.background import background_on_axes

__all__ = ["Track", "plot_trajectories", "trajectories_on_axes"]


@dataclass(frozen=True)
class Track:
    """One trajectory: ``xy`` ``(T, >= 2)`` world metres (columns beyond x, y, e.g. yaw, are ignored),
    drawn as a line of ``colour``, ``width`` points and ``alpha``; with ``fit_view`` the view is fitted to it
    (switch it off for a drifting dead-reckoning track)."""

    label: str
    xy: np.ndarray
    colour: str = "tab:blue"
    width: float = 0.8
    alpha: float = 1.0
    fit_view: bool = True


def _checked_xy(track: Track, i: int) -> np.ndarray:
    try:
        xy = np.asarray(track.xy, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"trajectories[{i}] ({track.label!r}): positions must be numbers") from None
    if xy.ndim != 2 or xy.shape[1] < 2 or len(xy) == 0 or not np.all(np.isfinite(xy[:, :2])):
        raise ValueError(f"trajectories[{i}] ({track.label!r}): expected a non-empty (T, 2) array of finite "
                         f"positions in metres, got shape {xy.shape}")
    return xy[:, :2]


def _checked_segments(loop_closures) -> np.ndarray:
    seg = np.asarray(loop_closures if loop_closures is not None else np.zeros((0, 2, 2)), dtype=float)
    if seg.size == 0:
        return np.zeros((0, 2, 2))
    if seg.ndim != 3 or seg.shape[1:] != (2, 2) or not np.all(np.isfinite(seg)):
        raise ValueError(f"loop_closures: expected (K, 2, 2) finite segment end points (x, y) in metres, got "
                         f"shape {seg.shape}")
    return seg


def trajectories_on_axes(ax, tracks: Sequence[Track], *, grid=None, loop_closures=None, margin: float | None = 5.0,
                         xlabel: str = "x [m]") -> list:
    """Draw ``grid`` (an OccupancyGrid or map image, optional), the ``tracks`` and ``loop_closures``
    (``(K, 2, 2)``: the two end positions of each closure, metres) onto the matplotlib Axes ``ax``; the view
    spans the ``fit_view`` tracks plus ``margin`` metres (``margin=None``: the whole grid).
    Returns the legend handles (one line per track).
    Raises ValueError naming the malformed track or the loop closures."""
    if not tracks:
        raise ValueError("trajectories: no track given")
    xys = [_checked_xy(t, i) for i, t in enumerate(tracks)]
    seg = _checked_segments(loop_closures)
    extent = background_on_axes(ax, grid, where="plot_trajectories")
    handles = [ax.plot(xy[:, 0], xy[:, 1], color=t.colour, lw=t.width, alpha=t.alpha, label=t.label)[0]
               for t, xy in zip(tracks, xys)]
    for a, b in seg:
        ax.plot([a[0], b[0]], [a[1], b[1]], color="orange", lw=0.6)
    if margin is None and extent is not None:  # the whole grid
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
    else:
        fit = np.vstack([xy for t, xy in zip(tracks, xys) if t.fit_view] or xys)
        lo, hi = fit.min(0) - (margin or 0.0), fit.max(0) + (margin or 0.0)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel(xlabel)
    ax.set_ylabel("y [m]")
    return handles


def plot_trajectories(tracks: Sequence[Track], *, grid=None, loop_closures=None, margin: float | None = 5.0,
                      title: str | None = None, xlabel: str = "x [m]", figsize=(9.0, 9.0), dpi: int = 110,
                      path=None):
    """The Figure of :func:`trajectories_on_axes` with ``title`` and a legend (lower right); written as PNG
    to ``path`` when given.  Returns the :class:`matplotlib.figure.Figure` (pyplot-free)."""
    fig = new_figure(figsize)
    ax = fig.add_subplot()
    handles = trajectories_on_axes(ax, tracks, grid=grid, loop_closures=loop_closures, margin=margin, xlabel=xlabel)
    if title:
        ax.set_title(title)
    ax.legend(handles=handles, loc="lower right", fontsize=8)
    save_png(fig, path, dpi)
    return fig
