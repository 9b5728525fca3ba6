"""Laser training samples from the annotated floor plans (``<data>/floorplans``): more buildings for the
shape / size models than COLD's two.

SIMULATION: the floor plans' room outlines and doors are real (generativeCMLgraphs annotations, see
:mod:`semgraph.datasets.floorplans`); the occupancy map is *drawn* from them by the simulator's
rasteriser (:func:`semgraph.simulation.rasterize.rasterize_floorplan`: walls between spaces, doors at the
portals, open boundaries between corridors) and the scans are ray-cast in it with the same simulator and
noise as :func:`semgraph.datasets.cold_laser.cold_laser_samples`.  The drawn maps have no furniture: they
add buildings, room proportions and scales that COLD lacks, not clutter.

Frame: the rasteriser's map frame (the plan's metres with y flipped); ``xy`` of the samples are in it.

Labels: each scan gets the shape / size class of its space's outline under the ``classes`` given (the
classes selected on the training building's maps), so the floor-plan rows train the same targets as the
COLD rows; spaces whose outline is degenerate are skipped.

>>> import numpy as np
>>> from semgraph.datasets.floorplans import FloorPlan, Portal, Space
>>> from semgraph.ontology.geometry_classes import PAPER_CLASSES
>>> sq = lambda x0, y0, w, h: np.array([[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h]], float)
>>> room = Space("1", "R", "OFFICE", np.array([2.0, 2.0]), sq(0, 0, 4, 4), (0, 0, 4, 4))
>>> hall = Space("2", "C", "CORRIDOR", np.array([6.0, 4.0]), sq(4, 0, 4, 8), (4, 0, 8, 8))
>>> plan = FloorPlan(None, "demo", "demo", "OFFICE", 0.05, {"1": room, "2": hall},
...                  [Portal("1", "2", np.array([[4.0, 2.0], [4.0, 2.0]]))])
>>> s = floorplan_laser_samples([plan], PAPER_CLASSES, places_per_space=2, rng=0)
>>> sorted({(str(r), str(a), str(b)) for r, a, b in zip(s.room, s.shape, s.size)})
[('demo/1', 'square', 'medium'), ('demo/2', 'rectangular', 'large')]
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from semgraph.datasets import DatasetFormatError
from semgraph.datasets.cold_laser import LaserPlaceSamples
from semgraph.datasets.floorplans import FloorPlan
from semgraph.simulation.rasterize import FloorplanRaster, rasterize_floorplan
from semgraph.simulation.world import SimulationError
from semgraph.slam.scan_simulation import ScanSimulator, beam_angles

__all__ = ["FLOORPLAN_SCAN_DEFAULTS", "MIN_RETURN_FRACTION", "floorplan_laser_samples", "floorplan_place_positions"]

#: drawing and sampling defaults (metres): cell size, wall thickness, door opening, place spacing, the
#: clearance of a place from the nearest wall, and the most places kept per space
FLOORPLAN_SCAN_DEFAULTS = {"resolution": 0.05, "wall_thickness": 0.1, "door_width": 0.9, "spacing": 1.0,
                           "wall_clearance": 0.4, "places_per_space": 4}

#: scans in which fewer beams than this share return within the range limit (a place in the middle of a hall
#: wider than twice the range) are left out: a laser model never gets such a scan from a COLD map
MIN_RETURN_FRACTION = 0.1


def floorplan_place_positions(raster: FloorplanRaster, *, spacing: float = 1.0, wall_clearance: float = 0.4,
                              places_per_space: int | None = 4, rng: np.random.Generator | int | None = 0
                              ) -> list[tuple[str, np.ndarray]]:
    """Place positions per space of a rasterised plan: ``[(space id, (k, 2) map-frame metres), ...]`` -- the
    points of a ``spacing`` lattice (random offset) inside the space's outline that are at least
    ``wall_clearance`` metres from every obstacle of the raster's grid, at most ``places_per_space`` of them
    (chosen at random; None or 0 keeps all).  Spaces with no such point (closets) are left out."""
    import cv2

    gen = np.random.default_rng(rng)
    grid = raster.grid
    clear = cv2.distanceTransform((~grid.occupied).astype(np.uint8), cv2.DIST_L2, 5) * grid.resolution
    out = []
    for sid, poly in raster.polygons.items():
        x0, y0 = poly.min(axis=0)
        x1, y1 = poly.max(axis=0)
        off = gen.uniform(0.0, spacing, 2)
        xs, ys = np.arange(x0 + off[0], x1, spacing), np.arange(y0 + off[1], y1, spacing)
        if not len(xs) or not len(ys):
            continue
        cand = np.array(np.meshgrid(xs, ys)).reshape(2, -1).T
        cand = cand[_polygon_path(poly).contains_points(cand)]
        if not len(cand):
            continue
        px = np.floor(grid.world_to_pixel(cand)).astype(int)
        inside = (px[:, 0] >= 0) & (px[:, 0] < grid.shape[1]) & (px[:, 1] >= 0) & (px[:, 1] < grid.shape[0])
        cand, px = cand[inside], px[inside]
        cand = cand[clear[px[:, 1], px[:, 0]] >= wall_clearance]
        if not len(cand):
            continue
        if places_per_space and len(cand) > places_per_space:
            cand = cand[np.sort(gen.choice(len(cand), size=int(places_per_space), replace=False))]
        out.append((sid, cand))
    return out


def _polygon_path(polygon: np.ndarray):
    from matplotlib.path import Path

    return Path(np.asarray(polygon, float))


def floorplan_laser_samples(
    plans: Sequence[FloorPlan],
    classes: Mapping[str, object] | Callable[[np.ndarray], Mapping[str, str]],
    *,
    n_beams: int = 360,
    max_range: float = 10.0,
    noise_std: float = 0.01,
    noise_prop: float = 0.005,
    dropout: float = 0.0,
    resolution: float = FLOORPLAN_SCAN_DEFAULTS["resolution"],
    wall_thickness: float = FLOORPLAN_SCAN_DEFAULTS["wall_thickness"],
    door_width: float = FLOORPLAN_SCAN_DEFAULTS["door_width"],
    spacing: float = FLOORPLAN_SCAN_DEFAULTS["spacing"],
    wall_clearance: float = FLOORPLAN_SCAN_DEFAULTS["wall_clearance"],
    places_per_space: int | None = FLOORPLAN_SCAN_DEFAULTS["places_per_space"],
    rng: np.random.Generator | int | None = 0,
) -> LaserPlaceSamples:
    """Ray-cast 360 degree scans (random headings) at the place positions of every space of ``plans`` in the
    maps drawn from them (:func:`~semgraph.simulation.rasterize.rasterize_floorplan`,
    :func:`floorplan_place_positions`).

    ``classes``: ``{"shape": GeometryClasses, "size": GeometryClasses}`` (labelled with
    :func:`semgraph.ontology.geometry_classes.outline_labels`) or a function ``polygon -> {"shape": ..,
    "size": ..}``.  Rows: ``room`` = ``"<plan id>/<space id>"``, ``floor`` = ``sequence`` = the plan id,
    ``category`` = the space's label (``OFFICE``, ...), ``doorway`` False (the plans mark doors as points).
    Rows whose outline gets no label are dropped, and scans with fewer returns than
    :data:`MIN_RETURN_FRACTION` of the beams.
    """
    from semgraph.ontology.geometry_classes import outline_labels

    label = classes if callable(classes) else (lambda poly: outline_labels(classes, poly))
    gen = np.random.default_rng(rng)
    angles = beam_angles(n_beams)
    cols: dict[str, list] = {k: [] for k in ("ranges", "xy", "heading", "shape", "size", "category", "room",
                                              "floor", "node")}
    for plan in plans:
        try:
            raster = rasterize_floorplan(plan, resolution=resolution, wall_thickness=wall_thickness,
                                         door_width=door_width)
        except SimulationError as exc:
            raise DatasetFormatError(f"floor plan {plan.id}: {exc}", plan.path) from None
        sim = ScanSimulator(raster.grid, max_range=max_range, noise_std=noise_std, noise_prop=noise_prop,
                            dropout=dropout)
        for sid, xy in floorplan_place_positions(raster, spacing=spacing, wall_clearance=wall_clearance,
                                                 places_per_space=places_per_space, rng=gen):
            space = plan.spaces[sid]
            lab = label(space.polygon)
            if not lab.get("shape") or not lab.get("size"):
                continue
            heading = gen.uniform(-np.pi, np.pi, size=len(xy))
            scans = sim.scan(np.column_stack([xy, heading]), angles, rng=gen)
            keep = (~scans.no_return).mean(axis=1) >= MIN_RETURN_FRACTION
            if not keep.any():
                continue
            xy, heading = xy[keep], heading[keep]
            cols["ranges"].append(scans.ranges[keep])
            cols["xy"].append(xy)
            cols["heading"].append(heading)
            for _ in range(len(xy)):
                cols["shape"].append(lab["shape"])
                cols["size"].append(lab["size"])
                cols["category"].append(space.label)
                cols["room"].append(f"{plan.id}/{sid}")
                cols["floor"].append(plan.id)
                cols["node"].append(len(cols["node"]))
    if not cols["node"]:
        raise DatasetFormatError("floorplan_laser_samples: no usable place in the floor plans given")
    n = len(cols["node"])
    return LaserPlaceSamples(
        ranges=np.concatenate(cols["ranges"]), angles=angles, max_range=float(max_range),
        xy=np.concatenate(cols["xy"]), heading=np.concatenate(cols["heading"]),
        shape=np.array(cols["shape"]), size=np.array(cols["size"]), doorway=np.zeros(n, bool),
        category=np.array(cols["category"]), room=np.array(cols["room"]), floor=np.array(cols["floor"]),
        sequence=np.array(cols["floor"]), node=np.array(cols["node"]))
