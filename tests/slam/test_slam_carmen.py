"""CARMEN log reader: message layouts, beam geometry from PARAMs, gzip, errors with line numbers."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from semgraph.slam.carmen import CarmenFormatError, flaser_angles, parse_carmen_lines, read_carmen


def _flaser(n, r=1.0, pose=(1.0, 2.0, 0.5), odom=(1.1, 2.1, 0.4), t=10.0):
    return " ".join(["FLASER", str(n), *([str(r)] * n), *map(str, pose), *map(str, odom), str(t), "host", str(t + 0.01)])


LOG = [
    "# message formats defined: PARAM SYNC ODOM FLASER",
    "PARAM robot_front_laser_max 50 1.0 host 1.0",
    "PARAM robot_frontlaser_offset 0.1 1.0 host 1.0",
    "ODOM 0.5 0.25 0.1 0.3 0.05 0 9.5 host 9.51",
    _flaser(180),
    "NEFF 15",
    "PARAM laser_front_laser_resolution 0.5 1.0 host 1.0",
    _flaser(361, r=60.0, t=11.0),
]


def test_messages_and_fields():
    log = parse_carmen_lines(LOG, "t.log")
    assert len(log.scans) == 2 and len(log.odometry) == 1 and log.skipped == {"NEFF": 1}
    o = log.odometry[0]
    np.testing.assert_array_equal(o.pose, [0.5, 0.25, 0.1])
    assert (o.tv, o.rv, o.accel, o.timestamp, o.host, o.logger_timestamp) == (0.3, 0.05, 0.0, 9.5, "host", 9.51)
    s = log.scans[0]
    assert s.kind == "FLASER" and s.timestamp == 10.0 and s.max_range == 50.0 and s.line == 5
    np.testing.assert_array_equal(s.pose, [1.0, 2.0, 0.5])
    np.testing.assert_array_equal(s.odom_pose, [1.1, 2.1, 0.4])
    # FLASER's first pose is already the laser pose: robot_frontlaser_offset is not applied again
    np.testing.assert_array_equal(s.laser_pose, s.pose)
    assert log.params["robot_frontlaser_offset"] == "0.1"
    assert log.params["robot_front_laser_max"] == "50"
    np.testing.assert_allclose(log.scan_poses()[:, 0], [1.0, 1.0])


def test_beam_angles_from_params():
    log = parse_carmen_lines(LOG, "t.log")
    a180, a361 = log.scans[0].angles, log.scans[1].angles
    # 180 beams without a resolution PARAM: 1 degree steps from -90 deg
    np.testing.assert_allclose(np.degrees(a180[[0, 1, -1]]), [-90, -89, 89])
    # 361 beams at 0.5 deg cover the whole 180 deg
    np.testing.assert_allclose(np.degrees(a361[[0, 1, -1]]), [-90, -89.5, 90])
    np.testing.assert_allclose(np.degrees(flaser_angles(361, {})[[0, -1]]), [-90, 90])
    np.testing.assert_allclose(np.degrees(flaser_angles(360, {"laser_front_laser_resolution": "0.5"})[-1]), 89.5)
    # all beams of the second scan are beyond max range: no endpoints
    assert log.scans[1].endpoints().shape == (0, 2)
    ends = log.scans[0].endpoints()
    assert ends.shape == (180, 2)
    np.testing.assert_allclose(np.linalg.norm(ends - log.scans[0].laser_pose[:2], axis=1), 1.0)


def test_robotlaser1():
    n, k = 5, 2
    fields = ["ROBOTLASER1", "0", "-1.5", "3.0", "0.75", "30", "0.01", "0", str(n), *["2.0"] * n, str(k), "7", "8",
              "1.2", "0.0", "0.0",  # laser pose
              "1.0", "0.0", "0.0",  # robot pose
              "0.1", "0.0", "0.5", "0.3", "0.2", "12.5", "host", "12.6"]
    log = parse_carmen_lines([" ".join(fields)], "r.log")
    s = log.scans[0]
    assert s.kind == "ROBOTLASER1" and s.timestamp == 12.5 and s.max_range == 30.0
    np.testing.assert_allclose(s.angles, -1.5 + 0.75 * np.arange(5))
    np.testing.assert_allclose(s.laser_offset, [0.2, 0.0, 0.0])
    np.testing.assert_allclose(s.laser_pose, [1.2, 0.0, 0.0])
    np.testing.assert_array_equal(s.remissions, [7, 8])
    with pytest.raises(CarmenFormatError, match="r.log:1: ROBOTLASER1 with 5 beams and 2 remissions"):
        parse_carmen_lines([" ".join(fields[:-2])], "r.log")


@pytest.mark.parametrize(
    "line, match",
    [
        (_flaser(180)[: -len(" host 10.01")], "FLASER with 180 beams needs 190 fields .*got 188"),
        ("FLASER x 1 2", "beam count 'x' is not an integer"),
        ("ODOM 0 0 0 0 0 0 1.0 host", "ODOM needs 9 fields"),
        ("ODOM 0 0 zero 0 0 0 1.0 host 1.0", "non-numeric"),
        ("PARAM lonely", "PARAM needs a name and a value"),
    ],
)
def test_malformed_records_name_file_and_line(line, match):
    with pytest.raises(CarmenFormatError, match=match) as info:
        parse_carmen_lines(["# c", "", line], "bad.log")
    assert str(info.value).startswith("bad.log:3: ")


def test_gzip_subsampling_and_limits(tmp_path):
    lines = ["PARAM robot_front_laser_max 50 1 h 1"] + [_flaser(180, t=float(k)) for k in range(10)]
    p = tmp_path / "x.log.gz"
    with gzip.open(p, "wt") as fh:
        fh.write("\n".join(lines) + "\n")
    assert len(read_carmen(p).scans) == 10
    sub = read_carmen(p, every=3)
    assert [s.timestamp for s in sub.scans] == [0.0, 3.0, 6.0, 9.0]
    assert len(read_carmen(p, max_scans=2).scans) == 2
    plain = tmp_path / "x.log"
    plain.write_text("\n".join(lines))
    assert len(read_carmen(plain).scans) == 10
    with pytest.raises(ValueError, match="every"):
        read_carmen(p, every=0)
