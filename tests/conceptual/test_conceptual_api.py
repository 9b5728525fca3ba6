"""API conventions: Distribution is a Mapping, pgmpy-style query(variables=, evidence=), abstract
classes in P(CLASS | ROOM)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_conceptual_whatif import loop_map  # noqa: F401 (fixture)

from semgraph.chaingraph import exact_infer
from semgraph.conceptual import Distribution, QueryError


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0.0, 10.0), min_size=1, max_size=12).filter(lambda x: sum(x) > 0))
def test_distribution_is_a_mapping(weights):
    p = np.asarray(weights) / sum(weights)
    names = tuple(f"v{i}" for i in range(len(p)))
    d = Distribution(names, p, "x")
    assert dict(d) == {n: float(q) for n, q in zip(names, p)}
    assert list(d.keys()) == list(names) and list(d.values()) == pytest.approx(list(p))
    assert list(d.items()) == list(zip(names, map(float, p)))
    assert "v0" in d and "nope" not in d and d.get("nope", -1.0) == -1.0
    assert d == dict(d)
    with pytest.raises(KeyError):
        d["nope"]
    with pytest.raises(QueryError):
        d["nope"]
    s = d.to_pandas()
    assert list(s.index) == list(names) and s.name == "x" and s.to_numpy() == pytest.approx(p)


def test_pgmpy_style_query_matches_the_string_language_and_exact_inference(loop_map):  # noqa: F811
    cmap = loop_map
    one = cmap.query(variables=["b"], evidence={"a": "kitchen"})
    assert isinstance(one, Distribution)
    assert one["single_office"] == pytest.approx(cmap.query("P(b = single_office | a = kitchen)"))
    many = cmap.query(variables=["b", "hall.size", "k.cereal_box"], evidence={"a": "kitchen"})
    g = cmap.graph.copy()
    g.set_evidence(cmap.category_var("a"), cmap.categories.index("kitchen"))
    exact = exact_infer(g)
    np.testing.assert_allclose(many["b"].probabilities, exact.marginals[cmap.category_var("b")], atol=1e-6)
    np.testing.assert_allclose(many["hall.size"].probabilities,
                               exact.marginals[cmap.room_property_var("hall", "size")], atol=1e-6)
    np.testing.assert_allclose(many["k.cereal_box"].probabilities,
                               exact.marginals[cmap.count_var("k", "cereal_box")], atol=1e-6)
    # no evidence: the map's own marginals
    assert cmap.query(variables="hall") == cmap.category("hall")
    with pytest.raises(QueryError):
        cmap.query("P(hall)", variables=["hall"])
    with pytest.raises(QueryError):
        cmap.query()
    with pytest.raises(QueryError, match="did you mean 'hall'"):
        cmap.query(variables=["halll"])


def test_abstract_class_in_a_query_sums_its_categories(loop_map):  # noqa: F811
    cmap = loop_map
    offices = cmap.ontology.resolve_category("office")
    assert len(offices) > 1
    dist = cmap.category("a")
    expected = sum(dist[c] for c in offices)
    assert cmap.query("P(office | a)") == pytest.approx(expected)
    assert cmap.query("P(a = office)") == pytest.approx(expected)
    assert cmap.query("P(a.category = office)") == pytest.approx(expected)
    given_k = cmap.given({"k": "kitchen"}).category("a")
    assert cmap.query("P(a = office | k = kitchen)") == pytest.approx(sum(given_k[c] for c in offices))
    with pytest.raises(QueryError, match="did you mean"):
        cmap.query("P(ofice | a)")
