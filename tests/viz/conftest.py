"""Fixtures of the figure tests (the real-data fixtures come from ``tests/conftest.py``)."""

from __future__ import annotations

import pytest

from semgraph.conceptual import ConceptualMap

from ._scene import three_room_map


@pytest.fixture(scope="module")
def cmap() -> ConceptualMap:
    """Three rooms explored one after the other: a hallway, an office told to hold one computer
    (-> professor's office), a lab where a robot is seen; six recorded inference events."""
    return three_room_map()
