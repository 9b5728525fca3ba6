"""Colour preview of a room segmentation (:mod:`semgraph.viz.segmentation`)."""

from __future__ import annotations

import numpy as np

from semgraph.viz import room_label_preview


def test_room_label_preview_one_colour_per_room_grey_elsewhere():
    labels = np.zeros((30, 40), np.int32)
    labels[2:10, 2:10], labels[2:10, 20:30], labels[15:28, 5:35] = 1, 2, 3
    free = np.ones_like(labels, bool)
    free[0, :] = False
    img = room_label_preview(labels, free)
    assert img.shape == (30, 40, 3) and img.dtype == np.uint8
    assert img[0, 0].tolist() == [60, 60, 60] and img[12, 0].tolist() == [220, 220, 220]  # obstacle, free
    colours = {k: tuple(img[labels == k][0]) for k in (1, 2, 3)}
    for k in (1, 2, 3):
        assert (img[labels == k] == colours[k]).all()  # one colour per room
    assert len(set(colours.values())) == 3 and all(c not in ((60,) * 3, (220,) * 3) for c in colours.values())
