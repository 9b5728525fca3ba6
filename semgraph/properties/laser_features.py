"""Geometric features of 2-D laser scans for place classification (vectorised over many scans).

The feature set follows the classic place-classification features of Mozos et al. (simple
features on the raw beams and features on the polygon of the beam end points), as used for the
shape and size models of Pronobis & Jensfelt (ICRA 2012, Sec. V-a; features of their ref. [17]).

Input conventions
-----------------
* ``ranges``: ``(n_scans, n_beams)`` metres (a ``(n_beams,)`` array is one scan); ``angles``:
  ``(n_beams,)`` radians relative to the robot heading, strictly increasing, spanning a full turn
  for the polygon features to be meaningful (any fan works for the beam features).
* Invalid beams: ``NaN``, ``+inf``, values ``<= 0`` and values ``>= max_range`` count as *no
  return*; they are replaced by ``max_range`` (the beam saw at least that far) and counted in the
  feature ``frac_no_return``.  ``-inf`` is treated the same way.  A scan with no valid return at
  all raises :class:`ScanFeatureError` (naming the scan index), as does an empty input.

Every feature is invariant to the robot heading (a cyclic shift of the beams) so that the models
generalise over viewpoints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "FEATURE_NAMES",
    "LaserFeatureExtractor",
    "ScanFeatureError",
    "clean_ranges",
    "fill_short_gaps",
    "polygon_area_perimeter",
    "scan_features",
]

#: Gap thresholds (metres) of the ``gaps_*`` features: number of consecutive-beam jumps larger
#: than the threshold.
GAP_THRESHOLDS = (0.5, 1.0, 2.0, 3.0)


class ScanFeatureError(ValueError):
    """Bad laser-scan input (message names the argument and, where relevant, the scan index)."""


def _feature_names() -> tuple[str, ...]:
    names = [
        "mean_range",
        "std_range",
        "median_range",
        "min_range",
        "max_valid_range",
        "mean_range_norm",  # mean / max valid
        "mean_abs_diff",
        "std_abs_diff",
        "mean_abs_diff_norm",  # mean_abs_diff / mean_range
        "frac_no_return",
        *[f"gaps_{t:g}m" for t in GAP_THRESHOLDS],
        "kurtosis_range",
        "skew_range",
        "area",
        "perimeter",
        "compactness",  # 4 pi A / P^2, 1 for a circle
        "sqrt_area",
        "centroid_dist",  # distance polygon centroid - robot
        "major_axis",  # 4 sqrt(lambda_max) of the polygon's second moments (ellipse full axes)
        "minor_axis",
        "axis_ratio",  # minor / major
        "eccentricity",
        "box_long",  # extents of the polygon along its principal axes (5-95 % of the end points)
        "box_short",
        "box_ratio",
        "width_min",  # min over directions of r(theta) + r(theta + pi)
        "width_max",
        "width_ratio",
        "mean_centroid_dist",  # mean / std distance of end points to the polygon centroid
        "std_centroid_dist",
        "min_neighbour_sum",  # doorway cue: narrowest opening through the robot
        "n_local_minima",
    ]
    return tuple(names)


#: Names of the columns returned by :func:`scan_features`, in order.
FEATURE_NAMES = _feature_names()


def clean_ranges(ranges, max_range: float | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Validate scans; return ``(ranges (n, m) float, valid mask (n, m), max_range)``.

    Invalid beams (NaN, inf, ``<= 0``, ``>= max_range``) are set to ``max_range``.  When
    ``max_range`` is None it is the largest finite positive value of the input.
    """
    r = np.asarray(ranges, dtype=float)
    if r.ndim == 1:
        r = r[None, :]
    if r.ndim != 2:
        raise ScanFeatureError(f"ranges must be (n_beams,) or (n_scans, n_beams), got shape {np.shape(ranges)}")
    if r.shape[0] == 0 or r.shape[1] == 0:
        raise ScanFeatureError(f"ranges is empty (shape {r.shape}): need at least one scan with beams")
    if r.shape[1] < 8:
        raise ScanFeatureError(f"a scan needs at least 8 beams for geometric features, got {r.shape[1]}")
    finite = np.isfinite(r) & (r > 0)
    if max_range is None:
        if not finite.any():
            raise ScanFeatureError("ranges hold no finite positive value (all NaN/inf/<= 0)")
        max_range = float(r[finite].max()) * (1.0 + 1e-9)
    elif not (np.isfinite(max_range) and max_range > 0):
        raise ScanFeatureError(f"max_range must be a positive number of metres, got {max_range}")
    valid = finite & (r < max_range)
    empty = np.flatnonzero(~valid.any(axis=1))
    if empty.size:
        raise ScanFeatureError(
            f"scan {int(empty[0])} has no valid return (all beams NaN/inf/<= 0/>= max_range {max_range:g} m)"
            + (f"; {empty.size} such scans" if empty.size > 1 else "")
        )
    out = np.where(valid, r, max_range)
    return out, valid, float(max_range)


def _check_angles(angles, n_beams: int) -> np.ndarray:
    a = np.asarray(angles, dtype=float)
    if a.shape != (n_beams,):
        raise ScanFeatureError(f"angles must have shape ({n_beams},) to match the beams, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ScanFeatureError("angles contain NaN or inf")
    if np.any(np.diff(a) <= 0):
        raise ScanFeatureError("angles must be strictly increasing (radians)")
    return a


def polygon_area_perimeter(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Area (m²) and perimeter (m) of closed polygons with vertices ``x, y`` of shape ``(n, m)``."""
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    area = 0.5 * np.abs(np.sum(x * yn - xn * y, axis=1))
    perim = np.sum(np.hypot(xn - x, yn - y), axis=1)
    return area, perim


def _polygon_moments(x: np.ndarray, y: np.ndarray):
    """Signed area, centroid and central second moments of polygon regions (Green's theorem)."""
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cross = x * yn - xn * y
    a = 0.5 * cross.sum(axis=1)
    a_safe = np.where(np.abs(a) < 1e-12, 1e-12, a)
    cx = ((x + xn) * cross).sum(axis=1) / (6 * a_safe)
    cy = ((y + yn) * cross).sum(axis=1) / (6 * a_safe)
    ixx = ((x * x + x * xn + xn * xn) * cross).sum(axis=1) / (12 * a_safe)  # E[x^2]
    iyy = ((y * y + y * yn + yn * yn) * cross).sum(axis=1) / (12 * a_safe)
    ixy = ((x * yn + 2 * x * y + 2 * xn * yn + xn * y) * cross).sum(axis=1) / (24 * a_safe)
    sxx = ixx - cx * cx
    syy = iyy - cy * cy
    sxy = ixy - cx * cy
    return a, cx, cy, sxx, syy, sxy


def _moments4(v: np.ndarray):
    mu = v.mean(axis=1, keepdims=True)
    d = v - mu
    var = (d**2).mean(axis=1)
    sd = np.sqrt(np.maximum(var, 1e-18))
    flat = var < 1e-12  # constant scan: no shape of the distribution
    skew = np.where(flat, 0.0, (d**3).mean(axis=1) / sd**3)
    kurt = np.where(flat, 0.0, (d**4).mean(axis=1) / sd**4 - 3.0)
    return skew, kurt


def fill_short_gaps(r: np.ndarray, valid: np.ndarray, max_gap: int) -> np.ndarray:
    """``r`` ``(n, m)`` with every run of at most ``max_gap`` consecutive invalid beams (cyclically)
    replaced by the linear interpolation between the valid beams on either side; longer runs (open
    space, doors onto long corridors) keep their value.  ``valid`` ``(n, m)`` bool, every row with at
    least one valid beam."""
    if max_gap <= 0:
        return r
    n, m = r.shape
    idx = np.arange(3 * m)
    v3 = np.tile(valid, (1, 3))
    r3 = np.tile(r, (1, 3))
    prev = np.maximum.accumulate(np.where(v3, idx, -1), axis=1)[:, m:2 * m]
    nxt = np.minimum.accumulate(np.where(v3, idx, 3 * m)[:, ::-1], axis=1)[:, ::-1][:, m:2 * m]
    gap = nxt - prev - 1
    fill = ~valid & (gap <= max_gap) & (prev >= 0) & (nxt < 3 * m)
    if not fill.any():
        return r
    rows = np.arange(n)[:, None]
    p, q = np.clip(prev, 0, 3 * m - 1), np.clip(nxt, 0, 3 * m - 1)
    t = (idx[None, m:2 * m] - p) / np.maximum(q - p, 1)
    interp = r3[rows, p] + t * (r3[rows, q] - r3[rows, p])
    return np.where(fill, interp, r)


#: Default of :func:`scan_features`' ``fill_gaps_deg``: runs of no-return beams spanning at most this
#: many degrees are interpolated (drop-outs, glass, thin gaps in a wall), see :func:`fill_short_gaps`.
FILL_GAPS_DEG = 0.0


def scan_features(ranges, angles, max_range: float | None = None, *, fill_gaps_deg: float | None = None) -> np.ndarray:
    """Feature matrix ``(n_scans, len(FEATURE_NAMES))`` of 2-D scans (see the module docstring).

    ``ranges`` ``(n_scans, n_beams)`` metres, ``angles`` ``(n_beams,)`` radians; ``max_range``
    metres (beams at or beyond it count as no return; default: the largest value seen).
    ``fill_gaps_deg`` (default :data:`FILL_GAPS_DEG`): runs of no-return beams spanning at most this
    angle are interpolated from their neighbours before the geometric features (``frac_no_return``
    still counts them), so isolated max-range beams do not inflate the area and extents.
    """
    r, valid, max_range = clean_ranges(ranges, max_range)
    m = r.shape[1]
    a = _check_angles(angles, m)
    deg = FILL_GAPS_DEG if fill_gaps_deg is None else float(fill_gaps_deg)
    if deg > 0:
        step = float(np.degrees(2 * np.pi / m))
        r = fill_short_gaps(r, valid, int(np.floor(deg / step + 1e-9)))
    feats: list[np.ndarray] = []

    # --- raw-beam features ---------------------------------------------------------------------
    mean_r = r.mean(axis=1)
    max_valid = np.where(valid, r, 0.0).max(axis=1)
    min_r = r.min(axis=1)
    diff = np.abs(np.diff(r, axis=1, append=r[:, :1]))  # cyclic: heading invariant
    skew, kurt = _moments4(r)
    feats += [
        mean_r,
        r.std(axis=1),
        np.median(r, axis=1),
        min_r,
        max_valid,
        mean_r / max_valid,
        diff.mean(axis=1),
        diff.std(axis=1),
        diff.mean(axis=1) / mean_r,
        1.0 - valid.mean(axis=1),
        *[(diff > t).sum(axis=1).astype(float) for t in GAP_THRESHOLDS],
        kurt,
        skew,
    ]

    # --- polygon features ----------------------------------------------------------------------
    x = r * np.cos(a)[None, :]
    y = r * np.sin(a)[None, :]
    area, perim = polygon_area_perimeter(x, y)
    _, cx, cy, sxx, syy, sxy = _polygon_moments(x, y)
    tr = sxx + syy
    det = sxx * syy - sxy**2
    disc = np.sqrt(np.maximum(tr**2 / 4 - det, 0.0))
    lam1 = np.maximum(tr / 2 + disc, 1e-12)
    lam2 = np.clip(tr / 2 - disc, 0.0, None)
    major, minor = 4 * np.sqrt(lam1), 4 * np.sqrt(lam2)
    # principal directions -> robust extents of the end points along them
    phi = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    u = (x - cx[:, None]) * np.cos(phi)[:, None] + (y - cy[:, None]) * np.sin(phi)[:, None]
    v = -(x - cx[:, None]) * np.sin(phi)[:, None] + (y - cy[:, None]) * np.cos(phi)[:, None]
    qu = np.percentile(u, [5, 95], axis=1)
    qv = np.percentile(v, [5, 95], axis=1)
    ext_u, ext_v = qu[1] - qu[0], qv[1] - qv[0]
    box_long, box_short = np.maximum(ext_u, ext_v), np.minimum(ext_u, ext_v)
    # widths through the robot: r(theta) + r(theta + pi) (beams interpolated onto a uniform fan)
    width = _opposite_sums(r, a)
    dc = np.hypot(x - cx[:, None], y - cy[:, None])
    nb = np.roll(r, 1, axis=1) + np.roll(r, -1, axis=1)
    local_min = (r < np.roll(r, 1, axis=1)) & (r <= np.roll(r, -1, axis=1))
    feats += [
        area,
        perim,
        4 * np.pi * area / np.maximum(perim**2, 1e-12),
        np.sqrt(area),
        np.hypot(cx, cy),
        major,
        minor,
        minor / major,
        np.sqrt(np.clip(1.0 - lam2 / lam1, 0.0, 1.0)),
        box_long,
        box_short,
        box_short / np.maximum(box_long, 1e-12),
        width.min(axis=1),
        width.max(axis=1),
        width.min(axis=1) / np.maximum(width.max(axis=1), 1e-12),
        dc.mean(axis=1),
        dc.std(axis=1),
        nb.min(axis=1) / 2.0,
        local_min.sum(axis=1).astype(float),
    ]
    out = np.stack(feats, axis=1)
    if out.shape[1] != len(FEATURE_NAMES):  # pragma: no cover - guards the name list
        raise AssertionError("feature list and FEATURE_NAMES are out of sync")
    return out


def _opposite_sums(r: np.ndarray, a: np.ndarray, n_dirs: int = 90) -> np.ndarray:
    """``(n, n_dirs)`` sums ``r(t) + r(t + pi)`` for ``n_dirs`` directions ``t`` in ``[0, pi)``.

    For a uniform full-turn fan with an even number of beams the opposite beams are paired directly
    (``n_dirs = n_beams / 2``, exactly invariant to cyclic shifts of the beams); otherwise ranges
    are linearly interpolated in angle (periodic).
    """
    m = a.size
    if m % 2 == 0 and np.allclose(np.diff(a), 2 * np.pi / m, rtol=1e-6, atol=1e-9):
        return r[:, : m // 2] + r[:, m // 2 :]
    t = np.linspace(0.0, np.pi, n_dirs, endpoint=False)
    a_mod = np.mod(a, 2 * np.pi)
    order = np.argsort(a_mod)
    a_sorted = a_mod[order]
    r_sorted = r[:, order]
    # periodic extension for interpolation
    a_ext = np.concatenate([a_sorted[-1:] - 2 * np.pi, a_sorted, a_sorted[:1] + 2 * np.pi])
    r_ext = np.concatenate([r_sorted[:, -1:], r_sorted, r_sorted[:, :1]], axis=1)

    def interp(q):
        idx = np.clip(np.searchsorted(a_ext, q) - 1, 0, a_ext.size - 2)
        w = (q - a_ext[idx]) / (a_ext[idx + 1] - a_ext[idx])
        return r_ext[:, idx] * (1 - w) + r_ext[:, idx + 1] * w

    return interp(t) + interp(t + np.pi)


@dataclass
class LaserFeatureExtractor:
    """Callable wrapper: ``LaserFeatureExtractor(angles, max_range)(ranges) -> (n, n_features)``.

    ``angles`` ``(n_beams,)`` radians; ``max_range`` metres (None: infer per call).
    """

    angles: np.ndarray
    max_range: float | None = None

    def __post_init__(self) -> None:
        self.angles = np.asarray(self.angles, dtype=float)
        _check_angles(self.angles, self.angles.size)

    @property
    def feature_names(self) -> tuple[str, ...]:
        return FEATURE_NAMES

    def __call__(self, ranges) -> np.ndarray:
        return scan_features(ranges, self.angles, self.max_range)
