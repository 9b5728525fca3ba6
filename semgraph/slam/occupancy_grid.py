"""2-D occupancy grid in log-odds, with the ROS ``nav_msgs/OccupancyGrid`` conventions.

Conventions (identical to ROS ``nav_msgs/OccupancyGrid`` and ``map_server``):

* ``log_odds`` has shape ``(rows, cols)``; the **row index grows with world y** and the **column
  index grows with world x** (so ``log_odds[0, 0]`` is the lower-left cell, not the top of an image).
* ``origin`` is the world pose ``(x, y, yaw)`` in metres / radians of the **lower-left corner** of
  cell ``(0, 0)``.  Only ``yaw == 0`` is supported; any other yaw raises :class:`ValueError`.
* A cell ``(r, c)`` covers ``[ox + c*res, ox + (c+1)*res) x [oy + r*res, oy + (r+1)*res)``; its
  centre is ``(ox + (c + 0.5) * res, oy + (r + 0.5) * res)``.
* ``log_odds == 0`` exactly means *never observed* (unknown, P = 0.5 prior).  Log-odds are
  ``log(p / (1 - p))`` of the cell being occupied.

The ray-casting update from laser scans lives in :mod:`semgraph.slam.scan_update` (functions that
take and return grids); this module holds only the state and the conversions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Default clamping bounds of the log-odds (p ~ 0.12 and ~ 0.97, as in OctoMap).
DEFAULT_LOG_ODDS_MIN = -2.0
DEFAULT_LOG_ODDS_MAX = 3.5

#: Log-odds stored for a ROS cell of value exactly 50 (P = 0.5, but *observed*): a tiny positive
#: number so that it does not read back as unknown.
_OBSERVED_HALF = 1e-9


def log_odds_to_prob(log_odds: np.ndarray) -> np.ndarray:
    """P(occupied) = 1 / (1 + exp(-l)), element-wise (numerically stable for large |l|)."""
    l = np.asarray(log_odds, dtype=np.float64)
    return 0.5 * (1.0 + np.tanh(0.5 * l))


def prob_to_log_odds(p: np.ndarray | float) -> np.ndarray:
    """log(p / (1 - p)) element-wise; ``p`` must lie in the open interval (0, 1)."""
    p = np.asarray(p, dtype=np.float64)
    if np.any((p <= 0.0) | (p >= 1.0)):
        raise ValueError("probabilities must lie strictly between 0 and 1 to convert to log-odds")
    return np.log(p / (1.0 - p))


def _check_origin(origin) -> tuple[float, float, float]:
    try:
        vals = tuple(float(v) for v in origin)
    except TypeError as exc:
        raise ValueError(f"origin must be (x, y, yaw), got {origin!r}") from exc
    if len(vals) == 2:
        vals = (vals[0], vals[1], 0.0)
    if len(vals) != 3 or not all(np.isfinite(vals)):
        raise ValueError(f"origin must be three finite numbers (x, y, yaw), got {origin!r}")
    if vals[2] != 0.0:
        raise ValueError(
            f"origin yaw {vals[2]!r} is not supported: only axis-aligned grids (yaw == 0) are implemented"
        )
    return vals


@dataclass
class OccupancyGrid:
    """Log-odds occupancy grid (see the module docstring for the axis and origin conventions).

    Attributes:
        log_odds: ``(rows, cols)`` float64 log-odds of occupancy; 0 = unknown.
        resolution: cell side in metres (> 0).
        origin: world ``(x, y, yaw)`` of the lower-left corner of cell ``(0, 0)``; yaw must be 0.
        log_odds_min, log_odds_max: clamping bounds used by updates (see :meth:`clamp`).
    """

    log_odds: np.ndarray
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    log_odds_min: float = field(default=DEFAULT_LOG_ODDS_MIN)
    log_odds_max: float = field(default=DEFAULT_LOG_ODDS_MAX)

    def __post_init__(self) -> None:
        lo = np.asarray(self.log_odds, dtype=np.float64)
        if lo.ndim != 2:
            raise ValueError(f"log_odds must be a 2-D (rows, cols) array, got shape {lo.shape}")
        if not np.all(np.isfinite(lo)):
            raise ValueError("log_odds contains NaN or infinite values")
        self.log_odds = lo
        res = float(self.resolution)
        if not np.isfinite(res) or res <= 0:
            raise ValueError(f"resolution must be a positive number of metres per cell, got {self.resolution!r}")
        self.resolution = res
        self.origin = _check_origin(self.origin)
        if not self.log_odds_min < 0 < self.log_odds_max:
            raise ValueError("clamping bounds must satisfy log_odds_min < 0 < log_odds_max")

    # ------------------------------------------------------------------ geometry
    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return self.log_odds.shape  # type: ignore[return-value]

    @property
    def rows(self) -> int:
        return int(self.log_odds.shape[0])

    @property
    def cols(self) -> int:
        return int(self.log_odds.shape[1])

    @property
    def width_m(self) -> float:
        """Extent along world x in metres (cols * resolution)."""
        return self.cols * self.resolution

    @property
    def height_m(self) -> float:
        """Extent along world y in metres (rows * resolution)."""
        return self.rows * self.resolution

    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the grid in world metres (matplotlib ``extent`` order)."""
        ox, oy, _ = self.origin
        return (ox, ox + self.width_m, oy, oy + self.height_m)

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """World points ``(N, 2)`` [x, y] in metres -> integer cells ``(N, 2)`` [row, col].

        Uses floor, so points on a cell's lower/left edge belong to that cell.  Cells outside the grid
        are returned as computed (possibly negative or >= shape); check with :meth:`in_bounds`.
        """
        pts = np.asarray(xy, dtype=np.float64)
        if pts.ndim == 1:
            pts = pts.reshape(1, -1)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"xy must have shape (N, 2), got {np.shape(xy)}")
        ox, oy, _ = self.origin
        col = np.floor((pts[:, 0] - ox) / self.resolution)
        row = np.floor((pts[:, 1] - oy) / self.resolution)
        return np.stack([row, col], axis=1).astype(np.int64)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """Cells ``(N, 2)`` [row, col] -> world ``(N, 2)`` [x, y] of the cell centres in metres."""
        cells = np.asarray(rc, dtype=np.float64)
        if cells.ndim == 1:
            cells = cells.reshape(1, -1)
        if cells.ndim != 2 or cells.shape[1] != 2:
            raise ValueError(f"rc must have shape (N, 2), got {np.shape(rc)}")
        ox, oy, _ = self.origin
        x = ox + (cells[:, 1] + 0.5) * self.resolution
        y = oy + (cells[:, 0] + 0.5) * self.resolution
        return np.stack([x, y], axis=1)

    def in_bounds(self, rc: np.ndarray) -> np.ndarray:
        """Boolean ``(N,)``: which ``[row, col]`` cells lie inside the grid."""
        cells = np.asarray(rc)
        if cells.ndim == 1:
            cells = cells.reshape(1, -1)
        return (cells[:, 0] >= 0) & (cells[:, 0] < self.rows) & (cells[:, 1] >= 0) & (cells[:, 1] < self.cols)

    # ------------------------------------------------------------------ probabilities
    def probabilities(self) -> np.ndarray:
        """P(occupied) per cell, ``(rows, cols)`` float64 in [0, 1]; unknown cells give 0.5."""
        return log_odds_to_prob(self.log_odds)

    def occupied_mask(self, thresh: float = 0.65) -> np.ndarray:
        """``(rows, cols)`` bool: observed cells with P(occupied) > ``thresh`` (ROS occupied_thresh).

        Compared in log-odds (``l > logit(thresh)``), which is equivalent and avoids computing P."""
        if not 0.0 < thresh < 1.0:
            raise ValueError(f"thresh must lie strictly between 0 and 1, got {thresh!r}")
        return (self.log_odds > np.log(thresh / (1.0 - thresh))) & (self.log_odds != 0.0)

    def free_mask(self, thresh: float = 0.196) -> np.ndarray:
        """``(rows, cols)`` bool: observed cells with P(occupied) < ``thresh`` (ROS free_thresh)."""
        if not 0.0 < thresh < 1.0:
            raise ValueError(f"thresh must lie strictly between 0 and 1, got {thresh!r}")
        return (self.log_odds < np.log(thresh / (1.0 - thresh))) & (self.log_odds != 0.0)

    def unknown_mask(self) -> np.ndarray:
        """``(rows, cols)`` bool: cells never observed (log-odds exactly 0)."""
        return self.log_odds == 0.0

    def clamp(self) -> None:
        """Clamp the log-odds in place to ``[log_odds_min, log_odds_max]``."""
        np.clip(self.log_odds, self.log_odds_min, self.log_odds_max, out=self.log_odds)

    def copy(self) -> OccupancyGrid:
        return OccupancyGrid(
            self.log_odds.copy(), self.resolution, self.origin, self.log_odds_min, self.log_odds_max
        )

    # ------------------------------------------------------------------ ROS conversion
    def to_ros(self) -> np.ndarray:
        """``nav_msgs/OccupancyGrid`` values, ``(rows, cols)`` int8: -1 unknown, else round(100 * P).

        Row 0 is the row at the origin (lowest y), as in the ROS message's row-major ``data``
        (``to_ros().ravel()`` is the message's ``data`` field, ``info.width = cols``).
        """
        vals = np.rint(self.probabilities() * 100.0).astype(np.int8)
        vals[self.unknown_mask()] = -1
        return vals

    @classmethod
    def from_ros(
        cls,
        values: np.ndarray,
        resolution: float,
        origin=(0.0, 0.0, 0.0),
        width: int | None = None,
        log_odds_min: float = DEFAULT_LOG_ODDS_MIN,
        log_odds_max: float = DEFAULT_LOG_ODDS_MAX,
    ) -> OccupancyGrid:
        """Grid from ``nav_msgs/OccupancyGrid`` values (-1 unknown, 0..100 = percent occupied).

        ``values`` is ``(rows, cols)``, or flat (the message's ``data``) together with ``width``
        (= cols).  Probabilities 0 and 100 map to the clamping bounds (log-odds cannot be infinite);
        50 maps to a tiny positive log-odds so that it stays *observed*.  Values outside
        {-1} U [0, 100] raise :class:`ValueError`.
        """
        v = np.asarray(values)
        if v.ndim == 1:
            if width is None or width <= 0 or v.size % width:
                raise ValueError(
                    f"flat OccupancyGrid data of length {v.size} needs a width (cols) that divides it, got {width!r}"
                )
            v = v.reshape(-1, width)
        if v.ndim != 2:
            raise ValueError(f"values must be (rows, cols) or flat with width, got shape {v.shape}")
        v = v.astype(np.int64)
        bad = (v != -1) & ((v < 0) | (v > 100))
        if np.any(bad):
            r, c = np.argwhere(bad)[0]
            raise ValueError(f"OccupancyGrid value {v[r, c]} at row {r}, col {c} is not -1 or in 0..100")
        p_lo = float(log_odds_to_prob(log_odds_min))
        p_hi = float(log_odds_to_prob(log_odds_max))
        p = np.clip(v / 100.0, p_lo, p_hi)
        lo = np.log(p / (1.0 - p))
        lo[v == 50] = _OBSERVED_HALF
        lo[v == -1] = 0.0
        return cls(lo, resolution, origin, log_odds_min, log_odds_max)

    @classmethod
    def empty(
        cls,
        width_m: float,
        height_m: float,
        resolution: float,
        origin=(0.0, 0.0, 0.0),
        log_odds_min: float = DEFAULT_LOG_ODDS_MIN,
        log_odds_max: float = DEFAULT_LOG_ODDS_MAX,
    ) -> OccupancyGrid:
        """All-unknown grid covering at least ``width_m`` x ``height_m`` metres (cells = ceil(extent / res))."""
        if resolution <= 0:
            raise ValueError(f"resolution must be positive, got {resolution!r}")
        if width_m <= 0 or height_m <= 0:
            raise ValueError(f"grid extent must be positive, got {width_m!r} x {height_m!r} m")
        cols = int(np.ceil(width_m / resolution - 1e-9))
        rows = int(np.ceil(height_m / resolution - 1e-9))
        return cls(np.zeros((rows, cols)), resolution, origin, log_odds_min, log_odds_max)

    @classmethod
    def from_bounds(
        cls,
        x_min: float,
        y_min: float,
        x_max: float,
        y_max: float,
        resolution: float,
        margin: float = 0.0,
        **kwargs,
    ) -> OccupancyGrid:
        """All-unknown grid covering the world box ``[x_min, x_max] x [y_min, y_max]`` plus ``margin`` m."""
        x0, y0 = x_min - margin, y_min - margin
        return cls.empty(
            max(x_max + margin - x0, resolution), max(y_max + margin - y0, resolution), resolution, (x0, y0, 0.0), **kwargs
        )
