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


@pytest.mark.parametrize("loop_search", ["starts", "correlative"])
def test_scan_slam_beats_dead_reckoning_and_closes_the_loop(loop_search):
    truth = _loop_tour()
    dead = _run(ScanSLAMConfig(scan_matching=False), truth, np.random.default_rng(1))
    slam = _run(ScanSLAMConfig(loop_min_travel=6.0, loop_search=loop_search), truth, np.random.default_rng(1))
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


def _closure_attempts(monkeypatch, cfg: ScanSLAMConfig, truth: np.ndarray, never_verified: bool = False):
    """``(slam, attempts)``: per closure attempt, the first keyframe keys of the candidate sub-maps it
    registered against and those of the candidates it left for the next keyframe."""
    import semgraph.slam.scan_slam as ss

    attempts: list[tuple[set, set]] = []
    orig_sub, orig_try, orig_ver = ss.ScanSLAM._submap, ss.ScanSLAM._try_loop_closure, ss.ScanSLAM._verified
    state = {"tried": None}

    def spy(self, frames):
        if state["tried"] is not None and len(frames) > 1:
            state["tried"].add(frames[0].key)
        return orig_sub(self, frames)

    def attempt(self, pts):
        state["tried"] = set()
        try:
            return orig_try(self, pts)
        finally:
            left = {self.keyframes[max(0, i - self.config.loop_submap)].key for i in self._deferred}
            attempts.append((state["tried"], left))
            state["tried"] = None

    monkeypatch.setattr(ss.ScanSLAM, "_submap", spy)
    monkeypatch.setattr(ss.ScanSLAM, "_try_loop_closure", attempt)
    if never_verified:  # no candidate ever verifies: every attempt goes through all its candidates
        monkeypatch.setattr(ss.ScanSLAM, "_verified", lambda self, m: False if state["tried"] is not None else orig_ver(self, m))
    return _run(cfg, truth, np.random.default_rng(1)), attempts


def test_closure_budget_registers_one_candidate_per_scan_and_still_closes_the_loop(monkeypatch):
    truth = _loop_tour()
    slam, attempts = _closure_attempts(monkeypatch, ScanSLAMConfig(loop_min_travel=6.0, loop_candidates_per_scan=1), truth)
    assert attempts and max(len(t) for t, _ in attempts) <= 1
    assert slam.loop_closures and _ate(slam, truth) < 0.1


def test_closure_budget_defers_the_other_candidates_to_the_next_keyframe(monkeypatch):
    truth = _loop_tour()
    _, unbudgeted = _closure_attempts(monkeypatch, ScanSLAMConfig(loop_min_travel=6.0), truth, never_verified=True)
    assert max(len(t) for t, _ in unbudgeted) == 2  # without the budget one scan registers two sub-maps
    monkeypatch.undo()
    _, budgeted = _closure_attempts(monkeypatch, ScanSLAMConfig(loop_min_travel=6.0, loop_candidates_per_scan=1), truth,
                                    never_verified=True)
    assert max(len(t) for t, _ in budgeted) == 1
    deferred = [(left, nxt[0]) for (_, left), nxt in zip(budgeted, budgeted[1:]) if left]
    assert deferred, "some attempt left a candidate over"
    # a candidate left over is registered by the next attempt (with the next keyframe's scan)
    assert any(nxt & left for left, nxt in deferred)


@pytest.mark.parametrize(("loop_search", "most"), [("starts", 7), ("correlative", 2)])
def test_closure_search_cost_per_candidate_is_bounded(monkeypatch, loop_search, most):
    """With no candidate ever verified every attempt goes through all its ICP starts on its one
    candidate sub-map: seven (the estimate and six perturbed starts) or, with the correlative search,
    at most two."""
    import semgraph.slam.scan_slam as ss

    icp_runs: list[int] = []  # ICP runs per closure attempt
    state = {"in_attempt": False}
    orig_match, orig_try = ss.match_scan, ss.ScanSLAM._try_loop_closure

    def counting(*a, **k):
        if state["in_attempt"]:
            icp_runs[-1] += 1
        return orig_match(*a, **k)

    def attempt(self, pts):
        icp_runs.append(0)
        state["in_attempt"] = True
        try:
            return orig_try(self, pts)
        finally:
            state["in_attempt"] = False

    monkeypatch.setattr(ss, "match_scan", counting)
    monkeypatch.setattr(ss.ScanSLAM, "_try_loop_closure", attempt)
    monkeypatch.setattr(ss.ScanSLAM, "_verified", lambda self, m: False)
    _run(ScanSLAMConfig(loop_min_travel=6.0, loop_candidates_per_scan=1, loop_search=loop_search),
         _loop_tour(), np.random.default_rng(1))
    searched = [n for n in icp_runs if n]
    assert searched, "the second lap must search its first lap's sub-maps"
    assert max(searched) <= most
    if loop_search == "starts":
        assert max(searched) == most  # the cost the correlative search bounds


def test_correlative_loop_search_is_rejected_unless_known():
    with pytest.raises(ValueError, match="loop_search"):
        ScanSLAMConfig(loop_search="fast")


def test_compose_between_inverse():
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(between(a, compose(a, b)), np.r_[b[:2], (b[2] + np.pi) % (2 * np.pi) - np.pi],
                                   atol=1e-12)


def test_correlative_search_finds_a_large_start_error():
    """A 0.35 m / 0.35 rad start error (a wheel slip while turning): the exhaustive search lands within
    one lattice step of the analytic truth and ICP from there within millimetres."""
    from semgraph.slam.scan_matching import correlative_search

    seg = _room_segments()
    truth = np.array([3.0, 2.0, 0.4])
    target = _map_from(seg, [np.array([3.4, 2.2, 0.1]), np.array([4.5, 2.8, 0.6])])
    pts = scan_to_points(cast(seg, truth), ANGLES, MAX_RANGE)
    start = truth + np.array([0.35, -0.25, 0.35])
    found = correlative_search(pts, target, start, linear_window=0.5, angular_window=0.5)
    assert found is not None and 0.5 < found.score <= 1.0
    # the lattice result is within one lattice step of the truth
    assert np.hypot(*(found.pose[:2] - truth[:2])) <= 0.1 and abs(found.pose[2] - truth[2]) <= 0.025
    m = match_scan(pts, target, found.pose)
    assert np.hypot(*(m.pose[:2] - truth[:2])) < 0.01 and abs(m.pose[2] - truth[2]) < 0.003
    # outside the window the search cannot reach the truth: it reports a lower score
    outside = correlative_search(pts, target, truth + np.array([1.5, 1.5, 0.0]), linear_window=0.3, angular_window=0.1)
    assert outside is not None and outside.score < found.score


@pytest.mark.parametrize(("start", "linear", "angular"), [((0.12, -0.2, 0.06), 0.3, 0.1), ((-0.05, 0.1, -0.2), 0.2, 0.25)])
def test_correlative_search_is_the_best_lattice_pose(start, linear, angular):
    """Against a pose-by-pose evaluation of the lattice on the same (max-filtered) likelihood field:
    the search returns the lattice pose of highest mean likelihood, with that mean as its score."""
    import cv2

    from semgraph.slam.scan_matching import correlative_search, likelihood_field

    seg = _room_segments()
    truth = np.array([3.0, 2.0, 0.4])
    target = _map_from(seg, [np.array([3.4, 2.2, 0.1]), np.array([4.5, 2.8, 0.6])])
    pts = scan_to_points(cast(seg, truth), ANGLES, MAX_RANGE)
    pose0 = truth + np.array(start)
    found = correlative_search(pts, target, pose0, linear_window=linear, angular_window=angular)
    # the documented field: cells of 5 cm around the start, sigma 0.1 m, max-filtered over 2 x 2 cells
    src = pts[np.linspace(0, len(pts) - 1, 200).astype(int)] if len(pts) > 200 else pts
    reach = float(np.hypot(*src.T).max()) + linear + 0.2
    lo, n = pose0[:2] - reach, int(np.ceil(2 * reach / 0.05)) + 1
    near = target.points[np.all(np.abs(target.points - pose0[:2]) <= reach, axis=1)]
    field = cv2.dilate(likelihood_field(near, lo, (n, n), 0.05, 0.1), np.ones((2, 2), np.uint8))
    best, best_pose = -1.0, None
    steps = np.arange(-round(linear / 0.05), round(linear / 0.05) + 1, 2) * 0.05
    for dth in np.arange(-angular, angular + 1e-12, 0.025):
        for dx in steps:
            for dy in steps:
                q = transform_points(pose0 + np.array([0.0, 0.0, dth]), src) + np.array([dx, dy])
                ij = np.floor((q - lo) / 0.05).astype(int)
                score = float(np.mean(field[ij[:, 0], ij[:, 1]].astype(np.float64)))
                if score > best + 1e-12:
                    best, best_pose = score, pose0 + np.array([dx, dy, dth])
    assert found is not None
    assert found.score == pytest.approx(best, abs=1e-9)
    np.testing.assert_allclose(found.pose, best_pose, atol=1e-9)


def test_correlative_search_without_overlap_or_points():
    from semgraph.slam.scan_matching import correlative_search

    target = _map_from(_room_segments(), [np.array([4.0, 2.2, 0.0])])
    assert correlative_search(np.zeros((3, 2)), target, np.zeros(3)) is None
    far = np.array([[80.0, 80.0]]) + np.random.default_rng(0).normal(0, 1, (40, 2))
    assert correlative_search(far, target, np.array([70.0, 70.0, 0.0])) is None


def test_heavy_tailed_odometry_slips_do_not_break_the_trajectory():
    """Odometry that is right most of the time but slips 0.3-0.45 rad on a few steps (as the Intel
    log's wheels do) while its covariance claims a few hundredths: the scan matches win (robust
    odometry factors, correlative search) and the trajectory stays within centimetres."""
    truth = _loop_tour()[:40]
    rng = np.random.default_rng(5)
    slips = {7: 0.4, 15: -0.3, 22: 0.45, 31: -0.35}
    slam = ScanSLAM(ScanSLAMConfig(loop_closures=False))
    seg = _room_segments()
    for k in range(len(truth)):
        if k:
            d = between(truth[k - 1], truth[k])
            noisy = d + np.array([rng.normal(0, 0.01), rng.normal(0, 0.01), slips.get(k, rng.normal(0, 0.01))])
            slam.add_odometry(noisy, np.diag([1e-4, 1e-4, 1e-4]))
        slam.add_scan(cast(seg, truth[k], noise=0.01, rng=rng), ANGLES, MAX_RANGE)
    assert _ate(slam, truth) < 0.05
    assert all(f.robust == "cauchy" for f in slam.pose_graph.factors if f.kind == "odometry")


def _candidate(key_from, key_to, measurement, index, travelled=None):
    from semgraph.slam.scan_slam import _Candidate

    return _Candidate(key_from, key_to, np.asarray(measurement, dtype=float), np.eye(3) * 1e-4, 0.9, 0.01, 0.0, 0.0,
                      index, 1.5 * index if travelled is None else travelled)


def test_closure_pairs_must_close_a_consistent_cycle():
    """Two closures agree when the cycle old -> new (closure a), new -> new' (estimate), new' -> old'
    (closure b reversed), old' -> old (estimate) is the identity; checked against poses built here."""
    slam = ScanSLAM()
    rng = np.random.default_rng(2)
    # keys 1, 2 (seen long ago) about a metre apart; 10, 11 (now) likewise
    poses = {1: np.array([2.0, 1.0, 0.3]), 10: np.array([1.5, 1.8, -0.4])}
    poses[2] = compose(poses[1], np.r_[rng.uniform(0.5, 1.0), rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)])
    poses[11] = compose(poses[10], np.r_[rng.uniform(0.5, 1.0), rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)])
    slam.poses.update(poses)
    drift = np.array([0.8, -0.5, 0.2])  # the new keys' estimate is off by one rigid drift
    truth = {10: compose(drift, poses[10]), 11: compose(drift, poses[11])}  # where 10, 11 really are
    a = _candidate(1, 10, between(poses[1], truth[10]), 5)
    b = _candidate(2, 11, between(poses[2], truth[11]), 7)
    assert slam._consistent(a, b)
    wrong = _candidate(2, 11, compose(between(poses[2], truth[11]), np.array([0.5, 0.0, 0.0])), 7)
    assert not slam._consistent(a, wrong)
    turned = _candidate(2, 11, compose(between(poses[2], truth[11]), np.array([0.0, 0.0, 0.2])), 7)
    assert not slam._consistent(a, turned)
    late = _candidate(2, 11, b.measurement, 5 + slam.config.loop_pair_window + 1)
    assert not slam._consistent(a, late)
    # two closures found a few centimetres apart are one piece of evidence
    assert not slam._consistent(a, _candidate(2, 11, b.measurement, 7, travelled=a.travelled + 0.2))


def test_an_isolated_false_closure_never_enters_the_graph():
    """Verified closures enter only in agreeing pairs: a false one (a look-alike 2 m off), then two true
    ones -- the graph gets exactly the two true ones; a lone true one stays pending."""
    slam = ScanSLAM()
    truth = {1: np.zeros(3), 2: np.array([0.5, 0.0, 0.0]), 3: np.array([1.0, 0, 0]),
             10: np.array([0.0, 0.05, 0.0]), 11: np.array([0.5, 0.05, 0.0]), 12: np.array([1.0, 0.05, 0])}
    for _k in range(1, 13):
        slam.add_odometry(np.array([0.1, 0.0, 0.0]))
    slam.poses.update(truth)
    false = _candidate(1, 10, np.array([2.0, 0.0, 0.0]), 1)
    true1 = _candidate(2, 11, between(truth[2], truth[11]), 2)
    true2 = _candidate(3, 12, between(truth[3], truth[12]), 3)
    assert not slam._offer(false) and not slam._offer(true1)  # neither agrees with the other: both wait
    assert slam.n_unconfirmed == 2
    assert slam._offer(true2)
    closures = [f.keys for f in slam.pose_graph.factors if f.kind == "loop_closure"]
    assert sorted(closures) == [(2, 11), (3, 12)]
    assert [(lc.key_from, lc.key_to) for lc in slam.loop_closures] == [(2, 11), (3, 12)]
    lone = ScanSLAM()
    for _k in range(1, 13):
        lone.add_odometry(np.array([0.1, 0.0, 0.0]))
    lone.poses.update(truth)
    assert not lone._offer(_candidate(2, 11, between(truth[2], truth[11]), 2)) and not lone.loop_closures
    # ... unless pairing is switched off
    single = ScanSLAM(ScanSLAMConfig(loop_pair_window=0))
    for _k in range(1, 13):
        single.add_odometry(np.array([0.1, 0.0, 0.0]))
    assert single._offer(_candidate(2, 11, between(truth[2], truth[11]), 2)) and len(single.loop_closures) == 1
