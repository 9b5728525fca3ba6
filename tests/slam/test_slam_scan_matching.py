"""Scan matching (point-to-line ICP) and the laser SLAM front end on analytic worlds.

Scans are ray-cast *analytically* against line segments here (not with the package's ray caster),
so the registered poses are compared against an independent geometry.
"""

from __future__ import annotations

import numpy as np
import pytest

from semgraph.slam.scan_matching import PointMap, match_scan, scan_to_points, transform_points
from semgraph.slam.scan_slam import ScanSLAM, ScanSLAMConfig, between, compose

ANGLES = -np.pi + 2 * np.pi * np.arange(180) / 180
MAX_RANGE = 10.0


def _room_segments() -> np.ndarray:
    """An 8 x 6 m room with an off-centre 1.5 x 1 m pillar and a wall stub (asymmetric): (k, 4) x0 y0 x1 y1."""
    walls = [(0, 0, 8, 0), (8, 0, 8, 6), (8, 6, 0, 6), (0, 6, 0, 0), (5, 0, 5, 1.5)]
    px, py, w, h = 2.0, 3.5, 1.5, 1.0
    pillar = [(px, py, px + w, py), (px + w, py, px + w, py + h), (px + w, py + h, px, py + h), (px, py + h, px, py)]
    return np.array(walls + pillar, dtype=float)


def _corridor_segments(length: float = 60.0) -> np.ndarray:
    return np.array([(0, 0, length, 0), (0, 2, length, 2)], dtype=float)


def cast(segments: np.ndarray, pose, angles=ANGLES, max_range=MAX_RANGE, noise=0.0, rng=None) -> np.ndarray:
    """Analytic ranges: nearest ray/segment intersection per beam (``max_range`` when none)."""
    x, y, th = pose
    d = np.column_stack([np.cos(angles + th), np.sin(angles + th)])  # (B, 2)
    a, b = segments[:, :2], segments[:, 2:]
    e = b - a  # (S, 2)
    # solve (x,y) + t d = a + u e for t >= 0, 0 <= u <= 1
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (B, S)
    w = a[None, :, :] - np.array([x, y])[None, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / denom
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / denom
    ok = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
    r = np.where(ok, t, np.inf).min(axis=1)
    if noise and rng is not None:
        r = r + rng.normal(0, noise, r.shape)
    return np.where(np.isfinite(r) & (r < max_range), r, max_range)


def _map_from(segments, poses) -> PointMap:
    pts = [transform_points(p, scan_to_points(cast(segments, p), ANGLES, MAX_RANGE)) for p in poses]
    return PointMap.from_points(np.vstack(pts))


@pytest.mark.parametrize("offset", [(0.2, -0.15, 0.08), (-0.3, 0.1, -0.1), (0.05, 0.25, 0.0)])
def test_icp_recovers_a_known_offset(offset):
    truth = np.array([3.0, 2.0, 0.4])
    target = _map_from(_room_segments(), [np.array([4.0, 2.2, 0.0]), np.array([6.5, 4.5, 1.0])])
    pts = scan_to_points(cast(_room_segments(), truth), ANGLES, MAX_RANGE)
    m = match_scan(pts, target, truth + np.array(offset))
    assert m is not None and m.converged
    assert np.hypot(*(m.pose[:2] - truth[:2])) < 0.01 and abs(m.pose[2] - truth[2]) < 0.003
    assert m.inlier_fraction > 0.9 and m.rms < 0.01
    # the reported uncertainty is small but not zero, and symmetric positive definite
    assert np.all(np.linalg.eigvalsh(m.covariance) > 0) and m.max_std() < 0.02


def test_corridor_match_is_uncertain_along_the_corridor():
    seg = _corridor_segments()
    target = _map_from(seg, [np.array([28.0, 1.0, 0.0])])
    pts = scan_to_points(cast(seg, np.array([30.0, 1.0, 0.0])), ANGLES, MAX_RANGE)
    m = match_scan(pts, target, np.array([30.0, 1.1, 0.02]))
    assert m is not None
    sx, sy = np.sqrt(np.diag(m.covariance)[:2])
    assert abs(m.pose[1] - 1.0) < 0.01  # across the corridor: well determined
    assert sx > 20 * sy  # along it the match cannot tell -> the covariance says so


def test_no_match_without_overlap():
    target = _map_from(_room_segments(), [np.array([4.0, 2.2, 0.0])])
    far = np.array([[50.0, 50.0]] * 40) + np.random.default_rng(0).normal(0, 1, (40, 2))
    assert match_scan(far, target, np.zeros(3)) is None


def _loop_tour(n_per_side: int = 12) -> np.ndarray:
    """Closed rectangular tour around the pillar (poses every ~0.4 m), twice round."""
    corners = np.array([[1.0, 1.0], [4.4, 1.0], [7.0, 1.0], [7.0, 5.2], [1.0, 5.2], [1.0, 1.0]])
    pts = []
    for a, b in zip(corners[:-1], corners[1:]):
        n = max(2, int(np.hypot(*(b - a)) / 0.4))
        for s in np.linspace(0, 1, n, endpoint=False):
            pts.append(a + s * (b - a))
    pts = np.array(pts * 2)
    heading = np.arctan2(np.diff(pts[:, 1], append=pts[0, 1]), np.diff(pts[:, 0], append=pts[0, 0]))
    return np.column_stack([pts, heading])


def _run(cfg: ScanSLAMConfig, truth: np.ndarray, rng) -> ScanSLAM:
    slam = ScanSLAM(cfg)
    seg = _room_segments()
    # odometry with a heading bias of 2 degrees per metre plus noise: dead reckoning drifts
    for k in range(len(truth)):
        if k:
            d = between(truth[k - 1], truth[k])
            noisy = d + np.array([rng.normal(0, 0.01), rng.normal(0, 0.01), 0.035 * np.hypot(d[0], d[1])])
            slam.add_odometry(noisy, np.diag([1e-4, 1e-4, 4e-4]))
        # scans in the start frame: the world pose is truth[k]; the map frame is truth[0]'s frame
        slam.add_scan(cast(seg, truth[k], noise=0.01, rng=rng), ANGLES, MAX_RANGE)
    return slam


def _ate(slam: ScanSLAM, truth: np.ndarray) -> float:
    rel = np.array([between(truth[0], p) for p in truth])
    est = np.array([slam.poses[k] for k in range(len(truth))])
    return float(np.max(np.hypot(*(est[:, :2] - rel[:, :2]).T)))


def test_scan_slam_beats_dead_reckoning_and_closes_the_loop():
    truth = _loop_tour()
    dead = _run(ScanSLAMConfig(scan_matching=False), truth, np.random.default_rng(1))
    slam = _run(ScanSLAMConfig(loop_min_travel=6.0), truth, np.random.default_rng(1))
    assert _ate(dead, truth) > 0.5  # the biased odometry drifts
    assert _ate(slam, truth) < 0.1
    # every scan is matched; the few whose match disagrees with the (biased) odometry beyond chi^2 99.9 % are gated
    assert slam.n_scan_factors + slam.n_gated == len(truth) - 1 and slam.n_scan_factors >= 0.9 * (len(truth) - 1)
    assert slam.loop_closures, "the second lap revisits the first: closures must be found"
    for lc in slam.loop_closures:  # every accepted closure agrees with the true relative pose
        rel = between(between(truth[0], truth[lc.key_from]), between(truth[0], truth[lc.key_to]))
        assert np.hypot(*(rel[:2] - lc.measurement[:2])) < 0.05
    kinds = {f.kind for f in slam.pose_graph.factors}
    assert {"prior", "odometry", "scan_match", "loop_closure"} <= kinds
    assert all(f.robust == "cauchy" for f in slam.pose_graph.factors if f.kind == "loop_closure")


def test_compose_between_inverse():
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(between(a, compose(a, b)), np.r_[b[:2], (b[2] + np.pi) % (2 * np.pi) - np.pi],
                                   atol=1e-12)
