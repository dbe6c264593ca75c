"""UKF building blocks (docs/models.md section 5.1) and the own-state filter's model.

The state of every filter here starts with ``(x, y, phi)`` in the ENU plane
(``phi`` from East, counter-clockwise). Angles cannot be averaged or subtracted
as numbers, so filterpy gets wrap-aware mean and residual functions: the mean
of an angle is the direction of the weighted sum of unit vectors (a weight may
be negative: Julier's centre point) and every residual is wrapped to (-pi, pi].

The own-state filter knows its own maneuver: the flight controller reports the
speed it flies (GLOBAL_POSITION_INT vx, vy) and its turn rate (ATTITUDE), so
the prediction is the unicycle step of docs/models.md section 1 with those inputs,
and GPS (x, y) plus the compass heading (ATTITUDE yaw) update it. Its model
(`OwnFilterModel`) has one home here; it runs in two implementations:
`estimators.own_filter.OwnStateUkf` (filterpy's UKF, the reference) and
`estimators.own_filter_compiled.OwnStateFilter` (compiled, what companions run).

Nothing here imports filterpy: its package imports every subpackage, scipy.stats
among them (17 MB and 0.5 s per process), and the node processes do not need it.
The Julier weights below are filterpy's formula; a test compares them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from comms.angles import wrap_angle
from comms.geometry import unicycle_step

PHI = 2  # index of the heading in every state vector here


def angle_mean(angles: np.ndarray, weights: np.ndarray, axis: int = 0) -> np.ndarray:
    """Weighted circular mean along ``axis`` (weights may be negative; they sum to 1)."""
    if angles.ndim == 1:
        return math.atan2(float(np.dot(weights, np.sin(angles))),
                          float(np.dot(weights, np.cos(angles))))
    s = np.tensordot(weights, np.sin(angles), axes=([0], [axis]))
    c = np.tensordot(weights, np.cos(angles), axes=([0], [axis]))
    return np.arctan2(s, c)


def state_mean(sigmas: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """filterpy ``x_mean_fn``: linear mean, circular for the heading."""
    x = np.dot(weights, sigmas)
    x[PHI] = angle_mean(sigmas[:, PHI], weights)
    return x


def state_residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """filterpy ``residual_x``: a - b with the heading difference wrapped.

    filterpy's sigma points call it once per point, so the one-state case takes the scalar
    path of `wrap_angle`; the transforms here call it for all points at once.
    """
    d = np.subtract(a, b, dtype=float)
    if d.ndim == 1:
        d[PHI] = wrap_angle(float(d[PHI]))
    else:
        d[..., PHI] = wrap_angle(d[..., PHI])
    return d


def unicycle(states: np.ndarray, speed, turn_rate, dt_s: float) -> np.ndarray:
    """The discrete dynamics of docs/models.md 1.1 for states (..., >= 3); heading wrapped."""
    out = np.array(states, dtype=float, copy=True)
    out[..., 0], out[..., 1], out[..., PHI] = unicycle_step(
        out[..., 0], out[..., 1], out[..., PHI], speed, turn_rate, dt_s)
    return out


def upper_cholesky(a: np.ndarray) -> np.ndarray:
    """U with U^T U = a: filterpy's default square root (``scipy.linalg.cholesky``) without
    its input checks and wrappers, a third of its cost on a 3 x 3 matrix (the same LAPACK
    factorisation, as its lower-triangular transpose)."""
    return np.linalg.cholesky(a).T


@dataclass(frozen=True)
class JulierPoints:
    """The classic 2L+1 sigma-point set of docs/models.md 5.1: x, x + row k of U, x - row k,
    U^T U = (L + kappa) P; weights kappa / (L + kappa) for x and 1 / (2 (L + kappa)) for the
    rest, the same for mean and covariance (filterpy's ``JulierSigmaPoints``, tested)."""

    n: int
    kappa: float
    Wm: np.ndarray  # noqa: N815 - filterpy's names, which the formulas use
    Wc: np.ndarray  # noqa: N815

    @staticmethod
    def of(n: int, kappa: float) -> JulierPoints:
        wm = np.full(2 * n + 1, 0.5 / (n + kappa))
        wm[0] = kappa / (n + kappa)
        return JulierPoints(n, kappa, wm, wm)


def julier_points(dim: int) -> JulierPoints:
    """The set with kappa = 3 - L (docs/models.md 5.1).

    Sigma points are x +- columns of a matrix square root: a heading beyond pi
    is harmless there (the dynamics wrap it), so plain subtraction is used.
    """
    return JulierPoints.of(dim, 3.0 - dim)


def batch_sigma_points(points: JulierPoints, means: np.ndarray,
                       covs: np.ndarray) -> np.ndarray:
    """filterpy's ``JulierSigmaPoints.sigma_points(means[b], covs[b])`` for every b at once,
    (B, 2L+1, L).

    The same points in the same order as filterpy (x, then x + row k of the
    upper Cholesky factor U of (L + kappa) P, then x - row k), with one batched
    factorisation instead of one scipy call per branch.
    """
    n = means.shape[-1]
    lower = np.linalg.cholesky((n + points.kappa) * covs)  # L L^T; rows of U = L^T
    rows = np.swapaxes(lower, -1, -2)
    return np.concatenate([means[:, None, :], means[:, None, :] + rows,
                           means[:, None, :] - rows], axis=1)


def batch_unscented_transform(sigmas: np.ndarray, wm: np.ndarray, wc: np.ndarray,
                              noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """filterpy's ``unscented_transform(sigmas[b], wm, wc, noise[b])`` for every b at once.

    The same arithmetic (its linear fast path: x = Wm . sigmas, P = y^T diag(Wc) y + Q),
    batched with matmul, so the results are filterpy's to the bit (tested); angles must be
    unwrapped by the caller, as for filterpy's fast path. ``noise``: (D, D) or (B, D, D).
    """
    x = wm @ sigmas  # (B, D)
    y = sigmas - x[:, None, :]
    return x, np.swapaxes(y, 1, 2) @ (np.diag(wc) @ y) + noise


def angle_aware_z(angle_index: int | None):
    """``(z_mean_fn, residual_z)`` for a measurement vector whose ``angle_index`` is an angle."""
    if angle_index is None:
        return None, np.subtract

    def mean(sigmas: np.ndarray, weights: np.ndarray) -> np.ndarray:
        z = np.dot(weights, sigmas)
        z[angle_index] = angle_mean(sigmas[:, angle_index], weights)
        return z

    def residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d = np.subtract(a, b, dtype=float)
        if d.ndim == 1:
            d[angle_index] = wrap_angle(float(d[angle_index]))
        else:  # every sigma point at once
            d[..., angle_index] = wrap_angle(d[..., angle_index])
        return d

    return mean, residual


def wrapped_unscented_transform(sigmas: np.ndarray, wm: np.ndarray, wc: np.ndarray, noise,
                                mean_fn=None, residual_fn=None):
    """filterpy's ``unscented_transform`` for wrap-aware mean and residual functions, with
    the residuals of all sigma points in one call (filterpy calls ``residual_fn`` once per
    point): x = mean_fn(sigmas, Wm), P = sum_k Wc[k] y_k y_k^T + noise, y_k = the residual
    of point k. ``residual_fn`` must take (K, D) against (D,). The same sums, in matrix form."""
    x = np.dot(wm, sigmas) if mean_fn is None else mean_fn(sigmas, wm)
    y = sigmas - x[None, :] if residual_fn is None else residual_fn(sigmas, x[None, :])
    p = y.T @ (wc[:, None] * y)
    return x, p if noise is None else p + noise


@dataclass(frozen=True)
class OwnFilterModel:
    """The own-state filter's model: (x, y, phi) with the own maneuver known, the unicycle
    as its dynamics, GPS (x, y) and the compass heading as its measurements.

    Process noise as densities (m and rad per sqrt(s)), the same per second at any step
    (the values are the former 0.05 m and 0.005 rad per 0.1 s step).
    """

    dt_s: float
    gps_sigma_m: float
    compass_sigma_rad: float = math.radians(2.0)
    position_sigma0_m: float = 3.0
    q_position: float = 0.05 / math.sqrt(0.1)
    q_heading: float = 0.005 / math.sqrt(0.1)

    #: Julier's set for L = 3 with kappa = 3 - L = 0: the centre point has no weight
    points: ClassVar[JulierPoints] = JulierPoints.of(3, 0.0)

    def initial_covariance(self) -> np.ndarray:
        return np.diag([self.position_sigma0_m**2, self.position_sigma0_m**2, 0.1**2])

    def process_noise(self) -> np.ndarray:
        return np.diag([self.q_position**2, self.q_position**2, self.q_heading**2]) * self.dt_s

    @property
    def r_gps(self) -> float:
        return self.gps_sigma_m**2

    @property
    def r_compass(self) -> float:
        return self.compass_sigma_rad**2

    def measurement(self, gps_xy: tuple[float, float] | None, heading_rad: float | None
                    ) -> tuple[list[float], list[float], list[int]]:
        """(z, variances, state rows) of what is available; all empty for neither."""
        z, r, rows = [], [], []
        if gps_xy is not None:
            z += [gps_xy[0], gps_xy[1]]
            r += [self.r_gps, self.r_gps]
            rows += [0, 1]
        if heading_rad is not None:
            z.append(heading_rad)
            r.append(self.r_compass)
            rows.append(PHI)
        return z, r, rows

    def take_heading(self, x: np.ndarray, p: np.ndarray, heading_rad: float | None) -> bool:
        """A heading far outside the filter's uncertainty is a commanded heading change
        (random direction, a velocity override): part of the known own maneuver, so the
        heading is set to it (x and p in place) rather than filtered towards it. True if
        so: the caller redraws its sigma points from the new (x, p)."""
        if heading_rad is None:
            return False
        jump = wrap_angle(float(heading_rad - x[PHI]))
        if abs(jump) <= 5.0 * math.sqrt(self.r_compass + p[PHI, PHI]):
            return False
        self.set_heading(x, p, heading_rad)
        return True

    def set_heading(self, x: np.ndarray, p: np.ndarray, heading_rad: float) -> None:
        """The heading set to a known value (x and p in place), as uncertain as the compass."""
        x[PHI] = heading_rad
        p[PHI, :] = 0.0
        p[:, PHI] = 0.0
        p[PHI, PHI] = self.r_compass
