"""The own-state filter on filterpy's UKF: the reference implementation.

`estimators.ukf.OwnFilterModel` is the model; this runs it through filterpy's
``UnscentedKalmanFilter`` with wrap-aware mean and residual functions. The
companions run `estimators.own_filter_compiled.OwnStateFilter`, the same filter compiled,
which a test compares with this one; the reference companion
(``SWARMLINK_COMPANION=reference``) runs this. Importing this module imports
filterpy (and with it scipy.stats), which is why the node modules do not import
it unless the reference is asked for.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import JulierSigmaPoints, UnscentedKalmanFilter

from estimators.ukf import (
    PHI,
    OwnFilterModel,
    angle_aware_z,
    state_mean,
    state_residual,
    unicycle,
    upper_cholesky,
    wrapped_unscented_transform,
)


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
                 **model) -> None:
        self.model = OwnFilterModel(dt_s, gps_sigma_m, **model)
        kappa = self.model.points.kappa
        points = JulierSigmaPoints(3, kappa=kappa, subtract=state_residual,
                                   sqrt_method=upper_cholesky)
        ukf = _VectorisedUkf(3, 3, dt_s, hx=None, fx=self._fx, points=points,
                             x_mean_fn=state_mean, residual_x=state_residual)
        ukf.x = np.array(x0, dtype=float)
        ukf.P = self.model.initial_covariance()
        ukf.Q = self.model.process_noise()
        self.ukf = ukf
        self.dt_s = dt_s

    @staticmethod
    def _fx(x: np.ndarray, dt: float, speed: float = 0.0, turn_rate: float = 0.0) -> np.ndarray:
        return unicycle(x, speed, turn_rate, dt)

    @property
    def x(self) -> np.ndarray:
        return self.ukf.x

    @property
    def P(self) -> np.ndarray:  # noqa: N802 - the filter's own name for it
        return self.ukf.P

    def predict(self, speed_mps: float, turn_rate_rps: float,
                heading_rad: float | None = None) -> None:
        """One step of the maneuver; ``heading_rad``: a heading set at the step's start (a
        velocity setpoint the flight controller took at once), set before flying."""
        if heading_rad is not None:
            self.model.set_heading(self.ukf.x, self.ukf.P, heading_rad)
        self.ukf.predict(UT=wrapped_unscented_transform, speed=speed_mps,
                         turn_rate=turn_rate_rps)

    def update(self, gps_xy: tuple[float, float] | None, heading_rad: float | None) -> None:
        """Update with what is available; neither: the prior stays (a missing measurement).
        A heading jump is taken as set (`OwnFilterModel.take_heading`)."""
        ukf = self.ukf
        if self.model.take_heading(ukf.x, ukf.P, heading_rad):
            # filterpy's update uses the prior's sigma points: redraw them
            ukf.sigmas_f = ukf.points_fn.sigma_points(ukf.x, ukf.P)
        z, r, rows = self.model.measurement(gps_xy, heading_rad)
        if not z:
            ukf.update(None)
            return
        ukf.z_mean, ukf.residual_z = angle_aware_z(rows.index(PHI) if PHI in rows else None)
        ukf.update(np.array(z), R=np.diag(r), UT=wrapped_unscented_transform,
                   hx=lambda x: x[rows])
