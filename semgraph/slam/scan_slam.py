"""Laser SLAM front end: odometry + scan-to-local-map registration + loop closures on a GTSAM pose graph.

:class:`ScanSLAM` owns a :class:`~semgraph.slam.pose_graph.PoseGraph` whose keys are consecutive
integers (key 0 = the start pose, the origin of the map frame).  Per input:

* :meth:`ScanSLAM.add_odometry` -- a new key with an odometry ``BetweenFactorPose2`` with a Cauchy kernel
  (``odometry_robust``): wheels slip, and a configured motion model's covariance does not know when (on
  the Intel log the odometry increments are off by up to 0.5 rad while the model claims a few hundredths);
  with ``odometry_calibration`` (real logs, :func:`real_log_config`) the increment is first corrected by
  the heading bias and its covariance inflated by the odometry noise measured so far from the sequential
  matches (:mod:`semgraph.slam.odometry_noise`);
* :meth:`ScanSLAM.add_scan` -- the scan taken at the current key is registered against the **local
  map** (the points of the last ``local_keyframes`` keyframes at their current estimates): an exhaustive
  correlative search (:func:`~semgraph.slam.scan_matching.correlative_search`, ``search_linear`` metres x
  ``search_angular`` radians around the odometry prediction) and point-to-line ICP
  (:mod:`~semgraph.slam.scan_matching`) from its best pose.  The match enters the graph as a Gaussian
  ``BetweenFactorPose2`` from the previous scan's key with the match covariance (body frame), and the new
  pose is linearised at the match; a match that disagrees with the odometry prediction (squared
  Mahalanobis distance under odometry + match covariance above ``odometry_gate``) is dropped unless it
  passes the loop-closure verification below (a match good enough to close a loop overrules the
  odometry).  A scan becomes a keyframe after ``keyframe_distance`` metres or ``keyframe_angle`` radians.
* **Loop closures** (keyframes only, every ``loop_every``-th): older keyframes (outside the local
  window and more than ``loop_min_travel`` metres of travel ago) within ``loop_radius`` metres of the
  current estimate are candidates, nearest first; the scan is registered against the candidate's
  sub-map (keyframes ``c - loop_submap .. c + loop_submap``) from the current estimate and from a few
  perturbed starts (``loop_search = "starts"``), or -- real logs -- from the best pose of one
  correlative search of the sub-map around the estimate and from the estimate (``"correlative"``: at
  most two ICP runs per candidate).  A match is *geometrically verified* when its inlier fraction is
  ``>= loop_min_inliers``, its RMS residual ``<= loop_max_rms`` metres, it is well constrained in every
  direction (largest translational std ``<= loop_max_std`` metres), it turns the estimate by at most
  ``loop_max_rotation`` and (``loop_centre_check``) the match against the centre keyframe alone lands
  within ``loop_centre_tolerance`` of the sub-map match (a sequential failure inside the sub-map puts
  its keyframes at inconsistent poses).  Geometry alone cannot tell a look-alike place: a verified
  closure waits (``loop_pair_window`` keyframes) for a **second verified closure found at least
  ``loop_pair_min_travel`` metres further on that agrees with it** (the cycle through both closures and
  the two estimate legs is the identity within ``loop_pair_tolerance``, :meth:`ScanSLAM._consistent`);
  only agreeing pairs enter the graph, as robust factors (``robust``, Cauchy by default), and iSAM2
  relinearises with ``loop_iterations`` extra updates; after that the next attempt waits
  ``loop_cooldown`` keyframes.  With ``loop_candidates_per_scan`` an attempt registers only that many candidates and
  leaves the others to the next keyframe (a per-scan CPU budget; real logs).

Match covariances: ICP's Hessian covariance knows only the residual noise of the matched points,
not a wrong correspondence or an inconsistent local map, and on real logs it is one to two orders of
magnitude too small; ``match_floor`` adds a model-error standard deviation (metres, radians) to every
match factor (sequential and closure), so that a correct loop closure can bend the chain of
sequential matches instead of being rejected by the robust kernel.  A scan that was not registered
(``unmatched_keyframe_after``) does not become a keyframe at once: its pose is dead reckoning and
would mislead the next matches through the local map.

After every scan iSAM2 updates; :attr:`ScanSLAM.poses` (``{key: (x, y, theta)}``, metres / radians)
is refreshed **in place**, so anything holding that dict (places anchored to keys) reads the optimised
poses.  :attr:`ScanSLAM.revision` increases when a loop closure moved the estimate (a grid built
from the keyframe scans follows the poses through :class:`~semgraph.slam.submaps.SubmapGrid`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from semgraph.slam.odometry_noise import OdometryNoise
from semgraph.slam.pose_graph import PoseGraph
from semgraph.slam.scan_matching import (
    PointMap,
    ScanMatch,
    correlative_search,
    match_scan,
    scan_to_points,
    world_to_body_covariance,
)


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """SE(2) composition ``a (+) b`` of ``(x, y, theta)`` poses."""
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], _wrap(a[2] + b[2])])


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a^-1 (+) b``: pose ``b`` in the frame of ``a``."""
    c, s = np.cos(a[2]), np.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, _wrap(b[2] - a[2])])


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


@dataclass
class ScanSLAMConfig:
    """Settings of :class:`ScanSLAM` (metres, radians).

    ``scan_matching=False`` gives the odometry-only graph (dead reckoning); ``loop_closures=False``
    keeps scan matching without closures.  ``min_inliers``: a sequential match needs this inlier
    fraction to enter the graph; ``match_inflation`` multiplies the match covariance (ICP's Hessian
    covariance is optimistic because neighbouring residuals are correlated).
    """

    scan_matching: bool = True
    loop_closures: bool = True
    local_keyframes: int = 12
    keyframe_distance: float = 0.3
    keyframe_angle: float = 0.25
    min_inliers: float = 0.3
    match_inflation: float = 4.0
    loop_radius: float = 4.0
    loop_min_travel: float = 8.0
    loop_every: int = 3
    loop_cooldown: int = 6
    loop_candidates: int = 2
    loop_submap: int = 3
    loop_min_inliers: float = 0.6
    loop_max_rms: float = 0.05
    loop_max_std: float = 0.1
    loop_iterations: int = 2
    #: a closure may turn the current estimate by at most this (radians): ICP started within 0.1 rad
    #: that ends far away has slid into a symmetric look-alike
    loop_max_rotation: float = 0.5
    robust: str = "cauchy"
    #: kernel of the sequential scan-matching factors ("none": Gaussian)
    scan_robust: str = "none"
    #: reject a sequential match whose squared Mahalanobis distance from the odometry prediction
    #: (odometry + match covariance) exceeds this (chi^2, 3 dof; None: no gate) -- unless the match
    #: passes the loop-closure verification (``loop_min_inliers``, ``loop_max_rms``, ``loop_max_std``):
    #: a match good enough to close a loop overrules the odometry (wheels slip; a configured motion
    #: model's covariance does not know when)
    odometry_gate: float | None = 16.27  # chi^2 (3 dof) 99.9 % quantile
    #: correlative search window around the odometry prediction before ICP (metres, radians; 0: ICP
    #: from the prediction only)
    search_linear: float = 0.5
    search_angular: float = 0.5
    #: a verified closure enters the graph only with a second verified closure found within this many
    #: keyframes that agrees with it (:meth:`ScanSLAM._consistent`); 0: every verified closure enters
    loop_pair_window: int = 8
    #: ... found at least this far apart along the path (metres)
    loop_pair_min_travel: float = 1.0
    #: cycle tolerance of two agreeing closures: metres, metres per metre of the estimate legs, radians
    loop_pair_tolerance: tuple[float, float, float] = (0.2, 0.05, 0.05)
    #: a closure's sub-map match must agree with the match against its centre keyframe alone within
    #: (metres, radians)
    loop_centre_check: bool = True
    loop_centre_tolerance: tuple[float, float] = (0.1, 0.03)
    #: kernel of the odometry factors ("none": Gaussian)
    odometry_robust: str = "cauchy"
    #: model-error standard deviations (metres, radians) added in quadrature to every match covariance
    #: (sequential and loop closure): ICP's Hessian covariance only knows the residual noise, not a
    #: wrong correspondence or an inconsistent local map, and is far too small for them
    match_floor: tuple[float, float] = (0.0, 0.0)
    #: a scan that was not registered (no match, or gated) becomes a keyframe only when the last
    #: ``unmatched_keyframe_after`` scans were all unregistered (0: like a registered one): its pose is
    #: dead reckoning, and in the local map it would mislead the next matches
    unmatched_keyframe_after: int = 0
    #: measure the odometry noise from the run (:mod:`semgraph.slam.odometry_noise`): each accepted
    #: sequential match's residual against the odometry increment updates a heading bias and a per-axis
    #: variance scale (robust, over the last ``odometry_noise_window`` matches; used after
    #: ``odometry_noise_min_samples``) that correct the following increments and inflate their covariance
    #: -- never below the given covariance
    odometry_calibration: bool = False
    odometry_noise_window: int = 50
    odometry_noise_min_samples: int = 10
    #: closure candidates registered per keyframe (0: all ``loop_candidates`` at once).  With a budget the
    #: others wait for the next keyframe (registered with that scan, nearest first among those still within
    #: ``loop_radius``), so one scan never pays for several sub-map searches: a CPU budget per scan
    loop_candidates_per_scan: int = 0
    #: where the closure search starts ICP on a candidate's sub-map: ``"starts"`` -- the current estimate
    #: and six perturbed starts (+-0.1 rad, +-0.3 m, :meth:`ScanSLAM._starts`; up to seven ICP runs);
    #: ``"correlative"`` -- the best pose of one correlative search of the sub-map
    #: (``loop_search_linear`` metres x ``loop_search_angular`` radians around the estimate, which
    #: covers the perturbed starts and the poses between them), then the estimate itself: at most two
    #: ICP runs, i.e. a bounded cost per candidate
    loop_search: str = "starts"
    loop_search_linear: float = 0.5
    loop_search_angular: float = 0.15

    def __post_init__(self) -> None:
        if self.loop_search not in ("starts", "correlative"):
            raise ValueError(f"ScanSLAMConfig.loop_search must be 'starts' or 'correlative', got {self.loop_search!r}")


#: ``match_floor`` for real laser logs (metres, radians).  Chosen among five candidate settings (fixed
#: before the odometry-noise calibration existed) as the one with the lowest geometric-mean trajectory error
#: over the six CARMEN logs with the front end as shipped: the five Radish logs of the data and the Intel log
#: with its raw odometry (``benchmarks/log_floor_selection.py --intel-raw DIR``).  2026-12-25, with the
#: correlative closure search (``loop_search``): (0.05, 0.005), geometric mean 0.238 m against 0.259 for
#: the (0.03, 0.0065) shipped before; leaving any one log out, the other five pick it too (raw Intel
#: 0.141 m held out).  Before (2026-12-24, seven ICP starts per closure candidate) the rule picked
#: (0.03, 0.0065), but not for raw Intel held out (1.5 m there): the Radish logs' odometry is their
#: corrected poses plus noise and rewards trusting it, raw Intel's is real dead reckoning.
#: Simulated scans (exact ray casting in the true map, Gaussian range noise) have no such model error:
#: the plain :class:`ScanSLAMConfig` keeps no floor.
REAL_LOG_MATCH_FLOOR = (0.05, 0.005)


def real_log_config(**overrides) -> ScanSLAMConfig:
    """The front end's settings for real robot logs (:mod:`semgraph.log_run`): the match-model floor
    :data:`REAL_LOG_MATCH_FLOOR`, unregistered scans kept out of the local map for 3 scans and the odometry
    noise measured from the log (``odometry_calibration``: a log's covariance is a configured motion model,
    :func:`semgraph.robot_logs.motion_covariance`, that knows nothing of that robot's wheels), and one
    closure candidate registered per keyframe (``loop_candidates_per_scan``: the 10 Hz budget of a real
    laser; on the six CARMEN logs it halves the front end's per-scan p99, 101-118 -> 50-79 ms, for a
    geometric-mean trajectory error of 0.259 against 0.251 m, 2026-12-24), and each candidate registered
    from one correlative search instead of seven ICP starts (``loop_search``: Freiburg 079 front end
    p99 70.2 -> 46.4 ms; geometric-mean trajectory error over the six logs 0.259 m either way with the
    former floor, 2026-12-25, ``benchmarks/results/log_floor_selection.md``).  Simulated
    streams (plain :class:`ScanSLAMConfig`) draw their odometry noise from the covariance they report:
    no calibration there."""
    return ScanSLAMConfig(**({"match_floor": REAL_LOG_MATCH_FLOOR, "unmatched_keyframe_after": 3,
                              "odometry_calibration": True, "loop_candidates_per_scan": 1,
                              "loop_search": "correlative"} | overrides))


@dataclass
class Keyframe:
    """A keyframe: pose key, robot-frame points ``(n, 2)``, the distance travelled at its time (m)
    and its raw scan (``ranges`` m, ``angles`` rad, ``max_range``, ``min_range``) for grid rebuilds."""

    key: int
    points: np.ndarray
    travelled: float
    ranges: np.ndarray
    angles: np.ndarray
    max_range: float
    min_range: float
    map_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    map_normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    def __post_init__(self) -> None:
        own = PointMap.from_points(self.points)  # normals once, in the keyframe's own frame
        self.map_points, self.map_normals = own.points, own.normals


@dataclass
class LoopClosure:
    """An accepted loop closure ``key_from -> key_to`` (``correction`` / ``rotation``: metres / radians the
    match moved the estimate)."""

    key_from: int
    key_to: int
    measurement: np.ndarray
    inlier_fraction: float
    rms: float
    correction: float
    rotation: float = 0.0


@dataclass
class _Candidate:
    """A geometrically verified loop closure waiting for a consistent second one (see
    ``ScanSLAMConfig.loop_pair_window``); ``keyframe_index``: keyframes when it was found."""

    key_from: int
    key_to: int
    measurement: np.ndarray
    covariance: np.ndarray
    inlier_fraction: float
    rms: float
    correction: float
    rotation: float
    keyframe_index: int
    travelled: float = 0.0


@dataclass
class ScanSLAM:
    """See the module docstring.  ``odometry_sigmas``: covariance used for an invalid odometry
    covariance; ``full_refresh``: re-read every pose from iSAM2 at least every this many scans."""

    config: ScanSLAMConfig = field(default_factory=ScanSLAMConfig)
    odometry_sigmas: tuple[float, float, float] = (0.01, 0.01, 0.01)
    full_refresh: int = 50

    def __post_init__(self) -> None:
        self.pose_graph = PoseGraph(robust=self.config.robust)
        self.key = 0
        self.pose_graph.add_pose(0, np.zeros(3))
        self.pose_graph.add_prior(0, np.zeros(3), sigmas=(1e-3, 1e-3, 1e-3))
        self.poses: dict[int, np.ndarray] = {0: np.zeros(3)}
        self.keyframes: list[Keyframe] = []
        self.loop_closures: list[LoopClosure] = []
        self.scan_keys: list[int] = []
        self.n_scan_factors = 0
        self.n_odometry = 0
        self.n_loop_attempts = 0
        self.revision = 0
        self.seconds: list[float] = []  # wall time of each add_scan
        self.cpu_seconds: list[float] = []  # CPU time of the calling thread in each add_scan
        self._last_scan_key: int | None = None
        self._unregistered = 0  # scans in a row not registered
        self._travelled = 0.0
        self._local: PointMap | None = None
        self._local_sig: tuple | None = None
        self._keyframes_since_loop = 0
        self._since_refresh = 0
        self._refreshed_to = 0
        self.last_is_keyframe = False
        #: whether the last :meth:`add_scan` matched the scan against loop-closure candidate sub-maps
        #: (the costly part of a scan: callers may defer their own deferrable work to the next scan)
        self.last_loop_search = False
        self._odometry_cov: np.ndarray | None = None  # odometry covariance since the last scan (as in the graph)
        self._odometry_given: np.ndarray | None = None  # ... as given (before the noise scale)
        self._odometry_delta = np.zeros(3)  # odometry increment since the last scan (its frame; as given)
        self.odometry_noise = OdometryNoise(self.config.odometry_noise_window, self.config.odometry_noise_min_samples)
        self.n_gated = 0
        self.match_log: list[tuple] = []
        self._pending: list[_Candidate] = []
        self.n_unconfirmed = 0
        self.n_centre_rejected = 0
        self.offered: list[_Candidate] = []  # every verified closure (accepted or not), for diagnosis
        self._deferred: list[int] = []  # keyframe indices of closure candidates left for the next keyframe

    # ------------------------------------------------------------------ inputs
    def add_odometry(self, delta, covariance=None) -> int:
        """New key ``key + 1`` with the odometry increment ``delta`` (robot frame of the previous key)."""
        delta = np.asarray(delta, dtype=np.float64).reshape(3)
        cov = None if covariance is None else np.asarray(covariance, dtype=np.float64)
        if cov is None or cov.shape != (3, 3) or not np.all(np.isfinite(cov)) or np.linalg.eigvalsh(cov).min() <= 0:
            cov = np.diag(np.square(self.odometry_sigmas))
        given, measured = cov, delta
        if self.config.odometry_calibration:
            delta = self.odometry_noise.correct(delta, cov)
            cov = self.odometry_noise.apply(cov)
        prev = self.key
        self.key += 1
        self.pose_graph.add_odometry(prev, self.key, delta, covariance=cov, robust=self.config.odometry_robust)
        if self._odometry_cov is None or self.scan_keys and self.scan_keys[-1] == prev:
            self._odometry_cov, self._odometry_given, self._odometry_delta = cov, given, measured.copy()
        else:  # since the last scan (first-order sum of the covariances)
            self._odometry_cov = self._odometry_cov + cov
            self._odometry_given = self._odometry_given + given
            self._odometry_delta = compose(self._odometry_delta, measured)
        self.poses[self.key] = compose(self.poses[prev], delta)
        self._travelled += float(np.hypot(delta[0], delta[1]))
        self.n_odometry += 1
        return self.key

    def add_scan(self, ranges, angles, max_range: float, min_range: float = 0.0) -> ScanMatch | None:
        """Register the scan taken at the current key (see the module docstring); returns the
        sequential match (``None``: not matched).  A second scan at the same key is ignored."""
        t0, c0 = time.perf_counter(), time.thread_time()
        key = self.key
        self.last_loop_search = False
        if self.scan_keys and self.scan_keys[-1] == key:
            return None
        self.scan_keys.append(key)
        cfg = self.config
        pts = scan_to_points(ranges, angles, max_range, min_range)
        match = None
        closed = False
        if cfg.scan_matching and self._last_scan_key is not None and self.keyframes:
            local = self._local_map()
            start = self.poses[key]
            if cfg.search_linear > 0 or cfg.search_angular > 0:
                found = correlative_search(pts, local, start, linear_window=cfg.search_linear,
                                           angular_window=cfg.search_angular)
                if found is not None:
                    start = found.pose
            match = match_scan(pts, local, start, inflation=cfg.match_inflation)
            if match is not None and self._odometry_cov is not None:
                # Mahalanobis distance of the match from the odometry prediction (body frame of the prediction)
                r = between(self.poses[key], match.pose)
                m2 = float(r @ np.linalg.solve(self._odometry_cov + world_to_body_covariance(match.pose, match.covariance), r))
                self.match_log.append((self._last_scan_key, key, match.inlier_fraction, match.rms, m2, match.max_std()))
                if cfg.odometry_gate is not None and m2 > cfg.odometry_gate and not self._verified(match):
                    self.n_gated += 1
                    match = None
            if match is not None and match.inlier_fraction >= cfg.min_inliers and np.all(np.isfinite(match.pose)):
                i = self._last_scan_key
                z = between(self.poses[i], match.pose)
                cov = self._floored(world_to_body_covariance(match.pose, match.covariance))
                self.pose_graph.add_scan_match(i, key, z, covariance=cov, robust=cfg.scan_robust)
                if cfg.odometry_calibration and self._odometry_given is not None:
                    self.odometry_noise.add(self._odometry_delta, z, self._odometry_given, cov)
                if self.pose_graph.is_pending(key):  # linearise at the match, not at the odometry guess
                    self.pose_graph.set_initial(key, compose(self.pose_graph.pose(i), z))
                self.poses[key] = match.pose.copy()
                self.n_scan_factors += 1
            else:
                match = None
        registered = match is not None or self._last_scan_key is None or not cfg.scan_matching
        self._unregistered = 0 if registered else self._unregistered + 1
        is_key = self._is_keyframe(key) and len(pts) >= 10 and (
            registered or cfg.unmatched_keyframe_after <= 0 or self._unregistered >= cfg.unmatched_keyframe_after)
        self.last_is_keyframe = is_key
        if is_key:
            self.keyframes.append(Keyframe(key, pts, self._travelled, np.asarray(ranges, dtype=np.float64),
                                           np.asarray(angles, dtype=np.float64), float(max_range), float(min_range)))
            self._keyframes_since_loop += 1
            if cfg.scan_matching and cfg.loop_closures and self._keyframes_since_loop >= cfg.loop_every:
                closed = self._try_loop_closure(pts)
        self._last_scan_key = key
        self._optimise(extra=cfg.loop_iterations if closed else 0)
        if closed:
            self.revision += 1
        self.seconds.append(time.perf_counter() - t0)
        self.cpu_seconds.append(time.thread_time() - c0)
        return match

    # ------------------------------------------------------------------ internals
    def _is_keyframe(self, key: int) -> bool:
        if not self.keyframes:
            return True
        d = between(self.poses[self.keyframes[-1].key], self.poses[key])
        return bool(np.hypot(d[0], d[1]) >= self.config.keyframe_distance or abs(d[2]) >= self.config.keyframe_angle)

    def _submap(self, frames: list[Keyframe]) -> PointMap:
        return PointMap.from_frames((self.poses[f.key], f.map_points, f.map_normals) for f in frames)

    def _local_map(self) -> PointMap:
        frames = self.keyframes[-self.config.local_keyframes :]
        sig = (tuple(f.key for f in frames), self.revision, tuple(np.round(self.poses[frames[-1].key], 6)))
        if self._local is None or sig != self._local_sig:
            self._local = self._submap(frames)
            self._local_sig = sig
        return self._local

    def _try_loop_closure(self, pts: np.ndarray) -> bool:
        cfg = self.config
        key = self.key
        local_keys = {f.key for f in self.keyframes[-cfg.local_keyframes :]}
        here = self.poses[key]
        cands = []
        for idx, f in enumerate(self.keyframes[:-1]):
            if f.key in local_keys or self._travelled - f.travelled < cfg.loop_min_travel:
                continue
            d = float(np.hypot(*(self.poses[f.key][:2] - here[:2])))
            if d <= cfg.loop_radius:
                cands.append((d, idx))
        if not cands:
            return False
        cands.sort()
        # one candidate per neighbourhood: skip candidates whose sub-maps overlap an earlier one
        chosen: list[int] = []
        for _, idx in cands:
            if all(abs(idx - c) > cfg.loop_submap for c in chosen):
                chosen.append(idx)
            if len(chosen) >= cfg.loop_candidates:
                break
        self.n_loop_attempts += 1
        self._keyframes_since_loop = 0  # next attempt after loop_every more keyframes
        if cfg.loop_candidates_per_scan > 0:
            # candidates left over by the previous keyframe first (if still near), then the nearest others
            near = {idx for _, idx in cands}
            first = [c for c in self._deferred if c in near]
            chosen = (first + [c for c in chosen if c not in first])[:max(cfg.loop_candidates, len(first))]
            chosen, self._deferred = chosen[:cfg.loop_candidates_per_scan], chosen[cfg.loop_candidates_per_scan:]
            if self._deferred:
                self._keyframes_since_loop = cfg.loop_every - 1  # the rest at the next keyframe
        self.last_loop_search = bool(chosen)
        for idx in chosen:
            lo, hi = max(0, idx - cfg.loop_submap), idx + cfg.loop_submap + 1
            sub = self._submap([f for f in self.keyframes[lo:hi] if f.key not in local_keys])
            best = None
            for start in self._closure_starts(pts, sub, here):
                m = match_scan(pts, sub, start, inflation=cfg.match_inflation)
                if m is not None and (best is None or m.inlier_fraction > best.inlier_fraction + 1e-9):
                    best = m
                if best is not None and (self._verified(best) or best.inlier_fraction < 0.25):
                    break  # verified, or nothing of this sub-map in view
            if best is None or not self._verified(best) or abs(_wrap(best.pose[2] - here[2])) > cfg.loop_max_rotation:
                continue
            c = self.keyframes[idx].key
            if cfg.loop_centre_check:
                # the sub-map's keyframes sit at their estimates; if those disagree (a sequential match
                # failed inside the sub-map) the measurement relative to its centre is off: the match
                # against the centre keyframe alone must land where the sub-map match did
                own = self._submap([self.keyframes[idx]])
                centre = match_scan(pts, own, best.pose, inflation=cfg.match_inflation, max_distance=0.5)
                if centre is None or centre.rms > cfg.loop_max_rms or centre.inlier_fraction < 0.5 * cfg.loop_min_inliers:
                    continue
                d = between(best.pose, centre.pose)
                if np.hypot(d[0], d[1]) > cfg.loop_centre_tolerance[0] or abs(d[2]) > cfg.loop_centre_tolerance[1]:
                    self.n_centre_rejected += 1
                    continue
            cand = _Candidate(c, key, between(self.poses[c], best.pose),
                              self._floored(world_to_body_covariance(best.pose, best.covariance)),
                              best.inlier_fraction, best.rms,
                              float(np.hypot(*(best.pose[:2] - here[:2]))), _wrap(best.pose[2] - here[2]),
                              len(self.keyframes), self._travelled)
            return self._offer(cand)
        return False

    def _offer(self, cand: _Candidate) -> bool:
        """A verified closure: into the graph together with an earlier pending one it agrees with
        (both), else pending (the next keyframe looks again); True when closures were added."""
        cfg = self.config
        self.offered.append(cand)
        if cfg.loop_pair_window <= 0:
            self._accept(cand)
            return True
        self._pending = [p for p in self._pending if cand.keyframe_index - p.keyframe_index <= cfg.loop_pair_window]
        partner = next((p for p in reversed(self._pending) if self._consistent(p, cand)), None)
        if partner is not None:
            self._accept(partner)
            self._accept(cand)
            self._pending.clear()
            return True
        self.n_unconfirmed += 1
        self._pending.append(cand)
        self._keyframes_since_loop = cfg.loop_every - 1  # look again at the next keyframe
        return False

    def _accept(self, cand: _Candidate) -> None:
        self.pose_graph.add_loop_closure(cand.key_from, cand.key_to, cand.measurement, covariance=cand.covariance)
        self.loop_closures.append(LoopClosure(cand.key_from, cand.key_to, cand.measurement, cand.inlier_fraction,
                                              cand.rms, cand.correction, cand.rotation))
        self._keyframes_since_loop = -self.config.loop_cooldown  # the area is anchored: wait longer
        self._deferred.clear()

    def _consistent(self, a: _Candidate, b: _Candidate) -> bool:
        """Two verified closures agree (and are two pieces of evidence: found ``loop_pair_min_travel``
        apart along the path): the cycle ``a.key_from -(a)-> a.key_to -(estimate)-> b.key_to
        -(b^-1)-> b.key_from -(estimate)-> a.key_from`` is the identity within ``loop_pair_tolerance``
        (metres + metres per metre of the two estimate legs, radians)."""
        cfg = self.config
        if b.keyframe_index - a.keyframe_index > cfg.loop_pair_window:
            return False
        if abs(b.travelled - a.travelled) < cfg.loop_pair_min_travel:
            return False  # the same view matched twice is one piece of evidence, not two
        leg_new = between(self.poses[a.key_to], self.poses[b.key_to])
        leg_old = between(self.poses[a.key_from], self.poses[b.key_from])
        via_a = compose(a.measurement, leg_new)  # b.key_to in the frame of a.key_from, through a
        via_b = compose(leg_old, b.measurement)  # ... through b
        err = between(via_a, via_b)
        tol_t, per_m, tol_r = cfg.loop_pair_tolerance
        length = float(np.hypot(*leg_new[:2]) + np.hypot(*leg_old[:2]))
        return bool(np.hypot(err[0], err[1]) <= tol_t + per_m * length and abs(err[2]) <= tol_r)

    def _closure_starts(self, pts: np.ndarray, sub: PointMap, here: np.ndarray) -> list[np.ndarray]:
        """ICP starts of the closure search on one sub-map (``ScanSLAMConfig.loop_search``)."""
        cfg = self.config
        if cfg.loop_search == "starts":
            return self._starts(here)
        found = correlative_search(pts, sub, here, linear_window=cfg.loop_search_linear,
                                   angular_window=cfg.loop_search_angular)
        if found is None or np.allclose(found.pose, here):
            return [here]
        return [found.pose, here]

    @staticmethod
    def _starts(pose: np.ndarray) -> list[np.ndarray]:
        """The current estimate and perturbed starts (+-0.1 rad, +-0.3 m) for the closure search."""
        return [pose] + [pose + np.array(d) for d in ((0, 0, 0.1), (0, 0, -0.1), (0.3, 0, 0), (-0.3, 0, 0),
                                                        (0, 0.3, 0), (0, -0.3, 0))]

    def _floored(self, cov: np.ndarray) -> np.ndarray:
        """Body-frame match covariance plus the configured model error (``match_floor``)."""
        t, r = self.config.match_floor
        return cov + np.diag([t * t, t * t, r * r])

    def _verified(self, m: ScanMatch) -> bool:
        cfg = self.config
        return bool(m.inlier_fraction >= cfg.loop_min_inliers and m.rms <= cfg.loop_max_rms
                    and m.max_std() <= cfg.loop_max_std and np.sqrt(m.covariance[2, 2]) <= 0.05)

    def _optimise(self, extra: int = 0) -> None:
        """iSAM2 step; all poses are re-read after a closure (and every ``full_refresh`` scans), else
        only the keys since the last scan and the local window (older poses move by microns)."""
        self.pose_graph.update(extra_iterations=extra, compute_error=False)
        self._since_refresh += 1
        if extra or self._since_refresh >= self.full_refresh:
            keys = list(self.poses)
            self._since_refresh = 0
        else:
            first = self.keyframes[-self.config.local_keyframes].key if len(self.keyframes) >= self.config.local_keyframes else 0
            keys = range(min(first, self._refreshed_to), self.key + 1)
        for k in keys:
            self.poses[k] = self.pose_graph.pose(k)
        self._refreshed_to = self.key

    def refresh(self) -> None:
        """Re-read every pose from the latest estimate (in place)."""
        if self.pose_graph.is_optimized:
            for k in list(self.poses):
                self.poses[k] = self.pose_graph.pose(k)
            self._since_refresh = 0

    # ------------------------------------------------------------------ outputs
    def keyframe_poses(self) -> tuple[list[int], np.ndarray]:
        """``(keys, (n, 3) poses)`` of the keyframes at the current estimate."""
        keys = [f.key for f in self.keyframes]
        return keys, np.array([self.poses[k] for k in keys]).reshape(-1, 3)

    def summary(self) -> dict:
        sec = np.array(self.cpu_seconds) if self.cpu_seconds else np.zeros(1)
        return {"poses": self.key + 1, "odometry_factors": self.n_odometry, "scan_factors": self.n_scan_factors,
                "loop_closures": len(self.loop_closures), "loop_attempts": self.n_loop_attempts, "gated_matches": self.n_gated, "unconfirmed_closures": self.n_unconfirmed,
                "centre_rejected_closures": self.n_centre_rejected,
                "keyframes": len(self.keyframes),
                "odometry_variance_scale": [float(v) for v in self.odometry_noise.scale],
                "odometry_heading_bias": float(self.odometry_noise.bias[2]),
                "scan_cpu_ms_p50": float(1e3 * np.percentile(sec, 50)),
                "scan_cpu_ms_p99": float(1e3 * np.percentile(sec, 99)), "scan_cpu_ms_max": float(1e3 * sec.max())}
