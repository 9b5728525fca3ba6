"""2-D pose graph on GTSAM (``Pose2``): priors, odometry and loop closures; LM, iSAM2, marginals.

Like GTSAM, :class:`PoseGraph` keeps three things apart:

* the **graph** (``gtsam.NonlinearFactorGraph`` of ``PriorFactorPose2`` / ``BetweenFactorPose2``),
* the **initial values** (``gtsam.Values`` of ``Pose2``, one per key),
* the **optimiser** state: the latest estimate from a batch solve (:meth:`PoseGraph.optimize`:
  Powell's dogleg by default, Levenberg-Marquardt or Gauss-Newton) or from the incremental iSAM2
  solver (:meth:`PoseGraph.update`).

Conventions: keys are non-negative integers (the g2o / TORO vertex ids); a pose is
``(x, y, theta)`` in metres / radians in the world frame; a between-measurement ``i -> j`` is the
pose of ``j`` in the frame of ``i``.  Uncertainty is given as a 3x3 **information** matrix
(inverse covariance) in (x, y, theta) order, which is also GTSAM's ``Pose2`` tangent-space order.
Marginal covariances are GTSAM's: expressed in the tangent space at the pose (the body frame).
``error`` values are GTSAM's graph error, ``0.5 * sum of squared whitened residuals`` (with the
robust loss applied to robust factors).

Robust kernels (``"huber"`` / ``"cauchy"``) wrap the loop-closure noise models in
``gtsam.noiseModel.Robust`` with the usual 95 %-efficiency thresholds (Huber k = 1.345,
Cauchy k = 2.3849, in units of whitened residual); odometry and priors stay Gaussian.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from semgraph.slam.graph_io import PoseGraphData

#: Default robust-kernel thresholds (whitened residual units; 95 % asymptotic efficiency).
ROBUST_DEFAULT_K = {"huber": 1.345, "cauchy": 2.3849}

#: Information of the gauge prior put on the first (or FIX-ed) vertex: sigma = 1e-3 m / rad.
GAUGE_PRIOR_INFORMATION = np.diag([1e6, 1e6, 1e6])


def information_to_covariance(information: np.ndarray) -> np.ndarray:
    """Invert a symmetric positive definite ``(3, 3)`` information matrix (raises ``ValueError`` if not SPD)."""
    info = np.asarray(information, dtype=np.float64)
    if info.shape != (3, 3):
        raise ValueError(f"information matrix must be 3x3, got shape {info.shape}")
    if not np.allclose(info, info.T, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(info).max())):
        raise ValueError("information matrix is not symmetric")
    try:
        chol = np.linalg.cholesky(info)
    except np.linalg.LinAlgError:
        raise ValueError(
            f"information matrix is not positive definite (eigenvalues {np.linalg.eigvalsh(info).tolist()})"
        ) from None
    inv_chol = np.linalg.inv(chol)
    return inv_chol.T @ inv_chol


def covariance_to_information(covariance: np.ndarray) -> np.ndarray:
    """Inverse of :func:`information_to_covariance` (same checks)."""
    return information_to_covariance(covariance)


def _as_pose_array(pose) -> np.ndarray:
    arr = np.asarray(pose, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"a pose must be three finite numbers (x, y, theta), got {pose!r}")
    return arr


def _information_arg(information=None, covariance=None, sigmas=None) -> np.ndarray:
    """Exactly one of information / covariance / sigmas -> information matrix."""
    given = [a is not None for a in (information, covariance, sigmas)]
    if sum(given) != 1:
        raise ValueError("give exactly one of information=, covariance= or sigmas=")
    if information is not None:
        info = np.asarray(information, dtype=np.float64)
        information_to_covariance(info)  # validates
        return info
    if covariance is not None:
        return covariance_to_information(covariance)
    s = np.asarray(sigmas, dtype=np.float64).reshape(-1)
    if s.shape != (3,) or np.any(s <= 0) or not np.all(np.isfinite(s)):
        raise ValueError(f"sigmas must be three positive numbers (x, y, theta), got {sigmas!r}")
    return np.diag(1.0 / s**2)


@dataclass
class OptimizationResult:
    """Outcome of :meth:`PoseGraph.optimize` / :meth:`PoseGraph.update`.

    Attributes:
        method: ``"lm"`` or ``"isam2"``.
        initial_error, final_error: graph error (0.5 * chi^2, robust loss applied) before / after.
        iterations: LM iterations (iSAM2: number of ``update`` calls in this step).
        converged: batch: the optimiser stopped before ``max_iterations`` *and* one further
            iteration from the result lowered the error by no more than the tolerances (checked,
            a warning is issued otherwise).  iSAM2: one further relinearising ``update()`` without
            new factors changed the graph error by at most ``tolerance`` (relative); ``None`` when
            not checked (``check_convergence=False``).
        time_s: wall time of the optimisation in seconds.
    """

    method: str
    initial_error: float
    final_error: float
    iterations: int
    converged: bool | None
    time_s: float


@dataclass
class FactorRecord:
    """Bookkeeping of one factor added to the graph (``kind``: prior / odometry / scan_match / loop_closure)."""

    kind: str
    keys: tuple[int, ...]
    measurement: np.ndarray
    information: np.ndarray
    robust: str


@dataclass
class PoseGraph:
    """A GTSAM ``Pose2`` pose graph with batch (LM) and incremental (iSAM2) optimisation.

    Args:
        robust: kernel for loop closures: ``"none"``, ``"huber"`` or ``"cauchy"``.
        robust_k: threshold of that kernel (default :data:`ROBUST_DEFAULT_K`).

    Typical batch use::

        pg = PoseGraph.from_data(read_graph("input_INTEL.g2o"))
        res = pg.optimize()
        poses = pg.optimized_poses()        # {key: array([x, y, theta])}
        cov = pg.marginal_covariance(10)    # 3x3, body frame

    Incremental use: ``add_pose`` / ``add_odometry`` / ``add_loop_closure`` then ``update()`` after
    each step; only the factors and values added since the previous ``update`` go to iSAM2.
    """

    robust: str = "none"
    robust_k: float | None = None
    factors: list[FactorRecord] = field(default_factory=list)

    def __post_init__(self) -> None:
        import gtsam

        self.robust = self._check_robust(self.robust)
        if self.robust_k is not None and not self.robust_k > 0:
            raise ValueError(f"robust_k must be positive, got {self.robust_k!r}")
        self.graph = gtsam.NonlinearFactorGraph()
        self.initial = gtsam.Values()
        self._estimate = None  # gtsam.Values after optimise/update
        self._estimate_source: str | None = None
        self._isam = None
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        self._isam_keys: set[int] = set()

    # ------------------------------------------------------------------ construction
    @staticmethod
    def _check_robust(robust: str | None) -> str:
        robust = "none" if robust is None else str(robust).lower()
        if robust not in ("none", "huber", "cauchy"):
            raise ValueError(f"robust kernel must be 'none', 'huber' or 'cauchy', got {robust!r}")
        return robust

    def _noise(self, info: np.ndarray, robust: str):
        import gtsam

        gaussian = gtsam.noiseModel.Gaussian.Information(info)
        if robust == "none":
            return gaussian
        k = self.robust_k if self.robust_k is not None else ROBUST_DEFAULT_K[robust]
        estimator = (
            gtsam.noiseModel.mEstimator.Huber.Create(k)
            if robust == "huber"
            else gtsam.noiseModel.mEstimator.Cauchy.Create(k)
        )
        return gtsam.noiseModel.Robust.Create(estimator, gaussian)

    @staticmethod
    def _key(key) -> int:
        k = int(key)
        if k < 0 or k != key:
            raise ValueError(f"pose keys must be non-negative integers, got {key!r}")
        return k

    @property
    def keys(self) -> list[int]:
        """Sorted keys that have an initial value."""
        return sorted(int(k) for k in self.initial.keys())

    def has_pose(self, key: int) -> bool:
        return self.initial.exists(self._key(key))

    def add_pose(self, key: int, initial) -> None:
        """Add the initial estimate ``(x, y, theta)`` of a new pose ``key`` (error if it exists)."""
        import gtsam

        k = self._key(key)
        if self.initial.exists(k):
            raise ValueError(f"pose {k} already has an initial value")
        p = _as_pose_array(initial)
        pose = gtsam.Pose2(*p)
        self.initial.insert(k, pose)
        self._pending_values.insert(k, pose)

    def _between(self, kind: str, i, j, measurement, info, robust: str) -> None:
        import gtsam

        ki, kj = self._key(i), self._key(j)
        if ki == kj:
            raise ValueError(f"a between factor needs two different poses, got {ki} -> {kj}")
        z = _as_pose_array(measurement)
        factor = gtsam.BetweenFactorPose2(ki, kj, gtsam.Pose2(*z), self._noise(info, robust))
        self.graph.add(factor)
        self._pending_graph.add(factor)
        self.factors.append(FactorRecord(kind, (ki, kj), z, info, robust))

    def add_prior(self, key: int, pose, information=None, covariance=None, sigmas=None) -> None:
        """Prior ``PriorFactorPose2`` on ``key`` (give information, covariance or sigmas; Gaussian)."""
        import gtsam

        k = self._key(key)
        p = _as_pose_array(pose)
        info = _information_arg(information, covariance, sigmas)
        factor = gtsam.PriorFactorPose2(k, gtsam.Pose2(*p), self._noise(info, "none"))
        self.graph.add(factor)
        self._pending_graph.add(factor)
        self.factors.append(FactorRecord("prior", (k,), p, info, "none"))

    def _guess_from(self, i: int, j: int, z: np.ndarray) -> None:
        """Give pose ``j`` an initial value ``x_i * z`` when it has none (from the best estimate of i)."""
        import gtsam

        if self.initial.exists(j):
            return
        src = self._estimate if self._estimate is not None and self._estimate.exists(i) else self.initial
        if not src.exists(i):
            raise ValueError(f"cannot guess pose {j}: neither {j} nor {i} has a value; call add_pose first")
        guess = src.atPose2(i).compose(gtsam.Pose2(*z))
        self.add_pose(j, [guess.x(), guess.y(), guess.theta()])

    def add_odometry(self, i: int, j: int, measurement, information=None, covariance=None, sigmas=None,
                     robust: str = "none") -> None:
        """Odometry ``BetweenFactorPose2`` ``i -> j`` (Gaussian unless ``robust``).  A missing pose ``j``
        is initialised by composing the best current estimate of ``i`` with the measurement."""
        info = _information_arg(information, covariance, sigmas)
        self._guess_from(self._key(i), self._key(j), _as_pose_array(measurement))
        self._between("odometry", i, j, measurement, info, self._check_robust(robust))

    def is_pending(self, key: int) -> bool:
        """``key`` has a value that the next :meth:`update` hands to iSAM2 for the first time."""
        return bool(self._pending_values.exists(self._key(key)))

    def set_initial(self, key: int, pose) -> None:
        """Replace the initial value of a pose not yet handed to iSAM2 (e.g. by a scan-matched one);
        error if the solver already holds it."""
        import gtsam

        k = self._key(key)
        if not self._pending_values.exists(k):
            raise ValueError(f"pose {k} is not pending (unknown or already in iSAM2)")
        p = gtsam.Pose2(*_as_pose_array(pose))
        self._pending_values.update(k, p)
        self.initial.update(k, p)

    def add_loop_closure(
        self, i: int, j: int, measurement, information=None, covariance=None, sigmas=None, robust: str | None = None
    ) -> None:
        """Loop-closure ``BetweenFactorPose2`` ``i -> j`` with the graph's robust kernel
        (or ``robust=`` for this factor).  Both poses must already have values."""
        info = _information_arg(information, covariance, sigmas)
        for k in (i, j):
            if not self.initial.exists(self._key(k)):
                raise ValueError(f"loop closure {i} -> {j}: pose {k} has no value yet")
        kernel = self.robust if robust is None else self._check_robust(robust)
        self._between("loop_closure", i, j, measurement, info, kernel)

    def add_scan_match(self, i: int, j: int, measurement, information=None, covariance=None, sigmas=None,
                       robust: str = "none") -> None:
        """Scan-matching ``BetweenFactorPose2`` ``i -> j`` (``kind`` ``"scan_match"``; Gaussian unless
        ``robust``): the registered pose of scan ``j`` in the frame of ``i``.  Both poses must have values."""
        info = _information_arg(information, covariance, sigmas)
        for k in (i, j):
            if not self.initial.exists(self._key(k)):
                raise ValueError(f"scan match {i} -> {j}: pose {k} has no value yet")
        self._between("scan_match", i, j, measurement, info, self._check_robust(robust))

    def pose(self, key: int) -> np.ndarray:
        """``(x, y, theta)`` of ``key`` in the latest estimate (initial value if not optimised yet)."""
        k = self._key(key)
        src = self._estimate if self._estimate is not None and self._estimate.exists(k) else self.initial
        p = src.atPose2(k)
        return np.array([p.x(), p.y(), p.theta()])

    @classmethod
    def from_data(
        cls,
        data: PoseGraphData,
        robust: str = "none",
        robust_k: float | None = None,
        prior_information: np.ndarray = GAUGE_PRIOR_INFORMATION,
    ) -> PoseGraph:
        """Graph from file data: all vertices as initial values, sequential edges (``j == i+1``) as
        odometry, others as loop closures, and a gauge prior on each ``FIX`` vertex (or on the
        lowest id when none is fixed) at its file pose."""
        pg = cls(robust=robust, robust_k=robust_k)
        for vid in sorted(data.vertices):
            pg.add_pose(vid, data.vertices[vid])
        anchors = sorted(data.fixed) or ([min(data.vertices)] if data.vertices else [])
        for vid in anchors:
            pg.add_prior(vid, data.vertices[vid], information=prior_information)
        for e in data.edges:
            if e.is_odometry:
                pg.add_odometry(e.i, e.j, e.measurement, information=e.information)
            else:
                pg.add_loop_closure(e.i, e.j, e.measurement, information=e.information)
        return pg

    def to_data(self, poses: dict[int, np.ndarray] | None = None) -> PoseGraphData:
        """File data with ``poses`` (default: the optimised poses, else the initial ones) and the
        between factors as edges (priors are not written; their keys become ``fixed`` when the prior
        is the gauge prior of :meth:`from_data`)."""
        from semgraph.slam.graph_io import Edge2D, PoseGraphData

        if poses is None:
            poses = self.optimized_poses() if self._estimate is not None else self.initial_poses()
        data = PoseGraphData(vertices={k: np.asarray(v, dtype=np.float64) for k, v in sorted(poses.items())})
        for f in self.factors:
            if f.kind == "prior":
                continue
            data.edges.append(Edge2D(f.keys[0], f.keys[1], f.measurement, f.information))
        return data

    # ------------------------------------------------------------------ evaluation
    @staticmethod
    def _values_to_dict(values) -> dict[int, np.ndarray]:
        out = {}
        for k in sorted(int(k) for k in values.keys()):
            p = values.atPose2(k)
            out[k] = np.array([p.x(), p.y(), p.theta()])
        return out

    def initial_poses(self) -> dict[int, np.ndarray]:
        """``{key: array([x, y, theta])}`` of the initial values."""
        return self._values_to_dict(self.initial)

    @property
    def is_optimized(self) -> bool:
        return self._estimate is not None

    def optimized_poses(self) -> dict[int, np.ndarray]:
        """``{key: array([x, y, theta])}`` of the latest estimate (LM or iSAM2); RuntimeError if none."""
        if self._estimate is None:
            raise RuntimeError("the pose graph has not been optimised yet: call optimize() or update()")
        return self._values_to_dict(self._estimate)

    def current_poses(self) -> dict[int, np.ndarray]:
        """``{key: array([x, y, theta])}`` of every pose: the latest estimate where there is one, the
        initial value for poses added since (or for all poses before any optimisation)."""
        return self._values_to_dict(self._current_values())

    def poses_array(self, optimized: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """``(keys (N,), poses (N, 3))`` sorted by key."""
        d = self.optimized_poses() if optimized else self.initial_poses()
        keys = np.array(list(d), dtype=np.int64)
        return keys, np.array(list(d.values())).reshape(-1, 3)

    def error(self, poses: dict[int, np.ndarray] | None = None) -> float:
        """Graph error ``0.5 * chi^2`` at ``poses`` (default: latest estimate, initial values for poses
        not yet optimised)."""
        import gtsam

        if poses is None:
            values = self._current_values()
        else:
            values = gtsam.Values()
            for k, p in poses.items():
                values.insert(self._key(k), gtsam.Pose2(*_as_pose_array(p)))
        return float(self.graph.error(values))

    def _check_solvable(self) -> None:
        if self.graph.size() == 0:
            raise ValueError("the pose graph has no factors")
        if not any(f.kind == "prior" for f in self.factors):
            warnings.warn(
                "pose graph has no prior: the gauge is free and the problem is rank deficient; "
                "add_prior() on one pose",
                UserWarning,
                stacklevel=3,
            )

    # ------------------------------------------------------------------ batch
    def optimize(
        self,
        method: str = "dogleg",
        max_iterations: int = 100,
        relative_error_tol: float = 1e-6,
        absolute_error_tol: float = 1e-6,
        linear_solver: str = "qr",
    ) -> OptimizationResult:
        """Batch non-linear least squares from the initial values.

        Args:
            method: ``"lm"`` (``gtsam.LevenbergMarquardtOptimizer``, diagonal damping), ``"dogleg"``
                (Powell's dogleg trust region, ``gtsam.DoglegOptimizer``) or ``"gauss_newton"``.
                On badly conditioned real graphs (the g2o Intel graph has information eigenvalues from
                11 to 2.7e12) LM from the odometry guess can stall in small damped steps while dogleg
                converges (measured: LM 100 iterations, error 1.3e4 and 17 m off the reference;
                dogleg 19 iterations, error 108, 2 mm off), hence the default ``"dogleg"``.
            linear_solver: ``"qr"`` (multifrontal QR: robust to ill-conditioned information) or
                ``"cholesky"`` (multifrontal Cholesky: faster, fails on near-singular systems).

        Non-convergence (``max_iterations`` reached) is reported in the result and as a warning.
        """
        import gtsam

        self._check_solvable()
        solvers = {"qr": "MULTIFRONTAL_QR", "cholesky": "MULTIFRONTAL_CHOLESKY"}
        if linear_solver not in solvers:
            raise ValueError(f"linear_solver must be 'qr' or 'cholesky', got {linear_solver!r}")
        if method == "lm":
            params = gtsam.LevenbergMarquardtParams()
            params.setDiagonalDamping(True)
            make = gtsam.LevenbergMarquardtOptimizer
        elif method == "dogleg":
            params = gtsam.DoglegParams()
            make = gtsam.DoglegOptimizer
        elif method == "gauss_newton":
            params = gtsam.GaussNewtonParams()
            make = gtsam.GaussNewtonOptimizer
        else:
            raise ValueError(f"method must be 'lm', 'dogleg' or 'gauss_newton', got {method!r}")
        params.setLinearSolverType(solvers[linear_solver])
        params.setMaxIterations(int(max_iterations))
        params.setRelativeErrorTol(relative_error_tol)
        params.setAbsoluteErrorTol(absolute_error_tol)
        t0 = time.perf_counter()
        initial_error = float(self.graph.error(self.initial))
        optimizer = make(self.graph, self.initial, params)
        try:
            self._estimate = optimizer.optimize()
        except RuntimeError as exc:  # IndeterminantLinearSystemException and friends
            raise ValueError(
                f"pose-graph optimisation failed (is every pose constrained? try linear_solver='qr'): {exc}"
            ) from exc
        iterations = int(optimizer.iterations())
        self._estimate_source = method
        final_error = float(self.graph.error(self._estimate))
        converged = iterations < max_iterations
        if converged:
            # measured check: one more iteration from the result must not lower the error by more
            # than the tolerances (GTSAM also stops on a failed trust-region step)
            check = make(self.graph, self._estimate, params)
            try:
                check.iterate()
                gain = final_error - float(check.error())
            except RuntimeError:
                gain = 0.0
            converged = gain <= max(absolute_error_tol, relative_error_tol * final_error)
        if not converged:
            warnings.warn(
                f"{method} did not converge (stopped after {iterations} of max_iterations={max_iterations}; "
                "a further iteration still lowers the error)",
                RuntimeWarning,
                stacklevel=2,
            )
        return OptimizationResult(
            method, initial_error, final_error, iterations, converged, time.perf_counter() - t0
        )

    # ------------------------------------------------------------------ incremental
    def _make_isam(self, relinearize_threshold: float, relinearize_skip: int, factorization: str):
        import gtsam

        params = gtsam.ISAM2Params()
        params.setFactorization(factorization.upper())
        params.setRelinearizeThreshold(relinearize_threshold)
        params.relinearizeSkip = relinearize_skip
        return gtsam.ISAM2(params)

    def update(
        self,
        extra_iterations: int = 0,
        relinearize_threshold: float = 0.1,
        relinearize_skip: int = 1,
        factorization: str = "qr",
        compute_error: bool = True,
        check_convergence: bool | None = None,
        tolerance: float = 1e-6,
    ) -> OptimizationResult:
        """One incremental iSAM2 step with the factors and values added since the last ``update``.

        ``extra_iterations`` further ``isam.update()`` calls (no new factors) let the relinearisation
        settle after a large loop closure.  The iSAM2 parameters apply when the solver is created
        (first call); ``factorization`` is ``"qr"`` (robust) or ``"cholesky"``.
        ``compute_error=False`` skips the two full-graph error evaluations (O(factors) each) and
        reports NaN errors -- use it when feeding thousands of poses one by one.
        ``check_convergence`` (default: ``compute_error``) runs one more ``update()`` without new
        factors and reports ``converged`` = the graph error changed by at most ``tolerance``
        (relative); unchecked, ``converged`` is ``None``.
        """
        import gtsam

        if self._isam is None:
            self._check_solvable()
            if factorization not in ("qr", "cholesky"):
                raise ValueError(f"factorization must be 'qr' or 'cholesky', got {factorization!r}")
            self._isam = self._make_isam(relinearize_threshold, relinearize_skip, factorization)
        t0 = time.perf_counter()
        before = float(self.graph.error(self._current_values())) if compute_error else float("nan")
        try:
            self._isam.update(self._pending_graph, self._pending_values)
            for _ in range(int(extra_iterations)):
                self._isam.update()
        except RuntimeError as exc:
            raise ValueError(f"iSAM2 update failed (is every new pose constrained?): {exc}") from exc
        self._isam_keys.update(int(k) for k in self._pending_values.keys())
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        self._estimate = self._isam.calculateEstimate()
        self._estimate_source = "isam2"
        after = float(self.graph.error(self._estimate)) if compute_error else float("nan")
        iterations = 1 + int(extra_iterations)
        converged: bool | None = None
        if compute_error if check_convergence is None else check_convergence:
            after = float(self.graph.error(self._estimate))
            self._isam.update()
            self._estimate = self._isam.calculateEstimate()
            iterations += 1
            settled = float(self.graph.error(self._estimate))
            converged = abs(after - settled) <= tolerance * max(1.0, abs(after))
            after = settled
        return OptimizationResult("isam2", before, after, iterations, converged, time.perf_counter() - t0)

    def _current_values(self):
        """Best estimate where available, initial values for poses added since (a new ``gtsam.Values``)."""
        import gtsam

        if self._estimate is None:
            return gtsam.Values(self.initial)
        values = gtsam.Values(self._estimate)
        for k in self.initial.keys():
            if not values.exists(k):
                values.insert(k, self.initial.atPose2(k))
        return values

    # ------------------------------------------------------------------ marginals
    def marginal_covariance(self, key: int) -> np.ndarray:
        """``(3, 3)`` marginal covariance of pose ``key`` at the latest estimate (tangent space at the
        pose, (x, y, theta) order; metres^2, radians^2).  Uses iSAM2's Bayes tree after
        :meth:`update`, ``gtsam.Marginals`` after :meth:`optimize`."""
        return self.marginal_covariances([key])[self._key(key)]

    def marginal_covariances(self, keys: Iterable[int] | None = None) -> dict[int, np.ndarray]:
        """``{key: (3, 3) covariance}`` for ``keys`` (default all) -- one factorisation for all of them."""
        import gtsam

        if self._estimate is None:
            raise RuntimeError("marginals need an estimate: call optimize() or update() first")
        keys = self.keys if keys is None else [self._key(k) for k in keys]
        if self._pending_graph.size() and self._estimate_source != "isam2" and any(
            not self._estimate.exists(k) for k in self.initial.keys()
        ):
            raise RuntimeError("poses were added after the last optimisation: call optimize() again")
        for k in keys:
            if not self._estimate.exists(k):
                raise KeyError(f"pose {k} is not in the estimate")
        if self._estimate_source == "isam2" and self._isam is not None and not self._pending_graph.size():
            try:
                return {k: np.array(self._isam.marginalCovariance(k)) for k in keys}
            except RuntimeError:
                pass  # fall through to the sparse route
        try:
            marginals = gtsam.Marginals(self.graph, self._estimate)
            return {k: np.array(marginals.marginalCovariance(k)) for k in keys}
        except RuntimeError:
            # gtsam.Marginals uses Cholesky, which rejects nearly singular systems (very stiff
            # information); solve the Gauss-Newton information matrix with sparse LU instead.
            return self._sparse_marginals(keys)

    def _sparse_marginals(self, keys: list[int]) -> dict[int, np.ndarray]:
        """Marginal covariances from ``H = J^T J`` at the estimate (scipy sparse LU, 3 solves per key)."""
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        gfg = self.graph.linearize(self._estimate)
        ijs = gfg.sparseJacobian_()
        # GTSAM orders the columns of sparseJacobian by ascending key; the last column is b.
        rows, cols, vals = ijs[0].astype(np.int64) - 1, ijs[1].astype(np.int64) - 1, ijs[2]
        all_keys = sorted(int(k) for k in self._estimate.keys())
        n = 3 * len(all_keys)
        keep = cols < n
        jac = sp.csc_matrix((vals[keep], (rows[keep], cols[keep])), shape=(int(rows.max()) + 1, n))
        lu = splu((jac.T @ jac).tocsc())
        index = {k: 3 * i for i, k in enumerate(all_keys)}
        out = {}
        for k in keys:
            rhs = np.zeros((n, 3))
            rhs[index[k] : index[k] + 3] = np.eye(3)
            sol = lu.solve(rhs)
            block = sol[index[k] : index[k] + 3]
            out[k] = 0.5 * (block + block.T)
        return out
