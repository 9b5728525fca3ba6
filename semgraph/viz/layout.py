"""Label placement of the semantic-map figure: pie sizes and label boxes that never overlap.

Boxes are axis-aligned, in data units (metres): box ``i`` spans ``[x - half_w[i], x + half_w[i]] x
[y - down[i], y + up[i]]`` around its centre ``(x, y)``.

>>> import numpy as np
>>> out = spread_boxes(np.array([[0.0, 0.0], [0.5, 0.0]]), np.ones(2), np.ones(2), np.ones(2))
>>> bool(abs(out[1, 0] - out[0, 0]) >= 2.0 or abs(out[1, 1] - out[0, 1]) >= 2.0)  # apart now
True
>>> pie_radius(np.array([[0.0, 0.0], [10.0, 0.0]]), span=10.0)
0.4
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["label_boxes", "pie_radius", "spread_boxes"]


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


def pie_radius(centres: np.ndarray, span: float) -> float:
    """Default pie radius (metres) for pies at ``centres`` ``(n, 2)`` in a drawing whose larger side is
    ``span`` metres: 4 % of the span, shrunk so that 3 rooms in 4 keep their pie clear of the nearest
    one, but never below 0.8 % of the span."""
    radius = 0.04 * span
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    if len(centres) > 1:  # keep neighbouring pies apart
        d = np.linalg.norm(centres[:, None, :] - centres[None, :, :], axis=2)
        np.fill_diagonal(d, np.inf)
        nearest = d.min(axis=1)
        nearest = nearest[np.isfinite(nearest) & (nearest > 0)]
        if len(nearest):
            radius = min(radius, 0.45 * float(np.quantile(nearest, 0.25)))
    return max(radius, 0.008 * span)


def label_boxes(labels: Sequence[str], radius: float, m_per_pt: float, fontsize: float):
    """``(half_w, up, down)`` arrays (metres) of the box a pie of ``radius`` and its text label below
    (``labels[i]``, one or more lines at ``fontsize`` points; ``m_per_pt`` metres per point on the page)
    take around the pie's centre."""
    n_lines = np.array([t.count("\n") + 1 for t in labels], dtype=float)
    width = np.array([max(len(line) for line in t.split("\n")) for t in labels], dtype=float)
    half_w = np.maximum(1.25 * radius, (width * 0.56 * fontsize + 6) * m_per_pt / 2)
    down = 1.3 * radius + (n_lines * 1.2 * fontsize + 5) * m_per_pt
    return half_w, np.full(len(labels), 1.25 * radius), down
