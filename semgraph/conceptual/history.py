"""The belief history of a conceptual map, stored compactly.

Every inference event records only the rooms whose beliefs moved by more than a tolerance since
they were last recorded (and the rooms that disappeared), so the history grows with the number of
significant changes, not with rooms x events. The full beliefs of every room at any event are
reconstructed on access: for each room, its latest record at or before that event; the
reconstructed values are exact past marginals, each within the tolerance of the marginal at that
event.

:class:`BeliefHistory` is a sequence of :class:`HistoryEvent` (``len``, indexing, iteration) so code
written for a list of full snapshots keeps working; ``event.rooms`` is the full ``{room: beliefs}``
and ``event.changes`` the stored delta.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass, field


@dataclass
class HistoryEvent:
    """Beliefs of every room after one inference event (for the belief-evolution plot, Fig. 7).

    ``rooms`` is ``{room: {"category": {c: p}, "properties": {k: {v: p}}, "objects": {o: p}}}``;
    ``changes`` the rooms recorded at this event (``None``: the room was removed).
    """

    index: int
    time: float
    trigger: str
    rooms: dict[str, dict] = field(default_factory=dict)
    changes: dict[str, dict | None] | None = None


class BeliefHistory(Sequence):
    """Compact history of inference events (see the module docstring)."""

    def __init__(self) -> None:
        self._meta: list[tuple[int, float, str]] = []  # (index, time, trigger) per event
        self._changes: list[dict[str, dict | None]] = []
        self._room_events: dict[str, list[int]] = {}  # room -> positions of the events recording it
        self._room_values: dict[str, list[dict | None]] = {}
        #: JSON text of each event, filled by the map-file writer (an event never changes once recorded)
        self._json_lines: list[str] = []

    # ---------------------------------------------------------------- writing
    def record(self, time: float, trigger: str, changes: dict[str, dict | None], index: int | None = None) -> None:
        """Append an event storing ``changes`` (``{room: beliefs}``; ``None`` marks a removed room)."""
        pos = len(self._meta)
        self._meta.append((pos if index is None else int(index), float(time), str(trigger)))
        self._changes.append(changes)
        for room, value in changes.items():
            self._room_events.setdefault(room, []).append(pos)
            self._room_values.setdefault(room, []).append(value)

    def append(self, event: HistoryEvent) -> None:
        """Append an event given as a full snapshot (``event.rooms``) or as a delta (``event.changes``)."""
        if event.changes is not None:
            self.record(event.time, event.trigger, dict(event.changes), event.index)
            return
        last = self.state_at(len(self) - 1) if len(self) else {}
        changes: dict[str, dict | None] = {r: b for r, b in event.rooms.items() if last.get(r) != b}
        changes.update({r: None for r in last if r not in event.rooms})
        self.record(event.time, event.trigger, changes, event.index)

    def clear(self) -> None:
        self.__init__()

    # ---------------------------------------------------------------- reading
    def __len__(self) -> int:
        return len(self._meta)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"history index {i} out of range ({n} events)")
        i = i % n
        index, t, trigger = self._meta[i]
        return HistoryEvent(index, t, trigger, self.state_at(i), self._changes[i])

    def state_at(self, i: int) -> dict[str, dict]:
        """``{room: beliefs}`` of every room present after event ``i``."""
        out = {}
        for room, events in self._room_events.items():
            k = bisect.bisect_right(events, i) - 1
            if k >= 0:
                value = self._room_values[room][k]
                if value is not None:
                    out[room] = value
        return out

    def changes(self, i: int) -> dict[str, dict | None]:
        return self._changes[i]

    @property
    def stored_rooms(self) -> int:
        """Number of room records stored (a measure of the history's size)."""
        return sum(len(c) for c in self._changes)

    def __eq__(self, other) -> bool:
        if isinstance(other, (BeliefHistory, list, tuple)):
            return len(self) == len(other) and all(a == b for a, b in zip(self, other))
        return NotImplemented

    def __repr__(self) -> str:
        return f"BeliefHistory({len(self)} events, {self.stored_rooms} room records)"
