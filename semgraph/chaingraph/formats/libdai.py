"""libDAI text formats: factor graphs (``.fg``), ROCS ``.info`` name files and ``testfast.out``.

``.fg`` factor graph::

    # comment lines start with '#'
    2                 number of factors
                      (blank lines between factors are customary, not required)
    2                 per factor: number of variables
    0 1               their integer labels
    2 2               their cardinalities
    3                 number of listed entries
    0 0.5             "linear index  value" per entry; unlisted entries are 0
    1 2.0
    3 1.0

The linear index has the *first* listed variable changing fastest (Fortran order over the listed
variables); the reader converts it to this package's C-order tables over the scope *as listed*,
i.e. ``table = values.reshape(cards, order="F")``. Variables are named ``"x{label}"`` with states
``"0".."k-1"`` and appear in the graph sorted by label (libDAI's own variable order); factor ``i``
is named ``"f{i}"`` and gets id ``i``. A variable must have the same cardinality in every factor.

``conceptual.info`` (written by the ROCS conceptual map next to its ``.fg`` dump)::

    x5 place0_appearance_property
     0 corridor
     1 kitchen

    f0 f(room_category1,room_category2)

names variable ``x5`` and its states, and factor 0. :func:`read_fg` with ``info=`` relabels the
graph with these names.
"""

from __future__ import annotations

import itertools
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from semgraph.chaingraph.factor import DiscreteFactor, Variable
from semgraph.chaingraph.factor_graph import FactorGraph
from semgraph.chaingraph.formats._tokens import (
    _INT_RE,
    _INTS_RE,
    _NOT_INT_CHAR,
    MAX_CARDINALITY,
    MAX_TABLE_ENTRIES,
    MAX_TOTAL_STATES,
    MAX_TOTAL_TABLE_ENTRIES,
    TokenStream,
    blank_comment_lines,
    read_text,
)
from semgraph.chaingraph.formats.errors import FormatError

_XNAME_RE = re.compile(r"x([0-9]+)\Z")


#: A comment line: first non-blank character ``#``.
_FG_COMMENT = re.compile(r"^[^\S\n]*#[^\n]*", re.MULTILINE)


def _fg_stream(path: str | os.PathLike) -> TokenStream:
    return TokenStream(blank_comment_lines(read_text(path), _FG_COMMENT), path)


# ====================================================================== .info
@dataclass
class LibdaiInfo:
    """Names from a ROCS ``.info`` file.

    Attributes
    ----------
    variables:
        ``{label: (name, state names)}`` for the ``x<label>`` entries.
    factors:
        ``{factor index: name}`` for the ``f<index>`` entries (names are factor *types* in ROCS
        dumps, e.g. ``"SingleRoomFactor"``, and need not be unique).
    path, lines:
        Source file and ``{("x"|"f", number): line}`` for error messages.
    """

    variables: dict[int, tuple[str, tuple[str, ...]]] = field(default_factory=dict)
    factors: dict[int, str] = field(default_factory=dict)
    path: str | None = None
    lines: dict[tuple[str, int], int] = field(default_factory=dict)


def read_libdai_info(path: str | os.PathLike) -> LibdaiInfo:
    """Parse a ROCS ``conceptual.info`` file (see the module docstring).

    Each variable header ``x<label> <name>`` is followed by indented ``<i> <state name>`` lines
    with ``i = 0, 1, ...``; factor lines are ``f<index> <name>``. Anything else raises
    :class:`FormatError` with the line.
    """
    text = read_text(path)
    info = LibdaiInfo(path=os.fspath(path))
    current: tuple[int, str, list[str]] | None = None

    def close() -> None:
        nonlocal current
        if current is not None:
            label, name, states = current
            if not states:
                raise FormatError(f"variable x{label} ({name!r}) lists no states", path, info.lines[("x", label)])
            if len(set(states)) != len(states):
                raise FormatError(
                    f"variable x{label} ({name!r}) has duplicate state names", path, info.lines[("x", label)]
                )
            info.variables[label] = (name, tuple(states))
            current = None

    for lineno, raw in enumerate(text.split("\n"), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split(None, 1)
        head = parts[0]
        rest = parts[1].strip() if len(parts) > 1 else ""
        if raw[:1].isspace() or _INT_RE.match(head):
            # a state line: "<index> <state name>"
            if current is None:
                raise FormatError(f"state line {line!r} outside a variable entry", path, lineno)
            if not _INT_RE.match(head) or not rest:
                raise FormatError(f"expected '<index> <state name>', got {line!r}", path, lineno)
            if int(head) != len(current[2]):
                raise FormatError(
                    f"variable x{current[0]}: expected state index {len(current[2])}, got {head}", path, lineno
                )
            current[2].append(rest)
            continue
        m = re.fullmatch(r"([xf])([0-9]+)", head)
        if m is None or not rest:
            raise FormatError(f"expected 'x<label> <name>' or 'f<index> <name>', got {line!r}", path, lineno)
        kind, num = m.group(1), int(m.group(2))
        close()
        if (kind, num) in info.lines:
            raise FormatError(
                f"{kind}{num} is named twice (first on line {info.lines[(kind, num)]})", path, lineno
            )
        info.lines[(kind, num)] = lineno
        if kind == "x":
            current = (num, rest, [])
        else:
            info.factors[num] = rest
    close()
    return info


def write_libdai_info(graph: FactorGraph, path: str | os.PathLike) -> None:
    """Write the names of ``graph`` (variables with states, factors) in the ROCS ``.info`` form,
    using the labels :func:`write_fg` assigns."""
    labels = fg_labels(graph)
    out: list[str] = []
    for v in graph.variables:
        out.append(f"x{labels[v.name]} {v.name}")
        out.extend(f" {i} {s}" for i, s in enumerate(v.states))
        out.append("")
    for i, (fid, f) in enumerate(graph.iter_factors()):
        out.append(f"f{i} {f.name if f.name else f'f{fid}'}")
    Path(path).write_text("\n".join(out) + "\n")


# ====================================================================== .fg
def read_fg(path: str | os.PathLike, info: LibdaiInfo | str | os.PathLike | None = None) -> FactorGraph:
    """Read a libDAI ``.fg`` file into a :class:`FactorGraph` (conventions in the module docstring).

    ``info`` (a :class:`LibdaiInfo`, the path of an ``.info`` file, or ``"auto"`` for the file of the
    same stem next to ``path`` -- e.g. ``conceptual.info`` -- when it exists) renames variables,
    their states and factors; its state counts must match the cardinalities. Variables the info
    does not name keep ``"x{label}"``. Malformed input raises :class:`FormatError` naming the file
    and line.
    """
    ts = _fg_stream(path)
    parsed = _parse_fg_fast(ts)
    if parsed is None:  # not a clean file: the checking parser names the first problem
        parsed = _parse_fg_checked(ts)
    raw, card_of = parsed

    if isinstance(info, str) and info == "auto":
        sibling = Path(path).with_suffix(".info")
        info = sibling if sibling.is_file() else None
    if info is not None and not isinstance(info, LibdaiInfo):
        info = read_libdai_info(info)
    variables: dict[int, Variable] = {}
    for lab in sorted(card_of):
        c = card_of[lab]
        if info is not None and lab in info.variables:
            name, states = info.variables[lab]
            if len(states) != c:
                raise FormatError(
                    f"variable x{lab} ({name!r}) has {len(states)} states here but cardinality {c} in {ts.path}",
                    info.path,
                    info.lines.get(("x", lab)),
                )
            variables[lab] = Variable(name, states)
        else:
            variables[lab] = Variable.with_cardinality(f"x{lab}", c)
    if info is not None:
        names = [v.name for v in variables.values()]
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise FormatError(f"two variables are both named {dup!r}", info.path)
    graph = FactorGraph()
    for v in variables.values():
        graph.add_variable(v)
    for i, (labels, _cards, table) in enumerate(raw):
        name = info.factors.get(i, f"f{i}") if info is not None else f"f{i}"
        graph.add_factor(DiscreteFactor(tuple(variables[lab] for lab in labels), table, name))
    return graph


def _parse_fg_fast(ts: TokenStream):
    """Vectorised parse of a well-formed file: ``(factors, {label: cardinality})`` with factors as
    ``(labels, cards, C-order table)``, or ``None`` at the first irregularity (the caller then runs
    :func:`_parse_fg_checked` for a located error). Accepts exactly what the checked parser accepts."""
    toks = ts.tokens
    if not toks:
        return None
    try:
        arr = np.array(toks, dtype=np.float64)
    except (ValueError, OverflowError):
        return None
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        return None
    total = arr.size
    lst = arr.tolist()  # Python floats: fast scalar access for the structural walk
    nf = lst[0]
    if nf != int(nf):
        return None
    card_of: dict[int, int] = {}
    raw: list[tuple[list[int], list[int], np.ndarray]] = []
    int_mask = np.ones(total, dtype=bool)  # False at table values
    keys: list[np.ndarray] = []  # entry index + offset of the factor's table, to find duplicates
    offset = 0
    p = 1
    for _ in range(int(nf)):
        if p >= total:
            return None
        nv = int(lst[p])
        if p + 2 + 2 * nv > total:
            return None
        labels = [int(x) for x in lst[p + 1 : p + 1 + nv]]
        cards = [int(x) for x in lst[p + 1 + nv : p + 1 + 2 * nv]]
        p += 1 + 2 * nv
        if len(set(labels)) != nv:
            return None
        size = 1
        for lab, c in zip(labels, cards):
            if c < 1 or c > MAX_CARDINALITY or card_of.setdefault(lab, c) != c:
                return None
            size *= c
        if size > MAX_TABLE_ENTRIES or offset + size > MAX_TOTAL_TABLE_ENTRIES:
            return None
        nnz = int(lst[p])
        p += 1
        if nnz > size or p + 2 * nnz > total:
            return None
        index_f = arr[p : p + 2 * nnz : 2]
        if nnz and index_f.max() >= size:
            return None
        index = index_f.astype(np.int64)
        values = arr[p + 1 : p + 2 * nnz : 2]
        int_mask[p + 1 : p + 2 * nnz : 2] = False
        p += 2 * nnz
        table = np.zeros(size, dtype=np.float64)
        table[index] = values
        keys.append(index + offset)
        offset += size
        raw.append((labels, cards, table.reshape(tuple(cards), order="F") if cards else table.reshape(())))
    if p != total:
        return None
    ints = arr[int_mask]
    if np.any(ints != np.floor(ints)):
        return None
    if keys:
        allkeys = np.concatenate(keys)
        if allkeys.size > 1 and not np.all(allkeys[1:] > allkeys[:-1]):  # usually already ascending
            allkeys.sort()
            if np.any(allkeys[1:] == allkeys[:-1]):
                return None
    # counts, labels, cardinalities and entry indices must be written as integers (these tokens
    # parsed as non-negative floats, so only digits and '+' may appear)
    if _NOT_INT_CHAR.search(" ".join(itertools.compress(toks, int_mask.tolist()))):
        return None
    return raw, card_of


def _parse_fg_checked(ts: TokenStream):
    """Token-by-token parse that raises :class:`FormatError` at the first problem."""
    ts.pos = 0
    if ts.at_end():
        raise FormatError("empty file: expected the number of factors", ts.path, 1)
    nf = ts.take_int("the number of factors", lo=0)
    card_of: dict[int, tuple[int, int]] = {}  # label -> (cardinality, token index of first use)
    total_states = total_entries = 0
    raw: list[tuple[list[int], list[int], np.ndarray]] = []
    for i in range(nf):
        nv = ts.take_int(f"the number of variables of factor {i}", lo=0)
        k_labels = ts.pos
        labels = ts.take_ints(nv, f"variable labels of factor {i}", lo=0) if nv else []
        if len(set(labels)) != len(labels):
            dup = next(v for v in labels if labels.count(v) > 1)
            raise ts.error(f"factor {i}: variable {dup} appears twice in {labels}", k_labels)
        k_cards = ts.pos
        cards = ts.take_ints(nv, f"cardinalities of factor {i}", lo=1, hi=MAX_CARDINALITY) if nv else []
        for j, (lab, c) in enumerate(zip(labels, cards)):
            if lab in card_of and card_of[lab][0] != c:
                first = ts.line_of(card_of[lab][1])
                raise ts.error(
                    f"variable {lab} has cardinality {c} in factor {i} but {card_of[lab][0]} on line {first}",
                    k_cards + j,
                )
            if lab not in card_of:
                total_states += c
                if total_states > MAX_TOTAL_STATES:
                    raise ts.error(f"the variables declared so far have {total_states:,} states in all, above the "
                                   f"reader's limit of {MAX_TOTAL_STATES:,}", k_cards + j)
            card_of.setdefault(lab, (c, k_cards + j))
        size = 1
        for c in cards:
            size *= c
        if size > MAX_TABLE_ENTRIES:
            raise ts.error(f"factor {i}: table of {size:,} entries (cardinalities {cards}) is above the reader's "
                           f"limit of {MAX_TABLE_ENTRIES:,} entries", k_cards)
        total_entries += size
        if total_entries > MAX_TOTAL_TABLE_ENTRIES:
            raise ts.error(f"factor {i}: the tables declared so far have {total_entries:,} entries in all, above "
                           f"the reader's limit of {MAX_TOTAL_TABLE_ENTRIES:,}", k_cards)
        k_nnz = ts.pos
        nnz = ts.take_int(f"the number of listed entries of factor {i}", lo=0)
        if nnz > size:
            raise ts.error(f"factor {i} lists {nnz} entries but its table has only {size}", k_nnz)
        start = ts.pos
        if ts.remaining < 2 * nnz:
            got = ts.remaining // 2
            raise ts.error(
                f"unexpected end of file: expected {nnz} 'index value' entries for factor {i}, got {got}",
                len(ts.tokens),
            )
        idx_tokens = ts.tokens[start : start + 2 * nnz : 2]
        if nnz and not _INTS_RE.match(" ".join(idx_tokens)):
            bad = next(j for j, t in enumerate(idx_tokens) if not _INT_RE.match(t))
            raise ts.error(f"expected an integer entry index in factor {i}, got {idx_tokens[bad]!r}", start + 2 * bad)
        index_list = [int(t) for t in idx_tokens]
        for j, k in enumerate(index_list):
            if not 0 <= k < size:
                raise ts.error(f"factor {i}: entry index {k} out of range 0..{size - 1}", start + 2 * j)
        index = np.array(index_list, dtype=np.int64)
        values = ts.take_floats(nnz, f"entries of factor {i}", strided=(1, 2))
        if nnz:
            order = np.argsort(index, kind="stable")
            dups = np.nonzero(np.diff(index[order]) == 0)[0]
            if dups.size:
                j = int(order[dups[0] + 1])
                raise ts.error(f"factor {i}: entry index {index[j]} is listed twice", start + 2 * j)
        ts.pos = start + 2 * nnz
        table = np.zeros(size, dtype=np.float64)
        table[index] = values
        raw.append((labels, cards, table.reshape(tuple(cards), order="F") if cards else table.reshape(())))
    ts.expect_end("the last factor")
    return raw, {lab: c for lab, (c, _) in card_of.items()}


def fg_labels(graph: FactorGraph) -> dict[str, int]:
    """Integer labels :func:`write_fg` gives the variables: ``k`` for names ``"x{k}"`` when every
    name has that form, otherwise the position in the graph's variable order."""
    names = graph.variable_names
    matches = [_XNAME_RE.match(n) for n in names]
    if all(matches):
        labels = {n: int(m.group(1)) for n, m in zip(names, matches)}
        if len(set(labels.values())) == len(labels):
            return labels
    return {n: i for i, n in enumerate(names)}


def write_fg(
    graph: FactorGraph,
    path: str | os.PathLike,
    *,
    evidence_as_factors: bool = True,
) -> None:
    """Write ``graph`` in libDAI ``.fg`` form (labels from :func:`fg_labels`).

    Factors are written in id order with their scope order; only non-zero entries are listed, with
    full float64 precision, so :func:`read_fg` returns equal tables. The format has no evidence and
    no isolated variables: with ``evidence_as_factors`` hard evidence becomes one-hot unary factors
    and soft evidence unary likelihood factors; a variable without any factor gets a uniform unary
    factor (all ones) so that it is kept.
    """
    labels = fg_labels(graph)
    factors: list[tuple[list, np.ndarray]] = [(list(f.scope), f.table) for _, f in graph.iter_factors()]
    if evidence_as_factors:
        for name, state in graph.evidence.items():
            v = graph.variable(name)
            onehot = np.zeros(v.cardinality)
            onehot[state] = 1.0
            factors.append(([v], onehot))
        for name, vec in graph.likelihoods.items():
            factors.append(([graph.variable(name)], np.asarray(vec, dtype=np.float64)))
    used = {v.name for scope, _ in factors for v in scope}
    for v in graph.variables:
        if v.name not in used:
            factors.append(([v], np.ones(v.cardinality)))
    out: list[str] = [str(len(factors)), ""]
    for scope, table in factors:
        out.append(str(len(scope)))
        out.append(" ".join(str(labels[v.name]) for v in scope))
        out.append(" ".join(str(v.cardinality) for v in scope))
        flat = np.asarray(table, dtype=np.float64).ravel(order="F")
        nz = np.nonzero(flat)[0]
        out.append(str(nz.size))
        out.extend(f"{int(k)} {float(flat[k])!r}" for k in nz)
        out.append("")
    Path(path).write_text("\n".join(out) + "\n")


# ====================================================================== testfast.out
_OUT_COLUMNS = {
    "MAX VAR ERR": "maxerr",
    "AVG VAR ERR": "meanerr",
    "MAX FAC ERR": "maxfacerr",
    "AVG FAC ERR": "meanfacerr",
    "LOGZ ERROR": "logzerr",
    "MAXDIFF": "maxdiff",
}
_DEFAULT_COLUMNS = list(_OUT_COLUMNS.values())
_BELIEF_RE = re.compile(r"#\s*\(\{([^}]*)\},\s*\((.*)\)\)\s*\Z")


def read_libdai_out(path: str | os.PathLike) -> dict[str, dict]:
    """Parse libDAI's ``testfast.out`` (output of ``tests/testdai``).

    Returns ``{alias: entry}`` in file order. ``entry`` holds the error columns under the keys
    ``maxerr, meanerr`` (max / mean variable-marginal error vs the block's reference),
    ``maxfacerr, meanfacerr`` (factor marginals), ``logzerr`` (signed log Z error) and ``maxdiff``
    (final max change), each a float or ``None`` for ``N/A`` (libDAI prints errors below 1e-9 as
    1e-9); ``beliefs`` ``{variable name, e.g. "x0": probability vector}`` from the ``# ({x0}, (p0,
    p1))`` lines; ``reference`` (the alias of the reference method of the block -- ``EXACT`` for
    sum-product, ``JTREE_MINFILL_HUGIN_MAP`` for max-product -- whose own entry has no error
    columns) and ``line``. The exact marginals are ``result["EXACT"]["beliefs"]``.
    """
    text = read_text(path)
    out: dict[str, dict] = {}
    columns = list(_DEFAULT_COLUMNS)
    current: dict | None = None
    reference: str | None = None
    for lineno, raw in enumerate(text.split("\n"), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            m = _BELIEF_RE.match(line)
            if m is not None:
                if current is None:
                    raise FormatError("belief line before any method line", path, lineno)
                name = m.group(1).strip()
                try:
                    probs = np.array([float(t) for t in m.group(2).split(",")], dtype=np.float64)
                except ValueError:
                    raise FormatError(f"malformed belief line {line!r}", path, lineno) from None
                if not np.all(np.isfinite(probs)) or np.any(probs < 0):
                    raise FormatError(f"belief of {name} holds negative or non-finite values", path, lineno)
                if name in current["beliefs"]:
                    raise FormatError(f"belief of {name} given twice for {current['alias']}", path, lineno)
                current["beliefs"][name] = probs
            elif line.lstrip("# ").startswith("METHOD"):
                fields = [f.strip() for f in raw.lstrip("# ").split("\t")[1:] if f.strip()]
                unknown = [f for f in fields if f not in _OUT_COLUMNS]
                if unknown:
                    raise FormatError(f"unknown result columns {unknown}", path, lineno)
                columns = [_OUT_COLUMNS[f] for f in fields]
                reference = None  # a new block starts; its first error-less method is the reference
            continue
        fields = raw.split("\t")
        alias = fields[0].strip()
        if not alias or any(c.isspace() for c in alias):
            raise FormatError(f"expected 'ALIAS<TAB>errors...', got {line!r}", path, lineno)
        values = [f.strip() for f in fields[1:] if f.strip()]
        if alias in out:
            raise FormatError(f"method {alias} appears twice (first on line {out[alias]['line']})", path, lineno)
        entry: dict = {"alias": alias, "line": lineno, "beliefs": {}}
        if not values:
            reference = alias
            entry.update({c: None for c in columns})
        else:
            if len(values) != len(columns):
                raise FormatError(
                    f"method {alias}: expected {len(columns)} error columns, got {len(values)}", path, lineno
                )
            for c, v in zip(columns, values):
                if v == "N/A":
                    entry[c] = None
                    continue
                try:
                    entry[c] = float(v)
                except ValueError:
                    raise FormatError(f"method {alias}: {c} is not a number: {v!r}", path, lineno) from None
        entry["reference"] = reference if reference is not None else alias
        out[alias] = entry
        current = entry
    if not out:
        raise FormatError("no method results found", path, None)
    return out
