"""Exact laser ranges in simple rooms, the independent reference of the scan tests."""

import numpy as np


def rect_ranges(w, h, px, py, angles):
    """Ranges (metres) from ``(px, py)`` inside the box ``[0, w] x [0, h]`` along map-frame ``angles``."""
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 1e-12, (w - px) / c, np.where(c < -1e-12, -px / c, np.inf))
        ty = np.where(s > 1e-12, (h - py) / s, np.where(s < -1e-12, -py / s, np.inf))
    return np.minimum(tx, ty)
