"""Tests of semgraph.evaluation.metrics against hand-computed values and sklearn."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn import metrics as skm

from semgraph.evaluation.metrics import (
    EvaluationError,
    accuracy,
    accuracy_over_time,
    auroc,
    brier_score,
    class_averaged_rate,
    compare_to_baseline,
    confusion_matrix,
    expected_calibration_error,
    log_loss,
    multiclass_auroc,
    object_presence_auroc,
    per_class_rates,
    predictions,
    reliability_table,
    summarize,
)

CLASSES = ["kitchen", "office", "corridor"]
TRUE = ["kitchen", "kitchen", "office", "office", "office", "corridor"]
PRED = ["kitchen", "office", "office", "office", "corridor", "corridor"]


def test_accuracy_and_rates_hand_computed():
    assert accuracy(TRUE, PRED, CLASSES) == pytest.approx(4 / 6)
    assert accuracy(TRUE, PRED) == pytest.approx(4 / 6)
    rates = per_class_rates(TRUE, PRED, CLASSES)
    assert rates == pytest.approx({"kitchen": 0.5, "office": 2 / 3, "corridor": 1.0})
    assert class_averaged_rate(TRUE, PRED, CLASSES) == pytest.approx((0.5 + 2 / 3 + 1.0) / 3)
    assert class_averaged_rate(TRUE, PRED, CLASSES) == pytest.approx(skm.balanced_accuracy_score(TRUE, PRED))


def test_per_class_rate_nan_for_absent_class_and_average_skips_it():
    rates = per_class_rates(["a", "a"], ["a", "b"], ["a", "b"])
    assert rates["a"] == 0.5 and math.isnan(rates["b"])
    assert class_averaged_rate(["a", "a"], ["a", "b"], ["a", "b"]) == 0.5


def test_confusion_matrix_labels_and_counts():
    cm = confusion_matrix(TRUE, PRED, CLASSES)
    assert cm.labels == tuple(CLASSES)
    np.testing.assert_array_equal(cm.counts, [[1, 1, 0], [0, 2, 1], [0, 0, 1]])
    np.testing.assert_array_equal(cm.counts, skm.confusion_matrix(TRUE, PRED, labels=CLASSES))
    np.testing.assert_allclose(cm.normalized()[0], [0.5, 0.5, 0.0])
    assert cm.to_dict()["labels"] == CLASSES
    md = cm.to_markdown()
    assert md.splitlines()[0].startswith("| true \\ predicted | kitchen")
    assert "| office | 0 | 2 | 1 |" in md


def test_label_validation_errors():
    with pytest.raises(EvaluationError, match=r"y_pred has 1 label\(s\) not among classes.*\[1\]='bedroom'"):
        accuracy(["kitchen", "office"], ["kitchen", "bedroom"], CLASSES)
    with pytest.raises(EvaluationError, match="3 labels but y_pred has 2"):
        confusion_matrix(["kitchen"] * 3, ["kitchen"] * 2, CLASSES)
    with pytest.raises(EvaluationError, match="duplicates"):
        accuracy(["a"], ["a"], ["a", "a"])
    with pytest.raises(EvaluationError, match="empty"):
        accuracy([], [], CLASSES)


PROBA = np.array(
    [
        [0.8, 0.15, 0.05],  # kitchen, right, conf 0.8
        [0.35, 0.55, 0.10],  # kitchen, wrong (office), conf 0.55
        [0.10, 0.85, 0.05],  # office, right, conf 0.85
        [0.2, 0.45, 0.35],  # office, right, conf 0.45
        [0.05, 0.25, 0.70],  # office, wrong (corridor), conf 0.7
        [0.02, 0.03, 0.95],  # corridor, right, conf 0.95
    ]
)


def test_predictions_argmax_and_tie_to_first():
    np.testing.assert_array_equal(predictions(PROBA, CLASSES), PRED)
    assert predictions([0.5, 0.5, 0.0], CLASSES)[0] == "kitchen"


def test_brier_and_log_loss_hand_computed():
    onehot = np.eye(3)[[0, 0, 1, 1, 1, 2]]
    expected_brier = np.mean(np.sum((PROBA - onehot) ** 2, axis=1))
    # first row by hand: (0.8-1)^2 + 0.15^2 + 0.05^2 = 0.04 + 0.0225 + 0.0025
    assert np.sum((PROBA[0] - onehot[0]) ** 2) == pytest.approx(0.065)
    assert brier_score(PROBA, TRUE, CLASSES) == pytest.approx(expected_brier)
    p_true = np.array([0.8, 0.35, 0.85, 0.45, 0.25, 0.95])
    assert log_loss(PROBA, TRUE, CLASSES) == pytest.approx(-np.mean(np.log(p_true)))
    order = np.argsort(CLASSES)  # sklearn wants the columns in sorted label order
    assert log_loss(PROBA, TRUE, CLASSES) == pytest.approx(
        skm.log_loss(TRUE, PROBA[:, order], labels=sorted(CLASSES))
    )
    # uniform prediction: Brier 1 - 1/k, log loss ln k
    u = np.full((2, 3), 1 / 3)
    assert brier_score(u, ["kitchen", "office"], CLASSES) == pytest.approx(2 / 3)
    assert log_loss(u, ["kitchen", "office"], CLASSES) == pytest.approx(math.log(3))
    # a certain mistake is floored, not infinite
    assert log_loss([[1.0, 0.0, 0.0]], ["office"], CLASSES) == pytest.approx(-math.log(1e-15))


def test_ece_and_reliability_hand_computed():
    # 5 bins of width 0.2: conf 0.45 (right), 0.55 (wrong) -> [0.4, 0.6): acc 0.5, conf 0.5
    # 0.7 (wrong) -> [0.6, 0.8): acc 0, conf 0.7;  0.8, 0.85, 0.95 (all right) -> [0.8, 1]: acc 1, conf 0.8667
    rows = reliability_table(PROBA, TRUE, CLASSES, n_bins=5)
    assert [r["count"] for r in rows] == [0, 0, 2, 1, 3]
    assert rows[2]["accuracy"] == 0.5 and rows[2]["confidence"] == pytest.approx(0.5)
    assert rows[0]["accuracy"] is None
    expected = (2 / 6) * 0.0 + (1 / 6) * 0.7 + (3 / 6) * abs(1.0 - (0.8 + 0.85 + 0.95) / 3)
    assert expected_calibration_error(PROBA, TRUE, CLASSES, n_bins=5) == pytest.approx(expected)
    # perfectly confident and right -> 0
    assert expected_calibration_error(np.eye(3), CLASSES, CLASSES) == pytest.approx(0.0)
    with pytest.raises(EvaluationError, match="n_bins"):
        expected_calibration_error(PROBA, TRUE, CLASSES, n_bins=0)


def test_probability_validation_errors():
    bad = PROBA.copy()
    bad[3] = [0.5, 0.5, 0.5]
    with pytest.raises(EvaluationError, match="row 3 sums to 1.5"):
        brier_score(bad, TRUE, CLASSES)
    with pytest.raises(EvaluationError, match="2 columns, expected 3"):
        log_loss(PROBA[:, :2], TRUE, CLASSES)
    with pytest.raises(EvaluationError, match="6 rows but y_true has 5"):
        expected_calibration_error(PROBA, TRUE[:5], CLASSES)
    neg = PROBA.copy()
    neg[0] = [1.2, -0.2, 0.0]
    with pytest.raises(EvaluationError, match="negative"):
        summarize(neg, TRUE, CLASSES)
    with pytest.raises(EvaluationError, match="NaN"):
        brier_score([[np.nan, 0.5, 0.5]], ["office"], CLASSES)


def test_auroc_matches_sklearn_and_single_class_policy():
    rng = np.random.default_rng(3)
    y = rng.integers(0, 2, 50)
    s = rng.random(50) + 0.3 * y
    assert auroc(y, s) == pytest.approx(skm.roc_auc_score(y, s))
    assert auroc(y.astype(bool), s) == pytest.approx(skm.roc_auc_score(y, s))
    # hand-computed: positives scored 0.9, 0.4; negatives 0.5, 0.1 -> 3 of 4 pairs ordered right
    assert auroc([1, 1, 0, 0], [0.9, 0.4, 0.5, 0.1]) == pytest.approx(0.75)
    with pytest.raises(EvaluationError, match="only class 1 in all 3 samples"):
        auroc([1, 1, 1], [0.2, 0.5, 0.9])
    assert math.isnan(auroc([0, 0], [0.2, 0.5], single_class="nan"))
    with pytest.raises(EvaluationError, match="binary"):
        auroc([0, 2], [0.1, 0.2])
    with pytest.raises(EvaluationError, match="same length"):
        auroc([0, 1], [0.1])
    with pytest.raises(EvaluationError, match="NaN or inf"):
        auroc([0, 1], [0.1, np.nan])


def test_multiclass_auroc_nan_for_missing_class():
    out = multiclass_auroc(PROBA, TRUE, CLASSES)
    assert out["kitchen"] == pytest.approx(skm.roc_auc_score(np.array(TRUE) == "kitchen", PROBA[:, 0]))
    assert out["macro"] == pytest.approx(np.mean([out[c] for c in CLASSES]))
    two = multiclass_auroc(PROBA[:2], TRUE[:2], CLASSES)  # only kitchens: every class undefined
    assert all(math.isnan(v) for v in two.values())


def test_summarize_is_consistent_and_json_ready():
    import json

    s = summarize(PROBA, TRUE, CLASSES, n_bins=5)
    json.dumps(s)
    assert s["accuracy"] == pytest.approx(4 / 6)
    assert s["ece"] == pytest.approx(expected_calibration_error(PROBA, TRUE, CLASSES, n_bins=5))
    assert s["confusion"]["counts"][1] == [0, 2, 1]


# ------------------------------------------------------------------------------- accuracy over time
def test_accuracy_over_time_hand_computed():
    gt = {"r1": "kitchen", "r2": "office"}
    history = [
        {"r1": {"kitchen": 0.4, "office": 0.6}},  # r1 wrong
        {"r1": {"kitchen": 0.7, "office": 0.3}, "r2": {"kitchen": 0.6, "office": 0.4}},  # 1 of 2
        {"r1": {"kitchen": 0.8, "office": 0.2}, "r2": {"kitchen": 0.1, "office": 0.9},
         "r9": {"kitchen": 1, "office": 0}},  # r9 has no ground truth
    ]
    curve = accuracy_over_time(history, gt)
    np.testing.assert_allclose(curve.accuracy, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(curve.n_rooms, [1, 2, 2])
    np.testing.assert_array_equal(curve.n_correct, [0, 1, 2])
    np.testing.assert_array_equal(curve.n_unlabelled, [0, 0, 1])
    assert curve.rooms == ["r1", "r2"]
    assert math.isnan(curve.correct[0, 1]) and curve.correct[1, 1] == 0.0
    np.testing.assert_allclose(curve.p_true[:, 0], [0.4, 0.7, 0.8])
    assert curve.final_accuracy == 1.0
    d = curve.to_dict()
    assert d["correct"][0] == [0.0, None]


def test_accuracy_over_time_accepts_snapshots_and_history_events():
    from semgraph.conceptual.conceptual_map import HistoryEvent

    snap = {"r1": {"category": {"kitchen": 0.9, "office": 0.1}, "properties": {}, "objects": {}}}
    events = [HistoryEvent(index=0, time=2.5, trigger="x", rooms={"r1": {"category": {"kitchen": 0.2, "office": 0.8}}}),
              HistoryEvent(index=1, time=4.0, trigger="y", rooms=snap)]
    curve = accuracy_over_time(events, {"r1": "kitchen"}, ["kitchen", "office"])
    np.testing.assert_allclose(curve.accuracy, [0.0, 1.0])
    np.testing.assert_allclose(curve.times, [2.5, 4.0])
    # an event before any labelled room exists: NaN accuracy
    empty = accuracy_over_time([{}, snap], {"r1": "kitchen"}, ["kitchen", "office"])
    assert math.isnan(empty.accuracy[0]) and empty.accuracy[1] == 1.0


def test_accuracy_over_time_errors():
    gt = {"r1": "kitchen"}
    with pytest.raises(EvaluationError, match=r"history\[0\]\['r1'\] row 0 sums to 0.9"):
        accuracy_over_time([{"r1": {"kitchen": 0.5, "office": 0.4}}], gt)
    with pytest.raises(EvaluationError, match=r"history\[1\]\['r1'\] categories differ.*missing \['office'\]"):
        accuracy_over_time([{"r1": {"kitchen": 0.5, "office": 0.5}}, {"r1": {"kitchen": 1.0}}], gt)
    with pytest.raises(EvaluationError, match="ground truth of room 'r1' is 'bedroom'"):
        accuracy_over_time([{"r1": {"kitchen": 0.5, "office": 0.5}}], {"r1": "bedroom"})
    with pytest.raises(EvaluationError, match="ground_truth has 1 entries but history has 2"):
        accuracy_over_time([{}, {}], [gt])
    with pytest.raises(EvaluationError, match="sequence of snapshots"):
        accuracy_over_time({"r1": {"kitchen": 1.0}}, gt)


def test_object_presence_auroc_per_object_and_pooled():
    truth = {"r1": {"cup": 1, "book": 0}, "r2": {"cup": 0, "book": 2}, "r3": {"cup": True, "book": 1}}
    pred = {
        "r1": {"cup": 0.9, "book": {"p_present": 0.3, "expected_count": 0.4}},
        "r2": {"cup": 0.2, "book": 0.6},
        "r3": {"cup": 0.7, "book": 0.2},
    }
    out = object_presence_auroc(pred, truth)
    assert out["per_object"]["cup"] == 1.0  # positives 0.9, 0.7 above negative 0.2
    assert out["per_object"]["book"] == pytest.approx(0.5)  # positives 0.6, 0.2 vs negative 0.3
    assert out["macro"] == pytest.approx(0.75) and out["n_pairs"] == 6 and out["n_undefined"] == 0
    y = [1, 0, 0, 1, 1, 1]
    s = [0.9, 0.3, 0.2, 0.6, 0.7, 0.2]
    assert out["pooled"] == pytest.approx(skm.roc_auc_score(y, s))
    # only the hidden pairs: cup in r1 and r2 -> defined; book in r3 only -> undefined (NaN)
    sub = object_presence_auroc(pred, truth, pairs=[("r1", "cup"), ("r2", "cup"), ("r3", "book")])
    assert sub["per_object"]["cup"] == 1.0 and math.isnan(sub["per_object"]["book"]) and sub["n_undefined"] == 1
    with pytest.raises(EvaluationError, match="predictions have no entry for object 'cup' in room 'r4'"):
        object_presence_auroc(pred, {"r4": {"cup": 1}})
    with pytest.raises(EvaluationError, match=r"predictions\['r1'\]\['cup'\] = 1.5 is not a probability"):
        object_presence_auroc({"r1": {"cup": 1.5}}, {"r1": {"cup": 1}})


def test_compare_to_baseline_deltas():
    prior = np.tile([0.5, 0.3, 0.2], (len(TRUE), 1))
    out = compare_to_baseline(PROBA, prior, TRUE, CLASSES)
    assert out["baseline"]["accuracy"] == pytest.approx(2 / 6)  # the prior always says kitchen
    assert out["delta"]["accuracy"] == pytest.approx(4 / 6 - 2 / 6)
    assert out["delta"]["brier"] == pytest.approx(brier_score(PROBA, TRUE, CLASSES) - brier_score(prior, TRUE, CLASSES))


def test_segmentation_counts_over_and_under():
    from semgraph.evaluation.metrics import segmentation_counts

    overlap = {"r1": {"corridor": 5}, "r2": {"corridor": 3}, "r3": {"office1": 4, "office2": 4},
               "r4": {"office3": 6, "corridor": 1}, "r5": {}}
    s = segmentation_counts(overlap)
    # owners: corridor <- r1, r2; office1 <- r3 (tie broken by name); office3 <- r4
    assert s["mapped_rooms"] == 4 and s["true_rooms"] == 3
    assert s["mapped_per_true"] == pytest.approx(4 / 3)
    assert s["over_segmented"] == 1 and s["extra_pieces"] == 1
    assert s["under_segmented"] == 1  # r3 merges two offices; r4's one corridor place is below 25 %
    with pytest.raises(EvaluationError, match="min_share"):
        segmentation_counts(overlap, min_share=0.8)


def test_bayes_posterior_matches_direct_products():
    from semgraph.evaluation.metrics import bayes_posterior

    prior = np.array([0.5, 0.3, 0.2])
    lik = np.array([[0.1, 0.4, 0.4], [0.0, 1.0, 2.0]])
    post = bayes_posterior(np.log(prior), np.log(np.where(lik > 0, lik, 1e-300)))
    direct = prior * lik
    np.testing.assert_allclose(post, direct / direct.sum(axis=1, keepdims=True), atol=1e-12)
    with pytest.raises(EvaluationError, match="zero probability"):
        bayes_posterior(np.log(prior), np.full((1, 3), -np.inf))


def test_ece_if_calibrated_matches_the_binomial_law_on_one_bin():
    """One confidence bin of n samples at confidence c: a calibrated predictor's ECE is |X/n - c| with
    X ~ Binomial(n, c); the resampled p-value equals the exact tail probability (scipy.stats.binom)."""
    from scipy.stats import binom

    from semgraph.evaluation.metrics import ece_if_calibrated

    n, c, right = 50, 0.72, 30  # observed accuracy 0.6 at confidence 0.72
    p = np.tile([c, 1 - c], (n, 1))
    y = ["a"] * right + ["b"] * (n - right)
    band = ece_if_calibrated(p, y, ["a", "b"], n_draws=4000, seed=1)
    assert band["observed"] == pytest.approx(abs(right / n - c))
    k = np.arange(n + 1)
    dev = np.abs(k / n - c)
    exact_p = float(binom.pmf(k, n, c)[dev >= band["observed"] - 1e-12].sum())
    assert band["p_value"] == pytest.approx(exact_p, abs=0.025)
    # the band's ends are deviations that the binomial law puts inside its central 90 %
    cdf = lambda t: float(binom.pmf(k, n, c)[dev <= t + 1e-12].sum())  # noqa: E731
    assert cdf(band["lo"]) >= 0.02 and cdf(band["hi"]) >= 0.9 and cdf(band["hi"] - 1e-3) <= 0.97


def test_ece_if_calibrated_separates_noise_from_miscalibration():
    from semgraph.evaluation.metrics import ece_if_calibrated

    rng = np.random.default_rng(4)
    conf = rng.uniform(0.4, 1.0, 150)
    p = np.column_stack([conf, 1 - conf])
    inside = 0
    for _ in range(20):  # outcomes drawn from the predictor's own probabilities: calibrated
        y = np.where(rng.random(150) < conf, "a", "b")
        band = ece_if_calibrated(p, y, ["a", "b"], n_draws=500, seed=int(rng.integers(1 << 30)))
        inside += band["lo"] <= band["observed"] <= band["hi"]
        assert 0.0 < band["median"] < 0.15  # a calibrated model's ECE on 150 samples is not 0
    assert inside >= 15
    # confident and right only half of the time: far outside the band
    y = np.where(rng.random(150) < 0.5, "a", "b")
    bad = ece_if_calibrated(p, y, ["a", "b"], n_draws=500)
    assert bad["observed"] > bad["hi"] and bad["p_value"] < 0.01
    with pytest.raises(EvaluationError, match="level"):
        ece_if_calibrated(p, y, ["a", "b"], level=1.5)


def test_paired_log_loss_difference_against_brute_force_enumeration():
    """Two clusters: the bootstrap distribution of the ratio estimator has only three distinct outcomes
    (both draws the same cluster, or one of each), so its SD can be written out exactly."""
    from semgraph.evaluation.metrics import paired_log_loss_difference

    a = np.array([0.5, 0.5, 0.5, 0.9])          # cluster x: rooms 0-2, cluster y: room 3
    ref = np.array([0.9, 0.9, 0.9, 0.9])
    d = paired_log_loss_difference(a, ref, ["x", "x", "x", "y"], n_boot=20000, seed=3)
    per_room = np.log(ref) - np.log(a)
    assert d["difference"] == pytest.approx(per_room.mean()) and d["clusters"] == 2 and d["n"] == 4
    # outcomes: (x, x) mean = log(1.8); (y, y) = 0; (x, y) or (y, x) = 3 log(1.8) / 4
    vals = np.array([np.log(1.8), 0.0, 3 * np.log(1.8) / 4])
    probs = np.array([0.25, 0.25, 0.5])
    sd = np.sqrt(probs @ (vals - probs @ vals) ** 2)
    assert d["se"] == pytest.approx(sd, rel=0.03)


@pytest.mark.parametrize("args, match", [
    (([0.5], [0.5, 0.5], ["a"]), "1-D of one length"),
    (([], [], []), "no samples"),
    (([1.5], [0.5], ["a"]), "probabilities in"),
    (([np.nan], [0.5], ["a"]), "probabilities in"),
])
def test_paired_log_loss_difference_rejects_bad_input(args, match):
    from semgraph.evaluation.metrics import EvaluationError, paired_log_loss_difference

    with pytest.raises(EvaluationError, match=match):
        paired_log_loss_difference(*args)
