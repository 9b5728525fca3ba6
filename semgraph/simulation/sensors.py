"""SIMULATION: noise models of the simulated robot's odometry, object detector and human assertions.

* :class:`OdometryNoise` -- Gaussian noise on the SE(2) increment ``(dx, dy, dtheta)`` (robot frame),
  standard deviations growing with the distance travelled and the angle turned.
* :class:`DetectionModel` -- a forward-looking pinhole camera (default 640x480, 90 degree horizontal
  field of view, 1.0 m above the floor; the laser plane is ``laser_height`` above the floor) that sees
  every world object whose box projects fully into the image, lies within ``max_range`` and is not
  occluded by a wall (a ray cast towards it).  A visible object is detected with the ontology
  detector's true-positive rate (or ``detection_probability``), its position perturbed by
  ``position_noise``; false alarms are a Poisson number per frame at random places in view.  Boxes are
  the projections of per-class boxes (``object_sizes``: width, bottom and top height in metres).
  Optionally the camera pans in a sine sweep (``pan_amplitude``, ``pan_period``); each
  :class:`~semgraph.messages.ObjectDetections` message carries the extrinsics of its frame.
* :class:`AssertionModel` -- what a person tells the robot when it enters a room for the first time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from semgraph.properties.calibration import CameraIntrinsics, LaserCameraExtrinsics, project_points
from semgraph.properties.object_detections import Detection

__all__ = ["DEFAULT_OBJECT_SIZES", "AssertionModel", "DetectionModel", "OdometryNoise", "default_intrinsics"]


@dataclass(frozen=True)
class OdometryNoise:
    """Standard deviations of the increment noise: along and across the motion ``min_trans +
    trans_per_m * d`` (metres, ``d`` the distance travelled), heading ``min_rot + rot_per_rad * |dtheta|
    + rot_per_m * d`` (radians)."""

    trans_per_m: float = 0.02
    rot_per_rad: float = 0.02
    rot_per_m: float = 0.005
    min_trans: float = 0.002
    min_rot: float = 0.001

    def __post_init__(self) -> None:
        for name in ("trans_per_m", "rot_per_rad", "rot_per_m", "min_trans", "min_rot"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"OdometryNoise.{name} must be >= 0, got {v!r}")

    def covariance(self, delta: np.ndarray) -> np.ndarray:
        """``(3, 3)`` diagonal covariance of the increment ``delta = (dx, dy, dtheta)``."""
        d = float(np.hypot(delta[0], delta[1]))
        st = self.min_trans + self.trans_per_m * d
        sr = self.min_rot + self.rot_per_rad * abs(float(delta[2])) + self.rot_per_m * d
        return np.diag([st**2, st**2, sr**2])

    def sample(self, delta: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``(noisy increment (3,), covariance (3, 3))``."""
        cov = self.covariance(delta)
        noisy = np.asarray(delta, dtype=float) + rng.normal(size=3) * np.sqrt(np.diag(cov))
        noisy[2] = (noisy[2] + np.pi) % (2 * np.pi) - np.pi
        return noisy, cov


#: Per-class object boxes ``(width, bottom height, top height)`` in metres above the floor.
DEFAULT_OBJECT_SIZES: dict[str, tuple[float, float, float]] = {
    "book": (0.25, 0.75, 1.0),
    "cereal_box": (0.2, 0.9, 1.2),
    "computer": (0.5, 0.75, 1.2),
    "robot": (0.6, 0.0, 0.9),
    "stapler": (0.15, 0.75, 0.85),
    "toilet_paper": (0.15, 0.6, 0.75),
}
_DEFAULT_SIZE = (0.3, 0.5, 0.9)


def default_intrinsics() -> CameraIntrinsics:
    """640 x 480 pinhole camera with a 90 degree horizontal field of view."""
    return CameraIntrinsics(fx=320.0, fy=320.0, cx=320.0, cy=240.0, width=640, height=480)


@dataclass
class DetectionModel:
    """Simulated object detector (see the module docstring).  Lengths in metres, angles in radians."""

    intrinsics: CameraIntrinsics = field(default_factory=default_intrinsics)
    camera_height: float = 1.0
    laser_height: float = 0.3
    max_range: float = 5.0
    detection_probability: float | None = None
    false_alarm_rate: float = 0.05
    position_noise: float = 0.05
    depth_noise: float = 0.02
    bbox_noise: float = 2.0
    confidence_true: tuple[float, float] = (8.0, 2.0)
    confidence_false: tuple[float, float] = (3.0, 3.0)
    object_sizes: Mapping[str, tuple[float, float, float]] = field(default_factory=lambda: dict(DEFAULT_OBJECT_SIZES))
    occlusion_tolerance: float = 0.15
    pan_amplitude: float = 0.0
    pan_period: int = 24

    def __post_init__(self) -> None:
        if not (0 <= self.pan_amplitude <= np.pi and int(self.pan_period) >= 1):
            raise ValueError("DetectionModel.pan_amplitude must lie in [0, pi] radians and pan_period be >= 1 frame")
        if not self.max_range > 0:
            raise ValueError(f"DetectionModel.max_range must be > 0 metres, got {self.max_range!r}")
        if self.detection_probability is not None and not 0 <= self.detection_probability <= 1:
            raise ValueError(f"DetectionModel.detection_probability must lie in [0, 1], got {self.detection_probability!r}")
        for name in ("false_alarm_rate", "position_noise", "depth_noise", "bbox_noise"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"DetectionModel.{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.camera_height > 0:
            raise ValueError("DetectionModel.camera_height must be > 0 metres")

    @property
    def extrinsics(self) -> LaserCameraExtrinsics:
        """Laser (= robot) frame in the camera frame: the laser sits ``camera_height - laser_height`` below."""
        return LaserCameraExtrinsics.from_offset(0.0, self.camera_height - self.laser_height, 0.0)

    def pan(self, frame: int) -> float:
        """Camera pan (radians, counter-clockwise from the robot's heading) at ``frame``: a sine sweep of
        ``pan_amplitude`` with a period of ``pan_period`` frames (0 when the amplitude is 0)."""
        if self.pan_amplitude == 0:
            return 0.0
        return float(self.pan_amplitude * np.sin(2.0 * np.pi * frame / int(self.pan_period)))

    def extrinsics_for(self, pan: float) -> LaserCameraExtrinsics:
        """Extrinsics of the camera panned by ``pan`` radians about the laser's z axis."""
        base = self.extrinsics
        if pan == 0:
            return base
        c, s = np.cos(-pan), np.sin(-pan)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return LaserCameraExtrinsics(base.rotation @ rz, base.translation)

    def size_of(self, object_class: str) -> tuple[float, float, float]:
        return tuple(self.object_sizes.get(object_class, _DEFAULT_SIZE))  # type: ignore[return-value]

    def render(self, rel_xy: np.ndarray, object_class: str) -> tuple[tuple[float, float, float, float], float] | None:
        """Box (pixels) and centre depth (m) of an object at robot-frame ``rel_xy`` ``(2,)``; ``None``
        when the box is not fully inside the image or the object is behind / too close to the camera."""
        w, z0, z1 = self.size_of(object_class)
        p = np.asarray(rel_xy, dtype=float)
        r = float(np.hypot(p[0], p[1]))
        if r < 1e-6:
            return None
        lat = np.array([-p[1], p[0]]) / r * (w / 2.0)
        zl0, zl1 = z0 - self.laser_height, z1 - self.laser_height
        corners = np.array([[*(p + lat), zl0], [*(p - lat), zl0], [*(p + lat), zl1], [*(p - lat), zl1]])
        ext = self.extrinsics
        pc = ext.laser_to_camera(corners)
        if np.any(pc[:, 2] < 0.1):
            return None
        uv, _front = project_points(pc, self.intrinsics)
        x0, y0 = uv.min(axis=0)
        x1, y1 = uv.max(axis=0)
        if x0 < 0 or y0 < 0 or x1 > self.intrinsics.width or y1 > self.intrinsics.height or x1 - x0 < 2 or y1 - y0 < 2:
            return None
        centre = ext.laser_to_camera(np.array([[p[0], p[1], 0.5 * (zl0 + zl1)]]))[0]
        return (float(x0), float(y0), float(x1), float(y1)), float(centre[2])

    def _jitter_box(self, bbox, rng: np.random.Generator) -> tuple[float, float, float, float]:
        if self.bbox_noise <= 0:
            return bbox
        b = np.asarray(bbox) + rng.normal(size=4) * self.bbox_noise
        W, H = self.intrinsics.width, self.intrinsics.height
        b[[0, 2]] = np.clip(b[[0, 2]], 0.0, W)
        b[[1, 3]] = np.clip(b[[1, 3]], 0.0, H)
        if b[2] - b[0] < 1 or b[3] - b[1] < 1:
            return bbox
        return tuple(float(v) for v in b)  # type: ignore[return-value]

    def observe(
        self,
        pose: np.ndarray,
        objects: Sequence,
        cast: Callable[[np.ndarray, np.ndarray], np.ndarray],
        rng: np.random.Generator,
        frame: int,
        t: float,
        detector_rate: Callable[[str], float],
        false_alarm_classes: Sequence[str],
        pan: float = 0.0,
    ) -> tuple[list[Detection], np.ndarray, list[int | None]]:
        """Detections of one frame at true ``pose`` ``(3,)``.

        ``objects``: world objects (``object_class``, ``position``, ``id``); ``cast(pose, world_angles)``
        returns the wall distance (m) along each world-frame angle from the pose; ``detector_rate(cls)``
        the per-frame detection probability of a visible object; ``pan`` the camera pan (radians, see
        :meth:`extrinsics_for`).  Returns ``(detections, depths (n,), world object id or None per
        detection)``.
        """
        x, y, th = (float(v) for v in pose)
        th = th + float(pan)  # everything below is in the (panned) camera-aligned frame
        c, s = np.cos(th), np.sin(th)
        dets: list[Detection] = []
        depths: list[float] = []
        ids: list[int | None] = []
        half_fov = 0.5 * self.intrinsics.horizontal_fov
        cand = []
        if len(objects):
            pos = np.array([o.position for o in objects], dtype=float).reshape(-1, 2)
            d = pos - [x, y]
            rel = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
            dist = np.hypot(rel[:, 0], rel[:, 1])
            bearing = np.arctan2(rel[:, 1], rel[:, 0])
            cand = np.flatnonzero((dist <= self.max_range) & (rel[:, 0] > 0.1) & (np.abs(bearing) <= half_fov + 0.2))
        if len(cand):
            walls = cast(np.asarray(pose, dtype=float), th + bearing[cand])
            for j, wall in zip(cand, walls):
                if wall < dist[j] - self.occlusion_tolerance:
                    continue  # occluded
                o = objects[j]
                if self.render(rel[j], o.object_class) is None:
                    continue  # out of the image
                if rng.random() >= detector_rate(o.object_class):
                    continue  # missed
                noisy = rel[j] + rng.normal(size=2) * self.position_noise
                out = self.render(noisy, o.object_class)
                if out is None:
                    continue
                bbox, depth = out
                conf = float(rng.beta(*self.confidence_true))
                dets.append(Detection(o.object_class, self._jitter_box(bbox, rng), conf, frame, t))
                depths.append(max(depth + rng.normal() * self.depth_noise, 0.05))
                ids.append(int(o.id))
        n_false = int(rng.poisson(self.false_alarm_rate)) if self.false_alarm_rate > 0 and len(false_alarm_classes) else 0
        for _ in range(n_false):
            cls = str(false_alarm_classes[int(rng.integers(len(false_alarm_classes)))])
            b = float(rng.uniform(-0.8 * half_fov, 0.8 * half_fov))
            wall = float(cast(np.asarray(pose, dtype=float), np.array([th + b]))[0])
            hi = min(self.max_range, wall - 0.2)
            if hi <= 0.8:
                continue
            r = float(rng.uniform(0.8, hi))
            out = self.render(np.array([r * np.cos(b), r * np.sin(b)]), cls)
            if out is None:
                continue
            bbox, depth = out
            conf = float(rng.beta(*self.confidence_false))
            dets.append(Detection(cls, self._jitter_box(bbox, rng), conf, frame, t))
            depths.append(max(depth + rng.normal() * self.depth_noise, 0.05))
            ids.append(None)
        return dets, np.array(depths, dtype=float), ids


@dataclass(frozen=True)
class AssertionModel:
    """Human assertions, drawn when the robot enters a room (with an ontology category) for the first time.

    * ``category_probability``: probability of "this is a <category>"; with ``error_rate`` the stated
      category is a uniformly drawn wrong one.
    * ``object_probability``: probability of "there are <n> <objects> here" about one uniformly drawn
      object class of the ontology (the true count in the room).
    * ``property_probability``: probability of "this room is <value>" for the ``shape`` or ``size``
      property (the value of the room outline by :func:`semgraph.ontology.learning.shape_of` /
      ``size_of``), when the ontology has that property.
    """

    category_probability: float = 0.0
    error_rate: float = 0.0
    object_probability: float = 0.0
    property_probability: float = 0.0

    def __post_init__(self) -> None:
        for name in ("category_probability", "error_rate", "object_probability", "property_probability"):
            v = getattr(self, name)
            if not 0 <= v <= 1:
                raise ValueError(f"AssertionModel.{name} must lie in [0, 1], got {v!r}")

    @property
    def active(self) -> bool:
        return self.category_probability > 0 or self.object_probability > 0 or self.property_probability > 0
