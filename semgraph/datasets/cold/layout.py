"""Building folders, sequences and the sequence -> ground-truth map naming of the COLD layout; room ids.

Part of :mod:`semgraph.datasets.cold` (frames and file layout in its docstring).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from semgraph.config import DataNotFoundError, require_data

if TYPE_CHECKING:  # pragma: no cover
    pass


#: The building folders of the shared data (Freiburg is held out).  Any other folder of the COLD
#: layout under the data root works too (:func:`list_buildings`).
BUILDINGS = ("Stockholm", "Saarbrucken")


#: Human-readable names of the COLD place / room category codes (from the comments of ``full.yaml``
#: and the COLD documentation).
CODE_NAMES: dict[str, str] = {
    "OC": "occluded",
    "DW": "doorway",
    "CR": "corridor",
    "AT": "anteroom",
    "ST": "stairs",
    "EV": "elevator",
    "1PO": "one-person office",
    "2PO": "two-person office",
    "PRO": "professor's office",
    "MPO": "multi-person office",
    "LO": "large office",
    "OF": "office",
    "LAB": "lab",
    "RL": "robot lab",
    "LR": "living room",
    "TR": "terminal room",
    "BA": "bathroom",
    "KT": "kitchen",
    "MR": "meeting room",
    "LMR": "large meeting room",
    "CF": "conference room",
    "UT": "utility room",
    "WS": "workshop",
    "PT": "printer room",
    "PA": "printer area",
    "UN": "unknown",
}


def _fold(name: str) -> str:
    """Case- and accent-folded building name (``"Saarbrücken"`` / ``"saarbruecken"`` -> ``"saarbrucken"``)."""
    import unicodedata

    key = str(name).strip().lower().replace("ue", "u").replace("oe", "o").replace("ae", "a")
    key = unicodedata.normalize("NFKD", key)
    return "".join(c for c in key if not unicodedata.combining(c))


def list_buildings() -> list[str]:
    """Building folders of the COLD layout under the data root: every folder of ``cold/cold-topomaps``
    holding at least one ``<sequence>/nodes.dat``, or of ``cold/cold-groundtruth`` holding a
    ``groundtruth`` folder (sorted).  Empty when the data is absent."""
    from semgraph.config import data_root

    root = data_root()
    if root is None:
        return []
    out = set()
    topo, gt = root / "cold" / "cold-topomaps", root / "cold" / "cold-groundtruth"
    if topo.is_dir():
        out |= {p.name for p in topo.iterdir() if p.is_dir() and any((q / "nodes.dat").is_file() for q in p.iterdir() if q.is_dir())}
    if gt.is_dir():
        out |= {p.name for p in gt.iterdir() if (p / "groundtruth").is_dir()}
    return sorted(out)


def _building(name: str) -> str:
    """The folder name of a COLD building, matched case- and accent-insensitively against the folders
    found under the data root (:func:`list_buildings`; the two shipped names when the data is absent)."""
    found = list_buildings() or list(BUILDINGS)
    key = _fold(name)
    for b in found:
        if _fold(b) == key:
            return b
    raise ValueError(f"unknown COLD building {name!r}; found under the data root: {', '.join(found)}")


def list_sequences(building: str) -> list[str]:
    """Sorted names of the topological-map sequences of ``building`` (any folder of the COLD layout).

    >>> list_sequences("Stockholm")[:2]    # doctest: +SKIP
    ['floor4_cloudy_a1', 'floor4_cloudy_a2']
    """
    root = require_data("cold", "cold-topomaps", _building(building))
    return sorted(p.name for p in root.iterdir() if p.is_dir() and (p / "nodes.dat").is_file())


def sequence_dir(building: str, sequence: str) -> Path:
    """Folder ``cold/cold-topomaps/<building>/<sequence>`` (raises :class:`DataNotFoundError` if absent)."""
    return require_data("cold", "cold-topomaps", _building(building), str(sequence))


def _maps_or_none(building: str) -> list[str] | None:
    try:
        return list_groundtruth(building)
    except DataNotFoundError:
        return None


def groundtruth_key(building: str, floor_or_seq: str | int) -> str:
    """Name of the ground-truth map of a floor, map number or sequence name, found from the data.

    The map of a sequence is the ground-truth folder whose name is the sequence name or its prefix up to
    an underscore (``floor6_base_cloudy_a1`` -> ``floor6``, ``seq3_sunny2`` -> ``seq3``, ``lab_part1_run2``
    -> ``lab_part1`` when that folder exists); a bare number ``n`` (or ``"4"``, ``"floor4"``) names the
    map whose name ends in that number.  Without the data on disk the shipped buildings' conventions
    (``floorN`` for Stockholm, ``seqN`` for Saarbrücken) are used.
    """
    b = _building(building)
    s = str(floor_or_seq).strip()
    maps = _maps_or_none(b)
    if maps is None:  # no data: the two shipped buildings' naming
        prefix = "floor" if b == "Stockholm" else "seq"
        maps = [f"{prefix}{i}" for i in range(1, 10)]
    if s in maps:
        return s
    parts = s.split("_")
    for k in range(len(parts) - 1, 0, -1):
        head = "_".join(parts[:k])
        if head in maps:
            return head
    m = re.fullmatch(r"[A-Za-z]*(\d+)(?:_.*)?", s)
    if m:
        hits = [g for g in maps if re.fullmatch(rf"[A-Za-z_]*0*{int(m.group(1))}", g)]
        if len(hits) == 1:
            return hits[0]
    raise ValueError(f"cannot tell the {b} ground-truth map from {floor_or_seq!r}; maps: {', '.join(maps)}")


def list_groundtruth(building: str) -> list[str]:
    """Sorted ground-truth map names of ``building`` (``floor4`` ... / ``seq1`` ...)."""
    root = require_data("cold", "cold-groundtruth", _building(building), "groundtruth")
    return sorted(p.name for p in root.iterdir() if (p / "labels.json").is_file())


@dataclass(frozen=True)
class RoomId:
    """A parsed COLD room id ``<floor>-<category>-<index>``, e.g. ``4-CR-1`` -> floor 4, category ``CR``, index 1."""

    floor: int
    category: str
    index: int

    def __str__(self) -> str:
        return f"{self.floor}-{self.category}-{self.index}"


_ROOM_RE = re.compile(r"(\d+)-([A-Z0-9]+)-(\d+)")


def parse_room_id(room_id: str) -> RoomId:
    """Parse ``"4-CR-1"`` into :class:`RoomId` ``(floor=4, category="CR", index=1)``; :class:`ValueError` if malformed."""
    m = _ROOM_RE.fullmatch(str(room_id).strip())
    if not m:
        raise ValueError(f"malformed COLD room id {room_id!r} (expected <floor>-<CODE>-<n>, e.g. 4-CR-1)")
    return RoomId(int(m.group(1)), m.group(2), int(m.group(3)))
