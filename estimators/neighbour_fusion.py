"""The ``fusion`` mode's neighbour filter: the UKF + MPCM IMM while fixes arrive, a particle
filter through a gap in them (docs/models.md 5.5).

With the neighbour's GPS arriving, the posterior is close to one Gaussian per mode (a
fix pins the position to a metre), and the IMM of `estimators.neighbour` fuses the fix
and the own reading in one update, cheaply and in one compiled batch for every
neighbour. Without fixes, RSSI is the only measurement, and the posterior it leaves is
not Gaussian (`estimators.rssi_information`: a bearing seen up to its sign, a range known
to tens of metres): one Gaussian per mode is overconfident by orders of magnitude there
(the particle filter's module docstring has the figures). So this filter hands over:

* **to the particles**, after ``handover_steps`` steps in a row without a fix (a second,
  and at least two steps: a fix that misses one step is a dropped frame, not a denial).
  The particles are drawn from the IMM bank (each mode's Gaussian in proportion to its
  probability); their level error starts from what the readings showed while the fixes
  arrived (below), its process then ``HANDOVER_LEVEL_SD_DB`` over ``HANDOVER_LEVEL_TAU_S``;
  their shift errors from the models': ``LEARNED_SHIFT_SD_RAD`` for a model the learner
  fitted on GPS-era geometry (the own one, and the neighbour's where it shares the shift
  it learned), the datasheet's +-20 deg otherwise;
* **back to the UKF** at the first fix: every mode takes the particles' mean and
  covariance, and the step fuses the fix as usual.
* **neither, on a late fix**: a fix that came but was taken before the step's time (by
  up to ``LATE_FIX_S``) says the neighbour's GPS is up and its relay came late, as it
  does when a companion runs behind the realtime clock. It is no measurement of the
  state the step goes to, and no denial either: the UKF predicts, without the fix and
  without the reading (RSSI alone is what the particles are for), and the count of
  steps without a fix starts again, as at a fix (a pod catching up steps several ticks
  for each relay that reaches it, so steps with nothing at all fall between late ones).
  Before, a pod a second behind the clock saw every relayed fix late, its filters all
  handed over, and the particles' 3-6 ms a step kept it behind.

**The UKF's reading.** What a fix tells dwarfs what a reading does at any range (at 40 m
the Cramer-Rao bound with both is 5 % below the fix's alone; bench_gps_denied.py), so the
reading must above all not pull the estimate: the UKF takes it with the level tracked so
far taken out, the neighbour's gain below its peak (from its shared heading and shift, at
the estimate) put back, since the UKF's model has the neighbour at its peak, and its noise
widened by the level's uncertainty and by how little the patterns' depths are known
(`neighbour_particles.depth_variance`); and only in the main lobe (both sides together
within ``TRUSTED_LOSS_DB`` of their peaks at the estimate), where the learner's dither
fitted the model and one Gaussian's sigma points do not straddle a null.

**The level before a gap.** While fixes arrive, each main-lobe reading's residual
against the particle filter's prediction at the posterior estimate
(`neighbour_particles.prediction_one`, no model errors) is a reading of the level error b
plus noise, b a Gauss-Markov process (sd ``LEVEL_SD_DB``, correlation time
``LEVEL_TAU_S``). A scalar Kalman filter on b (predict b <- a b, update with each
residual, variance sigma^2 of the model plus the depth term) gives b's mean and variance
at the handover: what that model says the readings told. It runs on both directions'
readings.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from comms.timebase import ticks_in
from estimators.neighbour import ManeuverPrior, NeighbourUkf, RssiMeasurement, StepResult
from estimators.neighbour_particles import (
    LEVEL_SD_DB,
    LEVEL_TAU_S,
    SHIFT_SD_RAD,
    NeighbourParticles,
    depth_variance,
    prediction_one,
)
from estimators.rssi_model import RssiModel

#: a learned shift's error sd: the learner's fits on acda_pair are 1.3-2 deg off its truth,
#: with a measured error sd of 2 deg (its reported sd is smaller: the RSSI-learning issue)
LEARNED_SHIFT_SD_RAD = math.radians(3.0)
HANDOVER_S = 1.0  # without fixes for this long, the particles take over
#: a fix at most this old (against the step's time) is a late relay, not a denial: the
#: realtime clock drops a node silent for its ack timeout, 5 s by default
LATE_FIX_S = 5.0
TRUSTED_LOSS_DB = 6.0  # the main lobe: 6 dB below the peak at 33 deg (8 elements, 0.1 wl)
#: the level error's process after a handover: the readings calibrated it while fixes
#: arrived, and what moves it then is mostly the neighbour's pointing loss (a few tenths of
#: a dB at its 0.1 rad): slower and smaller than the rssi mode's uncalibrated 3 dB over 5 s.
#: Measured on acda_pair's denial, seeds 1-9: 1 dB over 20 s gave a mean error of 24.6 m
#: and pointing 0.087 rad, 3 dB over 5 s 29.2 m and 0.094 rad
HANDOVER_LEVEL_SD_DB = 1.0
HANDOVER_LEVEL_TAU_S = 20.0


class LevelTracker:
    """The scalar Kalman filter on the level error b of the module docstring."""

    def __init__(self, dt_s: float, sd_db: float = LEVEL_SD_DB,
                 tau_s: float = LEVEL_TAU_S) -> None:
        self.keep = math.exp(-dt_s / tau_s)
        self.q = sd_db**2 * (1.0 - self.keep**2)
        self.mean, self.var = 0.0, sd_db**2

    def predict(self) -> None:
        self.mean *= self.keep
        self.var = self.keep**2 * self.var + self.q

    def update(self, residual_db: float, sigma_db: float) -> None:
        gain = self.var / (self.var + sigma_db**2)
        self.mean += gain * (residual_db - self.mean)
        self.var *= 1.0 - gain


class NeighbourFusion:
    """One neighbour in the ``fusion`` mode: `NeighbourUkf`'s contract (``step``, ``x``,
    ``P``, ``rssi_model``), the UKF or the particles inside (module docstring)."""

    mode = "fusion"

    def __init__(self, ukf: NeighbourUkf, rng: np.random.Generator,
                 particles: int = 4000) -> None:
        if ukf.mode != "fusion":
            raise ValueError(f"NeighbourFusion: expected a fusion-mode UKF, found {ukf.mode!r}")
        self.ukf, self.rng, self.n_particles = ukf, rng, particles
        self.dt_s, self.prior = ukf.dt_s, ukf.prior
        self.handover_steps = ticks_in(HANDOVER_S, ukf.dt_s, minimum=2)
        self.particles: NeighbourParticles | None = None
        self.level = LevelTracker(ukf.dt_s)
        self.without_fix = 0  # steps in a row without a fix
        self.handovers = 0  # to the particles, since the start
        self.particle_steps = 0  # steps the particles took, since the start
        self.late_fix_steps = 0  # steps on a late fix (predicted only), since the start
        self._late = False  # this step's: on a late fix
        self._model = ukf.rssi_model
        self._peer_shift_shared = False  # whether the neighbour shares its learned shift

    # ---------------------------------------------------------------- contract
    @property
    def x(self) -> np.ndarray:
        return self.ukf.x if self.particles is None else self.particles.x

    @property
    def P(self) -> np.ndarray:  # noqa: N802 - the filters' name for it
        return self.ukf.P if self.particles is None else self.particles.P

    @property
    def rssi_model(self) -> RssiModel:
        return self._model

    @rssi_model.setter
    def rssi_model(self, model: RssiModel) -> None:
        self._model = model
        if self.particles is not None:
            self.particles.rssi_model = model

    def route(self, gps_xy: tuple[float, float] | None, reading: RssiMeasurement | None,
              late: bool = False) -> tuple[NeighbourUkf, RssiMeasurement | None] | None:
        """This step's filter: the UKF and the own reading it takes (level-compensated;
        the caller may step it in a batch with others, then calls `after_ukf`), or None:
        the particles (the caller steps `particles`). Hands over either way as the
        module docstring says; ``late``: no fix for this step, but a late one came."""
        self._late = late and gps_xy is None and self.particles is None
        if self._late:  # the GPS is up: the count of steps without a fix starts again
            self.without_fix = 0
            self.late_fix_steps += 1
            self.ukf.rssi_model = self._model
            self.ukf.sigma_override_db = None
            return self.ukf, None
        if gps_xy is not None:
            self.without_fix = 0
            if self.particles is not None:
                self._hand_back()
        else:
            self.without_fix += 1
            if self.particles is None and self.without_fix >= self.handover_steps:
                self._hand_over()
        if self.particles is not None:
            self.particle_steps += 1
            return None
        return self.ukf, self._ukf_reading(reading)

    def _ukf_reading(self, r: RssiMeasurement | None) -> RssiMeasurement | None:
        """The own reading as the UKF takes it: the level tracked so far taken out, the
        neighbour's gain below its peak put back (where it shared its antenna heading; the
        UKF's model takes the neighbour at its peak), the noise widened by the level's
        uncertainty and the patterns' depths (`neighbour_particles.depth_variance`); none at
        all where, at
        the estimate, the two sides' gains are more than ``TRUSTED_LOSS_DB`` below their
        peaks: past the main lobe the pattern turns (a null near 60 deg), and one
        Gaussian's sigma points straddle it. A model off by a constant must not pull the
        estimate."""
        u, model = self.ukf, self._model
        u.rssi_model = model
        u.sigma_override_db = None
        if r is None:
            return None
        _, own_loss, peer_loss = prediction_one(model, u.x, r)
        if own_loss + peer_loss > TRUSTED_LOSS_DB:
            return None
        u.sigma_override_db = math.sqrt(model.sigma_db**2 + self.level.var
                                        + depth_variance(model, own_loss, peer_loss))
        return replace(r, rssi_dbm=r.rssi_dbm - self.level.mean + peer_loss)

    def step(self, gps_xy: tuple[float, float] | None,
             readings: Sequence[RssiMeasurement | None],
             prior: ManeuverPrior | None = None, late: bool = False) -> StepResult:
        """One step with this tick's fix and both directions' readings (own first);
        ``late``: see `route`."""
        routed = self.route(gps_xy, readings[0] if readings else None, late)
        if routed is None:
            return self.particles.step(None, readings, prior)
        ukf, reading = routed
        res = ukf.step(gps_xy, reading, prior)
        self.after_ukf(readings)
        return res

    def after_ukf(self, readings: Sequence[RssiMeasurement | None]) -> None:
        """The level tracker's step on the readings' residuals at the UKF's posterior (those
        in the main lobe, as the UKF takes them); none on a late fix's step, whose
        posterior is a prediction."""
        self.level.predict()
        if self._late:
            return
        for r in readings:
            if r is None:
                continue
            self._peer_shift_shared = r.peer_shift_rad is not None
            expected, own_loss, peer_loss = prediction_one(self._model, self.ukf.x, r)
            if own_loss + peer_loss <= TRUSTED_LOSS_DB:
                var = self._model.sigma_db**2 + depth_variance(self._model, own_loss, peer_loss)
                self.level.update(r.rssi_dbm - expected, math.sqrt(var))

    # ---------------------------------------------------------------- handovers
    def _hand_over(self) -> None:
        self.handovers += 1
        u, model = self.ukf, self._model
        shift_sd = LEARNED_SHIFT_SD_RAD if model.source == "learned" else SHIFT_SD_RAD
        peer_sd = LEARNED_SHIFT_SD_RAD if self._peer_shift_shared else SHIFT_SD_RAD
        self.particles = NeighbourParticles(
            tuple(u.x[:3]), self.prior, self.dt_s, model, self.rng, self.n_particles,
            shift_sd_rad=shift_sd, peer_shift_sd_rad=peer_sd, mixture=(u.means, u.covs, u.mu),
            level_start=(self.level.mean, math.sqrt(self.level.var)),
            level_sd_db=HANDOVER_LEVEL_SD_DB, level_tau_s=HANDOVER_LEVEL_TAU_S)

    def _hand_back(self) -> None:
        p, u = self.particles, self.ukf
        u.means[:] = p.x
        u.covs[:] = p.P
        u.x, u.P = p.x.copy(), p.P.copy()
        self.particles = None
