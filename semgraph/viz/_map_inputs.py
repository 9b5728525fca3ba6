"""Checked inputs of the semantic-map figure (:mod:`semgraph.viz.semantic_map`).

:func:`_check_inputs` turns the arguments of :func:`~semgraph.viz.semantic_map.plot_semantic_map` into a
:class:`_MapInputs` (positions in metres), raising ValueError that names the offending key:

>>> inp = _check_inputs({"r1": {"kitchen": 1.0}}, None, places_xy=None, place_room={"p1": "r1"},
...                     room_polygons={"r1": [(0, 0), (2, 0), (2, 2)]}, ground_truth=None, trajectory=None,
...                     connections=None, placeholders_xy=None)
>>> [round(float(v), 3) for v in inp.pos["r1"]]  # no position given: the polygon's vertex mean
[1.333, 0.667]
>>> _check_inputs({"r1": {"kitchen": 1.0}}, {"r2": (0, 0)}, places_xy=None, place_room=None, room_polygons=None,
...               ground_truth=None, trajectory=None, connections=None, placeholders_xy=None)
Traceback (most recent call last):
ValueError: plot_semantic_map: room_positions: unknown room 'r2' -- did you mean 'r1'? (known: r1)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from semgraph.viz._checks import _did_you_mean, _pairs, _polygon, _resolve_label, _xy

_WHERE = "plot_semantic_map"


@dataclass
class _MapInputs:
    """The checked inputs of one semantic-map drawing (positions in metres)."""

    rooms: list[str]
    beliefs: dict[str, dict[str, float]]
    cats: list[str]
    conns: list[tuple[str, str]]
    place_room: dict[str, str]
    resolver: Any = None
    pos: dict[str, tuple[float, float]] = field(default_factory=dict)
    pxy: dict[str, tuple[float, float]] = field(default_factory=dict)
    polys: dict[str, np.ndarray] = field(default_factory=dict)
    gt: dict[str, str] = field(default_factory=dict)
    traj: np.ndarray | None = None
    phs: dict[str, tuple[float, float]] = field(default_factory=dict)


def _beliefs_of_mapping(cmap: Mapping) -> tuple[list[str], dict[str, dict[str, float]], list[str]]:
    if not cmap:
        raise ValueError(f"{_WHERE}: no rooms given")
    beliefs: dict[str, dict[str, float]] = {}
    cats: list[str] = []
    for r, dist in cmap.items():
        d = dist.as_dict() if hasattr(dist, "as_dict") else dist
        if not isinstance(d, Mapping) or not d:
            raise ValueError(f"{_WHERE}: beliefs[{r!r}] must map categories to probabilities")
        beliefs[str(r)] = {str(c): float(p) for c, p in d.items()}
        cats.extend(c for c in beliefs[str(r)] if c not in cats)
    return [str(r) for r in cmap], beliefs, cats


def _map_data(cmap, connections, place_room) -> _MapInputs:
    """Rooms, beliefs, categories, checked connections and place rooms of a ConceptualMap or of a plain
    ``{room: {category: p}}`` / ``{room: Distribution}`` mapping."""
    if hasattr(cmap, "rooms") and hasattr(cmap, "category") and hasattr(cmap, "categories"):
        rooms = list(cmap.rooms)
        if not rooms:
            raise ValueError(f"{_WHERE}: the conceptual map has no rooms")
        beliefs = {r: cmap.category(r).as_dict() for r in rooms}
        cats = list(cmap.categories)
        conns = [tuple(sorted(c)) for c in cmap.connections] if connections is None else list(connections)
        if place_room is None:
            place_room = {p: pl.room for p, pl in cmap.places.items() if pl.room is not None}
        resolver = getattr(cmap, "resolve_category", None)
    elif isinstance(cmap, Mapping):
        rooms, beliefs, cats = _beliefs_of_mapping(cmap)
        conns = list(connections or [])
        resolver = None
    else:
        raise ValueError(f"{_WHERE}: expected a ConceptualMap or a {{room: {{category: p}}}} mapping, "
                         f"got {type(cmap).__name__}")
    for r, d in beliefs.items():
        vals = np.array(list(d.values()), dtype=float)
        if not np.all(np.isfinite(vals)) or np.any(vals < -1e-9) or not vals.sum() > 0:
            raise ValueError(f"{_WHERE}: category distribution of room {r!r} is not a distribution: {d}")
    checked = _pairs(conns, beliefs, "room", f"{_WHERE}: connections")
    return _MapInputs(rooms, beliefs, cats, checked, dict(place_room or {}), resolver)


def _room_keyed(inp: _MapInputs, values: Mapping | None, arg: str, convert) -> dict:
    """``{room: convert(value, where)}`` of a room-keyed argument; unknown rooms raise."""
    out = {}
    for r, v in (values or {}).items():
        if r not in inp.beliefs:
            raise _did_you_mean("room", r, inp.rooms, f"{_WHERE}: {arg}")
        out[r] = convert(v, f"{_WHERE}: {arg}[{r!r}]")
    return out


def _check_places(inp: _MapInputs, cmap, places_xy) -> None:
    inp.pxy = {str(p): _xy(xy, f"{_WHERE}: places_xy[{p!r}]") for p, xy in (places_xy or {}).items()}
    known_places = set(getattr(cmap, "places", {}) or {}) | set(inp.place_room)
    if hasattr(cmap, "places"):
        for p in inp.pxy:
            if p not in known_places:
                raise _did_you_mean("place", p, known_places, f"{_WHERE}: places_xy")
    for p, r in inp.place_room.items():
        if r is not None and r not in inp.beliefs:
            raise _did_you_mean("room", r, inp.rooms, f"{_WHERE}: place_room[{p!r}]")


def _check_trajectory(trajectory) -> np.ndarray | None:
    if trajectory is None:
        return None
    traj = np.asarray(trajectory, dtype=float)
    if traj.ndim != 2 or traj.shape[1] < 2 or not np.all(np.isfinite(traj[:, :2])):
        raise ValueError(f"{_WHERE}: trajectory must be a (T, 2) array of finite positions in metres, "
                         f"got shape {traj.shape}")
    return traj[:, :2]


def _check_placeholders(cmap, placeholders_xy) -> dict[str, tuple[float, float]]:
    if not placeholders_xy:
        return {}
    known = getattr(cmap, "placeholders", None)
    if known is None or not hasattr(cmap, "placeholder_categories"):
        raise ValueError(f"{_WHERE}: placeholders_xy needs a ConceptualMap (with placeholders), not plain beliefs")
    out = {}
    for h, xy in placeholders_xy.items():
        if h not in known:
            raise _did_you_mean("placeholder", h, known, f"{_WHERE}: placeholders_xy")
        out[str(h)] = _xy(xy, f"{_WHERE}: placeholders_xy[{h!r}]")
    return out


def _fill_positions(inp: _MapInputs) -> None:
    """Rooms without a given position: the mean of their places, else their polygon's vertex mean."""
    for r in inp.rooms:
        if r in inp.pos:
            continue
        mine = [inp.pxy[p] for p, rr in inp.place_room.items() if rr == r and p in inp.pxy]
        if mine:
            inp.pos[r] = tuple(np.mean(np.array(mine), axis=0))  # type: ignore[assignment]
        elif r in inp.polys:
            inp.pos[r] = tuple(inp.polys[r].mean(axis=0))  # type: ignore[assignment]
    missing = [r for r in inp.rooms if r not in inp.pos]
    if missing:
        raise ValueError(f"{_WHERE}: no position for room(s) {', '.join(map(repr, missing))}: give room_positions, "
                         f"places_xy of their places or room_polygons")


def _check_inputs(cmap, room_positions, *, places_xy, place_room, room_polygons, ground_truth, trajectory,
                  connections, placeholders_xy) -> _MapInputs:
    inp = _map_data(cmap, connections, place_room)
    inp.pos = _room_keyed(inp, room_positions, "room_positions", _xy)
    _check_places(inp, cmap, places_xy)
    inp.polys = _room_keyed(inp, room_polygons, "room_polygons", _polygon)
    inp.gt = _room_keyed(inp, ground_truth, "ground_truth",
                         lambda label, where: _resolve_label(str(label), inp.cats, inp.resolver, where))
    inp.traj = _check_trajectory(trajectory)
    inp.phs = _check_placeholders(cmap, placeholders_xy)
    _fill_positions(inp)
    return inp
