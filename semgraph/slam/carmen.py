"""Reader for CARMEN laser logs (plain text or gzip): ``FLASER``, ``ROBOTLASER1``, ``ODOM``, ``PARAM``.

Message layouts (one per line, whitespace separated; ``host`` is a word, times are seconds):

* ``ODOM x y theta tv rv accel timestamp host logger_timestamp``
* ``FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta timestamp host logger_timestamp`` --
  ``x y theta`` is the (corrected) pose, ``odom_*`` the odometry pose.  CARMEN's logger writes the
  *laser* pose first (``laser_pose`` then ``robot_pose``), so the first pose is used as the laser
  pose directly and ``robot_frontlaser_offset`` is **not** applied again (on freiburg-101, whose
  offset is -0.04 m, applying it lowers the endpoints-on-occupied-cells figure from 85 % to 82 %).
* ``ROBOTLASER1 laser_type start_angle fov angular_res max_range accuracy remission_mode
  n r_1 .. r_n n_rem rem_1 .. rem_k laser_x laser_y laser_theta robot_x robot_y robot_theta
  tv rv forward_safety_dist side_safety_dist turn_axis timestamp host logger_timestamp``
* ``PARAM name value timestamp host logger_timestamp`` (value may contain spaces)

Other records (``NEFF``, ``RLASER``, ``TRUEPOS``, ``SYNC``, ``RAWLASER*``, ...) are skipped and counted in
:attr:`CarmenLog.skipped`; ``#`` lines are comments.

Beam geometry of ``FLASER`` (front laser, 180 deg field of view unless ``laser_front_laser_fov`` says
otherwise): the angular step is ``laser_front_laser_resolution`` degrees when that PARAM is in the log,
else ``fov / n`` for logs of 180 or 360 beams and ``fov / (n - 1)`` when the beams include both ends
(e.g. 361 beams = 0.5 deg over 180 deg); beam ``k`` points at ``-fov/2 + k * step`` radians from the
robot heading (counter-clockwise positive, beam 0 to the right).  Ranges are metres; readings at or above
``max_range`` (``robot_front_laser_max`` PARAM, default 80 m) mean no return.
"""

from __future__ import annotations

import gzip
import io
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

#: Default front-laser maximum range (m) when the log gives no ``robot_front_laser_max``; SICK LMS
#: report 81.83 or 81.91 m for "no return" in the Radish logs, so 80 m separates them from real hits.
DEFAULT_MAX_RANGE = 80.0


class CarmenFormatError(ValueError):
    """A malformed CARMEN record; the message names the file and the 1-based line number."""

    def __init__(self, message: str, source: str | None = None, line: int | None = None):
        self.source, self.line = source, line
        where = f"{source}:{line}: " if source is not None and line is not None else (f"{source}: " if source else "")
        super().__init__(f"{where}{message}")


@dataclass
class Odometry:
    """An ``ODOM`` message: pose ``(3,)`` (m, m, rad), velocities tv (m/s), rv (rad/s), accel (m/s^2)."""

    timestamp: float
    pose: np.ndarray
    tv: float
    rv: float
    accel: float
    host: str = ""
    logger_timestamp: float = math.nan
    line: int | None = None


@dataclass
class LaserScan:
    """A laser scan (``FLASER`` or ``ROBOTLASER1``).

    Attributes:
        timestamp: seconds.
        ranges: ``(n,)`` metres.
        angles: ``(n,)`` beam angles relative to the laser heading, radians, CCW positive.
        pose: ``(3,)`` pose the scan was logged at: the laser pose for FLASER (corrected in the Radish
            ``-corrected`` logs), the robot pose for ROBOTLASER1.
        odom_pose: ``(3,)`` odometry pose (FLASER) or the robot pose again (ROBOTLASER1).
        max_range: metres; ranges >= max_range mean no return.
        laser_offset: ``(3,)`` laser pose in the frame of ``pose`` (x forward, y left, theta): zero for
            FLASER, the logged laser-to-robot offset for ROBOTLASER1.
        kind: ``"FLASER"`` or ``"ROBOTLASER1"``.
        remissions: ``(k,)`` remission values (ROBOTLASER1), empty otherwise.
    """

    timestamp: float
    ranges: np.ndarray
    angles: np.ndarray
    pose: np.ndarray
    odom_pose: np.ndarray
    max_range: float
    laser_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    kind: str = "FLASER"
    remissions: np.ndarray = field(default_factory=lambda: np.zeros(0))
    host: str = ""
    logger_timestamp: float = math.nan
    line: int | None = None

    @property
    def laser_pose(self) -> np.ndarray:
        """World pose ``(3,)`` of the laser: ``pose`` composed with ``laser_offset``."""
        x, y, t = self.pose
        ox, oy, ot = self.laser_offset
        c, s = math.cos(t), math.sin(t)
        return np.array([x + c * ox - s * oy, y + s * ox + c * oy, t + ot])

    def endpoints(self, pose=None) -> np.ndarray:
        """World ``(M, 2)`` endpoints of the real hits; ``pose`` overrides the *robot* pose."""
        from semgraph.slam.scan_update import scan_endpoints

        lp = self.laser_pose if pose is None else LaserScan.laser_pose_for(pose, self.laser_offset)
        return scan_endpoints(lp, self.ranges, self.angles, self.max_range)

    @staticmethod
    def laser_pose_for(robot_pose, laser_offset) -> np.ndarray:
        x, y, t = (float(v) for v in robot_pose)
        ox, oy, ot = (float(v) for v in laser_offset)
        c, s = math.cos(t), math.sin(t)
        return np.array([x + c * ox - s * oy, y + s * ox + c * oy, t + ot])


@dataclass
class CarmenLog:
    """All supported messages of a log, in file order.

    Attributes:
        scans: :class:`LaserScan` list (FLASER and ROBOTLASER1).
        odometry: :class:`Odometry` list.
        params: PARAM name -> value string (last occurrence wins).
        skipped: record tag -> count of skipped records.
        source: file name.
    """

    scans: list[LaserScan] = field(default_factory=list)
    odometry: list[Odometry] = field(default_factory=list)
    params: dict[str, str] = field(default_factory=dict)
    skipped: Counter = field(default_factory=Counter)
    source: str | None = None

    def scan_poses(self) -> np.ndarray:
        """``(N, 3)`` robot poses of the scans."""
        return np.array([s.pose for s in self.scans]).reshape(-1, 3)

    def laser_poses(self) -> np.ndarray:
        """``(N, 3)`` laser poses of the scans."""
        return np.array([s.laser_pose for s in self.scans]).reshape(-1, 3)


def _open_text(path: Path) -> TextIO:
    with open(path, "rb") as fh:
        magic = fh.read(2)
    if magic == b"\x1f\x8b":
        return io.TextIOWrapper(gzip.open(path, "rb"), encoding="latin-1")
    return open(path, encoding="latin-1")


def _nums(tokens: list[str], source, lineno, tag) -> np.ndarray:
    try:
        return np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError as exc:
        raise CarmenFormatError(f"{tag}: non-numeric field ({exc})", source, lineno) from None


def _count(tok: str, source, lineno, tag, what) -> int:
    try:
        n = int(tok)
    except ValueError:
        raise CarmenFormatError(f"{tag}: {what} {tok!r} is not an integer", source, lineno) from None
    if n < 0:
        raise CarmenFormatError(f"{tag}: {what} {n} is negative", source, lineno)
    return n


def flaser_angles(n: int, params: dict[str, str]) -> np.ndarray:
    """Beam angles ``(n,)`` in radians of a front laser with ``n`` beams under the log's PARAMs
    (see the module docstring)."""
    fov = math.pi
    if "laser_front_laser_fov" in params:
        fov_v = float(params["laser_front_laser_fov"])
        fov = math.radians(fov_v) if fov_v > 2 * math.pi + 1e-6 else fov_v
    if "laser_front_laser_resolution" in params:
        step = math.radians(float(params["laser_front_laser_resolution"]))
    elif n > 1 and n % 2 == 1:
        step = fov / (n - 1)
    else:
        step = fov / n
    return -fov / 2 + step * np.arange(n)


class _Parser:
    def __init__(self, source: str):
        self.log = CarmenLog(source=source)
        self.source = source
        self._angle_cache: dict[int, np.ndarray] = {}

    @property
    def max_range(self) -> float:
        v = self.log.params.get("robot_front_laser_max")
        return float(v) if v is not None else DEFAULT_MAX_RANGE

    def feed(self, lineno: int, fields: list[str]) -> None:
        tag = fields[0]
        handler = getattr(self, f"_{tag.lower()}", None) if tag in ("ODOM", "FLASER", "ROBOTLASER1", "PARAM") else None
        if handler is None:
            self.log.skipped[tag] += 1
            return
        handler(lineno, fields)

    def _param(self, lineno, f):
        if len(f) < 3:
            raise CarmenFormatError(f"PARAM needs a name and a value, got {len(f) - 1} fields", self.source, lineno)
        # PARAM name value... timestamp host logger_timestamp; older logs omit the trailer.
        value = f[2:-3] if len(f) >= 6 else f[2:3]
        self.log.params[f[1]] = " ".join(value)
        self._angle_cache.clear()

    def _odom(self, lineno, f):
        if len(f) != 10:
            raise CarmenFormatError(
                f"ODOM needs 9 fields (x y theta tv rv accel timestamp host logger_timestamp), got {len(f) - 1}",
                self.source,
                lineno,
            )
        v = _nums(f[1:8], self.source, lineno, "ODOM")
        lt = _nums(f[9:10], self.source, lineno, "ODOM")[0]
        self.log.odometry.append(Odometry(v[6], v[0:3], v[3], v[4], v[5], f[8], lt, line=lineno))

    def _flaser(self, lineno, f):
        if len(f) < 2:
            raise CarmenFormatError("FLASER without a beam count", self.source, lineno)
        n = _count(f[1], self.source, lineno, "FLASER", "beam count")
        expected = 2 + n + 9
        if len(f) != expected:
            raise CarmenFormatError(
                f"FLASER with {n} beams needs {expected - 1} fields (n, ranges, x y theta, odom x y theta, "
                f"timestamp host logger_timestamp), got {len(f) - 1}",
                self.source,
                lineno,
            )
        ranges = _nums(f[2 : 2 + n], self.source, lineno, "FLASER")
        tail = _nums(f[2 + n : 2 + n + 7], self.source, lineno, "FLASER")
        lt = _nums(f[-1:], self.source, lineno, "FLASER")[0]
        if n not in self._angle_cache:
            self._angle_cache[n] = flaser_angles(n, self.log.params)
        self.log.scans.append(
            LaserScan(
                timestamp=tail[6],
                ranges=ranges,
                angles=self._angle_cache[n],
                pose=tail[0:3],
                odom_pose=tail[3:6],
                max_range=self.max_range,
                laser_offset=np.zeros(3),
                kind="FLASER",
                host=f[-2],
                logger_timestamp=lt,
                line=lineno,
            )
        )

    def _robotlaser1(self, lineno, f):
        src = self.source
        if len(f) < 9:
            raise CarmenFormatError("ROBOTLASER1 too short for its header", src, lineno)
        head = _nums(f[1:8], src, lineno, "ROBOTLASER1")
        _, start, fov, res, max_range, _acc, _rem_mode = head
        n = _count(f[8], src, lineno, "ROBOTLASER1", "beam count")
        pos = 9 + n
        if len(f) < pos + 1:
            raise CarmenFormatError(f"ROBOTLASER1 with {n} beams is truncated", src, lineno)
        ranges = _nums(f[9:pos], src, lineno, "ROBOTLASER1")
        k = _count(f[pos], src, lineno, "ROBOTLASER1", "remission count")
        expected = pos + 1 + k + 6 + 5 + 3
        if len(f) != expected:
            raise CarmenFormatError(
                f"ROBOTLASER1 with {n} beams and {k} remissions needs {expected - 1} fields, got {len(f) - 1}",
                src,
                lineno,
            )
        rem = _nums(f[pos + 1 : pos + 1 + k], src, lineno, "ROBOTLASER1")
        q = pos + 1 + k
        tail = _nums(f[q : q + 12], src, lineno, "ROBOTLASER1")
        laser_pose, robot_pose = tail[0:3], tail[3:6]
        lt = _nums(f[-1:], src, lineno, "ROBOTLASER1")[0]
        # Laser offset in the robot frame from the two world poses.
        dx, dy = laser_pose[:2] - robot_pose[:2]
        c, s = math.cos(robot_pose[2]), math.sin(robot_pose[2])
        offset = np.array([c * dx + s * dy, -s * dx + c * dy, laser_pose[2] - robot_pose[2]])
        angles = start + res * np.arange(n) if n else np.zeros(0)
        self.log.scans.append(
            LaserScan(
                timestamp=tail[11],
                ranges=ranges,
                angles=angles,
                pose=robot_pose,
                odom_pose=robot_pose.copy(),
                max_range=float(max_range),
                laser_offset=offset,
                kind="ROBOTLASER1",
                remissions=rem,
                host=f[-2],
                logger_timestamp=lt,
                line=lineno,
            )
        )


def parse_carmen_lines(lines: Iterable[str], source: str = "<string>") -> CarmenLog:
    """Parse CARMEN log lines (see the module docstring); malformed records raise :class:`CarmenFormatError`."""
    parser = _Parser(source)
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        parser.feed(lineno, line.split())
    return parser.log


def read_carmen(path: str | Path, max_scans: int | None = None, every: int = 1) -> CarmenLog:
    """Read a CARMEN log (gzip detected from the magic bytes).

    Args:
        path: the log file.
        max_scans: stop after this many scans are kept (after subsampling); ``None`` = all.
        every: keep every ``every``-th laser scan (odometry and PARAMs are all kept).
    """
    path = Path(path)
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every!r}")
    parser = _Parser(str(path))
    seen = 0
    with _open_text(path) as fh:
        for lineno, raw in enumerate(fh, start=1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            fields = line.split()
            if fields[0] in ("FLASER", "ROBOTLASER1"):
                seen += 1
                if (seen - 1) % every:
                    continue
            parser.feed(lineno, fields)
            if max_scans is not None and len(parser.log.scans) >= max_scans:
                break
    return parser.log
