"""The laser's room-level evidence as ONE factor on a room's category: RoomCategoryModel
(semgraph.properties.room_extent), ConceptualMap.set_room_category_evidence, the map file, the mapper
and the protocol's rebuild."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.conceptual import ConceptualMap, load_map, map_from_dict
from semgraph.conceptual.query import QueryError
from semgraph.properties.base import PropertyModelError
from semgraph.properties.room_extent import RoomCategoryModel, pooled_reading_features
from tests.test_mapper import _FixedLaserModel

SHAPES = ("elongated", "rectangular", "square")
SIZES = ("small", "medium", "large")


def _office_rows(rng, n=40):
    """Extent features of singles (short side ~2.5 m) and doubles (~3.5 m), same side ratio."""
    y = np.array(["single_office", "double_office"] * (n // 2))
    short = np.where(y == "single_office", 2.5, 3.5) * np.exp(rng.normal(0, 0.05, n))
    long_ = short / 0.7
    X = np.column_stack([np.log(short * long_), short / long_, np.log(long_), np.log(short)])
    return X, y


def test_category_model_learns_what_the_shape_classes_cannot_see():
    """Singles and doubles with the same side ratio (one shape class): the model separates them by size."""
    X, y = _office_rows(np.random.default_rng(0))
    m = RoomCategoryModel().fit(X, y)
    assert m.score(X, y) == 1.0
    assert not m.fused and m.properties == () and m.reading_values is None


def _mvt_logpdf(z, mean, cov, df):
    """Multivariate Student t log density, written out (independent of scipy's)."""
    from scipy.special import gammaln

    d = len(mean)
    diff = z - mean
    maha = diff @ np.linalg.solve(cov, diff)
    return (gammaln((df + d) / 2) - gammaln(df / 2) - d / 2 * np.log(df * np.pi)
            - 0.5 * np.linalg.slogdet(cov)[1] - (df + d) / 2 * np.log1p(maha / df))


def test_category_densities_are_shrunk_student_t_by_true_room():
    """The documented model, recomputed by hand: standardised features, each category's mean shrunk by
    its number of distinct true rooms, the pooled within-category scatter widened for the mean, and a
    Student t; the pooled density for unseen categories."""
    from sklearn.covariance import LedoitWolf

    rng = np.random.default_rng(5)
    X, y = _office_rows(rng, 40)
    k = np.arange(40) // 2                                   # rows alternate single / double
    groups = np.where(y == "single_office", k % 4, 10 + k % 2)   # 4 single offices, 2 double offices
    m = RoomCategoryModel(shrinkage=3.0, df=5.0).fit(X, y, groups=groups)
    sd = X.std(axis=0)
    Z = (X - X.mean(axis=0)) / np.where(sd > 1e-9, sd, 1.0)      # (the side ratio is constant here)
    own = {c: Z[y == c].mean(axis=0) for c in ("double_office", "single_office")}
    n = {"double_office": 2, "single_office": 4}
    resid = Z - np.array([own[c] for c in y])
    W = LedoitWolf(assume_centered=True).fit(resid).covariance_
    ll = m.log_likelihood(X[:3])
    for j, c in enumerate(m.classes_):
        mean = own[c] * n[c] / (n[c] + 3.0)
        for i in range(3):
            assert ll[i, j] == pytest.approx(_mvt_logpdf(Z[i], mean, W * (1 + 1 / (n[c] + 3.0)), 5.0), rel=1e-9)
    pooled = LedoitWolf().fit(Z).covariance_
    assert m.pooled_log_likelihood(X[:1])[0] == pytest.approx(_mvt_logpdf(Z[0], np.zeros(4), pooled, 5.0), rel=1e-9)
    # more shrinkage: the categories' densities move together (weaker evidence)
    far = RoomCategoryModel(shrinkage=1e6).fit(X, y, groups=groups).log_likelihood(X[:5])
    assert np.all(np.abs(far[:, 0] - far[:, 1]) < np.abs(ll[:3, 0] - ll[:3, 1]).min() + 1e-9)


def test_per_category_scatter_is_its_own_shrunk_towards_the_pooled():
    """``scatter_shrinkage=m``: each category's scatter is ``(n_c S_c + m W) / (n_c + m)`` with S_c its
    own residual covariance (recomputed by hand); a large m gives back the pooled-scatter model."""
    from sklearn.covariance import LedoitWolf

    rng = np.random.default_rng(6)
    X, y = _office_rows(rng, 40)
    X[:, 1] += np.where(y == "double_office", rng.normal(0, 0.2, 40), rng.normal(0, 0.01, 40))  # doubles vary more
    groups = np.arange(40) % 8
    m = RoomCategoryModel(shrinkage=2.0, scatter_shrinkage=3.0).fit(X, y, groups=groups)
    Z = (X - X.mean(axis=0)) / X.std(axis=0)
    own = {c: Z[y == c].mean(axis=0) for c in m.classes_}
    resid = Z - np.array([own[c] for c in y])
    W = LedoitWolf(assume_centered=True).fit(resid).covariance_
    ll = m.log_likelihood(X[:4])
    for j, c in enumerate(m.classes_):
        n = len(np.unique(groups[y == c]))
        R = resid[y == c]
        S = (n * (R.T @ R / len(R)) + 3.0 * W) / (n + 3.0)
        for i in range(4):
            want = _mvt_logpdf(Z[i], own[c] * n / (n + 2.0), S * (1 + 1 / (n + 2.0)), 4.0)
            assert ll[i, j] == pytest.approx(want, rel=1e-9)
    i_d, i_s = list(m.classes_).index("double_office"), list(m.classes_).index("single_office")
    assert m.scatters_[i_d][1, 1] > m.scatters_[i_s][1, 1]          # the doubles' own spread is kept
    pooled = RoomCategoryModel(shrinkage=2.0).fit(X, y, groups=groups).log_likelihood(X[:4])
    near = RoomCategoryModel(shrinkage=2.0, scatter_shrinkage=1e9).fit(X, y, groups=groups).log_likelihood(X[:4])
    np.testing.assert_allclose(near, pooled, rtol=1e-6)
    with pytest.raises(PropertyModelError, match="scatter_shrinkage must be"):
        RoomCategoryModel(scatter_shrinkage=0).fit(X, y)


def test_mean_pooling_is_one_readings_worth_whatever_the_number_of_places():
    """The geometric mean of n identical readings is that reading; the product sharpens with n."""
    one = np.array([[0.7, 0.2, 0.1]])
    for n in (1, 3, 12):
        np.testing.assert_allclose(np.exp(pooled_reading_features(np.repeat(one, n, 0), pooling="mean")), one[0])
    assert pooled_reading_features(np.repeat(one, 12, 0))[0] > pooled_reading_features(np.repeat(one, 3, 0))[0]
    with pytest.raises(PropertyModelError, match="pooling must be one of"):
        pooled_reading_features(one, pooling="median")
    X, y = _office_rows(np.random.default_rng(2))
    with pytest.raises(PropertyModelError, match="reading_pooling must be one of"):
        RoomCategoryModel(reading_pooling="sum").fit(X, y)


def test_likelihood_over_gives_unseen_categories_the_pooled_density():
    X, y = _office_rows(np.random.default_rng(1))
    m = RoomCategoryModel().fit(X, y)
    cats = ["kitchen", "double_office", "single_office", "hallway"]
    L = m.likelihood_over(X[:4], cats)
    assert L.shape == (4, 4) and np.all(L >= 1e-6) and np.allclose(L.max(axis=1), 1.0)
    ll = m.log_likelihood(X[:4])
    pooled = m.pooled_log_likelihood(X[:4])
    order = [list(m.classes_).index(c) for c in ("double_office", "single_office")]
    logs = np.column_stack([pooled, ll[:, order], pooled])
    np.testing.assert_allclose(L, np.maximum(np.exp(logs - logs.max(axis=1, keepdims=True)), 1e-6))
    np.testing.assert_allclose(L[:, 0], L[:, 3])


def test_category_model_checks_its_input_and_keeps_its_parameters():
    from sklearn.base import clone

    X, y = _office_rows(np.random.default_rng(2))
    reading = (("shape", SHAPES), ("size", SIZES))
    with pytest.raises(PropertyModelError, match="room category model expects 10 feature columns"):
        RoomCategoryModel(reading_properties=reading).fit(X, y)
    with pytest.raises(PropertyModelError, match="at least two classes"):
        RoomCategoryModel().fit(X, ["kitchen"] * len(X))
    with pytest.raises(PropertyModelError, match="groups for"):
        RoomCategoryModel().fit(X, y, groups=[1, 2])
    with pytest.raises(PropertyModelError, match="shrinkage must be"):
        RoomCategoryModel(shrinkage=-1).fit(X, y)
    fitted = RoomCategoryModel().fit(X, y)
    with pytest.raises(PropertyModelError, match="finite rows of 4 features"):
        fitted.likelihood_over(np.full((1, 4), np.nan), ["kitchen"])
    m = RoomCategoryModel(shrinkage=2.0, df=3.0, reading_properties=reading)
    assert clone(m).get_params() == {"shrinkage": 2.0, "df": 3.0, "reading_properties": reading, "scatter_shrinkage": None,
                                      "reading_pooling": "product"}
    assert m.properties == ("shape", "size")


def test_category_model_files_round_trip(tmp_path):
    """Saved with the protocol's models (skops, a trusted semgraph type), read back identical."""
    from semgraph.evaluation import protocol as ep
    from semgraph.ontology import load_ontology

    rng = np.random.default_rng(3)
    X, y = _office_rows(rng)
    R = rng.normal(size=(len(X), 6))
    m = RoomCategoryModel(reading_properties=(("shape", SHAPES), ("size", SIZES))).fit(np.hstack([X, R]), y)
    models = ep.ProtocolModels(load_ontology("office"), {}, {}, room_category_models={"category": m})
    back = ep.load_protocol_models(ep.save_protocol_models(models, tmp_path / "m.skops")).room_category_models["category"]
    assert back.properties == ("shape", "size")
    np.testing.assert_allclose(back.log_likelihood(np.hstack([X, R])), m.log_likelihood(np.hstack([X, R])))


# ------------------------------------------------------------------ the conceptual map


def _lone_room_map():
    cmap = ConceptualMap("office")
    cmap.add_room("r1")
    return cmap


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(1e-3, 1e3), min_size=11, max_size=11))
def test_category_evidence_of_a_lone_room_is_prior_times_likelihood(weights):
    """Independent computation: a room without neighbours or other evidence has posterior
    prior(c) * L(c) / Z, whatever the scale of L."""
    cmap = _lone_room_map()
    assert len(cmap.categories) == len(weights)
    cmap.set_room_category_evidence("r1", dict(zip(cmap.categories, weights)))
    cmap.infer()
    prior = np.asarray(cmap.ontology.category_prior(), dtype=float)
    want = prior * np.array(weights)
    np.testing.assert_allclose(cmap.category("r1").probabilities, want / want.sum(), rtol=1e-9, atol=1e-12)


def test_category_evidence_is_replaced_not_added():
    cmap = _lone_room_map()
    lik = {c: 3.0 if c == "kitchen" else 1.0 for c in cmap.categories}
    assert cmap.set_room_category_evidence("r1", lik)
    assert not cmap.set_room_category_evidence("r1", lik)     # same: no change
    small = {**lik, "kitchen": 3.01}                          # below the change threshold ...
    assert not cmap.set_room_category_evidence("r1", small)
    assert cmap.set_room_category_evidence("r1", small, force=True)   # ... unless forced
    assert not cmap.set_room_category_evidence("r1", small, force=True)  # identical: nothing to do
    cmap.set_room_category_evidence("r1", {**lik, "kitchen": 9.0})
    cmap.infer()
    once = _lone_room_map()
    once.set_room_category_evidence("r1", {**lik, "kitchen": 9.0})
    once.infer()
    np.testing.assert_allclose(cmap.category("r1").probabilities, once.category("r1").probabilities, atol=1e-12)
    cmap.clear_room_category_evidence("r1")
    cmap.infer()
    bare = _lone_room_map()
    bare.infer()
    np.testing.assert_allclose(cmap.category("r1").probabilities, bare.category("r1").probabilities, atol=1e-12)


@pytest.mark.parametrize("bad, match", [
    ({"kitchn": 1.0}, "did you mean 'kitchen'"),
    ({"kitchen": 1.0}, "no weight for"),
    ("vector", "11 categories, got 3 numbers"),
    ("negative", "non-negative"),
    ("text", "must be a number"),
])
def test_category_evidence_errors_say_what_is_wrong(bad, match):
    cmap = _lone_room_map()
    full = {c: 1.0 for c in cmap.categories}
    bad = {"vector": [1.0, 2.0, 3.0], "negative": {**full, "kitchen": -1.0}, "text": {**full, "kitchen": "high"}}.get(
        bad, bad) if isinstance(bad, str) else bad
    with pytest.raises(QueryError, match=match):
        cmap.set_room_category_evidence("r1", bad)


def test_category_evidence_goes_with_the_room_and_through_the_map_file(tmp_path):
    cmap = ConceptualMap("office")
    cmap.add_room("r1", places=["p1"])
    cmap.add_room("r2", places=["p2"])
    cmap.connect_rooms("r1", "r2")
    lik = {c: (5.0 if c == "double_office" else 1.0) for c in cmap.categories}
    cmap.set_room_category_evidence("r1", lik)
    cmap.infer()
    path = tmp_path / "map.json"
    cmap.save(path)
    entry = next(r for r in json.loads(path.read_text())["rooms"] if r["id"] == "r1")
    assert entry["category_evidence"]["double_office"] == pytest.approx(5.0 / 15.0)
    back = load_map(path)
    back.infer()
    np.testing.assert_allclose(back.category("r1").probabilities, cmap.category("r1").probabilities, atol=1e-12)
    assert back.rooms["r2"].category_evidence is None
    # a bad entry is an error that names the file and key
    data = json.loads(path.read_text())
    data["rooms"][0]["category_evidence"] = {"double_ofice": 1.0}
    with pytest.raises(Exception, match=r"rooms\[0\]\.category_evidence"):
        map_from_dict(data, path="bad.json")
    # the absorbed room's evidence leaves with it; the kept room's stays
    cmap.merge_rooms("r2", "r1")
    assert cmap.rooms["r2"].category_evidence is None
    assert not any(v.startswith("r1.") for v in cmap.graph.likelihoods)


def test_explain_lists_the_category_evidence_once():
    cmap = _lone_room_map()
    cmap.set_room_category_evidence("r1", {c: (4.0 if c == "kitchen" else 1.0) for c in cmap.categories})
    cmap.infer()
    rows = [r for r in cmap.explain("r1").rows if r.kind == "room"]
    assert len(rows) == 1 and rows[0].strongest()[0] == "kitchen"


def test_rebuild_map_replaces_or_drops_the_category_evidence():
    from semgraph.evaluation.protocol.ablations import rebuild_map

    cmap = ConceptualMap("office")
    cmap.add_room("r1")
    cmap.add_room("r2")
    cmap.set_room_category_evidence("r1", {c: (4.0 if c == "kitchen" else 1.0) for c in cmap.categories})
    assert rebuild_map(cmap).rooms["r1"].category_evidence is not None
    assert rebuild_map(cmap, room_geometry=False).rooms["r1"].category_evidence is None
    out = rebuild_map(cmap, category_evidence={"r2": {c: 1.0 + (c == "bathroom") for c in cmap.categories}})
    assert out.rooms["r1"].category_evidence is None
    assert out.rooms["r2"].category_evidence[cmap.categories.index("bathroom")] == pytest.approx(2 / 12)


# ------------------------------------------------------------------ the mapper


class _RecordingCategoryModel(RoomCategoryModel):
    """A fitted room category model that remembers the rows it was given."""

    def __init__(self, shrinkage=4.0, df=4.0, reading_properties=(), scatter_shrinkage=None, reading_pooling="product"):
        super().__init__(shrinkage, df, reading_properties, scatter_shrinkage, reading_pooling)
        self.seen = []

    def log_likelihood(self, X):
        self.seen.append(np.asarray(X, dtype=float).copy())
        return super().log_likelihood(X)



@pytest.mark.parametrize("pooling", ["product", "mean"])
def test_room_category_model_is_the_only_route_of_the_laser_readings(pooling):
    """With a room category model the places' shape / size readings enter the map only through it:
    no place factor of shape or size, no room-level shape / size factor, one category factor per
    measured room -- the model's likelihood over the ontology's categories of the room's extent
    features followed by its pooled readings (recomputed from the mapper's accumulated readings)."""
    from semgraph.evaluation.runs import demo_robot, run_mapper
    from semgraph.mapper import MapperConfig

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        robot = demo_robot(seed=3, max_steps=200)
    laser = {"shape": _FixedLaserModel(list(SHAPES), [0.6, 0.3, 0.1]),
             "size": _FixedLaserModel(list(SIZES), [0.2, 0.3, 0.5])}
    rng = np.random.default_rng(4)
    X, y = _office_rows(rng, 60)
    y = np.where(np.arange(60) % 3 == 0, "hallway", y)
    reading = (("shape", ("square", "elongated", "rectangular")), ("size", SIZES))   # not the ontology's order
    model = _RecordingCategoryModel(reading_properties=reading, reading_pooling=pooling).fit(np.hstack([X, rng.normal(size=(60, 6))]), y)
    run = run_mapper(robot, MapperConfig(laser_models=laser, room_category_model=model, placeholder_every=50,
                                         place_geometry_readings=True))
    cmap, g = run.cmap, run.cmap.graph
    assert not {k for p in cmap.places.values() for k in p.properties} & {"shape", "size"}
    assert not any(r.geometry for r in cmap.rooms.values())
    measured = run.mapper.room_extent_features()
    assert measured
    readings = run.mapper.place_readings(("shape", "size"))
    last = model.seen[-1]
    rooms = list(measured)
    assert last.shape == (len(rooms), 4 + 3 + 3)
    want = RoomCategoryModel.likelihood_over(model, last, cmap.categories)
    for i, r in enumerate(rooms):
        assert (cmap.category_var(r) in g.likelihoods) and cmap.rooms[r].category_evidence is not None
        # the final measurement is the factor (forced, whatever the change since the last one)
        np.testing.assert_allclose(cmap.rooms[r].category_evidence, want[i] / want[i].sum(), rtol=1e-12, atol=1e-15)
        assert np.allclose(last[i, :4], measured[r])
        col = 4
        for prop, values in reading:
            per_place = [[readings[p][prop][v] for v in values] for p in cmap.rooms[r].places if p in readings]
            assert np.allclose(last[i, col:col + 3], pooled_reading_features(np.array(per_place).reshape(-1, 3),
                                                                                  pooling))
            col += 3
    for r in set(cmap.rooms) - set(measured):
        assert cmap.category_var(r) not in g.likelihoods
