"""Template-based doorway detection from a 2-D laser scan, and per-place doorway beliefs.

The template (after the laser door detector used by Pronobis & Jensfelt, ICRA 2012): the robot stands
in a doorway when two obstacle points ``p``, ``q`` of the scan (the jambs)

1. are a door width apart: ``|q - p|`` within ``[min_width, max_width]`` (default 0.7-1.2 m);
2. lie on either side of the robot: the robot projects strictly inside the segment ``pq`` and its
   distance to the segment (the *offset*) is small (``max_offset``, default 0.4 m);
3. frame an *opening*: along the normal of ``pq`` through the robot the beams reach at least
   ``clearance`` metres (on the sides the scan observes);
4. belong to a wall rather than to a corridor: beyond the jambs' depth (``depth`` m from the door
   line) the opening widens, i.e. few scan points lie in the two boxes that a corridor's walls would
   occupy (``|u|`` within ``[w/2 - 0.15, w/2 + widen_margin]`` along the door, normal distance within
   ``[depth, depth + band]``).

Every test is a smooth factor in [0, 1] (logistic edges of width ``softness`` m for 1-3, and
``exp(-count / 3)`` for 4); a pair's score is their product and the scan's **doorway probability**
is the maximum over all pairs.  It is a detection score with the properties of a probability (in
[0, 1], monotone in the evidence), not a calibrated posterior: 1 means a textbook door opening,
0 no candidate at all.

Conventions: ``ranges`` in metres and ``angles`` in radians in the robot frame (x forward, y left,
angles counter-clockwise from x); readings that are not finite, ``<= min_range`` or
``>= max_range`` are "no return".
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DoorwayTemplate:
    """Parameters of the doorway template (all lengths in metres)."""

    min_width: float = 0.7
    max_width: float = 1.2
    max_offset: float = 0.4
    clearance: float = 1.0
    depth: float = 0.35
    band: float = 0.6
    widen_margin: float = 0.4
    softness: float = 0.05

    def __post_init__(self) -> None:
        if not 0 < self.min_width < self.max_width:
            raise ValueError(f"door widths must satisfy 0 < min_width < max_width, got "
                             f"{self.min_width}, {self.max_width}")
        for name in ("max_offset", "clearance", "depth", "band", "widen_margin", "softness"):
            if not getattr(self, name) > 0:
                raise ValueError(f"DoorwayTemplate.{name} must be positive, got {getattr(self, name)}")


@dataclass(frozen=True)
class DoorwayDetection:
    """Best doorway hypothesis of one scan.

    Attributes:
        probability: score in [0, 1] (see the module docstring).
        width: opening width in metres of the best pair (nan when there is no candidate).
        center: ``(2,)`` midpoint of the jambs in the robot frame (nan when none).
        normal: bearing (radians, robot frame) of the door normal, i.e. the passing direction.
    """

    probability: float
    width: float
    center: np.ndarray
    normal: float


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def _wrap(x: np.ndarray) -> np.ndarray:
    return (x + np.pi) % (2 * np.pi) - np.pi


def _nearest_beam(bearing: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each bearing (radians), the index of the beam of ``angles`` nearest to it on the circle
    and the absolute angular difference (binary search over the sorted, wrapped beam angles)."""
    wrapped = _wrap(np.asarray(angles, dtype=np.float64))
    order = np.argsort(wrapped, kind="stable")
    sa = wrapped[order]
    pos = np.searchsorted(sa, _wrap(bearing))
    n = len(sa)
    cands = np.stack([(pos - 1) % n, pos % n], axis=1)                    # neighbours, wrapping around
    diffs = np.abs(_wrap(bearing[:, None] - sa[cands]))
    best = np.argmin(diffs, axis=1)
    rows = np.arange(len(bearing))
    return order[cands[rows, best]], diffs[rows, best]


def detect_doorway(ranges: np.ndarray, angles: np.ndarray, template: DoorwayTemplate = DoorwayTemplate(),
                   max_range: float = 30.0, min_range: float = 0.02, max_candidates: int = 300) -> DoorwayDetection:
    """Doorway score of one laser scan (see the module docstring for the template).

    Args:
        ranges: ``(B,)`` ranges in metres; angles: ``(B,)`` bearings in radians (robot frame).
        template: the door model.
        max_range, min_range: readings outside ``(min_range, max_range)`` are no-returns.
        max_candidates: only the jamb pairs with the best width/offset fit (at most this many) go
            through the opening and widening tests.
    """
    r = np.asarray(ranges, dtype=np.float64).ravel()
    a = np.asarray(angles, dtype=np.float64).ravel()
    if r.shape != a.shape:
        raise ValueError(f"ranges {r.shape} and angles {a.shape} must have the same length")
    none = DoorwayDetection(0.0, float("nan"), np.full(2, np.nan), float("nan"))
    valid = np.isfinite(r) & (r > min_range) & (r < max_range)
    if valid.sum() < 2:
        return none
    t = template
    soft = t.softness
    pts = np.stack([r[valid] * np.cos(a[valid]), r[valid] * np.sin(a[valid])], axis=1)
    # Ranges used for clearance: no-return beams (max range) count as open space.
    open_r = np.where(np.isfinite(r) & (r > min_range), np.minimum(r, max_range), max_range)

    from scipy.spatial import cKDTree

    # jamb pairs (i < j) no wider than the door model
    pairs = cKDTree(pts).query_pairs((t.max_width + 6 * soft) * (1 + 1e-9), output_type="ndarray")
    if len(pairs) == 0:
        return none
    i, j = pairs[:, 0], pairs[:, 1]
    d = pts[j] - pts[i]
    w = np.hypot(d[:, 0], d[:, 1])
    keep = (w > t.min_width - 6 * soft) & (w < t.max_width + 6 * soft)
    i, j, d, w = i[keep], j[keep], d[keep], w[keep]
    # Projection of the robot (origin) on the segment p->q and its distance to the segment.
    tt = -np.einsum("ij,ij->i", pts[i], d) / (w * w)
    inside = (tt > 0.05) & (tt < 0.95)
    foot = pts[i] + tt[:, None] * d
    offset = np.hypot(foot[:, 0], foot[:, 1])
    # Only pairs that can pass the candidate threshold below go on (s_off > 1e-3 needs an offset below
    # max_offset + 6.9 softness), in row-major (i, j) order as np.triu_indices gives them: the same
    # candidates in the same order as scoring every pair, at a fraction of the cost.
    near = inside & (offset < t.max_offset + 8 * soft)
    order = np.lexsort((j[near], i[near]))
    i, j, d, w, offset = (x[near][order] for x in (i, j, d, w, offset))
    if len(w) == 0:
        return none
    s_width = _sigmoid((w - t.min_width) / soft) * _sigmoid((t.max_width - w) / soft)
    s_off = _sigmoid((t.max_offset - offset) / soft)
    score = s_width * s_off
    cand = np.nonzero(score > 1e-3)[0]
    if len(cand) == 0:
        return none
    if len(cand) > max_candidates:  # keep the best-fitting jamb pairs (bounds the O(C N) tests below)
        cand = cand[np.argsort(-score[cand], kind="stable")[:max_candidates]]
    i, j, d, w, score = i[cand], j[cand], d[cand], w[cand], score[cand]
    u_dir = d / w[:, None]                                   # along the door line
    n_dir = np.stack([-u_dir[:, 1], u_dir[:, 0]], axis=1)    # door normal
    mid = 0.5 * (pts[i] + pts[j])

    # 3. clearance along +-normal, from the beam closest in bearing (within 10 degrees).
    side_scores = []
    # only points that can fall in a wall box: within |u| < half + widen_margin, v < depth + band of a mid
    reach = 0.5 * (t.max_width + 6 * soft) + t.widen_margin + t.depth + t.band
    near_box = np.all((pts > mid.min(axis=0) - reach) & (pts < mid.max(axis=0) + reach), axis=1)
    rel = pts[near_box][None, :, :] - mid[:, None, :]                    # (C, N', 2)
    u = np.einsum("cnk,ck->cn", rel, u_dir)
    v_plus = np.einsum("cnk,ck->cn", rel, n_dir)
    half = 0.5 * w[:, None]
    for sign in (1.0, -1.0):
        bearing = np.arctan2(sign * n_dir[:, 1], sign * n_dir[:, 0])
        k, diff = _nearest_beam(bearing, a)
        observed = diff < np.deg2rad(10.0)
        s_clear = _sigmoid((open_r[k] - t.clearance) / (2 * soft))
        # 4. widening: points in the corridor-wall boxes beyond the jamb depth on this side.
        v = sign * v_plus
        in_box = (np.abs(u) > half - 0.15) & (np.abs(u) < half + t.widen_margin) & \
                 (v > t.depth) & (v < t.depth + t.band)
        s_widen = np.exp(-in_box.sum(axis=1) / 3.0)
        side_scores.append(np.where(observed, s_clear * s_widen, np.nan))
    sides = np.stack(side_scores, axis=1)
    n_obs = np.sum(np.isfinite(sides), axis=1)
    # Mean over the observed sides; a pair whose normal no beam observes gets 0.
    s_sides = np.where(np.isfinite(sides), sides, 0.0).sum(axis=1) / np.maximum(n_obs, 1)
    total = score * s_sides
    best = int(np.argmax(total))
    normal = float(np.arctan2(n_dir[best, 1], n_dir[best, 0]))
    return DoorwayDetection(float(total[best]), float(w[best]), mid[best].copy(), normal)


def doorway_probability(ranges: np.ndarray, angles: np.ndarray, template: DoorwayTemplate = DoorwayTemplate(),
                        max_range: float = 30.0) -> float:
    """Shorthand for ``detect_doorway(...).probability``."""
    return detect_doorway(ranges, angles, template, max_range).probability


def place_doorway_probabilities(place_xy: Mapping[int, np.ndarray], scan_xy: np.ndarray,
                                scan_scores: np.ndarray, radius: float = 0.5) -> dict[int, float]:
    """Doorway probability of each place from the scores of the scans taken near it.

    A place's probability is the maximum score of the scans whose pose lies within ``radius`` metres
    of the place (the robot passes *through* a door, so the best-centred scan counts); 0 when no
    scan is that close.

    Args:
        place_xy: place id -> ``(2,)`` world position (m).
        scan_xy: ``(S, 2)`` world positions (m) of the scan poses.
        scan_scores: ``(S,)`` doorway scores of the scans.
    """
    scan_xy = np.asarray(scan_xy, dtype=np.float64).reshape(-1, 2)
    scores = np.asarray(scan_scores, dtype=np.float64).ravel()
    if len(scan_xy) != len(scores):
        raise ValueError(f"{len(scan_xy)} scan positions but {len(scores)} scores")
    out = {}
    for pid, xy in place_xy.items():
        near = np.linalg.norm(scan_xy - np.asarray(xy, dtype=np.float64), axis=1) <= radius
        out[pid] = float(scores[near].max()) if near.any() else 0.0
    return out
