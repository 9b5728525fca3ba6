"""Laser samples from maps drawn from floor plans (semgraph.simulation.floorplan_laser, on the simulator's
rasteriser): places keep clear of the walls, scans measure the distances a ruler gives and see through the
doors, labels follow the outline."""

from __future__ import annotations

import numpy as np
import pytest

from semgraph.datasets import DatasetFormatError
from semgraph.datasets.floorplans import FloorPlan, Portal, Space
from semgraph.ontology.geometry_classes import PAPER_CLASSES
from semgraph.simulation.floorplan_laser import floorplan_laser_samples, floorplan_place_positions
from semgraph.simulation.rasterize import rasterize_floorplan


def _rect(x0, y0, w, h):
    return np.array([[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h]], float)


def _space(sid, label, poly, kind="R"):
    return Space(sid, kind, label, poly.mean(axis=0), poly, (*poly.min(axis=0), *poly.max(axis=0)))


def _plan(door=True, extra=()):
    """A 4 m x 4 m office (x 0..4, y 0..4) beside a 4 m x 8 m corridor (x 4..8, y 0..8), a door at (4, 2)."""
    spaces = {"1": _space("1", "OFFICE", _rect(0, 0, 4, 4)), "2": _space("2", "CORRIDOR", _rect(4, 0, 4, 8), "C")}
    spaces.update({s.id: s for s in extra})
    portals = [Portal("1", "2", np.array([[4.0, 2.0], [4.0, 2.0]]))] if door else []
    return FloorPlan(None, "p", "p", "OFFICE", 0.05, spaces, portals)


def test_places_keep_clear_of_walls_lie_in_their_space_and_are_capped():
    raster = rasterize_floorplan(_plan())
    grid = raster.grid
    pos = dict(floorplan_place_positions(raster, spacing=0.5, wall_clearance=0.4, places_per_space=None, rng=1))
    rows, cols = np.nonzero(grid.occupied)                   # brute force: every obstacle cell's centre
    walls = grid.pixel_to_world(np.column_stack([cols, rows]) + 0.5)
    for sid, (x0, y0, x1, y1) in (("1", (0, -4, 4, 0)), ("2", (4, -8, 8, 0))):     # map frame: y flipped
        xy = pos[sid]
        assert len(xy) > 4
        assert np.all((xy[:, 0] > x0) & (xy[:, 0] < x1) & (xy[:, 1] > y0) & (xy[:, 1] < y1))
        nearest = np.min(np.linalg.norm(xy[:, None, :] - walls[None, :, :], axis=2), axis=1)
        assert nearest.min() >= 0.4 - 2 * grid.resolution
    capped = dict(floorplan_place_positions(raster, places_per_space=3, rng=1))
    assert all(len(v) <= 3 for v in capped.values())
    tiny = _plan(extra=[_space("3", "CLOSET", _rect(8, 0, 0.6, 0.6))])               # no point 0.4 m from its walls
    assert "3" not in dict(floorplan_place_positions(rasterize_floorplan(tiny)))


def test_scans_measure_the_drawn_walls_and_see_through_the_door():
    plan = _plan()
    s = floorplan_laser_samples([plan], PAPER_CLASSES, n_beams=360, noise_std=0.0, noise_prop=0.0, spacing=1.0,
                                places_per_space=None, rng=3)
    assert len(s) > 0 and s.ranges.shape == (len(s), 360) and np.all(np.isfinite(s.ranges))
    office = np.flatnonzero(s.room == "p/1")
    i = office[np.argmin(np.linalg.norm(s.xy[office] - [2.0, -2.0], axis=1))]     # map frame: y flipped
    x, y = s.xy[i]
    world = s.heading[i] + s.angles
    # the beam towards -x hits the wall at x = 0 (half the wall's 0.1 m thickness nearer), within a pixel or two
    west = np.argmin(np.abs(np.angle(np.exp(1j * (world - np.pi)))))
    assert s.ranges[i, west] == pytest.approx(x - 0.05, abs=0.12)
    if abs(y + 2.0) < 0.3:   # the beam towards +x leaves through the door and hits the corridor's far wall at x = 8
        east = np.argmin(np.abs(np.angle(np.exp(1j * world))))
        assert s.ranges[i, east] > 4.0
    # labels from the outlines under the paper's rules: 4 x 4 square / medium, 4 x 8 rectangular / large
    assert set(s.shape[s.room == "p/1"]) == {"square"} and set(s.size[s.room == "p/1"]) == {"medium"}
    assert set(s.shape[s.room == "p/2"]) == {"rectangular"} and set(s.size[s.room == "p/2"]) == {"large"}
    assert not s.doorway.any() and set(s.category) == {"OFFICE", "CORRIDOR"} and set(s.floor) == {"p"}


def test_scans_that_see_almost_nothing_are_left_out():
    """A place in the middle of a 40 m hall sees no wall within the 10 m range: never a COLD-like scan."""
    hall = FloorPlan(None, "h", "h", "OFFICE", 0.05, {"1": _space("1", "HALL", _rect(0, 0, 40, 40))}, [])
    s = floorplan_laser_samples([hall], PAPER_CLASSES, spacing=1.0, places_per_space=None, rng=0)
    d = np.minimum.reduce([s.xy[:, 0], s.xy[:, 1], 40 - s.xy[:, 0], 40 - s.xy[:, 1]])
    assert d.max() < 10.0 and len(s) < 40 * 40


def test_bad_plans_fail_with_a_clear_message():
    flat = Space("1", "R", "OFFICE", np.zeros(2), np.zeros((3, 2)), (0, 0, 0, 0))
    with pytest.raises(DatasetFormatError, match="floor plan x: .*no non-degenerate space"):
        floorplan_laser_samples([FloorPlan(None, "x", "x", "OFFICE", 0.05, {"1": flat}, [])], PAPER_CLASSES)
    with pytest.raises(DatasetFormatError, match="no usable place"):
        floorplan_laser_samples([_plan()], lambda poly: {"shape": "", "size": ""})


@pytest.mark.realdata
def test_every_office_floor_plan_gives_labelled_scans(data_path):
    from semgraph.datasets.floorplans import load_floorplans
    from semgraph.properties.laser_features import scan_features

    data_path("floorplans", "OFFICE")
    plans = load_floorplans("OFFICE")
    s = floorplan_laser_samples(plans, PAPER_CLASSES, n_beams=180, places_per_space=1, rng=0)
    assert set(s.floor) == {p.id for p in plans}                  # every building contributes
    assert len(s) > 300 and set(s.shape) <= {"elongated", "rectangular", "square"}
    x = scan_features(s.ranges, s.angles, s.max_range)
    assert np.all(np.isfinite(x))
