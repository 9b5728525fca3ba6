"""Log-odds occupancy update from 2-D laser scans, with vectorised ray casting.

Inverse sensor model (Thrun, Burgard & Fox, *Probabilistic Robotics*, ch. 9): for each beam of a scan
taken at sensor pose ``(x, y, theta)``,

* cells crossed by the ray between the sensor and (``free_stop`` cells before) the endpoint get
  ``l_free`` (< 0),
* the endpoint cell gets ``l_occ`` (> 0) when the range is a real hit (``min_range <= r < max_range``),
* beams at or beyond ``max_range`` (no return) only clear free space, up to ``max_clear_range``.

Each cell is updated at most once per scan and per kind (cells that are a hit of this scan are not also
cleared by it), and the log-odds are clamped to the grid's bounds afterwards.

Ray casting is vectorised over all beams of a scan: every ray is sampled densely at a spacing of
``resolution * sample_step`` (default half a cell), the sample points are mapped to cells at once and
de-duplicated with ``np.unique``.  With half-cell spacing this visits the same cells as a
supercover/Bresenham traversal except occasionally a cell only clipped at a corner.

Beam angles are relative to the sensor heading, counter-clockwise positive, radians; ranges in metres.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from semgraph.slam.occupancy_grid import OccupancyGrid

#: Log-odds stored instead of an exact 0 for a cell that has been observed (0 means unknown).
_OBSERVED_ZERO = 1e-9


@dataclass(frozen=True)
class InverseSensorModel:
    """Parameters of the log-odds inverse sensor model.

    Attributes:
        l_occ: log-odds increment for a hit cell (default 0.85, P = 0.70).
        l_free: log-odds increment for a traversed cell (default -0.4, P = 0.40).
        max_range: ranges >= this (metres) are "no return" beams that only clear.
        min_range: ranges below this (metres) are ignored entirely (sensor noise at the window).
        max_clear_range: how far a no-return beam clears (metres; default ``min(max_range, 10)``).
        sample_step: ray sampling spacing in cells (0 < step <= 1).
        free_stop: clearing stops this many cells short of a hit (>= 0.5; default 1), so that rays
            grazing a wall at a shallow angle do not erase the wall cells next to their endpoint.
    """

    l_occ: float = 0.85
    l_free: float = -0.4
    max_range: float = 80.0
    min_range: float = 0.05
    max_clear_range: float | None = None
    sample_step: float = 0.5
    free_stop: float = 1.0

    def __post_init__(self) -> None:
        if not self.l_occ > 0:
            raise ValueError(f"l_occ must be positive, got {self.l_occ!r}")
        if not self.l_free < 0:
            raise ValueError(f"l_free must be negative, got {self.l_free!r}")
        if not 0 <= self.min_range < self.max_range:
            raise ValueError(f"need 0 <= min_range < max_range, got {self.min_range!r}, {self.max_range!r}")
        if not self.free_stop >= 0.5:
            raise ValueError(f"free_stop must be >= 0.5 cells, got {self.free_stop!r}")
        if not 0 < self.sample_step <= 1:
            raise ValueError(f"sample_step must be in (0, 1] cells, got {self.sample_step!r}")

    @property
    def clear_range(self) -> float:
        return min(self.max_range, 10.0) if self.max_clear_range is None else float(self.max_clear_range)


def _validate_scan(pose, ranges, angles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape != (3,):
        raise ValueError(f"pose must be (x, y, theta), got shape {np.shape(pose)}")
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    a = np.asarray(angles, dtype=np.float64).reshape(-1)
    if r.shape != a.shape:
        raise ValueError(f"ranges {r.shape} and angles {a.shape} must have the same length")
    return p, r, a


def scan_endpoints(pose, ranges, angles, max_range: float = np.inf, min_range: float = 0.0) -> np.ndarray:
    """World ``(M, 2)`` endpoints of the real hits (``min_range <= r < max_range``, finite) of one scan."""
    p, r, a = _validate_scan(pose, ranges, angles)
    ok = np.isfinite(r) & (r >= min_range) & (r < max_range)
    phi = p[2] + a[ok]
    return np.stack([p[0] + r[ok] * np.cos(phi), p[1] + r[ok] * np.sin(phi)], axis=1)


def _ray_cells(grid: OccupancyGrid, origin_xy: np.ndarray, phi: np.ndarray, length: np.ndarray, step: float) -> np.ndarray:
    """Flat indices ``row * cols + col`` of the in-grid cells sampled along rays from ``origin_xy``
    (unique, sorted).  The sample at distance ``t`` along beam ``phi`` is ``origin + t (cos phi, sin phi)``
    (one cosine / sine per beam)."""
    if len(phi) == 0:
        return np.empty(0, dtype=np.int64)
    ds = grid.resolution * step
    n_samples = int(np.ceil(length.max() / ds)) + 1
    t = np.arange(n_samples) * ds  # (S,)
    mask = t[None, :] < length[:, None]  # (B, S): samples strictly before the end of each ray
    x = (origin_xy[0] + t[None, :] * np.cos(phi)[:, None])[mask]
    y = (origin_xy[1] + t[None, :] * np.sin(phi)[:, None])[mask]
    return _unique_cells(grid, np.stack([x, y], axis=1))


def _unique_cells(grid: OccupancyGrid, xy: np.ndarray) -> np.ndarray:
    """Sorted unique flat indices of the in-grid cells holding the world points ``xy`` ``(N, 2)``."""
    rc = grid.world_to_cell(xy)
    rc = rc[grid.in_bounds(rc)]
    flat = rc[:, 0] * grid.cols + rc[:, 1]
    if grid.log_odds.size > 64 * max(len(flat), 1):
        return np.unique(flat)
    seen = np.zeros(grid.log_odds.size, dtype=bool)  # a mark per cell: cheaper than sorting for small grids
    seen[flat] = True
    return np.flatnonzero(seen)


def integrate_scan(
    grid: OccupancyGrid,
    pose,
    ranges,
    angles,
    model: InverseSensorModel = InverseSensorModel(),
) -> OccupancyGrid:
    """Update ``grid`` in place with one scan taken at sensor pose ``pose`` and return it.

    Args:
        grid: the occupancy grid (modified in place).
        pose: sensor pose ``(x, y, theta)`` in world metres / radians.
        ranges: ``(B,)`` ranges in metres (NaN / inf / >= max_range = no return).
        angles: ``(B,)`` beam angles relative to the sensor heading, radians.
        model: the inverse sensor model.
    """
    p, r, a = _validate_scan(pose, ranges, angles)
    valid = np.isfinite(r) | np.isposinf(r)
    valid &= ~(r < model.min_range)
    r, a = r[valid], a[valid]
    hit = r < model.max_range
    phi = p[2] + a
    lo = grid.log_odds.reshape(-1)  # view

    # Occupied: endpoint cells of real hits.
    ends = np.stack([p[0] + r[hit] * np.cos(phi[hit]), p[1] + r[hit] * np.sin(phi[hit])], axis=1)
    occ = _unique_cells(grid, ends)

    # Free: cells along each ray, up to ``free_stop`` cells before the hit, or the clearing range.
    length = np.where(hit, r - model.free_stop * grid.resolution, model.clear_range)
    length = np.maximum(length, 0.0)
    free = _ray_cells(grid, p[:2], phi, length, model.sample_step)
    free = np.setdiff1d(free, occ, assume_unique=True)

    lo[free] += model.l_free
    lo[occ] += model.l_occ
    touched = np.concatenate([free, occ])
    lo[touched] = np.clip(lo[touched], grid.log_odds_min, grid.log_odds_max)
    zero = touched[lo[touched] == 0.0]
    lo[zero] = _OBSERVED_ZERO
    return grid


def integrate_scans(
    grid: OccupancyGrid,
    poses: Sequence,
    ranges: Sequence,
    angles: Sequence | np.ndarray,
    model: InverseSensorModel = InverseSensorModel(),
    progress: bool = False,
) -> OccupancyGrid:
    """Integrate many scans (``poses[k]``, ``ranges[k]``) into ``grid`` in place and return it.

    ``angles`` is either one ``(B,)`` array shared by all scans or a sequence of per-scan arrays.
    ``progress=True`` shows a tqdm bar.
    """
    n = len(poses)
    if len(ranges) != n:
        raise ValueError(f"{n} poses but {len(ranges)} range arrays")
    shared = isinstance(angles, np.ndarray) and angles.ndim == 1
    it: Iterable[int] = range(n)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, total=n, desc="ray casting", unit="scan")
    for k in it:
        integrate_scan(grid, poses[k], ranges[k], angles if shared else angles[k], model)
    return grid


def grid_for_scans(
    poses: Sequence,
    ranges: Sequence,
    angles: Sequence | np.ndarray,
    resolution: float,
    model: InverseSensorModel = InverseSensorModel(),
    margin: float = 1.0,
) -> OccupancyGrid:
    """An empty grid covering all sensor poses and hit endpoints of the scans, plus ``margin`` metres."""
    shared = isinstance(angles, np.ndarray) and angles.ndim == 1
    pts = [np.asarray(poses, dtype=np.float64).reshape(-1, 3)[:, :2]]
    for k in range(len(poses)):
        pts.append(
            scan_endpoints(poses[k], ranges[k], angles if shared else angles[k], model.max_range, model.min_range)
        )
    allp = np.concatenate(pts)
    if len(allp) == 0:
        raise ValueError("no poses given")
    lo, hi = allp.min(0), allp.max(0)
    # Align the origin to the resolution so grids of the same data line up.
    x0 = np.floor((lo[0] - margin) / resolution) * resolution
    y0 = np.floor((lo[1] - margin) / resolution) * resolution
    return OccupancyGrid.empty(hi[0] + margin - x0, hi[1] + margin - y0, resolution, (x0, y0, 0.0))
