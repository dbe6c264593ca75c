"""UKF + MPCM for a neighbour whose maneuver switches at random (MODELS.md section 5.2).

State ``(x, y, phi, v, omega)``: the neighbour's pose and the maneuver it is
flying. Carrying the maneuver in the state is how the no-switch branch gets
"the neighbour's last maneuver" (step 3 of 5.2) with an honest uncertainty,
instead of differencing two noisy state estimates.

One step from t to t + dt:

* no-switch branch (prior weight 1 - P): the sigma points fly their own
  (v, omega) with a small random walk;
* switch branch (prior weight P): the same sigma points fly each MPCM point
  (v_j, v_j kappa_l) of the current maneuver pdfs (section 5.3) and the branch
  results are reduced with the MPCM weights (the Gauss weights of the grid);
* both branches are updated with whatever measurement arrived (GPS, RSSI,
  both, or none: a dropped frame is a missing measurement);
* the mixture is moment-matched: mean of the means, covariance of the branches
  plus the spread of their means (the seed mixed only the covariances, which is
  overconfident). The branch weights are the posterior ones, prior weight
  times measurement likelihood, as in a first-order generalised pseudo-Bayes
  filter; with no measurement they are the prior P and 1 - P.

All branches go through filterpy's sigma points and unscented transform as one
batch: the propagation and the measurement functions are evaluated for every
(branch, sigma point) at once, which is what keeps a step under a millisecond.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from filterpy.kalman import unscented_transform

from comms.angles import wrap_angle
from comms.scenario import Mobility
from estimators.mpcm import Grid, Normal, Uniform, collocate
from estimators.rssi_model import RssiModel
from estimators.ukf import PHI, batch_sigma_points, julier_points, unicycle

V, OMEGA = 3, 4
DIM = 5
MODES = ("gps", "rssi", "fusion")


@dataclass(frozen=True)
class ManeuverPrior:
    """The neighbour's maneuver pdfs: v ~ U(min, max), kappa ~ N(mean, var), tau ~ Exp."""

    speed_min_mps: float
    speed_max_mps: float
    curvature_mean_per_m: float
    curvature_var: float
    mean_hold_s: float

    @classmethod
    def from_mobility(cls, cfg: Mobility) -> ManeuverPrior | None:
        """The scenario's declared model; None for models without a switching prior."""
        if cfg.model == "smooth_turn":
            return cls(cfg.speed_min_mps, cfg.speed_max_mps, 0.0,
                       cfg.curvature_sigma_per_m**2, cfg.mean_hold_s)
        if cfg.model == "hold":
            return cls(0.0, 0.0, 0.0, 0.0, math.inf)
        return None

    @property
    def speed_mean(self) -> float:
        return 0.5 * (self.speed_min_mps + self.speed_max_mps)

    @property
    def speed_var(self) -> float:
        return (self.speed_max_mps - self.speed_min_mps) ** 2 / 12.0

    @property
    def turn_rate_var(self) -> float:
        """Var(v kappa) for independent v and kappa."""
        ev2 = self.speed_var + self.speed_mean**2
        ek2 = self.curvature_var + self.curvature_mean_per_m**2
        return ev2 * ek2 - (self.speed_mean * self.curvature_mean_per_m) ** 2

    def switch_probability(self, dt_s: float) -> float:
        return 0.0 if math.isinf(self.mean_hold_s) else 1.0 - math.exp(-dt_s / self.mean_hold_s)

    @property
    def static(self) -> bool:
        return self.speed_max_mps <= self.speed_min_mps and self.curvature_var <= 0.0


@lru_cache(maxsize=64)
def maneuver_grid(prior: ManeuverPrior, degrees: tuple[int, int] = (2, 3)) -> Grid:
    """MPCM points of (v, kappa): 2 x 3 = 6 runs by default.

    An input known exactly (``speed_min == speed_max``, or a curvature variance of 0:
    a vehicle that flies straight) is a point mass: the grid is collocated over the
    other input only and carries the known value in its column, so every expectation
    over it is exact (MPCM itself takes no zero-width input). With both known the grid
    is the one point, with weight 1.
    """
    speed_known = not prior.speed_max_mps > prior.speed_min_mps
    curvature_known = not prior.curvature_var > 0.0
    inputs, degs = [], []
    if not speed_known:
        inputs.append(Uniform(prior.speed_min_mps, prior.speed_max_mps))
        degs.append(degrees[0])
    if not curvature_known:
        inputs.append(Normal(prior.curvature_mean_per_m, math.sqrt(prior.curvature_var)))
        degs.append(degrees[1])
    if not inputs:
        one = np.ones((1, 1))
        return Grid((), (), np.array([[prior.speed_min_mps, prior.curvature_mean_per_m]]),
                    np.ones(1), one, np.zeros((1, 0), dtype=int))
    grid = collocate(inputs, degs)
    if len(inputs) == 2:
        return grid
    points = np.empty((len(grid.weights), 2))
    known = 0 if speed_known else 1
    points[:, known] = prior.speed_min_mps if speed_known else prior.curvature_mean_per_m
    points[:, 1 - known] = grid.points[:, 0]
    return replace(grid, points=points)


@dataclass(frozen=True)
class RssiMeasurement:
    """One RSSI sample and the receiving side's own geometry when it was taken."""

    rssi_dbm: float
    own_xy: tuple[float, float]
    own_antenna_rad: float  # world-frame boresight of the antenna serving this neighbour
    dz_m: float = 0.0


@dataclass
class StepResult:
    x: np.ndarray
    P: np.ndarray  # noqa: N815
    switch_probability: float  # posterior weight of the switch branch
    keep: np.ndarray  # the no-switch branch's state: the maneuver flown, not shrunk to the prior
    used_gps: bool
    used_rssi: bool


def _unwrap_headings(states: np.ndarray, reference) -> None:
    """In place: headings moved to within pi of ``reference``, so linear means are exact."""
    states[..., PHI] = reference + wrap_angle(states[..., PHI] - reference)


def _moment_match(means: np.ndarray, covs: np.ndarray, weights: np.ndarray):
    """Mean and covariance of a Gaussian mixture (headings unwrapped around the first)."""
    means = means.copy()
    _unwrap_headings(means, means[0, PHI])
    x = weights @ means
    d = means - x
    cov = np.einsum("b,bij->ij", weights, covs) + np.einsum("b,bi,bj->ij", weights, d, d)
    return x, cov


class NeighbourUkf:
    """One neighbour's state under random switching, in a measurement ``mode``."""

    def __init__(self, x0: tuple[float, float, float], prior: ManeuverPrior, dt_s: float,
                 mode: str, gps_sigma_m: float, rssi_model: RssiModel | None = None,
                 position_sigma0_m: float = 3.0, heading_sigma0_rad: float = 0.2,
                 q_speed_mps: float = 0.05, q_turn_rate_rps: float = 0.005,
                 q_position_m: float = 0.02) -> None:
        if mode not in MODES:
            raise ValueError(f"estimator mode: expected one of {MODES}, found {mode!r}")
        if mode != "gps" and rssi_model is None:
            raise ValueError(f"estimator mode {mode!r} needs an RSSI model")
        self.mode = mode
        self.dt_s = dt_s
        self.prior = prior
        self.rssi_model = rssi_model
        self.points = julier_points(DIM)
        self.r_gps = gps_sigma_m**2
        v0, w0 = prior.speed_mean, prior.speed_mean * prior.curvature_mean_per_m
        self.x = np.array([x0[0], x0[1], x0[2], v0, w0], dtype=float)
        self.P = np.diag([position_sigma0_m**2, position_sigma0_m**2, heading_sigma0_rad**2,
                          max(prior.speed_var, 1e-6), max(prior.turn_rate_var, 1e-8)])
        self.q_keep = np.diag([q_position_m**2, q_position_m**2, 1e-6,
                               q_speed_mps**2, q_turn_rate_rps**2])
        # after a switch the maneuver is exactly the MPCM point: only a floor keeps P regular
        self.q_switch = np.diag([q_position_m**2, q_position_m**2, 1e-6, 1e-6, 1e-8])
        self.last: StepResult | None = None

    # ------------------------------------------------------------------ model
    def _branches(self, prior: ManeuverPrior) -> tuple[np.ndarray, np.ndarray]:
        """Sigma points of every branch after one step, (B, 2L+1, DIM), and the MPCM weights."""
        sig = self.points.sigma_points(self.x, self.P)
        if prior.static or prior.switch_probability(self.dt_s) == 0.0:
            branches = sig[None]
            weights = np.zeros(0)
        else:
            grid = maneuver_grid(prior)
            v = grid.points[:, 0]
            omega = v * grid.points[:, 1]
            branches = np.repeat(sig[None], 1 + len(v), axis=0)
            branches[1:, :, V] = v[:, None]
            branches[1:, :, OMEGA] = omega[:, None]
            weights = grid.weights
        moved = unicycle(branches, branches[..., V], branches[..., OMEGA], self.dt_s)
        return moved, weights

    def _measure(self, sigmas: np.ndarray, gps: bool, rssi: RssiMeasurement | None):
        """Measurement sigma points (n, dim_z) for the measurement set in use."""
        cols = []
        if gps:
            cols += [sigmas[:, 0], sigmas[:, 1]]
        if rssi is not None:
            cols.append(self.rssi_model.predict(rssi.own_xy, rssi.own_antenna_rad,
                                                sigmas[:, :2], rssi.dz_m))
        return np.stack(cols, axis=1)

    # ------------------------------------------------------------------ step
    def step(self, gps_xy: tuple[float, float] | None, rssi: RssiMeasurement | None,
             prior: ManeuverPrior | None = None) -> StepResult:
        """Predict one step and update with the measurements of the mode that arrived."""
        prior = self.prior if prior is None else prior
        use_gps = gps_xy is not None and self.mode in ("gps", "fusion")
        use_rssi = rssi is not None and self.mode in ("rssi", "fusion")
        moved, grid_weights = self._branches(prior)
        _unwrap_headings(moved, moved[:, :1, PHI])
        wm, wc = self.points.Wm, self.points.Wc
        n_b = len(moved)
        means, covs = np.empty((n_b, DIM)), np.empty((n_b, DIM, DIM))
        for b in range(n_b):  # filterpy's fast path: the headings are unwrapped around b's
            means[b], covs[b] = unscented_transform(moved[b], wm, wc,
                                                    self.q_keep if b == 0 else self.q_switch)
        log_lik = np.zeros(n_b)
        if use_gps or use_rssi:
            z = np.array(([gps_xy[0], gps_xy[1]] if use_gps else [])
                         + ([rssi.rssi_dbm] if use_rssi else []))
            r = np.diag([self.r_gps] * (2 * use_gps)
                        + ([self.rssi_model.sigma_db**2] if use_rssi else []))
            # as filterpy's UKF does after predict: fresh sigma points from each branch prior
            sig = batch_sigma_points(self.points, means, covs)
            zs = self._measure(sig.reshape(-1, DIM), use_gps, rssi if use_rssi else None)
            zs = zs.reshape(n_b, len(wm), -1)
            zp = np.einsum("k,bkz->bz", wm, zs)
            dz = zs - zp[:, None, :]
            s = np.einsum("k,bki,bkj->bij", wc, dz, dz) + r
            pxz = np.einsum("k,bki,bkj->bij", wc, sig - means[:, None, :], dz)
            s_inv = np.linalg.inv(s)
            gain = pxz @ s_inv
            y = z - zp
            means = means + np.einsum("bij,bj->bi", gain, y)
            covs = covs - gain @ s @ np.swapaxes(gain, 1, 2)
            _, logdet = np.linalg.slogdet(s)
            log_lik = -0.5 * (np.einsum("bi,bij,bj->b", y, s_inv, y) + logdet)
        if n_b == 1:
            x, cov, p_post = means[0].copy(), covs[0], 0.0
        else:
            x1, p1 = _moment_match(means[1:], covs[1:], grid_weights)
            p = prior.switch_probability(self.dt_s)
            # the switch branch's likelihood: the MPCM mean of its members' likelihoods
            lik = np.exp(log_lik - log_lik.max())
            weights = np.array([(1.0 - p) * lik[0], p * float(grid_weights @ lik[1:])])
            weights /= weights.sum()
            x, cov = _moment_match(np.stack([means[0], x1]), np.stack([covs[0], p1]), weights)
            p_post = float(weights[1])
        x[PHI] = wrap_angle(float(x[PHI]))
        self.x, self.P = x, 0.5 * (cov + cov.T)
        self.last = StepResult(self.x.copy(), self.P.copy(), p_post, means[0].copy(), use_gps,
                               use_rssi)
        return self.last

    @property
    def speed_mps(self) -> float:
        return float(self.x[V])

    @property
    def turn_rate_rps(self) -> float:
        return float(self.x[OMEGA])
