"""Figures of semgraph, all in one place (matplotlib, pyplot-free: safe in worker processes).

Every figure has a ``*_on_axes(ax, ...)`` function that draws onto a caller's matplotlib Axes (compose
your own figures) and a ``plot_*`` function that makes the Figure, adds the legend and, with ``path``,
writes a PNG atomically:

* :mod:`semgraph.viz.semantic_map` -- Fig. 6 of Pronobis & Jensfelt (ICRA 2012):
  :func:`semantic_map_on_axes`, :func:`plot_semantic_map`;
* :mod:`semgraph.viz.belief_evolution` -- Fig. 7: :func:`belief_panel_on_axes`, :func:`plot_belief_evolution`;
  the matrices behind it in :mod:`semgraph.viz.belief_tables` (:func:`belief_table`,
  :func:`significant_columns`);
* :mod:`semgraph.viz.trajectory` -- robot trajectories over the grid: :class:`Track`,
  :func:`trajectories_on_axes`, :func:`plot_trajectories`;
* :mod:`semgraph.viz.topology` -- the topological map (places by room, doorways, placeholders):
  :func:`topology_on_axes`, :func:`plot_topology`;
* :mod:`semgraph.viz.summary` -- the evaluation summary: :func:`accuracy_over_time_on_axes`,
  :func:`ablations_on_axes`, :func:`plot_summary`;
* :mod:`semgraph.viz.mapper_figures` -- both figures of a mapper's result as PNGs (:func:`write_mapper_figures`);
* :mod:`semgraph.viz.segmentation` -- colour preview of a room segmentation (:func:`room_label_preview`);
* helpers: :mod:`semgraph.viz.colours` (:func:`category_colours`, :func:`room_colours`),
  :mod:`semgraph.viz.layout` (:func:`spread_boxes`, :func:`pie_radius`), :mod:`semgraph.viz.background`
  (:func:`background_on_axes`).

Sub-modules are imported on first attribute access, so ``import semgraph.viz`` does not import matplotlib:

>>> import semgraph.viz
>>> callable(semgraph.viz.category_colours)
True
>>> "plot_semantic_map" in dir(semgraph.viz)
True
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "semantic_map": ("plot_semantic_map", "semantic_map_on_axes"),
    "belief_evolution": ("belief_panel_on_axes", "plot_belief_evolution"),
    "belief_tables": ("belief_table", "significant_columns"),
    "trajectory": ("Track", "plot_trajectories", "trajectories_on_axes"),
    "topology": ("plot_topology", "topology_on_axes"),
    "summary": ("ablations_on_axes", "accuracy_over_time_on_axes", "plot_summary"),
    "mapper_figures": ("write_mapper_figures",),
    "segmentation": ("room_label_preview",),
    "colours": ("category_colours", "room_colours"),
    "layout": ("pie_radius", "spread_boxes"),
    "background": ("background_on_axes",),
}
_WHERE = {name: mod for mod, names in _EXPORTS.items() for name in names}
__all__ = [  # noqa: RUF022 -- grouped by sub-module, as _EXPORTS
    "plot_semantic_map", "semantic_map_on_axes",
    "belief_panel_on_axes", "plot_belief_evolution",
    "belief_table", "significant_columns",
    "Track", "plot_trajectories", "trajectories_on_axes",
    "plot_topology", "topology_on_axes",
    "ablations_on_axes", "accuracy_over_time_on_axes", "plot_summary",
    "write_mapper_figures",
    "room_label_preview",
    "category_colours", "room_colours",
    "pie_radius", "spread_boxes",
    "background_on_axes",
]


def __getattr__(name: str):
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'semgraph.viz' has no attribute {name!r}")
    return getattr(importlib.import_module(f"semgraph.viz.{mod}"), name)


def __dir__():
    return sorted([*_WHERE, *_EXPORTS, "__doc__"])
