"""Figures of the semantic map (Pronobis & Jensfelt, ICRA 2012, Sec. VIII, Fig. 6 and Fig. 7).

* :func:`plot_semantic_map` -- Fig. 6: the metric map (an occupancy grid, a map image or the room
  polygons), the places coloured by room, the robot trajectory, links between connected rooms and,
  on every room, a pie chart of its category distribution (ground truth marked by a ring).
* :func:`plot_belief_evolution` -- Fig. 7: for every room, the beliefs over the inference events of
  :attr:`ConceptualMap.history <semgraph.conceptual.ConceptualMap.history>` -- room category,
  room-level property values and object presence -- as heat maps (darker = more probable, white
  dots = MAP value, thick dashed box = ground-truth category; the paper's style) or as line plots.
* :func:`category_colours` -- one stable colour per category, shared by both figures.
* :func:`belief_table` -- the ``(n_values, n_events)`` matrix behind one panel of Fig. 7;
  :func:`significant_columns` -- the events that moved a room's beliefs (long histories).

Conventions: positions are world metres ``(x, y)`` with x to the right and y up (the map frame of
:mod:`semgraph.slam.occupancy_grid`); probabilities lie in [0, 1]. Functions take plain data, build a
:class:`matplotlib.figure.Figure` without touching pyplot's global state (no window, no backend
change; safe in worker processes) and, when ``path`` is given, also save it as a PNG. matplotlib is
imported inside the functions so that ``import semgraph`` stays fast.

>>> from semgraph.conceptual import ConceptualMap
>>> cmap = ConceptualMap("office")
>>> cmap.add_room("r1", places=["p1"])
>>> _ = cmap.set_place_property("p1", "appearance", {"office": 1.0})
>>> _ = cmap.infer()
>>> fig = plot_semantic_map(cmap, {"r1": (0.0, 0.0)})
>>> fig = plot_belief_evolution(cmap.history)
"""

from __future__ import annotations

import difflib
import math
import zlib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "belief_table",
    "category_colours",
    "plot_belief_evolution",
    "plot_semantic_map",
    "significant_columns",
]

# ----------------------------------------------------------------------------- colours
#: tab20 colours (RGB in [0, 1]) reordered so that the first ten are the saturated ones.
_PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.122, 0.467, 0.706), (1.000, 0.498, 0.055), (0.173, 0.627, 0.173), (0.839, 0.153, 0.157),
    (0.580, 0.404, 0.741), (0.549, 0.337, 0.294), (0.890, 0.467, 0.761), (0.498, 0.498, 0.498),
    (0.737, 0.741, 0.133), (0.090, 0.745, 0.812), (0.682, 0.780, 0.910), (1.000, 0.733, 0.471),
    (0.596, 0.875, 0.541), (1.000, 0.596, 0.588), (0.773, 0.690, 0.835), (0.769, 0.612, 0.580),
    (0.969, 0.714, 0.824), (0.780, 0.780, 0.780), (0.859, 0.859, 0.553), (0.620, 0.855, 0.898),
)

#: Fixed palette slots of the categories of the bundled ontologies (``office`` and ``home``), so a
#: category keeps its colour whatever subset of categories a figure shows.
_FIXED_SLOTS: dict[str, int] = {
    "single_office": 0, "double_office": 1, "professors_office": 2, "meeting_room": 3, "hallway": 4,
    "kitchen": 5, "robot_lab": 6, "anteroom": 8, "computer_lab": 9, "conference_hall": 10,
    "bathroom": 11, "office": 12, "living_room": 13, "bedroom": 14, "garage": 15, "utility_closet": 16,
}
_FREE_SLOTS = tuple(i for i in range(len(_PALETTE)) if i not in _FIXED_SLOTS.values())

#: Smallest font size (points) of the figures' text.
FONT = 9

#: Colour of the merged "other categories" slice of a pie.
OTHER_COLOUR = (0.85, 0.85, 0.85)
_OTHER = "other"


def _key(name: str) -> str:
    return "".join(ch for ch in str(name).lower().replace(" ", "_").replace("-", "_") if ch.isalnum() or ch == "_")


def category_colours(categories: Iterable[str]) -> dict[str, tuple[float, float, float]]:
    """A stable colour (RGB, each in [0, 1]) for every category name.

    The categories of the bundled ontologies have fixed colours (``single_office`` is always blue,
    ``hallway`` purple, ...), matched case-insensitively with spaces/dashes read as underscores.
    Other names get a colour from a CRC-32 hash of the name, so they are stable across calls and
    processes; names that collide inside one call are moved to the next free colour in sorted-name
    order (so they stay distinct up to 20 categories; beyond that colours repeat).

    Raises ValueError for an empty or non-string name, or a duplicated name.
    """
    names = list(categories)
    seen: set[str] = set()
    for i, n in enumerate(names):
        if not isinstance(n, str) or not n.strip():
            raise ValueError(f"category_colours: categories[{i}] must be a non-empty string, got {n!r}")
        if n in seen:
            raise ValueError(f"category_colours: category {n!r} is listed twice")
        seen.add(n)
    out: dict[str, tuple[float, float, float]] = {}
    used: set[int] = set()
    for n in names:
        slot = _FIXED_SLOTS.get(_key(n))
        if slot is not None:
            out[n] = _PALETTE[slot]
            used.add(slot)
    rest = sorted(n for n in names if n not in out)
    for n in rest:
        start = zlib.crc32(_key(n).encode()) % len(_FREE_SLOTS)
        # the hashed free slot, then the next free ones, then slots of fixed categories not shown
        candidates = [_FREE_SLOTS[(start + k) % len(_FREE_SLOTS)] for k in range(len(_FREE_SLOTS))]
        candidates += sorted(_FIXED_SLOTS.values())
        slot = next((c for c in candidates if c not in used), _FREE_SLOTS[start])  # > 20 names: reuse
        used.add(slot)
        out[n] = _PALETTE[slot]
    return {n: out[n] for n in names}


# ----------------------------------------------------------------------------- small helpers
def _did_you_mean(kind: str, name: Any, choices: Iterable[str], where: str) -> ValueError:
    choices = sorted({str(c) for c in choices})
    close = difflib.get_close_matches(str(name), choices, n=3, cutoff=0.5)
    hint = f" -- did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    shown = ", ".join(choices[:12]) + (", ..." if len(choices) > 12 else "")
    return ValueError(f"{where}: unknown {kind} {name!r}{hint} (known: {shown or 'none'})")


def _xy(value, where: str) -> tuple[float, float]:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: expected an (x, y) pair of numbers in metres, got {value!r}") from None
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: expected an (x, y) pair of finite numbers in metres, got {value!r}")
    return float(arr[0]), float(arr[1])


def _polygon(value, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: expected an (N, 2) array of vertices in metres") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: expected an (N >= 3, 2) array of finite vertices in metres, got shape "
                         f"{arr.shape}")
    return arr


def _resolve_label(label: str, categories: Sequence[str], resolver, where: str) -> str:
    """A ground-truth label -> one of ``categories`` (exact, normalised match or the map's resolver)."""
    if label in categories:
        return label
    by_key = {_key(c): c for c in categories}
    if _key(label) in by_key:
        return by_key[_key(label)]
    if resolver is not None:
        try:
            return resolver(label)
        except ValueError:
            pass
    raise _did_you_mean("category", label, categories, where)


def _new_figure(figsize):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout=None)


def _save(fig, path, dpi: int) -> None:
    if path is None:
        return
    p = Path(path)
    if p.suffix.lower() not in ("", ".png"):
        raise ValueError(f"path {str(p)!r}: only PNG output is supported (use a .png name)")
    if p.suffix == "":
        p = p.with_suffix(".png")
    if not p.parent.exists():
        raise ValueError(f"path {str(p)!r}: folder {str(p.parent)!r} does not exist")
    fig.savefig(p, dpi=dpi, format="png", bbox_inches="tight")


def _room_colours(rooms: Sequence[str]) -> dict[str, tuple[float, float, float]]:
    """Distinct colours per room (a qualitative palette different from the category colours): ``tab20``
    (dark shades first) for up to 20 rooms, else hues spaced by the golden ratio."""
    import colorsys

    from matplotlib import colormaps

    if len(rooms) <= 20:
        cm = colormaps["tab20"]
        order = [2 * i for i in range(10)] + [2 * i + 1 for i in range(10)]
        return {r: tuple(cm(order[i])[:3]) for i, r in enumerate(rooms)}
    return {r: colorsys.hsv_to_rgb((0.58 + 0.618033988749895 * i) % 1.0, 0.65, 0.85) for i, r in enumerate(rooms)}


def spread_boxes(centres: np.ndarray, half_w: np.ndarray, up: np.ndarray, down: np.ndarray,
                 iterations: int = 2000, pull: float = 0.02) -> np.ndarray:
    """Move label boxes apart until none overlap; returns the new ``(n, 2)`` centres.

    Box ``i`` spans ``[x - half_w[i], x + half_w[i]] x [y - down[i], y + up[i]]`` (data units).  Each step
    pushes every overlapping pair apart along the axis of smaller overlap (all pairs at once, half-step
    relaxation); during the first half of the steps every box is also pulled back towards its original
    centre by ``pull`` of the offset, so boxes stay near what they label, and the second half only
    separates.  Boxes that do not overlap anything are never moved."""
    p0 = np.asarray(centres, dtype=float).reshape(-1, 2)
    p = p0.copy()
    hw, up, down = (np.asarray(a, dtype=float) for a in (half_w, up, down))
    n = len(p)
    order = np.sign(np.arange(n)[None, :] - np.arange(n)[:, None]).astype(float)  # tie-break, antisymmetric
    touched = np.zeros(n, dtype=bool)
    for it in range(int(iterations)):
        dx = p[None, :, 0] - p[:, None, 0]  # [i, j] = x_j - x_i
        ox = hw[:, None] + hw[None, :] - np.abs(dx)
        top, bot = p[:, 1] + up, p[:, 1] - down
        oy = np.minimum(top[:, None], top[None, :]) - np.maximum(bot[:, None], bot[None, :])
        hit = (ox > 1e-12) & (oy > 1e-12)
        np.fill_diagonal(hit, False)
        if not hit.any():
            break
        touched |= hit.any(axis=1)
        cy = p[:, 1] + (up - down) / 2
        dcy = cy[None, :] - cy[:, None]
        along_x = hit & (ox < oy)
        along_y = hit & ~(ox < oy)
        sx = np.where(dx != 0, np.sign(dx), order)
        sy = np.where(dcy != 0, np.sign(dcy), order)
        p[:, 0] -= 0.5 * np.sum(np.where(along_x, sx * (ox / 2 + 1e-9), 0.0), axis=1)
        p[:, 1] -= 0.5 * np.sum(np.where(along_y, sy * (oy / 2 + 1e-9), 0.0), axis=1)
        if it < iterations // 2:
            p[touched] += pull * (p0[touched] - p[touched])
    else:
        p = _stack_overlapping(p, hw, up, down)  # relaxation did not settle: guaranteed fallback
    return p


def _stack_overlapping(p: np.ndarray, hw: np.ndarray, up: np.ndarray, down: np.ndarray) -> np.ndarray:
    """Place boxes bottom-up; a box overlapping one already placed moves just above it (y only), so
    no two boxes overlap afterwards (each move is upward, so the loop ends)."""
    p = p.copy()
    placed: list[int] = []
    for i in np.argsort(p[:, 1], kind="stable"):
        moved = True
        while moved:
            moved = False
            for j in placed:
                ox = hw[i] + hw[j] - abs(p[j, 0] - p[i, 0])
                oy = min(p[i, 1] + up[i], p[j, 1] + up[j]) - max(p[i, 1] - down[i], p[j, 1] - down[j])
                if ox > 1e-12 and oy > 1e-12:
                    p[i, 1] = p[j, 1] + up[j] + down[i] + 1e-9
                    moved = True
        placed.append(int(i))
    return p


# ----------------------------------------------------------------------------- map data
def _map_data(cmap, connections, place_room):
    """(rooms, {room: {cat: p}}, categories, connections, place_room, resolver) from a ConceptualMap or
    from a plain ``{room: {category: p}}`` / ``{room: Distribution}`` mapping."""
    if hasattr(cmap, "rooms") and hasattr(cmap, "category") and hasattr(cmap, "categories"):
        rooms = list(cmap.rooms)
        if not rooms:
            raise ValueError("plot_semantic_map: the conceptual map has no rooms")
        beliefs = {r: cmap.category(r).as_dict() for r in rooms}
        cats = list(cmap.categories)
        conns = [tuple(sorted(c)) for c in cmap.connections] if connections is None else list(connections)
        if place_room is None:
            place_room = {p: pl.room for p, pl in cmap.places.items() if pl.room is not None}
        resolver = getattr(cmap, "resolve_category", None)
    elif isinstance(cmap, Mapping):
        if not cmap:
            raise ValueError("plot_semantic_map: no rooms given")
        rooms = [str(r) for r in cmap]
        beliefs = {}
        cats: list[str] = []
        for r, dist in cmap.items():
            d = dist.as_dict() if hasattr(dist, "as_dict") else dist
            if not isinstance(d, Mapping) or not d:
                raise ValueError(f"plot_semantic_map: beliefs[{r!r}] must map categories to probabilities")
            beliefs[str(r)] = {str(c): float(p) for c, p in d.items()}
            cats.extend(c for c in beliefs[str(r)] if c not in cats)
        conns = list(connections or [])
        resolver = None
    else:
        raise ValueError(f"plot_semantic_map: expected a ConceptualMap or a {{room: {{category: p}}}} mapping, "
                         f"got {type(cmap).__name__}")
    for r, d in beliefs.items():
        vals = np.array(list(d.values()), dtype=float)
        if not np.all(np.isfinite(vals)) or np.any(vals < -1e-9) or not vals.sum() > 0:
            raise ValueError(f"plot_semantic_map: category distribution of room {r!r} is not a distribution: {d}")
    checked = []
    for i, c in enumerate(conns):
        c = tuple(c)
        if len(c) != 2:
            raise ValueError(f"plot_semantic_map: connections[{i}] must be a pair of rooms, got {c!r}")
        for r in c:
            if r not in beliefs:
                raise _did_you_mean("room", r, rooms, f"plot_semantic_map: connections[{i}]")
        checked.append(c)
    return rooms, beliefs, cats, checked, dict(place_room or {}), resolver


def _decimate(img: np.ndarray, max_px: int) -> np.ndarray:
    """Every k-th pixel so that neither side exceeds ``max_px`` (the extent is kept by the caller)."""
    k = max(1, math.ceil(max(img.shape) / max(int(max_px), 1)))
    return img[::k, ::k] if k > 1 else img


def _draw_background(ax, background, max_background_px: int = 1600) -> tuple[float, float, float, float] | None:
    """Draw the occupancy grid / map image; returns its extent (x0, x1, y0, y1) in metres."""
    if background is None:
        return None
    if hasattr(background, "log_odds") and hasattr(background, "extent"):  # OccupancyGrid
        prob = np.asarray(background.probabilities(), dtype=float)
        img = 1.0 - prob  # free white, occupied black, unknown grey
        img[np.asarray(background.unknown_mask())] = 0.8
        ext = tuple(float(v) for v in background.extent())
        img = _decimate(img, max_background_px)
        ax.imshow(img, cmap="gray", vmin=0.0, vmax=1.0, origin="lower", extent=ext, interpolation="nearest",
                  zorder=0)
        return ext  # type: ignore[return-value]
    if hasattr(background, "map_image") and hasattr(background, "resolution") and hasattr(background, "origin"):
        background = (background.map_image, background.resolution, background.origin)
    if isinstance(background, (tuple, list)) and len(background) == 3:
        image, resolution, origin = background
        img = np.asarray(image)
        if img.ndim == 3 and img.shape[2] in (3, 4):
            img = img[..., :3].mean(axis=2)
        if img.ndim != 2 or img.size == 0:
            raise ValueError(f"plot_semantic_map: background image must be a 2-D grey image, got shape {img.shape}")
        res = float(resolution)
        if not np.isfinite(res) or res <= 0:
            raise ValueError(f"plot_semantic_map: background resolution must be > 0 m/pixel, got {resolution!r}")
        try:
            ox, oy = float(origin[0]), float(origin[1])
        except (TypeError, IndexError, ValueError):
            raise ValueError(f"plot_semantic_map: background origin must be (x, y[, yaw]), got {origin!r}") from None
        h, w = img.shape
        ext = (ox, ox + w * res, oy, oy + h * res)
        img = _decimate(img, max_background_px)
        vmax = 255.0 if img.dtype.kind in "ui" or float(np.nanmax(img)) > 1.0 else 1.0
        ax.imshow(img, cmap="gray", vmin=0.0, vmax=vmax, origin="upper", extent=ext, interpolation="nearest",
                  zorder=0)
        return ext
    raise ValueError("plot_semantic_map: background must be an OccupancyGrid, an object with map_image / "
                     "resolution / origin (ColdGroundTruth) or a tuple (image, resolution, origin)")


def _pie_slices(dist: Mapping[str, float], top: int, min_fraction: float) -> list[tuple[str, float]]:
    """The ``top`` most probable categories with at least ``min_fraction``, the rest merged as "other"."""
    items = sorted(dist.items(), key=lambda kv: -kv[1])
    total = sum(p for _, p in items)
    items = [(c, p / total) for c, p in items]
    keep = [(c, p) for c, p in items[:top] if p >= min_fraction] or items[:1]
    kept = sum(p for _, p in keep)
    if 1.0 - kept > 1e-3:
        keep.append((_OTHER, 1.0 - kept))
    else:  # a remainder too thin to draw: spread over the shown slices
        keep = [(c, p / kept) for c, p in keep]
    return keep


def plot_semantic_map(
    cmap,
    room_positions: Mapping[str, Sequence[float]] | None = None,
    *,
    places_xy: Mapping[str, Sequence[float]] | None = None,
    place_room: Mapping[str, str] | None = None,
    room_polygons: Mapping[str, Any] | None = None,
    background=None,
    ground_truth: Mapping[str, str] | None = None,
    trajectory=None,
    connections: Iterable[Sequence[str]] | None = None,
    placeholders_xy: Mapping[str, Sequence[float]] | None = None,
    pie_radius: float | None = None,
    top_categories: int = 4,
    min_fraction: float = 0.03,
    title: str | None = None,
    figsize: tuple[float, float] | None = None,
    max_background_px: int = 1600,
    max_detailed_labels: int = 10,
    dpi: int = 120,
    path=None,
):
    """Fig. 6: the semantic map with a pie chart of the category distribution on every room.

    Args:
        cmap: a :class:`~semgraph.conceptual.ConceptualMap` (its posteriors are read with
            ``cmap.category(room)``, which runs inference if an input changed), or a plain mapping
            ``{room: {category: p}}`` / ``{room: Distribution}``.
        room_positions: ``{room: (x, y)}`` in metres, where the pie of each room is drawn. Rooms
            missing here are placed at the mean of their places (``places_xy``) or at the vertex
            mean of their polygon. Every key must be a room of the map.
        places_xy: ``{place: (x, y)}`` metres; drawn as circles coloured by room.
        place_room: ``{place: room}``; defaults to the map's own assignment (ConceptualMap).
        room_polygons: ``{room: (N, 2) vertices}`` metres; filled lightly in the room colour.
        background: an :class:`~semgraph.slam.occupancy_grid.OccupancyGrid`, an object with
            ``map_image`` / ``resolution`` / ``origin`` (e.g. :class:`~semgraph.datasets.cold.ColdGroundTruth`)
            or a tuple ``(image, resolution, origin)``: a grey image in map_server orientation (row 0
            is the *top*, highest y; 255 or 1.0 = free/white), metres per pixel, and the world
            ``(x, y[, yaw])`` of its lower-left corner.
        ground_truth: ``{room: category}``; drawn as a ring in the true category's colour and a
            label that is green when the MAP category is right and red (naming the truth) when wrong.
        trajectory: optional ``(T, 2)`` robot positions (m), drawn as a thin black line.
        connections: room pairs to link; defaults to the map's connections.
        placeholders_xy: ``{placeholder: (x, y)}`` metres (ConceptualMap only): each placeholder is
            drawn as a hollow square linked to its room, labelled with p(new room behind it) and the
            most likely category of that room (:meth:`ConceptualMap.placeholder_categories`).
        pie_radius: pie radius in metres; default 4 % of the drawn area's larger side.
        top_categories, min_fraction: each pie shows at most ``top_categories`` slices of at least
            ``min_fraction``; the remainder is one grey "other" slice.
        max_detailed_labels: with at most this many rooms each label also gives the MAP category and
            its probability; otherwise only the room name (and the truth when it is missed).
        max_background_px: larger background images are shown decimated (every k-th pixel) so that
            neither side exceeds this many pixels.
        path: if given, the figure is also written there as PNG (``dpi``).

    Returns the :class:`matplotlib.figure.Figure` (pyplot-free; nothing to close).

    Raises ValueError naming the offending key for unknown rooms or places, malformed
    coordinates, polygons, background or ground-truth labels, and for rooms without any position.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch, Polygon, Rectangle, Wedge

    rooms, beliefs, cats, conns, place_room, resolver = _map_data(cmap, connections, place_room)
    room_set = set(rooms)
    where = "plot_semantic_map"
    if top_categories < 1:
        raise ValueError(f"{where}: top_categories must be >= 1, got {top_categories}")
    if not 0.0 <= min_fraction < 1.0:
        raise ValueError(f"{where}: min_fraction must lie in [0, 1), got {min_fraction}")

    # ---- inputs
    pos: dict[str, tuple[float, float]] = {}
    for r, xy in (room_positions or {}).items():
        if r not in room_set:
            raise _did_you_mean("room", r, rooms, f"{where}: room_positions")
        pos[r] = _xy(xy, f"{where}: room_positions[{r!r}]")
    pxy: dict[str, tuple[float, float]] = {}
    for p, xy in (places_xy or {}).items():
        pxy[str(p)] = _xy(xy, f"{where}: places_xy[{p!r}]")
    known_places = set(getattr(cmap, "places", {}) or {}) | set(place_room)
    if hasattr(cmap, "places"):
        for p in pxy:
            if p not in known_places:
                raise _did_you_mean("place", p, known_places, f"{where}: places_xy")
    for p, r in place_room.items():
        if r is not None and r not in room_set:
            raise _did_you_mean("room", r, rooms, f"{where}: place_room[{p!r}]")
    polys: dict[str, np.ndarray] = {}
    for r, poly in (room_polygons or {}).items():
        if r not in room_set:
            raise _did_you_mean("room", r, rooms, f"{where}: room_polygons")
        polys[r] = _polygon(poly, f"{where}: room_polygons[{r!r}]")
    gt: dict[str, str] = {}
    for r, label in (ground_truth or {}).items():
        if r not in room_set:
            raise _did_you_mean("room", r, rooms, f"{where}: ground_truth")
        gt[r] = _resolve_label(str(label), cats, resolver, f"{where}: ground_truth[{r!r}]")
    traj = None
    if trajectory is not None:
        traj = np.asarray(trajectory, dtype=float)
        if traj.ndim != 2 or traj.shape[1] < 2 or not np.all(np.isfinite(traj[:, :2])):
            raise ValueError(f"{where}: trajectory must be a (T, 2) array of finite positions in metres, "
                             f"got shape {traj.shape}")
        traj = traj[:, :2]
    phs: dict[str, tuple[float, float]] = {}
    if placeholders_xy:
        known = getattr(cmap, "placeholders", None)
        if known is None or not hasattr(cmap, "placeholder_categories"):
            raise ValueError(f"{where}: placeholders_xy needs a ConceptualMap (with placeholders), not plain beliefs")
        for h, xy in placeholders_xy.items():
            if h not in known:
                raise _did_you_mean("placeholder", h, known, f"{where}: placeholders_xy")
            phs[str(h)] = _xy(xy, f"{where}: placeholders_xy[{h!r}]")
    for r in rooms:  # fallback positions
        if r in pos:
            continue
        mine = [pxy[p] for p, rr in place_room.items() if rr == r and p in pxy]
        if mine:
            pos[r] = tuple(np.mean(np.array(mine), axis=0))  # type: ignore[assignment]
        elif r in polys:
            pos[r] = tuple(polys[r].mean(axis=0))  # type: ignore[assignment]
    missing = [r for r in rooms if r not in pos]
    if missing:
        raise ValueError(f"{where}: no position for room(s) {', '.join(map(repr, missing))}: give room_positions, "
                         f"places_xy of their places or room_polygons")

    # ---- extent & sizes
    pts = [np.array(list(pos.values()))]
    pts += [np.array(list(pxy.values()))] if pxy else []
    pts += list(polys.values())
    pts += [np.array(list(phs.values()))] if phs else []
    if traj is not None and len(traj):
        pts.append(traj)
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    fig = _new_figure(figsize or (11.0, 8.5))
    ax = fig.add_axes((0.05, 0.06, 0.68, 0.88))
    _draw_background(ax, background, max_background_px)  # the view is fitted to the map content
    span = float(max(hi[0] - lo[0], hi[1] - lo[1], 1.0))
    if pie_radius is not None:
        radius = float(pie_radius)
    else:
        radius = 0.04 * span
        centres = np.array([pos[r] for r in rooms])
        if len(centres) > 1:  # keep neighbouring pies apart
            d = np.linalg.norm(centres[:, None, :] - centres[None, :, :], axis=2)
            np.fill_diagonal(d, np.inf)
            nearest = d.min(axis=1)
            nearest = nearest[np.isfinite(nearest) & (nearest > 0)]
            if len(nearest):  # most rooms (3 in 4) keep their pie clear of the nearest one
                radius = min(radius, 0.45 * float(np.quantile(nearest, 0.25)))
        radius = max(radius, 0.008 * span)
    if not radius > 0:
        raise ValueError(f"{where}: pie_radius must be > 0 metres, got {pie_radius!r}")
    rcol = _room_colours(rooms)
    ccol = category_colours(cats)
    detailed = len(rooms) <= max_detailed_labels

    # ---- layers: polygons, trajectory, connections, places, pies
    for r, poly in polys.items():
        ax.add_patch(Polygon(poly, closed=True, facecolor=(*rcol[r], 0.25), edgecolor=(*rcol[r], 0.9), lw=1.2,
                             zorder=1))
    if traj is not None and len(traj) > 1:
        ax.plot(traj[:, 0], traj[:, 1], color="black", lw=0.8, alpha=0.8, zorder=2)
    for a, b in conns:
        (xa, ya), (xb, yb) = pos[a], pos[b]
        ax.plot([xa, xb], [ya, yb], color="0.2", lw=1.5, ls="--", zorder=3)
    for p, (x, y) in pxy.items():
        r = place_room.get(p)
        ax.add_patch(Circle((x, y), radius * 0.22, facecolor=rcol.get(r, "white"),
                            edgecolor="0.15", lw=0.6, zorder=4))
    for h, (x, y) in phs.items():
        room = cmap.placeholders[h].room
        p_room = cmap.placeholder_room_probability(h)
        best, p_best = max(cmap.placeholder_categories(h).items(), key=lambda kv: kv[1])
        ax.plot([pos[room][0], x], [pos[room][1], y], color="0.35", lw=1.0, ls=":", zorder=3)
        side = radius * 0.7
        ax.add_patch(Rectangle((x - side / 2, y - side / 2), side, side, facecolor="white", edgecolor=ccol[best],
                               lw=2.0, zorder=6))
        ax.text(x, y - side, f"{h}\np(room) {p_room:.2f}\n{best} {p_best:.2f}", ha="center", va="top",
                fontsize=8, color="0.2", zorder=7)
    # ---- pies and labels: move them apart where they would overlap, with a leader line to the room
    label_fs = 8
    labels: dict[str, str] = {}
    for r in rooms:
        map_cat = max(beliefs[r].items(), key=lambda kv: kv[1])[0]
        labels[r] = f"{r}\n{map_cat} {beliefs[r][map_cat]:.2f}" if detailed else r
        if r in gt and gt[r] != map_cat:
            labels[r] += f"\ntruth: {gt[r]}"
    ax_w_in, ax_h_in = 0.68 * fig.get_figwidth(), 0.88 * fig.get_figheight()
    view = np.maximum(hi - lo + 2 * radius * 2.5, 1e-9)
    m_per_pt = float(max(view[0] / ax_w_in, view[1] / ax_h_in)) / 72.0
    n_lines = np.array([labels[r].count("\n") + 1 for r in rooms], dtype=float)
    width = np.array([max(len(t) for t in labels[r].split("\n")) for r in rooms], dtype=float)
    half_w = np.maximum(1.25 * radius, (width * 0.56 * label_fs + 6) * m_per_pt / 2)
    down = 1.3 * radius + (n_lines * 1.2 * label_fs + 5) * m_per_pt
    anchor = np.array([pos[r] for r in rooms], dtype=float)
    spread = spread_boxes(anchor, half_w, np.full(len(rooms), 1.25 * radius), down)
    centre = {r: (float(spread[i, 0]), float(spread[i, 1])) for i, r in enumerate(rooms)}
    for i, r in enumerate(rooms):
        if np.hypot(*(spread[i] - anchor[i])) > 0.3 * radius:
            ax.plot([anchor[i, 0], spread[i, 0]], [anchor[i, 1], spread[i, 1]], color=rcol[r], lw=1.2, zorder=5)
            ax.add_patch(Circle(tuple(anchor[i]), radius * 0.3, facecolor=rcol[r], edgecolor="0.15", lw=0.6,
                                zorder=5))
    lo = np.minimum(lo, (spread - np.stack([half_w, down], axis=1)).min(axis=0) + 2.5 * radius)
    hi = np.maximum(hi, (spread + half_w[:, None]).max(axis=0) - 2.5 * radius)

    shown: list[str] = []
    has_other = False
    for r in rooms:
        x, y = centre[r]
        angle = 90.0
        for c, frac in _pie_slices(beliefs[r], top_categories, min_fraction):
            has_other |= c == _OTHER
            if c != _OTHER and c not in shown:
                shown.append(c)
            col = OTHER_COLOUR if c == _OTHER else ccol[c]
            sweep = 360.0 * frac
            if frac >= 1.0 - 1e-9:
                ax.add_patch(Circle((x, y), radius, facecolor=col, edgecolor="white", lw=0.8, zorder=6))
            else:
                ax.add_patch(Wedge((x, y), radius, angle, angle + sweep, facecolor=col, edgecolor="white", lw=0.8,
                                   zorder=6))
            angle += sweep
        map_cat = max(beliefs[r].items(), key=lambda kv: kv[1])[0]
        colour = "black"
        if r in gt:
            ax.add_patch(Circle((x, y), radius * 1.18, facecolor="none", edgecolor=ccol[gt[r]], lw=3.0, zorder=6))
            colour = "darkgreen" if gt[r] == map_cat else "firebrick"
            if gt[r] not in shown:
                shown.append(gt[r])
        # the label's frame has the room's colour: the same colour as its place dots
        ax.text(x, y - radius * 1.3, labels[r], ha="center", va="top", fontsize=label_fs, color=colour, zorder=7,
                bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "edgecolor": rcol[r], "lw": 1.5,
                      "alpha": 0.9})
    pad = radius * 2.5
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad * 1.6, hi[1] + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or "Semantic map: room category distributions")

    order = [c for c in cats if c in shown]
    handles = [Patch(facecolor=ccol[c], edgecolor="white", label=c) for c in order]
    if has_other:
        handles.append(Patch(facecolor=OTHER_COLOUR, edgecolor="white", label="other categories"))
    if gt:
        handles.append(Line2D([], [], marker="o", ls="none", markersize=11, markerfacecolor="none",
                              markeredgecolor="0.3", markeredgewidth=2.5, label="ring: ground truth"))
    if conns:
        handles.append(Line2D([], [], color="0.2", ls="--", lw=1.5, label="connected rooms"))
    if traj is not None:
        handles.append(Line2D([], [], color="black", lw=0.8, label="trajectory"))
    if pxy:
        handles.append(Line2D([], [], marker="o", ls="none", markerfacecolor="0.7", markeredgecolor="0.15",
                              label="places (colour = room,\nas the room label's frame)"))
        handles.append(Line2D([], [], color="0.5", lw=1.2, marker="o", markersize=4, markevery=[0],
                              label="pie moved off its room:\nline to the room's centre"))
    if phs:
        handles.append(Line2D([], [], marker="s", ls="none", markerfacecolor="white", markeredgecolor="0.3",
                              markeredgewidth=2.0, label="placeholder (edge = likely category)"))
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.75, 0.94), fontsize=9, frameon=False,
               title="room category", title_fontsize=10)
    _save(fig, path, dpi)
    return fig


# ----------------------------------------------------------------------------- history
def _events(history) -> list[dict]:
    """Normalise a history (HistoryEvent list, JSON dicts, or a ConceptualMap) to plain dicts."""
    if hasattr(history, "history") and not isinstance(history, (list, tuple)):
        history = history.history
    if isinstance(history, (str, bytes)) or not isinstance(history, Iterable):
        raise ValueError(f"history must be a list of inference events, got {type(history).__name__}")
    events = list(history)
    if events and all(isinstance(e, Mapping) and "changes" in e and "rooms" not in e for e in events):
        # a version-2 map file's history (deltas): rebuild every event's full beliefs
        from semgraph.conceptual.history import BeliefHistory

        rebuilt = BeliefHistory()
        for i, e in enumerate(events):
            changes = dict(e["changes"])
            changes.update({r: None for r in e.get("removed", ())})
            rebuilt.record(e.get("time", 0.0), e.get("trigger", ""), changes, e.get("index", i))
        events = list(rebuilt)
    if not events:
        raise ValueError("history is empty: run ConceptualMap.infer() (with record=True) to record inference "
                         "events before plotting the belief evolution")
    out = []
    for i, e in enumerate(events):
        if isinstance(e, Mapping):
            d = dict(e)
        elif hasattr(e, "rooms"):
            d = {"index": getattr(e, "index", i), "trigger": getattr(e, "trigger", ""), "rooms": e.rooms}
        else:
            raise ValueError(f"history[{i}]: expected a HistoryEvent or a mapping, got {type(e).__name__}")
        rooms = d.get("rooms")
        if not isinstance(rooms, Mapping):
            raise ValueError(f"history[{i}].rooms: expected a mapping {{room: beliefs}}, got {type(rooms).__name__}")
        for r, b in rooms.items():
            if not isinstance(b, Mapping) or not isinstance(b.get("category"), Mapping) or not b["category"]:
                raise ValueError(f"history[{i}].rooms[{r!r}].category: expected a mapping {{category: p}}")
            for key in ("properties", "objects"):
                if key in b and not isinstance(b[key], Mapping):
                    raise ValueError(f"history[{i}].rooms[{r!r}].{key}: expected a mapping")
        out.append({"index": int(d.get("index", i)), "trigger": str(d.get("trigger", "")), "rooms": rooms})
    return out


def _ordered_union(seqs: Iterable[Iterable[str]]) -> list[str]:
    out: list[str] = []
    seen: set[str] = set()
    for s in seqs:
        for x in s:
            if x not in seen:
                seen.add(x)
                out.append(x)
    return out


def belief_table(history, room: str, kind: str = "category", name: str | None = None):
    """The matrix behind one panel of Fig. 7.

    ``kind`` is ``"category"`` (rows: categories), ``"property"`` with ``name`` a property (rows: its
    values) or ``"objects"`` (rows: object classes, P(present)). Returns ``(row_labels,
    event_indices, matrix)`` with ``matrix`` of shape ``(len(row_labels), len(event_indices))``
    holding probabilities, NaN where the room (or the value) is absent from an event. Only events
    in which the room exists are columns.
    """
    events = _events(history)
    rooms = _ordered_union(e["rooms"] for e in events)
    if room not in rooms:
        raise _did_you_mean("room", room, rooms, "belief_table")
    cols = [e for e in events if room in e["rooms"]]
    if kind == "property":
        props = _ordered_union(e["rooms"][room].get("properties", {}) for e in cols)
        if name not in props:
            raise _did_you_mean("property", name, props, f"belief_table: room {room!r}")
    elif kind not in ("category", "objects"):
        raise ValueError(f"belief_table: kind must be 'category', 'property' or 'objects', got {kind!r}")
    labels = _ordered_union(_panel_values(e["rooms"][room], kind, name) for e in cols)
    idx, mat = _room_matrix(cols, room, kind, name, labels)
    return labels, idx, mat


def _panel_values(beliefs: Mapping, kind: str, name: str | None) -> Mapping:
    if kind == "category":
        return beliefs["category"]
    if kind == "property":
        return beliefs.get("properties", {}).get(name, {})
    return beliefs.get("objects", {})


def _room_matrix(events: list[dict], room: str, kind: str, name: str | None, labels: Sequence[str]):
    """(event indices, (len(labels), n) probabilities) over the events in which ``room`` exists; NaN
    where a label is missing."""
    cols = [e for e in events if room in e["rooms"]]
    mat = np.full((len(labels), len(cols)), np.nan)
    for j, e in enumerate(cols):
        d = _panel_values(e["rooms"][room], kind, name)
        for i, lab in enumerate(labels):
            if lab in d:
                mat[i, j] = float(d[lab])
    return [e["index"] for e in cols], mat


def significant_columns(matrix: np.ndarray, min_change: float) -> list[int]:
    """Columns of ``matrix`` (rows: probabilities, columns: events; NaN = absent) that differ from
    the last kept column by more than ``min_change`` (max absolute change, NaN <-> number counts as
    a change); the first and last columns are always kept. ``min_change = 0`` keeps every column."""
    n = matrix.shape[1]
    if n == 0:
        return []
    if min_change <= 0.0:
        return list(range(n))
    keep = [0]
    ref = matrix[:, 0]
    for j in range(1, n):
        col = matrix[:, j]
        nan_diff = np.isnan(col) != np.isnan(ref)
        both = ~np.isnan(col) & ~np.isnan(ref)
        if np.any(nan_diff) or (np.any(both) and float(np.max(np.abs(col[both] - ref[both]))) > min_change):
            keep.append(j)
            ref = col
    if keep[-1] != n - 1:
        keep.append(n - 1)
    return keep


def _select(requested, available: list[str], kind: str, where: str) -> list[str]:
    if requested is None:
        return list(available)
    out = []
    for x in requested:
        if x not in available:
            raise _did_you_mean(kind, x, available, where)
        if x not in out:
            out.append(x)
    return out


def _short(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 1] + "\u2026"


def plot_belief_evolution(
    history,
    *,
    ground_truth: Mapping[str, str] | None = None,
    rooms: Sequence[str] | None = None,
    objects: Sequence[str] | None = None,
    properties: Sequence[str] | None = None,
    style: str = "heatmap",
    min_change: float | None = None,
    max_columns: int = 4,
    show_triggers: bool | None = None,
    title: str | None = None,
    dpi: int = 110,
    path=None,
):
    """Fig. 7: the development of every room's beliefs over the inference events.

    Args:
        history: :attr:`ConceptualMap.history` (a list of ``HistoryEvent``), the ``"history"`` list
            of a map JSON file, or the map itself. Events are columns, x = event index.
        ground_truth: ``{room: category}``; the true category's row is boxed with a thick dashed
            line (heat map) or drawn as a thick dashed line (lines), and the room's title says
            whether the final MAP category is right.
        rooms: rooms to show, in this order (default: all, by first appearance).
        objects, properties: object classes / properties to show (default all; ``[]`` hides the
            panel).
        style: ``"heatmap"`` -- the paper's cells (darker = more probable, white dots = MAP value;
            for objects, a dot where P(present) > 0.5) -- or ``"lines"`` -- stacked category
            probabilities and one line per property value / object.
        min_change: per room, only events that moved one of its shown beliefs by more than this
            (max absolute change since the last shown event) are columns -- the paper's
            significant-change events seen from that room; the first and last events are always
            shown. Default: 0.02 for histories longer than 60 events, else 0 (every event).
            Tick labels are the true event indices, so columns may skip indices.
        max_columns: rooms per row of the figure grid.
        show_triggers: list "event index: trigger" under the plots (default: when <= 40 events).
        path: if given, the figure is also written there as PNG (``dpi``).

    Each room's panels only span the events in which the room exists (a room added later starts
    later; a merged room stops). Returns the :class:`matplotlib.figure.Figure`.

    Raises ValueError for an empty or malformed history (naming ``history[i]...``), and for
    unknown rooms, objects, properties, ground-truth rooms or categories.
    """
    from matplotlib import colormaps
    from matplotlib.gridspec import GridSpec
    from matplotlib.patches import Patch, Rectangle

    where = "plot_belief_evolution"
    events = _events(history)
    if style not in ("heatmap", "lines"):
        raise ValueError(f"{where}: style must be 'heatmap' or 'lines', got {style!r}")
    if max_columns < 1:
        raise ValueError(f"{where}: max_columns must be >= 1, got {max_columns}")
    all_rooms = _ordered_union(e["rooms"] for e in events)
    if not all_rooms:
        raise ValueError(f"{where}: no event of the history has any room")
    sel_rooms = _select(rooms, all_rooms, "room", f"{where}: rooms")
    if not sel_rooms:
        raise ValueError(f"{where}: rooms is empty")
    room_beliefs = [b for e in events for b in e["rooms"].values()]
    all_cats = _ordered_union(b["category"] for b in room_beliefs)
    all_props = _ordered_union(b.get("properties", {}) for b in room_beliefs)
    all_objs = _ordered_union(b.get("objects", {}) for b in room_beliefs)
    sel_props = _select(properties, all_props, "property", f"{where}: properties")
    sel_objs = _select(objects, all_objs, "object", f"{where}: objects")
    gt: dict[str, str] = {}
    for r, label in (ground_truth or {}).items():
        if r not in all_rooms:
            raise _did_you_mean("room", r, all_rooms, f"{where}: ground_truth")
        gt[r] = _resolve_label(str(label), all_cats, None, f"{where}: ground_truth[{r!r}]")
    ccol = category_colours(all_cats)
    used_cats = [c for c in all_cats if c in gt.values() or any(
        float(e["rooms"][r]["category"].get(c, 0.0)) >= 0.02 for e in events for r in sel_rooms if r in e["rooms"])]

    # panels per room: (kind, name, labels)
    prop_values = {k: _ordered_union(b.get("properties", {}).get(k, {}) for b in room_beliefs) for k in sel_props}
    panels: list[tuple[str, str | None, list[str]]] = [("category", None, all_cats)]
    panels += [("property", k, prop_values[k]) for k in sel_props if prop_values[k]]
    if sel_objs:
        panels.append(("objects", None, sel_objs))
    heights = [max(len(lab), 2) if style == "heatmap" else 4.0 for _, _, lab in panels]
    if style == "lines":
        heights[0] = 6.0

    n_cols = min(max_columns, len(sel_rooms))
    n_grid_rows = math.ceil(len(sel_rooms) / n_cols)
    if min_change is None:
        min_change = 0.02 if len(events) > 60 else 0.0
    if not 0.0 <= float(min_change) < 1.0:
        raise ValueError(f"{where}: min_change must lie in [0, 1), got {min_change}")
    room_data: dict[str, tuple[list[int], list[np.ndarray]]] = {}
    for r in sel_rooms:
        mats = []
        for kind, name, labels in panels:
            idx, full = _room_matrix(events, r, kind, name, labels)
            mats.append(full)
        keep = significant_columns(np.vstack(mats), float(min_change))
        room_data[r] = ([idx[j] for j in keep], [m[:, keep] for m in mats])
    n_ev = {r: len(room_data[r][0]) for r in sel_rooms}
    # the time axis is compressed when some room skips events (columns are not consecutive event indices)
    compressed = any(np.any(np.diff(room_data[r][0]) > 1) for r in sel_rooms if len(room_data[r][0]) > 1)
    col_w = min(1.4 + 0.2 * max(max(n_ev.values()), 6), 7.5)  # inches per room column
    row_unit = 0.19 if style == "heatmap" else 0.32
    block_h = row_unit * sum(heights) + 0.42 * (len(panels) - 1) + 0.25  # one room's panels (inches)
    gap_h = 1.25  # x label of a grid row + the (two-line) titles of the next one
    show_triggers = len(events) <= 40 if show_triggers is None else bool(show_triggers)
    trig_lines = [f"{e['index']}: {_short(e['trigger'], 70)}" for e in events] if show_triggers else []
    trig_cols = max(1, min(3, int((2.4 + col_w * n_cols) // 6.0)))
    trig_rows = math.ceil(len(trig_lines) / trig_cols) if trig_lines else 0
    trig_h = 0.2 * trig_rows + (0.5 if trig_lines else 0.0)
    fig_w = 2.4 + col_w * n_cols
    fig_h = block_h * n_grid_rows + gap_h * (n_grid_rows - 1) + trig_h + 1.9
    fig = _new_figure((fig_w, fig_h))
    top = 1.0 - 1.25 / fig_h
    bottom = (trig_h + 0.75) / fig_h
    outer = GridSpec(n_grid_rows, n_cols, figure=fig, left=2.2 / fig_w, right=1.0 - 0.15 / fig_w, top=top,
                     bottom=bottom, hspace=gap_h / block_h, wspace=0.14)
    greys = colormaps["Greys"].with_extremes(bad=(1.0, 1.0, 0.85))
    final_map: dict[str, str] = {}

    for k, r in enumerate(sel_rooms):
        gr, gc = divmod(k, n_cols)
        inner = outer[gr, gc].subgridspec(len(panels), 1, height_ratios=heights, hspace=0.42)
        first_ax = None
        for pi, (kind, name, labels) in enumerate(panels):
            ax = fig.add_subplot(inner[pi, 0], sharex=first_ax)
            first_ax = first_ax or ax
            idx, full = room_data[r][0], room_data[r][1][pi]
            x = np.arange(len(idx))
            if kind == "category" and len(idx):
                last = full[:, -1]
                if np.any(np.isfinite(last)):
                    final_map[r] = labels[int(np.nanargmax(last))]
            if style == "heatmap":
                ax.imshow(full, cmap=greys, vmin=0.0, vmax=1.0, aspect="auto", interpolation="nearest",
                          extent=(-0.5, len(idx) - 0.5, len(labels) - 0.5, -0.5))
                if kind == "objects":
                    rows_, cols_ = np.nonzero(np.nan_to_num(full, nan=0.0) > 0.5)
                elif len(idx) and full.size:
                    ok = np.any(np.isfinite(full), axis=0)
                    cols_ = np.nonzero(ok)[0]
                    rows_ = np.array([int(np.nanargmax(full[:, j])) for j in cols_], dtype=int)
                else:
                    rows_ = cols_ = np.zeros(0, dtype=int)
                dot = float(np.clip(9.0 * 40.0 / max(len(idx), 1), 1.0, 9.0))  # smaller dots in narrow cells
                ax.scatter(cols_, rows_, s=dot, c="white", edgecolors="0.45", linewidths=0.4 if dot > 3 else 0.0,
                           zorder=3)
                if kind == "category" and r in gt:
                    i = labels.index(gt[r])
                    ax.add_patch(Rectangle((-0.5, i - 0.5), len(idx), 1.0, fill=False, ls="--", lw=2.0,
                                           edgecolor="tab:red", zorder=4, clip_on=False))
                ax.set_yticks(range(len(labels)))
                ax.set_ylim(len(labels) - 0.5, -0.5)
                for j in np.nonzero(np.diff(np.asarray(idx)) > 1)[0]:  # skipped events: a thin gap marker
                    ax.axvline(j + 0.5, color="tab:blue", lw=0.8, alpha=0.6, zorder=2)
            else:
                if kind == "category":
                    data = np.nan_to_num(full, nan=0.0)
                    xs = x if len(x) > 1 else np.array([-0.4, 0.4])
                    data = data if len(x) > 1 else np.repeat(data, 2, axis=1)
                    ax.stackplot(xs, data, colors=[ccol[c] for c in labels], labels=labels)
                    if r in gt:
                        ax.plot(xs, data[labels.index(gt[r])], color="black", ls="--", lw=2.2, zorder=4)
                    ax.set_ylim(0.0, 1.0)
                    if gc == n_cols - 1 or k == len(sel_rooms) - 1:
                        ax.legend(handles=[Patch(facecolor=ccol[c], label=c) for c in reversed(used_cats)], fontsize=FONT,
                                  loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
                else:
                    cm = colormaps["tab10"]
                    for i, lab in enumerate(labels):
                        ax.plot(x, full[i], marker="o", ms=2.5, lw=1.2, color=cm(i % 10), label=lab)
                    ax.set_ylim(-0.03, 1.03)
                    if gc == n_cols - 1 or k == len(sel_rooms) - 1:
                        ax.legend(fontsize=FONT, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
                ax.set_xlim(-0.5, max(len(idx) - 0.5, 0.5))
                ax.grid(alpha=0.3, lw=0.5)
            # labels
            section = {"category": "category", "property": str(name), "objects": "P(object)"}[kind]
            if gc == 0:
                if style == "heatmap":
                    ax.set_yticklabels(labels, fontsize=FONT)
                    if kind == "category":
                        for tick, lab in zip(ax.get_yticklabels(), labels):
                            tick.set_color(tuple(0.75 * np.asarray(ccol[lab])))
                ax.set_ylabel(section, fontsize=FONT + 1, rotation=0 if style == "heatmap" else 90, ha="right",
                              va="center", labelpad=78 if style == "heatmap" else 4)
            elif style == "heatmap":
                ax.set_yticklabels([])
            ax.tick_params(axis="both", labelsize=FONT, length=2)
            if style == "lines" and gc != 0:
                ax.set_yticklabels([])
            step = max(1, math.ceil(len(idx) / max(2, int(col_w / 0.45))))
            ax.set_xticks(x[::step])
            if pi == len(panels) - 1:
                ax.set_xticklabels([str(v) for v in idx[::step]], fontsize=FONT)
                ax.set_xlabel("inference event" + (" (compressed)" if compressed else ""), fontsize=FONT + 1)
            else:
                ax.tick_params(axis="x", labelbottom=False)
            if pi == 0:
                head = r if r not in final_map else f"{r}: {final_map[r]}"
                colour = "black"
                if r in gt:
                    ok = final_map.get(r) == gt[r]
                    head += "" if ok else f"\n(truth: {gt[r]})"
                    colour = "darkgreen" if ok else "firebrick"
                ax.set_title(head, fontsize=FONT + 2, color=colour)
    if trig_lines:
        per = trig_rows
        for c in range(trig_cols):
            chunk = trig_lines[c * per:(c + 1) * per]
            if chunk:
                fig.text(0.02 + c * 0.96 / trig_cols, (trig_h - 0.15) / fig_h, "\n".join(chunk), fontsize=FONT,
                         va="top", ha="left", family="monospace")
        fig.text(0.02, (trig_h - 0.05) / fig_h, "events (index: trigger)", fontsize=FONT + 1, va="bottom", ha="left")
    note = ("darker = more probable, white dots = MAP value" if style == "heatmap" else
            "stacked category probabilities; one line per value / object")
    if gt:
        note += "; dashed = ground-truth category"
    if compressed:
        note += (f"\ncompressed time axis: per room only the events that changed its beliefs by more than "
                 f"{float(min_change):g} are columns (ticks = event index; blue line = events skipped)")
    fig.suptitle(f"{title or 'Belief evolution over inference events'}\n", fontsize=FONT + 4, y=1.0 - 0.08 / fig_h,
                 va="top")
    fig.text(0.5, 1.0 - 0.45 / fig_h, note, fontsize=FONT, ha="center", va="top", color="0.3")
    _save(fig, path, dpi)
    return fig
