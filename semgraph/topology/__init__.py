"""Place layer: places, paths, placeholders, doorways and rooms (above :mod:`semgraph.slam`).

Modules (one concept each):

* :mod:`~semgraph.topology.grid` -- :class:`GridView`, free/occupied masks + geometry (from an
  :class:`~semgraph.slam.occupancy_grid.OccupancyGrid` or an image);
* :mod:`~semgraph.topology.visibility` -- vectorised line of sight and virtual scans;
* :mod:`~semgraph.topology.places` -- :class:`Place`, :class:`Placeholder`, :class:`TopologicalMap`
  (networkx), :class:`PlaceTracker` (places every ~1 m, anchored to pose keys);
* :mod:`~semgraph.topology.paths` -- paths between close, mutually visible places;
* :mod:`~semgraph.topology.placeholders` -- frontier placeholders with associated space and doorway score;
* :mod:`~semgraph.topology.doorways` -- template doorway detector on laser scans;
* :mod:`~semgraph.topology.rooms` -- room formation, :class:`RoomTracker` with stable ids and events;
* :mod:`~semgraph.topology.segmentation` -- grid room segmentation (Hwang et al.) and BFS place assignment;
* :mod:`~semgraph.topology.evaluation` -- per-room precision / recall from the overlap matrix.

Names are imported lazily (``from semgraph.topology import RoomTracker``) so that ``import semgraph``
stays fast.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "GridView": "grid",
    "segments_clear": "visibility",
    "virtual_scan": "visibility",
    "Place": "places",
    "Placeholder": "places",
    "TopologicalMap": "places",
    "PlaceTracker": "places",
    "add_visibility_paths": "paths",
    "visible_place_pairs": "paths",
    "PlaceholderParams": "placeholders",
    "refresh_placeholders": "placeholders",
    "update_placeholder_set": "placeholders",
    "stale_placeholders": "placeholders",
    "evaluate_placeholder": "placeholders",
    "frontier_mask": "placeholders",
    "associated_space": "placeholders",
    "DoorwayTemplate": "doorways",
    "DoorwayDetection": "doorways",
    "detect_doorway": "doorways",
    "doorway_probability": "doorways",
    "place_doorway_probabilities": "doorways",
    "Room": "rooms",
    "RoomMap": "rooms",
    "RoomTracker": "rooms",
    "form_rooms": "rooms",
    "door_chains": "rooms",
    "separating_doorways": "rooms",
    "apply_events": "rooms",
    "RoomCreated": "rooms",
    "RoomRemoved": "rooms",
    "RoomsMerged": "rooms",
    "RoomSplit": "rooms",
    "PlacesMoved": "rooms",
    "PlacesRemoved": "rooms",
    "SegmentationParams": "segmentation",
    "Segmentation": "segmentation",
    "segment_rooms": "segmentation",
    "segment_place_rooms": "segmentation",
    "assign_places_to_segments": "segmentation",
    "SegmentationScores": "evaluation",
    "score_segmentation": "evaluation",
    "overlap_matrix": "evaluation",
}


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'semgraph.topology' has no attribute {name!r}")
    return getattr(importlib.import_module(f"semgraph.topology.{module}"), name)


__all__ = sorted(_EXPORTS)  # noqa: PLE0605 (lazy exports, as in semgraph.slam)
