"""2-D laser scan registration: point-to-line ICP against a local point map (scipy ``cKDTree``).

Conventions: points are ``(n, 2)`` arrays in metres; a pose is ``(x, y, theta)`` (metres, radians)
in the world frame; a scan's points are in the robot (= laser) frame and map to the world as
``R(theta) p + (x, y)``.

:class:`PointMap` holds world points with unit normals estimated by PCA over each point's ``k``
nearest neighbours (points whose neighbourhood is not line-like get no normal and are not used as
targets).  :func:`match_scan` runs Gauss-Newton point-to-line ICP (Censi 2008; Segal et al. 2009) with
Huber-weighted residuals and a correspondence gate that shrinks from ``max_distance`` to
``min_distance``; it returns the registered pose with a covariance from the match:
``sigma^2 (J^T J)^-1 * inflation`` with ``sigma`` the RMS point-to-line residual of the inliers
(floored at ``min_sigma``), expressed in the world frame ``(x, y, theta)``.  :func:`world_to_body_covariance`
turns it into the body-frame (GTSAM ``Pose2`` tangent) covariance used by between factors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


def scan_to_points(ranges, angles, max_range: float, min_range: float = 0.0) -> np.ndarray:
    """Robot-frame ``(n, 2)`` end points of the beams with a real return (``min_range < r < max_range``)."""
    r = np.asarray(ranges, dtype=np.float64).reshape(-1)
    a = np.asarray(angles, dtype=np.float64).reshape(-1)
    if r.shape != a.shape:
        raise ValueError(f"ranges and angles must have the same length, got {r.shape} and {a.shape}")
    ok = np.isfinite(r) & (r > max(min_range, 1e-6)) & (r < 0.999 * max_range)
    return np.column_stack([r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok])])


def transform_points(pose, points: np.ndarray) -> np.ndarray:
    """``(n, 2)`` robot-frame points -> world frame under ``pose``."""
    x, y, th = (float(v) for v in pose)
    c, s = np.cos(th), np.sin(th)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return np.column_stack([c * p[:, 0] - s * p[:, 1] + x, s * p[:, 0] + c * p[:, 1] + y])


def world_to_body_covariance(pose, covariance: np.ndarray) -> np.ndarray:
    """World-frame ``(x, y, theta)`` covariance of ``pose`` -> GTSAM body-frame (tangent) covariance."""
    th = float(pose[2])
    c, s = np.cos(th), np.sin(th)
    a = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # R^T on the translation block
    out = a @ np.asarray(covariance, dtype=np.float64) @ a.T
    return 0.5 * (out + out.T)


@dataclass
class PointMap:
    """World points ``(m, 2)`` with unit ``normals`` ``(m, 2)`` and a KD-tree over them."""

    points: np.ndarray
    normals: np.ndarray
    tree: cKDTree

    @classmethod
    def from_points(cls, points: np.ndarray, k: int = 6, max_neighbour_distance: float = 0.6,
                    max_flatness: float = 0.2) -> PointMap:
        """Estimate normals by PCA over the ``k`` nearest neighbours (within ``max_neighbour_distance``
        metres); keep points whose smaller/larger eigenvalue ratio is below ``max_flatness``."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if len(pts) < k:
            return cls(np.zeros((0, 2)), np.zeros((0, 2)), cKDTree(np.zeros((0, 2))))
        tree = cKDTree(pts)
        d, idx = tree.query(pts, k=k, distance_upper_bound=max_neighbour_distance)
        valid = np.isfinite(d)
        idx = np.where(valid, idx, np.arange(len(pts))[:, None])
        nb = pts[idx]  # (m, k, 2); missing neighbours repeat the point itself
        cnt = valid.sum(1)
        w = valid[..., None].astype(np.float64)
        mean = (nb * w).sum(1) / np.maximum(cnt, 1)[:, None]
        dv = (nb - mean[:, None, :]) * w
        sxx = (dv[..., 0] ** 2).sum(1)
        syy = (dv[..., 1] ** 2).sum(1)
        sxy = (dv[..., 0] * dv[..., 1]).sum(1)
        # closed-form eigen-decomposition of the 2x2 scatter matrix
        tr, det = sxx + syy, sxx * syy - sxy**2
        disc = np.sqrt(np.maximum(tr * tr / 4 - det, 0.0))
        lmax, lmin = tr / 2 + disc, tr / 2 - disc
        ang = 0.5 * np.arctan2(2 * sxy, sxx - syy)  # direction of the major axis
        normals = np.column_stack([-np.sin(ang), np.cos(ang)])
        keep = (cnt >= 3) & (lmin <= max_flatness * np.maximum(lmax, 1e-12))
        pts, normals = pts[keep], normals[keep]
        return cls(pts, normals, cKDTree(pts) if len(pts) else cKDTree(np.zeros((0, 2))))

    @classmethod
    def from_frames(cls, frames) -> PointMap:
        """Union of per-frame maps: ``frames`` yields ``(pose, points (n, 2), normals (n, 2))`` in each
        frame's robot coordinates (normals estimated once per frame); only the KD-tree is rebuilt."""
        pts, nrm = [], []
        for pose, p, n in frames:
            pts.append(transform_points(pose, p))
            c, s = np.cos(pose[2]), np.sin(pose[2])
            nrm.append(np.column_stack([c * n[:, 0] - s * n[:, 1], s * n[:, 0] + c * n[:, 1]]))
        if not pts:
            return cls(np.zeros((0, 2)), np.zeros((0, 2)), cKDTree(np.zeros((0, 2))))
        points = np.vstack(pts)
        return cls(points, np.vstack(nrm), cKDTree(points))

    def __len__(self) -> int:
        return len(self.points)


@dataclass
class ScanMatch:
    """Result of :func:`match_scan`.

    Attributes:
        pose: registered world pose ``(3,)`` of the scan.
        covariance: ``(3, 3)`` world-frame covariance of ``pose`` (m^2, rad^2).
        inlier_fraction: fraction of the scan's points within ``inlier_distance`` of a map line.
        rms: RMS point-to-line distance of those inliers (metres).
        iterations: Gauss-Newton iterations run.
        converged: the last step was below ``tolerance`` (not just ``max_iterations`` reached).
        n_points: points of the scan used.
    """

    pose: np.ndarray
    covariance: np.ndarray
    inlier_fraction: float
    rms: float
    iterations: int
    converged: bool
    n_points: int

    def max_std(self) -> float:
        """Largest translational standard deviation (metres): large in degenerate (corridor) matches."""
        return float(np.sqrt(max(np.linalg.eigvalsh(self.covariance[:2, :2]).max(), 0.0)))


def match_scan(points: np.ndarray, target: PointMap, initial_pose, *, max_iterations: int = 20,
               max_distance: float = 1.0, min_distance: float = 0.25, inlier_distance: float = 0.1,
               huber: float = 0.05, tolerance: float = 1e-3, min_sigma: float = 0.01,
               inflation: float = 4.0) -> ScanMatch | None:
    """Register robot-frame ``points`` ``(n, 2)`` onto ``target`` starting at ``initial_pose``.

    Returns ``None`` when fewer than 10 correspondences are found (nothing to match).  Distances in
    metres; ``huber`` is the Huber threshold on point-to-line residuals; ``tolerance`` the step size
    (metres + radians) below which the iteration has converged.
    """
    src = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(src) < 10 or len(target) < 10:
        return None
    pose = np.asarray(initial_pose, dtype=np.float64).reshape(3).copy()
    gate = float(max_distance)
    converged = False
    it = 0
    for it in range(1, int(max_iterations) + 1):  # noqa: B007 - the iteration count is reported after the loop
        q = transform_points(pose, src)
        d, j = target.tree.query(q, distance_upper_bound=gate)
        ok = np.isfinite(d)
        if ok.sum() < 10:
            return None
        qs, n, m = q[ok], target.normals[j[ok]], target.points[j[ok]]
        r = np.einsum("ij,ij->i", qs - m, n)
        rel = qs - pose[:2]  # R p
        jac = np.column_stack([n[:, 0], n[:, 1], -rel[:, 1] * n[:, 0] + rel[:, 0] * n[:, 1]])
        ar = np.abs(r)
        w = np.where(ar <= huber, 1.0, huber / np.maximum(ar, 1e-12))
        h = jac.T @ (jac * w[:, None])
        g = jac.T @ (w * r)
        try:
            step = -np.linalg.solve(h + 1e-9 * np.eye(3), g)
        except np.linalg.LinAlgError:
            return None
        pose += step
        pose[2] = (pose[2] + np.pi) % (2 * np.pi) - np.pi
        gate = max(min_distance, 0.7 * gate)
        if np.abs(step[:2]).sum() + abs(step[2]) < tolerance and gate <= min_distance:
            converged = True
            break
    # final statistics at the registered pose
    q = transform_points(pose, src)
    d, j = target.tree.query(q, distance_upper_bound=min_distance)
    ok = np.isfinite(d)
    if ok.sum() < 10:
        return None
    n, m = target.normals[j[ok]], target.points[j[ok]]
    r = np.einsum("ij,ij->i", q[ok] - m, n)
    inl = np.abs(r) <= inlier_distance
    if inl.sum() < 10:
        return None
    rel = q[ok][inl] - pose[:2]
    nn = n[inl]
    jac = np.column_stack([nn[:, 0], nn[:, 1], -rel[:, 1] * nn[:, 0] + rel[:, 0] * nn[:, 1]])
    sigma = max(float(np.sqrt(np.mean(r[inl] ** 2))), min_sigma)
    h = jac.T @ jac
    try:
        cov = np.linalg.inv(h + 1e-9 * np.eye(3)) * sigma**2 * inflation
    except np.linalg.LinAlgError:
        return None
    cov = 0.5 * (cov + cov.T)
    return ScanMatch(pose, cov, float(inl.sum() / len(src)), float(np.sqrt(np.mean(r[inl] ** 2))), it,
                     converged, len(src))


@dataclass
class CorrelativeResult:
    """Best pose of :func:`correlative_search` and its ``score`` (mean likelihood of the scan's points
    on the target's likelihood field, in ``[0, 1]``; the odometry prior is not included)."""

    pose: np.ndarray
    score: float


def likelihood_field(points: np.ndarray, lo: np.ndarray, shape: tuple[int, int], resolution: float,
                     sigma: float) -> np.ndarray:
    """``shape`` grid (cells of ``resolution`` m, cell ``(0, 0)`` with lower corner ``lo``) of
    ``exp(-d^2 / (2 sigma^2))``, ``d`` the distance (m) from the cell centre to the nearest of ``points``."""
    import cv2

    free = np.full(shape, 255, dtype=np.uint8)
    ij = np.floor((np.asarray(points, dtype=np.float64) - lo) / resolution).astype(np.int64)
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < shape[0]) & (ij[:, 1] >= 0) & (ij[:, 1] < shape[1])
    if not ok.any():
        return np.zeros(shape, dtype=np.float32)
    free[ij[ok, 0], ij[ok, 1]] = 0
    d = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * np.float32(resolution)
    return np.exp(np.float32(-0.5 / sigma**2) * d * d)


def correlative_search(points: np.ndarray, target: PointMap, initial_pose, *, linear_window: float = 0.5,
                       angular_window: float = 0.5, linear_step: float = 0.1, angular_step: float = 0.025,
                       resolution: float = 0.05, sigma: float = 0.1, max_points: int = 200,
                       max_reach: float = 10.0, prior_sigmas: tuple[float, float] | None = None) -> CorrelativeResult | None:
    """Exhaustive (correlative) search for the pose of robot-frame ``points`` on ``target``.

    Every pose ``initial_pose + (dx, dy, dtheta)`` with ``|dx|, |dy| <= linear_window`` (metres, on a
    ``linear_step`` lattice) and ``|dtheta| <= angular_window`` (radians, ``angular_step`` apart) is
    scored by the mean of a likelihood field of the target points (:func:`likelihood_field`, ``sigma``
    metres, cells of ``resolution`` metres, max-filtered over half a lattice step so that the coarse
    lattice does not miss a peak) at the scan's points within ``max_reach`` metres of the robot (at most
    ``max_points``, evenly subsampled).
    ``prior_sigmas = (sigma_xy, sigma_theta)`` multiplies the score by a Gaussian prior around
    ``initial_pose`` (ties in corridors go to the prediction).  The result is meant as the start of
    :func:`match_scan`, which refines it to sub-lattice accuracy (Olson 2009, "Real-time correlative
    scan matching", without the multi-resolution bound).  ``None`` when the scan (within
    ``max_reach``) or the target near the scan has fewer than 10 points.
    """
    import cv2

    src = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(src) < 10 or len(target) < 10:
        return None
    src = src[np.hypot(src[:, 0], src[:, 1]) <= max_reach]
    if len(src) < 10:
        return None
    if len(src) > max_points:
        src = src[np.linspace(0, len(src) - 1, max_points).astype(np.int64)]
    pose0 = np.asarray(initial_pose, dtype=np.float64).reshape(3)
    reach = float(np.hypot(src[:, 0], src[:, 1]).max()) + linear_window + 2 * sigma
    lo = pose0[:2] - reach
    n = int(np.ceil(2 * reach / resolution)) + 1
    near = target.points[np.all(np.abs(target.points - pose0[:2]) <= reach, axis=1)]
    if len(near) < 10:
        return None
    field_ = likelihood_field(near, lo, (n, n), resolution, sigma)
    cells = max(1, int(round(linear_step / resolution)))
    if cells > 1:  # grey dilation = max filter over a cells x cells window
        field_ = cv2.dilate(field_, np.ones((cells, cells), np.uint8))
    offs = np.arange(-int(round(linear_window / resolution)), int(round(linear_window / resolution)) + 1, cells)
    dthetas = np.arange(-angular_window, angular_window + 1e-12, angular_step)
    # every rotation at once: (r, m) cell indices of the rotated points, then (r, k, k) mean scores
    th = pose0[2] + dthetas
    c, sn = np.cos(th)[:, None], np.sin(th)[:, None]
    qx = c * src[None, :, 0] - sn * src[None, :, 1] + pose0[0]
    qy = sn * src[None, :, 0] + c * src[None, :, 1] + pose0[1]
    ix = np.floor((qx - lo[0]) / resolution).astype(np.intp)
    iy = np.floor((qy - lo[1]) / resolution).astype(np.intp)
    # windows[i, j, b] = field[i, j + offs[b]] is a view; gathering whole rows of it copies contiguous
    # runs (2.4x faster than one index per (rotation, point, dx, dy), same values in the same order).
    # Every index is inside the field: a rotated point lies within its range of the robot, i.e. at
    # least linear_window + 2 sigma from the field's edge, and no offset exceeds linear_window.
    span = int(offs[-1] - offs[0] + 1)
    windows = np.lib.stride_tricks.sliding_window_view(field_, span, axis=1)[:, :, ::cells]
    row = ix[:, :, None] + offs[None, None, :]  # (r, m, k)
    col = (iy + offs[0])[:, :, None]  # (r, m, 1)
    if row.min() < 0 or row.max() >= n or col.min() < 0 or col.max() >= windows.shape[1]:
        raise RuntimeError("correlative_search: a lattice pose fell outside the likelihood field (bug)")
    raw = windows[row, col].mean(axis=1, dtype=np.float64)  # (r, m, k, k) -> (r, k, k)
    score = raw
    if prior_sigmas is not None:
        txy = offs * resolution
        prior_t = np.exp(-0.5 * (txy[:, None] ** 2 + txy[None, :] ** 2) / prior_sigmas[0] ** 2)
        score = raw * prior_t[None] * np.exp(-0.5 * (dthetas / prior_sigmas[1]) ** 2)[:, None, None]
    r, a, b = np.unravel_index(int(np.argmax(score)), score.shape)
    best_raw = float(raw[r, a, b])
    best = np.array([pose0[0] + offs[a] * resolution, pose0[1] + offs[b] * resolution, pose0[2] + dthetas[r]])
    best[2] = (best[2] + np.pi) % (2 * np.pi) - np.pi
    return CorrelativeResult(best, best_raw)
