"""Room extent on the laser map (semgraph.properties.room_extent) and its room-level factor in the mapper."""

from __future__ import annotations

import warnings

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.properties.base import PropertyModelError
from semgraph.properties.room_extent import (
    MIN_CELLS,
    READING_FLOOR,
    RoomExtentModel,
    extent_features,
    pooled_reading_features,
    room_cell_labels,
    room_extents,
)
from tests.test_mapper import _FixedLaserModel


def _geodesic_distances(free: np.ndarray, seeds: dict[tuple[int, int], int]) -> dict:
    """Cell -> {label: 8-neighbour step distance through free cells}: networkx, independent of cv2."""
    g = nx.Graph()
    rows, cols = free.shape
    for r in range(rows):
        for c in range(cols):
            if not free[r, c]:
                continue
            g.add_node((r, c))
            for dr, dc in ((0, 1), (1, -1), (1, 0), (1, 1)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < rows and 0 <= cc < cols and free[rr, cc]:
                    g.add_edge((r, c), (rr, cc))
    out: dict = {}
    for cell, lab in seeds.items():
        for node, d in nx.single_source_shortest_path_length(g, cell).items():
            out.setdefault(node, {}).setdefault(lab, d)
            out[node][lab] = min(out[node][lab], d)
    return out


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(4, 14), st.integers(4, 14), st.integers(1, 3), st.integers(1, 8))
def test_cells_go_to_the_geodesically_nearest_room(seed, rows, cols, n_seeds, max_steps):
    rng = np.random.default_rng(seed)
    free = rng.random((rows, cols)) < 0.75
    cells = np.argwhere(free)
    if len(cells) == 0:
        return
    pick = cells[rng.choice(len(cells), size=min(n_seeds, len(cells)), replace=False)]
    labels = np.arange(1, len(pick) + 1)
    got = room_cell_labels(free, pick, labels, resolution=0.1, max_distance=max_steps * 0.1)
    dist = _geodesic_distances(free, {tuple(map(int, c)): int(lab) for c, lab in zip(pick, labels)})
    for r in range(rows):
        for c in range(cols):
            d = dist.get((r, c), {})
            best = min(d.values()) if d else None
            if best is None or best > max_steps:  # unreachable or too far: no room
                assert got[r, c] == 0, (r, c)
            else:  # one of the nearest rooms (ties may go either way)
                assert got[r, c] in {lab for lab, v in d.items() if v == best}, (r, c, got[r, c], d)


def test_a_wall_keeps_cells_out_of_the_room_behind_it():
    """Two rooms side by side: the cells behind the wall are nearer (Euclidean) to the other room's
    place, but they are reached through the door, so they belong to their own room."""
    free = np.ones((20, 41), bool)
    free[:, 20] = False          # the wall
    free[18:20, 20] = True       # a door at the bottom
    seeds = np.array([[2, 18], [10, 30]])   # room 1's place right next to the wall, room 2's far away
    lab = room_cell_labels(free, seeds, np.array([1, 2]), resolution=0.1, max_distance=6.0)
    assert (lab[:16, 21:] == 2).all()       # behind the wall: room 2, though room 1's place is closer
    assert (lab[:12, :20] == 1).all()        # room 1 keeps its own side (room 2 reaches in by the door only)


def test_extent_features_of_a_rotated_rectangle():
    xs, ys = np.meshgrid(np.arange(0, 40), np.arange(0, 20))
    pts = np.stack([ys.ravel(), xs.ravel()], axis=1).astype(float)
    a = np.deg2rad(30)
    rot = pts @ np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]).T
    f = extent_features(np.round(rot * 3) / 3, 0.1)  # sub-cell coordinates keep every point distinct
    assert np.exp(f[0]) == pytest.approx(8.0)        # area: the cells counted
    assert f[1] == pytest.approx(0.5, abs=0.03)      # 2 m x 4 m
    assert np.exp(f[2]) == pytest.approx(4.0, abs=0.1) and np.exp(f[3]) == pytest.approx(2.0, abs=0.1)
    with pytest.raises(PropertyModelError, match="at least"):
        extent_features(np.zeros((MIN_CELLS - 1, 2)), 0.1)


def test_room_extents_skips_rooms_without_enough_free_cells():
    free = np.zeros((30, 30), bool)
    free[2:12, 2:12] = True
    ext = room_extents(free, np.array([[5, 5], [25, 25]]), ["a", "b"], resolution=0.1)
    assert set(ext) == {"a"} and np.exp(ext["a"][0]) == pytest.approx(1.0)


def test_room_extent_model_learns_a_boundary_and_gives_likelihoods():
    rng = np.random.default_rng(0)
    area = np.concatenate([rng.uniform(7, 11, 40), rng.uniform(14, 20, 40)])
    X = np.column_stack([np.log(area), rng.uniform(0.4, 0.9, 80), np.zeros(80), np.zeros(80)])
    y = ["medium"] * 40 + ["large"] * 40
    m = RoomExtentModel().fit(X, y)
    assert m.score(X, y) > 0.95
    lik = m.predict_likelihood(X)
    assert lik.shape == (80, 2) and np.allclose(lik.sum(axis=1), 1.0) and np.isfinite(lik).all()
    with pytest.raises(PropertyModelError, match="two classes"):
        RoomExtentModel().fit(X[:5], ["medium"] * 5)


class _FixedExtentModel(_FixedLaserModel):
    """A stand-in room-extent model (sklearn protocol) with a fixed output."""

    def predict_likelihood(self, X):
        return self.predict_proba(X)


@pytest.mark.parametrize("place_readings", [True, False])
def test_room_extent_enters_once_per_room_and_property(place_readings):
    """Counted on the factor graph: one likelihood on each measured room's shape / size variable,
    carrying the model's output; the places' laser readings of shape / size only when asked for."""
    from semgraph.evaluation.runs import demo_robot, run_mapper
    from semgraph.mapper import MapperConfig

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        robot = demo_robot(seed=3, max_steps=200)
    laser = {"shape": _FixedLaserModel(["elongated", "rectangular", "square"], [0.6, 0.3, 0.1]),
             "size": _FixedLaserModel(["small", "medium", "large"], [0.2, 0.3, 0.5])}
    shape_p, size_p = [0.1, 0.2, 0.7], [0.5, 0.3, 0.2]
    extent = {"shape": _FixedExtentModel(["elongated", "rectangular", "square"], shape_p),
              "size": _FixedExtentModel(["small", "medium", "large"], size_p)}
    run = run_mapper(robot, MapperConfig(laser_models=laser, room_extent_models=extent, placeholder_every=50,
                                         place_geometry_readings=place_readings))
    cmap, g = run.cmap, run.cmap.graph
    measured = run.mapper.room_extent_features()
    assert measured
    for r, room in cmap.rooms.items():
        for prop, p in (("shape", shape_p), ("size", size_p)):
            var = cmap.room_property_var(r, prop)
            assert (var in g.likelihoods) == (r in measured) == (prop in room.geometry), (r, prop)
            if r in measured:
                assert np.allclose(room.geometry[prop], p)
                assert np.allclose(g.likelihoods[var] / g.likelihoods[var].sum(), p)
    place_props = {k for p in cmap.places.values() for k in p.properties}
    assert ({"shape", "size"} <= place_props) == place_readings
    # the readings are accumulated either way, and an ablation can put them (back) in
    from semgraph.evaluation.protocol.ablations import rebuild_map

    readings = run.mapper.place_readings(("shape", "size"))
    assert readings and all(set(d) == {"shape", "size"} for d in readings.values())
    for d in readings.values():
        assert np.allclose(list(d["shape"].values()), [0.6, 0.3, 0.1]) and np.allclose(list(d["size"].values()), [0.2, 0.3, 0.5])
    places_only = rebuild_map(cmap, room_geometry=False, add_place_properties=readings)
    assert not any(r.geometry for r in places_only.rooms.values())
    assert all({"shape", "size"} <= set(places_only.places[p].properties) for p in readings)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3).filter(lambda r: sum(r) > 0),
                min_size=0, max_size=6))
def test_pooled_readings_are_the_normalised_product_of_the_places(readings):
    """Against a direct computation: the product of the places' distributions, normalised, in logs,
    clipped at READING_FLOOR (zero readings count as 1e-12); no readings -> uniform."""
    f = pooled_reading_features(np.array(readings, dtype=float).reshape(len(readings), 3))
    assert f.shape == (3,) and np.all(np.isfinite(f)) and np.all(f <= 1e-12) and np.all(f >= READING_FLOOR)
    if not readings:
        assert np.allclose(f, np.log(1 / 3))
        return
    prod = np.prod(np.maximum(np.array(readings, dtype=np.longdouble), 1e-12), axis=0)
    direct = np.log(prod / prod.sum()).astype(float)
    assert np.allclose(f, np.maximum(direct, READING_FLOOR), atol=1e-6)


def test_pooled_readings_reject_bad_input():
    with pytest.raises(PropertyModelError, match="n_places, n_values"):
        pooled_reading_features([0.5, 0.5])
    with pytest.raises(PropertyModelError, match="non-negative"):
        pooled_reading_features([[0.5, -0.1]])


def test_fused_model_uses_the_readings_and_checks_its_columns():
    """Extent features that carry nothing and readings that carry the class: the fused model learns
    the class from the readings; the plain model cannot; a wrong column count is a clear error."""
    from sklearn.base import clone

    rng = np.random.default_rng(1)
    y = np.array(["small", "large"] * 40)
    X = rng.normal(size=(80, 4))
    R = np.array([pooled_reading_features([[0.8, 0.2] if c == "small" else [0.3, 0.7]] * 3) for c in y])
    fused = RoomExtentModel(reading_values=("small", "large")).fit(np.hstack([X, R]), y)
    assert fused.fused and not RoomExtentModel().fused
    assert fused.score(np.hstack([X, R]), y) == 1.0
    assert RoomExtentModel().fit(X, y).score(X, y) < 0.8
    assert clone(fused).reading_values == ("small", "large")
    with pytest.raises(PropertyModelError, match="expects 6 feature columns"):
        RoomExtentModel(reading_values=("small", "large")).fit(X, y)


class _RecordingFusedModel(_FixedExtentModel):
    """A stand-in fused room model: fixed output, remembers the rows it was given."""

    fused = True

    def __init__(self, classes, proba, reading_values):
        super().__init__(classes, proba)
        self.reading_values = tuple(reading_values)
        self.seen = []

    def predict_likelihood(self, X):
        self.seen.append(np.asarray(X, dtype=float).copy())
        return super().predict_likelihood(X)


def test_fused_room_model_replaces_the_place_readings():
    """With a fused model the room's place readings of that property enter only through it: no place
    factor of shape (even with place_geometry_readings=True), one room factor, and the model's input is
    the room's extent features followed by the pooled readings of the room's places (recomputed here
    from the mapper's accumulated readings, in the model's value order)."""
    from semgraph.evaluation.runs import demo_robot, run_mapper
    from semgraph.mapper import MapperConfig

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        robot = demo_robot(seed=3, max_steps=200)
    shapes = ["elongated", "rectangular", "square"]
    laser = {"shape": _FixedLaserModel(shapes, [0.6, 0.3, 0.1]),
             "size": _FixedLaserModel(["small", "medium", "large"], [0.2, 0.3, 0.5])}
    order = ["square", "elongated", "rectangular"]            # not the ontology's order
    fused = _RecordingFusedModel(shapes, [0.2, 0.2, 0.6], order)
    size_ext = _FixedExtentModel(["small", "medium", "large"], [0.5, 0.3, 0.2])
    run = run_mapper(robot, MapperConfig(laser_models=laser, room_extent_models={"shape": fused, "size": size_ext},
                                         placeholder_every=50, place_geometry_readings=True))
    cmap, g = run.cmap, run.cmap.graph
    place_props = {k for p in cmap.places.values() for k in p.properties}
    assert "shape" not in place_props and "size" in place_props
    measured = run.mapper.room_extent_features()
    assert measured
    for r, room in cmap.rooms.items():
        var = cmap.room_property_var(r, "shape")
        assert (var in g.likelihoods) == (r in measured) == ("shape" in room.geometry)
        if r in measured:
            assert np.allclose(room.geometry["shape"], [0.2, 0.2, 0.6])
    # the last call (at the end of the run) saw extent + pooled readings of every measured room
    readings = run.mapper.place_readings(("shape",))
    last = fused.seen[-1]
    rooms = list(measured)
    assert last.shape == (len(rooms), 4 + 3)
    for i, r in enumerate(rooms):
        per_place = [[readings[p]["shape"][v] for v in order] for p in cmap.rooms[r].places if p in readings]
        assert np.allclose(last[i, :4], measured[r])
        assert np.allclose(last[i, 4:], pooled_reading_features(np.array(per_place).reshape(-1, 3)))


def test_rebuild_map_can_replace_the_room_factors():
    from semgraph.conceptual import ConceptualMap
    from semgraph.evaluation.protocol.ablations import rebuild_map

    cmap = ConceptualMap("office")
    cmap.add_room("room1")
    cmap.add_room("room2")
    cmap.set_room_geometry("room1", "size", {"small": 0.7, "medium": 0.2, "large": 0.1})
    out = rebuild_map(cmap, replace_room_geometry={"room2": {"size": {"small": 0.1, "medium": 0.1, "large": 0.8}}})
    assert not out.rooms["room1"].geometry
    assert np.allclose(out.rooms["room2"].geometry["size"], [0.1, 0.1, 0.8])
