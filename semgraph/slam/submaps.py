"""Occupancy grid composed from per-keyframe-block local grids (submaps), so a loop closure moves the
map without re-ray-casting every scan.

Each :class:`Submap` holds ``keyframes_per_submap`` consecutive keyframe scans ray-cast (by
:func:`~semgraph.slam.scan_update.integrate_scan`, clamped log-odds) into a small world-axis-aligned
grid on the lattice of the global grid, at the poses the keyframes had when they were integrated.  The
global grid is ``clamp(sum over submaps of the submap's log-odds placed at its anchor's current pose)``:

* the *anchor* is the submap's first keyframe; a submap whose anchor moved since integration is
  placed by the rigid transform ``T = anchor_now (+) anchor_then^-1`` (nearest-neighbour resampling,
  ``cv2.warpAffine``); one that did not move (within the tolerance) is added cell for cell;
* a submap whose keyframes moved *relative to its anchor* by more than the tolerance (the closure
  bent the path inside it) is re-ray-cast from its own scans at the current poses;
* the tolerance is half a cell of translation and ``angle_tolerance`` radians, the same rule by
  which a single grid would be rebuilt.

A cell is unknown (log-odds exactly 0) when no placed submap observed it; an observed cell whose sum
is exactly 0 gets a tiny positive value, as in :mod:`~semgraph.slam.scan_update`.  Evidence from
different submaps is summed before clamping (order-independent), evidence within a submap is clamped
scan by scan.

Cost: adding a keyframe ray-casts one scan into a grid of a few ten thousand cells; :meth:`SubmapGrid.compose`
re-places only submaps whose placement changed (subtracting their previous contribution from the
running sum), so between closures it costs one placement plus one pass over the global array, and
after a closure one placement per moved submap (plus ``keyframes_per_submap`` ray casts per bent one).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from semgraph.slam.occupancy_grid import OccupancyGrid
from semgraph.slam.scan_update import _OBSERVED_ZERO, InverseSensorModel, integrate_scan


def _between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Poses ``b`` ``(n, 3)`` in the frames of the poses ``a`` (``(3,)`` or ``(n, 3)``): SE(2) ``a^-1 (+) b``."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[:, 0] - a[..., 0], b[:, 1] - a[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, _wrap(b[:, 2] - a[..., 2])], axis=1)


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _moved_by(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation (m) and absolute turn (rad) between poses ``a`` and ``b`` (row-wise, ``(n, 3)``)."""
    return np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1]), np.abs(_wrap(a[..., 2] - b[..., 2]))


@dataclass
class _Scan:
    key: int
    ranges: np.ndarray  # metres, already limited to max_range
    angles: np.ndarray  # radians, sensor frame
    model: InverseSensorModel


@dataclass
class Submap:
    """One block of keyframes: ``grid`` (local, axis-aligned; cell ``(0, 0)`` is global cell
    ``(row0, col0)``), the scans, and the pose of every keyframe when it was ray-cast (``built``)."""

    anchor: int
    row0: int
    col0: int
    grid: OccupancyGrid
    scans: list[_Scan] = field(default_factory=list)
    built: dict[int, np.ndarray] = field(default_factory=dict)
    #: placement in the global sum: (row0, col0, values) added, and the anchor pose it was placed at
    placed: tuple[int, int, np.ndarray] | None = None
    placed_pose: np.ndarray | None = None
    changed: bool = True

    def keys(self) -> list[int]:
        return [s.key for s in self.scans]


class SubmapGrid:
    """The global occupancy grid of a mapper as a composition of submaps (see the module docstring).

    Args:
        template: an (empty) :class:`OccupancyGrid` giving the global extent, resolution, origin and
            clamping bounds; :meth:`compose` returns this object, updated in place.
        keyframes_per_submap: keyframes per submap (>= 1).
        angle_tolerance: radians a pose may turn before its scans are re-placed / re-ray-cast.
    """

    def __init__(self, template: OccupancyGrid, keyframes_per_submap: int = 10, angle_tolerance: float = 0.01) -> None:
        if int(keyframes_per_submap) < 1:
            raise ValueError(f"keyframes_per_submap must be >= 1, got {keyframes_per_submap!r}")
        self.grid = template
        self.keyframes_per_submap = int(keyframes_per_submap)
        self.translation_tolerance = 0.5 * template.resolution
        self.angle_tolerance = float(angle_tolerance)
        self.submaps: list[Submap] = []
        self._sum = np.zeros(template.shape)
        self._count = np.zeros(template.shape, dtype=np.int32)
        self._dirty: tuple[int, int, int, int] | None = None  # global cell box changed since the last compose
        self.n_placements = 0
        self.n_rebuilds = 0
        #: whether the last :meth:`compose` left submaps to update (``max_updates`` reached)
        self.pending = False

    # ------------------------------------------------------------------ input
    def add_scan(self, key: int, pose, ranges, angles, model: InverseSensorModel) -> None:
        """Ray-cast the keyframe scan ``key`` taken at ``pose`` (world x, y, theta) into the current
        submap (a new one every ``keyframes_per_submap`` keyframes).  ``ranges`` beyond
        ``model.max_range`` are treated as no-returns by :func:`integrate_scan`."""
        pose = np.asarray(pose, dtype=np.float64).reshape(3).copy()
        scan = _Scan(int(key), np.asarray(ranges, dtype=np.float64).copy(), np.asarray(angles, dtype=np.float64), model)
        sub = self.submaps[-1] if self.submaps and len(self.submaps[-1].scans) < self.keyframes_per_submap else None
        if sub is None:
            if self.submaps:
                _crop(self.submaps[-1])  # complete: keep only its observed cells
            sub = self._new_submap(scan.key, [pose], [scan])
            self.submaps.append(sub)
        else:
            self._cover(sub, [pose], [scan])
        sub.scans.append(scan)
        sub.built[scan.key] = pose
        integrate_scan(sub.grid, pose, scan.ranges, scan.angles, scan.model)
        sub.changed = True

    # ------------------------------------------------------------------ output
    def compose(self, poses, max_updates: int | None = None) -> OccupancyGrid:
        """The global grid at the current ``poses`` (``{key: (x, y, theta)}``), updated in place.

        ``max_updates``: re-ray-cast or re-place at most this many submaps (newest first) and leave the
        rest for a later call -- the grid is then only partly up to date (:attr:`pending` is True), which
        spreads the work of a loop closure over several calls; ``None``: all of them."""
        tol_t, tol_a = self.translation_tolerance, self.angle_tolerance
        subs = self.submaps
        budget = None if max_updates is None else max(0, int(max_updates))
        self.pending = False
        if subs:  # the checks of every submap at once
            sizes = np.array([len(sub.scans) for sub in subs])
            starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
            owner = np.repeat(np.arange(len(subs)), sizes)
            keys = [sc.key for sub in subs for sc in sub.scans]
            now = np.array([poses[k] for k in keys], dtype=np.float64).reshape(-1, 3)
            built = np.array([sub.built[sc.key] for sub in subs for sc in sub.scans]).reshape(-1, 3)
            # bent inside (a keyframe moved relative to its anchor): re-ray-cast that submap
            dt, da = _moved_by(_between(now[starts][owner], now), _between(built[starts][owner], built))
            bent = np.maximum.reduceat(((dt > tol_t) | (da > tol_a)).astype(np.int8), starts) > 0
            todo_bent = np.flatnonzero(bent)
            if budget is not None and len(todo_bent) > budget:  # newest first: where the robot is
                todo_bent, self.pending = todo_bent[::-1][:budget], True
            for i in todo_bent:
                self._rebuild(subs[i], poses)
                built[starts[i]] = subs[i].built[subs[i].anchor]
            if budget is not None:
                budget -= len(todo_bent)
            skip = np.zeros(len(subs), dtype=bool)
            skip[np.setdiff1d(np.flatnonzero(bent), todo_bent)] = True  # bent, not rebuilt yet: not placed either
            anchor_now, anchor_built = now[starts], built[starts]
            dt, da = _moved_by(anchor_now, anchor_built)
            unmoved = (dt <= tol_t) & (da <= tol_a)
            target = np.where(unmoved[:, None], anchor_built, anchor_now)
            placed = np.array([np.full(3, np.nan) if sub.placed_pose is None else sub.placed_pose for sub in subs])
            dt, da = _moved_by(target, placed)
            stay = (dt <= tol_t) & (da <= tol_a)  # (False where never placed: NaN)
            todo = np.flatnonzero((~stay | np.array([sub.changed for sub in subs])) & ~skip)
            if budget is not None and len(todo) > budget:
                todo, self.pending = todo[::-1][:budget], True
            for i in todo:
                sub = subs[i]
                self._place(sub, sub.built[sub.anchor] if unmoved[i] else anchor_now[i])
        if self._dirty is not None:  # refresh the cells of the re-placed submaps only
            r0, c0, r1, c1 = self._dirty
            sl = np.s_[r0:r1, c0:c1]
            lo = self.grid.log_odds[sl]
            np.clip(self._sum[sl], self.grid.log_odds_min, self.grid.log_odds_max, out=lo)
            observed = self._count[sl] > 0
            lo[~observed] = 0.0
            lo[observed & (lo == 0.0)] = _OBSERVED_ZERO
            self._dirty = None
        return self.grid

    def _touch(self, r0: int, c0: int, rows: int, cols: int) -> None:
        """Mark global cells ``[r0, r0 + rows) x [c0, c0 + cols)`` for the next output refresh."""
        if rows <= 0 or cols <= 0:
            return
        box = (r0, c0, r0 + rows, c0 + cols)
        d = self._dirty
        self._dirty = box if d is None else (min(d[0], box[0]), min(d[1], box[1]), max(d[2], box[2]), max(d[3], box[3]))

    # ------------------------------------------------------------------ internals
    def _new_submap(self, anchor: int, poses: list[np.ndarray], scans: list[_Scan] | None = None) -> Submap:
        r0, c0, r1, c1 = self._extent(poses, scans)
        g = self.grid
        local = OccupancyGrid(np.zeros((r1 - r0, c1 - c0)), g.resolution,
                              (g.origin[0] + c0 * g.resolution, g.origin[1] + r0 * g.resolution, 0.0),
                              g.log_odds_min, g.log_odds_max)
        return Submap(anchor, r0, c0, local)

    def _extent(self, poses: list[np.ndarray], scans: list[_Scan] | None = None) -> tuple[int, int, int, int]:
        """Global cell box ``(r0, c0, r1, c1)`` (half-open) covering every ray of scans at ``poses``."""
        reach = self._reach(scans) if scans else 0.0
        xy = np.array([p[:2] for p in poses])
        g = self.grid
        lo = np.floor((xy.min(0) - reach - np.array(g.origin[:2])) / g.resolution).astype(int) - 1
        hi = np.ceil((xy.max(0) + reach - np.array(g.origin[:2])) / g.resolution).astype(int) + 2
        return int(lo[1]), int(lo[0]), int(hi[1]), int(hi[0])

    @staticmethod
    def _reach(scans: list[_Scan]) -> float:
        """Metres a ray of these scans can reach (hits below max range, clearing up to clear_range)."""
        out = 0.0
        for s in scans:
            r = s.ranges[np.isfinite(s.ranges)]
            hit = r[r < s.model.max_range]
            out = max(out, float(hit.max()) if len(hit) else 0.0, s.model.clear_range if len(hit) < len(s.ranges) else 0.0)
        return out

    def _cover(self, sub: Submap, poses: list[np.ndarray], scans: list[_Scan] | None = None) -> None:
        """Grow ``sub.grid`` (zero-padded) so it covers the rays of ``scans`` at ``poses``."""
        r0, c0, r1, c1 = self._extent(poses, scans)
        rows, cols = sub.grid.shape
        R0, C0 = min(r0, sub.row0), min(c0, sub.col0)
        R1, C1 = max(r1, sub.row0 + rows), max(c1, sub.col0 + cols)
        if (R0, C0, R1, C1) == (sub.row0, sub.col0, sub.row0 + rows, sub.col0 + cols):
            return
        lo = np.zeros((R1 - R0, C1 - C0))
        lo[sub.row0 - R0:sub.row0 - R0 + rows, sub.col0 - C0:sub.col0 - C0 + cols] = sub.grid.log_odds
        g = self.grid
        sub.grid = OccupancyGrid(lo, g.resolution, (g.origin[0] + C0 * g.resolution, g.origin[1] + R0 * g.resolution, 0.0),
                                 g.log_odds_min, g.log_odds_max)
        sub.row0, sub.col0 = R0, C0

    def _rebuild(self, sub: Submap, poses) -> None:
        now = {s.key: np.asarray(poses[s.key], dtype=np.float64).copy() for s in sub.scans}
        fresh = self._new_submap(sub.anchor, list(now.values()), sub.scans)
        for s in sub.scans:
            integrate_scan(fresh.grid, now[s.key], s.ranges, s.angles, s.model)
        sub.grid, sub.row0, sub.col0, sub.built = fresh.grid, fresh.row0, fresh.col0, now
        if sub is not self.submaps[-1]:
            _crop(sub)
        sub.changed = True
        self.n_rebuilds += 1

    def _place(self, sub: Submap, anchor_pose: np.ndarray) -> None:
        """Replace the submap's contribution to the running sum by ``sub.grid`` with its anchor moved to
        ``anchor_pose`` (an exact copy when that is the pose the submap was ray-cast at)."""
        if sub.placed is not None:
            r0, c0, vals = sub.placed
            sl = np.s_[r0:r0 + vals.shape[0], c0:c0 + vals.shape[1]]
            self._sum[sl] -= vals
            self._count[sl] -= (vals != 0.0)
            self._touch(r0, c0, *vals.shape)
        built = sub.built[sub.anchor]
        same = np.array_equal(anchor_pose, built)
        r0, c0, vals = self._moved(sub, np.zeros(3) if same else _relative_transform(built, anchor_pose))
        if vals.size:
            sl = np.s_[r0:r0 + vals.shape[0], c0:c0 + vals.shape[1]]
            self._sum[sl] += vals
            self._count[sl] += (vals != 0.0)
            self._touch(r0, c0, *vals.shape)
        sub.placed, sub.placed_pose, sub.changed = (r0, c0, vals), np.array(anchor_pose, dtype=np.float64), False
        self.n_placements += 1

    def _moved(self, sub: Submap, transform: np.ndarray) -> tuple[int, int, np.ndarray]:
        """``(row0, col0, values)``: ``sub.grid`` under the world transform ``transform``, clipped to the
        global grid (nearest-neighbour resampling; exact copy for the identity)."""
        g = self.grid
        src = sub.grid.log_odds
        rows, cols = src.shape
        if not np.any(transform):
            r0, c0 = max(sub.row0, 0), max(sub.col0, 0)
            r1, c1 = min(sub.row0 + rows, g.rows), min(sub.col0 + cols, g.cols)
            if r1 <= r0 or c1 <= c0:
                return 0, 0, np.zeros((0, 0))
            return r0, c0, src[r0 - sub.row0:r1 - sub.row0, c0 - sub.col0:c1 - sub.col0].copy()
        import cv2

        res = g.resolution
        ox, oy = g.origin[0], g.origin[1]
        c, s = np.cos(transform[2]), np.sin(transform[2])
        rot = np.array([[c, -s], [s, c]])
        # world transform in global cell units (x = column, y = row, cell centre at index + 0.5)
        b = (rot @ np.array([ox, oy]) + transform[:2] - np.array([ox, oy])) / res
        corners = np.array([[0, 0], [cols, 0], [0, rows], [cols, rows]], dtype=np.float64) + [sub.col0, sub.row0]
        moved = corners @ rot.T + b
        c0, r0 = np.floor(moved.min(0)).astype(int) - 1
        c1, r1 = np.ceil(moved.max(0)).astype(int) + 1
        c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, g.cols), min(r1, g.rows)
        if r1 <= r0 or c1 <= c0:
            return 0, 0, np.zeros((0, 0))
        # source pixel (j, i) -> destination pixel: rot ((j, i) + src offset + 0.5) + b - dst offset - 0.5
        shift = rot @ np.array([sub.col0 + 0.5, sub.row0 + 0.5]) + b - np.array([c0 + 0.5, r0 + 0.5])
        m = np.hstack([rot, shift[:, None]])
        vals = cv2.warpAffine(src, m, (c1 - c0, r1 - r0), flags=cv2.INTER_NEAREST,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        return int(r0), int(c0), vals


def _crop(sub: Submap) -> None:
    """Shrink ``sub.grid`` to the bounding box of its observed cells (unknown cells add nothing)."""
    lo = sub.grid.log_odds
    rows, cols = np.flatnonzero(lo.any(axis=1)), np.flatnonzero(lo.any(axis=0))
    if len(rows) == 0:
        return
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    if (r0, c0, r1, c1) == (0, 0, *lo.shape):
        return
    g = sub.grid
    sub.grid = OccupancyGrid(lo[r0:r1, c0:c1].copy(), g.resolution,
                             (g.origin[0] + c0 * g.resolution, g.origin[1] + r0 * g.resolution, 0.0),
                             g.log_odds_min, g.log_odds_max)
    sub.row0, sub.col0 = sub.row0 + int(r0), sub.col0 + int(c0)


def _relative_transform(then: np.ndarray, now: np.ndarray) -> np.ndarray:
    """World rigid transform ``(tx, ty, dtheta)`` taking the pose ``then`` to ``now``: ``p -> R p + t``."""
    dth = float((now[2] - then[2] + np.pi) % (2 * np.pi) - np.pi)
    c, s = np.cos(dth), np.sin(dth)
    t = now[:2] - np.array([[c, -s], [s, c]]) @ then[:2]
    return np.array([t[0], t[1], dth])
