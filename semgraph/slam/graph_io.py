"""Read and write 2-D pose graphs in the g2o and TORO text formats.

Formats (one record per line, whitespace separated, ``#`` starts a comment line):

* **g2o** -- ``VERTEX_SE2 id x y theta`` and
  ``EDGE_SE2 i j dx dy dtheta I11 I12 I13 I22 I23 I33``: the 6 upper-triangular entries of the
  3x3 information matrix, row-major, in the order (x, y, theta).  ``FIX id`` marks a vertex as fixed.
* **TORO** -- ``VERTEX2 id x y theta`` and ``EDGE2 i j dx dy dtheta Ixx Ixy Iyy Itt Ixt Iyt``
  (note the different order of the information entries).  The old TORO tags ``VERTEX``/``EDGE`` are
  accepted as synonyms.

An edge ``i -> j`` measures the pose of ``j`` in the frame of ``i`` (``z = x_i^{-1} * x_j``),
in metres and radians.

Unknown tags: records of other types (``VERTEX_XY``, ``EDGE_SE2_XY``, ``VERTEX_SE3:QUAT``,
``EDGE3``, ``PARAMS_...``, ...) are **skipped** and counted in :attr:`PoseGraphData.skipped`
(tag -> count) with one :class:`UserWarning` per file, unless ``unknown="error"`` (raise
:class:`GraphFormatError`) or ``unknown="ignore"`` (count, no warning).  Malformed records of the
supported tags (wrong field count, non-numbers, non-finite values, duplicate vertex ids, an
information matrix that is not symmetric positive definite, edges to undefined vertices) always
raise :class:`GraphFormatError` naming the file and the 1-based line number.
"""

from __future__ import annotations

import gzip
import io
import math
import warnings
import zlib
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np


class GraphFormatError(ValueError):
    """A malformed pose-graph file; the message names the file and the 1-based line number."""

    def __init__(self, message: str, source: str | None = None, line: int | None = None):
        self.source = source
        self.line = line
        where = ""
        if source is not None:
            where = f"{source}:{line}: " if line is not None else f"{source}: "
        super().__init__(f"{where}{message}")


@dataclass
class Edge2D:
    """A relative-pose constraint ``i -> j``.

    Attributes:
        i, j: vertex ids.
        measurement: ``(3,)`` pose of ``j`` in the frame of ``i``: (dx, dy) metres, dtheta radians.
        information: ``(3, 3)`` symmetric positive definite information matrix in (x, y, theta) order.
        line: 1-based line of the file it came from (``None`` when built in code).
    """

    i: int
    j: int
    measurement: np.ndarray
    information: np.ndarray
    line: int | None = None

    def __post_init__(self) -> None:
        self.i = int(self.i)
        self.j = int(self.j)
        self.measurement = np.asarray(self.measurement, dtype=np.float64).reshape(3)
        self.information = np.asarray(self.information, dtype=np.float64).reshape(3, 3)

    @property
    def is_odometry(self) -> bool:
        """True for a sequential edge ``i -> i+1`` (the usual odometry convention of these files)."""
        return self.j == self.i + 1


@dataclass
class PoseGraphData:
    """A pose graph as read from a file (plain data, no optimiser).

    Attributes:
        vertices: id -> ``(3,)`` array (x, y, theta) in metres / radians, in file order.
        edges: list of :class:`Edge2D` in file order.
        fixed: ids marked ``FIX`` (g2o).
        skipped: unknown tag -> number of records skipped.
        source: file name it was read from (for messages).
    """

    vertices: dict[int, np.ndarray] = field(default_factory=dict)
    edges: list[Edge2D] = field(default_factory=list)
    fixed: set[int] = field(default_factory=set)
    skipped: Counter = field(default_factory=Counter)
    source: str | None = None

    @property
    def n_loop_closures(self) -> int:
        """Number of non-sequential edges."""
        return sum(not e.is_odometry for e in self.edges)

    def poses_array(self) -> tuple[np.ndarray, np.ndarray]:
        """``(ids (N,), poses (N, 3))`` sorted by id."""
        ids = np.array(sorted(self.vertices), dtype=np.int64)
        poses = np.array([self.vertices[k] for k in ids], dtype=np.float64).reshape(-1, 3)
        return ids, poses


# --------------------------------------------------------------------------- information layouts
def g2o_upper_to_matrix(vals: Iterable[float]) -> np.ndarray:
    """g2o order ``I11 I12 I13 I22 I23 I33`` (x, y, theta) -> symmetric ``(3, 3)``."""
    a11, a12, a13, a22, a23, a33 = vals
    return np.array([[a11, a12, a13], [a12, a22, a23], [a13, a23, a33]], dtype=np.float64)


def matrix_to_g2o_upper(info: np.ndarray) -> list[float]:
    m = np.asarray(info, dtype=np.float64)
    return [m[0, 0], m[0, 1], m[0, 2], m[1, 1], m[1, 2], m[2, 2]]


def toro_to_matrix(vals: Iterable[float]) -> np.ndarray:
    """TORO order ``Ixx Ixy Iyy Itt Ixt Iyt`` -> symmetric ``(3, 3)`` in (x, y, theta) order."""
    ixx, ixy, iyy, itt, ixt, iyt = vals
    return np.array([[ixx, ixy, ixt], [ixy, iyy, iyt], [ixt, iyt, itt]], dtype=np.float64)


def matrix_to_toro(info: np.ndarray) -> list[float]:
    m = np.asarray(info, dtype=np.float64)
    return [m[0, 0], m[0, 1], m[1, 1], m[2, 2], m[0, 2], m[1, 2]]


# --------------------------------------------------------------------------- reading
_G2O_TAGS = {"VERTEX_SE2": "vertex", "EDGE_SE2": "edge", "FIX": "fix"}
_TORO_TAGS = {"VERTEX2": "vertex", "VERTEX": "vertex", "EDGE2": "edge", "EDGE": "edge"}


def _open_text(path: Path) -> TextIO:
    if path.suffix == ".gz":
        return io.TextIOWrapper(gzip.open(path, "rb"), encoding="utf-8")
    return open(path, encoding="utf-8")


def _floats(fields: list[str], source: str, lineno: int, what: str) -> list[float]:
    out = []
    for tok in fields:
        try:
            v = float(tok)
        except ValueError:
            raise GraphFormatError(f"{what}: {tok!r} is not a number", source, lineno) from None
        if not math.isfinite(v):
            raise GraphFormatError(f"{what}: value {tok!r} is not finite", source, lineno)
        out.append(v)
    return out


#: Largest vertex id: GTSAM keys are unsigned 64-bit integers.
MAX_VERTEX_ID = 2**64 - 1


def _int(tok: str, source: str, lineno: int, what: str) -> int:
    try:
        v = int(tok)
    except ValueError:
        raise GraphFormatError(f"{what}: id {tok!r} is not an integer", source, lineno) from None
    if abs(v) > MAX_VERTEX_ID:
        raise GraphFormatError(f"{what}: id {tok} is out of range (|id| must be <= 2^64 - 1)", source, lineno)
    return v


def _checked_lines(fh: TextIO, source: str, counter: list[int]) -> Iterator[str]:
    """Lines of ``fh``; decompression / decoding failures become :class:`GraphFormatError` naming the line."""
    while True:
        try:
            line = fh.readline()
        except (EOFError, zlib.error, gzip.BadGzipFile, UnicodeDecodeError) as exc:
            raise GraphFormatError(
                f"corrupt or truncated file (failed reading line {counter[0] + 1}: {type(exc).__name__}: {exc})",
                source,
                counter[0] + 1,
            ) from None
        if not line:
            return
        counter[0] += 1
        yield line


def parse_graph_lines(
    lines: Iterable[str], source: str = "<string>", dialect: str = "auto", unknown: str = "warn"
) -> PoseGraphData:
    """Parse g2o and/or TORO records.

    Args:
        lines: text lines of the file.
        source: name used in error messages.
        dialect: ``"g2o"`` (TORO tags are then unknown tags), ``"toro"`` (g2o tags unknown) or
            ``"auto"`` (both families accepted; the tag decides the information layout).
        unknown: ``"warn"`` | ``"ignore"`` | ``"error"``: what to do with unsupported tags.
    """
    if dialect not in ("auto", "g2o", "toro"):
        raise ValueError(f"dialect must be 'auto', 'g2o' or 'toro', got {dialect!r}")
    if unknown not in ("warn", "ignore", "error"):
        raise ValueError(f"unknown must be 'warn', 'ignore' or 'error', got {unknown!r}")
    tags: dict[str, tuple[str, str]] = {}
    if dialect in ("auto", "g2o"):
        tags.update({t: (k, "g2o") for t, k in _G2O_TAGS.items()})
    if dialect in ("auto", "toro"):
        tags.update({t: (k, "toro") for t, k in _TORO_TAGS.items()})

    data = PoseGraphData(source=source)
    vertex_line: dict[int, int] = {}
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split()
        tag = fields[0]
        kind_family = tags.get(tag)
        if kind_family is None:
            if unknown == "error":
                raise GraphFormatError(f"unsupported record type {tag!r}", source, lineno)
            data.skipped[tag] += 1
            continue
        kind, family = kind_family
        args = fields[1:]
        if kind == "vertex":
            if len(args) != 4:
                raise GraphFormatError(f"{tag} needs 4 fields (id x y theta), got {len(args)}", source, lineno)
            vid = _int(args[0], source, lineno, tag)
            if vid in data.vertices:
                raise GraphFormatError(
                    f"duplicate vertex id {vid} (first defined on line {vertex_line[vid]})", source, lineno
                )
            data.vertices[vid] = np.array(_floats(args[1:], source, lineno, tag))
            vertex_line[vid] = lineno
        elif kind == "edge":
            if len(args) != 11:
                raise GraphFormatError(
                    f"{tag} needs 11 fields (i j dx dy dtheta + 6 information entries), got {len(args)}",
                    source,
                    lineno,
                )
            i = _int(args[0], source, lineno, tag)
            j = _int(args[1], source, lineno, tag)
            if i == j:
                raise GraphFormatError(f"{tag} connects vertex {i} to itself", source, lineno)
            nums = _floats(args[2:], source, lineno, tag)
            info = g2o_upper_to_matrix(nums[3:]) if family == "g2o" else toro_to_matrix(nums[3:])
            try:
                np.linalg.cholesky(info)
            except np.linalg.LinAlgError:
                raise GraphFormatError(
                    f"{tag} {i}->{j}: information matrix is not positive definite "
                    f"(eigenvalues {np.round(np.linalg.eigvalsh(info), 6).tolist()})",
                    source,
                    lineno,
                ) from None
            data.edges.append(Edge2D(i, j, np.array(nums[:3]), info, lineno))
        else:  # fix
            if not args:
                raise GraphFormatError("FIX needs at least one vertex id", source, lineno)
            data.fixed.update(_int(a, source, lineno, tag) for a in args)

    for e in data.edges:
        for v in (e.i, e.j):
            if v not in data.vertices:
                raise GraphFormatError(f"edge {e.i}->{e.j} refers to undefined vertex {v}", source, e.line)
    missing_fixed = data.fixed - data.vertices.keys()
    if missing_fixed:
        raise GraphFormatError(f"FIX refers to undefined vertices {sorted(missing_fixed)}", source)
    if data.skipped and unknown == "warn":
        summary = ", ".join(f"{t} x{n}" for t, n in sorted(data.skipped.items()))
        warnings.warn(f"{source}: skipped unsupported records: {summary}", UserWarning, stacklevel=3)
    return data


def read_graph(path: str | Path, dialect: str = "auto", unknown: str = "warn") -> PoseGraphData:
    """Read a g2o or TORO 2-D pose graph (plain or ``.gz``); see :func:`parse_graph_lines`."""
    path = Path(path)
    with _open_text(path) as fh:
        return parse_graph_lines(_checked_lines(fh, str(path), [0]), source=str(path), dialect=dialect,
                                 unknown=unknown)


def read_g2o(path: str | Path, unknown: str = "warn") -> PoseGraphData:
    """Read a g2o SE2 graph (``VERTEX_SE2``, ``EDGE_SE2``, ``FIX``); other tags are unknown tags."""
    return read_graph(path, dialect="g2o", unknown=unknown)


def read_toro(path: str | Path, unknown: str = "warn") -> PoseGraphData:
    """Read a TORO 2-D graph (``VERTEX2``/``VERTEX``, ``EDGE2``/``EDGE``); other tags are unknown tags."""
    return read_graph(path, dialect="toro", unknown=unknown)


# --------------------------------------------------------------------------- writing
def _fmt(v: float) -> str:
    return repr(float(v))  # shortest string that round-trips exactly


def _check_writable(data: PoseGraphData) -> None:
    for e in data.edges:
        if e.i not in data.vertices or e.j not in data.vertices:
            raise ValueError(f"edge {e.i}->{e.j} refers to a vertex that is not in the graph")


def format_g2o(data: PoseGraphData) -> str:
    """The graph as g2o text (``VERTEX_SE2`` sorted by id, ``FIX``, then ``EDGE_SE2`` in order)."""
    _check_writable(data)
    out = []
    for vid in sorted(data.vertices):
        out.append(" ".join(["VERTEX_SE2", str(vid), *map(_fmt, data.vertices[vid])]))
    if data.fixed:
        out.append(" ".join(["FIX", *map(str, sorted(data.fixed))]))
    for e in data.edges:
        out.append(
            " ".join(["EDGE_SE2", str(e.i), str(e.j), *map(_fmt, e.measurement), *map(_fmt, matrix_to_g2o_upper(e.information))])
        )
    return "\n".join(out) + "\n"


def format_toro(data: PoseGraphData) -> str:
    """The graph as TORO text (``VERTEX2`` sorted by id, then ``EDGE2``).  TORO has no ``FIX``."""
    _check_writable(data)
    out = []
    for vid in sorted(data.vertices):
        out.append(" ".join(["VERTEX2", str(vid), *map(_fmt, data.vertices[vid])]))
    for e in data.edges:
        out.append(
            " ".join(["EDGE2", str(e.i), str(e.j), *map(_fmt, e.measurement), *map(_fmt, matrix_to_toro(e.information))])
        )
    return "\n".join(out) + "\n"


def write_g2o(data: PoseGraphData, path: str | Path) -> None:
    Path(path).write_text(format_g2o(data), encoding="utf-8")


def write_toro(data: PoseGraphData, path: str | Path) -> None:
    Path(path).write_text(format_toro(data), encoding="utf-8")


def write_graph(data: PoseGraphData, path: str | Path, fmt: str | None = None) -> None:
    """Write g2o or TORO; ``fmt`` ``"g2o"``/``"toro"``, or from the suffix (``.graph``/``.toro`` -> TORO)."""
    path = Path(path)
    if fmt is None:
        fmt = "toro" if path.suffix.lower() in (".graph", ".toro") else "g2o"
    if fmt == "g2o":
        write_g2o(data, path)
    elif fmt == "toro":
        write_toro(data, path)
    else:
        raise ValueError(f"unknown pose-graph format {fmt!r} (expected 'g2o' or 'toro')")
