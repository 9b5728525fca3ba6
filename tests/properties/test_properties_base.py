"""Property-model protocol: base class, persistence, registry, viewpoint accumulation, metrics."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone

from semgraph.properties import registry
from semgraph.properties.base import (
    PropertyModel,
    PropertyModelError,
    ViewpointAccumulator,
    available_property_models,
    check_proba,
    class_averaged_rate_from_confusion,
    confusion_matrix,
    expected_calibration_error,
    get_property_model,
    register_lazy_property_model,
    register_property_model,
    reliability_table,
    unregister_property_model,
)


class NearestMean(PropertyModel):
    """A tiny user model: softmax of negative distances to the class means."""

    property_name = "toy"

    def __init__(self, temperature: float = 1.0):
        self.temperature = temperature

    def fit(self, X, y):
        X = np.asarray(X, float)
        y = self._check_labels(y, X.shape[0])
        self.classes_ = np.unique(y)
        self.means_ = np.stack([X[y == c].mean(axis=0) for c in self.classes_])
        return self

    def predict_proba(self, X):
        self._check_fitted()
        d = np.linalg.norm(np.asarray(X, float)[:, None, :] - self.means_[None], axis=2)
        z = np.exp(-(d - d.min(axis=1, keepdims=True)) / self.temperature)
        return z / z.sum(axis=1, keepdims=True)


def _toy_data():
    rng = np.random.default_rng(0)
    X = np.concatenate([rng.normal(0, 0.3, (20, 2)), rng.normal(3, 0.3, (20, 2))])
    y = np.array(["a"] * 20 + ["b"] * 20)
    return X, y


def test_user_model_protocol_and_sklearn_compat(tmp_path):
    X, y = _toy_data()
    m = NearestMean(temperature=0.5).fit(X, y)
    assert list(m.classes_) == ["a", "b"]
    p = m.predict_proba(X)
    assert p.shape == (40, 2) and np.allclose(p.sum(axis=1), 1)
    assert (m.predict(X) == y).mean() == 1.0
    assert m.score(X, y) == 1.0  # ClassifierMixin
    c = clone(m)
    assert c.get_params() == {"temperature": 0.5} and not c.is_fitted
    path = m.save(tmp_path / "m.skops")
    loaded = NearestMean.load(path)
    assert np.allclose(loaded.predict_proba(X), p)
    # through the base class, a user's class is only built when trusted (named or registered)
    with pytest.raises(PropertyModelError, match="untrusted types.*NearestMean"):
        PropertyModel.load(path)
    assert PropertyModel.load(path, trusted=[f"{__name__}.NearestMean"]).property_name == "toy"


def test_unfitted_and_bad_labels():
    with pytest.raises(PropertyModelError, match="not fitted"):
        NearestMean().predict_proba(np.zeros((1, 2)))
    with pytest.raises(PropertyModelError, match="2 distinct"):
        NearestMean().fit(np.zeros((3, 2)), ["a", "a", "a"])
    with pytest.raises(PropertyModelError, match="3 samples but y has 2"):
        NearestMean().fit(np.zeros((3, 2)), ["a", "b"])


def test_load_rejects_foreign_files(tmp_path):
    import joblib

    from semgraph.properties.model_io import write_model_file

    bad = tmp_path / "x.skops"
    write_model_file({"something": 1}, bad)
    with pytest.raises(PropertyModelError, match="not a semgraph property model"):
        PropertyModel.load(bad)
    old = tmp_path / "old.joblib"
    joblib.dump({"something": 1}, old)
    with pytest.raises(PropertyModelError, match="allow_pickle=True"):
        PropertyModel.load(old)
    with pytest.raises(PropertyModelError, match="not a semgraph property model"):
        PropertyModel.load(old, allow_pickle=True)  # an explicit trust flag reads it
    txt = tmp_path / "t.skops"
    txt.write_text("hello")
    with pytest.raises(PropertyModelError, match="not a skops model file"):
        PropertyModel.load(txt)
    with pytest.raises(FileNotFoundError):
        PropertyModel.load(tmp_path / "missing.skops")
    X, y = _toy_data()
    path = NearestMean().fit(X, y).save(tmp_path / "m.skops")

    class Other(PropertyModel):
        pass

    with pytest.raises(PropertyModelError, match="untrusted types"):
        Other.load(path)
    with pytest.raises(PropertyModelError, match="not a Other"):
        Other.load(path, trusted=[f"{__name__}.NearestMean"])


def test_registry_decorator_lookup_and_conflicts():
    name = "toy_registry_test"
    try:
        register_property_model(name)(NearestMean)
        assert get_property_model(name) is NearestMean
        assert name in available_property_models()
        register_property_model(name, NearestMean)  # same class again: fine

        class Different(NearestMean):
            pass

        with pytest.raises(PropertyModelError, match="already registered"):
            register_property_model(name, Different)
        register_property_model(name, Different, overwrite=True)
        assert get_property_model(name) is Different
    finally:
        unregister_property_model(name)
    with pytest.raises(KeyError, match="no property model registered"):
        get_property_model(name)
    with pytest.raises(PropertyModelError, match="lacks"):
        register_property_model("broken", object)
    with pytest.raises(PropertyModelError, match="non-empty"):
        register_property_model("", NearestMean)


def test_builtin_models_registered_lazily():
    names = available_property_models()
    assert {"shape", "size", "doorway"} <= set(names)
    assert get_property_model("shape").property_name == "shape"
    assert get_property_model("doorway").property_name == "doorway"


def test_lazy_registration(tmp_path, monkeypatch):
    mod = tmp_path / "my_semgraph_plugin.py"
    mod.write_text(
        "from semgraph.properties.base import register_property_model\n"
        "from semgraph.properties.shape_size import ShapeModel\n"
        "@register_property_model('plugin_shape')\n"
        "class PluginShape(ShapeModel):\n    property_name = 'plugin_shape'\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    register_lazy_property_model("plugin_shape", "my_semgraph_plugin")
    try:
        assert get_property_model("plugin_shape").__name__ == "PluginShape"
    finally:
        unregister_property_model("plugin_shape")
        registry._BUILTIN_MODULES.pop("plugin_shape")


def test_check_proba():
    assert check_proba([0.2, 0.8]).shape == (1, 2)
    with pytest.raises(PropertyModelError, match="NaN"):
        check_proba([np.nan, 1.0])
    with pytest.raises(PropertyModelError, match="sums to"):
        check_proba([0.2, 0.2])
    with pytest.raises(PropertyModelError, match="negative"):
        check_proba([-0.5, 1.5])
    with pytest.raises(PropertyModelError, match="expected 3"):
        check_proba([0.5, 0.5], 3)


def test_accumulator_viewpoints_weigh_equally_and_threshold():
    acc = ViewpointAccumulator(["a", "b"], threshold=0.1, n_heading_bins=4)
    assert acc.update("p1", [0.9, 0.1], heading=0.0) is True  # first: always significant
    # many repeated observations from the same viewpoint do not change the distribution
    for _ in range(20):
        assert acc.update("p1", [0.9, 0.1], heading=0.05) is False
    assert np.allclose(acc.distribution("p1"), [0.9, 0.1])
    # one observation from a new viewpoint counts as much as the 21 from the first one
    assert acc.update("p1", [0.1, 0.9], heading=np.pi) is True
    assert np.allclose(acc.distribution("p1"), [0.5, 0.5])
    assert np.allclose(acc.published("p1"), [0.5, 0.5])
    assert acc.n_observations("p1") == 22
    # a small change stays below the threshold; the published distribution is kept
    assert acc.update("p1", [0.6, 0.4], heading=np.pi / 2) is False
    assert np.allclose(acc.published("p1"), [0.5, 0.5])
    d = acc.as_dict("p1")
    assert set(d) == {"a", "b"} and abs(sum(d.values()) - 1) < 1e-12
    # places are independent
    assert acc.update("p2", [0.3, 0.7]) is True
    assert acc.places() == ["p1", "p2"]
    acc.reset("p1")
    assert "p1" not in acc and acc.published("p1") is None
    with pytest.raises(KeyError):
        acc.distribution("p1")


def test_accumulator_log_mode_and_batches():
    acc = ViewpointAccumulator(["a", "b", "c"], mode="log", n_heading_bins=2)
    acc.add(1, np.array([[0.6, 0.3, 0.1], [0.6, 0.3, 0.1]]), heading=[0.0, np.pi])
    p = acc.distribution(1)
    expected = np.array([0.36, 0.09, 0.01]) / 0.46  # product of two equal views
    assert np.allclose(p, expected)


def test_accumulator_bad_input():
    acc = ViewpointAccumulator(["a", "b"])
    with pytest.raises(PropertyModelError, match="columns"):
        acc.update(1, [0.2, 0.3, 0.5])
    with pytest.raises(PropertyModelError, match="NaN"):
        acc.update(1, [np.nan, 1.0])
    with pytest.raises(PropertyModelError, match="heading"):
        acc.update(1, [[0.5, 0.5], [0.5, 0.5]], heading=[0.0])
    with pytest.raises(PropertyModelError, match="threshold"):
        ViewpointAccumulator(["a"], threshold=2.0)
    with pytest.raises(PropertyModelError, match="mode"):
        ViewpointAccumulator(["a"], mode="max")


def test_metrics():
    classes = ["x", "y", "z"]
    cm = confusion_matrix(["x", "x", "y", "z"], ["x", "y", "y", "y"], classes)
    assert cm.tolist() == [[1, 1, 0], [0, 1, 0], [0, 1, 0]]
    assert class_averaged_rate_from_confusion(cm) == pytest.approx((0.5 + 1 + 0) / 3)
    with pytest.raises(PropertyModelError, match="not among"):
        confusion_matrix(["q"], ["x"], classes)
    # perfectly calibrated: confidence 0.75, accuracy 0.75
    p = np.tile([0.75, 0.25, 0.0], (4, 1))
    y = ["x", "x", "x", "y"]
    assert expected_calibration_error(p, y, classes) == pytest.approx(0.0)
    rows = reliability_table(p, y, classes)
    assert sum(r["count"] for r in rows) == 4 and rows[7]["accuracy"] == 0.75
    # overconfident: confidence 1, accuracy 0.5
    p2 = np.tile([1.0, 0.0, 0.0], (2, 1))
    assert expected_calibration_error(p2, ["x", "y"], classes) == pytest.approx(0.5)
