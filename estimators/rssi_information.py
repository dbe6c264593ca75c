"""What RSSI readings tell about a neighbour (docs/models.md 5.4): the Fisher information
of one reading, and a Cramer-Rao bound for a track of them.

One reading of the link from a neighbour at p = (x, y), received with the own antenna at
world heading theta (`estimators.rssi_model.RssiModel`: free space, the neighbour's peak
gain, the own pattern at its pointing error), is

    h(p) = F(d) + G_peer + G(beta + shift - theta) + w,   w ~ N(0, sigma^2),
    d = sqrt(dx^2 + dy^2 + dz^2),   beta = atan2(dy, dx),   F(d) = c - 20 log10(d).

Its Fisher information about p is rank one, J = g g^T / sigma^2 with g = grad h: a
reading constrains p along g only. In the local polar frame (range rho = |(dx, dy)| along
the line of sight, bearing beta across it)

    dh/drho  = -20 / ln 10 * rho / d^2          (-8.69 dB per e-fold of range)
    dh/dbeta = G'(beta + shift - theta)         (the pattern's slope, `pattern_slope`)

and g = dh/drho u_r + dh/dbeta / rho u_t, so one reading's range information is
(dh/drho / sigma)^2 and its bearing information (G' / sigma)^2. What that means:

* **Range.** At 50 m with sigma = 3.2 dB (1 dB of receiver noise and 3 dB of what a model
  does not know), sigma / |dh/drho| = 18 m from one reading; the sd grows in proportion to
  the range (180 m at 500 m). A reading sees range well only close in.
* **Bearing.** The pattern is flat at its peak (G'(0) = 0): a reading taken on boresight
  says nothing about bearing, and a tracker that points perfectly learns bearing only from
  motion. Off the peak the slope grows along the main lobe (8 elements at a tenth of a
  wavelength, 23 dB deep: 6.4 dB/rad at 10 deg, 9.6 at 15 deg, 19.5 at 30 deg, 29.8 at
  60), so at the edge of a +-15 deg dither one reading's bearing sd is
  sigma / |G'| = 0.33 rad, and on average over the sweep worse. The sign of a small
  pointing error is not seen either (G' is odd): the bearing likelihood is two-peaked
  near boresight, which no Gaussian filter represents.
* **Both directions.** The neighbour's reading of our transmission (LINK_REMOTE_RSSI) has
  the same expectation on the reciprocal channel with independent noise: it doubles the
  information, along the same g. One tick's readings never see range and bearing at once;
  the own motion, the dither and the neighbour's motion rotate g from tick to tick, and a
  track of readings accumulates what they see (`track_bound`).

`track_bound` is the Cramer-Rao bound of the neighbour's state (x, y, phi, v, omega)
along a true trajectory, for the motion model of the neighbour filter's kept maneuver
(the unicycle with its process noise Q), the filter's prior and the readings above: the
information recursion of the posterior Cramer-Rao bound (Tichavsky, Muravchik and
Nehorai 1998) with the Jacobians taken at the truth,

    P_k|k-1 = F_k P_k-1 F_k^T + Q,    P_k = (P_k|k-1^-1 + sum_readings H^T H / sigma^2)^-1,

exact for a linear-Gaussian model (tested against the inverse of the whole track's
information matrix) and the usual tracking approximation for a nonlinear one. It knows
the maneuver switches the neighbour makes (it has no switching): it bounds what any
estimator can do, not what one that must also detect the switches can.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comms import smallmat
from comms.radio import Pattern
from estimators.rssi_model import RssiModel

DB_PER_NEPER = 20.0 / math.log(10.0)  # -dF/d ln(d): free space's slope in range


def pattern_slope(pattern: Pattern, delta_rad, gain_max_dbi: float,
                  gain_min_dbi: float) -> np.ndarray:
    """dG/dDelta of docs/models.md 3.2's end-fire pattern, analytically: with
    psi = k d (cos Delta - 1) - pi / n and AF = sin(n psi / 2) / (n sin(psi / 2)),

        dAF/dpsi = (n cos(n psi / 2) sin(psi / 2) - sin(n psi / 2) cos(psi / 2))
                   / (2 n sin^2(psi / 2)),      dpsi/dDelta = -k d sin Delta,

    and dG/dDelta = (G_max - G_min) sign(AF) dAF/dpsi dpsi/dDelta / |AF(0)|."""
    delta = np.asarray(delta_rad, dtype=float)
    n, kd = pattern.elements, 2.0 * math.pi * pattern.spacing_wavelengths
    if n == 1:
        return np.zeros_like(delta)
    psi = kd * (np.cos(delta) - 1.0) - math.pi / n
    s, c = np.sin(psi / 2.0), np.cos(psi / 2.0)
    sn, cn = np.sin(n * psi / 2.0), np.cos(n * psi / 2.0)
    af = sn / (n * s)
    daf = (n * cn * s - sn * c) / (2.0 * n * s * s)
    return (gain_max_dbi - gain_min_dbi) * np.sign(af) * daf * (-kd * np.sin(delta)) \
        / pattern.boresight_factor


def polar_slopes(model: RssiModel, own_xy, own_heading_rad, peer_xy, dz_m: float = 0.0):
    """(dh/drho, dh/dbeta, rho, beta) of one reading (module docstring); broadcasts."""
    own_xy, peer_xy = np.asarray(own_xy, dtype=float), np.asarray(peer_xy, dtype=float)
    dx, dy = peer_xy[..., 0] - own_xy[..., 0], peer_xy[..., 1] - own_xy[..., 1]
    rho2 = dx * dx + dy * dy
    rho = np.sqrt(rho2)
    beta = np.arctan2(dy, dx)
    d_rho = -DB_PER_NEPER * rho / (rho2 + dz_m * dz_m)
    d_beta = pattern_slope(model.pattern, beta + model.shift_rad - own_heading_rad,
                           model.gain_max_dbi, model.gain_min_dbi)
    return d_rho, d_beta, rho, beta


def gradient(model: RssiModel, own_xy, own_heading_rad, peer_xy,
             dz_m: float = 0.0) -> np.ndarray:
    """grad h with respect to the neighbour's (x, y), (..., 2)."""
    d_rho, d_beta, rho, beta = polar_slopes(model, own_xy, own_heading_rad, peer_xy, dz_m)
    c, s = np.cos(beta), np.sin(beta)
    across = d_beta / rho
    return np.stack([d_rho * c - across * s, d_rho * s + across * c], axis=-1)


def information(model: RssiModel, own_xy, own_heading_rad, peer_xy, dz_m: float = 0.0,
                readings: int = 1, sigma_db: float | None = None) -> np.ndarray:
    """The Fisher information about (x, y) of ``readings`` independent readings of one
    geometry (2: LINK_RSSI and LINK_REMOTE_RSSI), (..., 2, 2); ``sigma_db`` defaults to the
    model's."""
    g = gradient(model, own_xy, own_heading_rad, peer_xy, dz_m)
    sigma = model.sigma_db if sigma_db is None else sigma_db
    return readings * g[..., :, None] * g[..., None, :] / sigma**2


def unicycle_jacobian(state: np.ndarray, dt_s: float) -> np.ndarray:
    """d x_k+1 / d x_k of docs/models.md 1.1 for the state (x, y, phi, v, omega)."""
    _, _, phi, v, _ = (float(s) for s in state[:5])
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[1.0, 0.0, -v * s * dt_s, c * dt_s, 0.0],
                     [0.0, 1.0, v * c * dt_s, s * dt_s, 0.0],
                     [0.0, 0.0, 1.0, 0.0, dt_s],
                     [0.0, 0.0, 0.0, 1.0, 0.0],
                     [0.0, 0.0, 0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class TrackBound:
    covariances: np.ndarray  # (K, 5, 5): the bound on the state's covariance at each tick

    @property
    def position_rms_m(self) -> np.ndarray:
        """sqrt(trace of the position block): the bound on the RMS position error, (K,)."""
        return np.sqrt(self.covariances[:, 0, 0] + self.covariances[:, 1, 1])


def track_bound(truth: np.ndarray, own_xy: np.ndarray, own_heading_rad: np.ndarray,
                readings: np.ndarray, model: RssiModel, dt_s: float, q: np.ndarray,
                p0: np.ndarray, sigma_db: float | None = None, dz_m: float = 0.0,
                shift_sd_rad: float = 0.0, level_sd_db: float = 0.0,
                level_tau_s: float = math.inf, fixes: np.ndarray | None = None,
                gps_sigma_m: float = 1.0) -> TrackBound:
    """The bound of the module docstring along ``truth`` (K, 5): the neighbour's true
    states at the ticks, the own positions (K, 2) and antenna headings (K,) the readings
    were taken with, ``readings`` (K,) per tick (0: none arrived), the process noise ``q``
    per step and the prior covariance ``p0`` of the first tick (before its readings).

    ``shift_sd_rad``, ``level_sd_db``: the model's shift and level known only to these sds
    (as `estimators.neighbour_particles` carries them: the shift a constant, the level a
    Gauss-Markov process of correlation time ``level_tau_s``, constant if infinite): the
    state is augmented with the two, dh/d(shift) = G' and dh/d(level) = 1, and the bound
    returned is the state's, with them marginalised.

    ``fixes`` (K,) of bools: the ticks at which a GPS fix of the neighbour's position
    (sd ``gps_sigma_m`` per axis) arrived as well, the fusion filter's other measurement
    (H = [I_2 0]); ``readings`` of 0 everywhere then gives the GPS-only bound."""
    sigma = model.sigma_db if sigma_db is None else sigma_db
    extra = [sd for sd in (shift_sd_rad, level_sd_db) if sd > 0.0]
    n = 5 + len(extra)
    k_n = len(truth)
    out = np.empty((k_n, 5, 5))
    p = np.zeros((n, n))
    p[:5, :5] = np.asarray(p0, dtype=float)
    for i, sd in enumerate(extra):
        p[5 + i, 5 + i] = sd * sd
    q_full = np.zeros((n, n))
    q_full[:5, :5] = q
    keep = math.exp(-dt_s / level_tau_s)
    if level_sd_db > 0.0:
        q_full[n - 1, n - 1] = level_sd_db**2 * (1.0 - keep**2)
    for k in range(k_n):
        if k > 0:
            f = np.eye(n)
            f[:5, :5] = unicycle_jacobian(truth[k - 1], dt_s)
            if level_sd_db > 0.0:
                f[n - 1, n - 1] = keep
            p = smallmat.matmul(smallmat.matmul(f, p), np.ascontiguousarray(f.T)) + q_full
        if fixes is not None and fixes[k]:
            info = smallmat.spd_inverse(0.5 * (p + p.T))
            info[0, 0] += 1.0 / gps_sigma_m**2
            info[1, 1] += 1.0 / gps_sigma_m**2
            p = smallmat.spd_inverse(0.5 * (info + info.T))
        if readings[k] > 0:
            d_rho, d_beta, rho, beta = polar_slopes(model, own_xy[k], own_heading_rad[k],
                                                    truth[k, :2], dz_m)
            c, s = math.cos(float(beta)), math.sin(float(beta))
            across = float(d_beta) / float(rho)
            h = np.zeros(n)
            h[0], h[1] = float(d_rho) * c - across * s, float(d_rho) * s + across * c
            col = 5
            if shift_sd_rad > 0.0:
                h[col] = float(d_beta)
                col += 1
            if level_sd_db > 0.0:
                h[col] = 1.0
            info = smallmat.spd_inverse(0.5 * (p + p.T))
            info += readings[k] * h[:, None] * h[None, :] / sigma**2
            p = smallmat.spd_inverse(0.5 * (info + info.T))
        out[k] = p[:5, :5]
    return TrackBound(out)
