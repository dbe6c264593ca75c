"""UKF + MPCM in an IMM for a neighbour whose maneuver switches at random (docs/models.md 5.2).

State ``(x, y, phi, v, omega)``: the neighbour's pose and the maneuver it is
flying. Carrying the maneuver in the state is how the no-switch branch gets
"the neighbour's last maneuver" (step 3 of 5.2) with an honest uncertainty,
instead of differencing two noisy state estimates.

Why an IMM. Collapsing the no-switch and switch branches into one Gaussian on
every step (first-order generalised pseudo-Bayes, GPB1) forgets a switch
hypothesis before the measurements can confirm it: a change of turn rate
shows in the positions only after a second or two (the deviation grows as
v d_omega t^2 / 2). GPB1 pays for that twice: the merged covariance carries
P Var(maneuver) of extra noise on every step (conservative, and at 1 s steps
the filter forgets the maneuver it has learned: 0.84 of raw GPS), and it is
overconfident for 1-2 s after a real switch. The IMM keeps the hypothesis
alive over those seconds as its own mode. Three modes:

* ``J`` (jumped this step): the maneuver is redrawn from the current maneuver
  pdfs (section 5.3). Its filter is the UKF + MPCM switch branch: the sigma
  points fly every MPCM point (v_j, v_j kappa_l) and the branches are reduced
  with MPCM. The reduction uses the posterior weights w_j L_j / sum w L: the
  posterior mean E[L x] / E[L] is a ratio of two expectations over the prior,
  each an MPCM sum. The mode's likelihood is E[L], the MPCM mean of its
  branches' likelihoods.
* ``S`` (switched recently): the maneuver of a recent jump, flown on.
* ``K`` (kept): the maneuver flown since longer ago.

S and K fly the same dynamics (their sigma points keep their own (v, omega),
with a small random walk); what separates them is their history. A switch
(probability P = 1 - exp(-dt / mean hold) per step) sends any mode to J; J goes
on to S; S hands over to K at the rate r = 1 - exp(-dt / settle_s), the time
the measurements need to confirm or reject a switch:

              to K           to S              to J
    from K  [ 1 - P          0                 P ]
    from S  [ (1 - P) r      (1 - P)(1 - r)    P ]
    from J  [ 0              1 - P             P ]

The IMM recursion itself is ``estimators.imm``. With r = 1 a switch hypothesis
is kept apart for one step only, close to the GPB1 mixture of the seed's step 5;
with a dropped frame (a missing measurement) the modes predict only and the
mode probabilities follow the chain.

All branches (K, S and the MPCM points of J) go through filterpy's sigma
points and unscented transform as one batch (`estimators.ukf`'s batched
versions, equal to filterpy's to the bit): the propagation and the
measurement functions are evaluated for every (branch, sigma point) at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from comms.angles import wrap_angle
from comms.scenario import Mobility
from estimators import imm
from estimators.mpcm import Grid, Normal, Uniform, collocate
from estimators.rssi_model import RssiModel
from estimators.ukf import (
    PHI,
    batch_sigma_points,
    batch_unscented_transform,
    julier_points,
    unicycle,
)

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
            return cls(cfg.speed_min_mps, cfg.speed_max_mps, cfg.curvature_mean_per_m,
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


def stacked_grids(grids: list[Grid | None]) -> tuple[np.ndarray, np.ndarray]:
    """MPCM grids as arrays for compiled kernels: (F, 3, G) of each point's speed, curvature
    and weight (zero-padded to the largest grid), and each grid's size (0 for None)."""
    n_g = max((len(g.weights) for g in grids if g is not None), default=0)
    stacked = np.zeros((len(grids), 3, n_g))
    sizes = np.zeros(len(grids), dtype=np.int64)
    for i, g in enumerate(grids):
        if g is not None:
            sizes[i] = len(g.weights)
            stacked[i, :2, :sizes[i]] = g.points.T
            stacked[i, 2, :sizes[i]] = g.weights
    return stacked, sizes


@dataclass(frozen=True)
class RssiMeasurement:
    """One RSSI sample and the receiving side's own geometry when it was taken."""

    rssi_dbm: float
    own_xy: tuple[float, float]
    own_antenna_rad: float  # world-frame boresight of the antenna serving this neighbour
    dz_m: float = 0.0
    # the neighbour's antenna serving us, as it shared it (the particle filters model the
    # neighbour's gain with it); None: the neighbour taken at its peak gain
    peer_antenna_rad: float | None = None
    # the shift the neighbour learned for that antenna, as it shared it (fusion mode)
    peer_shift_rad: float | None = None


@dataclass
class StepResult:
    x: np.ndarray
    P: np.ndarray  # noqa: N815
    switch_probability: float  # posterior probability of a switch on this step (mode J)
    keep: np.ndarray  # mode K's state: the maneuver flown, not pulled by recent-switch hypotheses
    used_gps: bool
    used_rssi: bool


def _unwrap_headings(states: np.ndarray, reference) -> None:
    """In place: headings moved to within pi of ``reference``, so linear means are exact."""
    states[..., PHI] = reference + wrap_angle(states[..., PHI] - reference)


K, S, J = 0, 1, 2  # the modes: kept, switched recently, jumped this step


def transition_matrix(p_switch: float, r_settle: float) -> np.ndarray:
    """The mode chain of the module docstring (row: from, column: to)."""
    keep = 1.0 - p_switch
    return np.array([[keep, 0.0, p_switch],
                     [keep * r_settle, keep * (1.0 - r_settle), p_switch],
                     [0.0, keep, p_switch]])


class NeighbourUkf:
    """One neighbour's state under random switching, in a measurement ``mode``.

    Process noise is given as densities (per second), so the filter's random
    walk on the maneuver is the same whatever the step: ``q_speed`` in
    m/s per sqrt(s), ``q_turn_rate`` in rad/s per sqrt(s), ``q_position`` in
    m per sqrt(s), ``q_heading`` in rad per sqrt(s). ``settle_s`` is the time a switch
    hypothesis is kept apart (the S mode) before it merges with the kept one.
    """

    def __init__(self, x0: tuple[float, float, float], prior: ManeuverPrior, dt_s: float,
                 mode: str, gps_sigma_m: float, rssi_model: RssiModel | None = None,
                 position_sigma0_m: float = 3.0, heading_sigma0_rad: float = 0.2,
                 q_speed: float = 0.05, q_turn_rate: float = 0.005,
                 q_position: float = 0.05, q_heading: float = 0.003,
                 settle_s: float = 2.0) -> None:
        if mode not in MODES:
            raise ValueError(f"estimator mode: expected one of {MODES}, found {mode!r}")
        if mode != "gps" and rssi_model is None:
            raise ValueError(f"estimator mode {mode!r} needs an RSSI model")
        if not settle_s > 0.0:
            raise ValueError(f"settle_s: expected a duration > 0 s, found {settle_s!r}")
        self.mode = mode
        self.dt_s = dt_s
        self.prior = prior
        self.rssi_model = rssi_model
        self.points = julier_points(DIM)
        self.r_gps = gps_sigma_m**2
        self.r_settle = 1.0 - math.exp(-dt_s / settle_s)
        v0, w0 = prior.speed_mean, prior.speed_mean * prior.curvature_mean_per_m
        x = np.array([x0[0], x0[1], x0[2], v0, w0], dtype=float)
        p = np.diag([position_sigma0_m**2, position_sigma0_m**2, heading_sigma0_rad**2,
                     max(prior.speed_var, 1e-6), max(prior.turn_rate_var, 1e-8)])
        # the bank: every mode starts from the launch estimate, all weight on K
        self.means = np.repeat(x[None], 3, axis=0)
        self.covs = np.repeat(p[None], 3, axis=0)
        self.mu = np.array([1.0, 0.0, 0.0])
        self.x, self.P = x, p
        self.q_keep = np.diag([q_position, q_position, q_heading, q_speed, q_turn_rate])**2 * dt_s
        # after a jump the maneuver is exactly the MPCM point: only a floor keeps P regular
        self.q_jump = np.diag([q_position**2 * dt_s, q_position**2 * dt_s, q_heading**2 * dt_s,
                               1e-6, 1e-8])
        self.last: StepResult | None = None
        #: the reading's noise sd for the next step, if not the model's (the fusion mode
        #: widens it by what its level tracker and the patterns' depths leave unknown)
        self.sigma_override_db: float | None = None

    @property
    def rssi_sigma_db(self) -> float:
        return self.rssi_model.sigma_db if self.sigma_override_db is None \
            else self.sigma_override_db

    # ------------------------------------------------------------------ model
    def _branches(self, x0: np.ndarray, p0: np.ndarray, prior: ManeuverPrior,
                  jumps: bool) -> tuple[np.ndarray, np.ndarray]:
        """Sigma points after one step, (B, 2L+1, DIM): K, S, then J's MPCM points."""
        sig = batch_sigma_points(self.points, x0, p0)  # (3, 2L+1, DIM)
        if not jumps:
            return unicycle(sig[:2], sig[:2, :, V], sig[:2, :, OMEGA], self.dt_s), np.zeros(0)
        grid = maneuver_grid(prior)
        v = grid.points[:, 0]
        omega = v * grid.points[:, 1]
        branches = np.concatenate([sig[:2], np.repeat(sig[2:], len(v), axis=0)])
        branches[2:, :, V] = v[:, None]
        branches[2:, :, OMEGA] = omega[:, None]
        return unicycle(branches, branches[..., V], branches[..., OMEGA], self.dt_s), grid.weights

    def _measure(self, sigmas: np.ndarray, gps: bool, rssi: RssiMeasurement | None):
        """Measurement sigma points (n, dim_z) for the measurement set in use."""
        cols = []
        if gps:
            cols += [sigmas[:, 0], sigmas[:, 1]]
        if rssi is not None:
            cols.append(self.rssi_model.predict(rssi.own_xy, rssi.own_antenna_rad,
                                                sigmas[:, :2], rssi.dz_m))
        return np.stack(cols, axis=1)

    def _update(self, means, covs, z: np.ndarray, r: np.ndarray, gps: bool,
                rssi: RssiMeasurement | None):
        """The UKF update of every branch at once; returns means, covs, log-likelihoods."""
        wm, wc = self.points.Wm, self.points.Wc
        n_b = len(means)
        # as filterpy's UKF does after predict: fresh sigma points from each branch prior
        sig = batch_sigma_points(self.points, means, covs)
        zs = self._measure(sig.reshape(-1, DIM), gps, rssi).reshape(n_b, len(wm), -1)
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
        log_lik = -0.5 * (np.einsum("bi,bij,bj->b", y, s_inv, y) + logdet
                          + len(z) * math.log(2.0 * math.pi))
        return means, covs, log_lik

    def _mixing(self, p_switch: float) -> tuple[np.ndarray, np.ndarray]:
        """The IMM's predicted mode probabilities and mixing weights for this step."""
        return imm.mixing(self.mu, transition_matrix(p_switch, self.r_settle))

    # ------------------------------------------------------------------ step
    def step(self, gps_xy: tuple[float, float] | None, rssi: RssiMeasurement | None,
             prior: ManeuverPrior | None = None) -> StepResult:
        """Predict one step and update with the measurements of the mode that arrived."""
        prior = self.prior if prior is None else prior
        use_gps = gps_xy is not None and self.mode in ("gps", "fusion")
        use_rssi = rssi is not None and self.mode in ("rssi", "fusion")
        p_switch = 0.0 if prior.static else prior.switch_probability(self.dt_s)
        cbar, omega = self._mixing(p_switch)
        x0, p0 = imm.mix(self.means, self.covs, omega, PHI)
        jumps = p_switch > 0.0
        moved, grid_weights = self._branches(x0, p0, prior, jumps)
        _unwrap_headings(moved, moved[:, :1, PHI])
        n_b = len(moved)
        noise = np.concatenate([np.repeat(self.q_keep[None], 2, axis=0),
                                np.repeat(self.q_jump[None], n_b - 2, axis=0)])
        # filterpy's fast path, every branch at once (its headings unwrapped around its own)
        means, covs = batch_unscented_transform(moved, self.points.Wm, self.points.Wc, noise)
        log_lik = np.zeros(n_b)
        if use_gps or use_rssi:
            z = np.array(([gps_xy[0], gps_xy[1]] if use_gps else [])
                         + ([rssi.rssi_dbm] if use_rssi else []))
            r = np.diag([self.r_gps] * (2 * use_gps)
                        + ([self.rssi_sigma_db**2] if use_rssi else []))
            means, covs, log_lik = self._update(means, covs, z, r, use_gps,
                                                rssi if use_rssi else None)
        mode_means, mode_covs = np.empty((3, DIM)), np.empty((3, DIM, DIM))
        mode_means[:2], mode_covs[:2] = means[:2], covs[:2]
        mode_lik = np.zeros(3)
        mode_lik[:2] = log_lik[:2]
        if jumps:
            # J: the MPCM reduction of its points under the posterior weights w_j L_j
            top = log_lik[2:].max()
            lik = grid_weights * np.exp(log_lik[2:] - top)
            mode_means[J], mode_covs[J] = imm.moment_match(means[2:], covs[2:],
                                                           lik / lik.sum(), PHI)
            mode_lik[J] = top + math.log(lik.sum())
        else:  # nothing jumps: J is unreachable and keeps the mixed estimate
            mode_means[J], mode_covs[J] = x0[J], p0[J]
            mode_lik[J] = 0.0
        self.mu = imm.posterior(cbar, mode_lik)
        mode_means[:, PHI] = wrap_angle(mode_means[:, PHI])
        self.means, self.covs = mode_means, 0.5 * (mode_covs + np.swapaxes(mode_covs, 1, 2))
        x, cov = imm.moment_match(self.means, self.covs, self.mu, PHI)
        x[PHI] = wrap_angle(float(x[PHI]))
        self.x, self.P = x, 0.5 * (cov + cov.T)
        self.last = StepResult(self.x.copy(), self.P.copy(), float(self.mu[J]),
                               self.means[K].copy(), use_gps, use_rssi)
        return self.last

    @property
    def speed_mps(self) -> float:
        return float(self.x[V])

    @property
    def turn_rate_rps(self) -> float:
        return float(self.x[OMEGA])
