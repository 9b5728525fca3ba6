"""Worlds from real floors: :class:`~semgraph.simulation.world.World` objects built from COLD maps and
annotated floor plans, with rooms' categories, looks and objects.

Frames: everything is in the **map frame** (metres, x right, y up).  The occupancy image follows the
ROS ``map_server`` convention of :class:`semgraph.slam.scan_simulation.OccupancyImage` (row 0 at the
top, ``origin`` = world position of the bottom-left corner).

* :func:`world_from_cold` -- a COLD ground-truth map (``map.png`` occupancy, ``labels.json`` room
  polygons in the same frame; the image is cropped to the mapped area plus a margin).
* :func:`world_from_floorplan` -- an annotated floor plan rasterised by
  :func:`semgraph.simulation.rasterize.rasterize_floorplan`.  Floor-plan coordinates have y pointing
  *down* (image axes); the world flips them: ``(x, y)_map = (x, -y)_plan`` (metres).

Room labels of the data sets map to ontology categories through ``category_map`` (default
:data:`semgraph.ontology.learning.COLD_TO_OFFICE` / ``FLOORPLAN_TO_OFFICE``); unmapped labels (COLD
doorways ``DW``, closets, ...) get category ``None``: such rooms hold no objects and no appearance.
Each categorised room samples its appearance once from the ontology's ``p(appearance | category)``,
and its objects from the ontology's Poisson rates (:mod:`semgraph.simulation.placement`).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from semgraph.datasets import cold
from semgraph.datasets.floorplans import FloorPlan, load_floorplan
from semgraph.ontology.learning import COLD_TO_OFFICE, FLOORPLAN_TO_OFFICE, UnmappedCategoryError, cold_category
from semgraph.simulation.placement import place_objects as _place_objects
from semgraph.simulation.rasterize import rasterize_floorplan
from semgraph.simulation.world import SimulationError, World, WorldRoom, resolve_ontology
from semgraph.simulation.world_model import WorldModel, apply_world_model, load_world_model
from semgraph.slam.scan_simulation import OccupancyImage, occupancy_from_ros_image

__all__ = ["world_from_cold", "world_from_floorplan"]


def _map_category(code: str, onto, category_map: Mapping[str, str] | None, where: str) -> str | None:
    if onto is None or category_map is None:
        return None
    name = category_map.get(code)
    if name is None:
        return None
    try:
        return onto.category_names[onto.category_index(name)]
    except KeyError as exc:  # UnknownNameError is a KeyError
        raise SimulationError(f"{where}: category_map sends {code!r} to {name!r}, which is not a category of "
                              f"ontology {getattr(onto, 'name', '?')!r} ({exc})") from None


def _sample_appearances(rooms: dict[str, WorldRoom], onto, rng: np.random.Generator) -> dict[str, WorldRoom]:
    if onto is None or "appearance" not in onto.property_names:
        return rooms
    values = onto.property_values("appearance")
    table = onto.property_table("appearance")
    out = {}
    for rid in sorted(rooms):
        r = rooms[rid]
        if r.category is not None:
            row = table[onto.category_index(r.category)]
            r = dataclasses.replace(r, appearance=values[int(rng.choice(len(values), p=row / row.sum()))])
        out[rid] = r
    return {rid: out[rid] for rid in rooms}


def _finish(world: World, onto, seed, place_objects: bool, object_kwargs: dict | None) -> World:
    rng = np.random.default_rng(seed)
    world.rooms = _sample_appearances(world.rooms, onto, rng)
    if place_objects and onto is not None:
        world.objects = _place_objects(world, onto, rng, **(object_kwargs or {}))
    return world


# ------------------------------------------------------------------------------------------ COLD
def world_from_cold(
    building: str,
    floor_or_seq: str | int,
    ontology="office",
    *,
    category_map: Mapping[str, str] | None = None,
    seed: int | None = 0,
    place_objects: bool = True,
    object_kwargs: dict | None = None,
    crop_margin: float = 1.0,
    groundtruth=None,
    world_model=None,
) -> World:
    """World of a COLD floor (``floor_or_seq``: ``6`` / ``"floor6"`` / a sequence name).

    ``ontology``: name, path or :class:`Ontology` (``None``: no categories, appearances or objects).
    ``category_map``: COLD code -> ontology category (default ``COLD_TO_OFFICE``).  ``seed`` drives
    appearance sampling and object placement.  ``crop_margin`` metres kept around the mapped area.
    ``groundtruth``: an already loaded :class:`~semgraph.datasets.cold.ColdGroundTruth` (with image).
    ``world_model``: a :class:`~semgraph.simulation.world_model.WorldModel` or the name / path of one
    (e.g. ``"office_world"``): room looks, objects and detector rates come from it instead of the
    ontology (the *independent* world; the ontology then only names the categories).
    """
    gt = groundtruth if groundtruth is not None else cold.load_groundtruth(building, floor_or_seq)
    if gt.map_image.size == 0:
        raise SimulationError(f"COLD ground truth {gt.key!r} was loaded without its map image")
    onto = resolve_ontology(ontology)
    if category_map is None:
        category_map = COLD_TO_OFFICE if onto is not None and getattr(onto, "name", "") == "office" else {}
    img = gt.map_image
    if img.dtype != np.uint8:
        raise SimulationError(f"COLD map {gt.key!r}: expected an 8-bit map image, got {img.dtype}")
    # per-grey-level look-up tables (the float conversion of a 20 Mpx image is slow)
    levels = np.arange(256, dtype=np.uint8)[None, :]
    lut_obstacle = occupancy_from_ros_image(levels, occupied_thresh=gt.occupied_thresh, free_thresh=gt.free_thresh,
                                            negate=gt.negate, unknown_is_occupied=True)[0]
    lut_occupied = occupancy_from_ros_image(levels, occupied_thresh=gt.occupied_thresh, free_thresh=gt.free_thresh,
                                            negate=gt.negate, unknown_is_occupied=False)[0]
    known = lut_occupied[img] | ~lut_obstacle[img]
    rows = np.flatnonzero(known.any(axis=1))
    cols = np.flatnonzero(known.any(axis=0))
    if rows.size == 0:
        raise SimulationError(f"COLD map {gt.key!r} has no known (free or occupied) pixel")
    m = int(np.ceil(crop_margin / gt.resolution))
    r0, r1 = max(rows[0] - m, 0), min(rows[-1] + m + 1, img.shape[0])
    c0, c1 = max(cols[0] - m, 0), min(cols[-1] + m + 1, img.shape[1])
    occ = lut_obstacle[img[r0:r1, c0:c1]]
    h_full = img.shape[0]
    # bottom-left corner of the crop: column c0, bottom row r1 - 1 of the full image
    origin = (gt.origin[0] + c0 * gt.resolution, gt.origin[1] + (h_full - r1) * gt.resolution)
    grid = OccupancyImage(occ, gt.resolution, origin)
    rooms = {}
    if onto is not None and category_map:
        for rid, r in gt.rooms.items():  # every code is mapped or documented as uncategorised
            try:
                cold_category(r.category, f"COLD {gt.building} {gt.key} room {rid} ({gt.path / 'labels.json'})",
                              category_map)
            except UnmappedCategoryError as exc:
                raise SimulationError(str(exc)) from None
    for rid, r in gt.rooms.items():
        cat = _map_category(r.category, onto, category_map, f"COLD {gt.key} room {rid}")
        rooms[rid] = WorldRoom(rid, np.asarray(r.polygon, dtype=float), r.category, cat)
    world = World(f"cold/{gt.building}/{gt.key}", grid, rooms, source=str(gt.path), ontology=onto)
    if world_model is not None:
        model = world_model if isinstance(world_model, WorldModel) else load_world_model(world_model)
        return apply_world_model(world, model, seed, place_objects=place_objects,
                                 min_clearance=float((object_kwargs or {}).get("min_clearance", 0.25)))
    return _finish(world, onto, seed, place_objects, object_kwargs)


# ------------------------------------------------------------------------------------------ floor plans
def world_from_floorplan(
    plan,
    ontology="office",
    *,
    resolution: float = 0.05,
    wall_thickness: float = 0.1,
    door_width: float = 0.9,
    category_map: Mapping[str, str] | None = None,
    seed: int | None = 0,
    place_objects: bool = True,
    object_kwargs: dict | None = None,
) -> World:
    """World of an annotated floor plan (a :class:`~semgraph.datasets.floorplans.FloorPlan` or the path
    of its XML).  Spaces become rooms (degenerate ones are dropped); see
    :func:`~semgraph.simulation.rasterize.rasterize_floorplan` for walls and doors."""
    if not isinstance(plan, FloorPlan):
        plan = load_floorplan(Path(plan))
    onto = resolve_ontology(ontology)
    if category_map is None:
        category_map = FLOORPLAN_TO_OFFICE if onto is not None and getattr(onto, "name", "") == "office" else {}
    raster = rasterize_floorplan(plan, resolution=resolution, wall_thickness=wall_thickness, door_width=door_width)
    rooms = {}
    for sid, poly in raster.polygons.items():
        label = plan.spaces[sid].label
        cat = _map_category(label.upper(), onto, {k.upper(): v for k, v in category_map.items()}, f"{plan.path} space {sid}")
        rooms[sid] = WorldRoom(sid, poly, label, cat)
    if raster.missing_doors:
        warnings.warn(f"{plan.path}: {len(raster.missing_doors)} portal(s) could not be carved (spaces do not touch): "
                      f"{raster.missing_doors[:3]}", stacklevel=2)
    world = World(f"floorplan/{plan.path.stem}", raster.grid, rooms, doors=tuple(raster.doors), source=str(plan.path),
                  ontology=onto)
    return _finish(world, onto, seed, place_objects, object_kwargs)
