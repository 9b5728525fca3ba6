"""The inference engine of semgraph: discrete factors, factor graphs, chain graphs, loopy belief
propagation, exact inference and the UAI / libDAI file formats.

>>> from semgraph.chaingraph import FactorGraph, infer
>>> g = FactorGraph()
>>> room = g.add_variable("room", ["kitchen", "office"])
>>> fid = g.add_factor([room], [0.3, 0.7])
>>> round(float(infer(g).marginals["room"][0]), 3)
0.3

Main entry points
-----------------
* :class:`Variable`, :class:`DiscreteFactor`, :class:`FactorGraph` -- the model;
* :class:`ChainGraph` -- directed + undirected edges, converted with :meth:`ChainGraph.to_factor_graph`;
* :func:`infer` -- ``method="auto" | "bp" | "exact"``; :class:`BeliefPropagation` -- a BP engine that
  keeps its messages for warm starts; :func:`exact_infer` -- junction tree;
* :meth:`InferenceResult.distribution` -- a marginal with its state names (a :class:`Distribution`);
* :func:`load_model` / :func:`save_model` and the readers/writers of :mod:`.formats`.
"""

from semgraph.chaingraph.bp import BeliefPropagation, BPOptions, loopy_bp
from semgraph.chaingraph.chain_graph import ChainGraph, ChainGraphConversion, ChainGraphError
from semgraph.chaingraph.compiled import CompiledGraph, compile_graph
from semgraph.chaingraph.distribution import Distribution
from semgraph.chaingraph.elimination import (
    AUTO_EXACT_MAX_TOTAL_ENTRIES,
    ExactCost,
    JunctionTree,
    elimination_order,
    exact_cost,
    interaction_graph,
    junction_tree,
    min_fill_order,
)
from semgraph.chaingraph.exact import ExactInferenceTooLarge, exact_infer
from semgraph.chaingraph.factor import DiscreteFactor, FactorError, Variable, factor_product
from semgraph.chaingraph.factor_graph import FactorGraph, from_factors
from semgraph.chaingraph.formats import (
    FormatError,
    load_model,
    read_fg,
    read_mar,
    read_uai,
    read_uai_evidence,
    save_model,
    write_fg,
    write_mar,
    write_uai,
    write_uai_evidence,
)
from semgraph.chaingraph.inference import exact_is_cheap, infer
from semgraph.chaingraph.result import (
    InconsistentEvidenceError,
    InferenceResult,
    NonConvergenceWarning,
    NoSupportError,
    SupportWarning,
)

__all__ = [
    "Distribution",
    "AUTO_EXACT_MAX_TOTAL_ENTRIES",
    "ChainGraphConversion",
    "JunctionTree",
    "elimination_order",
    "interaction_graph",
    "BPOptions",
    "BeliefPropagation",
    "ChainGraph",
    "ChainGraphError",
    "CompiledGraph",
    "DiscreteFactor",
    "ExactCost",
    "ExactInferenceTooLarge",
    "FactorError",
    "FactorGraph",
    "FormatError",
    "InconsistentEvidenceError",
    "InferenceResult",
    "NonConvergenceWarning",
    "NoSupportError",
    "SupportWarning",
    "Variable",
    "compile_graph",
    "exact_cost",
    "exact_infer",
    "exact_is_cheap",
    "factor_product",
    "from_factors",
    "infer",
    "junction_tree",
    "load_model",
    "loopy_bp",
    "min_fill_order",
    "read_fg",
    "read_mar",
    "read_uai",
    "read_uai_evidence",
    "save_model",
    "write_fg",
    "write_mar",
    "write_uai",
    "write_uai_evidence",
]
