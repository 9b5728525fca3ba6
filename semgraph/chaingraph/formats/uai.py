"""UAI competition formats: models (``.uai``), evidence (``.evid``) and marginals (``.MAR``).

Model (``MARKOV`` or ``BAYES``)::

    MARKOV            network type
    3                 number of variables n
    2 2 3             cardinalities
    2                 number of factors m
    2 0 1             per factor: arity, then variable indices (the scope, in table order)
    2 1 2
    4  0.1 0.9 0.2 0.8        per factor: entry count, then the entries
    6  ...

Tokens may be split across lines anywhere. A table lists its entries with the *last* scope
variable changing fastest, i.e. numpy C order over the scope as written, so scopes are kept in
file order. Lines whose first word is ``c`` are comments (UAI 2016); other text is an error.

Variables of a read model are named ``"x0" .. "x{n-1}"`` with states ``"0" .. "k-1"``; factor ``i``
is named ``"f{i}"`` and gets id ``i`` in the returned :class:`FactorGraph`. ``BAYES`` files are read
the same way (by convention factor ``i`` is then a conditional table; that is not checked) and the
graph does not record the network type.

Evidence: the 2014 form is one record ``count var value var value ...``; the 2010 form starts with
the number of evidence samples, then one such record per sample (each sample on its own line(s)).
An empty file or ``0`` means no evidence.

Marginals: an optional ``MAR`` header, then ``n k0 p00 p01 .. k1 p10 ..``. Several solutions may be
separated by ``-BEGIN-`` (the last one counts, as in the competitions); a solution may also start
with the number of evidence samples (2010 form) followed by one ``n k p..`` record per sample.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from semgraph.chaingraph.factor import DiscreteFactor, Variable
from semgraph.chaingraph.factor_graph import FactorGraph
from semgraph.chaingraph.formats._tokens import (
    _NOT_INT_CHAR,
    MAX_CARDINALITY,
    MAX_TABLE_ENTRIES,
    MAX_TOTAL_STATES,
    TokenStream,
    blank_comment_lines,
    read_text,
)
from semgraph.chaingraph.formats.errors import FormatError

NETWORK_TYPES = ("MARKOV", "BAYES")



#: A comment line (UAI 2016): first word ``c``.
_UAI_COMMENT = re.compile(r"^[^\S\n]*c(?=[^\S\n]|$)[^\n]*", re.MULTILINE)


def _uai_stream(path: str | os.PathLike) -> TokenStream:
    text = read_text(path)
    return TokenStream(blank_comment_lines(text, _UAI_COMMENT), path)


def _format_float(x: float) -> str:
    """Shortest text that reads back to the same float64."""
    return repr(float(x))


# ====================================================================== model
def read_uai(path: str | os.PathLike) -> FactorGraph:
    """Read a UAI ``MARKOV``/``BAYES`` model into a :class:`FactorGraph` (see the module docstring
    for naming and table conventions). Malformed files raise :class:`FormatError` with file and line."""
    ts = _uai_stream(path)
    parsed = _parse_uai_fast(ts)
    if parsed is None:  # not a clean file: the checking parser names the first problem
        parsed = _parse_uai_checked(ts)
    return _build_graph(*parsed)


def _build_graph(cards: list[int], scopes: list[tuple[int, ...]], tables: list[np.ndarray]) -> FactorGraph:
    variables = [Variable.with_cardinality(f"x{j}", c) for j, c in enumerate(cards)]
    graph = FactorGraph()
    for v in variables:
        graph.add_variable(v)
    for i, (scope, values) in enumerate(zip(scopes, tables)):
        shape = tuple(cards[j] for j in scope)
        graph.add_factor(DiscreteFactor(tuple(variables[j] for j in scope), values.reshape(shape), f"f{i}"))
    return graph


def _parse_uai_fast(ts: TokenStream):
    """Vectorised parse of a well-formed file: ``(cards, scopes, tables)``, or ``None`` at the first
    irregularity (the caller then runs :func:`_parse_uai_checked` for a located error). It accepts
    exactly what the checked parser accepts (the fuzz tests check this)."""
    toks = ts.tokens
    if len(toks) < 3 or toks[0].upper() not in NETWORK_TYPES:
        return None
    try:
        arr = np.array(toks[1:], dtype=np.float64)  # arr[i] is token i + 1
    except (ValueError, OverflowError):
        return None
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        return None
    total = arr.size
    lst = arr.tolist()  # Python floats: fast scalar access for the structural walk
    n = lst[0]
    if n != int(n) or 2 + n > total:
        return None
    n = int(n)
    cards = [int(c) for c in lst[1 : 1 + n]]
    if any(c < 1 or c > MAX_CARDINALITY for c in cards) or sum(cards) > MAX_TOTAL_STATES:
        return None
    m = lst[1 + n]
    if m != int(m):
        return None
    m = int(m)
    p = 2 + n
    scopes: list[tuple[int, ...]] = []
    sizes: list[int] = []
    for _ in range(m):
        if p >= total:
            return None
        arity = int(lst[p])
        if arity > n or p + 1 + arity > total:
            return None
        scope = tuple([int(j) for j in lst[p + 1 : p + 1 + arity]])
        p += 1 + arity
        if len(set(scope)) != arity or (arity and max(scope) >= n):
            return None
        size = 1
        for j in scope:
            size *= cards[j]
        if size > MAX_TABLE_ENTRIES:
            return None
        scopes.append(scope)
        sizes.append(size)
    head = arr[:p]
    if np.any(head != np.floor(head)):
        return None
    if _NOT_INT_CHAR.search(" ".join(toks[1 : 1 + p])):  # integers written as integers
        return None
    tables: list[np.ndarray] = []
    count_tokens: list[str] = []
    for size in sizes:
        if p >= total or lst[p] != size:
            return None
        count_tokens.append(toks[1 + p])
        tables.append(arr[p + 1 : p + 1 + size])
        p += 1 + size
        if p > total:
            return None
    if p != total or _NOT_INT_CHAR.search(" ".join(count_tokens)):
        return None
    return cards, scopes, tables


def _parse_uai_checked(ts: TokenStream):
    """Token-by-token parse that raises :class:`FormatError` at the first problem."""
    path = ts.path
    ts.pos = 0
    if ts.at_end():
        raise FormatError("empty file: expected the network type MARKOV or BAYES", path, 1)
    k0 = ts.pos
    network = ts.take_word("the network type").upper()
    if network not in NETWORK_TYPES:
        raise ts.error(f"unknown network type {ts.tokens[k0]!r} (expected MARKOV or BAYES)", k0)
    n = ts.take_int("the number of variables", lo=0)
    k_cards = ts.pos
    cards = ts.take_ints(n, "variable cardinalities", lo=1, hi=MAX_CARDINALITY) if n else []
    if sum(cards) > MAX_TOTAL_STATES:
        raise ts.error(f"the {n} variables have {sum(cards):,} states in all, above the reader's limit of "
                       f"{MAX_TOTAL_STATES:,}", k_cards)
    m = ts.take_int("the number of factors", lo=0)
    scopes: list[tuple[int, ...]] = []
    for i in range(m):
        ts.take_int(f"the arity of factor {i}", lo=0, hi=max(n, 0))
        arity = int(ts.tokens[ts.pos - 1])
        start = ts.pos
        idx = ts.take_ints(arity, f"variable indices of factor {i}", lo=0, hi=n - 1) if arity else []
        if len(set(idx)) != len(idx):
            dup = next(v for v in idx if idx.count(v) > 1)
            raise ts.error(f"factor {i}: variable {dup} appears twice in the scope {idx}", start)
        scopes.append(tuple(idx))
    tables: list[np.ndarray] = []
    for i, scope in enumerate(scopes):
        k = ts.pos
        count = ts.take_int(f"the number of table entries of factor {i}", lo=0)
        expected = 1
        for j in scope:
            expected *= cards[j]
        if expected > MAX_TABLE_ENTRIES:
            raise ts.error(f"factor {i}: table of {expected:,} entries is above the reader's limit of "
                           f"{MAX_TABLE_ENTRIES:,} entries", k)
        if count != expected:
            raise ts.error(
                f"expected {expected} table entries for factor {i} (scope {list(scope)}, "
                f"cardinalities {[cards[j] for j in scope]}), got {count}",
                k,
            )
        tables.append(ts.take_floats(count, f"table entries of factor {i}"))
    ts.expect_end("the last factor table")
    return cards, scopes, tables


def _variable_index(graph: FactorGraph) -> dict[str, int]:
    return {name: i for i, name in enumerate(graph.variable_names)}


def write_uai(
    graph: FactorGraph,
    path: str | os.PathLike,
    network: str = "MARKOV",
    *,
    soft_evidence_as_factors: bool = True,
) -> None:
    """Write ``graph`` as a UAI model.

    Variables are written in the graph's variable order (indices ``0..n-1``; names and state names
    are not stored by the format), factors in id order with their scope order and C-order tables.
    Hard evidence is *not* written (use :func:`write_uai_evidence`); soft evidence (likelihood
    vectors) is appended as unary factors unless ``soft_evidence_as_factors`` is false.
    Entries are written with full float64 precision, so :func:`read_uai` gives back equal tables.
    """
    network = network.upper()
    if network not in NETWORK_TYPES:
        raise ValueError(f"write_uai: network must be MARKOV or BAYES, got {network!r}")
    index = _variable_index(graph)
    factors: list[tuple[tuple[int, ...], np.ndarray]] = []
    for _, f in graph.iter_factors():
        factors.append((tuple(index[v.name] for v in f.scope), f.table))
    if soft_evidence_as_factors:
        for name, vec in graph.likelihoods.items():
            factors.append(((index[name],), np.asarray(vec)))
    out: list[str] = [network, str(graph.num_variables)]
    out.append(" ".join(str(v.cardinality) for v in graph.variables))
    out.append(str(len(factors)))
    for scope, _ in factors:
        out.append(" ".join([str(len(scope))] + [str(j) for j in scope]))
    out.append("")
    for _, table in factors:
        flat = np.asarray(table, dtype=np.float64).ravel(order="C")
        out.append(str(flat.size))
        out.append(" ".join(_format_float(x) for x in flat))
        out.append("")
    Path(path).write_text("\n".join(out) + "\n")


# ====================================================================== evidence
def _evidence_record(ts: TokenStream, graph: FactorGraph | None, what: str) -> dict[str, int]:
    names = graph.variable_names if graph is not None else None
    hi_var = len(names) - 1 if names is not None else None
    count = ts.take_int(f"the number of observed variables{what}", lo=0, hi=hi_var + 1 if names is not None else None)
    out: dict[str, int] = {}
    for _ in range(count):
        kv = ts.pos
        var = ts.take_int(f"an observed variable index{what}", lo=0, hi=hi_var)
        name = names[var] if names is not None else f"x{var}"
        hi_val = graph.variable(name).cardinality - 1 if graph is not None else None
        val = ts.take_int(f"the observed value of variable {var}{what}", lo=0, hi=hi_val)
        if name in out:
            raise ts.error(f"variable {var} is observed twice{what}", kv)
        out[name] = val
    return out


def read_uai_evidence_samples(
    path: str | os.PathLike, graph: FactorGraph | None = None, *, form: str = "auto"
) -> list[dict[str, int]]:
    """All evidence samples of a ``.evid`` file, each ``{variable name: state index}``.

    ``form`` is ``"2014"`` (one record), ``"2010"`` (sample count, then records) or ``"auto"``:
    a file whose first line holds a single number followed by more data on later lines is read in
    the 2010 form (falling back to the 2014 form when that fails; the 2010 error is raised if both
    fail), anything else in the 2014 form. An empty file or ``0`` gives ``[{}]``.
    Variable names are ``"x{index}"``, or the graph's names when ``graph`` is given (indices and
    values are then range-checked against it).
    """
    if form not in ("auto", "2010", "2014"):
        raise ValueError(f"form must be 'auto', '2010' or '2014', got {form!r}")
    ts = _uai_stream(path)
    if ts.at_end():
        return [{}]
    if form != "auto":
        return _evidence_form(ts, graph, form)
    first_line = next((ln for ln in ts.text.split("\n") if ln.split()), "")
    if not (len(first_line.split()) == 1 and ts.remaining > 1):
        return _evidence_form(ts, graph, "2014")
    try:
        return _evidence_form(ts, graph, "2010")
    except FormatError as exc:
        ts.pos = 0
        try:
            return _evidence_form(ts, graph, "2014")
        except FormatError:
            raise exc from None


def _evidence_form(ts: TokenStream, graph: FactorGraph | None, form: str) -> list[dict[str, int]]:
    if form == "2014":
        sample = _evidence_record(ts, graph, "")
        ts.expect_end("the evidence record")
        return [sample]
    nsamples = ts.take_int("the number of evidence samples", lo=0)
    samples = [_evidence_record(ts, graph, f" (sample {s})") for s in range(nsamples)]
    ts.expect_end("the last evidence sample")
    return samples or [{}]


def read_uai_evidence(
    path: str | os.PathLike, graph: FactorGraph | None = None, *, form: str = "auto"
) -> dict[str, int]:
    """The (first) evidence sample of a ``.evid`` file as ``{variable name: state index}``;
    see :func:`read_uai_evidence_samples`."""
    return read_uai_evidence_samples(path, graph, form=form)[0]


def write_uai_evidence(
    evidence: Mapping[str, int | str], path: str | os.PathLike, graph: FactorGraph | None = None
) -> None:
    """Write hard evidence in the 2014 form (one line). Keys are variable names: with ``graph`` their
    index in the graph's variable order is written (state names are allowed as values); without
    it, names must be ``"x{index}"`` and values state indices."""
    pairs: list[tuple[int, int]] = []
    index = _variable_index(graph) if graph is not None else None
    for name, value in evidence.items():
        if index is not None:
            if name not in index:
                raise ValueError(f"write_uai_evidence: unknown variable {name!r}")
            pairs.append((index[name], graph.variable(name).state_index(value)))
        else:
            if not (isinstance(name, str) and name.startswith("x") and name[1:].isdigit()):
                raise ValueError(f"write_uai_evidence: variable name {name!r} is not x<index>; pass graph=")
            pairs.append((int(name[1:]), int(value)))
    pairs.sort()
    Path(path).write_text(" ".join([str(len(pairs))] + [f"{a} {b}" for a, b in pairs]) + "\n")


# ====================================================================== marginals
def _mar_record(ts: TokenStream, end: int, graph: FactorGraph | None) -> list[np.ndarray]:
    k = ts.pos
    n = ts.take_int("the number of variables", lo=0)
    if graph is not None and n != graph.num_variables:
        raise ts.error(f"the model has {graph.num_variables} variables, the marginals give {n}", k)
    cards = [v.cardinality for v in graph.variables] if graph is not None else None
    out: list[np.ndarray] = []
    for j in range(n):
        kc = ts.pos
        if kc >= end:
            raise ts.error(f"unexpected end of solution: expected the cardinality of variable {j}", kc)
        c = ts.take_int(f"the cardinality of variable {j}", lo=1)
        if cards is not None and c != cards[j]:
            raise ts.error(f"variable {j} has {cards[j]} states in the model, the marginals give {c}", kc)
        if ts.pos + c > end:
            raise ts.error(f"unexpected end of solution: expected {c} probabilities for variable {j}", end)
        out.append(ts.take_floats(c, f"the marginal of variable {j}"))
    return out


def read_mar_samples(path: str | os.PathLike, graph: FactorGraph | None = None) -> list[list[np.ndarray]]:
    """Marginals of every evidence sample in the last solution of a ``.MAR`` file.

    Returns a list (one entry per evidence sample; one entry in the 2014 form) of lists of
    probability vectors in model variable order. With ``graph`` the variable count and
    cardinalities are checked. Entries must be finite and non-negative; sums are not checked.
    """
    ts = _uai_stream(path)
    if ts.at_end():
        raise FormatError("empty file: expected marginals", path, 1)
    if ts.peek().upper() == "MAR":
        ts.pos += 1
    elif ts.peek() != "-BEGIN-" and not ts.peek().lstrip("+").isdigit():
        raise ts.error(f"expected the header MAR or a variable count, got {ts.peek()!r}")
    # Split into solutions at -BEGIN-; the last one counts.
    starts = [ts.pos]
    for k in range(ts.pos, len(ts.tokens)):
        if ts.tokens[k] == "-BEGIN-":
            starts.append(k + 1)
    begin, end = starts[-1], len(ts.tokens)
    if begin >= end:
        raise ts.error("the last solution is empty", len(ts.tokens) - 1)
    # 2014 form: one record that uses exactly the solution's tokens.
    ts.pos = begin
    try:
        record = _mar_record(ts, end, graph)
        if ts.pos == end:
            return [record]
        err: FormatError = ts.error(
            f"unexpected trailing data after the marginals: {end - ts.pos} extra token(s)", ts.pos
        )
    except FormatError as exc:
        err = exc
    # 2010 form: sample count, then one record per sample.
    ts.pos = begin
    try:
        nsamples = ts.take_int("the number of evidence samples", lo=1)
        samples = [_mar_record(ts, end, graph) for _ in range(nsamples)]
        if ts.pos == end:
            return samples
    except FormatError:
        pass
    raise err


def read_mar(path: str | os.PathLike, graph: FactorGraph | None = None) -> list[np.ndarray]:
    """Marginals of a ``.MAR`` file (first evidence sample of the last solution), one probability
    vector per variable in model order; see :func:`read_mar_samples`."""
    return read_mar_samples(path, graph)[0]


def mar_text(
    marginals: Sequence[np.ndarray] | Mapping[str, np.ndarray],
    graph: FactorGraph | None = None,
) -> str:
    """The UAI 2014 ``MAR`` text (``"MAR\\n<n> <k0> p.. <k1> p..\\n"``) of ``marginals``.

    ``marginals`` is a list in model variable order, or a mapping ``{variable name: vector}`` (then
    ``graph`` is required and gives the order; every variable needs an entry). Vectors are written
    as given (full float64 precision); their lengths are checked against ``graph`` when given.
    """
    if isinstance(marginals, Mapping):
        if graph is None:
            raise ValueError("write_mar: a dict of marginals needs graph= for the variable order")
        missing = [n for n in graph.variable_names if n not in marginals]
        if missing:
            raise ValueError(f"write_mar: no marginal for variables {missing[:5]}")
        vectors = [np.asarray(marginals[n], dtype=np.float64).ravel() for n in graph.variable_names]
    else:
        vectors = [np.asarray(p, dtype=np.float64).ravel() for p in marginals]
    if graph is not None:
        if len(vectors) != graph.num_variables:
            raise ValueError(f"write_mar: {len(vectors)} marginals for {graph.num_variables} variables")
        for v, p in zip(graph.variables, vectors):
            if p.size != v.cardinality:
                raise ValueError(f"write_mar: marginal of {v.name!r} has {p.size} entries, expected {v.cardinality}")
    parts = [str(len(vectors))]
    for p in vectors:
        parts.append(str(p.size))
        parts.extend(_format_float(x) for x in p)
    return "MAR\n" + " ".join(parts) + "\n"


def write_mar(
    path: str | os.PathLike,
    marginals: Sequence[np.ndarray] | Mapping[str, np.ndarray],
    graph: FactorGraph | None = None,
) -> None:
    """Write marginals in the UAI 2014 ``MAR`` form: ``MAR`` then ``n k0 p.. k1 p..`` on one line;
    see :func:`mar_text` for the arguments."""
    Path(path).write_text(mar_text(marginals, graph))
