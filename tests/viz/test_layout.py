"""Label layout and colours of the semantic-map figure (issue 13: pies and labels must not overlap)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.viz import spread_boxes


def _overlaps(p, hw, up, down):
    n = len(p)
    for i in range(n):
        for j in range(i + 1, n):
            ox = hw[i] + hw[j] - abs(p[j, 0] - p[i, 0])
            oy = min(p[i, 1] + up[i], p[j, 1] + up[j]) - max(p[i, 1] - down[i], p[j, 1] - down[j])
            if ox > 1e-9 and oy > 1e-9:
                return True
    return False


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 25), st.integers(0, 10_000))
def test_spread_boxes_removes_every_overlap(n, seed):
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, 10, (n, 2))
    hw, up, down = rng.uniform(0.5, 2, n), rng.uniform(0.5, 1, n), rng.uniform(0.5, 2, n)
    out = spread_boxes(p, hw, up, down)
    assert not _overlaps(out, hw, up, down)


def test_spread_boxes_keeps_separate_boxes_in_place():
    p = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    out = spread_boxes(p, np.ones(3), np.ones(3), np.ones(3))
    assert np.array_equal(out, p)
