"""PoseGraph on GTSAM: batch and incremental optimisation, robust kernels, marginal covariances."""

from __future__ import annotations

import numpy as np
import pytest

from semgraph.slam.alignment import align_2d, apply_transform, rms_position_difference, wrap_angle
from semgraph.slam.graph_io import parse_graph_lines
from semgraph.slam.pose_graph import PoseGraph, information_to_covariance

SIG_ODO = np.array([0.05, 0.05, 0.02])
SIG_LC = np.array([0.05, 0.05, 0.02])


def _relative(a, b):
    """Pose of b in the frame of a (x, y, theta)."""
    c, s = np.cos(a[2]), np.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[2] - a[2])])


def _square_world(n_side=6, laps=2, seed=0):
    """Ground truth poses driving ``laps`` times around a 5 m square, noisy odometry, loop closures
    between poses of different laps at the same place."""
    rng = np.random.default_rng(seed)
    truth = []
    step = 5.0 / n_side
    for _lap in range(laps):
        for side in range(4):
            th = side * np.pi / 2
            corner = [np.array([0, 0]), np.array([5, 0]), np.array([5, 5]), np.array([0, 5])][side]
            for k in range(n_side):
                xy = corner + k * step * np.array([np.cos(th), np.sin(th)])
                truth.append([xy[0], xy[1], th])
    truth = np.array(truth)
    odo = [_relative(truth[i], truth[i + 1]) + rng.normal(0, SIG_ODO) for i in range(len(truth) - 1)]
    per_lap = 4 * n_side
    loops = [(i, i + per_lap) for i in range(0, per_lap, 3) if i + per_lap < len(truth)]
    lcs = [(i, j, _relative(truth[i], truth[j]) + rng.normal(0, SIG_LC)) for i, j in loops]
    return truth, odo, lcs


def _dead_reckoning(start, odo):
    poses = [np.asarray(start, float)]
    for z in odo:
        p = poses[-1]
        c, s = np.cos(p[2]), np.sin(p[2])
        poses.append(np.array([p[0] + c * z[0] - s * z[1], p[1] + s * z[0] + c * z[1], wrap_angle(p[2] + z[2])]))
    return np.array(poses)


def _build(truth, odo, lcs, robust="none", extra=()):
    pg = PoseGraph(robust=robust)
    pg.add_pose(0, truth[0])
    pg.add_prior(0, truth[0], sigmas=[1e-3] * 3)
    for i, z in enumerate(odo):
        pg.add_odometry(i, i + 1, z, sigmas=SIG_ODO)  # initial value of i+1 from odometry
    for i, j, z in list(lcs) + list(extra):
        pg.add_loop_closure(i, j, z, sigmas=SIG_LC)
    return pg


@pytest.mark.parametrize("method", ["lm", "dogleg", "gauss_newton"])
def test_batch_optimisation_beats_dead_reckoning(method):
    truth, odo, lcs = _square_world()
    pg = _build(truth, odo, lcs)
    init = np.array(list(pg.initial_poses().values()))
    np.testing.assert_allclose(init, _dead_reckoning(truth[0], odo), atol=1e-9)
    res = pg.optimize(method=method)
    assert res.converged and res.method == method
    assert res.final_error < 0.05 * res.initial_error
    _, est = pg.poses_array()
    rms_opt = rms_position_difference(est, truth)
    rms_dr = rms_position_difference(init, truth)
    assert rms_opt < 0.5 * rms_dr
    assert rms_opt < 0.15
    # final error is near its expectation 0.5 * (dof of residuals) for a well-specified model
    n_res = 3 * (len(odo) + len(lcs))
    assert res.final_error < n_res


def test_incremental_isam2_matches_batch():
    truth, odo, lcs = _square_world()
    batch = _build(truth, odo, lcs)
    batch.optimize()
    inc = PoseGraph()
    inc.add_pose(0, truth[0])
    inc.add_prior(0, truth[0], sigmas=[1e-3] * 3)
    inc.update(relinearize_threshold=0.01)
    lc_by_j = {j: (i, z) for i, j, z in lcs}
    errors = []
    for k, z in enumerate(odo):
        inc.add_odometry(k, k + 1, z, sigmas=SIG_ODO)
        # before the update the new pose is known only by its odometry guess
        assert k + 1 not in inc.optimized_poses() and k + 1 in inc.current_poses()
        if k + 1 in lc_by_j:
            i, zl = lc_by_j[k + 1]
            inc.add_loop_closure(i, k + 1, zl, sigmas=SIG_LC)
        res = inc.update()
        errors.append(res.final_error)
        assert res.method == "isam2"
    inc.update(extra_iterations=3)
    a = np.array(list(batch.optimized_poses().values()))
    b = np.array(list(inc.optimized_poses().values()))
    np.testing.assert_allclose(b[:, :2], a[:, :2], atol=2e-3)
    assert inc.error() == pytest.approx(batch.error(), rel=1e-2)
    # marginals from iSAM2's Bayes tree agree with gtsam.Marginals after batch
    np.testing.assert_allclose(inc.marginal_covariance(20), batch.marginal_covariance(20), rtol=2e-2, atol=1e-8)


def test_robust_kernel_rejects_a_false_loop_closure():
    truth, odo, lcs = _square_world()
    clean = _build(truth, odo, lcs)
    clean.optimize()
    _, ref = clean.poses_array()
    # a wrong loop closure: claims pose 10 is 3 m from where it is relative to pose 40
    bad = (10, 40, _relative(truth[10], truth[40]) + np.array([3.0, -2.0, 0.8]))
    rms = {}
    for kernel in ("none", "huber", "cauchy"):
        pg = _build(truth, odo, lcs, robust=kernel, extra=[bad])
        pg.optimize()
        _, est = pg.poses_array()
        rms[kernel] = rms_position_difference(est, ref)
    assert rms["none"] > 0.3  # the outlier distorts the plain least-squares map
    assert rms["cauchy"] < 0.05 and rms["cauchy"] < 0.2 * rms["none"]
    assert rms["huber"] < rms["none"]


def test_marginal_covariance_of_a_chain_matches_the_linear_propagation():
    """x1 = x0 * z with z = (1, 0, 0): Sigma_1 = Ad(z^-1) Sigma_0 Ad(z^-1)^T + Sigma_z (body frame)."""
    a = np.array([0.1, 0.2, 0.05]) ** 2
    b = np.array([0.3, 0.1, 0.02]) ** 2
    pg = PoseGraph()
    pg.add_pose(0, [0, 0, 0])
    pg.add_prior(0, [0, 0, 0], covariance=np.diag(a))
    pg.add_odometry(0, 1, [1, 0, 0], covariance=np.diag(b))
    pg.optimize()
    ad = np.array([[1.0, 0, 0], [0, 1, 1], [0, 0, 1]])
    expected = ad @ np.diag(a) @ ad.T + np.diag(b)
    np.testing.assert_allclose(pg.marginal_covariance(0), np.diag(a), atol=1e-12)
    np.testing.assert_allclose(pg.marginal_covariance(1), expected, atol=1e-12)
    # the sparse fall-back used for badly conditioned graphs gives the same numbers
    np.testing.assert_allclose(pg._sparse_marginals([1])[1], expected, atol=1e-10)


def test_information_to_covariance_and_argument_checks():
    info = np.array([[4.0, 1.0, 0.0], [1.0, 3.0, 0.0], [0.0, 0.0, 2.0]])
    np.testing.assert_allclose(information_to_covariance(info) @ info, np.eye(3), atol=1e-12)
    with pytest.raises(ValueError, match="positive definite"):
        information_to_covariance(np.diag([1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match="symmetric"):
        information_to_covariance(np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]]))
    pg = PoseGraph()
    pg.add_pose(0, [0, 0, 0])
    with pytest.raises(ValueError, match="exactly one"):
        pg.add_prior(0, [0, 0, 0], sigmas=[1, 1, 1], covariance=np.eye(3))
    with pytest.raises(ValueError, match="already"):
        pg.add_pose(0, [1, 1, 1])
    with pytest.raises(ValueError, match="pose 5 has no value"):
        pg.add_loop_closure(0, 5, [1, 0, 0], sigmas=[1, 1, 1])
    with pytest.raises(ValueError, match="robust kernel"):
        PoseGraph(robust="tukey")
    with pytest.raises(RuntimeError, match="not been optimised"):
        pg.optimized_poses()
    with pytest.raises(ValueError, match="no factors"):
        pg.optimize()
    with pytest.raises(ValueError, match="method"):
        pg.add_prior(0, [0, 0, 0], sigmas=[1, 1, 1])
        pg.optimize(method="bfgs")


def test_marginals_need_a_fresh_estimate():
    truth, odo, lcs = _square_world()
    pg = _build(truth, odo, lcs)
    with pytest.raises(RuntimeError, match="optimize"):
        pg.marginal_covariance(3)
    pg.optimize()
    pg.add_odometry(len(truth) - 1, len(truth), [1.0, 0, 0], sigmas=SIG_ODO)
    with pytest.raises(RuntimeError, match="again"):
        pg.marginal_covariance(3)
    pg.optimize()
    assert pg.marginal_covariance(len(truth)).shape == (3, 3)


def test_non_convergence_is_reported():
    truth, odo, lcs = _square_world()
    pg = _build(truth, odo, lcs)
    with pytest.warns(RuntimeWarning, match="max_iterations=1"):
        res = pg.optimize(method="lm", max_iterations=1)
    assert not res.converged


def test_missing_prior_warns():
    pg = PoseGraph()
    pg.add_pose(0, [0, 0, 0])
    pg.add_odometry(0, 1, [1, 0, 0], sigmas=[0.1, 0.1, 0.1])
    with pytest.warns(UserWarning, match="no prior"):
        res = pg.optimize(method="lm")
    assert res.final_error == pytest.approx(0.0, abs=1e-9)  # LM damping still returns a (gauge-free) answer


def test_from_data_and_to_data_round_trip():
    text = [
        "VERTEX_SE2 0 0 0 0",
        "VERTEX_SE2 1 0.9 0.1 0.0",
        "VERTEX_SE2 2 2.1 0.0 0.0",
        "EDGE_SE2 0 1 1 0 0 100 0 0 100 0 100",
        "EDGE_SE2 1 2 1 0 0 100 0 0 100 0 100",
        "EDGE_SE2 0 2 2 0 0 100 0 0 100 0 100",
    ]
    data = parse_graph_lines(text, "t.g2o")
    pg = PoseGraph.from_data(data)
    assert [f.kind for f in pg.factors] == ["prior", "odometry", "odometry", "loop_closure"]
    pg.optimize()
    est = pg.optimized_poses()
    np.testing.assert_allclose(est[1], [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(est[2], [2, 0, 0], atol=1e-6)
    out = pg.to_data()
    assert len(out.edges) == 3 and out.edges[2].i == 0 and out.edges[2].j == 2
    np.testing.assert_allclose(out.vertices[2], est[2])


def test_alignment_helpers():
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.normal(size=(20, 2)), rng.uniform(-np.pi, np.pi, 20)])
    moved = apply_transform([2.0, -1.0, 0.7], poses)
    np.testing.assert_allclose(align_2d(moved, poses), poses, atol=1e-12)
    np.testing.assert_allclose(align_2d(moved, poses, "lsq"), poses, atol=1e-12)
    assert rms_position_difference(moved, poses) < 1e-12
    assert rms_position_difference(poses + [1.0, 0, 0], poses, "lsq") < 1e-12


def test_isam2_convergence_is_measured_not_assumed():
    truth, odo, lcs = _square_world()
    pg = _build(truth, odo, lcs)
    unchecked = pg.update(compute_error=False)
    assert unchecked.converged is None  # not checked -> not claimed
    checked = pg.update(extra_iterations=3)
    assert checked.converged is True and checked.iterations == 5


def test_batch_converged_optimum_agrees_across_methods():
    truth, odo, lcs = _square_world()
    pg = _build(truth, odo, lcs)
    res = pg.optimize(method="dogleg")
    assert res.converged
    # dogleg (converged, checked by one further iteration) and Gauss-Newton reach the same optimum
    assert pg.optimize(method="gauss_newton", max_iterations=5).final_error == pytest.approx(res.final_error, abs=1e-6)
