"""The IMM recursion against filterpy's IMMEstimator, and the neighbour IMM on a scripted switch."""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import IMMEstimator, KalmanFilter

from comms.angles import wrap_angle
from estimators import imm
from estimators.neighbour import J, K, ManeuverPrior, NeighbourUkf, transition_matrix

DT = 0.1


def _cv_filter(q: float) -> KalmanFilter:
    """A 1D constant-velocity Kalman filter with white-acceleration noise q (m/s^2)^2 s."""
    f = KalmanFilter(dim_x=2, dim_z=1)
    f.F = np.array([[1.0, DT], [0.0, 1.0]])
    f.H = np.array([[1.0, 0.0]])
    f.R = np.array([[0.5**2]])
    f.Q = q * np.array([[DT**3 / 3, DT**2 / 2], [DT**2 / 2, DT]])
    f.x = np.array([0.0, 1.0])
    f.P = np.diag([4.0, 1.0])
    return f


def _target(rng: np.random.Generator, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Cruise at 1 m/s, brake at 3 m/s^2 from step 100 to 130 (the second mode), cruise on."""
    x, v, truth, z = 0.0, 1.0, [], []
    for k in range(steps):
        v += (-3.0 if 100 <= k < 130 else 0.0) * DT
        x += v * DT
        truth.append((x, v))
        z.append(x + rng.normal(0.0, 0.5))
    return np.array(truth), np.array(z)


def test_the_recursion_is_filterpys_imm_estimator_on_a_linear_bank():
    """Two constant-velocity models (quiet, manoeuvring), 300 steps through a braking manoeuvre:
    our mixing, mode posterior and output moment match, driving the same two filterpy
    Kalman filters, give filterpy's IMMEstimator's estimate, covariance and mode
    probabilities to 1e-9; and the manoeuvring mode wins during the braking and
    loses after it."""
    trans = np.array([[0.99, 0.01], [0.1, 0.9]])  # stationary: 1/11 manoeuvring
    ref = IMMEstimator([_cv_filter(1e-4), _cv_filter(1.0)], [0.9, 0.1], trans)
    bank = [_cv_filter(1e-4), _cv_filter(1.0)]
    mu = np.array([0.9, 0.1])
    truth, zs = _target(np.random.default_rng(7), 300)
    mu_hist = []
    for z in zs:
        ref.predict()
        ref.update(np.array([z]))
        cbar, omega = imm.mixing(mu, trans)
        x0, p0 = imm.mix(np.array([f.x for f in bank]), np.array([f.P for f in bank]), omega)
        log_lik = np.empty(2)
        for i, f in enumerate(bank):
            f.x, f.P = x0[i], p0[i]
            f.predict()
            f.update(np.array([z]))
            log_lik[i] = f.log_likelihood
        mu = imm.posterior(cbar, log_lik)
        x, cov = imm.moment_match(np.array([f.x for f in bank]), np.array([f.P for f in bank]), mu)
        np.testing.assert_allclose(x, ref.x, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(cov, ref.P, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(mu, ref.mu, rtol=1e-9, atol=1e-12)
        mu_hist.append(mu[1])
    mu_hist = np.array(mu_hist)
    assert mu_hist[110:135].mean() > 0.5  # braking: the manoeuvring mode
    assert mu_hist[200:].mean() < 1.0 / 11.0  # cruising again: below the chain alone


def test_an_unreachable_mode_keeps_its_estimate_and_gets_no_weight():
    trans = np.array([[1.0, 0.0], [0.5, 0.5]])
    cbar, omega = imm.mixing(np.array([1.0, 0.0]), trans)
    assert cbar[1] == 0.0 and omega[1, 1] == 1.0
    assert imm.posterior(cbar, np.array([-3.0, 50.0]))[1] == 0.0


def test_the_mode_chain_is_a_stochastic_matrix_that_reduces_to_one_mode_without_switches():
    m = transition_matrix(0.05, 0.2)
    np.testing.assert_allclose(m.sum(axis=1), 1.0, rtol=1e-15)
    assert (m[:, J] == 0.05).all()
    np.testing.assert_array_equal(transition_matrix(0.0, 0.2)[K], [1.0, 0.0, 0.0])


def detection_time_s(speed: float, d_omega: float, sigma: float, p_switch: float, dt: float):
    """When a turn-rate change of ``d_omega`` becomes evidence enough, from the likelihoods.

    After the switch the path leaves the old one sideways by d(t) = v d_omega t^2 / 2.
    Against the no-switch hypothesis each GPS fix adds d^2 / (2 sigma^2) per axis of
    log-likelihood ratio; summed over m steps, sum (v d_omega (k dt)^2 / 2)^2 / (2 sigma^2)
    = (v d_omega)^2 dt^4 m^5 / (40 sigma^2) to leading order. The switch hypothesis
    wins once that exceeds its prior odds log((1 - P) / P).
    """
    m = (40.0 * sigma**2 * math.log((1.0 - p_switch) / p_switch)
         / ((speed * d_omega) ** 2 * dt**4)) ** 0.2
    return m * dt


def test_a_scripted_switch_is_tracked_within_the_time_the_likelihoods_imply():
    """Straight at 12 m/s for 20 s, then a turn of 0.2 rad/s, 20 noise seeds.

    * The turn-rate estimate is past half the change within twice the detection time
      of the likelihoods (1.3 s here; the factor 2 leaves room for learning the new
      turn rate, which the bound takes as known) in the median, within four times in
      every seed. Measured: median 1.8 s, worst 2.3 s.
    * The probability of "switched recently" (modes S and J) over the 3 s after the
      switch is above its level on the straight: measured 3.2 times in the median,
      1.5 at worst; asserted 2.5 and 1.3.
    * 10 s into the turn the kept mode K has the weight again (the switch is old
      news: K is then the true mode). Measured: at least 0.79; asserted 0.7.
    """
    prior = ManeuverPrior(10.0, 15.0, 0.0, 0.017**2, 20.0)
    t_detect = detection_time_s(12.0, 0.2, 1.0, prior.switch_probability(DT), DT)
    assert 1.0 < t_detect < 1.5
    delays, contrast, settled = [], [], []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        f = NeighbourUkf((0.0, 0.0, 0.0), prior, DT, "gps", 1.0, position_sigma0_m=1.0,
                         heading_sigma0_rad=0.05)
        x, y, phi, recent, turn = 0.0, 0.0, 0.0, [], []
        for k in range(400):
            omega = 0.2 if k >= 200 else 0.0
            x += 12.0 * math.cos(phi) * DT
            y += 12.0 * math.sin(phi) * DT
            phi = wrap_angle(phi + omega * DT)
            f.step((x + rng.normal(), y + rng.normal()), None)
            recent.append(1.0 - f.mu[K])
            turn.append(f.turn_rate_rps)
        recent, turn = np.array(recent), np.array(turn)
        delays.append(np.flatnonzero(turn[200:] > 0.1)[0] * DT)
        contrast.append(recent[200:230].mean() / recent[100:200].mean())
        settled.append(f.mu[K])
    assert np.median(delays) <= 2.0 * t_detect, (delays, t_detect)
    assert max(delays) <= 4.0 * t_detect, (delays, t_detect)
    assert np.median(contrast) >= 2.5 and min(contrast) >= 1.3, contrast
    assert min(settled) > 0.7, settled
