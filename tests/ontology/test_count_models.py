"""Explicit object-count distributions in the ontology (``counts: {n: p}``), their learning from
annotated rooms (``count_model="histogram"``) and the leave-one-floor-out choice against Poisson."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.conceptual import ConceptualMap
from semgraph.ontology import OntologyError, load_ontology
from semgraph.ontology.learning import (
    RoomObservation,
    count_model_heldout_loglik,
    learn_appearance_objects,
    select_count_model,
)
from semgraph.ontology.loader import dump_ontology, ontology_from_dict
from semgraph.ontology.schema import ObjectRate, ontology_to_dict

SINGLE = {0: 0.05, 1: 0.75, 2: 0.2}
DOUBLE = {1: 0.15, 2: 0.6, 3: 0.2, 4: 0.05}


def _office_with_counts(perfect_detectors: bool = True):
    d = ontology_to_dict(load_ontology("office"))
    d["objects"]["computer"]["given_category"]["single_office"] = {"counts": dict(SINGLE)}
    d["objects"]["computer"]["given_category"]["double_office"] = {"counts": {str(k): v for k, v in DOUBLE.items()}}
    if perfect_detectors:
        d["object_defaults"]["detector"] = {"true_positive": 1.0, "true_negative": 1.0}
        for spec in d["objects"].values():
            spec.pop("detector", None)
    return ontology_from_dict(d)


def test_counts_load_with_mean_existence_and_table():
    onto = _office_with_counts()
    i, j = onto.category_index("single_office"), onto.category_index("double_office")
    assert onto.object_rate("computer")[i] == pytest.approx(0.75 + 0.4)
    assert onto.object_probability("computer")[j] == pytest.approx(1.0)
    T = onto.object_count_table("computer", 3)            # states 0, 1, 2, >= 3
    assert T[i].tolist() == pytest.approx([0.05, 0.75, 0.2, 0.0])
    assert T[j].tolist() == pytest.approx([0.0, 0.15, 0.6, 0.25])  # 3 and 4 fold into ">= 3"
    # Poisson rows are the Poisson pmf (scipy-free reference) with the tail in the last state
    k = onto.category_index("computer_lab")
    lam = 6.0
    head = [math.exp(-lam) * lam**n / math.factorial(n) for n in range(3)]
    assert T[k].tolist() == pytest.approx([*head, 1.0 - sum(head)], rel=1e-12)
    assert onto.object_count_distribution("computer", "kitchen") is None


def test_counts_round_trip_through_yaml_and_json_keys():
    onto = _office_with_counts()
    again = ontology_from_dict(yaml.safe_load(dump_ontology(onto)))
    np.testing.assert_array_equal(again.object_count_table("computer", 8), onto.object_count_table("computer", 8))
    assert ontology_to_dict(again)["objects"]["computer"]["given_category"]["single_office"] == \
        {"counts": {0: 0.05, 1: 0.75, 2: 0.2}}


@pytest.mark.parametrize(("entry", "message"), [
    ({"counts": {-1: 1.0}}, "count -1 is not an integer >= 0"),
    ({"counts": {"two": 1.0}}, "count 'two' is not an integer >= 0"),
    ({"counts": {1.5: 1.0}}, "not an integer"),
    ({"counts": {0: 0.2, 1: 0.2}}, "sum to 0.4"),
    ({"counts": {0: -0.5, 1: 1.5}}, "negative probability"),
    ({"counts": {}}, "non-empty mapping"),
    ({"counts": [0.5, 0.5]}, "non-empty mapping"),
    ({"counts": {0: 1.0}, "lambda": 1.0}, "exactly one of"),
    ({"counts": {10**6: 1.0}}, "above the limit"),
])
def test_bad_count_distributions_name_the_key(entry, message):
    d = ontology_to_dict(load_ontology("office"))
    d["objects"]["computer"]["given_category"]["kitchen"] = entry
    with pytest.raises(OntologyError, match=message) as exc:
        ontology_from_dict(d)
    assert "objects.computer.given_category.kitchen" in str(exc.value)


def test_conceptual_map_uses_the_count_distribution():
    """One room, 2 computers seen by a perfect detector: P(c) = prior(c) P(n = 2 | c) / Z, computed
    here from the numbers of the file, not from the map's tables."""
    onto = _office_with_counts()
    cmap = ConceptualMap(onto)
    cmap.add_room("r")
    cmap.observe_objects("r", "computer", 2)
    post = cmap.category("r").probabilities
    prior = np.asarray(onto.category_prior(), dtype=float)
    lik = np.array([SINGLE.get(2, 0.0) if c == "single_office" else DOUBLE.get(2, 0.0) if c == "double_office"
                    else math.exp(-onto.object_rate("computer")[i]) * onto.object_rate("computer")[i] ** 2 / 2
                    for i, c in enumerate(onto.category_names)])
    expected = prior * lik / (prior * lik).sum()
    np.testing.assert_allclose(post, expected, atol=1e-9)


def _rooms(pmf: dict[int, float], n: int, rng, category="single_office"):
    ks, ps = zip(*pmf.items())
    return [RoomObservation(category, None, {"computer": int(rng.choice(ks, p=ps))}) for _ in range(n)]


def test_histogram_learning_is_the_dirichlet_posterior_mean():
    base = load_ontology("office")
    rooms = [RoomObservation("single_office", None, {"computer": k}) for k in (1, 1, 1, 2, 0, 1)]
    onto = learn_appearance_objects(base, rooms, count_model="histogram", count_alpha=2.0)
    i = onto.category_index("single_office")
    pmf = onto.object_count_distribution("computer", "single_office")
    lam = 1.0  # the office ontology's single-office rate
    top = len(pmf) - 1
    base_pmf = [math.exp(-lam) * lam**n / math.factorial(n) for n in range(top)]
    base_pmf.append(1.0 - sum(base_pmf))
    seen = np.bincount([1, 1, 1, 2, 0, 1], minlength=top + 1)
    np.testing.assert_allclose(pmf, (seen + 2.0 * np.array(base_pmf)) / 8.0, atol=1e-7)
    assert top >= 3 and onto.object_rate("computer")[i] == pytest.approx(float(np.dot(np.arange(top + 1), pmf)))
    assert onto.provenance["appearance_objects"]["count_model"] == "histogram"
    # categories without rooms keep the base's Poisson model; the Poisson variant stays a rate
    assert onto.object_count_distribution("computer", "kitchen") is None
    pois = learn_appearance_objects(base, rooms, count_model="poisson", count_alpha=2.0)
    assert pois.object_count_distribution("computer", "single_office") is None
    assert pois.object_rate("computer")[i] == pytest.approx((6 + 2 * 1.0) / 8)


def test_count_model_selection_follows_the_data():
    """Held-out rooms drawn from a narrow distribution favour the histogram; rooms drawn from the base's
    own Poisson favour Poisson (with enough rooms); the scores are held-out log-likelihoods."""
    base = load_ontology("office")
    rng = np.random.default_rng(0)
    narrow = {f: _rooms({1: 1.0}, 12, rng) + _rooms({2: 1.0}, 12, rng, "double_office") for f in "abc"}
    model, alpha, scores = select_count_model(narrow, base)
    assert model == "histogram" and scores[f"histogram alpha={alpha:g}"] == max(scores.values())
    pois = {f: [RoomObservation("single_office", None, {"computer": int(k)}) for k in rng.poisson(1.0, 40)]
            for f in "abc"}
    model, _, scores = select_count_model(pois, base)
    assert model == "poisson", scores
    # the held-out score is a mean log-probability: equal to a direct computation on one room
    tr = narrow["a"]
    test = [RoomObservation("single_office", None, {"computer": 1})]
    onto = learn_appearance_objects(base, tr, count_model="histogram", count_alpha=2.0)
    direct = sum(math.log(onto.object_count_table(o, 32)[onto.category_index("single_office"),
                                                       1 if o == "computer" else 0])
                 for o in onto.object_names)
    assert count_model_heldout_loglik(tr, test, base, count_model="histogram", alpha=2.0) == pytest.approx(direct)
    with pytest.raises(ValueError, match="at least two floors"):
        select_count_model({"a": tr}, base)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=12), st.integers(1, 20))
def test_count_pmf_is_a_distribution_for_any_table_size(weights, max_count):
    w = np.asarray(weights) + 1e-3
    r = ObjectRate(counts=tuple(w / w.sum()))
    pmf = r.count_pmf(max_count)
    assert pmf.shape == (max_count + 1,) and np.all(pmf >= 0) and pmf.sum() == pytest.approx(1.0)
    q = np.concatenate([w / w.sum(), np.zeros(max_count + 1)])
    assert pmf[:-1] == pytest.approx(q[:max_count]) and pmf[-1] == pytest.approx(q[max_count:].sum())
    assert r.rate == pytest.approx(float(np.dot(np.arange(len(w)), w / w.sum())))
