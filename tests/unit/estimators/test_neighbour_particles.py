"""The RSSI-only neighbour filter (docs/models.md 5.4): consistent where the readings are the
only measurement, within reach of the Cramer-Rao bound of its model, deterministic, and the
companion's filter in the rssi mode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comms.scenario import load_scenario
from estimators.neighbour import ManeuverPrior, NeighbourUkf, RssiMeasurement
from estimators.neighbour_particles import NeighbourParticles, reading_log_likelihood
from estimators.onboard import NeighbourInputs, OnboardEstimators, OwnInputs
from estimators.rssi_model import RssiModel
from ground.studies.rssi_pair import PairCase, simulate


@pytest.fixture(scope="module")
def setting():
    scn = load_scenario("acda_pair")
    return ManeuverPrior.from_mobility(scn.vehicle(2).mobility), RssiModel.datasheet(scn)


@pytest.mark.parametrize("offset", [(0.0, 40.0), (300.0, 200.0)], ids=["close", "far"])
def test_consistent_and_near_the_bound_on_the_model_it_assumes(setting, offset):
    """10 seeded pairs of 45 s at dt 1 s, two readings a tick (the dither sweeps the
    bearing), the readings drawn with the model errors the filter assumes: the mean NEES
    (x, y, heading) within [0.5, 1.5] x 3 (measured 1.76 and 1.66), and the RMS position
    error within 1.5 x the Cramer-Rao bound of the same model (its shift and level
    unknown to the filter's prior sds; measured 1.02 and 0.93: the Student t likelihood
    takes a little less from Gaussian readings than a Gaussian one, which measured 0.98
    and 0.92). The UKF on the same
    readings: benchmarks/bench_rssi_bound.py."""
    prior, model = setting
    case = PairCase(start_offset_m=offset, readings=2)
    runs = [simulate(case, prior, model, seed, filters=("particles",)) for seed in range(10)]
    nees = np.mean([r.nees["particles"].mean() for r in runs])
    rms = math.sqrt(np.mean([np.mean(r.errors_m["particles"] ** 2) for r in runs]))
    bound = math.sqrt(np.mean([np.mean(r.bound_unknown_m**2) for r in runs]))
    assert 0.5 * 3 <= nees <= 1.5 * 3, nees
    assert rms <= 1.5 * bound, (rms, bound)


def test_deterministic_and_a_new_model_keeps_what_the_particles_believe(setting):
    prior, model = setting

    def run(seed):
        pf = NeighbourParticles((0.0, 40.0, 0.0), prior, 1.0, model,
                                np.random.default_rng(seed), particles=500)
        out = [pf.step(None, [RssiMeasurement(-60.0 - k, (0.0, 0.0), 1.5)], prior).x
               for k in range(5)]
        return pf, np.array(out)

    pf, a = run(3)
    assert run(3)[1].tobytes() == a.tobytes()
    reading = RssiMeasurement(-61.0, (10.0, 0.0), 1.2)
    before = pf.predict_rssi(reading)
    pf.rssi_model = model.learned(11.0, -12.0, math.radians(15.0), 3.5)
    assert pf.predict_rssi(reading) == pytest.approx(before, abs=1e-9)


def test_a_burst_of_model_error_does_not_collapse_the_cloud(setting):
    """Two readings 30 dB below what every particle predicts (a null, a level that jumped):
    under the Student t likelihood the cloud keeps an effective size of hundreds and most
    of its spread; under a Gaussian the particle fitting least badly takes nearly all the
    weight, the collapse that put gps_denied_pair's close case at dt 1 s at a mean NEES / 3
    of 198 (measured here: effective sizes 581 and 1.0 of 2000; after the update and the
    resampling the t's cloud has 1.1-1.2 x its position sds, the jitter included)."""
    prior, model = setting
    pf = NeighbourParticles((0.0, 40.0, 0.0), prior, 1.0, model, np.random.default_rng(5),
                            particles=2000, position_sigma0_m=8.0)
    pf.predict(prior)
    spread = np.sqrt(np.diag(pf.estimate().P))[:2]
    probe = RssiMeasurement(0.0, (0.0, 0.0), 1.5)
    burst = RssiMeasurement(float(np.min(pf.predict_rssi(probe))) - 30.0, (0.0, 0.0), 1.5)
    residual = burst.rssi_dbm - pf.predict_rssi(burst)
    for log_l, low, high in ((reading_log_likelihood(residual, model.sigma_db), 300, 2000),
                             (-0.5 * (residual / model.sigma_db) ** 2, 1, 5)):
        w = np.exp(2 * (log_l - log_l.max()))
        assert low <= np.sum(w) ** 2 / np.sum(w * w) <= high
    pf.update([burst, burst])
    after = np.sqrt(np.diag(pf.estimate().P))[:2]
    assert np.all(after > 0.6 * spread), (after, spread)


def test_the_companion_runs_it_in_the_rssi_mode_batched_or_not():
    scn = load_scenario("acda_pair", ('onboard.estimator="rssi"', "run.dt_s=1.0"))
    batched, reference = (OnboardEstimators(scn, 1) for _ in range(2))
    assert isinstance(batched.tracks[2].filter, NeighbourParticles)
    fusion = OnboardEstimators(load_scenario("acda_pair"), 1)
    assert isinstance(fusion.tracks[2].filter.ukf, NeighbourUkf)  # fusion: the UKF first

    for k in range(6):
        t = float(k)
        own = OwnInputs(t, (12.0 * k, 0.0), 0.0, 12.0, 0.0, {2: 0.3})
        heard = NeighbourInputs(rssi_dbm=-70.0 - k, remote_rssi_dbm=-71.0 - k)
        for est in (batched, reference):
            est.own_step(own)
        a = batched.neighbours_step(t, {2: heard})[2]
        b = reference.neighbour_step(2, t, None, None, heard.rssi_dbm, None,
                                     heard.remote_rssi_dbm)
        if a is None:
            assert b is None
            continue
        assert a.x.tobytes() == b.x.tobytes() and a.P.tobytes() == b.P.tobytes()
        assert a.used_rssi and not a.used_gps


def test_the_neighbours_shared_antenna_sets_its_gain(setting):
    """With the neighbour's antenna heading the particle's prediction takes the neighbour's
    pattern at its pointing error (its own look-back direction los + pi), not its peak."""
    prior, model = setting
    pf = NeighbourParticles((100.0, 0.0, 0.0), prior, 1.0, model, np.random.default_rng(0),
                            particles=3)
    pf.states[:, :] = 0.0
    pf.states[:, 0] = 100.0  # every particle 100 m east, no model errors
    peak = pf.predict_rssi(RssiMeasurement(-60.0, (0.0, 0.0), 0.0))
    facing = pf.predict_rssi(RssiMeasurement(-60.0, (0.0, 0.0), 0.0, 0.0, math.pi))
    assert facing == pytest.approx(peak)  # looking straight back at us: its peak
    off = pf.predict_rssi(RssiMeasurement(-60.0, (0.0, 0.0), 0.0, 0.0,
                                          math.pi + math.radians(40.0)))
    loss = model.peer_gain_dbi - float(model.pattern.gain_dbi(
        np.array([math.radians(40.0)]), model.peer_gain_dbi, model.gain_min_dbi)[0])
    assert peak - off == pytest.approx(np.full(3, loss))
    assert loss > 5.0


def test_a_companion_shares_its_antenna_headings_and_in_fusion_its_learned_shifts():
    """The rssi and fusion filters of the neighbour and its RSSI learner (mpcm_pi) model our
    gain with our antennas' headings and the shifts we learned (the rssi mode's filter
    leaves the shift out); with neither (gps and gps_align) nothing is sent."""
    from comms.codec import decode
    from controllers.companion import Companion, Tick
    from controllers.companion_wire import OwnTelemetry, RadioTick

    def shared(estimator: str, learned: bool = False,
               antennas: str = "mpcm_pi") -> dict[str, float]:
        scn = load_scenario("acda_pair", (f'onboard.estimator="{estimator}"',
                                          f'onboard.antenna_controller="{antennas}"'))
        c = Companion(scn, 1, batched=True)
        if learned:  # as the antenna controller hands it over once its fit has converged
            app = c.app("estimator")
            app._models[2] = RssiModel.datasheet(scn).learned(11.0, -12.0, 0.3, 3.3)
        out = c.step(Tick(0, 0.0, OwnTelemetry(heading_rad=0.5, plate_yaw={2: 0.25}),
                          RadioTick()))
        return {m.name: m.value for f in out.radio for m in decode(f)
                if m.get_type() == "NAMED_VALUE_FLOAT"}

    got = shared("rssi")
    assert list(got) == ["ant2"] and got["ant2"] == pytest.approx(0.75, abs=1e-6)
    assert shared("rssi", learned=True) == shared("fusion", learned=True)
    assert shared("fusion") == got
    fused = shared("fusion", learned=True)
    assert list(fused) == ["ant2", "shf2"] and fused["shf2"] == pytest.approx(0.3, abs=1e-6)
    assert shared("gps", learned=True) == fused  # for the neighbour's learner
    assert shared("gps", learned=True, antennas="gps_align") == {}
    assert shared("rssi", antennas="gps_align") == got
