"""The fusion mode's neighbour filter (docs/models.md 5.5): the UKF while fixes arrive, the
particles through a gap, back at the first fix; the level its readings showed before a gap;
the same on the companion's batched path as on its reference path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comms.scenario import load_scenario
from estimators.neighbour import ManeuverPrior, NeighbourUkf, RssiMeasurement
from estimators.neighbour_fusion import (
    LATE_FIX_S,
    TRUSTED_LOSS_DB,
    LevelTracker,
    NeighbourFusion,
)
from estimators.neighbour_particles import COLUMNS, _draw_mixture, prediction, prediction_one
from estimators.onboard import NeighbourInputs, OnboardEstimators, OwnInputs
from estimators.rssi_model import RssiModel

DT = 0.1


@pytest.fixture(scope="module")
def setting():
    scn = load_scenario("acda_pair")
    return ManeuverPrior.from_mobility(scn.vehicle(2).mobility), RssiModel.datasheet(scn)


def _fusion(setting, seed=0):
    prior, model = setting
    ukf = NeighbourUkf((300.0, 100.0, 1.57), prior, DT, "fusion", 1.0, model)
    return NeighbourFusion(ukf, np.random.default_rng(seed), particles=500)


def _reading(model, k, bias_db=0.0, noise=None):
    """The reading of a neighbour flying north at 12 m/s from (300, 100), taken at the
    origin with the antenna on the line of sight."""
    peer = np.array([300.0, 100.0 + 12.0 * DT * k])
    heading = math.atan2(peer[1], peer[0])
    z = float(model.predict((0.0, 0.0), np.array([heading]), peer[None])[0]) + bias_db
    return RssiMeasurement(z + (0.0 if noise is None else noise), (0.0, 0.0), heading), peer


def test_hands_over_after_a_second_without_fixes_and_back_at_the_first(setting):
    f = _fusion(setting)
    model = setting[1]
    for k in range(1, 30):
        r, peer = _reading(model, k)
        gps = tuple(peer) if k < 10 or k == 12 or k >= 25 else None
        f.step(gps, [r, r])
        # a fix missing at 10 and 11 is a dropped frame: the UKF goes on; then from 13 on,
        # 10 steps (1 s) without one hand over at 22; the fix at 25 hands back
        assert (f.particles is not None) == (22 <= k < 25), k
        if k == 24:
            before = f.particles.x.copy(), f.particles.P.copy()
        if k == 25:
            assert f.ukf.mode == "fusion"
    # the UKF took over the particles' moments, then fused the fix at 25 and went on
    assert np.all(np.isfinite(f.x)) and np.linalg.eigvalsh(f.P).min() > 0.0
    assert not np.allclose(f.x, before[0])
    # counted for the companion's log: one handover, the particles stepped at 22, 23, 24
    assert (f.handovers, f.particle_steps) == (1, 3)


def test_a_late_fix_is_no_denial_the_ukf_predicts_and_never_hands_over(setting):
    """Fixes that come, but late (a companion behind the realtime clock): 30 steps on them
    and no handover; each step is the UKF's prediction alone (no fix, no reading), so the
    covariance grows every step and the level tracker only predicts. A fix in time then
    takes the UKF on; the same 30 steps with no fix at all hand over after 10, and late
    fixes 10 steps apart with nothing between never do."""
    model = setting[1]
    late, none = _fusion(setting), _fusion(setting)
    for k in range(1, 10):
        r, peer = _reading(model, k)
        for f in (late, none):
            f.step(tuple(peer), [r, r])
    level = late.level.mean, late.level.var
    traces = [np.trace(late.P)]
    for k in range(10, 40):
        r, _ = _reading(model, k, bias_db=5.0)  # a reading the UKF would be pulled by
        late.step(None, [r, r], late=True)
        none.step(None, [r, r])
        traces.append(np.trace(late.P))
    assert late.particles is None and late.handovers == 0 and late.late_fix_steps == 30
    assert all(b > a for a, b in zip(traces, traces[1:], strict=False)), traces
    assert late.level.mean == pytest.approx(level[0] * late.level.keep ** 30, rel=1e-12)
    assert late.level.var > level[1]
    assert none.handovers == 1 and none.particle_steps == 21  # from step 19 on
    # late relays with steps of nothing between (a pod catching up): each late one starts
    # the count again, so 9 empty steps between them never hand over
    gaps = _fusion(setting)
    for k in range(1, 10):
        r, peer = _reading(model, k)
        gaps.step(tuple(peer), [r, r])
    for k in range(10, 60):
        r, _ = _reading(model, k)
        gaps.step(None, [r, r], late=k % 10 == 0)
    assert gaps.handovers == 0 and gaps.late_fix_steps == 5
    r, peer = _reading(model, 40)
    late.step(tuple(peer), [r, r])
    assert late.particles is None and np.trace(late.P) < traces[-1]


def test_a_fix_older_than_its_step_is_late_up_to_the_limit():
    """The onboard estimator's test for a late fix: taken before t - dt by half a tick or
    more and by at most LATE_FIX_S; a fix in time, a future one, one older than the limit
    or none are not."""
    est = OnboardEstimators(load_scenario("acda_pair"), 1)
    t = 10.0
    assert est._late(t, t - 2 * DT) and est._late(t, t - DT - LATE_FIX_S)
    assert not est._late(t, t - DT) and not est._late(t, t) and not est._late(t, None)
    assert not est._late(t, t - DT - LATE_FIX_S - DT)


def test_the_level_tracker_is_the_scalar_kalman_filter_of_its_model():
    """A constant offset of 4 dB under 1 dB noise: the mean converges to it, and the
    variance to the steady state of p = (a^2 p + q) s^2 / (a^2 p + q + s^2)."""
    t = LevelTracker(DT, sd_db=3.0, tau_s=5.0)
    rng = np.random.default_rng(1)
    errors = []
    for k in range(3000):
        t.predict()
        t.update(4.0 + rng.standard_normal(), 1.0)
        if k > 500:
            errors.append(t.mean - 4.0)
    a2, q = t.keep**2, t.q
    # the fixed point of the scalar Riccati recursion (noise variance 1), in closed form:
    # the predicted variance solves p^2 + (1 - a^2 - q) p - q = 0
    pred = 0.5 * (-(1.0 - a2 - q) + math.sqrt((1.0 - a2 - q) ** 2 + 4.0 * q))
    steady = pred / (pred + 1.0)
    assert t.var == pytest.approx(steady, rel=1e-9)
    # the process is a GM of 3 dB, the truth a constant: the error's spread is the
    # noise's share of the gain alone, at most the filter's variance (seeded, 20 %)
    assert abs(np.mean(errors)) < 0.1
    assert np.var(errors) <= 1.2 * steady


def test_the_ukf_takes_the_reading_without_the_tracked_level(setting):
    """A model 6 dB off: the tracker finds the level from the readings at the fixed
    estimate, and the reading the UKF gets has it taken out."""
    f = _fusion(setting)
    model = setting[1]
    rng = np.random.default_rng(2)
    for k in range(1, 200):
        r, peer = _reading(model, k, bias_db=6.0, noise=float(rng.standard_normal()))
        f.step(tuple(peer), [r, r])
    assert f.level.mean == pytest.approx(6.0, abs=0.5)
    r, peer = _reading(model, 200, bias_db=6.0)
    ukf, taken = f.route(tuple(peer), r)
    assert ukf is f.ukf
    assert taken.rssi_dbm == pytest.approx(r.rssi_dbm - f.level.mean)
    assert f.ukf.rssi_sigma_db == pytest.approx(math.hypot(model.sigma_db,
                                                                 math.sqrt(f.level.var)))


def test_handover_particles_are_drawn_from_the_bank():
    """The mixture's draws have its mean and covariance (20000 draws, seeded; 3 % of each
    sd for the mean, 5 % for the variances)."""
    rng = np.random.default_rng(3)
    means = np.array([[0.0, 0.0, 0.1, 12.0, 0.0], [4.0, -2.0, 0.3, 13.0, 0.05]])
    covs = np.stack([np.diag([1.0, 2.0, 0.01, 0.5, 1e-4]), np.diag([3.0, 1.0, 0.02, 0.2, 1e-4])])
    w = np.array([0.7, 0.3])
    draws = _draw_mixture(means, covs, w, 20000, rng)
    mean = w @ means
    cov = sum(wi * (c + np.outer(m - mean, m - mean))
              for wi, m, c in zip(w, means, covs, strict=True))
    sd = np.sqrt(np.diag(cov))
    assert np.all(np.abs(draws.mean(0) - mean) < 0.03 * sd)
    assert np.allclose(draws.var(0), np.diag(cov), rtol=0.05)


def test_the_companion_steps_it_the_same_batched_or_not():
    """Through a GPS gap at dt 0.1 (handover and back), the batched companion path equals
    the reference one (the compiled UKF equals numpy's to rounding, 1e-9: the replay test's
    tolerance; the particles start from those moments with the same draws), and the
    estimate carries on across both handovers."""
    scn = load_scenario("acda_pair")
    batched, reference = (OnboardEstimators(scn, 1) for _ in range(2))
    handed = []
    for k in range(60):
        t = k * DT
        own = OwnInputs(t, (12.0 * t, 0.0), 0.0, 12.0, 0.0, {2: 0.3})
        fix_t = t - DT
        gps = None if 1.5 <= t < 4.0 else (300.0, 100.0 + 12.0 * fix_t)
        heard = NeighbourInputs(gps_xy=gps, gps_time_s=None if gps is None else fix_t,
                                rssi_dbm=-70.0, remote_rssi_dbm=-71.0)
        for est in (batched, reference):
            est.own_step(own)
        a = batched.neighbours_step(t, {2: heard})[2]
        b = reference.neighbour_step(2, t, heard.gps_xy, heard.gps_time_s, heard.rssi_dbm,
                                     None, heard.remote_rssi_dbm)
        handed.append(batched.tracks[2].filter.particles is not None)
        if a is None:
            assert b is None
            continue
        assert np.allclose(a.x, b.x, rtol=0.0, atol=1e-6), (k, a.x - b.x)
        assert np.allclose(a.P, b.P, rtol=1e-6, atol=1e-9), k
    assert any(handed) and not handed[-1]


def test_the_ukf_takes_main_lobe_readings_only_and_without_the_peers_pointing_loss(setting):
    """Past the main lobe (both sides more than 6 dB below their peaks at the estimate) the
    UKF takes no reading; inside it, the reading with the neighbour's gain below its peak
    (from its shared antenna heading) added back, and the noise widened by the depth term."""
    f = _fusion(setting)
    model = setting[1]
    r, peer = _reading(model, 0)
    f.ukf.x[:2] = peer
    assert f._ukf_reading(r).rssi_dbm == pytest.approx(r.rssi_dbm)  # on boresight: as is
    assert f.ukf.rssi_sigma_db == pytest.approx(
        math.hypot(model.sigma_db, math.sqrt(f.level.var)))
    los_back = math.atan2(-peer[1], -peer[0])  # the neighbour's look back at us
    off = math.radians(25.0)
    shared = RssiMeasurement(r.rssi_dbm, r.own_xy, r.own_antenna_rad, 0.0, los_back + off)
    loss = model.peer_gain_dbi - float(model.pattern.gain_dbi(
        np.array([off]), model.peer_gain_dbi, model.gain_min_dbi)[0])
    assert 1.0 < loss < TRUSTED_LOSS_DB
    taken = f._ukf_reading(shared)
    assert taken.rssi_dbm == pytest.approx(r.rssi_dbm + loss)
    assert f.ukf.rssi_sigma_db > math.hypot(model.sigma_db, math.sqrt(f.level.var))
    away = RssiMeasurement(r.rssi_dbm, r.own_xy, r.own_antenna_rad + math.radians(70.0))
    assert f._ukf_reading(away) is None


def test_the_neighbours_shared_heading_is_carried_to_the_readings_time():
    """Sent a tick before the reading, the heading is carried on at the rate of the last two
    (across the +-pi seam too); the same sample heard twice is one sample; two samples more
    than two ticks apart give no rate."""
    scn = load_scenario("acda_pair", ("run.dt_s=1.0",))
    est = OnboardEstimators(scn, 1)
    tr = est.tracks[2]
    at = est._peer_antenna_at
    assert at(tr, 1.0, None) is None
    assert at(tr, 1.0, (0.1, 0.9)) == pytest.approx(0.1)  # one sample: as it is
    assert at(tr, 2.0, (0.3, 1.9)) == pytest.approx(0.32)  # 0.2 rad a second, 0.1 s on
    assert at(tr, 2.05, (0.3, 1.9)) == pytest.approx(0.33)  # heard again: not a new rate
    tr.peer_antenna = ((math.pi - 0.1, 0.0),)
    assert at(tr, 2.0, (-math.pi + 0.1, 1.0)) == pytest.approx(-math.pi + 0.3)
    assert at(tr, 5.0, (0.0, 4.0)) == pytest.approx(0.0)  # 3 s after the last: as it is


def test_the_readings_take_the_heading_of_their_tick_once_it_has_come():
    """Readings are fused a tick after they were taken, when the neighbour's heading of
    their tick (sent then, heard a tick later) has come: both readings take it, exactly,
    in place of the one carried on; a heading of another tick (its frame lost) leaves the
    carried one. In the rssi mode at dt 1 s, 50 seeds of gps_denied_pair: 20.7 -> 19.4 m,
    1.75 -> 1.43 x the model bound (`benchmarks/bench_gps_denied.py`)."""
    scn = load_scenario("gps_denied_pair", ("run.dt_s=1.0", 'onboard.estimator="rssi"'))
    for arrives, expected in (((0.7, 2.0), 0.7), ((0.7, 1.0), 0.6)):
        est = OnboardEstimators(scn, 1)
        tr = est.tracks[2]
        est.own_step(OwnInputs(1.0, (0.0, 0.0), 0.0, 12.0, 0.0, {2: 0.3}))
        est.neighbour_step(2, 1.0, None, None, -60.0, None, -61.0, {"ant1": (0.4, 0.0)})
        est.own_step(OwnInputs(2.0, (12.0, 0.0), 0.0, 12.0, 0.0, {2: 0.3}))
        est.neighbour_step(2, 2.0, None, None, -62.0, None, -63.0, {"ant1": (0.5, 1.0)})
        # the latest heading (1 s) carried on at 0.1 rad a second to the readings' 2 s
        assert tr.pending_rssi.peer_antenna_rad == pytest.approx(0.6)
        seen = []
        step = tr.filter.step
        tr.filter.step = lambda gps, readings, prior=None, step=step, seen=seen: (
            seen.append([r.peer_antenna_rad for r in readings]) or step(gps, readings, prior))
        est.own_step(OwnInputs(3.0, (24.0, 0.0), 0.0, 12.0, 0.0, {2: 0.3}))
        est.neighbour_step(2, 3.0, None, None, -64.0, None, -65.0, {"ant1": arrives})
        assert seen == [[pytest.approx(expected, abs=1e-12)] * 2], arrives


def test_the_scalar_prediction_is_the_particles_prediction(setting):
    """`prediction_one` (the UKF's few calls a step) against `prediction` on rows without
    model errors, with and without the neighbour's shared antenna and shift."""
    model = setting[1]
    rng = np.random.default_rng(4)
    states = np.zeros((50, COLUMNS))
    states[:, :2] = rng.uniform(-300.0, 300.0, (50, 2))
    for peer in (None, 0.4):
        r = RssiMeasurement(-60.0, (10.0, -5.0), 0.7, 3.0, peer, None if peer is None else 0.2)
        many = prediction(model, states, r)
        for i in range(len(states)):
            one = prediction_one(model, states[i, :2], r)
            assert one == pytest.approx([float(v[i]) for v in many], abs=1e-9)
