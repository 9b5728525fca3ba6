"""Laser scans of a *stretched* building: training data for shape / size models that carry to new buildings.

A model trained on one building's scans learns that building's room sizes and proportions.  To show it
other proportions without inventing rooms, the real map is stretched by a linear map ``T`` (metres ->
metres, ``det T > 0``; here an axis-aligned stretch ``diag(s_long, s_short)`` along a room's own axes).
Straight lines stay straight and a point is visible from the robot in the stretched world exactly when
its pre-image is visible in the real one, so the stretched scan is the real scan's end points mapped by
``T`` (seen from the mapped robot position, same heading) and re-sampled at the scanner's beam angles;
the room's label comes from its stretched outline.  Approximations: the ray between two neighbouring
end points is intersected with the straight segment joining their images (exact on a wall, off by up
to a beam spacing at a corner); between a return and a no-return end point the beam copies the
angularly nearer one; beams without a return stay without one, and a return beyond ``max_range``
after stretching becomes "no return".

Conventions: ``ranges`` ``(n, m)`` metres (NaN, inf, ``<= 0`` or ``>= max_range``: no return), ``angles``
``(m,)`` radians relative to the heading (strictly increasing, one full turn), ``heading`` ``(n,)``
radians in the map frame, transforms ``(n, 2, 2)`` acting on map-frame vectors.

>>> import numpy as np
>>> a = np.linspace(-np.pi, np.pi, 8, endpoint=False)
>>> r = np.full((1, 8), 2.0)                      # a circle of radius 2 m around the robot
>>> out = stretch_scans(r, a, np.zeros(1), np.eye(2)[None] * 1.5, max_range=10.0)
>>> np.round(out, 6).tolist()                     # an isotropic stretch scales every range
[[3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0]]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ScanStretch", "ScanStretchError", "room_axis_angles", "stretch_polygon", "stretch_scans",
           "stretch_transforms", "stretched_copies"]


class ScanStretchError(ValueError):
    """Bad input to the scan-stretching functions (message names the argument)."""


def _check(ranges, angles, heading, transforms, max_range):
    r = np.asarray(ranges, dtype=float)
    a = np.asarray(angles, dtype=float)
    h = np.asarray(heading, dtype=float)
    t = np.asarray(transforms, dtype=float)
    if r.ndim != 2 or r.shape[0] == 0 or r.shape[1] < 3:
        raise ScanStretchError(f"ranges must be (n_scans, n_beams) with n_beams >= 3, got shape {r.shape}")
    n, m = r.shape
    if a.shape != (m,) or not np.all(np.isfinite(a)) or np.any(np.diff(a) <= 0):
        raise ScanStretchError(f"angles must be {m} finite, strictly increasing radians, got shape {a.shape}")
    if a[-1] - a[0] >= 2 * np.pi or a[-1] - a[0] < 2 * np.pi * (1 - 2.0 / m):
        raise ScanStretchError("angles must span one full turn (a 360 degree scan) to be re-sampled")
    if h.shape != (n,) or not np.all(np.isfinite(h)):
        raise ScanStretchError(f"heading must be {n} finite radians (one per scan), got shape {h.shape}")
    if t.shape != (n, 2, 2) or not np.all(np.isfinite(t)):
        raise ScanStretchError(f"transforms must be finite (n_scans, 2, 2) = ({n}, 2, 2) matrices, got shape {t.shape}")
    det = t[:, 0, 0] * t[:, 1, 1] - t[:, 0, 1] * t[:, 1, 0]
    bad = np.flatnonzero(det <= 0)
    if bad.size:
        raise ScanStretchError(f"transform {int(bad[0])} has determinant {det[bad[0]]:g}: it must keep orientation (> 0)")
    if not (np.isfinite(max_range) and max_range > 0):
        raise ScanStretchError(f"max_range must be a positive number of metres, got {max_range}")
    return r, a, h, t


def stretch_scans(ranges, angles, heading, transforms, max_range: float) -> np.ndarray:
    """``(n, m)`` ranges (metres) of the same scans in the world stretched by ``transforms`` (see module).

    Beams without a return (input, or beyond ``max_range`` after stretching) come back as ``max_range``.
    """
    r, a, h, t = _check(ranges, angles, heading, transforms, max_range)
    n, m = r.shape
    valid = np.isfinite(r) & (r > 0) & (r < max_range)
    r = np.where(valid, r, max_range)
    c, s = np.cos(h)[:, None], np.sin(h)[:, None]
    # robot-frame -> map-frame vectors, stretched, back to the robot frame (same heading)
    lx, ly = r * np.cos(a)[None, :], r * np.sin(a)[None, :]
    mx, my = c * lx - s * ly, s * lx + c * ly
    sx = t[:, 0, 0, None] * mx + t[:, 0, 1, None] * my
    sy = t[:, 1, 0, None] * mx + t[:, 1, 1, None] * my
    px, py = c * sx + s * sy, -s * sx + c * sy
    # a linear map with det > 0 keeps the cyclic order of the end points: re-sample by angle
    ang = np.mod(np.arctan2(py, px) - a[0], 2 * np.pi)
    order = np.argsort(ang, axis=1, kind="stable")
    take = np.take_along_axis
    ang, px, py, valid = take(ang, order, 1), take(px, order, 1), take(py, order, 1), take(valid, order, 1)
    ang = np.concatenate([ang[:, -1:] - 2 * np.pi, ang, ang[:, :1] + 2 * np.pi], axis=1)
    px = np.concatenate([px[:, -1:], px, px[:, :1]], axis=1)
    py = np.concatenate([py[:, -1:], py, py[:, :1]], axis=1)
    valid = np.concatenate([valid[:, -1:], valid, valid[:, :1]], axis=1)
    target = a - a[0]
    k = np.empty((n, m), dtype=int)
    for i in range(n):  # searchsorted has no row-wise form; m log m per scan
        k[i] = np.searchsorted(ang[i], target, side="right") - 1
    k = np.clip(k, 0, m)
    rows = np.arange(n)[:, None]
    x1, y1, x2, y2 = px[rows, k], py[rows, k], px[rows, k + 1], py[rows, k + 1]
    ux, uy = np.cos(a)[None, :], np.sin(a)[None, :]
    ex, ey = x2 - x1, y2 - y1
    den = ux * ey - uy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        dist = (x1 * ey - y1 * ex) / den
    r1, r2 = np.hypot(x1, y1), np.hypot(x2, y2)
    lo, hi = np.minimum(r1, r2), np.maximum(r1, r2)
    dist = np.where(np.isfinite(dist) & (dist > 0), np.clip(dist, lo, hi), 0.5 * (lo + hi))
    v1, v2 = valid[rows, k], valid[rows, k + 1]
    # a beam between a return and a no-return end point takes its angularly nearer neighbour's
    a1, a2 = ang[rows, k], ang[rows, k + 1]
    near_first = (target[None, :] - a1) <= (a2 - target[None, :])
    near_valid = np.where(near_first, v1, v2)
    dist = np.where(v1 & v2, dist, np.where(near_first, r1, r2))
    ok = np.where(v1 & v2, True, near_valid) & (dist < max_range)
    return np.where(ok, dist, float(max_range))


def stretch_polygon(polygon, transform) -> np.ndarray:
    """``(k, 2)`` outline (metres, map frame) mapped by the ``(2, 2)`` ``transform``."""
    p = np.asarray(polygon, dtype=float)
    t = np.asarray(transform, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or t.shape != (2, 2):
        raise ScanStretchError(f"polygon must be (k, 2) and transform (2, 2), got {p.shape} and {t.shape}")
    return p @ t.T


def room_axis_angles(polygons) -> np.ndarray:
    """``(n,)`` angle (radians, map frame) of the long side of each outline's minimum-area rectangle
    (:func:`~semgraph.properties.room_geometry.fit_room_rectangle`)."""
    from semgraph.properties.room_geometry import RoomGeometryError, fit_room_rectangle

    out = []
    for i, poly in enumerate(polygons):
        try:
            out.append(fit_room_rectangle(poly, where=f"polygon {i}").angle)
        except RoomGeometryError as exc:
            raise ScanStretchError(str(exc)) from None
    return np.asarray(out, dtype=float)


def stretch_transforms(rng, axis_angles, max_factor: float) -> np.ndarray:
    """``(n, 2, 2)`` random stretches ``R(phi) diag(s1, s2) R(-phi)`` along the given room axes ``phi``
    (radians), each factor log-uniform in ``[1 / max_factor, max_factor]`` (``max_factor >= 1``)."""
    if not (np.isfinite(max_factor) and max_factor >= 1.0):
        raise ScanStretchError(f"max_factor must be a number >= 1, got {max_factor}")
    phi = np.asarray(axis_angles, dtype=float).reshape(-1)
    gen = np.random.default_rng(rng)
    f = np.exp(gen.uniform(-np.log(max_factor), np.log(max_factor), size=(phi.size, 2)))
    c, s = np.cos(phi), np.sin(phi)
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (n, 2, 2)
    diag = np.zeros((phi.size, 2, 2))
    diag[:, 0, 0], diag[:, 1, 1] = f[:, 0], f[:, 1]
    return rot @ diag @ np.transpose(rot, (0, 2, 1))


@dataclass(frozen=True)
class ScanStretch:
    """Training-time augmentation setting: ``copies`` stretched copies of every scan, factors per axis
    log-uniform in ``[1 / max_factor, max_factor]`` along the scan's room axes (``copies = 0``: off)."""

    max_factor: float = 1.5
    copies: int = 3

    def __post_init__(self) -> None:
        if not (np.isfinite(self.max_factor) and self.max_factor >= 1.0):
            raise ScanStretchError(f"ScanStretch.max_factor must be >= 1, got {self.max_factor}")
        if int(self.copies) != self.copies or self.copies < 0:
            raise ScanStretchError(f"ScanStretch.copies must be a whole number >= 0, got {self.copies}")

    def describe(self) -> str:
        if self.copies == 0:
            return "no stretched copies"
        return (f"{self.copies} stretched copies of every training scan (map stretched along the room's axes by "
                f"factors log-uniform in [1/{self.max_factor:g}, {self.max_factor:g}] per axis, labels from the "
                "stretched outline)")


def stretched_copies(ranges, angles, heading, polygons, label, stretch: ScanStretch, max_range: float, rng=0):
    """Stretched copies of labelled training scans: ``(ranges (c n, m), labels {prop: (c n,)}, source (c n,))``.

    ``polygons``: one ``(k, 2)`` outline (map frame, metres) per scan -- the room it was taken in;
    ``label(polygon) -> {prop: state}`` labels a (stretched) outline (a state ``""`` marks it unusable);
    ``source`` indexes the scan each copy came from (for grouping: a copy belongs to its source's room).
    The real scans are not included.  Each copy stretches the map along the scan's room axes
    (:func:`room_axis_angles`) by :func:`stretch_transforms` factors.
    """
    r = np.asarray(ranges, dtype=float)
    n = r.shape[0] if r.ndim == 2 else 0
    if len(polygons) != n:
        raise ScanStretchError(f"polygons must hold one outline per scan ({n}), got {len(polygons)}")
    gen = np.random.default_rng(rng)
    axes = room_axis_angles(polygons)
    out_r, out_lab, src = [], {}, []
    for _ in range(int(stretch.copies)):
        t = stretch_transforms(gen, axes, stretch.max_factor)
        out_r.append(stretch_scans(r, angles, heading, t, max_range))
        for i, poly in enumerate(polygons):
            for prop, state in label(stretch_polygon(poly, t[i])).items():
                out_lab.setdefault(prop, []).append(state)
        src.append(np.arange(n))
    if not out_r:
        m = r.shape[1] if r.ndim == 2 else 0
        return np.empty((0, m)), {}, np.empty(0, dtype=int)
    return np.vstack(out_r), {p: np.asarray(v, dtype=str) for p, v in out_lab.items()}, np.concatenate(src)
