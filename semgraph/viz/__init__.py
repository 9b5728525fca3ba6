"""Figures of semgraph, all in one place (matplotlib, pyplot-free: safe in worker processes).

* :mod:`semgraph.viz.figures` -- Fig. 6 (:func:`plot_semantic_map`) and Fig. 7
  (:func:`plot_belief_evolution`) of Pronobis & Jensfelt (ICRA 2012), category colours, belief tables;
* :mod:`semgraph.viz.mapper_figures` -- both figures of a mapper's result as PNGs (:func:`write_mapper_figures`);
* :mod:`semgraph.viz.summary` -- the evaluation summary (:func:`plot_summary`).

Sub-modules are imported on first attribute access, so ``import semgraph.viz`` does not import matplotlib.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "figures": ("belief_table", "category_colours", "plot_belief_evolution", "plot_semantic_map",
                "significant_columns", "spread_boxes"),
    "summary": ("plot_summary",),
    "mapper_figures": ("write_mapper_figures",),
}
_WHERE = {name: mod for mod, names in _EXPORTS.items() for name in names}
__all__ = sorted(_WHERE)


def __getattr__(name: str):
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module 'semgraph.viz' has no attribute {name!r}")
    return getattr(importlib.import_module(f"semgraph.viz.{mod}"), name)


def __dir__():
    return sorted([*_WHERE, *_EXPORTS, "__doc__"])
