"""Whitespace tokeniser with lazy line numbers, shared by the UAI and libDAI readers.

Tokens are the whitespace-separated words of the text (newlines are ordinary whitespace, so a
record may be split across lines). Comment lines are blanked before tokenising, which keeps the
line numbering of the remaining tokens intact. The line of a token is only computed when an error
is reported, so reading stays a single ``str.split``.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from semgraph.chaingraph.formats.errors import FormatError

#: Reader guard rails, shared by the UAI and libDAI readers: the largest table a reader allocates
#: (entries, 8 bytes each: 128 MiB), the largest variable cardinality and the largest total number of
#: variable states of one model. A file declaring more is rejected with a FormatError naming the file
#: and line before anything large is allocated.
MAX_TABLE_ENTRIES = 2**24
MAX_CARDINALITY = 100_000
MAX_TOTAL_STATES = 10_000_000
#: The largest total of table entries of one model a reader allocates (sparse formats such as
#: libDAI's .fg can declare big tables in a few bytes).
MAX_TOTAL_TABLE_ENTRIES = 2**25


_INT_RE = re.compile(r"[+-]?[0-9]+\Z")
#: Space-joined integers (one regex call checks many tokens at once).
_INTS_RE = re.compile(r"[+-]?[0-9]+(?: [+-]?[0-9]+)*\Z")
#: A character that cannot occur in space-joined tokens that are integers *given* that each
#: token already parsed as a finite, non-negative float (fast paths use it instead of _INTS_RE).
_NOT_INT_CHAR = re.compile(r"[^0-9+ ]")


def read_text(path: str | os.PathLike) -> str:
    """File contents as text (UTF-8; a byte-order mark is dropped). Undecodable bytes raise
    :class:`FormatError` naming the line; a missing file raises the usual ``OSError``."""
    data = Path(path).read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise FormatError(f"not a text file (undecodable byte at offset {exc.start})", path, line) from None
    if "\x00" in text:
        line = text.count("\n", 0, text.index("\x00")) + 1
        raise FormatError("not a text file (NUL byte)", path, line)
    return text


def blank_comment_lines(text: str, pattern: re.Pattern) -> str:
    """Empty every line matched by ``pattern`` (a MULTILINE regex anchored at ``^`` that stops
    before the newline), so the line count and numbering stay unchanged."""
    return pattern.sub("", text)


class TokenStream:
    """Sequential reader over the tokens of one file.

    Parameters
    ----------
    text:
        File contents (comment lines already blanked).
    path:
        File name used in error messages.
    """

    def __init__(self, text: str, path: str | os.PathLike | None) -> None:
        self.text = text
        self.path = None if path is None else os.fspath(path)
        self.tokens: list[str] = text.split()
        self.pos = 0
        self._line_starts: np.ndarray | None = None

    # ------------------------------------------------------------------ locations
    def line_of(self, k: int) -> int:
        """1-based line of token ``k``; past the end: the line of the last token (or 1)."""
        if self._line_starts is None:
            counts = [len(line.split()) for line in self.text.split("\n")]
            self._line_starts = np.cumsum(counts)  # tokens up to and including each line
        if not self.tokens:
            return max(1, self.text.count("\n") + (0 if self.text.endswith("\n") else 1))
        k = min(max(k, 0), len(self.tokens) - 1)
        return int(np.searchsorted(self._line_starts, k, side="right")) + 1

    def error(self, reason: str, k: int | None = None) -> FormatError:
        """A :class:`FormatError` located at token ``k`` (default: the current token)."""
        return FormatError(reason, self.path, self.line_of(self.pos if k is None else k))

    # ------------------------------------------------------------------ state
    @property
    def remaining(self) -> int:
        return len(self.tokens) - self.pos

    def at_end(self) -> bool:
        return self.pos >= len(self.tokens)

    def peek(self) -> str | None:
        return self.tokens[self.pos] if self.pos < len(self.tokens) else None

    def expect_end(self, what: str = "the last record") -> None:
        if not self.at_end():
            raise self.error(
                f"unexpected trailing data after {what}: {self.remaining} extra token(s) starting with "
                f"{self.tokens[self.pos]!r}"
            )

    # ------------------------------------------------------------------ readers
    def take_word(self, what: str) -> str:
        if self.at_end():
            raise self.error(f"unexpected end of file: expected {what}")
        tok = self.tokens[self.pos]
        self.pos += 1
        return tok

    def take_int(self, what: str, lo: int | None = None, hi: int | None = None) -> int:
        """One integer in ``[lo, hi]`` (bounds inclusive, ``None`` = unbounded)."""
        if self.at_end():
            raise self.error(f"unexpected end of file: expected {what}")
        k = self.pos
        tok = self.tokens[k]
        if not _INT_RE.match(tok):
            raise self.error(f"expected an integer for {what}, got {tok!r}", k)
        value = int(tok)
        if lo is not None and value < lo:
            raise self.error(f"{what} must be >= {lo}, got {value}", k)
        if hi is not None and value > hi:
            raise self.error(f"{what} must be <= {hi}, got {value}", k)
        self.pos += 1
        return value

    def take_ints(self, n: int, what: str, lo: int | None = None, hi: int | None = None) -> list[int]:
        """``n`` integers in ``[lo, hi]``; a short file reports how many were found."""
        if self.remaining < n:
            raise self.error(
                f"unexpected end of file: expected {n} {what}, got {self.remaining}", len(self.tokens)
            )
        return [self.take_int(what, lo, hi) for _ in range(n)]

    def take_floats(self, n: int, what: str, *, strided: tuple[int, int] | None = None) -> np.ndarray:
        """``n`` finite, non-negative reals as a float64 array.

        ``strided=(offset, step)`` reads every ``step``-th token of the next ``n * step`` tokens
        starting at ``offset`` (used for ``index value`` pairs); the stream does not advance then.
        """
        start, step = (self.pos, 1) if strided is None else (self.pos + strided[0], strided[1])
        stop = start + n * step
        if stop - step + 1 > len(self.tokens) and n > 0:
            got = max(0, (len(self.tokens) - start + step - 1) // step)
            raise self.error(f"unexpected end of file: expected {n} {what}, got {got}", len(self.tokens))
        chunk = self.tokens[start:stop:step]
        try:
            values = np.array(chunk, dtype=np.float64)
        except (ValueError, OverflowError):
            for i, tok in enumerate(chunk):
                try:
                    float(tok)
                except ValueError:
                    raise self.error(f"expected a number for {what}, got {tok!r}", start + i * step) from None
            raise self.error(f"could not read the {what}", start) from None  # pragma: no cover
        bad = ~np.isfinite(values) | (values < 0)
        if bad.any():
            i = int(np.argmax(bad))
            kind = "negative" if np.isfinite(values[i]) else "non-finite"
            raise self.error(f"{kind} value {chunk[i]!r} in {what}", start + i * step)
        if strided is None:
            self.pos = stop
        return values
