"""The air-to-air channel of docs/models.md section 3.2, vectorised over all directed links.

For transmitter t and receiver r (Friis free space plus both antenna gains):

    z = P_t + 20 log10(lambda) - 20 log10(4 pi) - 20 log10(d)
        + G_t(gamma_t - theta_t) + G_r(gamma_r - theta_r) - L_block + S + w

* ``gamma_r = atan2(y_t - y_r, x_t - x_r) + theta_env_r`` (and symmetrically for t):
  the best heading is the line of sight shifted by the environment angle;
* the end-fire pattern (n elements, spacing d_a, Hansen-Woodyard phasing)

      psi(D) = k d_a (cos D - 1) - pi / n
      AF(D)  = sin(n psi / 2) / (n sin(psi / 2))
      G(D)   = G_min + (G_max - G_min) |AF(D)| / |AF(0)|          [dB]

  so ``G(0) = G_max`` exactly;
* ``L_block``: the loss of every blockage polygon the line of sight crosses;
* ``S``: log-normal shadowing, a first-order Gauss-Markov process per
  unordered pair (reciprocal), correlated over the distance its ends move
  (Gudmundson: ``rho = exp(-moved / d_corr)``);
* ``w ~ N(0, sigma^2)`` per directed link and tick.

A frame is delivered with probability ``1 / (1 + exp(-(m - m50) / s))`` of the
margin ``m = z - sensitivity``, and never when ``m < 0``.

Everything here is pure: arrays in, arrays out; randomness from the generator
passed in. Arrays are shaped ``(n_links,)`` for links and ``(n_vehicles, ...)``
for vehicles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba.extending import register_jitable

from comms.angles import wrap_angle

SPEED_OF_LIGHT_MPS = 299_792_458.0


@dataclass(frozen=True)
class Pattern:
    """An end-fire array: number of elements and their spacing in wavelengths.

    The array factor is evaluated from ``cos(delta)`` alone, through the
    Dirichlet identity ``sin(n x) / sin(x) = U_{n-1}(cos x)`` (Chebyshev
    polynomial of the second kind, by its three-term recurrence): one cosine
    per link instead of three transcendental calls, and no 0/0 at ``sin x = 0``.
    """

    elements: int
    spacing_wavelengths: float

    def array_factor_from_cos(self, cos_delta) -> np.ndarray:
        n = self.elements
        c = np.asarray(cos_delta, dtype=float) - 1.0
        c *= math.pi * self.spacing_wavelengths
        c -= math.pi / (2 * n)
        np.cos(c, out=c)  # cos(psi / 2)
        if n == 1:
            return np.ones_like(c)
        c2 = c + c
        u_prev, u, scratch = np.ones_like(c), c2.copy(), c  # c is not needed any more
        for _ in range(n - 2):  # U_{k+1} = 2 c U_k - U_{k-1}, without allocations
            np.multiply(c2, u, out=scratch)
            scratch -= u_prev
            u_prev, u, scratch = u, scratch, u_prev
        u /= n
        return u

    @cached_property
    def boresight_factor(self) -> float:
        """|AF(0)|, the normalisation that makes G(0) = G_max."""
        return abs(float(self.array_factor_from_cos(np.ones(1))[0]))

    def gain_from_cos(self, cos_delta, gain_max_dbi, gain_min_dbi):
        ratio = np.abs(self.array_factor_from_cos(cos_delta))
        ratio *= (np.asarray(gain_max_dbi) - gain_min_dbi) / self.boresight_factor
        ratio += gain_min_dbi
        return ratio

    def gain_dbi(self, delta_rad, gain_max_dbi, gain_min_dbi):
        """G(delta): gain_max at boresight, falling towards gain_min off it."""
        return self.gain_from_cos(np.cos(np.asarray(delta_rad, dtype=float)), gain_max_dbi,
                                  gain_min_dbi)


def wavelength_m(frequency_hz: float) -> float:
    return SPEED_OF_LIGHT_MPS / frequency_hz


def free_space_db(tx_power_dbm: float, frequency_hz: float, distance_sq_m2,
                  out: np.ndarray | None = None) -> np.ndarray:
    """Received power in free space from squared distances (no square root needed):

        P_t + 20 log10(lambda / (4 pi)) - 10 log10(max(d^2, 1e-4))   (d at least 1 cm)

    The one home of the formula. ``out`` (a float array of the same shape) is
    written in place, as the channel does with its own scratch array.
    """
    d2 = np.asarray(distance_sq_m2, dtype=float)
    out = np.maximum(d2, 1e-4, out=out) if out is not None else np.array(np.maximum(d2, 1e-4))
    np.log(out, out=out)
    out *= -10.0 / math.log(10.0)  # -10 log10(d^2) = -20 log10(d)
    out += free_space_offset_db(tx_power_dbm, frequency_hz)
    return out if out.ndim else out[()]  # a scalar distance gives a scalar


def free_space_offset_db(tx_power_dbm: float, frequency_hz: float) -> float:
    """The part of `free_space_db` that does not depend on the distance: P_t + 20 log10(lambda
    / (4 pi))."""
    return tx_power_dbm + 20.0 * math.log10(wavelength_m(frequency_hz) / (4.0 * math.pi))


# Scalar forms of the formulas above, step for step the arithmetic of the array code, for
# compiled kernels: plain Python when called from Python, compiled by numba into a kernel
# that calls them (`controllers.pointing_compiled`, `estimators.neighbour_compiled`); tests check
# them against the array code.
@register_jitable
def free_space_one(offset_db: float, distance_sq_m2: float) -> float:
    """`free_space_db` of one squared distance, given `free_space_offset_db`."""
    return math.log(max(distance_sq_m2, 1e-4)) * (-10.0 / math.log(10.0)) + offset_db


@register_jitable
def gain_one(delta_rad: float, gain_max_dbi: float, gain_min_dbi: float, elements: int,
             pi_spacing: float, boresight_factor: float) -> float:
    """`Pattern.gain_dbi` of one angle (``pi_spacing``: pi times the element spacing in
    wavelengths; ``boresight_factor``: `Pattern.boresight_factor`)."""
    c = math.cos(delta_rad) - 1.0
    c *= pi_spacing
    c -= math.pi / (2 * elements)
    c = math.cos(c)
    if elements == 1:
        u = 1.0
    else:
        c2 = c + c
        u_prev, u = 1.0, c2
        for _ in range(elements - 2):
            u_prev, u = u, c2 * u - u_prev
        u /= elements
    return abs(u) * ((gain_max_dbi - gain_min_dbi) / boresight_factor) + gain_min_dbi


def free_space_dbm(tx_power_dbm: float, frequency_hz: float, distance_m) -> np.ndarray:
    """`free_space_db` at distances (not squared)."""
    return free_space_db(tx_power_dbm, frequency_hz, np.square(np.asarray(distance_m, float)))


@dataclass(frozen=True)
class LinkSide:
    """Per-link arrays of one side (transmitter or receiver) of every link."""

    gain_max_dbi: np.ndarray  # (n_links,)
    gain_min_dbi: np.ndarray
    shift_rad: np.ndarray  # environment angle theta_env, counter-clockwise
    heading_rad: np.ndarray  # antenna boresight, world frame
    directional: np.ndarray  # False: no antenna for this peer, isotropic 0 dBi


@dataclass(frozen=True)
class Geometry:
    """Positions of the two ends of every directed link."""

    tx_xyz: np.ndarray  # (n_links, 3)
    rx_xyz: np.ndarray


def line_of_sight(dx: np.ndarray, dy: np.ndarray, dz: np.ndarray, tx_power_dbm: float,
                  frequency_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal bearing along (dx, dy, dz) (counter-clockwise from x) and free-space power.

    Free space is reciprocal, and the reverse bearing is this one plus pi, so
    the channel evaluates both once per unordered pair.
    """
    bearing = np.arctan2(dy, dx)
    d2 = dx * dx
    d2 += dy * dy
    d2 += dz * dz
    return bearing, free_space_db(tx_power_dbm, frequency_hz, d2, out=d2)


def side_gain_dbi(pattern: Pattern, delta_rad: np.ndarray, side: LinkSide,
                  all_directional: bool = False) -> np.ndarray:
    """Gain of each side's antenna ``delta_rad`` off its optimum; 0 dBi where it has none.

    numpy's cosine is about 20 % faster on [-pi, pi] than on wider arguments, so
    callers pass wrapped angles.
    """
    gain = pattern.gain_from_cos(np.cos(delta_rad), side.gain_max_dbi, side.gain_min_dbi)
    return gain if all_directional else np.where(side.directional, gain, 0.0)


def mean_rssi_dbm(pattern: Pattern, tx_power_dbm: float, frequency_hz: float, geo: Geometry,
                  tx: LinkSide, rx: LinkSide, extra_loss_db=0.0):
    """Noise-free RSSI of every directed link, and the receivers' pointing errors.

    Each side's pointing error is its boresight minus its optimum, the line of
    sight to the other end turned by the environment shift.
    """
    d = geo.rx_xyz - geo.tx_xyz
    bearing, free = line_of_sight(d[:, 0], d[:, 1], d[:, 2], tx_power_dbm, frequency_hz)
    delta_t = wrap_angle(tx.heading_rad - (bearing + tx.shift_rad))
    delta_r = wrap_angle(rx.heading_rad - (bearing + math.pi + rx.shift_rad))
    rssi = free + side_gain_dbi(pattern, delta_t, tx) + side_gain_dbi(pattern, delta_r, rx)
    return rssi - extra_loss_db, delta_r


def delivery_probability(margin_db, midpoint_db: float, slope_db: float) -> np.ndarray:
    """Logistic packet-success curve in the margin over sensitivity; zero below it."""
    m = np.asarray(margin_db, dtype=float)
    p = np.array(m - midpoint_db, dtype=float)  # a new array (0-d for a scalar margin)
    p *= -1.0 / slope_db
    np.exp(p, out=p)
    p += 1.0
    np.reciprocal(p, out=p)
    p[m < 0.0] = 0.0
    return p


def segment_crosses_polygon(a: np.ndarray, b: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """For segments a[i]-b[i] (2D, shape (n, 2)): does any part lie inside ``polygon``?"""
    hit = _inside(a, polygon) | _inside(b, polygon)
    p, q = polygon, np.roll(polygon, -1, axis=0)
    for k in range(len(polygon)):
        hit |= _segments_intersect(a, b, p[k], q[k])
    return hit


def _cross(o, a, b):
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - \
        (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])


def _segments_intersect(a, b, c, d) -> np.ndarray:
    c = np.broadcast_to(c, a.shape)
    d = np.broadcast_to(d, a.shape)
    d1, d2 = _cross(c, d, a), _cross(c, d, b)
    d3, d4 = _cross(a, b, c), _cross(a, b, d)
    return ((d1 * d2) < 0) & ((d3 * d4) < 0)


def _inside(pts: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule, vectorised over points."""
    x, y = pts[:, 0], pts[:, 1]
    inside = np.zeros(len(pts), dtype=bool)
    px, py = polygon[:, 0], polygon[:, 1]
    qx, qy = np.roll(px, -1), np.roll(py, -1)
    for k in range(len(polygon)):
        crosses = (py[k] > y) != (qy[k] > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = px[k] + (y - py[k]) * (qx[k] - px[k]) / (qy[k] - py[k])
        inside ^= crosses & (x < xint)
    return inside


def blockage_loss_db(a_xy: np.ndarray, b_xy: np.ndarray,
                     zones: tuple[tuple[np.ndarray, float], ...]) -> np.ndarray:
    loss = np.zeros(len(a_xy))
    for polygon, loss_db in zones:
        loss += np.where(segment_crosses_polygon(a_xy, b_xy, polygon), loss_db, 0.0)
    return loss


def shadowing_step(previous_db: np.ndarray | None, moved_m: np.ndarray, sigma_db: float,
                   corr_m: float, rng: np.random.Generator) -> np.ndarray:
    """One step of the Gauss-Markov shadowing of each unordered pair."""
    w = rng.standard_normal(len(moved_m))
    if previous_db is None:
        return sigma_db * w
    rho = np.exp(-np.asarray(moved_m) / corr_m)
    return rho * previous_db + np.sqrt(1.0 - rho**2) * sigma_db * w
