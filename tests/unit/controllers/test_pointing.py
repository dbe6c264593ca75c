"""RSSI-model learning and the MPCM policy-iteration pointing controller."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comms.angles import wrap_angle
from comms.radio import Pattern
from controllers.pointing import NeighbourBelief, OwnPath, PointingController, _fly
from controllers.rssi_learning import RssiLearner, Sample
from estimators.neighbour import ManeuverPrior
from estimators.rssi_model import RssiModel

DATASHEET = RssiModel(Pattern(8, 0.1), 20.0, 5.8e9, 13.0, -10.0, 0.0, 13.0, 1.0)
# the environment costs both ends the same peak gain (a link sees only the sum: rssi_learning)
TRUE = DATASHEET.learned(11.5, -12.0, math.radians(12.0), 1.0, peer_gain_dbi=11.5)
RATE = math.radians(90.0)
STILL = ManeuverPrior(0.0, 0.0, 0.0, 0.0, math.inf)
ST = ManeuverPrior(10.0, 15.0, 0.0, 1e-4, 20.0)


def test_policy_converges_to_line_of_sight_plus_shift_within_the_rate_limit():
    ctl = PointingController(0.1, RATE)
    own = OwnPath((0.0, 0.0), 0.0, 0.0, 0.0)
    nb = NeighbourBelief((300.0, 100.0, 0.0, 0.0, 0.0), STILL)
    optimum = math.atan2(100.0, 300.0) + TRUE.shift_rad
    theta = optimum - math.radians(60.0)
    for _ in range(12):
        new = ctl.step(theta, own, nb, TRUE)
        assert abs(wrap_angle(new - theta)) <= RATE * 0.1 + 1e-12  # never faster than the plate
        theta = new
    assert abs(wrap_angle(theta - optimum)) < math.radians(0.5)


def test_policy_tracks_a_known_moving_neighbour_from_a_turning_uav():
    ctl = PointingController(0.1, RATE)
    errors = []
    ox, oy, ophi = 0.0, 0.0, 0.0
    nx, ny, nphi = 200.0, 50.0, 1.0
    theta = 0.0
    for k in range(100):
        own = OwnPath((ox, oy), ophi, 12.0, 0.05)
        # a known path: the neighbour never switches (an infinite mean hold)
        nb = NeighbourBelief((nx, ny, nphi, 13.0, -0.04), ManeuverPrior(13.0, 13.0, 0.0, 0.0,
                                                                        math.inf), lag_steps=0)
        theta = ctl.step(theta, own, nb, TRUE)
        # both move one step: compare the antenna with the optimum at the new positions
        (ox, oy), = _fly(ox, oy, ophi, 12.0, 0.05, 1, 0.1)[0:1]
        ophi += 0.005
        (nx, ny), = _fly(nx, ny, nphi, 13.0, -0.04, 1, 0.1)[0:1]
        nphi -= 0.004
        if k >= 20:
            errors.append(abs(wrap_angle(theta - (math.atan2(ny - oy, nx - ox)
                                                  + TRUE.shift_rad))))
    assert max(errors) < math.radians(1.0)


def test_the_mpcm_value_of_a_policy_matches_monte_carlo():
    """V of a fixed policy: MPCM (6 points) against 20,000 sampled neighbour futures.

    The Monte Carlo futures follow the real switching process (a switch can
    happen at any step, mean hold 20 s); the controller's model puts a switch
    at the start of the window with the same probability. Over 1 s that
    approximation is far below the Monte Carlo error (about 0.01 dB).
    """
    ctl = PointingController(0.1, RATE)
    own = OwnPath((0.0, 0.0), 0.3, 12.0, 0.02)
    state = (150.0, 60.0, 2.0, 12.5, 0.03)
    # a prior with a short hold makes the switch branch matter: 40 % switch within 1 s
    prior = ManeuverPrior(10.0, 15.0, 0.0, 0.02**2, 2.0)
    nb = NeighbourBelief(state, prior, lag_steps=1)
    policy = np.full((1, 10), math.radians(20.0))
    v_mpcm = ctl.evaluate(policy, 0.4, own, TRUE, ctl.scenarios(own, nb))[0]
    rng = np.random.default_rng(9)
    m = 20_000
    p = prior.switch_probability(0.1)
    x = np.full(m, state[0])
    y = np.full(m, state[1])
    phi = np.full(m, state[2])
    v = np.full(m, state[3])
    w = np.full(m, state[4])
    theta = 0.4
    own_xy = _fly(*own.xy, own.heading_rad, own.speed_mps, own.turn_rate_rps, 10, 0.1)
    total = np.zeros(m)
    for step in range(11):  # one lag step, then the 10 look-ahead steps
        switch = rng.random(m) < p
        v = np.where(switch, rng.uniform(10.0, 15.0, m), v)
        w = np.where(switch, v * rng.normal(0.0, 0.02, m), w)
        x, y, phi = x + v * np.cos(phi) * 0.1, y + v * np.sin(phi) * 0.1, phi + w * 0.1
        if step == 0:
            continue
        j = step - 1
        theta += (policy[0, j] + own.turn_rate_rps) * 0.1
        z = TRUE.predict(own_xy[j], theta, np.stack([x, y], axis=1))
        total += 0.9**j * z
    mc, se = total.mean(), total.std(ddof=1) / math.sqrt(m)
    assert abs(v_mpcm - mc) < 3 * se + 0.02, (v_mpcm, mc, se)


def test_learning_recovers_the_true_parameters_from_dithered_samples():
    """Synthetic RSSI (1 dB noise) from the true environment, the antenna dithered by the
    learner's +-15 deg about the optimum it believes in, as the controller points it.

    Tolerances: shift 1 deg and G_max 0.5 dB (the learner's own convergence
    targets are 1.5 deg and 0.5 dB at one standard deviation; 150 samples
    with 1 dB noise give about 0.3 deg and 0.15 dB here); G_min 3 dB: within
    +-25 deg of the optimum the pattern is near its peak and G_min is weakly
    observable (the learner reports its standard deviation).
    """
    learner = RssiLearner(DATASHEET, 0.1)
    rng = np.random.default_rng(2)
    own, peer = np.array([0.0, 0.0]), np.array([250.0, 80.0])
    quiet = []  # the dither's offset at the ticks the learner had converged
    for k in range(300):
        t = k * 0.1
        peer_k = peer + np.array([0.0, 12.0 * t])
        los = math.atan2(peer_k[1], peer_k[0])
        antenna = los + learner.model.shift_rad + learner.dither_rad(t)
        z = float(TRUE.predict(own, antenna, peer_k[None])[0]) + rng.normal(0.0, 1.0)
        learner.add(Sample(z, tuple(own), antenna, tuple(peer_k)), t)
        if learner.converged:
            quiet.append(learner.dither_rad(t + 0.05))
    d = learner.diagnostics
    # converged for most of the run (the sd then creeps back to its target as the window
    # fills with undithered samples, and the dither returns: rssi_learning)
    assert len(quiet) > 100 and not any(quiet)
    m = learner.model
    assert math.degrees(abs(m.shift_rad - TRUE.shift_rad)) < 1.0
    assert abs(m.gain_max_dbi - 11.5) < 0.5
    assert abs(m.gain_min_dbi + 12.0) < 3.0
    assert d.residual_rms_db == pytest.approx(1.0, abs=0.2)


def test_learning_without_excitation_does_not_claim_convergence():
    learner = RssiLearner(DATASHEET, 0.1, dither_amplitude_rad=0.0)
    rng = np.random.default_rng(3)
    own, peer = (0.0, 0.0), (300.0, 0.0)
    for _ in range(200):  # the antenna never moves: shift and gains are not separable
        z = float(TRUE.predict(own, 0.0, np.array([peer]))[0]) + rng.normal(0.0, 1.0)
        learner.add(Sample(z, own, 0.0, peer), 0.0)
    assert learner.diagnostics is not None and not learner.converged


def test_from_far_off_the_policy_slews_onto_the_main_lobe_not_a_sidelobe():
    """An antenna 150 deg off its optimum, the neighbour still: the policy must cross the
    pattern's nulls (every single-step change of a hold policy loses on the way, so
    coordinate-wise improvement alone stays on a sidelobe: measured, the plate turned
    20 deg the wrong way and stopped) and reach the optimum at the rate limit."""
    for start_deg in (150.0, -150.0, 100.0):
        ctl = PointingController(0.1, RATE)
        own = OwnPath((0.0, 0.0), 0.0, 0.0, 0.0)
        nb = NeighbourBelief((300.0, 100.0, 0.0, 0.0, 0.0), STILL)
        optimum = math.atan2(100.0, 300.0) + TRUE.shift_rad
        theta = optimum + math.radians(start_deg)
        steps = math.ceil(math.radians(abs(start_deg)) / (RATE * 0.1))
        for _ in range(steps + 2):
            theta = ctl.step(theta, own, nb, TRUE)
        assert abs(wrap_angle(theta - optimum)) < math.radians(0.5), start_deg


def test_the_learned_pattern_keeps_its_peak_on_samples_that_would_invert_it():
    """Samples taken far off the optimum (80-100 deg), stronger than the datasheet's floor:
    with box bounds on G_max and G_min alone the fit put G_min above G_max (an inverted
    pattern, whose 'optimum' points away: measured at 1 s steps). Fitted as the depth
    G_max - G_min >= 1 dB, the peak stays a peak."""
    learner = RssiLearner(DATASHEET, 0.1, dither_amplitude_rad=0.0)
    rng = np.random.default_rng(4)
    own, peer = (0.0, 0.0), (300.0, 0.0)
    base = float(DATASHEET.free_space_db(300.0)) + DATASHEET.peer_gain_dbi
    for k in range(200):
        antenna = math.radians(rng.uniform(80.0, 100.0))
        z = base + 11.0 + rng.normal(0.0, 1.0)  # as if the far-off gain were 11 dBi
        learner.add(Sample(z, own, antenna, peer), k * 0.1)
    m = learner.model
    assert learner.fits > 0
    assert m.gain_min_dbi <= m.gain_max_dbi - 1.0 + 1e-9
    assert float(m.gain_dbi(np.array([0.0]))[0]) > float(m.gain_dbi(np.array([math.pi / 2]))[0])


def test_the_window_holds_enough_samples_at_coarse_steps():
    """15 s at dt 0.1 is 150 samples; at 0.5 and 1 s the window lengthens to keep 150 (the
    shift's sd goes as 1 / sqrt(n)), and a longer span still holds its seconds."""
    assert RssiLearner(DATASHEET, 0.1).samples.maxlen == 150
    assert RssiLearner(DATASHEET, 0.5).samples.maxlen == 150
    assert RssiLearner(DATASHEET, 1.0).samples.maxlen == 150
    assert RssiLearner(DATASHEET, 0.05).samples.maxlen == 300


def test_the_closed_form_path_is_the_stepped_unicycle():
    """`_fly` sums the Euler steps in closed form; it must be `unicycle_step` iterated."""
    from comms.geometry import unicycle_step

    rng = np.random.default_rng(5)
    x0, y0 = rng.normal(0, 100, 4), rng.normal(0, 100, 4)
    phi0, v, w = rng.uniform(-3, 3, 4), rng.uniform(0, 15, 4), rng.normal(0, 0.3, 4)
    path = _fly(x0, y0, phi0, v, w, 40, 0.25)
    x, y, phi = x0, y0, phi0
    for k in range(40):
        x, y, phi = unicycle_step(x, y, phi, v, w, 0.25)
        np.testing.assert_allclose(path[:, k, 0], x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(path[:, k, 1], y, rtol=0, atol=1e-9)


def test_marginalising_reproduces_the_fit_over_every_sample():
    """With an infinite memory, window + prior must give the fit of all samples at once: the
    prior is their exact quadratic, up to each residual's linearisation at the estimate of
    the moment it left. Tolerances: 0.3 deg on the shift, half the whole fit's sd (0.6 deg
    here; the window alone misses by 2.7 deg), and its sd within 25 % (G_min, weakly
    observable at +-20 deg, is where the linearisation shows). G_max is the window's own
    (the prior leaves it out): within twice the window's sd of it. A wrong sign or factor
    in the prior's rows moves them by more."""
    steps = 900
    whole = RssiLearner(DATASHEET, 0.1, window_samples=10_000)
    rng = np.random.default_rng(8)
    own, peer = np.array([0.0, 0.0]), np.array([250.0, 80.0])
    learner = RssiLearner(DATASHEET, 0.1, memory_s=math.inf)
    for k in range(steps):
        t = k * 0.1
        peer_k = peer + np.array([30.0 * math.sin(0.05 * t), 12.0 * t])
        antenna = math.atan2(peer_k[1], peer_k[0]) + math.radians(20.0) * math.sin(0.7 * t)
        z = float(TRUE.predict(own, antenna, peer_k[None])[0]) + rng.normal(0.0, 1.0)
        s = Sample(z, tuple(own), antenna, tuple(peer_k))
        learner.add(s, t)
        whole.add(s, t)
    assert len(learner.samples) == 150 and len(whole.samples) == steps
    a, b = learner.params, whole.params
    assert math.degrees(abs(a[2] - b[2])) < 0.3, (a, b)
    assert abs(a[0] - b[0]) < 2.0 * learner.diagnostics.gain_max_sd_db, (a, b)
    assert learner.diagnostics.shift_sd_rad == pytest.approx(whole.diagnostics.shift_sd_rad,
                                                             rel=0.25)


def test_no_samples_before_every_plate_can_have_reached_its_neighbour():
    """The first seconds hold the plates' acquisition slews, the neighbour's too, which the
    own model cannot explain (measured: a 13 deg shift learned as 6 from them, then kept)."""
    learner = RssiLearner(DATASHEET, 0.1, settle_s=2.0)
    sample = Sample(-60.0, (0.0, 0.0), 0.0, (300.0, 0.0))
    learner.add(sample, 1.9)
    assert len(learner.samples) == 0
    learner.add(sample, 2.0)
    assert len(learner.samples) == 1


def test_a_second_reading_of_the_same_geometry_is_a_sample_but_not_a_tick():
    """The neighbour's reading of our transmission (the channel is reciprocal) joins the
    window beside the own one; the first fit still waits for min_samples_s of ticks, since
    a second reading of one geometry adds no excitation."""
    learner = RssiLearner(DATASHEET, 0.1, min_samples_s=2.0)
    own, peer = (0.0, 0.0), (300.0, 0.0)
    for k in range(19):
        learner.add(Sample(-60.0 - 0.1 * k, own, 0.01 * k, peer), 0.1 * k, -61.0 - 0.1 * k)
    assert len(learner.samples) == 38 and learner.fits == 0
    assert [s.rssi_dbm for s in list(learner.samples)[:2]] == [-60.0, -61.0]
    assert learner.samples[1].antenna_rad == learner.samples[0].antenna_rad
    learner.add(Sample(-62.0, own, 0.2, peer), 1.9)
    assert learner.fits == 1


def test_the_datasheet_depth_holds_a_depth_the_samples_cannot_see_and_the_shift_with_it():
    """Within +-8 deg of the optimum the pattern's depth is not observable. With the
    datasheet's depth as a prior (sd 5 dB) it stays near it and the shift is right (five
    seeds; tolerances 5 dB and 2 deg: measured 1.9 dB and 1.3 deg at most); without it
    the depth wanders (measured 2 to 34 dB against the truth's 23.5) and takes the
    shift along (8 deg off once)."""
    def learn(seed, sd):
        learner = RssiLearner(DATASHEET, 0.1, depth_sd_db=sd)
        rng = np.random.default_rng(seed)
        own, peer = np.array([0.0, 0.0]), np.array([250.0, 80.0])
        for k in range(300):
            t = k * 0.1
            peer_k = peer + np.array([0.0, 12.0 * t])
            antenna = math.atan2(peer_k[1], peer_k[0]) + TRUE.shift_rad \
                + math.radians(8.0) * math.sin(2.0 * math.pi * t / 4.0)
            z = float(TRUE.predict(own, antenna, peer_k[None])[0]) + rng.normal(0.0, 1.0)
            learner.add(Sample(z, tuple(own), antenna, tuple(peer_k)), t)
        return learner.params[1], math.degrees(abs(learner.params[2] - TRUE.shift_rad))

    held = [learn(seed, 5.0) for seed in range(5)]
    free = [learn(seed, math.inf) for seed in range(5)]
    assert all(abs(depth - 23.0) < 5.0 and shift < 2.0 for depth, shift in held), held
    assert max(abs(depth - 23.5) for depth, _ in free) > 8.0, free
