"""Placeholders on the frontier of explored space, with associated space and doorway probability.

Pipeline of :func:`refresh_placeholders` (all lengths in metres, areas in m^2):

1. **frontier cells** (:func:`frontier_mask`): free cells with a 4-neighbour that is unknown,
   ignoring unknown specks under ``min_unknown_area`` (cells between laser beams) and frontier
   pieces shorter than ``min_frontier_length``;
2. keep the frontier cells within ``max_distance`` of some place **and visible** from it (the segment
   from the place crosses no occupied cell); each such cell is attributed to its nearest visible
   place (the placeholder's *source place*, its anchor);
3. frontier cells are covered greedily by placeholder candidates at least ``spacing`` apart
   (processing cells nearest to their place first); candidates closer than ``min_place_distance`` to
   a place, or than ``spacing`` to an existing placeholder, are dropped;
4. **associated space** (:func:`associated_space`): the free cells visible from the candidate within
   ``view_radius`` (found by casting ``ceil(2 pi view_radius / resolution)`` rays that stop at
   occupied or unknown cells) that are not yet *assigned to a place*, i.e. farther than
   ``assign_radius`` from every place; its area is ``count * resolution^2``;
5. **doorway probability**: the doorway template of :mod:`semgraph.topology.doorways` applied to a
   360 degree virtual scan from the candidate (unknown cells do not block these rays, so only known
   obstacles can act as door jambs).

Existing placeholders that are no longer next to the frontier (their cell is not within ``spacing``
of a frontier cell) are removed, and the remaining ones get their associated space and doorway
probability recomputed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from semgraph.topology.doorways import DoorwayTemplate, detect_doorway
from semgraph.topology.grid import GridView
from semgraph.topology.places import Poses, TopologicalMap, _pose, to_pose_frame
from semgraph.topology.visibility import segments_clear, virtual_scan


@dataclass(frozen=True)
class PlaceholderParams:
    """Parameters of placeholder generation (metres)."""

    max_distance: float = 3.0
    spacing: float = 1.0
    min_place_distance: float = 0.5
    view_radius: float = 3.0
    assign_radius: float = 1.5
    doorway_beams: int = 360
    min_unknown_area: float = 1.0
    min_frontier_length: float = 0.5
    template: DoorwayTemplate = DoorwayTemplate()  # noqa: RUF009 (frozen, immutable default)


def frontier_mask(view: GridView, min_unknown_area: float = 0.0, min_frontier_length: float = 0.0) -> np.ndarray:
    """``(rows, cols)`` bool: free cells 4-adjacent to an unknown cell.

    Unknown regions (4-connected) smaller than ``min_unknown_area`` m^2 -- the unobserved specks
    between laser beams -- are ignored, and frontier pieces (8-connected) spanning fewer than
    ``min_frontier_length / resolution`` cells are dropped.
    """
    observed = view.free | view.occupied
    rows, cols = np.flatnonzero(observed.any(axis=1)), np.flatnonzero(observed.any(axis=0))
    if len(rows) and rows[0] >= 2 and cols[0] >= 2 and rows[-1] < view.shape[0] - 2 and cols[-1] < view.shape[1] - 2:
        # Everything outside the observed cells' box is unknown and, the box lying strictly inside the
        # grid, one 4-connected ring of unknown cells at least as large as the grid's border.  So the
        # window box + 1 cell holds every free cell and its neighbours, and an unknown region of the
        # window touching the window's edge belongs to that ring: computed in the window, exactly.
        r0, r1, c0, c1 = rows[0] - 1, rows[-1] + 2, cols[0] - 1, cols[-1] + 2
        ring = (view.shape[0] * view.shape[1] - (r1 - r0) * (c1 - c0)) * view.resolution**2
        if ring >= min_unknown_area:
            out = np.zeros(view.shape, dtype=bool)
            out[r0:r1, c0:c1] = _frontier_window(view.free[r0:r1, c0:c1], ~observed[r0:r1, c0:c1], view.resolution,
                                                 min_unknown_area, min_frontier_length, edge_is_big=True)
            return out
    return _frontier_window(view.free, view.unknown, view.resolution, min_unknown_area, min_frontier_length)


def _frontier_window(free: np.ndarray, unk: np.ndarray, resolution: float, min_unknown_area: float,
                     min_frontier_length: float, edge_is_big: bool = False) -> np.ndarray:
    """:func:`frontier_mask` on masks ``free`` / ``unk``; ``edge_is_big``: unknown regions touching the
    edge of the masks continue outside them and count as large."""
    import cv2

    if min_unknown_area > 0 and unk.any():
        n, lab = cv2.connectedComponents(unk.astype(np.uint8), connectivity=4)
        areas = np.bincount(lab.ravel(), minlength=n) * resolution**2
        big = areas >= min_unknown_area
        if edge_is_big:
            big[np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]])] = True
        big[0] = False
        unk = big[lab]
    near = np.zeros_like(unk)
    near[1:, :] |= unk[:-1, :]
    near[:-1, :] |= unk[1:, :]
    near[:, 1:] |= unk[:, :-1]
    near[:, :-1] |= unk[:, 1:]
    front = free & near
    if min_frontier_length > 0 and front.any():
        n, lab = cv2.connectedComponents(front.astype(np.uint8), connectivity=8)
        counts = np.bincount(lab.ravel(), minlength=n)
        keep = counts >= min_frontier_length / resolution
        keep[0] = False
        front = keep[lab]
    return front


def visible_free_cells(view: GridView, xy: np.ndarray, radius: float) -> np.ndarray:
    """``(K, 2)`` unique [row, col] of free cells seen from ``xy`` within ``radius`` (rays stop at
    occupied and unknown cells)."""
    n_beams = max(16, int(np.ceil(2 * np.pi * radius / view.resolution)))
    ang = np.linspace(-np.pi, np.pi, n_beams, endpoint=False)
    ranges = virtual_scan(view, xy, ang, radius, block_unknown=True)
    step = 0.5 * view.resolution
    d = np.arange(0.0, radius + step, step)
    mask = d[None, :] < ranges[:, None]                                   # (B, S) samples before the hit
    pts = np.asarray(xy, dtype=np.float64)[None, None, :] + d[None, :, None] * \
        np.stack([np.cos(ang), np.sin(ang)], axis=1)[:, None, :]
    cells = view.world_to_cell(pts[mask])
    cells = cells[view.in_bounds(cells)]
    cells = cells[view.free[cells[:, 0], cells[:, 1]]]
    if not len(cells):
        return cells.reshape(0, 2)
    cols = view.free.shape[1]
    flat = np.unique(cells[:, 0] * cols + cells[:, 1])  # row-major order, as np.unique(cells, axis=0)
    return np.stack([flat // cols, flat % cols], axis=1)


def associated_space(view: GridView, xy: np.ndarray, place_xy: np.ndarray, view_radius: float = 3.0,
                     assign_radius: float = 1.5) -> float:
    """Area (m^2) of the free cells visible from ``xy`` that are farther than ``assign_radius`` from
    every place in ``place_xy`` ``(N, 2)`` (module docstring, step 4)."""
    cells = visible_free_cells(view, xy, view_radius)
    if len(cells) == 0:
        return 0.0
    centres = view.cell_to_world(cells)
    place_xy = np.asarray(place_xy, dtype=np.float64).reshape(-1, 2)
    if len(place_xy):
        dist, _ = cKDTree(place_xy).query(centres)
        cells = cells[dist > assign_radius]
    return float(len(cells) * view.resolution**2)


def doorway_probability_at(view: GridView, xy: np.ndarray, params: PlaceholderParams = PlaceholderParams()) -> float:
    """Doorway score of a 360 degree virtual scan from world point ``xy`` (unknown does not block)."""
    ang = np.linspace(-np.pi, np.pi, params.doorway_beams, endpoint=False)
    max_r = max(params.view_radius, 2.0 * params.template.clearance)
    ranges = virtual_scan(view, xy, ang, max_r, block_unknown=False)
    return detect_doorway(ranges, ang, params.template, max_range=max_r).probability


def refresh_placeholders(tmap: TopologicalMap, poses: Poses, view: GridView,
                         params: PlaceholderParams = PlaceholderParams()) -> tuple[list[int], list[int]]:
    """Update the placeholders of ``tmap`` against the current grid (module docstring): the set
    (:func:`update_placeholder_set`), then the properties of every placeholder whose inputs changed
    (:func:`stale_placeholders`, :func:`evaluate_placeholder`).

    Returns ``(added_ids, removed_ids)``.
    """
    added, removed = update_placeholder_set(tmap, poses, view, params)
    place_xy = tmap.place_positions(poses)[1]
    for ph_id, xy, digest in stale_placeholders(tmap, poses, view, place_xy, params):
        evaluate_placeholder(tmap, ph_id, xy, view, place_xy, params, digest)
    return added, removed


def update_placeholder_set(tmap: TopologicalMap, poses: Poses, view: GridView,
                           params: PlaceholderParams = PlaceholderParams()) -> tuple[list[int], list[int]]:
    """Steps 1-3 of the module docstring: drop the placeholders no longer on the frontier and add new
    ones (their properties are not computed here: ``inputs`` stays ``None`` until
    :func:`evaluate_placeholder`).  Returns ``(added_ids, removed_ids)``."""
    place_ids, place_xy = tmap.place_positions(poses)
    frontier = np.argwhere(frontier_mask(view, params.min_unknown_area, params.min_frontier_length))
    removed: list[int] = []
    added: list[int] = []
    f_xy = view.cell_to_world(frontier) if len(frontier) else np.zeros((0, 2))
    f_tree = cKDTree(f_xy) if len(f_xy) else None
    # Drop placeholders that are no longer on the frontier.
    for ph in tmap.placeholders():
        xy = tmap.position(ph.id, poses)
        if f_tree is None or f_tree.query(xy)[0] > params.spacing:
            tmap.remove_placeholder(ph.id)
            removed.append(ph.id)
    if len(place_ids) == 0 or len(frontier) == 0:
        return added, removed
    # Frontier cells near places, attributed to the nearest visible place.
    tree = cKDTree(place_xy)
    k = min(4, len(place_ids))
    dist, idx = tree.query(f_xy, k=k, distance_upper_bound=params.max_distance)
    dist = dist.reshape(len(f_xy), k)
    idx = idx.reshape(len(f_xy), k)
    owner = np.full(len(f_xy), -1)
    owner_d = np.full(len(f_xy), np.inf)
    for col in range(k):
        cand = np.isfinite(dist[:, col]) & (owner < 0)
        if not cand.any():
            continue
        rows = np.nonzero(cand)[0]
        clear = segments_clear(view, place_xy[idx[rows, col]], f_xy[rows])
        owner[rows[clear]] = idx[rows[clear], col]
        owner_d[rows[clear]] = dist[rows[clear], col]
    sel = np.nonzero(owner >= 0)[0]
    sel = sel[np.argsort(owner_d[sel], kind="stable")]
    sel = sel[owner_d[sel] >= params.min_place_distance]
    existing = np.array([tmap.position(ph.id, poses) for ph in tmap.placeholders()]).reshape(-1, 2)
    # distance of every candidate cell to the placeholders kept (one array operation), then only the
    # placeholders added in this loop are checked per cell: the same greedy choice, in the same order
    near_existing = np.zeros(len(sel), dtype=bool)
    if len(existing):
        near_existing = np.linalg.norm(f_xy[sel][:, None, :] - existing[None], axis=2).min(axis=1) < params.spacing
    new_xy: list[np.ndarray] = []
    for i, near in zip(sel, near_existing):
        xy = f_xy[i]
        if near or (new_xy and np.min(np.linalg.norm(np.asarray(new_xy) - xy, axis=1)) < params.spacing):
            continue
        src = int(place_ids[owner[i]])
        offset = to_pose_frame(_pose(poses, tmap.place(src).pose_key), xy)
        ph = tmap.add_placeholder(src, offset)
        new_xy.append(xy)
        added.append(ph.id)
    return added, removed


def stale_placeholders(tmap: TopologicalMap, poses: Poses, view: GridView, place_xy: np.ndarray,
                       params: PlaceholderParams = PlaceholderParams()) -> list[tuple[int, np.ndarray, bytes]]:
    """``[(id, xy, digest)]`` of the placeholders whose properties are missing or were computed from
    other inputs than ``view`` / ``place_xy`` ``(N, 2)`` give now (in id order); ``xy`` ``(2,)`` is the
    placeholder's position under ``poses``.  Cheap: one digest of a local window per placeholder."""
    out = []
    for ph in tmap.placeholders():
        xy = tmap.position(ph.id, poses)
        digest = _inputs_digest(view, xy, place_xy, params)
        if ph.inputs != digest:
            out.append((ph.id, xy, digest))
    return out


def evaluate_placeholder(tmap: TopologicalMap, ph_id: int, xy: np.ndarray, view: GridView, place_xy: np.ndarray,
                         params: PlaceholderParams = PlaceholderParams(), digest: bytes | None = None) -> bool:
    """Compute the associated space and doorway probability of placeholder ``ph_id`` at ``xy`` on
    ``view`` (steps 4-5 of the module docstring) and record ``digest`` as its inputs.  Returns False
    (and does nothing) when ``ph_id`` is no longer a placeholder (removed, merged or promoted since)."""
    try:
        ph = tmap.placeholder(ph_id)
    except KeyError:
        return False
    ph.associated_space = associated_space(view, xy, place_xy, params.view_radius, params.assign_radius)
    ph.doorway_probability = doorway_probability_at(view, xy, params)
    ph.inputs = digest if digest is not None else _inputs_digest(view, xy, place_xy, params)
    return True


def _inputs_digest(view: GridView, xy: np.ndarray, place_xy: np.ndarray, params: PlaceholderParams) -> bytes:
    """Digest of everything :func:`associated_space` and :func:`doorway_probability_at` read for a
    placeholder at ``xy``: its exact position, the free / occupied cells within their reach (the view
    radius or the doorway template's, one cell of margin), the grid geometry, the places within
    ``view_radius + assign_radius`` (a farther place cannot be the nearest place of a visible cell
    inside the assign radius) and the parameters."""
    import hashlib

    reach = max(params.view_radius, 2.0 * params.template.clearance) + 2 * view.resolution
    c = view.world_to_cell(np.asarray(xy, dtype=np.float64)[None])[0]
    n = int(np.ceil(reach / view.resolution))
    r0, r1 = max(0, c[0] - n), max(0, min(view.shape[0], c[0] + n + 1))
    c0, c1 = max(0, c[1] - n), max(0, min(view.shape[1], c[1] + n + 1))
    place_xy = np.asarray(place_xy, dtype=np.float64).reshape(-1, 2)
    near = place_xy[np.linalg.norm(place_xy - xy, axis=1) <= params.view_radius + params.assign_radius + view.resolution]
    h = hashlib.blake2b(digest_size=16)
    for part in (np.asarray(xy, dtype=np.float64), np.array([r0, r1, c0, c1, *view.shape]),
                 np.array([view.resolution, *view.origin], dtype=np.float64),
                 np.packbits(view.free[r0:r1, c0:c1]), np.packbits(view.occupied[r0:r1, c0:c1]), near):
        h.update(np.ascontiguousarray(part).tobytes())
    h.update(repr(params).encode())
    return h.digest()
