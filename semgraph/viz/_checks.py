"""Input checks shared by the figures: names, coordinates, polygons, category labels.

Every check raises ValueError naming the offending argument (``where``) and, for an unknown name,
the closest known ones:

>>> _xy([1, 2.5], "room_positions['r1']")
(1.0, 2.5)
>>> _did_you_mean("room", "kitchn", ["kitchen", "hall"], "ground_truth")
ValueError("ground_truth: unknown room 'kitchn' -- did you mean 'kitchen'? (known: hall, kitchen)")
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np


def _key(name: str) -> str:
    """A category name normalised for matching: lower case, spaces and dashes read as underscores."""
    return "".join(ch for ch in str(name).lower().replace(" ", "_").replace("-", "_") if ch.isalnum() or ch == "_")


def _did_you_mean(kind: str, name: Any, choices: Iterable[str], where: str) -> ValueError:
    """The ValueError for an unknown ``kind`` called ``name`` (up to three close matches and the known names)."""
    choices = sorted({str(c) for c in choices})
    close = difflib.get_close_matches(str(name), choices, n=3, cutoff=0.5)
    hint = f" -- did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    shown = ", ".join(choices[:12]) + (", ..." if len(choices) > 12 else "")
    return ValueError(f"{where}: unknown {kind} {name!r}{hint} (known: {shown or 'none'})")


def _xy(value, where: str) -> tuple[float, float]:
    """An ``(x, y)`` pair of finite numbers (metres)."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: expected an (x, y) pair of numbers in metres, got {value!r}") from None
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: expected an (x, y) pair of finite numbers in metres, got {value!r}")
    return float(arr[0]), float(arr[1])


def _polygon(value, where: str) -> np.ndarray:
    """An ``(N >= 3, 2)`` float array of finite vertices (metres)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: expected an (N, 2) array of vertices in metres") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: expected an (N >= 3, 2) array of finite vertices in metres, got shape "
                         f"{arr.shape}")
    return arr


def _resolve_label(label: str, categories: Sequence[str], resolver, where: str) -> str:
    """A ground-truth label -> one of ``categories`` (exact, normalised match or the map's resolver)."""
    if label in categories:
        return label
    by_key = {_key(c): c for c in categories}
    if _key(label) in by_key:
        return by_key[_key(label)]
    if resolver is not None:
        try:
            return resolver(label)
        except ValueError:
            pass
    raise _did_you_mean("category", label, categories, where)


def _select(requested, available: list[str], kind: str, where: str) -> list[str]:
    """``requested`` names (all of ``available`` when None), checked and de-duplicated, in the given order."""
    if requested is None:
        return list(available)
    out = []
    for x in requested:
        if x not in available:
            raise _did_you_mean(kind, x, available, where)
        if x not in out:
            out.append(x)
    return out


def _pairs(pairs: Iterable, known, kind: str, where: str) -> list[tuple]:
    """``pairs`` (e.g. connected rooms, graph edges) as tuples of two members of ``known``; ``where`` names the
    argument (``where[i]`` in the message)."""
    out = []
    for i, pair in enumerate(pairs):
        pair = tuple(pair)
        if len(pair) != 2:
            raise ValueError(f"{where}[{i}] must be a pair of {kind}s, got {pair!r}")
        for x in pair:
            if x not in known:
                raise _did_you_mean(kind, x, [str(k) for k in known], f"{where}[{i}]")
        out.append(pair)
    return out
