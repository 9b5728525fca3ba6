"""Camera--laser geometry and the point-to-plane extrinsic calibration (synthetic data, known truth)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from semgraph.properties.calibration import (
    NOMINAL_LASER_TO_CAMERA,
    BoardObservation,
    CalibrationError,
    CameraIntrinsics,
    LaserCameraExtrinsics,
    backproject_pixel,
    calibrate_laser_camera,
    plane_from_board_pose,
    plane_from_corners,
    project_points,
    scan_to_points,
    simulate_board_observations,
)

ANGLES = np.deg2rad(np.arange(-60.0, 60.0, 0.5))


def _truth() -> LaserCameraExtrinsics:
    R = Rotation.from_euler("xyz", [2.0, -3.0, 4.0], degrees=True).as_matrix() @ NOMINAL_LASER_TO_CAMERA
    return LaserCameraExtrinsics(R, np.array([0.05, 0.12, -0.08]))


def _board_poses(n: int, rng: np.random.Generator):
    poses = []
    for _ in range(n):
        # board roughly facing the camera, tilted by up to 35 degrees about random axes, 1-2.5 m away
        tilt = Rotation.from_euler("xyz", rng.uniform(-35, 35, 3), degrees=True).as_matrix()
        t = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.0, 0.2), rng.uniform(1.0, 2.5)])
        poses.append((tilt, t))
    return poses


def test_paper_model_matches_extrinsics():
    """Nominal mounting reproduces Eq. 1 of the camera-and-laser paper (bearing sign flipped)."""
    ext = LaserCameraExtrinsics.from_offset(0.1, 0.2, 0.3)
    r, th = 2.0, 0.3
    pc = ext.laser_to_camera(scan_to_points([r], [th]))[0]
    np.testing.assert_allclose(pc, [0.1 - r * np.sin(th), 0.2, 0.3 + r * np.cos(th)])
    np.testing.assert_allclose(ext.camera_to_laser(pc[None])[0], [r * np.cos(th), r * np.sin(th), 0.0], atol=1e-12)
    K = CameraIntrinsics(500, 500, 320, 240, 640, 480)
    uv, front = project_points(pc[None], K)
    assert front[0]
    np.testing.assert_allclose(uv[0], [500 * pc[0] / pc[2] + 320, 500 * pc[1] / pc[2] + 240])
    np.testing.assert_allclose(backproject_pixel(uv[0, 0], uv[0, 1], pc[2], K), pc)


def test_calibration_recovers_truth_noise_free():
    truth = _truth()
    obs = simulate_board_observations(truth, _board_poses(6, np.random.default_rng(1)), ANGLES)
    res = calibrate_laser_camera(obs)
    assert res.converged
    assert res.rms_residual < 1e-8
    np.testing.assert_allclose(res.extrinsics.translation, truth.translation, atol=1e-6)
    np.testing.assert_allclose(res.extrinsics.rotation, truth.rotation, atol=1e-6)


def test_calibration_with_noise_is_close():
    truth = _truth()
    rng = np.random.default_rng(2)
    obs = simulate_board_observations(
        truth, _board_poses(15, rng), ANGLES, range_noise=0.005, plane_noise=0.002, rng=rng
    )
    res = calibrate_laser_camera(obs)
    assert res.converged
    assert 0.002 < res.rms_residual < 0.02
    assert np.linalg.norm(res.extrinsics.translation - truth.translation) < 0.03
    ang = Rotation.from_matrix(res.extrinsics.rotation.T @ truth.rotation).magnitude()
    assert np.rad2deg(ang) < 1.5
    # the initial guess alone is far off: the optimiser did the work
    assert np.linalg.norm(truth.translation) > 0.1


def test_plane_from_corners_matches_pose():
    K = CameraIntrinsics(600, 600, 320, 240, 640, 480)
    Rb = Rotation.from_euler("xyz", [10, -20, 5], degrees=True).as_matrix()
    tb = np.array([0.1, -0.05, 1.5])
    gx, gy = np.meshgrid(np.arange(7) * 0.05, np.arange(5) * 0.05)
    obj = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], 1)
    uv, _ = project_points(obj @ Rb.T + tb, K)
    n, d = plane_from_corners(obj, uv, K)
    n0, d0 = plane_from_board_pose(Rb, tb)
    np.testing.assert_allclose(n, n0, atol=1e-6)
    assert d == pytest.approx(d0, abs=1e-6)


def test_bad_input():
    truth = _truth()
    obs = simulate_board_observations(truth, _board_poses(4, np.random.default_rng(3)), ANGLES)
    with pytest.raises(CalibrationError, match="at least 3"):
        calibrate_laser_camera(obs[:2])
    parallel = [BoardObservation([0, 0, 1], 1.0 + i, obs[0].laser_points) for i in range(4)]
    with pytest.raises(CalibrationError, match="span 3-D"):
        calibrate_laser_camera(parallel)
    with pytest.raises(CalibrationError, match="normal"):
        BoardObservation([0, 0, 0], 1.0, obs[0].laser_points)
    with pytest.raises(ValueError, match="NaN"):
        BoardObservation([0, 0, 1], 1.0, np.array([[np.nan, 0.0]]))
    with pytest.raises(ValueError, match="rotation"):
        LaserCameraExtrinsics(np.ones((3, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="focal"):
        CameraIntrinsics(0, 500, 320, 240, 640, 480)
