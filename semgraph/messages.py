"""The pipeline's input contract: timestamped messages consumed by :class:`semgraph.mapper.SemanticMapper`.

Produced by the simulated robot (:mod:`semgraph.simulation.robot`) and by the real-log readers
(:mod:`semgraph.robot_logs`: CARMEN logs, ROS 1 / ROS 2 bags) alike.

Frames and units
----------------
* **Map frame**: the world's metric frame (metres, x right, y up, angles counter-clockwise from +x in
  radians).  For a COLD floor it is the frame of ``map.yaml`` / ``labels.json``; for a floor plan it is
  the plan's frame with the y axis flipped (see :mod:`semgraph.simulation.world`).
* **Robot frame**: x forward, y to the left, origin at the robot's centre; the laser is mounted at the
  robot origin (laser frame = robot frame) and the camera looks forward (+x).
* Poses are ``(x, y, theta)`` (metres, metres, radians), theta wrapped to ``[-pi, pi)``.
* Times ``t`` are seconds since the start of the run (monotonically non-decreasing in a stream).

Messages are frozen dataclasses validated on construction (a bad field raises
:class:`MessageError` naming the message type and field).  A stream is ordered by time; messages
with the same time come in the order Odometry, LaserScan, AppearanceObservation, ObjectDetections,
HumanAssertion, GroundTruth.  :class:`GroundTruth` is an evaluation side channel: a mapper must not
read it.
"""

from __future__ import annotations

import builtins
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - imported lazily (semgraph.properties pulls in scikit-learn)
    from semgraph.properties.calibration import CameraIntrinsics, LaserCameraExtrinsics
    from semgraph.properties.object_detections import Detection

__all__ = [
    "ASSERTION_KINDS",
    "MESSAGE_ORDER",
    "AppearanceObservation",
    "GroundTruth",
    "HumanAssertion",
    "LaserScan",
    "Message",
    "MessageError",
    "ObjectDetections",
    "Odometry",
]


class MessageError(ValueError):
    """A message field is malformed (the text names the message type and the field)."""


def _fail(msg: Message, field_name: str, what: str) -> None:
    raise MessageError(f"{type(msg).__name__}.{field_name}: {what}")


def _check_time(msg: Message) -> None:
    t = msg.t
    if not isinstance(t, (int, float, np.floating, np.integer)) or not np.isfinite(t):
        _fail(msg, "t", f"must be a finite number of seconds, got {t!r}")
    object.__setattr__(msg, "t", float(t))


def _pose(msg: Message, name: str, value: Any, optional: bool = False) -> np.ndarray | None:
    if value is None:
        if optional:
            return None
        _fail(msg, name, "is required")
    p = np.asarray(value, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        _fail(msg, name, f"must be a finite (x, y, theta) pose, got {value!r}")
    p = p.copy()
    p[2] = (p[2] + np.pi) % (2 * np.pi) - np.pi
    p.setflags(write=False)
    return p


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Message:
    """Base class: ``t`` is the time in seconds since the start of the run."""

    t: float
    kind: ClassVar[str] = "message"

    def __post_init__(self) -> None:
        _check_time(self)


@dataclass(frozen=True)
class Odometry(Message):
    """Relative motion since the previous :class:`Odometry` message (or the start of the run).

    ``dx, dy`` metres and ``dtheta`` radians are expressed in the robot frame at the *previous* time:
    ``pose_now = pose_before (+) (dx, dy, dtheta)`` (SE(2) composition).  ``covariance`` is the
    ``(3, 3)`` covariance of ``(dx, dy, dtheta)`` (m², m², rad²), symmetric positive semi-definite.
    """

    dx: float = 0.0
    dy: float = 0.0
    dtheta: float = 0.0
    covariance: np.ndarray = field(default_factory=lambda: np.diag([1e-4, 1e-4, 1e-4]))
    kind: ClassVar[str] = "odometry"

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("dx", "dy", "dtheta"):
            v = getattr(self, name)
            if not np.isfinite(v):
                _fail(self, name, f"must be finite, got {v!r}")
            object.__setattr__(self, name, float(v))
        c = np.asarray(self.covariance, dtype=float)
        if c.shape != (3, 3) or not np.all(np.isfinite(c)):
            _fail(self, "covariance", f"must be a finite 3x3 matrix, got shape {c.shape}")
        if not np.allclose(c, c.T, atol=1e-12) or np.min(np.linalg.eigvalsh(c)) < -1e-12:
            _fail(self, "covariance", "must be symmetric positive semi-definite")
        object.__setattr__(self, "covariance", _frozen(c))

    @property
    def delta(self) -> np.ndarray:
        """``(3,)`` array ``(dx, dy, dtheta)``."""
        return np.array([self.dx, self.dy, self.dtheta])


@dataclass(frozen=True)
class LaserScan(Message):
    """A 2-D laser scan taken at time ``t``.

    ``ranges`` ``(n,)`` metres; a beam without a return reports ``max_range``.  ``angles`` ``(n,)``
    radians relative to the robot heading (robot frame, counter-clockwise).  ``pose_hint``: the
    robot's own odometry (dead-reckoned) pose estimate in the map frame at ``t``, or ``None`` -- never
    the ground truth.
    """

    ranges: np.ndarray = field(default_factory=lambda: np.zeros(0))
    angles: np.ndarray = field(default_factory=lambda: np.zeros(0))
    max_range: float = 10.0
    min_range: float = 0.0
    pose_hint: np.ndarray | None = None
    kind: ClassVar[str] = "laser_scan"

    def __post_init__(self) -> None:
        super().__post_init__()
        r = np.asarray(self.ranges, dtype=float)
        a = np.asarray(self.angles, dtype=float)
        if r.ndim != 1 or r.size == 0:
            _fail(self, "ranges", f"must be a non-empty 1-D array, got shape {r.shape}")
        if a.shape != r.shape:
            _fail(self, "angles", f"must have the shape of ranges {r.shape}, got {a.shape}")
        if not (np.isfinite(self.max_range) and self.max_range > 0):
            _fail(self, "max_range", f"must be a positive number of metres, got {self.max_range!r}")
        if not np.all(np.isfinite(a)):
            _fail(self, "angles", "contain NaN or inf")
        if np.any(np.isnan(r)) or np.any(r < 0) or np.any(r > self.max_range + 1e-9):
            _fail(self, "ranges", f"must lie in [0, max_range={self.max_range}] metres")
        object.__setattr__(self, "ranges", _frozen(r))
        object.__setattr__(self, "angles", _frozen(a))
        object.__setattr__(self, "max_range", float(self.max_range))
        object.__setattr__(self, "pose_hint", _pose(self, "pose_hint", self.pose_hint, optional=True))

    @property
    def n_beams(self) -> int:
        return int(self.ranges.size)

    @property
    def no_return(self) -> np.ndarray:
        """Bool ``(n,)``: beams that hit nothing within ``max_range``."""
        return self.ranges >= self.max_range

    def points(self) -> np.ndarray:
        """``(m, 2)`` robot-frame end points of the beams with a return (metres)."""
        ok = ~self.no_return
        return np.stack([self.ranges[ok] * np.cos(self.angles[ok]), self.ranges[ok] * np.sin(self.angles[ok])], axis=1)


@dataclass(frozen=True)
class AppearanceObservation(Message):
    """Output of an appearance classifier for the current view: ``probabilities`` ``(K,)`` summing to 1
    over ``classes`` (the values of the ontology's ``appearance`` property, in that order)."""

    probabilities: np.ndarray = field(default_factory=lambda: np.zeros(0))
    classes: tuple[str, ...] = ()
    kind: ClassVar[str] = "appearance"

    def __post_init__(self) -> None:
        super().__post_init__()
        p = np.asarray(self.probabilities, dtype=float)
        classes = tuple(str(c) for c in self.classes)
        if p.ndim != 1 or p.size < 2:
            _fail(self, "probabilities", f"must be a 1-D array over >= 2 classes, got shape {p.shape}")
        if len(classes) != p.size or len(set(classes)) != len(classes):
            _fail(self, "classes", f"must be {p.size} distinct names, got {classes!r}")
        if not np.all(np.isfinite(p)) or np.any(p < 0) or abs(p.sum() - 1.0) > 1e-6:
            _fail(self, "probabilities", f"must be non-negative and sum to 1, got sum {p.sum():.6g}")
        object.__setattr__(self, "probabilities", _frozen(p))
        object.__setattr__(self, "classes", classes)

    @property
    def predicted(self) -> str:
        """The arg-max class name."""
        return self.classes[int(np.argmax(self.probabilities))]

    def as_dict(self) -> dict[str, float]:
        return {c: float(v) for c, v in zip(self.classes, self.probabilities)}


@dataclass(frozen=True)
class ObjectDetections(Message):
    """Object detections of one camera frame.

    ``detections``: image boxes (:class:`~semgraph.properties.object_detections.Detection`, pixels).
    ``depths`` ``(n,)``: depth of each box centre along the optical axis (metres, as from a depth
    camera), usable with :func:`~semgraph.properties.object_detections.locate_with_depth`.
    ``intrinsics`` / ``extrinsics``: the camera model (laser pose in the camera frame; laser frame =
    robot frame) of this frame.  ``frame``: image index (the ``frame`` of every detection).
    ``pose_hint``: odometry pose estimate (map frame) or ``None``.  ``camera_pan``: the camera's
    heading relative to the robot's (radians; the camera's planar pose in the robot frame is
    ``(0, 0, camera_pan)``, already folded into ``extrinsics``).  An empty list is a frame in which
    the detector ran and found nothing (negative evidence).
    """

    detections: tuple[Detection, ...] = ()
    depths: np.ndarray = field(default_factory=lambda: np.zeros(0))
    intrinsics: CameraIntrinsics | None = None
    extrinsics: LaserCameraExtrinsics | None = None
    frame: int = 0
    pose_hint: np.ndarray | None = None
    camera_pan: float = 0.0
    kind: ClassVar[str] = "object_detections"

    def __post_init__(self) -> None:
        super().__post_init__()
        from semgraph.properties.object_detections import Detection

        dets = tuple(self.detections)
        for i, d in enumerate(dets):
            if not isinstance(d, Detection):
                _fail(self, f"detections[{i}]", f"must be a Detection, got {type(d).__name__}")
        dep = np.asarray(self.depths, dtype=float).reshape(-1)
        if dep.size != len(dets):
            _fail(self, "depths", f"must hold one depth per detection ({len(dets)}), got {dep.size}")
        if not np.all(np.isfinite(dep)) or np.any(dep <= 0):
            _fail(self, "depths", "must be positive finite metres")
        if self.intrinsics is not None:
            for d in dets:
                d.check_inside(self.intrinsics)
        if not np.isfinite(self.camera_pan):
            _fail(self, "camera_pan", f"must be finite radians, got {self.camera_pan!r}")
        object.__setattr__(self, "camera_pan", float(self.camera_pan))
        object.__setattr__(self, "detections", dets)
        object.__setattr__(self, "depths", _frozen(dep))
        object.__setattr__(self, "pose_hint", _pose(self, "pose_hint", self.pose_hint, optional=True))

    def __len__(self) -> int:
        return len(self.detections)


#: Kinds of :class:`HumanAssertion`.
ASSERTION_KINDS = ("category", "property", "object")


@dataclass(frozen=True)
class HumanAssertion(Message):
    """Something a person tells the robot about the room it is in (at time ``t``).

    ``kind``: ``"category"`` (``value`` = room category name, e.g. ``"kitchen"``), ``"property"``
    (``property`` = property name, ``value`` = its value, e.g. ``("size", "large")``) or ``"object"``
    (``object_class`` and ``count`` >= 0, "there are 2 computers here").  ``text``: the utterance.
    ``position``: the robot's own (odometry) position estimate ``(x, y)`` in the map frame when it was
    told -- the assertion refers to the room containing that place -- or ``None``.
    """

    assertion_kind: str = "category"
    value: str | None = None
    property: str | None = None
    object_class: str | None = None
    count: int | None = None
    text: str = ""
    position: np.ndarray | None = None
    kind: ClassVar[str] = "human_assertion"

    def __post_init__(self) -> None:
        super().__post_init__()
        k = self.assertion_kind
        if k not in ASSERTION_KINDS:
            _fail(self, "assertion_kind", f"must be one of {ASSERTION_KINDS}, got {k!r}")
        if k in ("category", "property") and not (isinstance(self.value, str) and self.value):
            _fail(self, "value", f"a {k} assertion needs a non-empty value, got {self.value!r}")
        if k == "property" and not (isinstance(self.property, str) and self.property):
            _fail(self, "property", "a property assertion needs the property name")
        if k == "object":
            if not (isinstance(self.object_class, str) and self.object_class):
                _fail(self, "object_class", "an object assertion needs the object class")
            if not isinstance(self.count, (int, np.integer)) or self.count < 0:
                _fail(self, "count", f"must be an integer >= 0, got {self.count!r}")
            object.__setattr__(self, "count", int(self.count))
        if self.position is not None:
            p = np.asarray(self.position, dtype=float).reshape(-1)
            if p.shape != (2,) or not np.all(np.isfinite(p)):
                _fail(self, "position", f"must be a finite (x, y), got {self.position!r}")
            object.__setattr__(self, "position", _frozen(p))

    @builtins.property
    def structured(self) -> tuple:
        """``("category", value)``, ``(property, value)`` or ``(object_class, count)``."""
        if self.assertion_kind == "category":
            return ("category", self.value)
        if self.assertion_kind == "property":
            return (self.property, self.value)
        return (self.object_class, self.count)


@dataclass(frozen=True)
class GroundTruth(Message):
    """EVALUATION ONLY: the true state at ``t``.

    ``pose`` ``(3,)`` map frame; ``room_id`` the room containing the robot (``None`` outside every
    room polygon); ``room_code`` the data set's label of that room (COLD code such as ``"CR"`` / floor
    plan label such as ``"OFFICE"``); ``room_category`` the ontology category (``None`` when the label
    maps to none, e.g. COLD doorways ``DW``); ``room_appearance`` the room's sampled appearance value;
    ``step`` the step index.  ``detected_object_ids``: per detection of the
    :class:`ObjectDetections` message at the same ``t``, the id of the world object behind it, or
    ``None`` for a false alarm (empty when no detections were emitted).
    """

    pose: np.ndarray = field(default_factory=lambda: np.zeros(3))
    room_id: str | None = None
    room_code: str | None = None
    room_category: str | None = None
    room_appearance: str | None = None
    step: int = 0
    detected_object_ids: tuple[int | None, ...] = ()
    kind: ClassVar[str] = "ground_truth"

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "pose", _pose(self, "pose", self.pose))
        object.__setattr__(self, "detected_object_ids", tuple(self.detected_object_ids))


#: Order of message types that share a time stamp.
MESSAGE_ORDER: tuple[type, ...] = (Odometry, LaserScan, AppearanceObservation, ObjectDetections, HumanAssertion, GroundTruth)


def check_stream_order(messages: Sequence[Message]) -> None:
    """Raise :class:`MessageError` if ``messages`` are not ordered by time (and type within a time)."""
    rank = {cls: i for i, cls in enumerate(MESSAGE_ORDER)}
    prev = None
    for i, m in enumerate(messages):
        key = (m.t, rank.get(type(m), len(rank)))
        if prev is not None and key < prev:
            raise MessageError(f"message {i} ({type(m).__name__} at t={m.t}) comes before the previous one")
        prev = key
