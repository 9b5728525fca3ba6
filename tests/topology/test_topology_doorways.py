"""Template doorway detector on simulated scans of synthetic grids."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.topology.doorways import (
    DoorwayTemplate,
    detect_doorway,
    place_doorway_probabilities,
)
from semgraph.topology.grid import GridView
from semgraph.topology.visibility import virtual_scan

RES = 0.05
FRONT = np.deg2rad(np.arange(-90, 90.5, 0.5))      # a 180 degree laser, 0.5 degree steps
FULL = np.deg2rad(np.arange(-180, 180, 1.0))


def box(walls, size=200):
    occ = np.zeros((size, size), bool)
    occ[:2] = occ[-2:] = True
    occ[:, :2] = occ[:, -2:] = True
    for r0, r1, c0, c1 in walls:
        occ[r0:r1, c0:c1] = True
    return GridView(~occ, occ, RES, (0.0, 0.0))


def door_world(width=0.9):
    """Two 5 m rooms split by a wall at x = 4.9-5.1 m with a door of ``width`` centred at y = 5 m."""
    half = round(width / 2 / RES)
    return box([(0, 100 - half, 98, 102), (100 + half, 200, 98, 102)])


def corridor_world(width=0.9):
    half = round(width / 2 / RES)
    return box([(0, 100 - half, 0, 200), (100 + half, 200, 0, 200)])


def scan(view, xy, heading, angles=FRONT, max_range=8.0):
    return virtual_scan(view, xy, angles + heading, max_range), angles


def prob(view, xy, heading, angles=FRONT):
    r, a = scan(view, xy, heading, angles)
    return detect_doorway(r, a, max_range=8.0).probability


def test_robot_in_doorway_scores_high():
    det = detect_doorway(*scan(door_world(), (5.0, 5.0), 0.0), max_range=8.0)
    assert det.probability > 0.9
    assert det.width == pytest.approx(0.95, abs=0.1)     # 0.9 m opening, +- a cell on each side
    assert abs(det.center[0]) < 0.15 and abs(det.center[1]) < 0.1
    assert abs(np.cos(det.normal)) > 0.95                 # passing direction along x
    # Full-circle scan, any heading.
    assert prob(door_world(), (5.0, 5.1), 1.0, FULL) > 0.9


@pytest.mark.parametrize("xy", [(3.0, 5.0), (4.0, 5.0), (6.5, 5.0), (2.5, 2.5)])
def test_inside_rooms_scores_low(xy):
    assert prob(door_world(), xy, 0.0) < 0.05
    assert prob(door_world(), xy, 0.0, FULL) < 0.05


@pytest.mark.parametrize("heading", [0.0, np.pi / 2])
def test_narrow_corridor_is_not_a_door(heading):
    assert prob(corridor_world(0.9), (5.0, 5.0), heading, FULL) < 0.05


def test_width_outside_door_range_scores_low():
    assert prob(door_world(2.0), (5.0, 5.0), 0.0) < 0.05
    assert prob(door_world(0.5), (5.0, 5.0), 0.0) < 0.05


def test_score_is_smooth_in_offset():
    xs = np.linspace(5.0, 5.8, 9)
    ps = np.array([prob(door_world(), (x, 5.0), 0.0, FULL) for x in xs])
    assert ps[0] > 0.9 and ps[-1] < 0.05
    assert np.all(np.diff(ps) <= 1e-9)                    # decreases as the robot leaves the door
    assert np.any((ps > 0.05) & (ps < 0.95))              # with intermediate values (not a step)


def test_no_returns_and_bad_input():
    a = FRONT
    assert detect_doorway(np.full_like(a, np.inf), a).probability == 0.0
    with pytest.raises(ValueError, match="same length"):
        detect_doorway(np.ones(3), np.ones(4))
    with pytest.raises(ValueError, match="min_width"):
        DoorwayTemplate(min_width=1.5, max_width=1.0)


def test_place_probabilities_take_best_nearby_scan():
    out = place_doorway_probabilities({0: (0.0, 0.0), 1: (5.0, 5.0)},
                                      np.array([[0.1, 0.0], [0.3, 0.0], [9.0, 9.0]]), np.array([0.2, 0.7, 0.9]),
                                      radius=0.5)
    assert out == {0: 0.7, 1: 0.0}


@pytest.mark.realdata
def test_intel_detections_lie_in_narrow_passages(data_path):
    """Intel Research Lab (corrected CARMEN log, 910 scans of a 180 degree laser): every scan the
    template calls a doorway (score >= 0.5) is taken where the map is narrow.

    Measured: 19 detections, all with a clearance (distance from the scan pose to the nearest
    occupied cell of the grid built from the same log) between 0.33 and 0.55 m, i.e. in openings
    narrower than ~1.1 m, while the median clearance over all scan poses is 0.76 m and only 24 % of
    the poses have a clearance under 0.6 m.
    """
    from semgraph.slam.carmen import read_carmen
    from semgraph.slam.scan_update import (
        InverseSensorModel,
        grid_for_scans,
        integrate_scans,
    )
    from semgraph.topology.segmentation import distance_map

    log = read_carmen(data_path("carmen", "intel-corrected.log.gz"))
    scans = log.scans
    poses = np.array([s.pose for s in scans])
    ranges = np.array([s.ranges for s in scans])
    angles = scans[0].angles
    model = InverseSensorModel(max_range=scans[0].max_range)
    grid = grid_for_scans(poses, ranges, angles, 0.05, model)
    integrate_scans(grid, poses, ranges, angles, model)
    view = GridView.from_occupancy_grid(grid)
    clearance = distance_map(~view.occupied, view.resolution)
    cells = view.world_to_cell(poses[:, :2])
    c = clearance[cells[:, 0], cells[:, 1]]
    scores = np.array([detect_doorway(s.ranges, s.angles, max_range=30.0).probability for s in scans])
    hits = scores >= 0.5
    assert 10 <= hits.sum() <= 60
    assert np.all(c[hits] < 0.65)
    assert np.median(c) > 0.7


def _exhaustive_doorway_probability(ranges, angles, max_range=8.0, min_range=0.02):
    """The module docstring's template scored on *every* jamb pair against *every* scan point (no
    pre-filtering, no candidate limit): an independent reference for :func:`detect_doorway`."""
    def sig(x):
        return 1.0 / (1.0 + np.exp(-x))

    t = DoorwayTemplate()
    r, a = np.asarray(ranges, float), np.asarray(angles, float)
    valid = np.isfinite(r) & (r > min_range) & (r < max_range)
    pts = np.column_stack([r[valid] * np.cos(a[valid]), r[valid] * np.sin(a[valid])])
    open_r = np.where(np.isfinite(r) & (r > min_range), np.minimum(r, max_range), max_range)
    i, j = np.triu_indices(len(pts), 1)
    d = pts[j] - pts[i]
    w = np.hypot(d[:, 0], d[:, 1])
    s = t.softness
    tt = -(pts[i] * d).sum(1) / (w * w)
    foot = pts[i] + tt[:, None] * d
    score = sig((w - t.min_width) / s) * sig((t.max_width - w) / s) * sig((t.max_offset - np.hypot(*foot.T)) / s)
    score = np.where((tt > 0.05) & (tt < 0.95), score, 0.0)
    # the detector's candidate thresholds: width within 6 softness of the door widths, score above 1e-3
    c = np.nonzero((score > 1e-3) & (w > t.min_width - 6 * s) & (w < t.max_width + 6 * s))[0]
    if len(c) == 0:
        return 0.0
    u_dir = d[c] / w[c, None]
    n_dir = np.column_stack([-u_dir[:, 1], u_dir[:, 0]])
    rel = pts[None, :, :] - (0.5 * (pts[i[c]] + pts[j[c]]))[:, None, :]  # (C, N, 2) against every point
    u, v = (rel * u_dir[:, None]).sum(2), (rel * n_dir[:, None]).sum(2)
    half = w[c, None] / 2
    side_sum, n_sides = np.zeros(len(c)), np.zeros(len(c))
    for sign in (1.0, -1.0):
        normal = np.arctan2(sign * n_dir[:, 1], sign * n_dir[:, 0])
        diff = np.abs((a[None, :] - normal[:, None] + np.pi) % (2 * np.pi) - np.pi)  # (C, B) every beam
        seen = diff.min(1) < np.deg2rad(10.0)
        k = diff.argmin(1)
        box = (np.abs(u) > half - 0.15) & (np.abs(u) < half + t.widen_margin) & \
              (sign * v > t.depth) & (sign * v < t.depth + t.band)
        side = sig((open_r[k] - t.clearance) / (2 * s)) * np.exp(-box.sum(1) / 3.0)
        side_sum += np.where(seen, side, 0.0)
        n_sides += seen
    best = float(np.max(score[c] * side_sum / np.maximum(n_sides, 1)))
    return best


@settings(max_examples=40, deadline=None)
@given(x=st.floats(1.0, 9.0), y=st.floats(1.0, 9.0), heading=st.floats(-np.pi, np.pi),
       world=st.sampled_from(["door", "corridor", "wide door"]))
def test_detection_equals_the_exhaustive_template(x, y, heading, world):
    """The detector's shortcuts (pairs only within the door widths, offset pre-filter, points beyond
    the wall boxes left out) drop nothing: it equals the template evaluated on every pair of scan
    points against every scan point, with the same candidate thresholds."""
    view = {"door": door_world(), "corridor": corridor_world(), "wide door": door_world(1.15)}[world]
    r, a = scan(view, (x, y), heading, FULL)
    got = detect_doorway(r, a, max_range=8.0, max_candidates=10**6).probability
    assert got == pytest.approx(_exhaustive_doorway_probability(r, a), rel=1e-9, abs=1e-12)
