"""Marginals of an inference result carry the model's state names (InferenceResult.distribution)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from semgraph.chaingraph import Distribution, FactorGraph, infer


def _model() -> FactorGraph:
    g = FactorGraph()
    room = g.add_variable("room", ["kitchen", "office", "hallway"])
    size = g.add_variable("size", ["small", "large"])
    g.add_variable("count", 3)
    g.add_factor(["room"], [0.5, 0.3, 0.2])
    g.add_factor([room, size], [[0.9, 0.1], [0.6, 0.4], [0.2, 0.8]])
    g.add_factor(["room", "count"], [[0.7, 0.2, 0.1], [0.2, 0.5, 0.3], [0.8, 0.1, 0.1]])
    return g


def _brute_force(g: FactorGraph, name: str) -> np.ndarray:
    names = g.variable_names
    cards = [g.variable(n).cardinality for n in names]
    out = np.zeros(g.variable(name).cardinality)
    for assignment in itertools.product(*(range(c) for c in cards)):
        a = dict(zip(names, assignment))
        w = 1.0
        for f in g.factors.values():
            w *= f.table[tuple(a[v.name] for v in f.scope)]
        out[a[name]] += w
    return out / out.sum()


@pytest.mark.parametrize("method,leaves", [("exact", False), ("bp", False), ("bp", True), ("auto", True)])
def test_distribution_names_every_state_and_matches_brute_force(method, leaves):
    g = _model()
    result = infer(g, method=method, leaf_compilation=leaves)
    for name in g.variable_names:
        d = result.distribution(name)
        assert isinstance(d, Distribution)
        assert d.states == g.variable(name).states
        assert d.variable == name
        np.testing.assert_allclose(d.probabilities, _brute_force(g, name), atol=1e-10)
    assert result.distribution("count").states == ("0", "1", "2")
    assert result.distribution("room").map() == "kitchen"
    assert set(result.distributions()) == set(g.variable_names)


def test_unknown_variable_is_a_key_error_with_suggestions():
    result = infer(_model())
    with pytest.raises(KeyError, match="did you mean 'room'"):
        result.distribution("rooom")


def test_to_pandas_long_table():
    pytest.importorskip("pandas")
    frame = infer(_model()).to_pandas(["room", "size"])
    assert list(frame.columns) == ["variable", "state", "probability"]
    assert frame.groupby("variable")["probability"].sum().round(12).to_dict() == {"room": 1.0, "size": 1.0}
    assert frame[frame.variable == "size"].state.tolist() == ["small", "large"]
