"""What RSSI readings tell about a neighbour (docs/models.md 5.4): the Fisher information of
one reading against finite differences of the RSSI model, and the track's bound against
the inverse of the whole track's information matrix."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimators import rssi_information as ri
from estimators.rssi_model import RssiModel
from tests.conftest import make_scenario


@pytest.fixture(scope="module")
def model() -> RssiModel:
    return RssiModel.datasheet(make_scenario()).learned(11.5, -12.0, math.radians(18.0), 2.0)


def test_the_pattern_slope_is_the_derivative_of_the_pattern(model):
    delta = np.linspace(-math.pi, math.pi, 721)
    h = 1e-6
    num = (model.gain_dbi(delta + h) - model.gain_dbi(delta - h)) / (2 * h)
    got = ri.pattern_slope(model.pattern, delta, model.gain_max_dbi, model.gain_min_dbi)
    assert got == pytest.approx(num, rel=1e-6, abs=1e-6)
    assert got[360] == 0.0  # flat at the peak: a reading on boresight sees no bearing


def test_the_information_of_a_reading_is_its_gradient_squared_over_the_noise(model):
    rng = np.random.default_rng(4)
    own = rng.uniform(-50, 50, (40, 2))
    peer = own + rng.uniform(-300, 300, (40, 2))
    heading = rng.uniform(-math.pi, math.pi, 40)
    g = ri.gradient(model, own, heading, peer, dz_m=7.0)
    h = 1e-5
    for axis in range(2):
        step = np.zeros(2)
        step[axis] = h
        num = (model.predict(own, heading, peer + step, 7.0)
               - model.predict(own, heading, peer - step, 7.0)) / (2 * h)
        assert g[:, axis] == pytest.approx(num, rel=1e-5, abs=1e-7)
    info = ri.information(model, own, heading, peer, 7.0, readings=2)
    assert info == pytest.approx(2 * g[:, :, None] * g[:, None, :] / model.sigma_db**2)
    assert np.abs(np.linalg.det(info)).max() < 1e-12 * np.abs(info).max() ** 2  # rank one
    # polar: the range slope is free space's, -8.69 dB per e-fold, so 18 m at 50 m, 3.2 dB
    d_rho, _, rho, _ = ri.polar_slopes(model, (0, 0), 0.0, (50.0, 0.0))
    assert 3.16 / abs(float(d_rho)) == pytest.approx(50.0 * 3.16 / ri.DB_PER_NEPER)
    assert float(rho) == 50.0


@pytest.mark.parametrize("fixes", [None, np.array([1, 0, 1, 1, 0, 0], dtype=bool)],
                         ids=["rssi", "rssi+gps"])
def test_the_track_bound_is_the_inverse_of_the_whole_tracks_information(model, fixes):
    """For the linearised model (F_k, H_k at the truth) the recursion must equal the last
    block of the inverse of the joint information of x_0..x_K (block tridiagonal: the
    prior, the transitions' Q^-1 couplings, the readings and, where given, GPS fixes of
    sd 1.5 m), computed here by brute force on a 6-tick track."""
    dt, k_n = 1.0, 6
    truth = np.zeros((k_n, 5))
    truth[0] = [120.0, 40.0, 0.3, 12.0, 0.05]
    for k in range(1, k_n):
        x, y, phi, v, w = truth[k - 1]
        truth[k] = [x + v * math.cos(phi) * dt, y + v * math.sin(phi) * dt, phi + w * dt,
                    v, w]
    own = np.stack([np.arange(k_n) * 10.0, np.zeros(k_n)], axis=1)
    heading = np.linspace(0.0, 0.6, k_n)
    readings = np.array([2, 1, 0, 2, 2, 1])
    q = np.diag([0.05, 0.05, 0.003, 0.05, 0.005]) ** 2 * dt
    p0 = np.diag([9.0, 9.0, 0.04, 2.0, 1e-4])
    bound = ri.track_bound(truth, own, heading, readings, model, dt, q, p0, fixes=fixes,
                           gps_sigma_m=1.5)
    n = 5
    joint = np.zeros((k_n * n, k_n * n))
    qi = np.linalg.inv(q)
    joint[:n, :n] += np.linalg.inv(p0)
    for k in range(k_n):
        s = slice(k * n, (k + 1) * n)
        g = ri.gradient(model, own[k], heading[k], truth[k, :2])
        h = np.zeros((1, n))
        h[0, :2] = g
        joint[s, s] += readings[k] * h.T @ h / model.sigma_db**2
        if fixes is not None and fixes[k]:
            joint[k * n:k * n + 2, k * n:k * n + 2] += np.eye(2) / 1.5**2
        if k > 0:
            f = ri.unicycle_jacobian(truth[k - 1], dt)
            sp = slice((k - 1) * n, k * n)
            joint[sp, sp] += f.T @ qi @ f
            joint[s, s] += qi
            joint[sp, s] += -f.T @ qi
            joint[s, sp] += -qi @ f
    brute = np.linalg.inv(joint)[-n:, -n:]
    assert bound.covariances[-1] == pytest.approx(brute, rel=1e-7, abs=1e-12)
    assert bound.position_rms_m[-1] == pytest.approx(math.sqrt(brute[0, 0] + brute[1, 1]))
    # no readings at all: the prior pushed through the dynamics, which only grows
    blind = ri.track_bound(truth, own, heading, np.zeros(k_n), model, dt, q, p0)
    assert np.all(np.diff(blind.position_rms_m) > 0)
    assert np.all(bound.position_rms_m <= blind.position_rms_m + 1e-12)
