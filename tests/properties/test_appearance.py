"""Appearance descriptors, the torch MLP classifier, the LSTM temporal model and the simulated sensor."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import balanced_accuracy_score

from semgraph.properties.appearance import (
    AppearanceClassifier,
    AppearanceDescriptor,
    AppearanceError,
    ORBVocabulary,
    TemporalSceneModel,
    check_image,
    colour_histogram,
    gradient_histograms,
)
from semgraph.properties.appearance_simulation import (
    APPEARANCE_CLASSES,
    SimulatedAppearanceSensor,
    uniform_confusion,
)
from semgraph.properties.base import PropertyModel, get_property_model


@pytest.fixture
def torch():
    """torch (the optional ``vision`` extra), on one thread; only the tests of the torch models skip without it."""
    torch = pytest.importorskip("torch", reason="torch is the optional 'vision' extra")
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield torch
    torch.set_num_threads(old)


def synthetic_image(cls: int, rng: np.random.Generator, size: int = 64) -> np.ndarray:
    """Four 'scene' classes: two share a reddish colour and differ in stripe direction, two share a
    bluish colour and differ in texture (checker vs random speckle)."""
    base = np.array([(60, 60, 190), (60, 60, 190), (190, 90, 60), (190, 90, 60)][cls]) + rng.integers(-25, 25, 3)
    yy, xx = np.mgrid[:size, :size]
    period = int(rng.integers(5, 8))
    pat = [((xx // period) % 2) * 70, ((yy // period) % 2) * 70, (((xx // period) + (yy // period)) % 2) * 70,
           rng.integers(0, 70, (size, size))][cls]
    img = base[None, None, :] + pat[..., None] + rng.normal(0, 8, (size, size, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


def dataset(n_per_class: int, seed: int):
    rng = np.random.default_rng(seed)
    X = [synthetic_image(c, rng) for c in range(4) for _ in range(n_per_class)]
    y = np.array([f"c{c}" for c in range(4) for _ in range(n_per_class)])
    return X, y


# ----------------------------------------------------------------------------- descriptors
def test_descriptors_shapes_and_discrimination():
    rng = np.random.default_rng(0)
    a, b = synthetic_image(0, rng), synthetic_image(1, rng)
    ch = colour_histogram(a)
    assert ch.shape == (8 * 4 + 4,) and np.isclose(ch[:32].sum(), 1) and np.isclose(ch[32:].sum(), 1)
    ga, gb = gradient_histograms(a), gradient_histograms(b)
    assert ga.shape == (3 * 8 * 4,)
    # vertical vs horizontal stripes of the same colour family: orientation histograms differ far
    # more than between two images of the same class
    ga2 = gradient_histograms(synthetic_image(0, rng))
    assert np.abs(ga - gb).sum() > 3 * np.abs(ga - ga2).sum()
    red, blue = colour_histogram(synthetic_image(0, rng)), colour_histogram(synthetic_image(2, rng))
    assert np.abs(red - blue)[:32].sum() > 1.9  # disjoint hue-saturation histograms
    flat = np.full((32, 32, 3), 128, np.uint8)
    assert np.all(gradient_histograms(flat) == 0)
    vocab = ORBVocabulary(n_words=8).fit([synthetic_image(c, rng) for c in range(4) for _ in range(3)])
    h = vocab.transform([a, flat])
    assert h.shape == (2, 8) and np.isclose(h[0].sum(), 1) and np.all(h[1] == 0)
    d = AppearanceDescriptor(n_words=8).fit([a, b, synthetic_image(3, rng)])
    assert d.transform([a]).shape == (1, d.dimension)


def test_bad_images_raise_clear_errors():
    with pytest.raises(AppearanceError, match="empty"):
        check_image(np.zeros((0, 0, 3), np.uint8))
    with pytest.raises(AppearanceError, match="dtype is float64"):
        check_image(np.zeros((32, 32, 3)))
    with pytest.raises(AppearanceError, match="smaller than"):
        check_image(np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(AppearanceError, match="None"):
        colour_histogram(None)
    assert check_image(np.zeros((20, 20), np.uint8)).shape == (20, 20, 3)
    X, y = dataset(3, 0)
    with pytest.raises(AppearanceError, match=r"X\[1\]: image dtype is float32"):
        AppearanceClassifier(epochs=1, n_words=0).fit([X[0], X[1].astype(np.float32)] + X[2:], y)
    with pytest.raises(AppearanceError, match="single image|one image"):
        AppearanceClassifier(epochs=1, n_words=0).fit(X[0], y[:1])
    with pytest.raises(AppearanceError, match="not fitted|fewer than n_words"):
        ORBVocabulary(n_words=4).transform(X[:1])


# ----------------------------------------------------------------------------- classifier
def test_classifier_learns_synthetic_scenes_and_round_trips(tmp_path, torch):
    X, y = dataset(20, 1)
    Xt, yt = dataset(8, 2)
    clf = AppearanceClassifier(epochs=60, n_words=16, seed=0).fit(X, y)
    assert list(clf.classes_) == ["c0", "c1", "c2", "c3"]
    P = clf.predict_proba(Xt)
    assert P.shape == (32, 4) and np.allclose(P.sum(axis=1), 1)
    acc = np.mean(clf.predict(Xt) == yt)
    assert acc >= 0.9, acc
    assert clf.loss_curve_[-1] < clf.loss_curve_[0]
    path = clf.save(tmp_path / "appearance.joblib")
    back = PropertyModel.load(path)
    np.testing.assert_allclose(back.predict_proba(Xt), P)
    assert get_property_model("appearance") is AppearanceClassifier


def test_classifier_on_precomputed_descriptors(torch):
    rng = np.random.default_rng(3)
    F = np.vstack([rng.normal(m, 1.0, (40, 5)) for m in (0.0, 2.0, 4.0)])
    y = np.repeat(["a", "b", "c"], 40)
    clf = AppearanceClassifier(precomputed=True, epochs=40, hidden=16).fit(F, y)
    assert np.mean(clf.predict(F) == y) > 0.8
    with pytest.raises(AppearanceError, match="5"):
        clf.predict_proba(F[:, :3])
    with pytest.raises(AppearanceError, match="NaN"):
        clf.predict_proba(np.full((2, 5), np.nan))


# ----------------------------------------------------------------------------- temporal model
def _sequence(rng, K=4, T=80, noise=0.9):
    labs, c = [], int(rng.integers(K))
    while len(labs) < T:
        labs += [c] * int(rng.integers(15, 30))
        c = int((c + rng.integers(1, K)) % K)
    labs = np.array(labs[:T])
    X = np.eye(K)[labs] + rng.normal(0, noise, (T, K))
    return X, np.array([f"s{v}" for v in labs])


def test_lstm_smooths_noisy_per_frame_evidence(tmp_path, torch):
    rng = np.random.default_rng(0)
    train = [_sequence(rng) for _ in range(30)]
    test = [_sequence(rng) for _ in range(10)]
    m = TemporalSceneModel(hidden=16, epochs=30, window=24).fit([a for a, _ in train], [b for _, b in train])
    P = m.predict_proba([a for a, _ in test])
    truth = np.concatenate([b for _, b in test])
    frames = np.concatenate([a for a, _ in test])
    per_frame = np.mean(np.array([f"s{v}" for v in frames.argmax(axis=1)]) == truth)
    lstm = np.mean(m.classes_[P.argmax(axis=1)] == truth)
    assert P.shape == (800, 4) and np.allclose(P.sum(axis=1), 1)
    assert lstm > per_frame + 0.1, (lstm, per_frame)
    # a single sequence gives (T, K); outputs are causal: a later frame does not change earlier outputs
    one = m.predict_proba(test[0][0])
    cut = m.predict_proba(test[0][0][:40])
    np.testing.assert_allclose(one[:40], cut, atol=1e-6)
    back = TemporalSceneModel.load(m.save(tmp_path / "lstm.joblib"))
    np.testing.assert_allclose(back.predict_proba(test[1][0]), m.predict_proba(test[1][0]))
    with pytest.raises(AppearanceError, match="features per frame"):
        m.predict_proba(np.zeros((5, 3)))
    with pytest.raises(AppearanceError, match="labels"):
        TemporalSceneModel(epochs=1).fit([np.zeros((5, 4))], [np.array(["a", "b"])])
    with pytest.raises(AppearanceError, match="NaN"):
        TemporalSceneModel(epochs=1).fit([np.full((5, 4), np.nan)], [np.array(["a"] * 5)])


# ----------------------------------------------------------------------------- simulated sensor
def test_simulated_sensor_default_matches_paper_rate():
    s = SimulatedAppearanceSensor(seed=1)
    assert list(s.classes_) == list(APPEARANCE_CLASSES) and len(s.classes_) == 7
    assert s.class_averaged_rate == pytest.approx(0.849)
    truth = np.random.default_rng(0).integers(0, 7, 20000)
    P, pred = s.sample(truth)
    assert P.shape == (20000, 7) and np.allclose(P.sum(axis=1), 1) and np.all(P >= 0)
    assert np.all(P.argmax(axis=1) == pred)
    rate = balanced_accuracy_score(truth, P.argmax(axis=1))  # class-averaged rate, scikit-learn
    assert abs(rate - 0.849) < 0.01
    # confident when right, less so when wrong
    right = pred == truth
    assert P.max(axis=1)[right].mean() > P.max(axis=1)[~right].mean() + 0.1
    # seeded: same seed, same output; reset restarts the stream
    s2 = SimulatedAppearanceSensor(seed=1)
    np.testing.assert_array_equal(s2.predict_proba(truth), P)
    assert not np.array_equal(s2.predict_proba(truth), P)  # the stream moves on
    s2.reset()
    np.testing.assert_array_equal(s2.predict_proba(truth), P)


def test_simulated_sensor_custom_confusion_and_bad_input():
    C = np.array([[0.9, 0.1, 0.0], [0.3, 0.6, 0.1], [0.0, 0.5, 0.5]])
    s = SimulatedAppearanceSensor(classes=["a", "b", "c"], confusion=C, seed=4)
    truth = np.repeat(["a", "b", "c"], 5000)
    P = s.predict_proba(truth)
    t = np.repeat([0, 1, 2], 5000)
    emp = np.array([[np.mean(P[t == i].argmax(1) == j) for j in range(3)] for i in range(3)])
    np.testing.assert_allclose(emp, C, atol=0.02)
    assert balanced_accuracy_score(t, P.argmax(1)) == pytest.approx(np.mean(np.diag(C)), abs=0.015)
    fp = SimulatedAppearanceSensor.from_predictions(["a", "a", "b"], ["a", "b", "b"], ["a", "b", "c"])
    np.testing.assert_allclose(fp.confusion[0], [0.5, 0.5, 0.0])
    np.testing.assert_allclose(fp.confusion[2], uniform_confusion(3, 0.849)[2])
    with pytest.raises(ValueError, match="row 1"):
        SimulatedAppearanceSensor(classes=["a", "b"], confusion=[[1.0, 0.0], [0.5, 0.6]])
    with pytest.raises(ValueError, match="unknown appearance category 'zzz'"):
        s.predict_proba(["a", "zzz"])
    with pytest.raises(ValueError, match="indices"):
        s.predict_proba([0, 7])
    with pytest.raises(ValueError, match="empty"):
        s.predict_proba([])
