"""Odometry noise measured from scan-match residuals (:mod:`semgraph.slam.odometry_noise`) on synthetic
increments, and its use in the laser SLAM front end."""

from __future__ import annotations

import numpy as np
import pytest

from semgraph.slam.odometry_noise import (
    CORRECTED_AXES,
    OdometryNoise,
    odometry_residual,
    scale_covariance,
    variance_scale,
)
from semgraph.slam.scan_slam import ScanSLAM, ScanSLAMConfig, between, real_log_config
from tests.slam.test_slam_scan_matching import ANGLES, MAX_RANGE, _loop_tour, _room_segments, cast


def _feed(noise: OdometryNoise, rng, n: int, bias, std, configured_std, match_std=(0.0, 0.0, 0.0), outliers=0):
    """``n`` matches of 0.2 m steps whose odometry is off by ``bias + std * N(0, 1)`` per axis (m, m, rad)
    and whose match is off by ``match_std * N(0, 1)``; ``outliers`` of them are wrong matches (1 m, 1 rad)."""
    cov = np.diag(np.square(configured_std))
    mcov = np.diag(np.square(np.maximum(match_std, 1e-9)))
    for k in range(n):
        true = np.array([0.2, 0.0, 0.05])
        odo = true + np.asarray(bias) + np.asarray(std) * rng.normal(size=3)
        match = true + np.asarray(match_std) * rng.normal(size=3)
        if k < outliers:
            match = match + np.array([1.0, -1.0, 1.0])
        noise.add(odo, match, cov, mcov)
    return noise


def test_residual_is_match_minus_odometry_with_wrapped_heading():
    r = odometry_residual([0.1, 0.0, 3.1], [0.3, -0.1, -3.1])
    assert r[:2] == pytest.approx([0.2, -0.1])
    assert r[2] == pytest.approx(2 * np.pi - 6.2)


def test_a_known_bias_and_noise_are_recovered():
    """Odometry off by a bias (0.03 m forward, -0.032 rad) and noise (0.02 m, 0.01 rad) against a configured
    0.01 m / 0.005 rad: the heading bias is measured (and corrected: its variance scale is the spread's
    only), the translational bias counts as noise: scale (bias^2 + std^2) / configured^2 on x, y."""
    rng = np.random.default_rng(0)
    bias, std, conf = np.array([0.03, 0.0, -0.032]), np.array([0.02, 0.02, 0.01]), np.array([0.01, 0.01, 0.005])
    noise = _feed(OdometryNoise(window=400), rng, 400, bias, std, conf)
    expected = np.where(CORRECTED_AXES, std**2, bias**2 + std**2) / conf**2
    u, v = np.array(noise.u), np.array(noise.v)
    assert variance_scale(u, v, 10, z=0.0) == pytest.approx(expected, rel=0.25)  # the estimate itself
    # the scale used is a lower confidence bound: below the truth, by about two standard errors
    assert np.all(noise.scale <= expected) and np.all(noise.scale >= 0.6 * expected)
    assert noise.n_samples == 400 and len(noise.u) == 400
    # residual = match - odometry: the bias is +0.032 rad / 0.005 rad in configured stds, heading only
    assert noise.bias[:2].tolist() == [0.0, 0.0] and noise.bias[2] == pytest.approx(6.4, rel=0.1)
    # no bias: within two standard errors of 0, nothing is corrected
    unbiased = _feed(OdometryNoise(), np.random.default_rng(7), 50, (0, 0, 0), std, conf)
    assert np.all(unbiased.bias == 0.0)
    step = np.array([0.2, 0.0, 0.05]) + bias
    assert noise.correct(step, np.diag(conf**2))[2] == pytest.approx(0.05, abs=0.004)
    assert noise.correct(step, np.diag(conf**2))[:2] == pytest.approx(step[:2])


def test_the_match_noise_is_not_counted_as_odometry_noise():
    """Residuals explained by the match's own variance leave the configured covariance as it is; the
    odometry's excess over it is what is measured."""
    rng = np.random.default_rng(1)
    conf = np.array([0.01, 0.01, 0.005])
    exact = _feed(OdometryNoise(window=400), rng, 400, (0, 0, 0), conf, conf, match_std=(0.05, 0.05, 0.02))
    assert np.all(exact.scale < 1.5)
    worse = _feed(OdometryNoise(window=400), rng, 400, (0, 0, 0), 4 * conf, conf, match_std=(0.02, 0.02, 0.01))
    assert worse.scale == pytest.approx(16 - np.array([4.0, 4.0, 4.0]), rel=0.25)


def test_the_covariance_never_shrinks_below_the_configured_one():
    rng = np.random.default_rng(2)
    conf = np.array([0.05, 0.05, 0.02])  # the odometry is far better than configured
    noise = _feed(OdometryNoise(), rng, 60, (0, 0, 0), conf / 10, conf)
    assert np.all(noise.scale == 1.0)
    cov = np.array([[4e-4, 1e-5, 0.0], [1e-5, 4e-4, 2e-6], [0.0, 2e-6, 1e-4]])
    assert np.array_equal(noise.apply(cov), cov)
    assert np.array_equal(variance_scale(np.zeros((20, 3)), np.ones((20, 3)), 10), np.ones(3))
    big = scale_covariance(cov, np.array([0.5, 4.0, 9.0]))  # a scale below 1 is taken as 1
    assert big[0, 0] == cov[0, 0] and big[1, 1] == pytest.approx(4 * cov[1, 1]) and big[2, 2] == pytest.approx(9 * cov[2, 2])
    assert big[1, 2] == cov[1, 2]  # covariances kept: a positive semi-definite diagonal is added
    assert np.linalg.eigvalsh(big - cov).min() >= 0.0


def test_robust_to_wrong_matches_window_and_warm_up():
    rng = np.random.default_rng(3)
    conf = np.array([0.01, 0.01, 0.005])
    noise = OdometryNoise(window=50, min_samples=10)
    _feed(noise, rng, 9, (0.05, 0, 0.05), (0, 0, 0), conf)
    # fewer than min_samples residuals: the configured covariance, no bias
    assert np.all(noise.scale == 1.0) and np.all(noise.bias == 0.0)
    _feed(noise, rng, 1, (0.05, 0, 0.05), (0, 0, 0), conf)
    assert noise.scale[0] == pytest.approx(25.0)  # (0.05 m / 0.01 m)^2: a translational bias is noise
    assert noise.bias[2] == pytest.approx(-10.0)  # -0.05 rad / 0.005 rad (match - odometry); no spread here
    # 5 wrong matches of 50 barely move it
    clean = _feed(OdometryNoise(), np.random.default_rng(4), 50, (0, 0, 0), 2 * conf, conf)
    dirty = _feed(OdometryNoise(), np.random.default_rng(4), 50, (0, 0, 0), 2 * conf, conf, outliers=5)
    assert dirty.scale == pytest.approx(clean.scale, rel=0.5) and np.all(dirty.scale < 10)
    # only the last `window` residuals count: a better stretch brings the scale back down
    _feed(noise, rng, 50, (0, 0, 0), (0, 0, 0), conf)
    assert len(noise.u) == 50 and np.all(noise.scale == 1.0)


def test_calibration_is_on_for_real_logs_only():
    assert real_log_config().odometry_calibration and not ScanSLAMConfig().odometry_calibration


@pytest.mark.parametrize("calibrate", [False, True])
def test_front_end_corrects_and_inflates_the_odometry_of_later_keys(calibrate):
    """Odometry with a -0.03 rad heading bias per step: with calibration the odometry factors after the
    warm-up carry the bias-corrected increment and a covariance never smaller than the given one; without,
    the given increment and covariance."""
    truth = _loop_tour()[:30]
    rng = np.random.default_rng(6)
    slam = ScanSLAM(ScanSLAMConfig(loop_closures=False, odometry_calibration=calibrate))
    given = np.diag([1e-4, 1e-4, 1e-4])
    seg = _room_segments()
    true_steps = []
    for k in range(len(truth)):
        if k:
            d = between(truth[k - 1], truth[k])
            true_steps.append(d)
            slam.add_odometry(d + np.array([0.0, 0.0, -0.03]) + rng.normal(0, 0.005, 3), given)
        slam.add_scan(cast(seg, truth[k], noise=0.01, rng=rng), ANGLES, MAX_RANGE)
    odo = [f for f in slam.pose_graph.factors if f.kind == "odometry"]
    covs = [np.linalg.inv(f.information) for f in odo]
    heading_err = np.array([f.measurement[2] - d[2] for f, d in zip(odo, true_steps)])
    assert all(np.linalg.eigvalsh(c - given).min() >= -1e-12 for c in covs)
    summary = slam.summary()
    if calibrate:
        assert slam.odometry_noise.n_samples == slam.n_scan_factors
        assert summary["odometry_heading_bias"] == pytest.approx(3.0, rel=0.3)  # 0.03 rad / 0.01 rad
        assert abs(heading_err[15:].mean()) < 0.01  # corrected after the warm-up
    else:
        assert summary["odometry_variance_scale"] == [1.0, 1.0, 1.0] and summary["odometry_heading_bias"] == 0.0
        assert all(np.allclose(c, given, rtol=1e-9, atol=0) for c in covs)
        assert heading_err.mean() == pytest.approx(-0.03, abs=0.005)
