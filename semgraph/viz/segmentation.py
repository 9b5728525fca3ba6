"""Colour preview of a room segmentation (``semgraph segment``): one colour per room over the grey map.

>>> import numpy as np
>>> labels = np.array([[0, 1], [2, 2]])
>>> img = room_label_preview(labels, np.array([[True, True], [True, False]]))
>>> img.shape, img.dtype.name, img[0, 0].tolist()
((2, 2, 3), 'uint8', [220, 220, 220])
>>> bool((img[1, 0] == img[1, 1]).all()), bool((img[0, 1] != img[1, 0]).any())
(True, True)
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["room_label_preview"]


def room_label_preview(labels, free) -> np.ndarray:
    """BGR ``(H, W, 3)`` uint8 preview of the label image ``labels`` (``(H, W)``, 0 = no room, 1..N rooms):
    each room a distinct colour (golden-ratio hues), free space (``free``, ``(H, W)`` bool) outside rooms light
    grey, obstacles dark grey.  Write it with ``cv2.imwrite``."""
    labels = np.asarray(labels)
    n = int(labels.max()) if labels.size else 0
    hues = (np.arange(n + 1) * 0.618033988749895 % 1.0 * 179).astype(np.uint8)
    hsv = np.stack([hues, np.full(n + 1, 170, np.uint8), np.full(n + 1, 235, np.uint8)], axis=1)[None]
    lut = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0]
    img = np.where(np.asarray(free)[..., None], np.uint8(220), np.uint8(60)).repeat(3, axis=2)
    room = labels > 0
    img[room] = lut[labels[room]]
    return img
