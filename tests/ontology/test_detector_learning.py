"""Detector models learned from searched rooms (semgraph.ontology.learning.fit_detector / learn_detectors).

The fit is checked against records *sampled* from the generative detector model (binomial true
detections plus geometric false alarms, drawn with numpy, not through the likelihood being fitted)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.ontology import load_ontology
from semgraph.ontology.learning import DetectionRecord, detector_log_likelihood, fit_detector, learn_detectors
from semgraph.ontology.loader import ontology_from_dict
from semgraph.ontology.schema import Detector, ontology_to_dict


def sample_records(rng, tp, tn, n_rooms, obj="computer", ratio=0.5):
    """Searches of rooms holding 0-3 instances: each instance found with ``tp``; false alarms: none with
    ``tn``, else 1 + Geometric(1 - ratio) - 1 more."""
    out = []
    for _ in range(n_rooms):
        n = int(rng.integers(0, 4))
        found = int(rng.binomial(n, tp))
        fa = 0 if rng.random() < tn else int(rng.geometric(1 - ratio))
        out.append(DetectionRecord(obj, n, found + fa))
    return out


def test_no_records_give_the_prior_back():
    prior = Detector(0.8, 0.8)
    assert fit_detector([], prior) == prior


@pytest.mark.parametrize("tp,tn", [(0.95, 0.9), (0.6, 0.97), (0.8, 0.7)])
def test_fit_recovers_the_generating_rates(tp, tn):
    rng = np.random.default_rng(7)
    det = fit_detector(sample_records(rng, tp, tn, 3000), Detector(0.5, 0.5), prior_weight=0.0)
    assert det.true_positive == pytest.approx(tp, abs=0.03)
    assert det.true_negative == pytest.approx(tn, abs=0.03)


def test_fit_is_the_maximum_of_the_likelihood_on_a_grid():
    rng = np.random.default_rng(3)
    recs = sample_records(rng, 0.9, 0.85, 200)
    from collections import Counter

    pairs = Counter((r.present, r.detected) for r in recs)
    det = fit_detector(recs, Detector(0.5, 0.5), prior_weight=0.0)
    best = detector_log_likelihood(pairs, det.true_positive, det.true_negative)
    grid = np.linspace(0.02, 0.99, 40)
    assert all(detector_log_likelihood(pairs, a, b) <= best + 1e-6 for a in grid for b in grid)


def test_prior_weight_pulls_small_samples_towards_the_prior():
    recs = [DetectionRecord("book", 2, 2)] * 3  # three perfect searches
    loose = fit_detector(recs, Detector(0.5, 0.5), prior_weight=0.0)
    tight = fit_detector(recs, Detector(0.5, 0.5), prior_weight=50.0)
    assert loose.true_positive > 0.95 and abs(tight.true_positive - 0.5) < abs(loose.true_positive - 0.5)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5), st.integers(0, 8)), min_size=1, max_size=30),
       st.floats(0.05, 0.95), st.floats(0.05, 0.95), st.floats(0.0, 10.0))
def test_fitted_probabilities_are_valid(pairs, p_tp, p_tn, w):
    det = fit_detector([DetectionRecord("book", n, d) for n, d in pairs], Detector(p_tp, p_tn), prior_weight=w)
    assert 0.01 <= det.true_positive <= 0.999 and 0.01 <= det.true_negative <= 0.999


def test_negative_counts_are_refused():
    with pytest.raises(ValueError, match=">= 0"):
        fit_detector([DetectionRecord("book", -1, 0)], Detector(0.8, 0.8))


def test_learn_detectors_sets_only_the_classes_with_records_and_survives_a_round_trip():
    base = load_ontology("office")
    rng = np.random.default_rng(1)
    onto = learn_detectors(base, sample_records(rng, 0.95, 0.93, 400), source="test")
    d = onto.detector("computer")
    assert d.true_positive > 0.9 and d.true_negative > 0.88
    assert onto.detector("book") == base.detector("book")
    prov = onto.provenance["detectors"]["per_class"]["computer"]
    assert prov["searches"] == 400 and prov["fitted"] == [d.true_positive, d.true_negative]
    back = ontology_from_dict(ontology_to_dict(onto))
    assert back.detector("computer") == d and back.detector("book") == base.detector("book")


def test_with_prior_detectors_gives_back_the_base_detectors():
    from semgraph.ontology.learning import with_prior_detectors

    base = load_ontology("office")
    assert with_prior_detectors(base) is base  # nothing learned: unchanged
    onto = learn_detectors(base, sample_records(np.random.default_rng(2), 0.97, 0.95, 300))
    back = with_prior_detectors(onto)
    assert onto.detector("computer") != base.detector("computer")
    assert all(back.detector(o) == base.detector(o) for o in base.object_names)
    assert "detectors" not in back.provenance and "detectors" in onto.provenance
