"""The metric map under a figure: an occupancy grid or a map image, drawn in world metres.

Accepted backgrounds: an :class:`~semgraph.slam.occupancy_grid.OccupancyGrid` (free white, occupied
black, unknown light grey), an object with ``map_image`` / ``resolution`` / ``origin`` (e.g.
:class:`~semgraph.datasets.cold.ColdGroundTruth`) or a tuple ``(image, resolution, origin)``: a grey
image in map_server orientation (row 0 is the *top*, highest y; 255 or 1.0 = free/white), metres per
pixel, and the world ``(x, y[, yaw])`` of its lower-left corner.

>>> import numpy as np
>>> from matplotlib.figure import Figure
>>> ax = Figure().add_subplot()
>>> background_on_axes(ax, (np.full((20, 40), 255, np.uint8), 0.1, (1.0, 2.0, 0.0)))
(1.0, 5.0, 2.0, 4.0)
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["background_on_axes"]


def _decimate(img: np.ndarray, max_px: int) -> np.ndarray:
    """Every k-th pixel so that neither side exceeds ``max_px`` (the extent is kept by the caller)."""
    k = max(1, math.ceil(max(img.shape) / max(int(max_px), 1)))
    return img[::k, ::k] if k > 1 else img


def _grid_on_axes(ax, grid, max_px: int) -> tuple[float, float, float, float]:
    prob = np.asarray(grid.probabilities(), dtype=float)
    img = 1.0 - prob  # free white, occupied black, unknown grey
    img[np.asarray(grid.unknown_mask())] = 0.8
    ext = tuple(float(v) for v in grid.extent())
    ax.imshow(_decimate(img, max_px), cmap="gray", vmin=0.0, vmax=1.0, origin="lower", extent=ext,
              interpolation="nearest", zorder=0)
    return ext  # type: ignore[return-value]


def _image_on_axes(ax, image, resolution, origin, max_px: int, where: str) -> tuple[float, float, float, float]:
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = img[..., :3].mean(axis=2)
    if img.ndim != 2 or img.size == 0:
        raise ValueError(f"{where}: background image must be a 2-D grey image, got shape {img.shape}")
    res = float(resolution)
    if not np.isfinite(res) or res <= 0:
        raise ValueError(f"{where}: background resolution must be > 0 m/pixel, got {resolution!r}")
    try:
        ox, oy = float(origin[0]), float(origin[1])
    except (TypeError, IndexError, ValueError):
        raise ValueError(f"{where}: background origin must be (x, y[, yaw]), got {origin!r}") from None
    h, w = img.shape
    ext = (ox, ox + w * res, oy, oy + h * res)
    img = _decimate(img, max_px)
    vmax = 255.0 if img.dtype.kind in "ui" or float(np.nanmax(img)) > 1.0 else 1.0
    ax.imshow(img, cmap="gray", vmin=0.0, vmax=vmax, origin="upper", extent=ext, interpolation="nearest", zorder=0)
    return ext


def background_on_axes(ax, background, max_background_px: int = 1600, *,
                       where: str = "plot_semantic_map") -> tuple[float, float, float, float] | None:
    """Draw ``background`` (see the module docstring; None draws nothing) onto the matplotlib Axes ``ax``
    at ``zorder`` 0; images larger than ``max_background_px`` on a side are shown decimated.  Returns the
    drawn extent ``(x0, x1, y0, y1)`` in metres (None for no background).  The view limits are left to the
    caller.  Raises ValueError (prefixed by ``where``) for a malformed background."""
    if background is None:
        return None
    if hasattr(background, "log_odds") and hasattr(background, "extent"):  # OccupancyGrid
        return _grid_on_axes(ax, background, max_background_px)
    if hasattr(background, "map_image") and hasattr(background, "resolution") and hasattr(background, "origin"):
        background = (background.map_image, background.resolution, background.origin)
    if isinstance(background, (tuple, list)) and len(background) == 3:
        return _image_on_axes(ax, *background, max_background_px, where)
    raise ValueError(f"{where}: background must be an OccupancyGrid, an object with map_image / "
                     "resolution / origin (ColdGroundTruth) or a tuple (image, resolution, origin)")
