"""Category and room colours (:mod:`semgraph.viz.colours`)."""

from __future__ import annotations

import numpy as np
import pytest

from semgraph.conceptual import ConceptualMap
from semgraph.viz import category_colours, room_colours


def test_category_colours_are_stable_distinct_and_subset_independent():
    cats = ConceptualMap("office").categories
    full = category_colours(cats)
    assert list(full) == cats
    assert len(set(full.values())) == len(cats)
    assert all(len(c) == 3 and all(0.0 <= v <= 1.0 for v in c) for c in full.values())
    sub = category_colours(["kitchen", "hallway"])
    assert sub["kitchen"] == full["kitchen"] and sub["hallway"] == full["hallway"]
    assert category_colours(list(reversed(cats))) == {c: full[c] for c in reversed(cats)}
    assert category_colours(["Single Office"])["Single Office"] == full["single_office"]
    # unknown names: deterministic, and distinct from each other within one call
    odd = ["printer_area", "elevator", "lounge", "server_room"]
    a, b = category_colours(odd), category_colours(list(reversed(odd)))
    assert a == {k: b[k] for k in odd}
    assert len(set(a.values())) == len(odd)
    with pytest.raises(ValueError, match="twice"):
        category_colours(["kitchen", "kitchen"])
    with pytest.raises(ValueError, match=r"categories\[1\]"):
        category_colours(["kitchen", ""])


def test_room_colours_distinct():
    for n in (3, 12, 20, 40):
        cols = list(room_colours([f"r{i}" for i in range(n)]).values())
        assert len({tuple(np.round(c, 3)) for c in cols}) == n
