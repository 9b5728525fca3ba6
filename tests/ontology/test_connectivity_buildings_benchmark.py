"""benchmarks/connectivity_buildings.py: the no-connectivity reference score, checked on counts written here."""

from __future__ import annotations

import numpy as np
import pytest

from semgraph.ontology.learning import CooccurrenceCounts, connectivity_heldout_loglik
from tests.benchmark_scripts import load_benchmark


def _counts(N, rooms):
    N = np.asarray(N, dtype=float)
    return CooccurrenceCounts(["a", "b"], N, {}, np.asarray(rooms, dtype=float), {}, 1, 0)


def test_prior_only_score_is_the_mean_over_buildings_of_log_prior_of_the_neighbour():
    mod = load_benchmark("connectivity_buildings")
    train = _counts([[0, 0], [0, 0]], [3, 1])                 # prior (4/6, 2/6)
    one = _counts([[0, 1], [1, 0]], [1, 1])                   # a-b: neighbours a and b once each
    two = _counts([[2, 0], [0, 0]], [2, 0])                   # a-a
    empty = _counts([[0, 0], [0, 0]], [1, 0])                 # no pair: skipped
    pa, pb = 4 / 6, 2 / 6
    expected = np.mean([(np.log(pa) + np.log(pb)) / 2, np.log(pa)])
    assert mod.prior_only_score(train, [one, two, empty]) == pytest.approx(expected)
    # the same as the connectivity score of a table with no association (phi = 1 everywhere: huge pseudo-count)
    flat = np.mean([connectivity_heldout_loglik(train, t, np.array([pa, pb]), alpha=1e9) for t in (one, two)])
    assert mod.prior_only_score(train, [one, two]) == pytest.approx(flat, abs=1e-6)
