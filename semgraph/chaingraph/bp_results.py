"""Result assembly of belief propagation: marginals served lazily from flat arrays, exact recovery of
leaf-compiled variables, factor beliefs, the Bethe estimate of log Z, MAP decoding and the support
status of a finished run.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
from collections.abc import Mapping

import numpy as np

from semgraph.chaingraph.bp_state import NEG_INF, MessageState, _segment_probabilities
from semgraph.chaingraph.bp_updates import _exp_scaled
from semgraph.chaingraph.compiled import (
    UNDERFLOW_LOG,
    CompiledGraph,
    FactorGroup,
    log_contract,
    log_min_positive,
    row_max,
    row_min_finite,
)
from semgraph.chaingraph.result import InconsistentEvidenceError, InferenceResult


class FlatMarginals(Mapping):
    """Read-only mapping ``variable name -> marginal`` backed by one flat array (views, no copies).

    The flat array may be given as a zero-argument callable, built on first need; marginals of
    *core* variables (``core`` = (core probabilities, core offsets, full -> core index)) are served
    without building it, which keeps warm-started incremental updates cheap.
    """

    __slots__ = ("_flat", "_offset", "_index", "_core", "_n")

    def __init__(self, flat, offset: np.ndarray, index: dict[str, int], core=None):
        self._flat, self._offset, self._index, self._core = flat, offset, index, core
        # the index may be shared with later (extended) compilations: only its first _n names are ours
        self._n = int(offset.shape[0]) - 1

    def _position(self, name: str) -> int:
        i = self._index[name]
        if i >= self._n:
            raise KeyError(name)
        return i

    def indices(self, names) -> np.ndarray:
        """Positions of ``names`` (for :meth:`stack`, when the same variables are stacked often)."""
        return np.fromiter((self._position(n) for n in names), dtype=np.int64, count=len(names))

    def __getitem__(self, name: str) -> np.ndarray:
        i = self._position(name)
        if self._core is not None and callable(self._flat):
            probs, off, pos = self._core
            c = pos[i]
            if c >= 0:
                return probs[off[c]:off[c + 1]]
        flat = self.flat
        return flat[self._offset[i]:self._offset[i + 1]]

    def __iter__(self):
        return itertools.islice(iter(self._index), self._n)

    def __len__(self) -> int:
        return self._n

    def stack(self, names) -> np.ndarray:
        """Marginals of variables with one common cardinality ``c``, stacked as ``(len(names), c)``
        (a copy); ``names`` may also be an integer array from :meth:`indices`. Core variables are
        served without building the full flat array."""
        idx = names if isinstance(names, np.ndarray) and names.dtype.kind == "i" else self.indices(names)
        if idx.size == 0:
            return np.zeros((0, 0))
        if self._core is not None and callable(self._flat):
            probs, off, pos = self._core
            c = pos[idx]
            if np.all(c >= 0):
                lo = off[c]
                width = off[c + 1] - lo
                if np.any(width != width[0]):
                    raise ValueError("stack(): the variables have different numbers of states")
                return probs[lo[:, None] + np.arange(int(width[0]))[None, :]]
        flat = self.flat
        lo = self._offset[idx]
        width = self._offset[idx + 1] - lo
        if np.any(width != width[0]):
            raise ValueError("stack(): the variables have different numbers of states")
        return flat[lo[:, None] + np.arange(int(width[0]))[None, :]]

    @property
    def flat(self) -> np.ndarray:
        """All marginals concatenated in variable order."""
        if callable(self._flat):
            self._flat = self._flat()
        return self._flat


class FlatAssignment(Mapping):
    """Read-only mapping ``variable name -> state index`` backed by one integer array (which may be
    given as a zero-argument callable, evaluated on first access)."""

    __slots__ = ("_states", "_index", "_n")

    def __init__(self, states, index: dict[str, int], n: int | None = None):
        self._states, self._index = states, index
        self._n = len(index) if n is None else int(n)  # as FlatMarginals: the first n names

    def __getitem__(self, name: str) -> int:
        i = self._index[name]
        if i >= self._n:
            raise KeyError(name)
        if callable(self._states):
            self._states = self._states()
        return int(self._states[i])

    def __iter__(self):
        return itertools.islice(iter(self._index), self._n)

    def __len__(self) -> int:
        return self._n


def _var_probabilities(cg: CompiledGraph, logb: np.ndarray) -> np.ndarray:
    """Normalised per-variable probabilities from flat log beliefs over all variables."""
    return _segment_probabilities(logb, cg.var_offset, cg.state_var)


def _leaf_log_cavities(cg: CompiledGraph, logb: np.ndarray) -> list[np.ndarray]:
    """Per leaf group, the log cavity ``(K, c_anchor)`` of each anchor w.r.t. its leaf factor (the
    anchor's belief divided by the leaf's message, -inf where the message is 0), scaled to max 0."""
    out = []
    for lg, msg in zip(cg.leaves, cg.leaf_message_log):
        ca = lg.signature[0]
        idx = cg.var_offset[lg.anchor_var][:, None] + np.arange(ca)[None, :]
        b = logb[idx]
        with np.errstate(invalid="ignore"):
            cav = np.where(np.isneginf(msg), NEG_INF, b - msg)
        cav = np.where(np.isnan(cav), NEG_INF, cav)
        out.append(cav - row_max(cav))
    return out


def _leaf_recovery(cg: CompiledGraph, logb: np.ndarray, mode: str) -> list[np.ndarray]:
    """Exact log marginals of leaf variables, written into ``logb`` in place (anchor beliefs must
    already be final). Returns the (linear, max-1) cavities for :func:`_leaf_beliefs`. Rows whose
    products could underflow are computed in the log domain."""
    cavities = []
    for lg, lu, lc in zip(cg.leaves, cg.leaf_unary_log, _leaf_log_cavities(cg, logb)):
        cx = lg.signature[1]
        ec = np.exp(lc)
        cavities.append(ec)
        if mode == "sum":
            q = np.matmul(ec[:, None, :], lg.lin)[:, 0, :]
        else:
            q = (lg.lin * ec[:, :, None]).max(axis=1)
        with np.errstate(divide="ignore"):
            qlog = np.log(q)
        risky = np.nonzero(log_min_positive(lg.lin) + row_min_finite(lc) < UNDERFLOW_LOG)[0]
        if risky.size:
            with np.errstate(divide="ignore"):
                qlog[risky] = log_contract(np.log(lg.lin[risky]), [lc[risky], None], 1, mode)
        leaf_idx = cg.var_offset[lg.leaf_var][:, None] + np.arange(cx)[None, :]
        logb[leaf_idx] = qlog + lu
    return cavities


def _leaf_beliefs(cg: CompiledGraph, cavities: list[np.ndarray]) -> list[np.ndarray]:
    """Normalised beliefs ``(K, c_anchor, c_leaf)`` of the leaf factors."""
    beliefs = []
    for lg, lu, ec in zip(cg.leaves, cg.leaf_unary_log, cavities):
        fb = lg.lin * ec[:, :, None] * _exp_scaled(lu)[:, None, :]
        tot = fb.reshape(fb.shape[0], -1).sum(axis=1)
        beliefs.append(fb / np.where(tot > 0, tot, 1.0)[:, None, None])
    return beliefs


def _group_beliefs(state: MessageState, g: FactorGroup) -> np.ndarray:
    ex = [_exp_scaled(state.var_to_factor(ix)) for ix in g.edge_idx]
    K, n = g.size, g.arity
    prod = g.lin
    for j in range(n):
        shape = [K] + [1] * n
        shape[j + 1] = g.signature[j]
        prod = prod * ex[j].reshape(shape)
    tot = prod.reshape(K, -1).sum(axis=1)
    return prod / np.where(tot > 0, tot, 1.0).reshape((K,) + (1,) * n)


def _xlogx(p: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0)


def _xlogy(p: np.ndarray, logy: np.ndarray) -> np.ndarray:
    return np.where(p > 0, p * np.where(np.isfinite(logy), logy, 0.0), 0.0)


def _average_energy_entropy(b: np.ndarray, lin: np.ndarray, log_scale: np.ndarray) -> float:
    """sum over stacked factors of  sum_x b log b - sum_x b log psi  (psi = lin * exp(log_scale))."""
    K = b.shape[0]
    bl = b.reshape(K, -1)
    with np.errstate(divide="ignore"):
        loglin = np.log(lin.reshape(K, -1))
    return float(_xlogx(bl).sum() - _xlogy(bl, loglin).sum() - log_scale[bl.sum(axis=1) > 0].sum())


def _bethe_log_z(cg: CompiledGraph, probs: np.ndarray, group_beliefs, leaf_beliefs) -> float:
    """-F_Bethe from normalised variable and factor beliefs (natural log).

    F = sum_f sum_x b_f log(b_f / psi_f) - sum_v sum_x b_v log phi_v - sum_v (d_v - 1) sum_x b_v log b_v
    with phi_v the product of the unary factors and evidence of v and d_v its number of non-unary
    factors (BP and leaf factors alike).
    """
    F = 0.0
    for g, b in zip(cg.groups, group_beliefs):
        F += _average_energy_entropy(b, g.lin, g.log_scale)
    for lg, b in zip(cg.leaves, leaf_beliefs):
        F += _average_energy_entropy(b, lg.lin, lg.log_scale)
    F -= float(_xlogy(probs, cg._evidence_unary).sum())
    deg = cg.degree.astype(np.float64).copy()
    for lg in cg.leaves:
        np.add.at(deg, lg.anchor_var, 1.0)
        np.add.at(deg, lg.leaf_var, 1.0)
    F -= float(((deg - 1.0)[cg.state_var] * _xlogx(probs)).sum())
    return -F


def _safe_log_any(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.log(x)


def _segment_argmax(cg: CompiledGraph, probs: np.ndarray) -> np.ndarray:
    """Index of the largest entry of each variable's segment (first on ties)."""
    V = cg.num_variables
    if V == 0:
        return np.zeros(0, dtype=np.int64)
    cmax = int(cg.cards.max())
    pad = np.full((V, cmax), -1.0)
    within = np.arange(probs.shape[0]) - cg.var_offset[cg.state_var]
    pad[cg.state_var, within] = probs
    return pad.argmax(axis=1)


def _support_status(cg: CompiledGraph, st: MessageState, core_probs: np.ndarray) -> str:
    """Whether the model is known to have positive probability: ``"no zeros"`` (no BP table has a zero
    entry, and every variable has a possible state, so it has), ``"verified"`` (the argmax decoding of
    the beliefs has positive probability -- a witness; or the graph has no loop, so the BP beliefs, all
    normalisable, are exact) or ``"unverified"``."""
    if not any(g.has_zero for g in cg.groups):
        return "no zeros"
    if cg.core_is_forest():
        return "verified (no loop: BP is exact)"
    layout = cg.core_layout()
    Vc = layout.vars.shape[0]
    cards = np.diff(layout.offset)
    pad = np.full((Vc, int(cards.max())), -1.0)
    within = np.arange(core_probs.shape[0]) - layout.offset[layout.state_var]
    pad[layout.state_var, within] = core_probs
    state = np.zeros(cg.num_variables, dtype=np.int64)
    state[layout.vars] = pad.argmax(axis=1)
    if np.isneginf(cg.unary_log[cg.var_offset[layout.vars] + state[layout.vars]]).any():
        return "unverified"
    for g in cg.groups:
        entry = g.lin[(np.arange(g.size),) + tuple(state[v] for v in g.var_idx)]
        if (entry <= 0).any():
            return "unverified"
    return "verified"


def _compiled_as_of(cg: CompiledGraph, mark) -> CompiledGraph:
    """``cg`` (a shallow copy with its own lists, taken at a run's end) with the evidence arrays as
    they were at ``mark``: later in-place edits undone through the graph's edit log
    (:mod:`semgraph.chaingraph.edit_log`); arrays no edit touched are the same objects."""
    log = cg._edits
    out = copy.copy(cg)
    for name in ("unary_log", "_evidence_unary", "static_unary_log"):
        arr = getattr(cg, name, None)
        if arr is not None:
            setattr(out, name, log.as_of(arr, mark))
    out.leaf_unary_log = [log.as_of(a, mark) for a in cg.leaf_unary_log]
    out.leaf_message_log = [log.as_of(a, mark) for a in cg.leaf_message_log]

    def tables(group):
        lin, ls = log.as_of(group.lin, mark), log.as_of(group.log_scale, mark)
        if lin is group.lin and ls is group.log_scale:
            return group
        return dataclasses.replace(group, lin=lin, log_scale=ls)

    out.leaves = [tables(lg) for lg in cg.leaves]
    out.groups = [tables(g) for g in cg.groups]
    return out


def assemble_result(st: MessageState, opts, iterations: int, residual: float, converged: bool, reason: str,
                    core_probs: np.ndarray, compile_seconds: float) -> InferenceResult:
    """The :class:`InferenceResult` of a finished run on state ``st``: core marginals now (a copy),
    everything else (leaf marginals, factor beliefs, log Z, MAP) computed on first access from a
    frozen copy of the state. The compiled graph's evidence arrays are not copied: later runs edit
    them in place and this result reads its run's values back through the edit log
    (:func:`_compiled_as_of`)."""
    live = st.cg
    mark = live._edits.mark()
    cg = copy.copy(live)  # its own lists of groups and leaf arrays; the arrays themselves are shared
    cg.leaves, cg.groups = list(live.leaves), list(live.groups)
    cg.leaf_unary_log, cg.leaf_message_log = list(live.leaf_unary_log), list(live.leaf_message_log)
    cache: dict[str, object] = {}
    B_fin = st.B_fin.copy()
    B_zero = None if st.B_zero is None else st.B_zero.copy()

    def then() -> CompiledGraph:
        """The compiled graph as it was at the end of this run."""
        if "cg" not in cache:
            cache["cg"] = _compiled_as_of(cg, mark)
        return cache["cg"]

    def full_log_beliefs() -> np.ndarray:
        logb = then().unary_log.copy()
        logb[st.core_states] = B_fin if B_zero is None else np.where(B_zero > 0.5, NEG_INF, B_fin)
        return logb

    def materialise() -> np.ndarray:
        if "probs" not in cache:
            logb = full_log_beliefs()
            cache["cavities"] = _leaf_recovery(then(), logb, opts.mode) if cg.leaves else []
            probs = _var_probabilities(cg, logb)
            if np.isnan(probs).any():
                raise InconsistentEvidenceError("a variable has no possible state given the evidence")
            probs.setflags(write=False)
            cache["probs"] = probs
        return cache["probs"]

    core_probs = core_probs.copy()
    core_probs.setflags(write=False)
    layout = cg.core_layout()
    marginals = FlatMarginals(materialise, cg.var_offset, cg.var_index,
                              core=(core_probs, layout.offset, layout.full_to_core_var))
    map_assignment = FlatAssignment(lambda: _segment_argmax(cg, materialise()), cg.var_index, cg.num_variables)
    names = live.names  # cached on the live graph
    # Factor beliefs and the Bethe estimate are computed lazily from a frozen copy of the state.
    frozen = MessageState.__new__(MessageState)
    frozen.__dict__.update(st.__dict__)
    frozen.B_fin = st.B_fin.copy()
    frozen.B_zero = None if st.B_zero is None else st.B_zero.copy()
    frozen.M = st.M.copy()
    frozen.M_fin = frozen.M if st.M_fin is st.M else st.M_fin.copy()
    frozen.M_zero = None if st.M_zero is None else st.M_zero.copy()

    def group_beliefs() -> list:
        if "g" not in cache:
            cache["g"] = [_group_beliefs(frozen, g) for g in then().groups]
        return cache["g"]

    def leaf_beliefs() -> list:
        if "l" not in cache:
            materialise()
            cache["l"] = _leaf_beliefs(then(), cache["cavities"])
        return cache["l"]

    def factor_beliefs() -> dict[int, np.ndarray]:
        fbel: dict[int, np.ndarray] = {}
        for g, b in zip(cg.groups, group_beliefs()):
            fbel.update(zip(g.factor_ids.tolist(), b))
        for lg, b in zip(cg.leaves, leaf_beliefs()):
            for r, fid in enumerate(lg.factor_ids.tolist()):
                fbel[fid] = b[r] if lg.leaf_axis[r] == 1 else b[r].T
        for fid, v in zip(cg.unary_factor_ids.tolist(), cg.unary_factor_var.tolist()):
            fbel[fid] = marginals[names[v]]
        return fbel

    if opts.mode == "sum":
        def log_z() -> float:
            return _bethe_log_z(then(), materialise(), group_beliefs(), leaf_beliefs())
    else:
        log_z = float("nan")
    return InferenceResult(
        marginals=marginals,
        factor_beliefs=factor_beliefs,
        log_z=log_z,
        map_assignment=map_assignment,
        iterations=iterations,
        residual=residual,
        converged=converged,
        method="bp",
        details={
            "schedule": opts.schedule,
            "mode": opts.mode,
            "damping": opts.damping,
            "tol": opts.tol,
            "stop_reason": reason,
            "bp_factors": int(cg.factor_ids.shape[0]),
            "leaf_factors": int(sum(lg.factor_ids.shape[0] for lg in cg.leaves)),
            "compile_seconds": compile_seconds,
        },
    )
