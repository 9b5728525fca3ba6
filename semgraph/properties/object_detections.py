"""Object detections in images and their projection to the map frame.

Conventions
-----------
* A bounding box is ``(x_min, y_min, x_max, y_max)`` in pixels (u to the right, v down), with
  ``0 <= x_min < x_max <= width`` and ``0 <= y_min < y_max <= height``; its centre is the object's
  image position (as in the camera-and-laser paper).
* Poses are planar ``(x, y, yaw)``: the robot pose in the map frame, and the laser mount (laser pose
  in the robot frame).  Map positions are ``(x, y)`` in metres.
* The camera--laser geometry (intrinsics, laser pose in the camera frame) lives in
  :mod:`semgraph.properties.calibration`.

Two ways to place a detection in the map:

* :func:`locate_with_laser` -- project every beam of the laser scan into the image with the
  camera--laser model and take the median-range beam among those under the central part of the box
  (the range/bearing of the object; see :func:`laser_beam_for_bbox`);
* :func:`locate_with_depth` -- back-project the box centre with a depth value (e.g. the median depth
  of the box in a depth image, metres along the optical axis), or use a camera-frame centroid.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from semgraph.properties.calibration import (
    CameraIntrinsics,
    LaserCameraExtrinsics,
    backproject_pixel,
    project_points,
    scan_to_points,
)


class DetectionError(ValueError):
    """A detection is malformed or lies outside the image."""



def bbox_centre(bbox) -> np.ndarray:
    """Centre ``(u, v)`` of an image box ``(x0, y0, x1, y1)`` (pixels)."""
    x0, y0, x1, y1 = bbox
    return np.array([(x0 + x1) / 2.0, (y0 + y1) / 2.0])


def bbox_area(bbox) -> float:
    """Area of an image box ``(x0, y0, x1, y1)`` in pixels^2."""
    x0, y0, x1, y1 = bbox
    return (x1 - x0) * (y1 - y0)

@dataclass(frozen=True)
class Detection:
    """One object detection.

    Attributes:
        object_class: class label (e.g. ``"chair"``).
        bbox: ``(x_min, y_min, x_max, y_max)`` pixels.
        confidence: detector score in [0, 1].
        frame: index of the image in the sequence (consecutive integers for consecutive images).
        time: timestamp in seconds (informational).
    """

    object_class: str
    bbox: tuple[float, float, float, float]
    confidence: float
    frame: int
    time: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.object_class, str) or not self.object_class:
            raise DetectionError(f"object_class must be a non-empty string, got {self.object_class!r}")
        try:
            bb = tuple(float(v) for v in self.bbox)
        except TypeError as exc:
            raise DetectionError(f"bbox must be 4 numbers (x_min, y_min, x_max, y_max), got {self.bbox!r}") from exc
        if len(bb) != 4 or not all(np.isfinite(bb)):
            raise DetectionError(f"bbox must be 4 finite numbers (x_min, y_min, x_max, y_max), got {self.bbox!r}")
        if not (bb[0] < bb[2] and bb[1] < bb[3]):
            raise DetectionError(f"bbox {bb} is empty or inverted: need x_min < x_max and y_min < y_max")
        if not (np.isfinite(self.confidence) and 0.0 <= self.confidence <= 1.0):
            raise DetectionError(f"confidence must lie in [0, 1], got {self.confidence!r}")
        object.__setattr__(self, "bbox", bb)

    @property
    def centre(self) -> np.ndarray:
        """Box centre ``(u, v)`` in pixels."""
        return bbox_centre(self.bbox)

    @property
    def area(self) -> float:
        """Box area in pixels^2."""
        return bbox_area(self.bbox)

    def check_inside(self, intrinsics: CameraIntrinsics) -> None:
        """Raise :class:`DetectionError` if the box is not inside the ``width x height`` image."""
        x0, y0, x1, y1 = self.bbox
        if x0 < 0 or y0 < 0 or x1 > intrinsics.width or y1 > intrinsics.height:
            raise DetectionError(
                f"detection {self.object_class!r} in frame {self.frame}: bbox {self.bbox} lies outside the "
                f"{intrinsics.width}x{intrinsics.height} image"
            )


def filter_detections(
    detections: Iterable[Detection],
    threshold: float,
    intrinsics: CameraIntrinsics | None = None,
    strict: bool = True,
) -> list[Detection]:
    """Keep detections with ``confidence >= threshold`` (the detector's sigma_p).

    With ``intrinsics`` given, boxes outside the image raise :class:`DetectionError` when ``strict``
    and are dropped otherwise.
    """
    if not 0.0 <= threshold <= 1.0:
        raise ValueError(f"confidence threshold must lie in [0, 1], got {threshold!r}")
    out = []
    for d in detections:
        if not isinstance(d, Detection):
            raise DetectionError(f"expected a Detection, got {type(d).__name__}")
        if intrinsics is not None:
            try:
                d.check_inside(intrinsics)
            except DetectionError:
                if strict:
                    raise
                continue
        if d.confidence >= threshold:
            out.append(d)
    return out


# --------------------------------------------------------------------------------- planar poses
def compose_pose(a: Sequence[float], b: Sequence[float]) -> np.ndarray:
    """SE(2) composition ``a (+) b`` of ``(x, y, yaw)`` poses."""
    ax, ay, at = map(float, a)
    bx, by, bt = map(float, b)
    c, s = np.cos(at), np.sin(at)
    return np.array([ax + c * bx - s * by, ay + s * bx + c * by, np.arctan2(np.sin(at + bt), np.cos(at + bt))])


def transform_points(pose: Sequence[float], points: np.ndarray) -> np.ndarray:
    """Points ``(N, 2)`` in the frame of ``pose`` -> parent frame ``(N, 2)``."""
    x, y, t = map(float, pose)
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))[:, :2]
    c, s = np.cos(t), np.sin(t)
    return p @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def _check_pose(pose, name: str) -> np.ndarray:
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be a finite (x, y, yaw) pose, got {pose!r}")
    return p


# --------------------------------------------------------------------------------- localisation
@dataclass(frozen=True)
class LocatedDetection:
    """A detection placed in the map frame.

    Attributes:
        detection: the image detection.
        position: map ``(x, y)`` in metres.
        range, bearing: of the object in the laser frame (metres, radians), NaN when unknown.
    """

    detection: Detection
    position: np.ndarray
    range: float = float("nan")
    bearing: float = float("nan")


def laser_beam_for_bbox(
    bbox: Sequence[float],
    ranges: np.ndarray,
    angles: np.ndarray,
    intrinsics: CameraIntrinsics,
    extrinsics: LaserCameraExtrinsics,
    max_range: float = np.inf,
    central_fraction: float = 0.5,
) -> int | None:
    """Index of the laser beam that best represents the box.

    Candidates are beams with a finite range (< ``max_range``) in front of the camera whose projection
    falls in the central ``central_fraction`` of the box's column span; the beam with the median range
    among them is returned (robust to beams that pass the object's edge and hit the wall behind).
    When no beam falls in the central band, the beam inside the box closest to its centre column is
    used (``central_fraction=0`` always does that).  ``None`` when no beam falls in the box.
    """
    if not 0.0 <= central_fraction <= 1.0:
        raise ValueError(f"central_fraction must lie in [0, 1], got {central_fraction!r}")
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    a = np.asarray(angles, dtype=np.float64).reshape(-1)
    if r.shape != a.shape:
        raise ValueError(f"ranges and angles must have the same length, got {r.shape} and {a.shape}")
    valid = np.isfinite(r) & (r > 0) & (r < max_range)
    if not valid.any():
        return None
    idx = np.flatnonzero(valid)
    uv, front = project_points(extrinsics.laser_to_camera(scan_to_points(r[idx], a[idx])), intrinsics)
    x0, _, x1, _ = bbox
    inside = front & (uv[:, 0] >= x0) & (uv[:, 0] <= x1)
    if not inside.any():
        return None
    uc = 0.5 * (x0 + x1)
    half = 0.5 * central_fraction * (x1 - x0)
    band = inside & (np.abs(uv[:, 0] - uc) <= half)
    if band.sum() >= 1 and central_fraction > 0:
        cand = idx[band]
        order = np.argsort(r[cand], kind="stable")
        return int(cand[order[(len(order) - 1) // 2]])
    k = np.argmin(np.where(inside, np.abs(uv[:, 0] - uc), np.inf))
    return int(idx[k])


def locate_with_laser(
    detection: Detection,
    ranges: np.ndarray,
    angles: np.ndarray,
    robot_pose: Sequence[float],
    intrinsics: CameraIntrinsics,
    extrinsics: LaserCameraExtrinsics,
    laser_mount: Sequence[float] = (0.0, 0.0, 0.0),
    max_range: float = np.inf,
    central_fraction: float = 0.5,
) -> LocatedDetection | None:
    """Map position of ``detection`` from the laser beam under its box (see :func:`laser_beam_for_bbox`).

    Raises :class:`DetectionError` if the box is outside the image; returns ``None`` if no beam hits it.
    """
    detection.check_inside(intrinsics)
    pose = _check_pose(robot_pose, "robot_pose")
    mount = _check_pose(laser_mount, "laser_mount")
    k = laser_beam_for_bbox(detection.bbox, ranges, angles, intrinsics, extrinsics, max_range, central_fraction)
    if k is None:
        return None
    r, b = float(np.asarray(ranges)[k]), float(np.asarray(angles)[k])
    p_laser = np.array([[r * np.cos(b), r * np.sin(b)]])
    pos = transform_points(compose_pose(pose, mount), p_laser)[0]
    return LocatedDetection(detection, pos, r, b)


def locate_with_depth(
    detection: Detection,
    depth: float | None,
    robot_pose: Sequence[float],
    intrinsics: CameraIntrinsics,
    extrinsics: LaserCameraExtrinsics,
    laser_mount: Sequence[float] = (0.0, 0.0, 0.0),
    centroid_camera: np.ndarray | None = None,
) -> LocatedDetection:
    """Map position from a depth centroid: either ``centroid_camera (3,)`` (camera frame, metres) or the
    box centre back-projected at ``depth`` (metres along the optical axis).  The camera-frame point is
    taken to the laser frame with ``extrinsics``, dropped onto the scan plane, then to the map."""
    detection.check_inside(intrinsics)
    pose = _check_pose(robot_pose, "robot_pose")
    mount = _check_pose(laser_mount, "laser_mount")
    if centroid_camera is not None:
        pc = np.asarray(centroid_camera, dtype=np.float64).reshape(-1)
        if pc.shape != (3,) or not np.all(np.isfinite(pc)) or pc[2] <= 0:
            raise ValueError(f"centroid_camera must be a finite (3,) point in front of the camera, got {centroid_camera!r}")
    else:
        if depth is None:
            raise ValueError("give either depth or centroid_camera")
        u, v = detection.centre
        pc = backproject_pixel(u, v, float(depth), intrinsics)
    pl = extrinsics.camera_to_laser(pc[None])[0]
    r, b = float(np.hypot(pl[0], pl[1])), float(np.arctan2(pl[1], pl[0]))
    pos = transform_points(compose_pose(pose, mount), pl[None, :2])[0]
    return LocatedDetection(detection, pos, r, b)
