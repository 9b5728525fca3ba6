"""COLD topological maps and ground truth in the GraphSPN layout (``<data>/cold``).

Files (see the *cold* section of ``../shared/data/README.md``)::

    cold/cold-topomaps/<building>/<seq>/nodes.dat    one place node per line (34 fields)
    cold/cold-topomaps/<building>/<seq>/rooms.dat    "node_id room_id" per line
    cold/cold-groundtruth/<building>/groundtruth/<map>/{labels.json,map.png,map.yaml}

Any building folder of this layout works (Stockholm and Saarbrücken ship; :func:`list_buildings`
finds the others); the sequence -> map naming is read from the folders (:func:`groundtruth_key`).
    cold/categories/{full,simple,binary,six_stockholm,seven_stockholm,ten_stockholm}.yaml

Coordinate frames (verified on the real data, see ``tests/test_datasets_cold.py``):

* **Map frame** -- metres, x to the right, y up.  The node coordinates of ``nodes.dat`` (node x, y; label
  pose x, y; anchor x, y), the room outlines of ``labels.json`` and the ``origin`` of ``map.yaml`` are
  all in this one frame, per ground-truth map (``floorN`` for Stockholm, ``seqN`` for Saarbrücken).
* **Image frame** -- ``map.png`` pixels ``(row, col)``, ROS map_server convention: ``origin`` is the
  world position of the *lower-left* pixel, so ``col = (x - origin_x) / resolution`` and
  ``row = (H - 1) - (y - origin_y) / resolution`` (image row 0 is the top = the largest y).
  Pixel values follow map_server with ``negate: 0``: occupancy ``p = (255 - v) / 255``; free when
  ``p < free_thresh`` (254 in these maps), occupied when ``p > occupied_thresh`` (0), unknown otherwise (205).

Room ids are ``<floor>-<category code>-<n>`` (``4-CR-1``, ``6-DW-3``, ``0-EV-1``); doorways are rooms of
their own (category ``DW``).  ``0-UN-0`` collects nodes without a room.

Modules: :mod:`~.layout` (buildings, sequences, map naming, room ids), :mod:`~.topomap`,
:mod:`~.groundtruth`, :mod:`~.categories`; everything is importable from ``semgraph.datasets.cold``.
"""

from __future__ import annotations

from semgraph.datasets.cold.categories import ColdCategories, load_categories
from semgraph.datasets.cold.groundtruth import ColdGroundTruth, ColdRoom, assemble_outline, load_groundtruth
from semgraph.datasets.cold.layout import (
    BUILDINGS,
    CODE_NAMES,
    RoomId,
    _building,  # noqa: F401 - building-name resolution, used by the protocol and the CLI
    groundtruth_key,
    list_buildings,
    list_groundtruth,
    list_sequences,
    parse_room_id,
    sequence_dir,
)
from semgraph.datasets.cold.topomap import ColdNode, ColdTopoMap, load_topo_map_yaml, load_topomap

__all__ = [
    "BUILDINGS",
    "CODE_NAMES",
    "ColdCategories",
    "ColdGroundTruth",
    "ColdNode",
    "ColdRoom",
    "ColdTopoMap",
    "RoomId",
    "assemble_outline",
    "groundtruth_key",
    "list_buildings",
    "list_groundtruth",
    "list_sequences",
    "load_categories",
    "load_groundtruth",
    "load_topo_map_yaml",
    "load_topomap",
    "parse_room_id",
    "sequence_dir",
]
