"""Stretched-building scans: compared with scans ray-cast analytically in the stretched room."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.properties.scan_stretch import (
    ScanStretch,
    ScanStretchError,
    room_axis_angles,
    stretch_polygon,
    stretch_scans,
    stretch_transforms,
    stretched_copies,
)
from tests.analytic_scans import rect_ranges

M = 360
ANGLES = np.linspace(-np.pi, np.pi, M, endpoint=False)


def box_scan(x, y, heading, width, height, angles=ANGLES):
    """Exact ranges from (x, y) inside the axis-aligned box [0, width] x [0, height]."""
    return rect_ranges(width, height, x, y, angles + heading)


def test_identity_returns_the_scan_with_no_returns_at_max_range():
    gen = np.random.default_rng(0)
    r = gen.uniform(0.5, 9.0, size=(5, M))
    r[0, :7] = np.nan
    r[1, 100:103] = 12.0
    r[2, 5] = 0.0
    out = stretch_scans(r, ANGLES, gen.uniform(-3, 3, 5), np.tile(np.eye(2), (5, 1, 1)), max_range=10.0)
    ref = np.where(np.isfinite(r) & (r > 0) & (r < 10.0), r, 10.0)
    np.testing.assert_allclose(out, ref, atol=1e-9)


@pytest.mark.parametrize("sx, sy, heading", [(1.3, 0.8, 0.3), (0.7, 1.4, -2.0), (1.5, 1.5, 1.0)])
def test_stretched_box_matches_the_analytic_scan_of_the_stretched_box(sx, sy, heading):
    r = box_scan(1.0, 1.5, heading, 4.0, 3.0)[None]
    out = stretch_scans(r, ANGLES, np.array([heading]), np.diag([sx, sy])[None], max_range=50.0)[0]
    ref = box_scan(1.0 * sx, 1.5 * sy, heading, 4.0 * sx, 3.0 * sy)
    err = np.abs(out - ref)
    assert np.median(err) < 1e-9  # exact on the walls
    assert err.max() < 0.05 * ref.max() * np.radians(1.0) * 10  # only corners, within about a beam spacing


def test_returns_beyond_max_range_after_stretching_become_no_return():
    r = box_scan(4.0, 1.0, 0.0, 8.0, 2.0)[None]  # 4 m to either end wall
    out = stretch_scans(r, ANGLES, np.zeros(1), np.diag([3.0, 1.0])[None], max_range=10.0)[0]
    along = np.abs(np.cos(ANGLES)) > 0.999
    assert np.all(out[along] == 10.0)  # 12 m after stretching: beyond the 10 m limit
    assert np.all(out < 10.0 + 1e-12)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.5, 2.0), st.integers(0, 2**31 - 1))
def test_isotropic_stretch_scales_every_range(f, seed):
    gen = np.random.default_rng(seed)
    r = gen.uniform(0.3, 4.0, size=(3, M))
    out = stretch_scans(r, ANGLES, gen.uniform(-3, 3, 3), np.tile(np.eye(2) * f, (3, 1, 1)), max_range=10.0)
    np.testing.assert_allclose(out, r * f, rtol=1e-9)


def test_transforms_stretch_along_the_given_axes_within_bounds():
    phi = np.array([0.0, 0.4, -1.2])
    t = stretch_transforms(1, phi, 1.5)
    assert t.shape == (3, 2, 2)
    for ti, p in zip(t, phi):
        axis = np.array([np.cos(p), np.sin(p)])
        img = ti @ axis
        assert abs(axis[0] * img[1] - axis[1] * img[0]) < 1e-12  # the room axis is an eigenvector
        f = np.linalg.norm(img)
        assert 1 / 1.5 - 1e-12 <= f <= 1.5 + 1e-12
        assert np.linalg.det(ti) > 0
    np.testing.assert_allclose(stretch_transforms(1, phi, 1.0), np.tile(np.eye(2), (3, 1, 1)), atol=1e-12)


def test_room_axes_and_polygons():
    rect = np.array([[0, 0], [4, 0], [4, 1], [0, 1]], float)
    rot = np.array([[np.cos(0.5), -np.sin(0.5)], [np.sin(0.5), np.cos(0.5)]])
    ang = room_axis_angles([rect, rect @ rot.T])
    assert abs(np.sin(ang[0])) < 1e-6  # long side along x
    assert abs(np.sin(ang[1] - 0.5)) < 1e-5
    np.testing.assert_allclose(stretch_polygon(rect, np.diag([2.0, 3.0]))[2], [8.0, 3.0])


def test_bad_input_is_named():
    r = np.ones((2, M))
    with pytest.raises(ScanStretchError, match="determinant"):
        stretch_scans(r, ANGLES, np.zeros(2), np.tile(np.diag([1.0, -1.0]), (2, 1, 1)), 10.0)
    with pytest.raises(ScanStretchError, match="transforms"):
        stretch_scans(r, ANGLES, np.zeros(2), np.eye(2)[None], 10.0)
    with pytest.raises(ScanStretchError, match="full turn"):
        stretch_scans(r[:, :180], ANGLES[:180], np.zeros(2), np.tile(np.eye(2), (2, 1, 1)), 10.0)
    with pytest.raises(ScanStretchError, match="heading"):
        stretch_scans(r, ANGLES, np.zeros(3), np.tile(np.eye(2), (2, 1, 1)), 10.0)
    with pytest.raises(ScanStretchError, match="max_range"):
        stretch_scans(r, ANGLES, np.zeros(2), np.tile(np.eye(2), (2, 1, 1)), -1.0)
    with pytest.raises(ScanStretchError, match="max_factor"):
        stretch_transforms(0, [0.0], 0.5)
    with pytest.raises(ScanStretchError, match="copies"):
        ScanStretch(copies=-1)
    with pytest.raises(ScanStretchError, match="polygon 0"):
        room_axis_angles([np.zeros((2, 2))])
    assert "3 stretched copies" in ScanStretch().describe()


def test_stretched_copies_relabel_from_the_stretched_outline():
    box = np.array([[0, 0], [4, 0], [4, 3], [0, 3]], float)
    r = np.stack([box_scan(1.0, 1.5, 0.2, 4.0, 3.0), box_scan(2.0, 1.0, -1.0, 4.0, 3.0)])

    def label(poly):
        w, h = np.ptp(poly[:, 0]), np.ptp(poly[:, 1])
        return {"long": f"{max(w, h):.6f}", "area": f"{w * h:.6f}"}

    out, labels, src = stretched_copies(r, ANGLES, np.array([0.2, -1.0]), [box, box], label,
                                        ScanStretch(max_factor=1.4, copies=2), max_range=50.0, rng=3)
    assert out.shape == (4, M) and src.tolist() == [0, 1, 0, 1]
    for j in range(4):  # the copy's free-space area matches its label's stretched area
        x, y = out[j] * np.cos(ANGLES), out[j] * np.sin(ANGLES)
        poly_area = 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
        assert abs(poly_area - float(labels["area"][j])) < 0.02 * float(labels["area"][j])
    empty, lab0, src0 = stretched_copies(r, ANGLES, np.zeros(2), [box, box], label, ScanStretch(copies=0), 50.0)
    assert empty.shape == (0, M) and lab0 == {} and src0.size == 0
    with pytest.raises(ScanStretchError, match="one outline per scan"):
        stretched_copies(r, ANGLES, np.zeros(2), [box], label, ScanStretch(), 50.0)
