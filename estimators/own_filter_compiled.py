"""The own-state filter, compiled: what every companion runs (issue 17).

`estimators.own_filter.OwnStateUkf` is the reference: the model of
`estimators.ukf.OwnFilterModel` on filterpy's UKF. That costs about 30 numpy
calls on 3 x 3 arrays a tick, most of it call overhead. `OwnStateFilter` does
the same steps, in the same order, in two numba kernels:

* `_predict`: the Julier points of (x, P) (heading wrapped, as filterpy's
  ``subtract`` does with our residual), flown through the unicycle
  (`comms.geometry.unicycle_step_one`), the wrap-aware unscented transform
  (linear mean, circular heading mean, wrapped residuals) plus Q, then the
  points redrawn from the prior, which filterpy's update uses;
* `_update`: the measurement points (the state rows measured), their
  transform plus R, the cross covariance, the gain, x + K y and P - K S K^T.

The heading-jump rule and the measurement set are the model's (Python, shared
by both). Before the first predict, the points are zeros, as filterpy's
are: the first update then leaves the estimate as it is, as the reference's
does. Cholesky, inverse and products are `comms.smallmat`'s here (a fixed
order, the same bits whatever BLAS kernel the machine picks) and LAPACK's and
BLAS's in the reference, so the two agree to rounding (1e-12 over 300 steps,
tested).
"""

from __future__ import annotations

import math
import time

import numba
import numpy as np

from comms import smallmat
from comms.angles import wrap_angle_one
from comms.geometry import unicycle_step_one
from estimators.neighbour_compiled import sigma_points_into
from estimators.ukf import PHI, OwnFilterModel


class OwnStateFilter:
    """The local UAV's (x, y, phi), with its own maneuver known: `OwnStateUkf`'s interface
    (``x``, ``P``, ``predict(speed, turn_rate)``, ``update(gps_xy, heading)``), compiled."""

    def __init__(self, x0: tuple[float, float, float], dt_s: float, gps_sigma_m: float,
                 **model) -> None:
        self.model = OwnFilterModel(dt_s, gps_sigma_m, **model)
        self.dt_s = dt_s
        self.x = np.array(x0, dtype=float)
        self.P = self.model.initial_covariance()
        self.Q = self.model.process_noise()
        points = self.model.points
        self._wm, self._wc, self._kappa = points.Wm, points.Wc, float(points.kappa)
        self._sigmas = np.zeros((2 * 3 + 1, 3))  # as filterpy's, before the first predict

    def predict(self, speed_mps: float, turn_rate_rps: float,
                heading_rad: float | None = None) -> None:
        """One step of the maneuver; ``heading_rad``: a heading set at the step's start (a
        velocity setpoint the flight controller took at once), set before flying."""
        if heading_rad is not None:
            self.model.set_heading(self.x, self.P, heading_rad)
        self.x, self.P, self._sigmas = _predict(self.x, self.P, self.Q, float(speed_mps),
                                                float(turn_rate_rps), self.dt_s, self._wm,
                                                self._wc, self._kappa)

    def update(self, gps_xy: tuple[float, float] | None, heading_rad: float | None) -> None:
        """Update with what is available; neither: the prior stays (a missing measurement).
        A heading jump is taken as set (`OwnFilterModel.take_heading`)."""
        if self.model.take_heading(self.x, self.P, heading_rad):
            _wrapped_points(self.x, self.P, self._kappa, self._sigmas)
        z, r, rows = self.model.measurement(gps_xy, heading_rad)
        if not z:
            return
        self.x, self.P = _update(self.x, self.P, self._sigmas, np.array(z), np.array(r),
                                 np.array(rows, dtype=np.int64),
                                 rows.index(PHI) if PHI in rows else -1, self._wm, self._wc)


# ----------------------------------------------------------------------------- compiled
@numba.njit(cache=True)
def _wrapped_points(x, p, kappa: float, out) -> None:
    """The Julier points of N(x, p), headings wrapped (``subtract=state_residual``)."""
    sigma_points_into(x, p, kappa, out)
    for i in range(out.shape[0]):
        out[i, PHI] = wrap_angle_one(out[i, PHI])


@numba.njit(cache=True)
def _covariance(a, b, wc, out) -> None:
    """out[r, c] += sum_i a[i, r] (wc[i] b[i, c]): filterpy's y^T diag(Wc) y and cross terms."""
    for r in range(a.shape[1]):
        for c in range(b.shape[1]):
            acc = 0.0
            for i in range(a.shape[0]):
                acc += a[i, r] * (wc[i] * b[i, c])
            out[r, c] += acc


@numba.njit(cache=True)
def _mean(sig, wm, angle: int):
    """The weighted mean of the points' rows, circular in column ``angle`` (-1: none)."""
    m, n = sig.shape
    out = np.zeros(n)
    for d in range(n):
        acc = 0.0
        for i in range(m):
            acc += wm[i] * sig[i, d]
        out[d] = acc
    if angle >= 0:
        s = 0.0
        c = 0.0
        for i in range(m):
            s += wm[i] * math.sin(sig[i, angle])
            c += wm[i] * math.cos(sig[i, angle])
        out[angle] = math.atan2(s, c)
    return out


@numba.njit(cache=True)
def _residuals(sig, mean, angle: int):
    """The points less the mean, column ``angle`` wrapped (-1: none)."""
    out = sig - mean
    if angle >= 0:
        for i in range(sig.shape[0]):
            out[i, angle] = wrap_angle_one(out[i, angle])
    return out


@numba.njit(cache=True)
def _predict(x, p, q, speed: float, turn_rate: float, dt: float, wm, wc, kappa: float):
    """filterpy's ``predict`` with our process function and transform: (x, P, points)."""
    n = x.shape[0]
    sig = np.empty((2 * n + 1, n))
    _wrapped_points(x, p, kappa, sig)
    for i in range(sig.shape[0]):
        sig[i, 0], sig[i, 1], sig[i, PHI] = unicycle_step_one(
            sig[i, 0], sig[i, 1], sig[i, PHI], speed, turn_rate, dt)
    x_prior = _mean(sig, wm, PHI)
    y = _residuals(sig, x_prior, PHI)
    p_prior = np.zeros((n, n))
    _covariance(y, y, wc, p_prior)
    p_prior += q
    _wrapped_points(x_prior, p_prior, kappa, sig)  # filterpy redraws them from the prior
    return x_prior, p_prior, sig


@numba.njit(cache=True)
def _update(x, p, sig, z, r, rows, angle: int, wm, wc):
    """filterpy's ``update`` with h(x) = x[rows]: (x, P). ``angle``: z's heading (-1: none)."""
    m = sig.shape[0]
    k = z.shape[0]
    h = np.empty((m, k))
    for i in range(m):
        for j in range(k):
            h[i, j] = sig[i, rows[j]]
    zp = _mean(h, wm, angle)
    dz = _residuals(h, zp, angle)
    s = np.zeros((k, k))
    _covariance(dz, dz, wc, s)
    for j in range(k):
        s[j, j] += r[j]
    si = smallmat.spd_inverse(s)
    dx = _residuals(sig, x, PHI)
    pxz = np.zeros((x.shape[0], k))
    _covariance(dx, dz, wc, pxz)
    gain = smallmat.matmul(pxz, si)
    y = z - zp
    if angle >= 0:
        y[angle] = wrap_angle_one(y[angle])
    return x + smallmat.matvec(gain, y), p - smallmat.matmul(gain, smallmat.matmul_bt(s, gain))


def warm_up() -> float:
    """Compile (or load from the cache) both kernels; the seconds taken."""
    t0 = time.perf_counter()
    f = OwnStateFilter((0.0, 0.0, 0.0), 0.1, 1.0)
    f.predict(10.0, 0.1)
    f.update((1.0, 0.0), 0.01)
    f.update((1.0, 0.0), None)
    return time.perf_counter() - t0
