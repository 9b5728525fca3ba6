"""Laser geometry: scan simulation, scan features, room-shape/size rules, shape/size/doorway models."""

from __future__ import annotations

import numpy as np
import pytest

from semgraph.properties.base import PropertyModelError, class_averaged_rate_from_confusion, confusion_matrix
from semgraph.properties.doorway import DoorwayModel, doorway_labels
from semgraph.properties.laser_features import FEATURE_NAMES, ScanFeatureError, clean_ranges, scan_features
from semgraph.properties.room_geometry import (
    RoomGeometryError,
    fit_room_rectangle,
    room_geometry,
    shape_label,
    size_label,
)
from semgraph.properties.shape_size import ShapeModel, SizeModel
from semgraph.slam.scan_simulation import (
    OccupancyImage,
    ScanSimulationError,
    ScanSimulator,
    beam_angles,
    occupancy_from_ros_image,
)
from tests.analytic_scans import rect_ranges

F = {n: i for i, n in enumerate(FEATURE_NAMES)}
RES = 0.02


def _box_grid(w_m: float, h_m: float, margin_px: int = 5) -> OccupancyImage:
    """Closed rectangular room of inner size w x h metres, walls 2 px thick, origin at the inner corner."""
    w, h = round(w_m / RES), round(h_m / RES)
    occ = np.ones((h + 2 * margin_px, w + 2 * margin_px), bool)
    occ[margin_px : margin_px + h, margin_px : margin_px + w] = False
    return OccupancyImage(occ, RES, (-margin_px * RES, -margin_px * RES))


_rect_ranges = rect_ranges


# ---------------------------------------------------------------- scan simulation
def test_ray_casting_matches_analytic_rectangle():
    grid = _box_grid(6.0, 4.0)
    sim = ScanSimulator(grid, max_range=10.0, noise_std=0.0)
    a = beam_angles(360)
    poses = np.array([[3.0, 2.0, 0.0], [1.0, 1.0, 0.7]])
    r, no_ret = sim.cast(poses, a)
    assert not no_ret.any()
    for k, (x, y, th) in enumerate(poses):
        expected = _rect_ranges(6.0, 4.0, x, y, a + th)
        assert np.max(np.abs(r[k] - expected)) < 2.5 * RES  # within about a pixel


def test_range_limit_noise_and_pose_checks():
    grid = _box_grid(30.0, 2.0)
    sim = ScanSimulator(grid, max_range=5.0, noise_std=0.05)
    scans = sim.scan(np.array([[15.0, 1.0, 0.0]]), beam_angles(8), rng=1)
    # beams along the corridor exceed the range limit -> no return, reported as max_range
    assert scans.no_return[0, 4] and scans.no_return[0, 0]  # angles -pi and 0
    assert scans.ranges[0, 0] == 5.0
    assert not scans.no_return[0, 2] and abs(scans.ranges[0, 2] - 1.0) < 0.3  # -pi/2: wall 1 m away
    s2 = sim.scan(np.array([[15.0, 1.0, 0.0]]), beam_angles(8), rng=1)
    assert np.array_equal(scans.ranges, s2.ranges)  # reproducible with a seed
    with pytest.raises(ScanSimulationError, match="poses"):
        sim.cast(np.zeros((0, 3)), beam_angles(8))
    with pytest.raises(ScanSimulationError, match="NaN"):
        sim.cast(np.array([[np.nan, 0.0, 0.0]]), beam_angles(8))
    with pytest.raises(ScanSimulationError, match="max_range"):
        ScanSimulator(grid, max_range=-1)


def test_ros_image_thresholds():
    img = np.array([[0, 205, 254]], np.uint8)
    assert occupancy_from_ros_image(img).tolist() == [[True, True, False]]
    assert occupancy_from_ros_image(img, unknown_is_occupied=False).tolist() == [[True, False, False]]
    grid = OccupancyImage(np.zeros((10, 20), bool), 0.1, (1.0, 2.0))
    xy = np.array([[1.55, 2.25]])
    assert np.allclose(grid.pixel_to_world(grid.world_to_pixel(xy)), xy)
    assert np.allclose(grid.world_to_pixel(xy), [[5.5, 7.5]])  # row counted from the top


# ---------------------------------------------------------------- features
def test_features_circle_and_rectangle_known_geometry():
    a = beam_angles(720)
    circle = scan_features(np.full(720, 2.0), a, max_range=10.0)[0]
    assert circle[F["area"]] == pytest.approx(np.pi * 4, rel=1e-3)
    assert circle[F["perimeter"]] == pytest.approx(4 * np.pi, rel=1e-3)
    assert circle[F["compactness"]] == pytest.approx(1.0, abs=1e-3)
    assert circle[F["axis_ratio"]] == pytest.approx(1.0, abs=1e-6)
    assert circle[F["std_range"]] == pytest.approx(0.0)
    rect = scan_features(_rect_ranges(4.0, 2.0, 1.5, 1.0, a), a, max_range=10.0)[0]
    assert rect[F["area"]] == pytest.approx(8.0, rel=1e-3)
    assert rect[F["perimeter"]] == pytest.approx(12.0, rel=2e-2)
    assert rect[F["centroid_dist"]] == pytest.approx(0.5, abs=1e-2)
    assert rect[F["axis_ratio"]] == pytest.approx(0.5, abs=1e-2)
    assert rect[F["width_min"]] == pytest.approx(2.0, abs=1e-2)
    assert rect[F["box_long"]] == pytest.approx(4.0, rel=0.05)
    assert rect[F["min_range"]] == pytest.approx(1.0)


def test_features_heading_invariant_and_vectorised():
    a = beam_angles(360)
    r = _rect_ranges(5.0, 3.0, 1.0, 2.0, a)
    batch = np.stack([r, np.roll(r, 37), np.roll(r, 200)])
    f = scan_features(batch, a, 10.0)
    assert f.shape == (3, len(FEATURE_NAMES))
    assert np.allclose(f[0], f[1], rtol=1e-3, atol=1e-3) and np.allclose(f[0], f[2], rtol=1e-3, atol=1e-3)


def test_features_invalid_beams_and_bad_input():
    a = beam_angles(16)
    r = np.full(16, 3.0)
    r[[1, 5]] = np.nan
    r[7] = np.inf
    r[9] = 0.0
    clean, valid, _ = clean_ranges(r, 10.0)
    assert (~valid).sum() == 4 and np.all(clean[0, ~valid[0]] == 10.0)
    f = scan_features(r, a, 10.0)
    assert f[0, F["frac_no_return"]] == pytest.approx(4 / 16)
    assert np.all(np.isfinite(f))
    with pytest.raises(ScanFeatureError, match="empty"):
        scan_features(np.zeros((0, 16)), a)
    with pytest.raises(ScanFeatureError, match="empty"):
        scan_features(np.zeros((2, 0)), np.zeros(0))
    with pytest.raises(ScanFeatureError, match="scan 1 has no valid return"):
        scan_features(np.stack([np.full(16, 2.0), np.full(16, np.nan)]), a, 10.0)
    with pytest.raises(ScanFeatureError, match="no valid return"):
        scan_features(np.full(16, 10.0), a, 10.0)  # every beam at max range
    with pytest.raises(ScanFeatureError, match="angles must have shape"):
        scan_features(np.full(16, 2.0), a[:8])
    with pytest.raises(ScanFeatureError, match="increasing"):
        scan_features(np.full(16, 2.0), a[::-1])


# ---------------------------------------------------------------- room rules
@pytest.mark.parametrize(
    "ratio,label",
    [(0.05, "elongated"), (0.4, "elongated"), (0.4001, "rectangular"), (0.7999, "rectangular"), (0.8, "square"), (1.0, "square")],
)
def test_shape_rule_boundaries(ratio, label):
    assert shape_label(ratio) == label


@pytest.mark.parametrize("edge,label", [(0.5, "small"), (2.999, "small"), (3.0, "medium"), (4.999, "medium"), (5.0, "large"), (40, "large")])
def test_size_rule_boundaries(edge, label):
    assert size_label(edge) == label


def test_rule_bad_values():
    for bad in (0.0, 1.5, np.nan):
        with pytest.raises(RoomGeometryError, match="ratio"):
            shape_label(bad)
    for bad in (0.0, -1.0, np.inf):
        with pytest.raises(RoomGeometryError, match="longest edge"):
            size_label(bad)


def test_min_area_rectangle_of_rotated_room():
    th = np.deg2rad(30)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    poly = np.array([[0, 0], [6, 0], [6, 2], [0, 2]], float) @ rot.T + [3, -1]
    g = fit_room_rectangle(poly)
    assert g.long == pytest.approx(6, abs=1e-3) and g.short == pytest.approx(2, abs=1e-3)
    assert g.shape == "elongated" and g.size == "large" and g.area == pytest.approx(12)
    # an L-shaped room: the rectangle covers the whole outline
    L = np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 4], [0, 4]], float)
    gl = room_geometry({"r": L})["r"]
    assert (gl.long, gl.short) == pytest.approx((4, 4), abs=1e-3) and gl.shape == "square" and gl.size == "medium"
    with pytest.raises(RoomGeometryError, match="room x"):
        room_geometry({"x": [[0, 0], [1, 1]]})
    with pytest.raises(RoomGeometryError, match="degenerate"):
        fit_room_rectangle([[0, 0], [1, 0], [2, 0]])


# ---------------------------------------------------------------- models on synthetic rooms
def _synthetic_rooms(rng, n_per_room=12):
    """Scans ray-cast in boxes of several sizes; labels from the rules."""
    rooms = [(1.6, 1.5), (2.5, 2.2), (2.8, 1.0), (4.0, 3.6), (4.5, 2.5), (4.5, 1.2), (7.0, 6.5), (8.0, 4.0), (12.0, 2.0)]
    a = beam_angles(180)
    R, shape, size = [], [], []
    for w, h in rooms:
        sim = ScanSimulator(_box_grid(w, h), max_range=8.0, noise_std=0.01)
        xy = np.column_stack([rng.uniform(0.3, w - 0.3, n_per_room), rng.uniform(0.3, h - 0.3, n_per_room)])
        R.append(sim.scan(np.column_stack([xy, rng.uniform(-np.pi, np.pi, n_per_room)]), a, rng=rng).ranges)
        g = fit_room_rectangle(np.array([[0, 0], [w, 0], [w, h], [0, h]]))
        shape += [g.shape] * n_per_room
        size += [g.size] * n_per_room
    return np.concatenate(R), a, np.array(shape), np.array(size)


def test_shape_size_models_on_synthetic_rooms(tmp_path):
    rng = np.random.default_rng(0)
    R, a, shape, size = _synthetic_rooms(rng)
    Rt, _, shape_t, size_t = _synthetic_rooms(np.random.default_rng(1), n_per_room=6)
    sm = ShapeModel(max_range=8.0).fit_scans(R, a, shape)
    zm = SizeModel(max_range=8.0).fit_scans(R, a, size)
    assert list(sm.classes_) == ["elongated", "rectangular", "square"]
    assert list(zm.classes_) == ["small", "medium", "large"]
    for model, truth in ((sm, shape_t), (zm, size_t)):
        p = model.predict_proba_scans(Rt, a)
        assert p.shape == (len(truth), 3) and np.allclose(p.sum(axis=1), 1)
        cm = confusion_matrix(truth, model.classes_[p.argmax(axis=1)], model.classes_)
        assert class_averaged_rate_from_confusion(cm) > 0.7  # chance is 1/3
    loaded = ShapeModel.load(sm.save(tmp_path / "shape.joblib"))
    assert np.allclose(loaded.predict_proba_scans(Rt, a), sm.predict_proba_scans(Rt, a))


def test_model_bad_input():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(30, len(FEATURE_NAMES)))
    with pytest.raises(PropertyModelError, match="unknown shape states"):
        ShapeModel().fit(X, ["round"] * 15 + ["square"] * 15)
    with pytest.raises(PropertyModelError, match="columns"):
        ShapeModel().fit(X[:, :5], ["square"] * 15 + ["elongated"] * 15)
    Xn = X.copy()
    Xn[3, 2] = np.nan
    with pytest.raises(PropertyModelError, match="row 3"):
        ShapeModel().fit(Xn, ["square"] * 15 + ["elongated"] * 15)
    with pytest.raises(PropertyModelError, match="not fitted"):
        SizeModel().predict_proba(X)
    with pytest.raises(PropertyModelError, match="classifier"):
        ShapeModel(classifier="knn").fit(X, ["square"] * 15 + ["elongated"] * 15)
    with pytest.raises(ScanFeatureError, match="empty"):
        ShapeModel().fit_scans(np.zeros((0, 16)), beam_angles(16), [])


def test_doorway_labels_and_model():
    assert doorway_labels([True, False]).tolist() == ["doorway", "no_doorway"]
    assert doorway_labels(["DW", "CR"]).tolist() == ["doorway", "no_doorway"]
    with pytest.raises(PropertyModelError, match="0/1"):
        doorway_labels([0, 2])
    # a narrow gap (doorway) between two rooms versus room interiors
    occ = np.ones((160, 300), bool)
    occ[5:155, 5:145] = False
    occ[5:155, 155:295] = False
    occ[70:110, 145:155] = False  # 0.8 m wide, 0.2 m deep opening
    grid = OccupancyImage(occ, RES, (0.0, 0.0))
    sim = ScanSimulator(grid, max_range=8.0, noise_std=0.01)
    rng = np.random.default_rng(0)
    a = beam_angles(180)
    n = 40
    door_xy = np.column_stack([rng.uniform(2.92, 3.08, n), rng.uniform(1.45, 1.75, n)])
    room_x = np.where(rng.random(n) < 0.5, rng.uniform(0.4, 2.4, n), rng.uniform(3.6, 5.6, n))  # left or right room
    room_xy = np.column_stack([room_x, rng.uniform(0.4, 2.8, n)])
    xy = np.concatenate([door_xy, room_xy])
    scans = sim.scan(np.column_stack([xy, rng.uniform(-np.pi, np.pi, 2 * n)]), a, rng=rng).ranges
    y = np.array([True] * n + [False] * n)
    idx = rng.permutation(2 * n)
    train, test = idx[:50], idx[50:]
    m = DoorwayModel(max_range=8.0).fit_scans(scans[train], a, y[train])
    assert list(m.classes_) == ["no_doorway", "doorway"]
    p = m.p_doorway(m.features(scans[test], a))
    assert np.mean((p >= 0.5) == y[test]) > 0.85
    assert set(m.predict(m.features(scans[test], a))) <= {"doorway", "no_doorway"}


# ---------------------------------------------------------------- real COLD data
@pytest.mark.realdata
def test_cold_floor6_protocol_subsample(data_path):
    data_path("cold", "cold-groundtruth", "Stockholm", "groundtruth", "floor6", "map.png")
    from semgraph.datasets.cold import list_sequences
    from semgraph.datasets.cold_laser import cold_laser_samples

    seqs = list_sequences("Stockholm")
    train_seqs = [s for s in seqs if s.split("_")[0] in ("floor4", "floor5", "floor7") and s.endswith("cloudy_a1")]
    test_seqs = [s for s in seqs if s == "floor6_cloudy_a1"]
    tr = cold_laser_samples(train_seqs, rng=0, n_beams=180)
    te = cold_laser_samples(test_seqs, rng=1, n_beams=180)
    assert len(tr) >= 250 and len(te) >= 100 and te.doorway.sum() >= 5
    # frame check: scans from place nodes see walls around them (not all max range, not inside a wall)
    assert np.median(te.ranges) > 0.5 and np.mean(te.ranges >= te.max_range) < 0.3
    from semgraph.datasets.cold import load_groundtruth

    gt = load_groundtruth("Stockholm", "floor6")
    assert gt.is_free(te.xy).all()  # nodes.dat positions and map.yaml origin share one frame
    assert all(gt.rooms[r].contains(xy[None])[0] for r, xy in zip(te.room, te.xy))
    Xtr, Xte = scan_features(tr.ranges, tr.angles, tr.max_range), scan_features(te.ranges, te.angles, te.max_range)
    for prop, Model in (("shape", ShapeModel), ("size", SizeModel)):
        mtr, mte = getattr(tr, prop) != "", getattr(te, prop) != ""
        m = Model(classifier="svm").fit(Xtr[mtr], getattr(tr, prop)[mtr])
        cm = confusion_matrix(getattr(te, prop)[mte], m.predict(Xte[mte]), m.classes_)
        assert class_averaged_rate_from_confusion(cm) > 0.6, (prop, cm)  # chance 1/3
    from sklearn.metrics import average_precision_score

    d = DoorwayModel().fit(Xtr, tr.doorway)
    # DW places are ~8 % of the test places: a random ranking has average precision ~0.08
    assert average_precision_score(te.doorway, d.p_doorway(Xte)) > 0.3


def test_predict_likelihood_divides_out_the_training_state_frequencies():
    rng = np.random.default_rng(0)
    R, a, shape, _size = _synthetic_rooms(rng)
    keep = (shape != "square") | (rng.random(shape.size) < 0.3)    # squares rare in training
    sm = ShapeModel(max_range=8.0).fit_scans(R[keep], a, shape[keep])
    freq = np.array([np.mean(shape[keep] == s) for s in sm.classes_])
    np.testing.assert_allclose(sm.class_prior_, freq)
    X = sm.features(R[:20], a)
    post, lik = sm.predict_proba(X), sm.predict_likelihood(X)
    np.testing.assert_allclose(lik.sum(axis=1), 1.0)
    # Bayes' rule with the training prior gives the posterior back
    back = lik * freq[None, :]
    np.testing.assert_allclose(back / back.sum(axis=1, keepdims=True), post, atol=1e-12)
    # the rare state gains against the common ones
    k = list(sm.classes_).index("square")
    assert np.all(lik[:, k] / lik.max(axis=1) >= post[:, k] / post.max(axis=1) - 1e-12)
