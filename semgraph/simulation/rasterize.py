"""Rasterisation of an annotated floor plan into an occupancy image with walls and doors.

* Coordinates: the plan's metres with y flipped (``(x, y)_map = (x, -y)_plan``) so that the image
  follows the ROS convention of :class:`~semgraph.slam.scan_simulation.OccupancyImage`.
* Every non-degenerate space polygon is filled with its label (larger spaces first, so a small space
  overlapping a big one keeps its own pixels); pixels outside every space are obstacles.
* Walls: the pixels on both sides of every boundary between two different labels (or a label and the
  outside), i.e. about two pixels, thickened to ``wall_thickness``.
* Doors: a portal of the plan is a point (or short segment) on the boundary shared by its two spaces.
  The door is centred at the shared-boundary pixel near the portal where a ``door_width`` door fits
  best, and the wall pixels of the two spaces within ``door_width / 2`` of it are cleared.  Between
  two open spaces (corridors ``C`` / connective spaces ``E``) the whole shared boundary is cleared.
  Portals whose spaces share no boundary are reported in :attr:`FloorplanRaster.missing_doors`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from semgraph.simulation.world import Door, SimulationError
from semgraph.slam.scan_simulation import OccupancyImage

__all__ = ["OPEN_KINDS", "FloorplanRaster", "rasterize_floorplan"]

#: Space kinds joined by an open boundary (no door leaf): corridors (C) and connective spaces (E).
OPEN_KINDS = ("C", "E")


@dataclass
class FloorplanRaster:
    """``grid``: the occupancy image; ``labels`` ``(H, W)`` int space index (-1 outside, index into
    ``space_ids``); ``polygons`` space id -> ``(N, 2)`` map-frame polygon; ``doors`` the carved doors;
    ``missing_doors`` ``(a, b)`` pairs whose portal could not be carved."""

    grid: OccupancyImage
    labels: np.ndarray
    space_ids: list[str]
    polygons: dict[str, np.ndarray]
    doors: list = field(default_factory=list)
    missing_doors: list[tuple[str, str]] = field(default_factory=list)


def rasterize_floorplan(plan, *, resolution: float = 0.05, wall_thickness: float = 0.1, door_width: float = 0.9,
                        margin: float = 1.0) -> FloorplanRaster:
    """Rasterise ``plan`` (:class:`~semgraph.datasets.floorplans.FloorPlan`); all lengths in metres."""
    import cv2

    if not (resolution > 0 and np.isfinite(resolution)):
        raise SimulationError(f"resolution must be a positive number of metres, got {resolution!r}")
    if not wall_thickness >= resolution:
        raise SimulationError(f"wall_thickness must be >= resolution ({resolution} m), got {wall_thickness!r}")
    if not door_width > 2 * resolution:
        raise SimulationError(f"door_width must exceed two pixels ({2 * resolution} m), got {door_width!r}")
    polys = {sid: np.asarray(s.polygon, dtype=float) * [1.0, -1.0] for sid, s in plan.spaces.items() if not s.degenerate}
    if not polys:
        raise SimulationError(f"{plan.path}: no non-degenerate space to rasterise")
    allp = np.vstack(list(polys.values()))
    lo = allp.min(axis=0) - margin
    hi = allp.max(axis=0) + margin
    w = int(np.ceil((hi[0] - lo[0]) / resolution))
    h = int(np.ceil((hi[1] - lo[1]) / resolution))
    if w * h > 60_000_000:
        raise SimulationError(f"{plan.path}: raster of {w}x{h} px is too large; use a coarser resolution")
    grid0 = OccupancyImage(np.zeros((h, w), dtype=bool), resolution, (float(lo[0]), float(lo[1])))
    ids = sorted(polys, key=lambda s: -_area(polys[s]))
    labels = np.full((h, w), -1, dtype=np.int32)
    for k, sid in enumerate(ids):
        cr = grid0.world_to_pixel(polys[sid]) - 0.5
        cv2.fillPoly(labels, [np.round(cr * 16).astype(np.int32)], k, lineType=cv2.LINE_8, shift=4)
    wall = np.zeros((h, w), dtype=bool)
    wall[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    wall[:, :-1] |= labels[:, 1:] != labels[:, :-1]
    wall[1:, :] |= labels[1:, :] != labels[:-1, :]
    wall[:-1, :] |= labels[1:, :] != labels[:-1, :]
    extra = round(wall_thickness / resolution) - 2
    if extra > 0:
        k = 2 * ((extra + 1) // 2) + 1
        wall = cv2.dilate(wall.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
    occupied = wall | (labels < 0)
    near_px = max(round(wall_thickness / resolution), 2) + 1
    kernel = np.ones((2 * near_px + 1, 2 * near_px + 1), np.uint8)
    index = {sid: k for k, sid in enumerate(ids)}
    doors, missing = [], []
    half = door_width / 2.0
    for p in plan.portals:
        if p.a not in index or p.b not in index:
            missing.append((p.a, p.b))
            continue
        ka, kb = index[p.a], index[p.b]
        # window: the union of the two spaces' bounding boxes
        pa, pb = polys[p.a], polys[p.b]
        blo = np.minimum(pa.min(0), pb.min(0)) - 2 * near_px * resolution
        bhi = np.maximum(pa.max(0), pb.max(0)) + 2 * near_px * resolution
        c_lo, r_hi = np.floor(grid0.world_to_pixel(np.array([blo[0], blo[1]]))).astype(int)
        c_hi, r_lo = np.ceil(grid0.world_to_pixel(np.array([bhi[0], bhi[1]]))).astype(int)
        c_lo, r_lo = max(c_lo, 0), max(r_lo, 0)
        c_hi, r_hi = min(c_hi + 1, w), min(r_hi + 1, h)
        sub = labels[r_lo:r_hi, c_lo:c_hi]
        near_a = cv2.dilate((sub == ka).astype(np.uint8), kernel).astype(bool)
        near_b = cv2.dilate((sub == kb).astype(np.uint8), kernel).astype(bool)
        shared = occupied[r_lo:r_hi, c_lo:c_hi] & near_a & near_b & ((sub == ka) | (sub == kb))
        rr, cc = np.nonzero(shared)
        if rr.size == 0:
            missing.append((p.a, p.b))
            continue
        pts = grid0.pixel_to_world(np.stack([cc + c_lo + 0.5, rr + r_lo + 0.5], axis=1))
        if p.segment is not None:
            target = np.asarray(p.segment, dtype=float).reshape(-1, 2).mean(axis=0) * [1.0, -1.0]
        else:
            target = pts.mean(axis=0)
        open_plan = plan.spaces[p.a].kind in OPEN_KINDS and plan.spaces[p.b].kind in OPEN_KINDS
        if open_plan:
            # corridor / connective space to corridor: the boundary is virtual, open all of it
            centre = pts[int(np.argmin(np.linalg.norm(pts - target, axis=1)))]
            sel = np.ones(len(pts), dtype=bool)
        else:
            # door centre: near the portal, where the door fits best on the shared boundary
            d_t = np.linalg.norm(pts - target, axis=1)
            cand = np.flatnonzero(d_t <= max(door_width, d_t.min() + resolution))
            pair = np.linalg.norm(pts[cand, None, :] - pts[None, :, :], axis=2) <= half
            fit = pair.sum(axis=1)
            best = cand[np.lexsort((d_t[cand], -fit))[0]]
            centre = pts[best]
            sel = np.linalg.norm(pts - centre, axis=1) <= half
        occupied[rr[sel] + r_lo, cc[sel] + c_lo] = False
        doors.append(Door(p.a, p.b, centre))
    grid = OccupancyImage(occupied, resolution, (float(lo[0]), float(lo[1])))
    return FloorplanRaster(grid, labels, ids, {sid: polys[sid] for sid in plan.spaces if sid in polys}, doors, missing)


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
