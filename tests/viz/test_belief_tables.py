"""The matrices behind Fig. 7 (:mod:`semgraph.viz.belief_tables`)."""

from __future__ import annotations

import numpy as np
import pytest

from semgraph.viz import belief_table, significant_columns


def test_belief_table_matches_the_history(cmap):
    labels, idx, mat = belief_table(cmap.history, "lab")
    assert labels == cmap.categories
    assert idx == [3, 4, 5]  # the lab appears at the fourth event
    for j, i in enumerate(idx):
        assert mat[:, j] == pytest.approx([cmap.history[i].rooms["lab"]["category"][c] for c in labels])
    assert mat[labels.index("robot_lab"), 1] > mat[labels.index("robot_lab"), 0]  # the robot was seen
    vals, _, size = belief_table(cmap.history, "office1", "property", "size")
    assert vals == ["small", "medium", "large"] and size.shape == (3, 5)
    objs, _, pres = belief_table(cmap.history, "office1", "objects")
    assert pres[objs.index("computer"), -1] > 0.95  # asserted: one computer
    with pytest.raises(ValueError, match="unknown room 'kitchen1'"):
        belief_table(cmap.history, "kitchen1")
    with pytest.raises(ValueError, match="unknown property 'colour'"):
        belief_table(cmap.history, "lab", "property", "colour")


def test_significant_columns_keep_changes_first_and_last():
    m = np.array([[0.5, 0.51, 0.6, 0.6, 0.605, np.nan, 0.2, 0.2],
                  [0.5, 0.49, 0.4, 0.4, 0.395, np.nan, 0.8, 0.8]])
    assert significant_columns(m, 0.0) == list(range(8))
    assert significant_columns(m, 0.05) == [0, 2, 5, 6, 7]  # 0.51 and 0.605 are not significant
    assert significant_columns(m[:, :0], 0.05) == []
