"""Fig. 6 and Fig. 7 of a mapper's result, as PNG files (used by ``semgraph demo``, ``run`` and ``eval``)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from semgraph.viz.belief_evolution import plot_belief_evolution
from semgraph.viz.semantic_map import plot_semantic_map


def write_mapper_figures(mapper, truth: Mapping[str, str], out: Path, *, evolution_rooms: int = 6) -> list[Path]:
    """Write ``semantic_map.png`` (Fig. 6: the occupancy grid, places coloured by room, category pies)
    and ``belief_evolution.png`` (Fig. 7, for the ``evolution_rooms`` largest rooms) of a
    :class:`~semgraph.mapper.SemanticMapper` into the folder ``out``; ``truth``: ``{room: true
    category}`` (may be empty).  Returns the two paths."""
    cmap = mapper.cmap
    places_xy = mapper.place_positions()
    place_room = {p: pl.room for p, pl in cmap.places.items() if pl.room is not None and p in places_xy}
    room_xy = mapper.room_positions()
    rooms = [r for r in cmap.rooms if r in room_xy]
    map_png, evolution_png = Path(out) / "semantic_map.png", Path(out) / "belief_evolution.png"
    plot_semantic_map(cmap, {r: room_xy[r] for r in rooms}, places_xy=places_xy, place_room=place_room,
                      background=mapper.grid, ground_truth={r: c for r, c in truth.items() if r in rooms},
                      path=map_png)
    by_size = sorted(rooms, key=lambda r: -len(cmap.rooms[r].places))[:evolution_rooms]
    plot_belief_evolution(cmap.history, ground_truth={r: truth[r] for r in by_size if r in truth},
                          rooms=by_size, path=evolution_png)
    return [map_png, evolution_png]
