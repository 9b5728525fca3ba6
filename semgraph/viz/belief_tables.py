"""The data behind Fig. 7: a map's inference history as per-room belief matrices.

* :func:`belief_table` -- the ``(n_values, n_events)`` matrix behind one panel of Fig. 7 (room
  category, one room-level property, or object presence) of one room;
* :func:`significant_columns` -- the events that moved a room's beliefs (to compress long histories).

A history is :attr:`ConceptualMap.history <semgraph.conceptual.ConceptualMap.history>` (a list of
``HistoryEvent``), the ``"history"`` list of a map JSON file (full or version-2 deltas), or the map
itself.  Probabilities lie in [0, 1]; NaN marks a room or value absent from an event.

>>> import numpy as np
>>> history = [{"index": 0, "trigger": "a", "rooms": {"r1": {"category": {"kitchen": 0.6, "bathroom": 0.4}}}},
...            {"index": 1, "trigger": "b", "rooms": {"r1": {"category": {"kitchen": 0.9, "bathroom": 0.1}}}}]
>>> labels, events, matrix = belief_table(history, "r1")
>>> labels, events, matrix.tolist()
(['kitchen', 'bathroom'], [0, 1], [[0.6, 0.9], [0.4, 0.1]])
>>> significant_columns(np.array([[0.5, 0.51, 0.9, 0.9]]), 0.1)
[0, 2, 3]
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from semgraph.conceptual.history import BeliefHistory
from semgraph.viz._checks import _did_you_mean

__all__ = ["belief_table", "significant_columns"]


def _events(history) -> list[dict]:
    """Normalise a history (HistoryEvent list, JSON dicts, or a ConceptualMap) to plain dicts."""
    if hasattr(history, "history") and not isinstance(history, (list, tuple)):
        history = history.history
    if isinstance(history, (str, bytes)) or not isinstance(history, Iterable):
        raise ValueError(f"history must be a list of inference events, got {type(history).__name__}")
    events = list(history)
    if events and all(isinstance(e, Mapping) and "changes" in e and "rooms" not in e for e in events):
        # a version-2 map file's history (deltas): rebuild every event's full beliefs
        rebuilt = BeliefHistory()
        for i, e in enumerate(events):
            changes = dict(e["changes"])
            changes.update({r: None for r in e.get("removed", ())})
            rebuilt.record(e.get("time", 0.0), e.get("trigger", ""), changes, e.get("index", i))
        events = list(rebuilt)
    if not events:
        raise ValueError("history is empty: run ConceptualMap.infer() (with record=True) to record inference "
                         "events before plotting the belief evolution")
    out = []
    for i, e in enumerate(events):
        if isinstance(e, Mapping):
            d = dict(e)
        elif hasattr(e, "rooms"):
            d = {"index": getattr(e, "index", i), "trigger": getattr(e, "trigger", ""), "rooms": e.rooms}
        else:
            raise ValueError(f"history[{i}]: expected a HistoryEvent or a mapping, got {type(e).__name__}")
        rooms = d.get("rooms")
        if not isinstance(rooms, Mapping):
            raise ValueError(f"history[{i}].rooms: expected a mapping {{room: beliefs}}, got {type(rooms).__name__}")
        for r, b in rooms.items():
            if not isinstance(b, Mapping) or not isinstance(b.get("category"), Mapping) or not b["category"]:
                raise ValueError(f"history[{i}].rooms[{r!r}].category: expected a mapping {{category: p}}")
            for key in ("properties", "objects"):
                if key in b and not isinstance(b[key], Mapping):
                    raise ValueError(f"history[{i}].rooms[{r!r}].{key}: expected a mapping")
        out.append({"index": int(d.get("index", i)), "trigger": str(d.get("trigger", "")), "rooms": rooms})
    return out


def _ordered_union(seqs: Iterable[Iterable[str]]) -> list[str]:
    out: list[str] = []
    seen: set[str] = set()
    for s in seqs:
        for x in s:
            if x not in seen:
                seen.add(x)
                out.append(x)
    return out


def belief_table(history, room: str, kind: str = "category", name: str | None = None):
    """The matrix behind one panel of Fig. 7.

    ``kind`` is ``"category"`` (rows: categories), ``"property"`` with ``name`` a property (rows: its
    values) or ``"objects"`` (rows: object classes, P(present)). Returns ``(row_labels,
    event_indices, matrix)`` with ``matrix`` of shape ``(len(row_labels), len(event_indices))``
    holding probabilities, NaN where the room (or the value) is absent from an event. Only events
    in which the room exists are columns.
    """
    events = _events(history)
    rooms = _ordered_union(e["rooms"] for e in events)
    if room not in rooms:
        raise _did_you_mean("room", room, rooms, "belief_table")
    cols = [e for e in events if room in e["rooms"]]
    if kind == "property":
        props = _ordered_union(e["rooms"][room].get("properties", {}) for e in cols)
        if name not in props:
            raise _did_you_mean("property", name, props, f"belief_table: room {room!r}")
    elif kind not in ("category", "objects"):
        raise ValueError(f"belief_table: kind must be 'category', 'property' or 'objects', got {kind!r}")
    labels = _ordered_union(_panel_values(e["rooms"][room], kind, name) for e in cols)
    idx, mat = _room_matrix(cols, room, kind, name, labels)
    return labels, idx, mat


def _panel_values(beliefs: Mapping, kind: str, name: str | None) -> Mapping:
    if kind == "category":
        return beliefs["category"]
    if kind == "property":
        return beliefs.get("properties", {}).get(name, {})
    return beliefs.get("objects", {})


def _room_matrix(events: list[dict], room: str, kind: str, name: str | None, labels: Sequence[str]):
    """(event indices, (len(labels), n) probabilities) over the events in which ``room`` exists; NaN
    where a label is missing."""
    cols = [e for e in events if room in e["rooms"]]
    mat = np.full((len(labels), len(cols)), np.nan)
    for j, e in enumerate(cols):
        d = _panel_values(e["rooms"][room], kind, name)
        for i, lab in enumerate(labels):
            if lab in d:
                mat[i, j] = float(d[lab])
    return [e["index"] for e in cols], mat


def significant_columns(matrix: np.ndarray, min_change: float) -> list[int]:
    """Columns of ``matrix`` (rows: probabilities, columns: events; NaN = absent) that differ from
    the last kept column by more than ``min_change`` (max absolute change, NaN <-> number counts as
    a change); the first and last columns are always kept. ``min_change = 0`` keeps every column."""
    n = matrix.shape[1]
    if n == 0:
        return []
    if min_change <= 0.0:
        return list(range(n))
    keep = [0]
    ref = matrix[:, 0]
    for j in range(1, n):
        col = matrix[:, j]
        nan_diff = np.isnan(col) != np.isnan(ref)
        both = ~np.isnan(col) & ~np.isnan(ref)
        if np.any(nan_diff) or (np.any(both) and float(np.max(np.abs(col[both] - ref[both]))) > min_change):
            keep.append(j)
            ref = col
    if keep[-1] != n - 1:
        keep.append(n - 1)
    return keep


def _short(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 1] + "\u2026"
