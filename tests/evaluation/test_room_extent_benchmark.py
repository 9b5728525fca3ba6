"""benchmarks/room_extent.py: per-room scores of the room extent, the place readings and their product,
checked on rows written here (class-averaged = mean of the per-class recalls)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.benchmark_scripts import load_benchmark


def _module():
    return load_benchmark("room_extent")


def _row(true, extent, place_loglik):
    return {"property": "size", "true": true, "values": ["small", "large"], "room_extent": extent,
            "place_log_likelihood": place_loglik}


def test_sources_are_scored_per_room_and_class_averaged():
    rows = [_row("small", [0.9, 0.1], [0.0, -3.0]),        # all three say small
            _row("small", [0.2, 0.8], [0.0, -3.0]),        # extent large; places small (and win the product)
            _row("large", [0.3, 0.7], [0.0, -0.1]),        # extent large; places small by a hair; product large
            _row("large", [0.5, 0.5], None)]               # no place readings: not scored
    s = _module()._summary(rows)["size"]
    assert s["rooms"] == 3 and s["classes"] == {"small": 2, "large": 1}
    assert s["room extent"]["class_averaged"] == pytest.approx(np.mean([0.5, 1.0]))
    assert s["place readings"]["class_averaged"] == pytest.approx(np.mean([1.0, 0.0]))
    assert s["both"]["class_averaged"] == pytest.approx(1.0)
    assert s["both"]["accuracy"] == pytest.approx(1.0) and s["place readings"]["accuracy"] == pytest.approx(2 / 3)
