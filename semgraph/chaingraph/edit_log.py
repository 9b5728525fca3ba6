"""Undo records of in-place array edits, so that readers holding an array from earlier see its old values.

A compiled graph's evidence arrays (the flat unary log-potentials, the leaf evidence and leaf
messages; :mod:`semgraph.chaingraph.compiled`) are large -- about 2 million entries at 10 000 rooms --
and a warm update changes a few dozen entries. Copying them at every update so that the lazily
evaluated results of earlier runs keep reading the values of their run costs time proportional to
the whole map; editing them in place would change those results. :class:`EditLog` does neither:
an edit first saves the old values of the entries it overwrites (only while some reader that may
need them is alive), and a reader rebuilds the array as it was when it took its :class:`Mark`.

>>> import numpy as np
>>> log = EditLog()
>>> a = np.zeros(4)
>>> mark = log.mark()          # a reader: needs ``a`` as it is now
>>> log.save(a, np.array([1, 2]))
>>> a[[1, 2]] = 7.0
>>> log.as_of(a, mark).tolist(), a.tolist()
([0.0, 0.0, 0.0, 0.0], [0.0, 7.0, 7.0, 0.0])

Arrays are identified by the buffer that owns their memory, so views of one buffer (the
spare-capacity buffers of :mod:`semgraph.chaingraph.incremental`, whose earlier views are shorter)
share records; indices are along the first axis of that buffer, and records beyond a shorter view's
end are ignored for it.
"""

from __future__ import annotations

import weakref

import numpy as np

__all__ = ["EditLog", "Mark"]


class Mark:
    """A reader's position in an :class:`EditLog`: edits saved after it are undone for this reader.
    Records are kept while a mark taken before them is alive (held by a result)."""

    __slots__ = ("seq", "__weakref__")

    def __init__(self, seq: int) -> None:
        self.seq = seq


def _root(a: np.ndarray) -> np.ndarray:
    while isinstance(a.base, np.ndarray):
        a = a.base
    return a


class EditLog:
    """Undo records ``(time, buffer, first-axis indices, old values)`` of in-place edits (see the
    module docstring). Costs nothing while no reader is alive; memory is the overwritten entries of
    the edits made since the oldest living reader's mark."""

    def __init__(self) -> None:
        self._time = 0
        self._records: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
        self._marks: weakref.WeakSet[Mark] = weakref.WeakSet()

    def mark(self) -> Mark:
        """A reader's mark: :meth:`as_of` with it gives arrays as they are now."""
        m = Mark(self._time)
        self._time += 1
        self._marks.add(m)
        return m

    def save(self, array: np.ndarray, index: np.ndarray) -> None:
        """Record the current values of ``array[index]`` (``index``: positions along the first axis,
        duplicates allowed) before the caller overwrites them in place."""
        oldest = min((m.seq for m in self._marks), default=None)
        if oldest is None:
            self._records.clear()
            return
        if self._records and self._records[0][0] <= oldest:
            self._records = [r for r in self._records if r[0] > oldest]
        index = np.asarray(index, dtype=np.int64).ravel()
        if index.size:
            root = _root(array)
            self._records.append((self._time, root, index.copy(), array[index].copy()))

    def as_of(self, array: np.ndarray, mark: Mark) -> np.ndarray:
        """``array`` as it was when ``mark`` was taken: the array itself when no later edit touched
        it, else a copy with those edits undone (newest first)."""
        root = _root(array)
        hits = [r for r in self._records if r[0] > mark.seq and r[1] is root]
        if not hits:
            return array
        out = array.copy()
        n = out.shape[0]
        for _, _, index, old in reversed(hits):
            keep = index < n
            out[index[keep]] = old[keep]
        return out

    def __getstate__(self) -> dict:
        # a copy starts without readers (marks are held by results of this process), so without records
        return {"_time": self._time}

    def __setstate__(self, state: dict) -> None:
        self.__init__()
        self._time = state["_time"]

    @property
    def records(self) -> int:
        """Number of undo records kept (for tests)."""
        return len(self._records)
