"""Tests of the multivariate-Bernoulli naive Bayes room classifier (Hwang et al. 2018, Eq. 9)."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.naive_bayes import BernoulliNB

from semgraph.evaluation.metrics import EvaluationError
from semgraph.evaluation.naive_bayes import BernoulliRoomClassifier, presence_matrix

# objects: [stove, computer]
X_TRAIN = np.array([[1, 0], [1, 1], [0, 1], [0, 1], [1, 1]], dtype=float)
Y_TRAIN = ["kitchen", "kitchen", "office", "office", "office"]


def test_hand_computed_example():
    clf = BernoulliRoomClassifier(alpha=1.0).fit(X_TRAIN, Y_TRAIN, object_names=["stove", "computer"])
    assert list(clf.classes_) == ["kitchen", "office"]
    # Laplace: kitchen (2 rooms) stove (2+1)/(2+2), computer (1+1)/(2+2); office (3 rooms) (1+1)/5, (3+1)/5
    np.testing.assert_allclose(clf.feature_prob_, [[0.75, 0.5], [0.4, 0.8]])
    np.testing.assert_allclose(np.exp(clf.class_log_prior_), [0.4, 0.6])
    # x = stove seen, no computer: kitchen 0.4*0.75*0.5 = 0.15, office 0.6*0.4*0.2 = 0.048
    p = clf.predict_proba([[1, 0]])
    np.testing.assert_allclose(p, [[0.15 / 0.198, 0.048 / 0.198]])
    # counts are binarised (3 stoves = present)
    np.testing.assert_allclose(clf.predict_proba([[3, 0]]), p)
    # stove unknown (NaN): only the computer factor counts: kitchen 0.4*0.5, office 0.6*0.8
    np.testing.assert_allclose(clf.predict_proba([[np.nan, 1]]), [[0.2 / 0.68, 0.48 / 0.68]])
    # everything unknown: the prior
    np.testing.assert_allclose(clf.predict_proba([[np.nan, np.nan]]), [[0.4, 0.6]])
    np.testing.assert_array_equal(clf.predict([[1, 0], [0, 1]]), ["kitchen", "office"])
    np.testing.assert_allclose(clf.predict_proba_objects([{"stove": 2}, ["computer"]]),
                               clf.predict_proba([[1, 0], [0, 1]]))


def test_fit_with_unknown_entries_counts_only_known_rooms():
    x = np.vstack([X_TRAIN, [np.nan, 1]])
    clf = BernoulliRoomClassifier().fit(x, [*Y_TRAIN, "kitchen"])
    # kitchen: stove known in 2 rooms (both present) -> 3/4; computer known in 3 (2 present) -> 3/5
    np.testing.assert_allclose(clf.feature_prob_[0], [0.75, 0.6])
    np.testing.assert_allclose(np.exp(clf.class_log_prior_), [0.5, 0.5])


def test_matches_sklearn_bernoulli_nb_on_complete_data():
    rng = np.random.default_rng(7)
    y = rng.choice(["bath", "kitchen", "office", "lab"], 60)
    p_true = {"bath": 0.1, "kitchen": 0.4, "office": 0.6, "lab": 0.8}
    x = (rng.random((60, 9)) < np.array([p_true[c] for c in y])[:, None] * rng.random(9)).astype(float)
    x_test = (rng.random((25, 9)) < 0.4).astype(float)
    for alpha, fit_prior in [(1.0, True), (0.3, False)]:
        ours = BernoulliRoomClassifier(alpha=alpha, fit_prior=fit_prior, p_floor=0.0).fit(x, y)
        ref = BernoulliNB(alpha=alpha, fit_prior=fit_prior, force_alpha=True).fit(x, y)
        np.testing.assert_array_equal(ours.classes_, ref.classes_)
        np.testing.assert_allclose(ours.feature_log_prob_, ref.feature_log_prob_)
        np.testing.assert_allclose(ours.predict_proba(x_test), ref.predict_proba(x_test), rtol=1e-10, atol=1e-12)
        np.testing.assert_array_equal(ours.predict(x_test), ref.predict(x_test))


def test_sklearn_protocol_clone_and_params():
    clf = BernoulliRoomClassifier(alpha=0.5, fit_prior=False)
    assert clone(clf).get_params()["alpha"] == 0.5
    fitted = clf.fit(X_TRAIN, Y_TRAIN)
    assert fitted is clf
    np.testing.assert_allclose(np.exp(clf.class_log_prior_), [0.5, 0.5])
    assert clf.score(X_TRAIN, Y_TRAIN) == pytest.approx(np.mean(clf.predict(X_TRAIN) == np.array(Y_TRAIN)))
    clf2 = BernoulliRoomClassifier(class_prior=[0.9, 0.1]).fit(X_TRAIN, Y_TRAIN)
    np.testing.assert_allclose(np.exp(clf2.class_log_prior_), [0.9, 0.1])


def test_passes_sklearn_check_estimator():
    import warnings

    from sklearn.utils.estimator_checks import check_estimator

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        results = check_estimator(BernoulliRoomClassifier(), on_fail=None)
    failed = [(r["check_name"], str(r["exception"])[:200]) for r in results if r["status"] == "failed"]
    assert len(results) > 40 and not failed


def test_from_ontology_uses_object_probability_tables():
    from semgraph.ontology import load_ontology

    onto = load_ontology("office")
    clf = BernoulliRoomClassifier.from_ontology(onto)
    assert list(clf.classes_) == onto.category_names
    assert clf.object_names_ == list(onto.object_names)
    table = np.stack([onto.object_probability(o) for o in onto.object_names], axis=1)
    np.testing.assert_allclose(clf.feature_prob_, np.clip(table, 1e-3, 1 - 1e-3))
    np.testing.assert_allclose(np.exp(clf.class_log_prior_), onto.category_prior())
    # toilet paper seen (and nothing else) -> bathroom; a robot -> robot lab
    p = clf.predict_proba_objects([["toilet_paper"], ["robot", "computer"]])
    assert clf.classes_[p[0].argmax()] == "bathroom"
    assert clf.classes_[p[1].argmax()] == "robot_lab"
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    # hand check of one posterior entry against Eq. (9) with the prior
    x = np.array([0, 0, 0, 0, 0, 1.0])
    lik = np.prod(np.where(x == 1, clf.feature_prob_, 1 - clf.feature_prob_), axis=1)
    post = onto.category_prior() * lik
    np.testing.assert_allclose(clf.predict_proba([x])[0], post / post.sum())


def test_from_ontology_with_detector_model_and_object_subset():
    from semgraph.ontology import load_ontology

    onto = load_ontology("office")
    clf = BernoulliRoomClassifier.from_ontology(onto, objects=["computer", "toilet_paper"], use_detector=True,
                                                use_prior=False)
    det = onto.detector("computer")
    p = onto.object_probability("computer")
    expected = det.true_positive * p + det.false_positive * (1 - p)
    np.testing.assert_allclose(clf.feature_prob_[:, 0], np.clip(expected, 1e-3, 1 - 1e-3))
    np.testing.assert_allclose(np.exp(clf.class_log_prior_), 1 / onto.n_categories)
    assert clf.object_names_ == ["computer", "toilet_paper"]


def test_input_validation():
    clf = BernoulliRoomClassifier().fit(X_TRAIN, Y_TRAIN)
    with pytest.raises(EvaluationError, match="X has 3 features.*expecting 2 features"):
        clf.predict_proba([[1, 0, 1]])
    with pytest.raises(EvaluationError, match=r"Negative values.*X\[0, 1\] = -1.0"):
        clf.predict_proba([[1, -1]])
    with pytest.raises(EvaluationError, match="Expected 2D array"):
        clf.predict_proba([1, 0])
    with pytest.raises(EvaluationError, match="one label per row"):
        BernoulliRoomClassifier().fit(X_TRAIN, Y_TRAIN[:3])
    with pytest.raises(EvaluationError, match="alpha must be > 0"):
        BernoulliRoomClassifier(alpha=0).fit(X_TRAIN, Y_TRAIN)
    with pytest.raises(EvaluationError, match="class_prior must be 2"):
        BernoulliRoomClassifier(class_prior=[0.5, 0.2]).fit(X_TRAIN, Y_TRAIN)
    with pytest.raises(EvaluationError, match="not fitted"):
        BernoulliRoomClassifier().predict_proba([[1, 0]])
    with pytest.raises(EvaluationError, match="no object_names_"):
        clf.predict_proba_objects([["stove"]])


def test_presence_matrix():
    m = presence_matrix([{"a": 2, "b": 0}, ["c"], {"a": None}], ["a", "b", "c"])
    np.testing.assert_array_equal(np.isnan(m), [[False] * 3, [False] * 3, [True, False, False]])
    np.testing.assert_array_equal(np.nan_to_num(m, nan=9), [[1, 0, 0], [0, 0, 1], [9, 0, 0]])
    m2 = presence_matrix([["a"]], ["a", "b"], missing="unknown")
    assert m2[0, 0] == 1 and np.isnan(m2[0, 1])
    with pytest.raises(EvaluationError, match=r"rooms\[0\]: object 'z' is not among"):
        presence_matrix([["z"]], ["a"])
    np.testing.assert_array_equal(presence_matrix([["z", "a"]], ["a"], unknown="ignore"), [[1.0]])
    with pytest.raises(EvaluationError, match="counts must be >= 0"):
        presence_matrix([{"a": -1}], ["a"])


def test_unknown_object_equals_dropping_its_column():
    rng = np.random.default_rng(11)
    x = (rng.random((40, 5)) < 0.5).astype(float)
    y = rng.choice(["a", "b", "c"], 40)
    full = BernoulliRoomClassifier().fit(x, y)
    reduced = BernoulliRoomClassifier().fit(np.delete(x, 2, axis=1), y)
    x_test = (rng.random((10, 5)) < 0.5).astype(float)
    masked = x_test.copy()
    masked[:, 2] = np.nan
    np.testing.assert_allclose(full.predict_proba(masked), reduced.predict_proba(np.delete(x_test, 2, axis=1)))
    np.testing.assert_allclose(full.predict_proba(x_test).sum(axis=1), 1.0)
