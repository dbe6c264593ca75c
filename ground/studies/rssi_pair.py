"""A pair of UAVs under the RSSI model, simulated as the filters assume it (docs/models.md
5.4): the neighbour filters side by side on the same readings, beside the Cramer-Rao bound.

The neighbour flies the smooth-turn model exactly as its prior says (maneuver switches at
the prior's rate, v ~ U, kappa ~ N); the own UAV flies a steady turn and points its
antenna at the neighbour's true line of sight plus a +-``dither_deg`` sine of period
``dither_period_s`` (the excitation the learner's dither gives; both filters are told the
heading); each tick brings ``readings`` readings z = h(p; shift + delta) + b + N(0,
sigma^2) of the filters' own `RssiModel`, with the model errors the particle filter
assumes (``model_errors``: a shift error delta drawn once, a Gauss-Markov level error b).
So the data come from the particle filter's model: what separates the filters is how
they represent the posterior. Compared on the same readings:

* the UKF + MPCM IMM of `estimators.neighbour` in ``rssi`` mode (one reading a tick: the
  form it takes);
* the particle filter of `estimators.neighbour_particles`;
* the bound of `estimators.rssi_information.track_bound`, with the model known, and with
  its shift and level unknown to the particle filter's prior sds (the particle filter's
  model: the truth here has neither error, but no filter can know that).

Errors: position error |p_hat - p| and NEES over (x, y, heading) (3 degrees of freedom).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comms.angles import wrap_angle
from estimators.neighbour import ManeuverPrior, NeighbourUkf, RssiMeasurement
from estimators.neighbour_particles import (
    LEVEL_SD_DB,
    LEVEL_TAU_S,
    SHIFT_SD_RAD,
    NeighbourParticles,
)
from estimators.rssi_information import track_bound
from estimators.rssi_model import RssiModel
from ground.studies.track_bounds import filter_noise_and_prior


@dataclass(frozen=True)
class PairCase:
    dt_s: float = 1.0
    steps: int = 45
    start_offset_m: tuple[float, float] = (0.0, 40.0)  # the neighbour from the own UAV
    own_speed_mps: float = 12.0
    own_turn_rps: float = 0.01
    dither_deg: float = 15.0
    dither_period_s: float = 8.0
    readings: int = 1
    particles: int = 4000
    # the truth's model errors, as the particle filter's prior has them: a shift error
    # drawn once, a Gauss-Markov level error (False: the model exact)
    model_errors: bool = True


@dataclass(frozen=True)
class PairRun:
    errors_m: dict[str, np.ndarray]  # filter -> per-step position error
    nees: dict[str, np.ndarray]  # filter -> per-step NEES (x, y, heading)
    bound_m: np.ndarray  # per-step RMS position bound, the model known
    bound_unknown_m: np.ndarray  # with the model's shift and level unknown, as the PF has it


def _nees(x, p, truth) -> float:
    e = np.array([x[0] - truth[0], x[1] - truth[1], wrap_angle(float(x[2] - truth[2]))])
    return float(e @ np.linalg.solve(p[:3, :3], e))  # a study's figure, not onboard


def simulate(case: PairCase, prior: ManeuverPrior, model: RssiModel, seed: int,
             filters: tuple[str, ...] = ("ukf", "particles")) -> PairRun:
    rng = np.random.default_rng(seed)
    truth_rng, noise_rng, pf_rng = (np.random.default_rng(s) for s in
                                    np.random.SeedSequence(seed).spawn(3))
    del rng
    dt = case.dt_s
    n = case.steps
    p_switch = prior.switch_probability(dt)

    def draw():
        v = truth_rng.uniform(prior.speed_min_mps, prior.speed_max_mps)
        return v, v * truth_rng.normal(prior.curvature_mean_per_m,
                                       math.sqrt(prior.curvature_var))

    truth = np.zeros((n, 5))
    own = np.zeros((n, 3))
    own[0] = (0.0, 0.0, 0.0)
    v, w = draw()
    truth[0] = (*case.start_offset_m, 0.0, v, w)
    for k in range(1, n):
        x, y, phi, v, w = truth[k - 1]
        if truth_rng.random() < p_switch:
            v, w = draw()
        truth[k] = (x + v * math.cos(phi) * dt, y + v * math.sin(phi) * dt,
                    wrap_angle(phi + w * dt), v, w)
        ox, oy, oh = own[k - 1]
        own[k] = (ox + case.own_speed_mps * math.cos(oh) * dt,
                  oy + case.own_speed_mps * math.sin(oh) * dt, oh + case.own_turn_rps * dt)
    los = np.arctan2(truth[:, 1] - own[:, 1], truth[:, 0] - own[:, 0])
    t = np.arange(n) * dt
    antenna = los + math.radians(case.dither_deg) * np.sin(2 * math.pi * t / case.dither_period_s)
    true_model, level = model, np.zeros(n)
    if case.model_errors:
        true_model = model.learned(model.gain_max_dbi, model.gain_min_dbi,
                                   model.shift_rad + SHIFT_SD_RAD * truth_rng.standard_normal(),
                                   model.sigma_db)
        keep = math.exp(-dt / LEVEL_TAU_S)
        level[0] = LEVEL_SD_DB * truth_rng.standard_normal()
        for k in range(1, n):
            level[k] = keep * level[k - 1] + LEVEL_SD_DB * math.sqrt(1 - keep**2) \
                * truth_rng.standard_normal()
    truth_z = true_model.predict(own[:, :2], antenna, truth[:, :2]) + level
    z = truth_z[:, None] + model.sigma_db * noise_rng.standard_normal((n, case.readings))

    # the filters' prior: the launch plan, one step before the first tick (as onboard)
    x0 = (truth[0, 0] - prior.speed_mean * dt, truth[0, 1], 0.0)
    errors, nees = {}, {}
    if "ukf" in filters:
        ukf = NeighbourUkf(x0, prior, dt, "rssi", 1.0, model)
        est = [ukf.step(None, RssiMeasurement(float(z[k, 0]), tuple(own[k, :2]),
                                              float(antenna[k]))) for k in range(n)]
        errors["ukf"] = np.array([math.hypot(e.x[0] - truth[k, 0], e.x[1] - truth[k, 1])
                                  for k, e in enumerate(est)])
        nees["ukf"] = np.array([_nees(e.x, e.P, truth[k]) for k, e in enumerate(est)])
    if "particles" in filters:
        pf = NeighbourParticles(x0, prior, dt, model, pf_rng, case.particles)
        errs, ns = [], []
        for k in range(n):
            pf.predict()
            pf.update([RssiMeasurement(float(z[k, j]), tuple(own[k, :2]), float(antenna[k]))
                       for j in range(case.readings)])  # resamples after
            e = pf.estimate()
            errs.append(math.hypot(e.x[0] - truth[k, 0], e.x[1] - truth[k, 1]))
            ns.append(_nees(e.x, e.P, truth[k]))
        errors["particles"], nees["particles"] = np.array(errs), np.array(ns)
    # the bound's prior is the filters' after their first step's prediction
    args = (truth, own[:, :2], antenna, np.full(n, case.readings), model, dt,
            *filter_noise_and_prior(prior, dt))
    known = track_bound(*args)
    unknown = track_bound(*args, shift_sd_rad=SHIFT_SD_RAD, level_sd_db=LEVEL_SD_DB,
                          level_tau_s=LEVEL_TAU_S)
    return PairRun(errors, nees, known.position_rms_m, unknown.position_rms_m)
