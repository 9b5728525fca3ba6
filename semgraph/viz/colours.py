"""Colours and text size shared by the figures: one stable colour per category, distinct room colours.

Colours are RGB triples in [0, 1].  A category of the bundled ontologies always has the same colour,
whatever other categories a figure shows:

>>> category_colours(["hallway", "single_office"])
{'hallway': (0.58, 0.404, 0.741), 'single_office': (0.122, 0.467, 0.706)}
>>> category_colours(["Single Office"])["Single Office"] == category_colours(["single_office"])["single_office"]
True
>>> len(set(room_colours(["r1", "r2", "r3"]).values()))
3
"""

from __future__ import annotations

import colorsys
import zlib
from collections.abc import Iterable, Sequence

from matplotlib import colormaps

from semgraph.viz._checks import _key

__all__ = ["FONT", "OTHER_COLOUR", "category_colours", "room_colours"]

#: tab20 colours (RGB in [0, 1]) reordered so that the first ten are the saturated ones.
_PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.122, 0.467, 0.706), (1.000, 0.498, 0.055), (0.173, 0.627, 0.173), (0.839, 0.153, 0.157),
    (0.580, 0.404, 0.741), (0.549, 0.337, 0.294), (0.890, 0.467, 0.761), (0.498, 0.498, 0.498),
    (0.737, 0.741, 0.133), (0.090, 0.745, 0.812), (0.682, 0.780, 0.910), (1.000, 0.733, 0.471),
    (0.596, 0.875, 0.541), (1.000, 0.596, 0.588), (0.773, 0.690, 0.835), (0.769, 0.612, 0.580),
    (0.969, 0.714, 0.824), (0.780, 0.780, 0.780), (0.859, 0.859, 0.553), (0.620, 0.855, 0.898),
)

#: Fixed palette slots of the categories of the bundled ontologies (``office`` and ``home``), so a
#: category keeps its colour whatever subset of categories a figure shows.
_FIXED_SLOTS: dict[str, int] = {
    "single_office": 0, "double_office": 1, "professors_office": 2, "meeting_room": 3, "hallway": 4,
    "kitchen": 5, "robot_lab": 6, "anteroom": 8, "computer_lab": 9, "conference_hall": 10,
    "bathroom": 11, "office": 12, "living_room": 13, "bedroom": 14, "garage": 15, "utility_closet": 16,
}
_FREE_SLOTS = tuple(i for i in range(len(_PALETTE)) if i not in _FIXED_SLOTS.values())

#: Smallest font size (points) of the figures' text.
FONT = 9

#: Colour of the merged "other categories" slice of a pie.
OTHER_COLOUR = (0.85, 0.85, 0.85)
_OTHER = "other"


def _check_names(names: list) -> None:
    seen: set[str] = set()
    for i, n in enumerate(names):
        if not isinstance(n, str) or not n.strip():
            raise ValueError(f"category_colours: categories[{i}] must be a non-empty string, got {n!r}")
        if n in seen:
            raise ValueError(f"category_colours: category {n!r} is listed twice")
        seen.add(n)


def category_colours(categories: Iterable[str]) -> dict[str, tuple[float, float, float]]:
    """A stable colour (RGB, each in [0, 1]) for every category name.

    The categories of the bundled ontologies have fixed colours (``single_office`` is always blue,
    ``hallway`` purple, ...), matched case-insensitively with spaces/dashes read as underscores.
    Other names get a colour from a CRC-32 hash of the name, so they are stable across calls and
    processes; names that collide inside one call are moved to the next free colour in sorted-name
    order (so they stay distinct up to 20 categories; beyond that colours repeat).

    Raises ValueError for an empty or non-string name, or a duplicated name.
    """
    names = list(categories)
    _check_names(names)
    out: dict[str, tuple[float, float, float]] = {}
    used: set[int] = set()
    for n in names:
        slot = _FIXED_SLOTS.get(_key(n))
        if slot is not None:
            out[n] = _PALETTE[slot]
            used.add(slot)
    rest = sorted(n for n in names if n not in out)
    for n in rest:
        start = zlib.crc32(_key(n).encode()) % len(_FREE_SLOTS)
        # the hashed free slot, then the next free ones, then slots of fixed categories not shown
        candidates = [_FREE_SLOTS[(start + k) % len(_FREE_SLOTS)] for k in range(len(_FREE_SLOTS))]
        candidates += sorted(_FIXED_SLOTS.values())
        slot = next((c for c in candidates if c not in used), _FREE_SLOTS[start])  # > 20 names: reuse
        used.add(slot)
        out[n] = _PALETTE[slot]
    return {n: out[n] for n in names}


def room_colours(rooms: Sequence[str]) -> dict[str, tuple[float, float, float]]:
    """Distinct colours per room (a qualitative palette different from the category colours): ``tab20``
    (dark shades first) for up to 20 rooms, else hues spaced by the golden ratio."""
    if len(rooms) <= 20:
        cm = colormaps["tab20"]
        order = [2 * i for i in range(10)] + [2 * i + 1 for i in range(10)]
        return {r: tuple(cm(order[i])[:3]) for i, r in enumerate(rooms)}
    return {r: colorsys.hsv_to_rgb((0.58 + 0.618033988749895 * i) % 1.0, 0.65, 0.85) for i, r in enumerate(rooms)}
