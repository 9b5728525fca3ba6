"""Temporal (image-space) and spatial (map-space) association of object detections.

Temporal association (camera-and-laser paper, Sec. 3.1.2)
---------------------------------------------------------
A detection in frame ``f`` continues a *track* (a candidate seen earlier) when all of:

1. the box centre moved little: ``|c_f - c_track|^2 / (W * H) < th_bbc``.  The paper states Th_bbc as
   "a pixel ratio to the total pixels of the image"; we read it as the squared centre displacement
   (pixels^2) over the image's pixel count, which for the paper's 1024x768 images and Th_bbc = 0.008
   allows about 79 px of motion (a literal ``displacement < 0.008 * W * H`` would allow 6,000 px);
2. the area similarity ``min(A, A') / max(A, A') > th_as``;
3. the track was seen in at least one of the last ``memory`` (= 3) frames, not counting frame ``f``.

Each track is matched at most once per frame (an assignment solved with
``scipy.optimize.linear_sum_assignment`` on the centre displacement).  A detection of a different
class may continue a track only when no track of its own class qualifies (detectors flip labels
as the robot approaches an object) -- this is the paper's rule, and can be switched off.

Spatial association (navigation paper, Sec. II-B)
-------------------------------------------------
New map observations of one class are matched to stored instances of that class by the Hungarian
algorithm on Euclidean distance; a match is accepted when the distance is below the per-class
threshold ``alpha`` (e.g. 0.5 m chair / sofa, 1 m bed), otherwise the observation starts a new
instance.  Each instance holds a static Kalman filter (``A = H = I``, process covariance ``Q``,
measurement covariance ``R``) fusing its positions.  Instance ids count up per class from 0 in
order of discovery.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from semgraph.properties.object_detections import Detection, bbox_area, bbox_centre

#: Per-class spatial association thresholds (metres) from the navigation paper.
DEFAULT_ALPHA = {"chair": 0.5, "sofa": 0.5, "bed": 1.0}

_BIG = 1e9


# ============================================================================ temporal association
@dataclass
class Track:
    """A temporally associated sequence of detections (image space).

    Attributes:
        track_id: running id (unique within a :class:`TemporalAssociator`).
        bbox: last box; ``last_frame``: frame of the last detection.
        class_votes: how often each class label was detected on this track.
        instance: key ``(class, id)`` of the map instance the track is bound to, if any.
    """

    track_id: int
    bbox: tuple[float, float, float, float]
    last_frame: int
    class_votes: Counter = field(default_factory=Counter)
    instance: tuple[str, int] | None = None
    n_detections: int = 0

    @property
    def object_class(self) -> str:
        """Majority class of the track's detections."""
        return self.class_votes.most_common(1)[0][0]

    @property
    def centre(self) -> np.ndarray:
        return bbox_centre(self.bbox)

    @property
    def area(self) -> float:
        return bbox_area(self.bbox)


@dataclass
class TemporalAssociator:
    """Associates detections across consecutive frames (see the module docstring).

    Args:
        image_size: ``(width, height)`` in pixels.
        th_bbc: threshold on squared centre displacement over ``width * height`` (paper: 0.008).
        th_as: area-similarity threshold in (0, 1] (paper: 0.8).
        memory: a track can be continued if seen in one of the last ``memory`` frames (paper: 3).
        allow_class_change: let a detection continue a track of another class when no track of its
            own class qualifies.
    """

    image_size: tuple[int, int]
    th_bbc: float = 0.008
    th_as: float = 0.8
    memory: int = 3
    allow_class_change: bool = True
    tracks: dict[int, Track] = field(default_factory=dict)
    _next_id: int = 0
    _last_frame: int | None = None

    def __post_init__(self) -> None:
        w, h = self.image_size
        if w <= 0 or h <= 0:
            raise ValueError(f"image_size must be positive (width, height), got {self.image_size!r}")
        if not 0 < self.th_bbc:
            raise ValueError(f"th_bbc must be > 0, got {self.th_bbc!r}")
        if not 0 < self.th_as <= 1:
            raise ValueError(f"th_as must lie in (0, 1], got {self.th_as!r}")
        if self.memory < 1:
            raise ValueError(f"memory must be >= 1 frame, got {self.memory!r}")

    def _criteria(self, dets: Sequence[Detection], cands: Sequence[Track]) -> tuple[np.ndarray, np.ndarray]:
        """``(ok, cost)`` matrices ``(n_det, n_cand)``: criteria 1 & 2 satisfied, and the cost."""
        w, h = self.image_size
        dc = np.array([d.centre for d in dets])
        tc = np.array([t.centre for t in cands])
        disp2 = np.sum((dc[:, None, :] - tc[None, :, :]) ** 2, axis=2)
        da = np.array([d.area for d in dets])[:, None]
        ta = np.array([t.area for t in cands])[None, :]
        sim = np.minimum(da, ta) / np.maximum(da, ta)
        ok = (disp2 / (w * h) < self.th_bbc) & (sim > self.th_as)
        return ok, np.sqrt(disp2)

    def update(self, detections: Sequence[Detection]) -> list[Track]:
        """Associate the detections of one frame; returns the track of each detection (same order).

        All detections must carry the same ``frame`` and frames must not go backwards.
        """
        dets = list(detections)
        if not dets:
            return []
        frames = {d.frame for d in dets}
        if len(frames) != 1:
            raise ValueError(f"detections of one update must share a frame index, got frames {sorted(frames)}")
        f = frames.pop()
        if self._last_frame is not None and f < self._last_frame:
            raise ValueError(f"frame {f} is older than the last processed frame {self._last_frame}")
        self._last_frame = f
        cands = [t for t in self.tracks.values() if f - self.memory <= t.last_frame < f]
        assigned: list[Track | None] = [None] * len(dets)
        if cands:
            ok, cost = self._criteria(dets, cands)
            same = np.array([[d.object_class in t.class_votes for t in cands] for d in dets])
            allowed = ok & (same | self.allow_class_change)
            # same-class pairs are always preferred over class changes
            c = np.where(allowed, cost + np.where(same, 0.0, 1e6), _BIG)
            if self.allow_class_change:
                # a class change is only allowed when the detection has no same-class option at all
                has_same = (ok & same).any(axis=1, keepdims=True)
                c = np.where(has_same & ~same, _BIG, c)
            rows, cols = _assign(c)
            for i, j in zip(rows, cols):
                assigned[i] = cands[j]
        out = []
        for d, t in zip(dets, assigned):
            if t is None:
                t = Track(self._next_id, d.bbox, f)
                self.tracks[t.track_id] = t
                self._next_id += 1
            t.bbox, t.last_frame = d.bbox, f
            t.class_votes[d.object_class] += 1
            t.n_detections += 1
            out.append(t)
        # forget tracks that can never be continued again
        for tid in [k for k, t in self.tracks.items() if t.last_frame < f - self.memory]:
            del self.tracks[tid]
        return out


def _assign(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hungarian assignment keeping only pairs with a finite (< _BIG) cost."""
    from scipy.optimize import linear_sum_assignment

    if cost.size == 0:
        return np.zeros(0, int), np.zeros(0, int)
    rows, cols = linear_sum_assignment(cost)
    keep = cost[rows, cols] < _BIG
    return rows[keep], cols[keep]


# ============================================================================ spatial association
@dataclass
class KalmanPosition:
    """Static-model Kalman filter of a position (``A = H = I``).

    Attributes:
        mean: ``(d,)`` position estimate in metres; ``cov``: ``(d, d)`` covariance in m^2.
        Q, R: process and measurement covariances ``(d, d)``.
    """

    mean: np.ndarray
    cov: np.ndarray
    Q: np.ndarray
    R: np.ndarray

    @classmethod
    def start(cls, z: np.ndarray, Q: np.ndarray, R: np.ndarray) -> KalmanPosition:
        z = np.asarray(z, dtype=np.float64).reshape(-1)
        return cls(z.copy(), np.array(R, dtype=np.float64, copy=True), np.asarray(Q, float), np.asarray(R, float))

    def update(self, z: np.ndarray) -> None:
        """Predict (``P += Q``) then correct with measurement ``z (d,)``."""
        z = np.asarray(z, dtype=np.float64).reshape(-1)
        P = self.cov + self.Q
        S = P + self.R
        K = np.linalg.solve(S.T, P.T).T  # P S^-1
        self.mean = self.mean + K @ (z - self.mean)
        self.cov = (np.eye(len(z)) - K) @ P


def _as_cov(value, dim: int, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = float(a) * np.eye(dim)
    elif a.ndim == 1:
        a = np.diag(a)
    if a.shape != (dim, dim) or not np.all(np.isfinite(a)) or not np.allclose(a, a.T):
        raise ValueError(f"{name} must be a scalar, a length-{dim} diagonal or a symmetric {dim}x{dim} matrix")
    if np.any(np.linalg.eigvalsh(a) < 0):
        raise ValueError(f"{name} must be positive semi-definite")
    return a


@dataclass
class ObjectInstance:
    """An object instance in the map.

    Attributes:
        object_class: class label; ``instance_id``: per-class discovery index (0, 1, ...).
        filter: the Kalman filter of its position; ``n_observations``: fused observations;
        ``n_absorbed``: detections attributed to it by temporal association but not fused
        (implausible position, see :class:`semgraph.properties.objects.ObjectMapper`).
        first_frame, last_frame: frames of the first and last observation.
    """

    object_class: str
    instance_id: int
    filter: KalmanPosition
    n_observations: int = 1
    first_frame: int = -1
    last_frame: int = -1
    n_absorbed: int = 0

    @property
    def key(self) -> tuple[str, int]:
        return (self.object_class, self.instance_id)

    @property
    def n_detections(self) -> int:
        """All detections attributed to the instance (fused + absorbed)."""
        return self.n_observations + self.n_absorbed

    @property
    def position(self) -> np.ndarray:
        """Fused position ``(d,)`` in metres."""
        return self.filter.mean

    @property
    def label(self) -> str:
        """``"<class>#<id>"``, e.g. ``"chair#0"``."""
        return f"{self.object_class}#{self.instance_id}"


@dataclass
class SpatialAssociator:
    """Stores object instances per class and associates new map observations to them.

    Args:
        alpha: per-class acceptance thresholds in metres; classes not listed use ``default_alpha``.
        Q, R: Kalman process / measurement covariance (scalar = isotropic, m^2).
        dim: position dimension (2 for map ``(x, y)``, 3 with height).
    """

    alpha: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_ALPHA))
    default_alpha: float = 0.5
    Q: object = 1e-4
    R: object = 0.05
    dim: int = 2
    instances: dict[str, list[ObjectInstance]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for k, v in dict(self.alpha).items():
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"alpha[{k!r}] must be a positive distance in metres, got {v!r}")
        if not self.default_alpha > 0:
            raise ValueError(f"default_alpha must be > 0, got {self.default_alpha!r}")
        self._Q = _as_cov(self.Q, self.dim, "Q")
        self._R = _as_cov(self.R, self.dim, "R")

    def alpha_for(self, object_class: str) -> float:
        return float(self.alpha.get(object_class, self.default_alpha))

    def new_instance(self, object_class: str, z: np.ndarray, frame: int = -1) -> ObjectInstance:
        lst = self.instances.setdefault(object_class, [])
        inst = ObjectInstance(object_class, len(lst), KalmanPosition.start(z, self._Q, self._R), 1, frame, frame)
        lst.append(inst)
        return inst

    def fuse(self, inst: ObjectInstance, z: np.ndarray, frame: int = -1) -> None:
        inst.filter.update(z)
        inst.n_observations += 1
        inst.last_frame = frame

    def associate(
        self,
        object_class: str,
        positions: np.ndarray,
        frame: int = -1,
        exclude: set[tuple[str, int]] | None = None,
    ) -> list[ObjectInstance]:
        """Associate map observations ``(L, dim)`` of one class (one frame); returns the instance each
        observation was fused into or created as (same order).  Instances whose key is in ``exclude``
        (already matched in this frame) are not candidates."""
        z = np.atleast_2d(np.asarray(positions, dtype=np.float64))
        if z.size == 0:
            return []
        if z.shape[1] != self.dim or not np.all(np.isfinite(z)):
            raise ValueError(f"positions must be finite with shape (L, {self.dim}), got {z.shape}")
        stored = [s for s in self.instances.get(object_class, []) if not exclude or s.key not in exclude]
        out: list[ObjectInstance | None] = [None] * len(z)
        if stored:
            P = np.array([s.position for s in stored])
            D = np.linalg.norm(z[:, None, :] - P[None, :, :], axis=2)
            a = self.alpha_for(object_class)
            rows, cols = _assign(np.where(D < a, D, _BIG))
            for i, j in zip(rows, cols):
                self.fuse(stored[j], z[i], frame)
                out[i] = stored[j]
        for i in range(len(z)):
            if out[i] is None:
                out[i] = self.new_instance(object_class, z[i], frame)
        return out  # type: ignore[return-value]

    def all_instances(self, min_observations: int = 1) -> list[ObjectInstance]:
        """Every instance with at least ``min_observations`` detections (fused + absorbed), by class then id."""
        return [i for c in sorted(self.instances) for i in self.instances[c] if i.n_detections >= min_observations]
