"""Real robot logs -> the mapper's message stream (:mod:`semgraph.messages`), no simulation.

Readers:

* **CARMEN** logs (``.log``, ``.clf``, optionally ``.gz``; :func:`semgraph.slam.carmen.read_carmen`):
  every ``FLASER`` / ``ROBOTLASER1`` scan with its **odometry** pose: the ``ODOM`` records (raw wheel
  odometry) interpolated at the scan's time stamp, or -- in a log without ``ODOM`` -- the scan's own
  ``odom_x odom_y odom_theta`` (FLASER) / robot pose (ROBOTLASER1).  In the Radish ``-corrected`` logs
  the scan's pose is the corrected (scan-matched) one: it is returned as
  :attr:`RobotLog.reference_poses` for evaluation and never enters the stream; neither do the
  ``ODOM`` records those logs insert right after each scan with that same corrected pose (left out,
  and counted in :attr:`RobotLog.odometry_association`).  Some logs carry time
  stamps that cannot order the messages (MIT CSAIL's are printed to 6 significant digits, ~10 s apart;
  the Infinite Corridor's wrap around 2**32); when the scans' stamps are not increasing
  (:func:`timestamps_usable`), each scan takes the last ``ODOM`` record before it *in the file* (the
  logger's order), its time is its index times :data:`NOMINAL_SCAN_PERIOD`, and
  :attr:`RobotLog.odometry_association` says so.
* **ROS 1 bags** (``.bag``) and **ROS 2 bags** (a directory with ``metadata.yaml``, or its ``.db3`` /
  ``.mcap`` file), read with the ``rosbags`` package (pure Python, no ROS install): every
  ``sensor_msgs/msg/LaserScan`` with the latest ``nav_msgs/msg/Odometry`` pose at or before its stamp
  (topics chosen automatically when the bag has one of each, or by name).

Stream: per kept scan ``k``, an :class:`~semgraph.messages.Odometry` with the SE(2) increment
of the odometry poses since scan ``k-1`` (robot frame of ``k-1``; none before the first scan), then the
:class:`~semgraph.messages.LaserScan` (``pose_hint`` = the odometry pose relative to the
first one).  Like CARMEN's and gmapping's update rule, a scan is dropped when the robot moved less than
``min_distance`` metres and turned less than ``min_rotation`` radians since the last kept scan (its
odometry is carried over to the next kept one).  Times are seconds since the first kept scan.  Beams
at or beyond ``max_range`` (default: the sensor's, capped at ``range_cap`` metres) are no-returns.

The increment covariance is a **configured** motion model (not measured from the log):
``sigma_xy = 0.01 + 0.05 d`` m and ``sigma_theta = 0.005 + 0.05 |dtheta| + 0.02 d`` rad for a motion of
``d`` metres and ``dtheta`` radians.  (The real-log front end, :func:`semgraph.slam.scan_slam.real_log_config`,
scales it per axis by the odometry noise it measures from the log's own scan matches.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from semgraph.messages import LaserScan, Odometry
from semgraph.slam.scan_slam import between

__all__ = ["LogFormatError", "RobotLog", "read_carmen_log", "read_log", "read_rosbag"]


class LogFormatError(ValueError):
    """A log that cannot be turned into mapper messages (the text names the file and what is wrong)."""


@dataclass
class RobotLog:
    """Mapper messages of a real log and what came with them.

    Attributes:
        messages: ``Odometry`` / ``LaserScan`` messages in time order.
        odometry_poses: ``(n, 3)`` odometry pose of each kept scan (the log's odometry frame).
        reference_poses: ``(n, 3)`` corrected poses of the kept scans when the log has them (CARMEN
            ``-corrected`` logs), else ``None`` -- evaluation only.
        scan_times: ``(n,)`` log time stamps (s) of the kept scans.
        source: file name; ``kind``: ``"carmen"``, ``"ros1"`` or ``"ros2"``.
        n_scans_read: scans in the log before the motion filter.
        odometry_association: how each scan got its odometry pose (``"time stamps"``, or for CARMEN
            logs with unusable stamps ``"file order (...)"``, naming why).
    """

    messages: list = field(default_factory=list)
    odometry_poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    reference_poses: np.ndarray | None = None
    scan_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    source: str = ""
    kind: str = ""
    n_scans_read: int = 0
    odometry_association: str = "time stamps"

    @property
    def n_scans(self) -> int:
        return len(self.odometry_poses)

    def extent(self, margin: float = 10.0) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the odometry trajectory relative to its first pose, plus ``margin`` m."""
        from semgraph.slam.scan_slam import between

        rel = np.array([between(self.odometry_poses[0], p) for p in self.odometry_poses])
        lo, hi = rel[:, :2].min(0) - margin, rel[:, :2].max(0) + margin
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def motion_covariance(delta: np.ndarray) -> np.ndarray:
    """``(3, 3)`` diagonal covariance of an odometry increment (the configured model of the module docstring)."""
    d = float(np.hypot(delta[0], delta[1]))
    st = 0.01 + 0.05 * d
    sr = 0.005 + 0.05 * abs(float(delta[2])) + 0.02 * d
    return np.diag([st**2, st**2, sr**2])


def _stream(times, odom, scans, *, min_distance, min_rotation, reference=None, source="", kind="",
            ) -> RobotLog:
    """Messages from per-scan ``times`` (s), odometry poses ``(n, 3)`` and ``(ranges, angles, max_range,
    min_range)`` tuples; see the module docstring for the motion filter."""
    if len(scans) == 0:
        raise LogFormatError(f"{source}: no laser scans in the log")
    odom = np.asarray(odom, dtype=np.float64).reshape(-1, 3)
    keep = [0]
    for k in range(1, len(scans)):
        d = between(odom[keep[-1]], odom[k])
        if np.hypot(d[0], d[1]) >= min_distance or abs(d[2]) >= min_rotation:
            keep.append(k)
    t0 = float(times[0])
    msgs = []
    for n, k in enumerate(keep):
        t = float(times[k]) - t0
        if n:
            delta = between(odom[keep[n - 1]], odom[k])
            msgs.append(Odometry(t, *delta, covariance=motion_covariance(delta)))
        ranges, angles, max_range, min_range = scans[k]
        msgs.append(LaserScan(t, np.minimum(np.nan_to_num(ranges, nan=max_range, posinf=max_range), max_range),
                              angles, max_range, min_range, pose_hint=between(odom[0], odom[k])))
    ref = None if reference is None else np.asarray(reference, dtype=np.float64)[keep]
    return RobotLog(msgs, odom[keep], ref, np.asarray(times, dtype=np.float64)[keep], source, kind, len(scans))


def interpolate_poses(t: np.ndarray, poses: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Poses ``(n, 3)`` stamped ``t`` (s, sorted) linearly interpolated at ``at`` (heading along the
    shorter arc; times outside ``t`` take the first / last pose)."""
    order = np.argsort(t, kind="stable")
    t, poses = np.asarray(t, dtype=np.float64)[order], np.asarray(poses, dtype=np.float64)[order]
    unwrapped = np.unwrap(poses[:, 2])
    out = np.column_stack([np.interp(at, t, poses[:, 0]), np.interp(at, t, poses[:, 1]), np.interp(at, t, unwrapped)])
    out[:, 2] = (out[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return out


#: Scan period (s) assumed for the times of a log whose own time stamps are unusable.
NOMINAL_SCAN_PERIOD = 0.2

#: A log's scan time stamps are usable when at least this share of consecutive pairs increases.
USABLE_STAMP_SHARE = 0.99


def timestamps_usable(stamps) -> tuple[bool, str]:
    """Whether time stamps (s) can order a log's messages: finite, and increasing between at least
    :data:`USABLE_STAMP_SHARE` of consecutive entries; else ``(False, reason)``.

    >>> timestamps_usable([0.0, 0.1, 0.2])
    (True, '')
    >>> timestamps_usable([1.13486e9, 1.13486e9, 1.13486e9, 1.13487e9])[1]
    'time stamps increase between only 1 of 3 consecutive scans'
    """
    t = np.asarray(stamps, dtype=np.float64)
    if t.size < 2:
        return True, ""
    if not np.all(np.isfinite(t)):
        return False, "time stamps are not all finite"
    up = int(np.count_nonzero(np.diff(t) > 0))
    if up < USABLE_STAMP_SHARE * (t.size - 1):
        return False, f"time stamps increase between only {up} of {t.size - 1} consecutive scans"
    return True, ""


def read_carmen_log(path, *, min_distance: float = 0.1, min_rotation: float = 0.1,
                    range_cap: float = 30.0) -> RobotLog:
    """CARMEN log -> :class:`RobotLog` (see the module docstring)."""
    from semgraph.slam.carmen import read_carmen

    log = read_carmen(path)
    if not log.scans:
        raise LogFormatError(f"{path}: no FLASER / ROBOTLASER1 scans in the CARMEN log")
    scans, odom, ref, times = [], [], [], []
    for s in log.scans:
        mr = float(min(s.max_range, range_cap))
        scans.append((np.asarray(s.ranges, dtype=np.float64), np.asarray(s.angles, dtype=np.float64), mr, 0.0))
        odom.append(s.odom_pose)
        ref.append(s.laser_pose)
        times.append(s.timestamp)
    copies = _correction_copies(log)
    log.odometry = [o for k, o in enumerate(log.odometry) if k not in copies]
    odom, times, association = _scan_odometry(log, odom, times)
    if copies:
        association += (f"; {len(copies)} ODOM records right after a scan that repeat its corrected pose "
                        "(written by the correction, not odometry) left out")
    has_ref = any(not np.allclose(a, b) for a, b in zip(odom, ref))
    out = _stream(times, odom, scans, min_distance=min_distance, min_rotation=min_rotation,
                  reference=ref if has_ref else None, source=str(path), kind="carmen")
    out.odometry_association = association
    return out


def _scan_odometry(log, own_odom: list, times: list) -> tuple[list, list, str]:
    """(odometry pose per scan, scan times, how they were paired): the ``ODOM`` records interpolated at
    the scan time stamps, or -- stamps unusable -- the last record before each scan in the file, or the
    scans' own odometry poses (``own_odom``) in a log without ``ODOM``; unusable stamps are replaced by
    ``k * NOMINAL_SCAN_PERIOD``."""
    usable, why = timestamps_usable(times)
    nominal = f"scan k at k x {NOMINAL_SCAN_PERIOD} s"
    if usable:
        if not log.odometry:
            return own_odom, times, "time stamps"
        odom = interpolate_poses(np.array([o.timestamp for o in log.odometry]),
                                 np.array([o.pose for o in log.odometry]), np.asarray(times))
        return list(odom), times, "time stamps"
    times = [k * NOMINAL_SCAN_PERIOD for k in range(len(times))]
    if not log.odometry:
        return own_odom, times, f"the scans' own odometry poses ({why}; {nominal})"
    lines = np.array([o.line for o in log.odometry], dtype=np.int64)
    poses = np.array([o.pose for o in log.odometry])
    at = np.searchsorted(lines, [s.line for s in log.scans], side="right") - 1
    return list(poses[np.maximum(at, 0)]), times, f"file order ({why}; the last ODOM record before each scan, {nominal})"


def _correction_copies(log) -> set[int]:
    """Indices of ``ODOM`` records that repeat the corrected pose of the scan right before them in the
    file: the Radish ``-corrected`` logs insert one after every ``FLASER`` (time stamp 0 or garbage),
    so they are the reference, not odometry, and must not reach the stream."""
    by_line = {s.line: s for s in log.scans if s.line is not None}
    out = set()
    for k, o in enumerate(log.odometry):
        if o.line is None:
            continue
        scan = by_line.get(o.line - 1) or by_line.get(o.line - 2)
        if scan is not None and np.allclose(o.pose, scan.pose, rtol=0.0, atol=1e-9):
            out.add(k)
    return out


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def read_rosbag(path, *, scan_topic: str | None = None, odom_topic: str | None = None,
                min_distance: float = 0.1, min_rotation: float = 0.1, range_cap: float = 30.0) -> RobotLog:
    """ROS 1 (``.bag``) or ROS 2 (directory / ``.db3`` / ``.mcap``) bag -> :class:`RobotLog`."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:  # pragma: no cover - depends on the install
        raise LogFormatError("reading ROS bags needs the 'rosbags' package: pip install 'semgraph[ros]'") from None
    p = Path(path)
    if p.is_file() and p.suffix in (".db3", ".mcap"):
        p = p.parent
    if not p.exists():
        raise LogFormatError(f"{path}: no such bag")
    try:
        reader = AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises its own ReaderError / AnyReaderError
        raise LogFormatError(f"{path}: cannot read the bag ({type(exc).__name__}: {exc})") from None
    try:
        kind = "ros1" if reader.is2 is False else "ros2"

        def pick(msgtype: str, topic: str | None, what: str):
            conns = [c for c in reader.connections if c.msgtype == msgtype]
            if topic is not None:
                conns = [c for c in conns if c.topic == topic]
            topics = sorted({c.topic for c in conns})
            if len(topics) != 1:
                have = ", ".join(sorted(f"{c.topic} ({c.msgtype})" for c in reader.connections)) or "none"
                raise LogFormatError(f"{path}: need exactly one {msgtype} topic for the {what}"
                                     f"{'' if topic is None else f' named {topic!r}'}, found {len(topics)}; "
                                     f"topics: {have} (choose with --scan-topic / --odom-topic)")
            return conns

        scan_conns = pick("sensor_msgs/msg/LaserScan", scan_topic, "laser")
        odom_conns = pick("nav_msgs/msg/Odometry", odom_topic, "odometry")
        last_odom = None
        times, odom, scans = [], [], []
        for conn, _stamp, raw in reader.messages(connections=scan_conns + odom_conns):
            msg = reader.deserialize(raw, conn.msgtype)
            t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            if conn.msgtype == "nav_msgs/msg/Odometry":
                pp = msg.pose.pose
                last_odom = (t, np.array([pp.position.x, pp.position.y, _yaw(pp.orientation)]))
                continue
            if last_odom is None:
                continue  # no odometry yet
            ranges = np.asarray(msg.ranges, dtype=np.float64)
            angles = msg.angle_min + msg.angle_increment * np.arange(len(ranges))
            mr = float(min(msg.range_max, range_cap))
            if not (np.isfinite(mr) and mr > 0) or len(ranges) < 3:
                raise LogFormatError(f"{path}: LaserScan at t={t:.3f} s on {conn.topic} has range_max "
                                     f"{msg.range_max!r} and {len(ranges)} beams")
            ranges = np.where(ranges < max(float(msg.range_min), 1e-3), mr, ranges)
            times.append(t)
            odom.append(last_odom[1])
            scans.append((ranges, angles, mr, 0.0))
    finally:
        reader.close()
    if not scans:
        raise LogFormatError(f"{path}: no LaserScan message after the first Odometry message")
    return _stream(times, odom, scans, min_distance=min_distance, min_rotation=min_rotation, source=str(path),
                   kind=kind)


def read_log(path, **kwargs) -> RobotLog:
    """Read a CARMEN log or a ROS 1 / ROS 2 bag (by its name: ``.bag``, ``.db3``, ``.mcap`` or a
    directory are bags, anything else a CARMEN log)."""
    p = Path(path)
    if not p.exists():
        raise LogFormatError(f"{path}: no such file or directory")
    if p.is_dir() or p.suffix in (".bag", ".db3", ".mcap"):
        return read_rosbag(p, **kwargs)
    kwargs = {k: v for k, v in kwargs.items() if k not in ("scan_topic", "odom_topic")}
    return read_carmen_log(p, **kwargs)
