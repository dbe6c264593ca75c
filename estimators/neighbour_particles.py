"""A particle filter for a neighbour from RSSI readings: the companion's neighbour filter in
the ``rssi`` mode (docs/models.md 5.4).

The motion is the neighbour UKF's (`estimators.neighbour`): the state (x, y, phi, v,
omega), the maneuver redrawn from its pdfs (`ManeuverPrior`: v ~ U, kappa ~ N, omega =
v kappa) with probability P = 1 - exp(-dt / mean hold) per step and otherwise flown on
with the kept mode's random walk, the unicycle of docs/models.md 1.1. A reading is

    z = h(p; shift + delta) + b + w,    w ~ N(0, sigma^2),

`estimators.rssi_model.RssiModel`'s prediction with two constants the model cannot know,
carried by every particle and so marginalised: ``delta``, an error of the model's shift
(N(0, shift_sd^2): the datasheet's shift is 0 within the learner's +-20 deg, sd 11.5 deg),
and ``b``, an error of its level (N(0, level_sd^2): the gains' loss, the neighbour's
pointing). Without them a model off by a constant is trusted as if its error were white,
and the filter is overconfident: acda_pair's true 18 deg shift, at 316 m, moved the
estimate 100 m sideways (measured: mean NEES 16 of 3 with the shift, 3.0 without it).
With RSSI only a constant shift and the bearing cannot be told apart (h depends on
beta + shift): the covariance must say so, and it does.

Where the UKF must summarise the posterior by one Gaussian per mode, the particles carry
what the readings leave (`estimators.rssi_information`): a bearing seen only up to its
sign near boresight, a range known to tens of metres. Both directions' readings
(LINK_RSSI and the neighbour's LINK_REMOTE_RSSI) weight the particles, each with the own
antenna's heading of its tick. A neighbour in the rssi or fusion mode shares its antennas'
world headings over the air (NAMED_VALUE_FLOAT ``ANTENNA_NAME % sysid``); with one, the
neighbour's gain is its pattern at its pointing error from its look-back direction, its
own unknown shift a third per-particle constant (N(0, shift_sd^2)), instead of its peak.
In the fusion mode it also shares the shift it learned (``SHIFT_NAME``), and the constant
is that one's error. This filter is also the fusion mode's through a gap in the fixes
(`estimators.neighbour_fusion`), started from the UKF bank (``mixture``).

Per step: propagate (a switch redraws the maneuver; position, heading and the kept
maneuver get the process noise), weight by the readings' likelihood (a Student t, robust
to a burst of model error: `reading_log_likelihood`), resample
systematically when the effective sample size falls below half, with the regularised
filter's jitter. The summary (mean, covariance; the heading's by the wrapped deviation
from its circular mean) is consistent where the particles represent the posterior
(`tests/unit/estimators/test_neighbour_particles.py`, over seeds). Deterministic for a
given ``rng``; every sum is elementwise numpy (no BLAS kernel).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from comms import smallmat
from comms.angles import wrap_angle
from comms.radio import free_space_offset_db, free_space_one, gain_one
from estimators.neighbour import ManeuverPrior, RssiMeasurement, StepResult
from estimators.rssi_model import RssiModel
from estimators.ukf import unicycle

DIM = 5  # the state
SHIFT, LEVEL, PEER_SHIFT = 5, 6, 7  # the particles' columns of what the model cannot know
COLUMNS = 8
#: the NAMED_VALUE_FLOAT a companion in the rssi or fusion mode shares over the air, per
#: neighbour: the world heading of its antenna serving it (``ANTENNA_NAME % sysid``)
ANTENNA_NAME = "ant%d"
#: and, in the fusion mode, the shift it learned for that antenna (a model fitted on GPS
#: geometry: information the neighbour has and we do not)
SHIFT_NAME = "shf%d"
SHIFT_SD_RAD = math.radians(20.0) / math.sqrt(3.0)  # uniform on the learner's +-20 deg
LEVEL_SD_DB = 3.0
LEVEL_TAU_S = 5.0  # the level error's correlation time (Gauss-Markov)
JITTER = 0.5  # of the kernel's optimal width at 1 s steps (see _resample)
#: how well a pattern's depth (G_max - G_min) is known: the learner's prior on it
#: (`controllers.rssi_learning`), which its +-15 deg dither never reaches far enough to fit
DEPTH_SD_DB = 5.0
#: the degrees of freedom of a reading's error about the model (Student t, scale sigma):
#: see `reading_log_likelihood`
READING_DOF = 3.0


@dataclass(frozen=True)
class Estimate:
    x: np.ndarray  # (5,): mean, heading the circular mean
    P: np.ndarray  # noqa: N815 - (5, 5)
    effective_size: float
    shift_offset_rad: tuple[float, float]  # the posterior mean and sd of delta
    level_offset_db: tuple[float, float]  # of b


def reading_log_likelihood(residual_db: np.ndarray, sigma_db: float,
                           dof: float = READING_DOF) -> np.ndarray:
    """The log-likelihood (up to a constant) of readings ``residual_db`` off the model: a
    Student t of ``dof`` degrees of freedom and scale ``sigma_db``, not a Gaussian.

    A reading's error is its noise plus what the model leaves out, and the second comes in
    bursts many sigmas wide: the neighbour's gain while the line of sight turns 9 deg a
    tick (a close pair at 1 s steps), a level that jumped, a null. Under a Gaussian a
    reading r sigmas off every particle weighs them by exp(-r^2 / 2), so the one particle
    it fits least badly takes all the weight, and the cloud collapses to the jitter around
    it, far from the truth: gps_denied_pair close at dt 1 s, seed 42, went to a 0.1 m sd at
    44 m of error (NEES 1.4e6), and over 50 seeds the mean NEES / 3 was 198 (median 1.51).
    Under the t a burst costs (dof + 1) / 2 log(1 + r^2 / dof), about (dof + 1) log r, so
    it moves the weights little; near the model the t is close to the Gaussian. With
    dof = 3 it is 1.07 (median 0.84; `benchmarks/bench_gps_denied.py`). The
    price is information: the t's Fisher information about the reading's mean is
    (dof + 1) / (dof + 3) = 2/3 of the Gaussian's (`estimators.rssi_information` states
    the Gaussian's, the datasheet model's bound)."""
    return -0.5 * (dof + 1.0) * np.log1p((residual_db / sigma_db) ** 2 / dof)


def depth_variance(model: RssiModel, own_loss, peer_loss):
    """The variance a reading's prediction owes to the patterns' depths, from each side's
    gain below its peak (`prediction`): a gain is G_min + (G_max - G_min) u in dB
    (`comms.radio.Pattern`), so a depth known to ``DEPTH_SD_DB`` puts (1 - u) DEPTH_SD_DB =
    loss / depth DEPTH_SD_DB on a gain ``loss`` dB below its peak, each side's
    independently. Near the peak, where the learner's dither fits the model, it is nothing;
    in a null or the back lobe several dB. (The fusion mode's UKF widens its noise by it.
    The particles do not: on gps_denied_pair's close pair it made their errors larger,
    15 -> 25 m at dt 0.1 s, and their NEES no nearer 3.)"""
    own = own_loss / max(model.gain_max_dbi - model.gain_min_dbi, 1e-9)
    peer = peer_loss / max(model.peer_gain_dbi - model.gain_min_dbi, 1e-9)
    return (own * own + peer * peer) * DEPTH_SD_DB**2


def prediction(model: RssiModel, states: np.ndarray, r: RssiMeasurement):
    """The expected reading for each row of ``states`` (n, COLUMNS), and each side's gain
    below its peak (own, neighbour's; (n,) each): the model's prediction with the row's
    shift and level errors. With the neighbour's shared antenna heading the neighbour's
    gain is its pattern at its pointing error (the datasheet's shape up to the peer's gain;
    its shift the one it shared, if it did, plus the row's PEER_SHIFT: the shift itself, or
    that one's error), else its peak."""
    m, s = model, states
    dx, dy = s[:, 0] - r.own_xy[0], s[:, 1] - r.own_xy[1]
    d = np.sqrt(dx * dx + dy * dy + r.dz_m * r.dz_m)
    los = np.arctan2(dy, dx)
    optimum = los + m.shift_rad + s[:, SHIFT]
    peer = np.full(len(s), m.peer_gain_dbi)
    if r.peer_antenna_rad is not None:  # the neighbour looks back along los + pi
        shared = 0.0 if r.peer_shift_rad is None else r.peer_shift_rad
        peer = m.pattern.gain_dbi(los + math.pi + shared + s[:, PEER_SHIFT]
                                  - r.peer_antenna_rad, m.peer_gain_dbi, m.gain_min_dbi)
    own = m.gain_dbi(optimum - r.own_antenna_rad)
    return (m.free_space_db(d) + peer + own + s[:, LEVEL], m.gain_max_dbi - own,
            m.peer_gain_dbi - peer)


def prediction_one(model: RssiModel, xy: Sequence[float], r: RssiMeasurement
                   ) -> tuple[float, float, float]:
    """`prediction` of one neighbour position with no model errors, in scalars (the fusion
    mode's UKF calls it a few times a step, where numpy's per-call cost is most of it;
    compiled, `_prediction_one`: 0.4 times the Python's cost, profiled)."""
    m, pattern = model, model.pattern
    peer_antenna = math.nan if r.peer_antenna_rad is None else r.peer_antenna_rad
    shared = 0.0 if r.peer_shift_rad is None else r.peer_shift_rad
    return _prediction_one(
        float(xy[0]) - r.own_xy[0], float(xy[1]) - r.own_xy[1], r.dz_m, r.own_antenna_rad,
        peer_antenna, shared, m.shift_rad, m.gain_max_dbi, m.gain_min_dbi, m.peer_gain_dbi,
        free_space_offset_db(m.tx_power_dbm, m.frequency_hz), pattern.elements,
        math.pi * pattern.spacing_wavelengths, pattern.boresight_factor)


@numba.njit(cache=True)
def _prediction_one(dx: float, dy: float, dz: float, own_antenna: float, peer_antenna: float,
                    peer_shift: float, shift: float, g_max: float, g_min: float,
                    peer_gain: float, offset_db: float, elements: int, pi_spacing: float,
                    boresight: float) -> tuple[float, float, float]:
    """`prediction_one`'s arithmetic (``peer_antenna`` NaN: none shared, the neighbour at its
    peak): each formula's scalar form from its home (`comms.radio`)."""
    los = math.atan2(dy, dx)
    own = gain_one(los + shift - own_antenna, g_max, g_min, elements, pi_spacing, boresight)
    peer = peer_gain
    if not math.isnan(peer_antenna):
        peer = gain_one(los + math.pi + peer_shift - peer_antenna, peer_gain, g_min, elements,
                        pi_spacing, boresight)
    free = free_space_one(offset_db, dx * dx + dy * dy + dz * dz)
    return free + peer + own, g_max - own, peer_gain - peer


def warm_up() -> None:
    """Compile (or load from the cache) `_prediction_one`, before a fork server forks."""
    _prediction_one(100.0, 10.0, 0.0, 0.1, math.nan, 0.0, 0.0, 13.0, -20.0, 13.0, -40.0, 8,
                    0.3, 1.0)
    _prediction_one(100.0, 10.0, 0.0, 0.1, 3.0, 0.0, 0.0, 13.0, -20.0, 13.0, -40.0, 8, 0.3, 1.0)


def _draw_mixture(means: np.ndarray, covs: np.ndarray, weights: np.ndarray, n: int,
                  rng: np.random.Generator) -> np.ndarray:
    """n draws from a Gaussian mixture, the components in proportion to their weights
    (systematically: each gets its share to within one draw)."""
    cum = np.cumsum(np.asarray(weights, dtype=float) / float(np.sum(weights)))
    cum[-1] = 1.0
    comp = np.searchsorted(cum, (rng.random() + np.arange(n)) / n)
    out = np.empty((n, DIM))
    for m in range(len(means)):
        rows = comp == m
        if rows.any():
            cov = 0.5 * (covs[m] + covs[m].T)
            low = smallmat.cholesky(cov + 1e-12 * max(float(np.trace(cov)), 1.0) * np.eye(DIM))
            z = rng.standard_normal((int(rows.sum()), DIM))
            draw = np.repeat(np.asarray(means[m], dtype=float)[None], len(z), axis=0)
            for k in range(DIM):  # L z column by column: elementwise, no BLAS kernel
                draw += z[:, k:k + 1] * low[:, k]
            out[rows] = draw
    return out


class NeighbourParticles:
    def __init__(self, x0: tuple[float, float, float], prior: ManeuverPrior, dt_s: float,
                 rssi_model: RssiModel, rng: np.random.Generator, particles: int = 4000,
                 position_sigma0_m: float = 3.0, heading_sigma0_rad: float = 0.2,
                 q_speed: float = 0.05, q_turn_rate: float = 0.005, q_position: float = 0.05,
                 q_heading: float = 0.003, shift_sd_rad: float = SHIFT_SD_RAD,
                 level_sd_db: float = LEVEL_SD_DB, level_tau_s: float = LEVEL_TAU_S,
                 mixture: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                 level_start: tuple[float, float] | None = None,
                 peer_shift_sd_rad: float | None = None) -> None:
        """``mixture``: (means (M, 5), covariances (M, 5, 5), weights (M,)), a Gaussian
        mixture to draw the particles' states from (a handover from the UKF bank,
        `estimators.neighbour_fusion`) instead of ``x0`` with the position and heading sds
        and the maneuver from its pdfs; ``level_start``: the level error's mean and sd to
        start from (what the readings showed before a handover) instead of 0 and
        ``level_sd_db``, which stays the process's sd; ``peer_shift_sd_rad``: the sd of the
        neighbour's shift (of its error, where the neighbour shares what it learned), else
        ``shift_sd_rad``."""
        if particles < 2:
            raise ValueError(f"particles: expected at least 2, found {particles}")
        self.prior, self.dt_s, self._model, self.rng = prior, dt_s, rssi_model, rng
        self.mode = "rssi"
        self.q = np.array([q_position, q_position, q_heading, q_speed, q_turn_rate]) \
            * math.sqrt(dt_s)
        self.level_keep = math.exp(-dt_s / level_tau_s)
        self.level_noise = level_sd_db * math.sqrt(1.0 - self.level_keep**2)
        n = particles
        s = np.zeros((n, COLUMNS))
        if mixture is None:
            s[:, 0] = x0[0] + position_sigma0_m * rng.standard_normal(n)
            s[:, 1] = x0[1] + position_sigma0_m * rng.standard_normal(n)
            s[:, 2] = x0[2] + heading_sigma0_rad * rng.standard_normal(n)
            s[:, 3], s[:, 4] = self._maneuvers(n)
        else:
            s[:, :DIM] = _draw_mixture(*mixture, n, rng)
        s[:, 2] = wrap_angle(s[:, 2])
        s[:, SHIFT] = shift_sd_rad * rng.standard_normal(n)
        level_mean, level_sd = (0.0, level_sd_db) if level_start is None else level_start
        s[:, LEVEL] = level_mean + level_sd * rng.standard_normal(n)
        s[:, PEER_SHIFT] = (shift_sd_rad if peer_shift_sd_rad is None else peer_shift_sd_rad) \
            * rng.standard_normal(n)
        self.states = s
        self.log_w = np.full(n, -math.log(n))
        self.jumped = np.zeros(n, dtype=bool)
        first = self.estimate()
        self.x, self.P = first.x, first.P

    @property
    def rssi_model(self) -> RssiModel:
        return self._model

    @rssi_model.setter
    def rssi_model(self, model: RssiModel) -> None:
        """A new (learned) model: each particle keeps the shift and level it believes in,
        its offsets moved by the model's change. With RSSI the only measurement the learner
        fitted the model to this filter's own estimates, so what it says is not new
        information about the environment; taking its shift at face value would count the
        filter's readings twice (measured: mean NEES in the hundreds at dt 0.1)."""
        if hasattr(self, "states"):
            self.states[:, SHIFT] += self._model.shift_rad - model.shift_rad
            self.states[:, LEVEL] += self._model.gain_max_dbi - model.gain_max_dbi
        self._model = model

    def _maneuvers(self, n: int, prior: ManeuverPrior | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        p = self.prior if prior is None else prior
        v = self.rng.uniform(p.speed_min_mps, p.speed_max_mps, n) \
            if p.speed_max_mps > p.speed_min_mps else np.full(n, p.speed_min_mps)
        kappa = p.curvature_mean_per_m + math.sqrt(p.curvature_var) * self.rng.standard_normal(n)
        return v, v * kappa

    def predict(self, prior: ManeuverPrior | None = None) -> None:
        """One step of the model; ``prior``: the maneuver pdfs of now (the intention
        estimator's, once it has learned them), else the declared ones."""
        prior = self.prior if prior is None else prior
        s, n = self.states, len(self.states)
        p_switch = 0.0 if prior.static else prior.switch_probability(self.dt_s)
        jump = self.rng.random(n) < p_switch
        v, w = self._maneuvers(n, prior)
        s[jump, 3], s[jump, 4] = v[jump], w[jump]
        self.jumped = jump
        moved = unicycle(s, s[:, 3], s[:, 4], self.dt_s)
        moved[:, :DIM] += self.q * self.rng.standard_normal((n, DIM))
        moved[:, 2] = wrap_angle(moved[:, 2])
        moved[:, LEVEL] = self.level_keep * moved[:, LEVEL] \
            + self.level_noise * self.rng.standard_normal(n)
        self.states = moved

    def predict_rssi(self, r: RssiMeasurement) -> np.ndarray:
        """Each particle's expected reading (`prediction`: its own shift and level errors)."""
        return prediction(self.rssi_model, self.states, r)[0]

    def update(self, readings: Sequence[RssiMeasurement], before_resample: bool = False) -> None:
        """Weight by the readings, then resample if degenerate (unless ``before_resample``:
        the caller reads the weights first)."""
        log_l = np.zeros(len(self.states))
        for r in readings:
            log_l += reading_log_likelihood(r.rssi_dbm - self.predict_rssi(r),
                                            self.rssi_model.sigma_db)
        self.log_w = self.log_w + log_l
        self.log_w -= self.log_w.max()
        self.log_w -= math.log(float(np.sum(np.exp(self.log_w))))
        if not before_resample:
            self._resample_if_degenerate()

    def step(self, gps_xy: tuple[float, float] | None,
             readings: Sequence[RssiMeasurement | None] | RssiMeasurement | None,
             prior: ManeuverPrior | None = None) -> StepResult:
        """`NeighbourUkf.step`'s contract for the companion: predict, weight by the readings
        that arrived (RSSI only: a GPS fix is not this filter's measurement), summarise.
        ``switch_probability`` is the posterior weight of the particles that switched on
        this step; ``keep`` the posterior mean (its maneuver: the intention estimator's
        input)."""
        del gps_xy  # the RSSI-only filter
        self.predict(prior)
        if isinstance(readings, RssiMeasurement):
            readings = [readings]
        readings = [r for r in (readings or []) if r is not None]
        if readings:
            self.update(readings, before_resample=True)
        w_jump = float(np.sum(np.exp(self.log_w)[self.jumped]))
        if readings:
            self._resample_if_degenerate()
        est = self.estimate()
        self.x, self.P = est.x, est.P
        return StepResult(est.x.copy(), est.P.copy(), w_jump, est.x.copy(), False,
                          bool(readings))

    @property
    def speed_mps(self) -> float:
        return float(self.x[3])

    @property
    def turn_rate_rps(self) -> float:
        return float(self.x[4])

    def effective_size(self) -> float:
        w = np.exp(self.log_w)
        return float(1.0 / np.sum(w * w))

    def _resample_if_degenerate(self) -> None:
        if self.effective_size() < 0.5 * len(self.states):
            self._resample()

    def _resample(self) -> None:
        """Systematic resampling, then the regularised filter's jitter (Musso, Oudjane and
        Le Gland 2001): each column moved by h times its weighted spread, with the
        Gaussian kernel's optimal h = (4 / (n (d + 2)))^(1 / (d + 4)), so that copies of
        one particle spread again (without it a lost track stayed lost: one seed of 20
        kept a NEES of 320). h is scaled by sqrt(dt / 1 s) below 1 s: the jitter is a
        random walk added at each resampling, which comes more often at small steps
        (without the scaling the NEES fell to 0.45 of its dimension at dt 0.1)."""
        n = len(self.states)
        w = np.exp(self.log_w)
        spread = np.sqrt(np.maximum(self._weighted_variances(w), 0.0))
        cum = np.cumsum(w)
        cum[-1] = 1.0
        picks = np.searchsorted(cum, (self.rng.random() + np.arange(n)) / n)
        states = self.states[picks].copy()
        h = JITTER * (4.0 / (n * (COLUMNS + 2))) ** (1.0 / (COLUMNS + 4)) \
            * min(1.0, self.dt_s) ** 0.25
        states += h * spread * self.rng.standard_normal((n, COLUMNS))
        states[:, 2] = wrap_angle(states[:, 2])
        self.states = states
        self.log_w = np.full(n, -math.log(n))

    def _weighted_variances(self, w: np.ndarray) -> np.ndarray:
        s = self.states
        mean = np.sum(w[:, None] * s, axis=0)
        dev = s - mean
        dev[:, 2] = wrap_angle(s[:, 2] - self._circular_mean(w))
        return np.sum(w[:, None] * dev * dev, axis=0)

    def _circular_mean(self, w: np.ndarray) -> float:
        s = self.states
        return math.atan2(float(np.sum(w * np.sin(s[:, 2]))), float(np.sum(w * np.cos(s[:, 2]))))

    def estimate(self) -> Estimate:
        w = np.exp(self.log_w)
        s = self.states[:, :DIM]
        mean = np.sum(w[:, None] * s, axis=0)
        mean[2] = self._circular_mean(w)
        dev = s - mean
        dev[:, 2] = wrap_angle(dev[:, 2])
        wd = w[:, None] * dev
        cov = np.array([[float(np.sum(wd[:, i] * dev[:, j])) for j in range(DIM)]
                        for i in range(DIM)])
        var = self._weighted_variances(w)
        extra = [(float(np.sum(w * self.states[:, c])), math.sqrt(max(float(var[c]), 0.0)))
                 for c in (SHIFT, LEVEL)]
        return Estimate(mean, 0.5 * (cov + cov.T), self.effective_size(), *extra)
