"""Compiled (numba) kernel of the *sequential* BP schedule: factors updated one at a time.

A sequential schedule updates a factor's outgoing messages from the latest messages of all other
factors, so it cannot be expressed as a few whole-graph array operations; it is written here as a
plain loop compiled by numba (``cache=True``: compiled once per machine), over the same flat arrays
as the vectorised kernel (see :mod:`semgraph.chaingraph.compiled`). Each sweep visits the factors in
a fresh random order (seeded), like libDAI's ``SEQRND``.

Numerics are log-domain throughout: a variable -> factor message is the sum of the variable's unary
log-potential and the log messages of its *other* factors (summed explicitly, so no ``-inf - -inf``
can arise); factor -> variable messages are log-sum-exp (or max) over the factor's configurations,
normalised to a maximum of 0.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class KernelGraph(NamedTuple):
    """The flat arrays every compiled kernel reads, passed as one argument (numba unpacks it).

    Per BP factor ``f``: its edges ``f_edge_ptr[f]:f_edge_ptr[f+1]`` and its log / linear table
    (C order) ``tab_ptr[f]:tab_ptr[f+1]`` of ``log_tab`` / ``lin_tab``; per edge ``e``: its variable
    ``edge_var[e]``, factor ``edge_factor[e]`` and message entries ``edge_off[e]:edge_off[e+1]``; per
    variable ``v``: its states ``var_off[v]:var_off[v+1]`` and edges ``v_edges[v_ptr[v]:v_ptr[v+1]]``.
    """

    f_edge_ptr: np.ndarray
    edge_var: np.ndarray
    edge_factor: np.ndarray
    edge_off: np.ndarray
    var_off: np.ndarray
    v_ptr: np.ndarray
    v_edges: np.ndarray
    tab_ptr: np.ndarray
    log_tab: np.ndarray
    lin_tab: np.ndarray


def kernel_graph(cg) -> KernelGraph:
    """The :class:`KernelGraph` of a compiled graph (from its cached flat arrays)."""
    a = cg.sequential_arrays()
    c = np.ascontiguousarray
    return KernelGraph(c(a["f_edge_ptr"]), c(a["edge_var"]), c(cg.edge_factor), c(a["edge_off"]), c(a["var_off"]),
                       c(a["v_ptr"]), c(a["v_edges"]), c(a["tab_ptr"]), c(a["log_tab"]), c(a["lin_tab"]))



def kernel():
    """The compiled sweep function (``semgraph.chaingraph._bp_kernels.sweeps``; imported on first use)."""
    from semgraph.chaingraph._bp_kernels import sweeps

    return sweeps


def queue_kernel():
    """The compiled residual-queue function (``semgraph.chaingraph._bp_kernels.residual_queue``)."""
    from semgraph.chaingraph._bp_kernels import residual_queue

    return residual_queue


def verify_kernel():
    """The compiled verification pass (``semgraph.chaingraph._bp_kernels.verify``)."""
    from semgraph.chaingraph._bp_kernels import verify

    return verify


def available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:  # pragma: no cover - numba is a dependency
        return False
    return True


def flat_tables(cg) -> tuple[np.ndarray, np.ndarray]:
    """Per BP factor (in compiled order) its log table, flattened in C order: (tab_ptr, log_tab)."""
    F = cg.factor_ids.shape[0]
    sizes = np.zeros(F, dtype=np.int64)
    for g in cg.groups:
        sizes[g.rows] = int(np.prod(g.signature))
    tab_ptr = np.zeros(F + 1, dtype=np.int64)
    np.cumsum(sizes, out=tab_ptr[1:])
    log_tab = np.empty(int(tab_ptr[-1]))
    for g in cg.groups:
        size = int(np.prod(g.signature))
        with np.errstate(divide="ignore"):
            logs = np.log(g.lin.reshape(g.size, size))
        dst = tab_ptr[g.rows][:, None] + np.arange(size)[None, :]
        log_tab[dst] = logs
    return tab_ptr, log_tab


def variable_edges(cg) -> tuple[np.ndarray, np.ndarray]:
    """CSR of edges per variable (all variables): (v_ptr, v_edges)."""
    V = cg.num_variables
    order = np.argsort(cg.edge_var, kind="stable")
    v_ptr = np.zeros(V + 1, dtype=np.int64)
    np.cumsum(np.bincount(cg.edge_var, minlength=V), out=v_ptr[1:])
    return v_ptr, order.astype(np.int64)
