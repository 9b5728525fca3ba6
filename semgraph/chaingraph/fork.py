"""Forking a BP engine: an independent engine for *what-if* evidence that starts from the current
compiled structure and messages instead of copying the graph and running cold.

:func:`fork_engine` returns a :class:`~semgraph.chaingraph.BeliefPropagation` bound to an
:class:`EvidenceFork` of the engine's graph: the fork shares the (immutable) variables and factors
of the original and owns its hard and soft evidence. Evidence edits on the fork are local changes,
so its next :meth:`~semgraph.chaingraph.BeliefPropagation.run` warm-starts from the original's
messages and only updates as far as the change spreads; the original graph and engine are never
touched. Structure edits on the fork are refused (they would change the shared structure).
"""

from __future__ import annotations

import copy

import numpy as np

from semgraph.chaingraph.bp import BeliefPropagation
from semgraph.chaingraph.bp_state import MessageState
from semgraph.chaingraph.factor import FactorError
from semgraph.chaingraph.factor_graph import FactorGraph

__all__ = ["EvidenceFork", "fork_engine"]


class EvidenceFork(FactorGraph):
    """A factor graph sharing the variables and factors of another one, with its own evidence."""

    def __init__(self, base: FactorGraph) -> None:  # noqa: D107 - see the class docstring
        self.__dict__.update(base.__dict__)  # shared structure dicts (never edited through the fork)
        self._base, self._base_version = base, base.structure_version
        self.evidence = dict(base.evidence)
        self.likelihoods = dict(base.likelihoods)
        self._evidence_log = []  # changes made on the fork after base.evidence_version

    def _refuse(self, *args, **kwargs):
        raise FactorError("an evidence fork shares the structure of its graph: it can change evidence only "
                          "(copy() it to edit variables or factors)")

    add_variable = remove_variable = add_factor = remove_factor = replace_factor_table = _refuse

    @property
    def structure_version(self) -> int:
        """The base graph's structure version when the fork was made; a fork whose base has been
        edited since (it shares the base's variables and factors) refuses to be used."""
        if self._base.structure_version != self._base_version:
            raise FactorError("the graph this evidence fork was made from has changed its variables or factors "
                              "since; make a new fork")
        return self._base_version

    def copy(self) -> FactorGraph:
        return FactorGraph.copy(self)


def fork_engine(engine: BeliefPropagation) -> BeliefPropagation:
    """An engine on an :class:`EvidenceFork` of ``engine.graph`` that warm-starts from ``engine``'s
    compiled structure and messages (the engine must have run on the current structure)."""
    graph = engine.graph
    cg = engine.compiled
    st = engine._state
    if cg is None or st is None or cg.structure_version != graph.structure_version:
        raise FactorError("fork_engine(): run the engine on the current graph first")
    cg.refresh_evidence(graph)  # the fork's change log starts from the original's current evidence
    fork_graph = EvidenceFork(graph)
    new = BeliefPropagation.__new__(BeliefPropagation)
    new.__dict__.update(engine.__dict__)
    new.graph = fork_graph
    new.options = copy.copy(engine.options)
    # compiled graph: structure arrays shared (read-only); evidence-dependent arrays shared too and
    # copied by whichever of the two graphs writes into one first (copy-on-write, CompiledGraph._own)
    cg2 = copy.copy(cg)
    cg2._sharers = []
    cg2.leaf_unary_log = list(cg.leaf_unary_log)
    cg2.leaf_message_log = list(cg.leaf_message_log)
    cg.share_with(cg2)
    new.compiled = cg2
    # messages and belief accumulators
    st2 = MessageState.__new__(MessageState)
    st2.__dict__.update(st.__dict__)
    st2.cg = cg2
    for name, value in st.__dict__.items():
        if isinstance(value, np.ndarray) and name not in ("core_states", "es", "core_offset", "core_state_var",
                                                          "edge_core_var"):
            setattr(st2, name, value.copy())
    if st.M_fin is st.M:
        st2.M_fin = st2.M
    new._state = st2
    return new
