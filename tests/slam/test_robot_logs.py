"""Real-log readers -> mapper messages: ROS 1 / ROS 2 bags written here with rosbags' writers, CARMEN logs."""

from __future__ import annotations

import gzip

import numpy as np
import pytest
from test_slam_scan_matching import ANGLES, MAX_RANGE, _loop_tour, _room_segments, cast

from semgraph.robot_logs import LogFormatError, interpolate_poses, read_log
from semgraph.slam.scan_slam import between

rosbags = pytest.importorskip("rosbags", reason="rosbags (extra 'ros') is needed to write and read test bags")


def _write_bag(path, version: str, poses: np.ndarray, odom_offset=(0.0, 0.0, 0.0), extra_scan_topic=False):
    """A bag with /scan (LaserScan, analytic ranges at the true poses) and /odom (Odometry: the true
    poses in an odometry frame rotated and shifted by ``odom_offset``), 10 Hz."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE if version == "ros2" else Stores.ROS1_NOETIC)
    T = ts.types
    extra = {"seq": 0} if version == "ros1" else {}

    def header(t, frame):
        stamp = T["builtin_interfaces/msg/Time"](sec=int(t), nanosec=int(round((t % 1) * 1e9)))
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **extra)
    if version == "ros2":
        from rosbags.rosbag2 import Writer

        writer, ser = Writer(path, version=9), ts.serialize_cdr
    else:
        from rosbags.rosbag1 import Writer

        writer, ser = Writer(path), ts.serialize_ros1
    ox, oy, oth = odom_offset
    c, s = np.cos(oth), np.sin(oth)
    with writer:
        scan_c = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        odom_c = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        if extra_scan_topic:
            writer.add_connection("/scan2", "sensor_msgs/msg/LaserScan", typestore=ts)
        seg = _room_segments()
        for k, p in enumerate(poses):
            t = 100.0 + 0.1 * k
            x, y, th = c * p[0] - s * p[1] + ox, s * p[0] + c * p[1] + oy, p[2] + oth
            q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(th / 2)), w=float(np.cos(th / 2)))
            pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
                                               orientation=q)
            odom = T["nav_msgs/msg/Odometry"](
                header=header(t, "odom"), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                                       angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
                    covariance=np.zeros(36)))
            writer.write(odom_c, int(t * 1e9), ser(odom, "nav_msgs/msg/Odometry"))
            r = cast(seg, p).astype(np.float32)
            r[r >= MAX_RANGE] = np.inf  # ROS convention: no return = inf
            scan = T["sensor_msgs/msg/LaserScan"](
                header=header(t + 0.01, "laser"), angle_min=float(ANGLES[0]), angle_max=float(ANGLES[-1]),
                angle_increment=float(ANGLES[1] - ANGLES[0]), time_increment=0.0, scan_time=0.1, range_min=0.05,
                range_max=float(MAX_RANGE), ranges=r, intensities=np.zeros(0, np.float32))
            writer.write(scan_c, int((t + 0.01) * 1e9), ser(scan, "sensor_msgs/msg/LaserScan"))


@pytest.mark.parametrize("version", ["ros1", "ros2"])
def test_bag_to_messages(tmp_path, version):
    truth = _loop_tour()[:20]
    path = tmp_path / ("run.bag" if version == "ros1" else "run_bag")
    _write_bag(path, version, truth, odom_offset=(5.0, -2.0, 0.7))
    log = read_log(path, min_distance=0.0, min_rotation=0.0)
    assert log.kind == version and log.n_scans == len(truth)
    scans = [m for m in log.messages if m.kind == "laser_scan"]
    odos = [m for m in log.messages if m.kind == "odometry"]
    assert len(odos) == len(truth) - 1
    # increments are frame independent: equal to the true relative motion despite the odometry offset
    for k, o in enumerate(odos, start=1):
        np.testing.assert_allclose(o.delta, between(truth[k - 1], truth[k]), atol=1e-5)
    # ranges survive the round trip; inf (no return) becomes max_range; the angles are the beam angles
    np.testing.assert_allclose(scans[3].ranges, cast(_room_segments(), truth[3]), atol=1e-5)
    np.testing.assert_allclose(scans[3].angles, ANGLES, atol=1e-6)
    assert scans[0].t == 0.0 and scans[1].t == pytest.approx(0.1, abs=1e-6)


def test_bag_motion_filter_and_topic_errors(tmp_path):
    truth = _loop_tour()[:12]
    truth = np.repeat(truth, 2, axis=0)  # the robot stands still for every other scan
    path = tmp_path / "still.bag"
    _write_bag(path, "ros1", truth, extra_scan_topic=True)
    with pytest.raises(LogFormatError, match="exactly one sensor_msgs/msg/LaserScan topic"):
        read_log(path)
    log = read_log(path, scan_topic="/scan")
    assert log.n_scans_read == len(truth) and log.n_scans == len(truth) // 2
    with pytest.raises(LogFormatError, match="no such file"):
        read_log(tmp_path / "missing.bag")


def test_carmen_log_uses_odom_records_and_keeps_corrected_poses_apart(tmp_path):
    truth = _loop_tour()[:15]
    lines = ["PARAM robot_front_laser_max 10.0 nohost 0"]
    fl_angles = -np.pi / 2 + np.pi * np.arange(180) / 180
    for k, p in enumerate(truth):
        t = 10.0 + k
        odo = p + np.array([0.3, -0.1, 0.02]) * k / len(truth)  # drifting odometry
        lines.append(f"ODOM {odo[0]} {odo[1]} {odo[2]} 0 0 0 {t - 0.5} host {t}")
        lines.append(f"ODOM {odo[0]} {odo[1]} {odo[2]} 0 0 0 {t + 0.5} host {t}")
        r = cast(_room_segments(), p, angles=fl_angles)
        lines.append(f"FLASER 180 {' '.join(f'{v:.4f}' for v in r)} {p[0]} {p[1]} {p[2]} {p[0]} {p[1]} {p[2]} {t} host {t}")
    path = tmp_path / "x.log.gz"
    path.write_bytes(gzip.compress(("\n".join(lines) + "\n").encode()))
    log = read_log(path, min_distance=0.0, min_rotation=0.0)
    np.testing.assert_allclose(log.reference_poses, truth)  # corrected poses: evaluation only
    drift = truth + np.array([0.3, -0.1, 0.02])[None] * np.arange(len(truth))[:, None] / len(truth)
    np.testing.assert_allclose(log.odometry_poses, drift, atol=1e-9)  # the stream's odometry is the ODOM records
    assert log.messages[0].kind == "laser_scan" and log.messages[0].max_range == 10.0


def test_carmen_log_with_unusable_time_stamps_pairs_by_file_order(tmp_path):
    """MIT CSAIL's log prints its stamps to 6 significant digits (all scans share a few values): each
    scan then takes the last ODOM record before it in the file, and the log says so."""
    truth = _loop_tour()[:12]
    lines = ["PARAM robot_front_laser_max 10.0 nohost 0"]
    fl_angles = -np.pi / 2 + np.pi * np.arange(180) / 180
    for k, p in enumerate(truth):
        odo = p + np.array([0.2, 0.1, -0.03]) * k / len(truth)
        if k % 3 != 2:  # every third scan has no fresh ODOM record: the last real one before it counts
            lines.append("ODOM 9 9 1 0 0 0 1.13486e+09 host 1.13486e+09")  # stale record, overridden next
            lines.append(f"ODOM {odo[0]} {odo[1]} {odo[2]} 0 0 0 1.13486e+09 host 1.13486e+09")
        r = cast(_room_segments(), p, angles=fl_angles)
        lines.append(f"FLASER 180 {' '.join(f'{v:.4f}' for v in r)} {p[0]} {p[1]} {p[2]} {p[0]} {p[1]} {p[2]} "
                     "1.13486e+09 host 1.13486e+09")
        # the Radish correction's copy of the corrected pose right after the scan: the reference, not odometry
        lines.append(f"ODOM {p[0]} {p[1]} {p[2]} 0 0 0 0 host 0")
        lines.append("NEFF 27.6 0 host 0")
    path = tmp_path / "coarse.log"
    path.write_text("\n".join(lines) + "\n")
    log = read_log(path, min_distance=0.0, min_rotation=0.0)
    assert log.odometry_association.startswith("file order (time stamps increase between only 0 of 11")
    assert "12 ODOM records right after a scan that repeat its corrected pose" in log.odometry_association
    drift = truth + np.array([0.2, 0.1, -0.03])[None] * np.arange(len(truth))[:, None] / len(truth)
    fresh = [k if k % 3 != 2 else k - 1 for k in range(len(truth))]  # not the correction's copy of scan k - 1
    np.testing.assert_allclose(log.odometry_poses, drift[fresh], atol=1e-9)
    np.testing.assert_allclose(np.diff(log.scan_times), 0.2)  # nominal period, said in the association
    assert read_log(tmp_path / "coarse.log").n_scans >= 2


def test_interpolate_poses_takes_the_short_arc():
    t = np.array([0.0, 1.0])
    p = np.array([[0.0, 0.0, 3.0], [1.0, 2.0, -3.0]])
    out = interpolate_poses(t, p, np.array([0.5, -1.0, 2.0]))
    np.testing.assert_allclose(out[0, :2], [0.5, 1.0])
    assert abs(abs(out[0, 2]) - np.pi) < 0.3  # through +-pi, not through 0
    np.testing.assert_allclose(out[1], p[0])
    np.testing.assert_allclose(out[2, :2], p[1, :2])


@pytest.mark.slow
def test_run_log_cli_on_a_bag(tmp_path):
    from semgraph.cli import main

    truth = _loop_tour()
    bag = tmp_path / "loop_bag"
    _write_bag(bag, "ros2", truth)
    out = tmp_path / "out"
    assert main(["run", "--log", str(bag), "-o", str(out), "--quiet"]) == 0
    text = (out / "report.txt").read_text()
    assert "REAL laser + odometry (ros2)" in text and "loop closures found" in text
    assert "scan-match model floor 0.05 m / 0.005 rad" in text  # real logs: semgraph.slam.scan_slam.real_log_config
    assert (out / "semantic_map.json").is_file() and (out / "places.json").is_file()
    for png in ("semantic_map.png", "belief_evolution.png", "trajectory.png"):  # semgraph.viz figures
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
