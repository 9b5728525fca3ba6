"""The model-error floor of the room geometry factors (the ``geometry_floor_*`` ablations)."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from semgraph.evaluation.protocol.ablations import floored_geometry
from semgraph.evaluation.protocol.settings import ABLATIONS, GEOMETRY_FLOORS

likelihoods = st.lists(st.floats(0.0, 1e6, allow_nan=False), min_size=2, max_size=5).filter(lambda v: sum(v) > 0)


# floors below 1e-9 are 0 in effect (eps / k underflows for subnormal eps)
@given(likelihoods, st.one_of(st.just(0.0), st.floats(1e-9, 1.0)))
def test_floored_rows_are_distributions_with_a_bounded_ratio(vals, eps):
    lik = {f"v{i}": v for i, v in enumerate(vals)}
    out = floored_geometry({"room1": {"shape": lik}}, eps)["room1"]["shape"]
    p = np.array(list(out.values()))
    assert list(out) == list(lik)
    assert abs(p.sum() - 1.0) < 1e-9 and np.all(p >= eps / len(p) - 1e-12)
    if eps > 0:   # no reading moves a category by more than the floor allows
        cap = math.log((1 - eps + eps / len(p)) / (eps / len(p)))
        assert math.log(p.max() / p.min()) <= cap + 1e-9


def test_floor_zero_only_normalises_and_one_is_uniform():
    g = {"r": {"size": {"small": 2.0, "large": 6.0}}}
    assert floored_geometry(g, 0.0) == {"r": {"size": {"small": 0.25, "large": 0.75}}}
    assert floored_geometry(g, 1.0) == {"r": {"size": {"small": 0.5, "large": 0.5}}}


@pytest.mark.parametrize("bad", [{"a": 0.0, "b": 0.0}, {"a": float("nan"), "b": 1.0}, {"a": -1.0, "b": 2.0}])
def test_bad_likelihoods_name_the_room_and_property(bad):
    with pytest.raises(ValueError, match="room 'r7' property 'shape'"):
        floored_geometry({"r7": {"shape": bad}}, 0.1)


def test_bad_floor_is_refused():
    with pytest.raises(ValueError, match="geometry floor"):
        floored_geometry({}, 1.5)


def test_every_floor_is_an_ablation():
    assert all(f"geometry_floor_{e:g}" in ABLATIONS for e in GEOMETRY_FLOORS)


def test_extreme_likelihoods_are_normalised_before_the_mix():
    # 0.5 * 5e-324 underflows to 0: the row must be normalised first
    assert floored_geometry({"r": {"s": {"a": 0.0, "b": 5e-324}}}, 0.5) == {"r": {"s": {"a": 0.25, "b": 0.75}}}
    assert floored_geometry({"r": {"s": {"a": 1e308, "b": 1e308}}}, 0.0) == {"r": {"s": {"a": 0.5, "b": 0.5}}}
