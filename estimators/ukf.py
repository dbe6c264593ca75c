"""UKF building blocks on filterpy (MODELS.md section 5.1) and the own-state filter.

The state of every filter here starts with ``(x, y, phi)`` in the ENU plane
(``phi`` from East, counter-clockwise). Angles cannot be averaged or subtracted
as numbers, so filterpy gets wrap-aware mean and residual functions: the mean
of an angle is the direction of the weighted sum of unit vectors (a weight may
be negative: Julier's centre point) and every residual is wrapped to (-pi, pi].

The own-state filter knows its own maneuver: the flight controller reports the
speed it flies (GLOBAL_POSITION_INT vx, vy) and its turn rate (ATTITUDE), so
the prediction is the unicycle step of MODELS.md section 1 with those inputs,
and GPS (x, y) plus the compass heading (ATTITUDE yaw) update it.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import JulierSigmaPoints, UnscentedKalmanFilter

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
    """The discrete dynamics of MODELS.md 1.1 for states (..., >= 3); heading wrapped."""
    out = np.array(states, dtype=float, copy=True)
    out[..., 0], out[..., 1], out[..., PHI] = unicycle_step(
        out[..., 0], out[..., 1], out[..., PHI], speed, turn_rate, dt_s)
    return out


def upper_cholesky(a: np.ndarray) -> np.ndarray:
    """U with U^T U = a: filterpy's default square root (``scipy.linalg.cholesky``) without
    its input checks and wrappers, a third of its cost on a 3 x 3 matrix (the same LAPACK
    factorisation, as its lower-triangular transpose)."""
    return np.linalg.cholesky(a).T


def julier_points(dim: int) -> JulierSigmaPoints:
    """The classic 2L+1 set with kappa = 3 - L (MODELS.md 5.1).

    Sigma points are x +- columns of a matrix square root: a heading beyond pi
    is harmless there (the dynamics wrap it), so plain subtraction is used.
    """
    return JulierSigmaPoints(dim, kappa=3.0 - dim)


def batch_sigma_points(points: JulierSigmaPoints, means: np.ndarray,
                       covs: np.ndarray) -> np.ndarray:
    """``points.sigma_points(means[b], covs[b])`` for every b at once, (B, 2L+1, L).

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


class _VectorisedUkf(UnscentedKalmanFilter):
    """filterpy's UKF, with the two loops over sigma points it runs in Python (the process
    function per point; the cross covariance, a residual pair per point) done for all points
    at once. ``fx`` and the residuals must accept every sigma point at once (ours do)."""

    def compute_process_sigmas(self, dt, fx=None, **fx_args):
        fx = self.fx if fx is None else fx
        self.sigmas_f = fx(self.points_fn.sigma_points(self.x, self.P), dt, **fx_args)

    def cross_variance(self, x, z, sigmas_f, sigmas_h):
        dx = self.residual_x(sigmas_f, x[None, :])
        dz = self.residual_z(sigmas_h, z[None, :])
        return dx.T @ (self.Wc[:, None] * dz)


class OwnStateUkf:
    """The local UAV's (x, y, phi), with its own maneuver known (filterpy UKF).

    ``predict(speed, turn_rate)`` flies one step of the maneuver reported at the
    previous tick; ``update(gps_xy, heading)`` takes whichever is available
    (a denied GPS is a missing measurement, not a zero).
    """

    def __init__(self, x0: tuple[float, float, float], dt_s: float, gps_sigma_m: float,
                 compass_sigma_rad: float = math.radians(2.0), position_sigma0_m: float = 3.0,
                 q_position: float = 0.05 / math.sqrt(0.1),
                 q_heading: float = 0.005 / math.sqrt(0.1)) -> None:
        points = JulierSigmaPoints(3, kappa=0.0, subtract=state_residual,  # 3 - L = 0
                                   sqrt_method=upper_cholesky)
        ukf = _VectorisedUkf(3, 3, dt_s, hx=None, fx=self._fx, points=points,
                                    x_mean_fn=state_mean, residual_x=state_residual)
        ukf.x = np.array(x0, dtype=float)
        ukf.P = np.diag([position_sigma0_m**2, position_sigma0_m**2, 0.1**2])
        # process noise as densities (m and rad per sqrt(s)): the same per second at any step
        # (the values are the former 0.05 m and 0.005 rad per 0.1 s step)
        ukf.Q = np.diag([q_position**2, q_position**2, q_heading**2]) * dt_s
        self.ukf = ukf
        self.dt_s = dt_s
        self.r_gps = gps_sigma_m**2
        self.r_compass = compass_sigma_rad**2

    @staticmethod
    def _fx(x: np.ndarray, dt: float, speed: float = 0.0, turn_rate: float = 0.0) -> np.ndarray:
        return unicycle(x, speed, turn_rate, dt)

    @property
    def x(self) -> np.ndarray:
        return self.ukf.x

    @property
    def P(self) -> np.ndarray:  # noqa: N802 - the filter's own name for it
        return self.ukf.P

    def predict(self, speed_mps: float, turn_rate_rps: float) -> None:
        self.ukf.predict(UT=wrapped_unscented_transform, speed=speed_mps,
                         turn_rate=turn_rate_rps)

    def update(self, gps_xy: tuple[float, float] | None, heading_rad: float | None) -> None:
        """Update with what is available; neither: the prior stays (a missing measurement).

        A heading far outside the filter's uncertainty is a commanded heading
        change (random direction, a velocity override): part of the known own
        maneuver, so the heading is set to it rather than filtered towards it.
        """
        if heading_rad is not None:
            jump = wrap_angle(float(heading_rad - self.ukf.x[PHI]))
            if abs(jump) > 5.0 * math.sqrt(self.r_compass + self.ukf.P[PHI, PHI]):
                self.ukf.x[PHI] = heading_rad
                self.ukf.P[PHI, :] = 0.0
                self.ukf.P[:, PHI] = 0.0
                self.ukf.P[PHI, PHI] = self.r_compass
                # filterpy's update uses the prior's sigma points: redraw them
                self.ukf.sigmas_f = self.ukf.points_fn.sigma_points(self.ukf.x, self.ukf.P)
        z, r, rows = [], [], []
        if gps_xy is not None:
            z += [gps_xy[0], gps_xy[1]]
            r += [self.r_gps, self.r_gps]
            rows += [0, 1]
        if heading_rad is not None:
            z.append(heading_rad)
            r.append(self.r_compass)
            rows.append(PHI)
        if not z:
            self.ukf.update(None)
            return
        angle = rows.index(PHI) if PHI in rows else None
        self.ukf.z_mean, self.ukf.residual_z = angle_aware_z(angle)
        self.ukf.update(np.array(z), R=np.diag(r), UT=wrapped_unscented_transform,
                        hx=lambda x: x[rows])
