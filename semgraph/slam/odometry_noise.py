"""Odometry noise measured from the run itself: a variance scale for the configured motion model.

A configured odometry covariance (e.g. :func:`semgraph.robot_logs.motion_covariance`) is a guess; raw wheel
odometry can be far worse (a systematic heading bias, slip) and a pose graph that trusts it too much follows
the odometry instead of the scan matches, so loop closures are not found.  Each accepted sequential scan
match is an independent look at the odometry: the **residual** ``r = match increment - odometry increment``
(both ``(dx, dy, dtheta)`` in the earlier scan's frame, metres / radians).  Per axis ``a`` it is normalised
by the configured odometry standard deviation of that increment, ``u_a = r_a / s_a`` (so the motion
model's dependence on distance and turn is kept; only its scale is measured), and the match factor's own
variance enters as ``v_a = m_a^2 / s_a^2``.  Over a window of the last :attr:`OdometryNoise.window`
samples (robust statistics: a wrong match or a slip is one sample of many):

* **heading bias**: ``b = median(u_theta)``, shrunk towards 0 by ``CONFIDENCE_Z`` of its standard
  errors (:func:`normalised_bias`); later increments are corrected by ``b * s_theta`` radians
  (:meth:`OdometryNoise.correct`).  A heading bias is the odometry error that matters most (it turns
  into a position error growing with the square of the distance) and it is the robot's (wheel
  diameters, gyro drift); a *translational* bias between odometry and matches may as well be the
  matcher's (e.g. a scan time offset), so it is not corrected -- it counts as noise below.
* **variance scale** of the motion model per axis,
  ``k_a^2 = T_a - median(v_a) - CONFIDENCE_Z * se(T_a)``, never below 1, with
  ``T_a = loc_a^2 + (MAD_GAUSSIAN * MAD(u_a))^2`` and ``loc_a = median(u_a)`` for x and y (to a
  zero-mean factor an uncorrected bias is noise), 0 for the corrected heading: the squared bias plus the
  squared spread minus what the match noise explains, minus ``CONFIDENCE_Z`` standard errors of ``T_a``
  (:func:`total_standard_error`): when the match noise dominates (odometry as good as configured, a
  sharp match floor) a window of 50 residuals cannot tell the odometry's share, and its plain estimate
  would wander by several configured variances; the lower confidence bound inflates only what the window
  shows beyond its own sampling error.

The configured covariance is a floor (``k_a >= 1``); nothing changes until
:attr:`OdometryNoise.min_samples` residuals are in.  The scale multiplies the variances per axis:
``cov' = cov + diag((k^2 - 1) * diag(cov))`` (body frame; a positive semi-definite matrix is added, so
``cov' >= cov`` in the Loewner order; for the diagonal motion models of the logs this is
``diag(k) cov diag(k)``).  The residuals are always taken against the *uncorrected* odometry.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

#: MAD -> standard deviation of a Gaussian (1 / 0.6745)
MAD_GAUSSIAN = 1.482602218505602
#: asymptotic efficiency of the MAD (0.368) and of the median (2 / pi) relative to the standard deviation
#: and the mean of a Gaussian sample
MAD_EFFICIENCY = 0.3675
MEDIAN_EFFICIENCY = 2 / np.pi
#: standard errors subtracted from the estimate (one-sided ~98 % lower bound)
CONFIDENCE_Z = 2.0
#: axes whose bias is corrected (and so not counted as noise): the heading only (module docstring)
CORRECTED_AXES = np.array([False, False, True])


def odometry_residual(odometry_increment, match_increment) -> np.ndarray:
    """``match - odometry`` increment, ``(dx, dy, dtheta)`` in the earlier scan's frame (metres, radians;
    heading wrapped to ``[-pi, pi)``)."""
    r = np.asarray(match_increment, dtype=np.float64) - np.asarray(odometry_increment, dtype=np.float64)
    r[2] = (r[2] + np.pi) % (2 * np.pi) - np.pi
    return r


def normalised_residual(residual, odometry_variance, match_variance) -> tuple[np.ndarray, np.ndarray]:
    """``(u, v)``: the residual in configured odometry standard deviations and the match variance in
    configured odometry variances, per axis (dimensionless).  Variances are the diagonals (m^2, m^2,
    rad^2) of the configured odometry covariance of the increment and of the match factor's covariance."""
    s2 = np.maximum(np.asarray(odometry_variance, dtype=np.float64), 1e-18)
    return np.asarray(residual, dtype=np.float64) / np.sqrt(s2), np.asarray(match_variance, dtype=np.float64) / s2


def _median_spread(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-column median and MAD-based standard deviation of ``(n, 3)`` rows."""
    med = np.median(u, axis=0)
    return med, MAD_GAUSSIAN * np.median(np.abs(u - med), axis=0)


def variance_scale(u: np.ndarray, v: np.ndarray, min_samples: int, z: float = CONFIDENCE_Z,
                   centred: np.ndarray = CORRECTED_AXES) -> np.ndarray:
    """Per-axis variance scale ``k^2 >= 1`` (module docstring) from the ``(n, 3)`` normalised residuals
    ``u`` and match variances ``v`` of a window, ``z`` standard errors below the estimate (0: the
    estimate itself); on the ``centred`` axes (bias corrected) the spread only; ones when fewer than
    ``min_samples`` rows."""
    u = np.asarray(u, dtype=np.float64).reshape(-1, 3)
    v = np.asarray(v, dtype=np.float64).reshape(-1, 3)
    if len(u) < max(1, min_samples):
        return np.ones(3)
    med, spread = _median_spread(u)
    loc = np.where(centred, 0.0, med)
    total = loc * loc + spread * spread
    se = total_standard_error(loc, spread, len(u))
    return np.maximum(1.0, total - np.median(v, axis=0) - z * se)


def normalised_bias(u: np.ndarray, min_samples: int, axes: np.ndarray = CORRECTED_AXES,
                    z: float = CONFIDENCE_Z) -> np.ndarray:
    """Per-axis ``median(u)`` shrunk towards 0 by ``z`` of its standard errors (soft threshold: only what
    the window shows beyond its sampling error) on ``axes``, 0 elsewhere and everywhere with fewer than
    ``min_samples`` rows: the odometry's bias in configured standard deviations (match minus odometry)."""
    u = np.asarray(u, dtype=np.float64).reshape(-1, 3)
    if len(u) < max(1, min_samples):
        return np.zeros(3)
    med, spread = _median_spread(u)
    se = spread / np.sqrt(MEDIAN_EFFICIENCY * len(u))
    return np.where(axes, med - np.clip(med, -z * se, z * se), 0.0)


def total_standard_error(loc: np.ndarray, spread: np.ndarray, n: int) -> np.ndarray:
    """Large-sample standard error of ``loc^2 + spread^2`` for a Gaussian sample of ``n`` (``loc``: its
    median, ``spread``: its MAD-based standard deviation; same units as ``loc^2``)."""
    se_loc = spread / np.sqrt(MEDIAN_EFFICIENCY * n)
    se_spread2 = spread * spread * np.sqrt(2.0 / (MAD_EFFICIENCY * n))
    return np.sqrt(np.square(2.0 * loc * se_loc) + np.square(se_spread2))


def scale_covariance(covariance: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``cov + diag((scale - 1) * diag(cov))``: variances times ``scale`` (per axis, taken as >= 1),
    covariances kept, never smaller than ``cov`` (Loewner order)."""
    cov = np.asarray(covariance, dtype=np.float64)
    return cov + np.diag((np.maximum(1.0, np.asarray(scale, dtype=np.float64)) - 1.0) * np.diag(cov))


@dataclass
class OdometryNoise:
    """Running estimate of the odometry variance scale (see the module docstring).

    ``window``: residuals kept (the last accepted sequential matches); ``min_samples``: residuals before
    the scale departs from 1 and the bias from 0.  ``scale``: current per-axis variance scale
    ``(k_x^2, k_y^2, k_theta^2)``; ``bias``: current normalised bias (configured standard deviations,
    match minus odometry; heading only); ``n_samples``: residuals seen in total."""

    window: int = 50
    min_samples: int = 10
    u: deque = field(init=False)
    v: deque = field(init=False)
    scale: np.ndarray = field(default_factory=lambda: np.ones(3))
    bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    n_samples: int = 0

    def __post_init__(self) -> None:
        self.u = deque(maxlen=self.window)   # the window: the oldest residual drops out
        self.v = deque(maxlen=self.window)

    def add(self, odometry_increment, match_increment, odometry_covariance, match_covariance) -> np.ndarray:
        """One accepted match: the (uncorrected) odometry increment since the earlier scan with its
        configured covariance ``(3, 3)`` and the match increment with its factor covariance ``(3, 3)``
        (earlier scan's frame); updates :attr:`scale` and :attr:`bias` (normalised) and returns the scale."""
        u, v = normalised_residual(odometry_residual(odometry_increment, match_increment),
                                   np.diag(odometry_covariance), np.diag(match_covariance))
        self.u.append(u)
        self.v.append(v)
        self.n_samples += 1
        window = np.array(self.u)
        self.scale = variance_scale(window, np.array(self.v), self.min_samples)
        self.bias = normalised_bias(window, self.min_samples)
        return self.scale

    def correct(self, increment, covariance: np.ndarray) -> np.ndarray:
        """An odometry increment ``(dx, dy, dtheta)`` with its configured covariance, corrected by the
        current bias (``bias * configured std`` per axis; metres, radians)."""
        return np.asarray(increment, dtype=np.float64) + self.bias * np.sqrt(np.diag(covariance))

    def apply(self, covariance: np.ndarray) -> np.ndarray:
        """The configured covariance inflated by the current scale (never smaller)."""
        return scale_covariance(covariance, self.scale)
