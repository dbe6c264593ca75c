"""The radio model of docs/models.md section 3.2 against its closed forms and a scalar reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comms.radio import (
    Geometry,
    LinkSide,
    Pattern,
    blockage_loss_db,
    delivery_probability,
    free_space_dbm,
    mean_rssi_dbm,
    shadowing_step,
    wavelength_m,
)

P = Pattern(8, 0.1)


def test_gain_is_gmax_exactly_at_boresight_and_symmetric():
    assert P.gain_dbi(np.array([0.0]), 13.0, -10.0)[0] == 13.0
    d = np.linspace(0.01, math.pi, 200)
    assert np.allclose(P.gain_dbi(d, 13.0, -10.0), P.gain_dbi(-d, 13.0, -10.0), atol=1e-12)


def test_gain_falls_monotonically_to_the_first_null_near_68_deg():
    d = np.radians(np.linspace(0.0, 90.0, 9001))
    g = P.gain_dbi(d, 13.0, -10.0)
    null = math.degrees(d[np.argmin(g[: np.searchsorted(d, math.radians(80))])])
    assert null == pytest.approx(68.0, abs=0.5)
    # closed form of the null: k d (cos D - 1) = -pi / n  ->  cos D = 1 - 1 / (2 n d)
    assert null == pytest.approx(math.degrees(math.acos(1 - 1 / (2 * 8 * 0.1))), abs=0.02)
    before = g[d <= math.radians(null)]
    assert np.all(np.diff(before) <= 1e-12)
    assert g[np.argmin(np.abs(d - math.radians(null)))] == pytest.approx(-10.0, abs=0.05)


def test_back_lobe_is_near_gmin():
    back = P.gain_dbi(np.array([math.pi]), 13.0, -10.0)[0]
    assert -10.0 < back < -7.0


def test_friis_slope_is_minus_20_db_per_decade():
    p = free_space_dbm(20.0, 5.8e9, np.array([10.0, 100.0, 1000.0]))
    assert np.diff(p) == pytest.approx([-20.0, -20.0])
    lam = wavelength_m(5.8e9)
    assert p[1] == pytest.approx(20 + 20 * math.log10(lam / (4 * math.pi * 100.0)))


def test_a_shift_angle_moves_the_optimum_by_exactly_that_angle():
    a, b = np.array([[0.0, 0.0, 0.0]]), np.array([[100.0, 100.0, 0.0]])
    # the RSSI peak over receiver headings sits at line of sight + shift
    headings = np.radians(np.linspace(0, 90, 9001))
    n = len(headings)
    geo = Geometry(np.repeat(b, n, axis=0), np.repeat(a, n, axis=0))
    tx = LinkSide(np.full(n, 13.0), np.full(n, -10.0), np.zeros(n), np.full(n, -3 * math.pi / 4),
                  np.ones(n, bool))
    rx = LinkSide(np.full(n, 13.0), np.full(n, -10.0), np.full(n, math.radians(12.0)), headings,
                  np.ones(n, bool))
    rssi, err = mean_rssi_dbm(P, 20.0, 5.8e9, geo, tx, rx)
    best = np.argmax(rssi)
    assert math.degrees(headings[best]) == pytest.approx(45.0 + 12.0, abs=0.02)
    # the receiver's pointing error is measured from line of sight + shift, not from LOS
    assert np.degrees(err[best]) == pytest.approx(0.0, abs=0.02)
    assert np.degrees(err[np.argmin(np.abs(headings - math.pi / 4))]) == \
        pytest.approx(-12.0, abs=0.02)


def scalar_rssi(p_t, f, xt, yt, zt, xr, yr, zr, th_t, th_r, env_t, env_r, gmax, gmin, n, da):
    """A per-link reference written straight from the formulas, with math only."""
    lam = 299_792_458.0 / f
    d = math.sqrt((xr - xt) ** 2 + (yr - yt) ** 2 + (zr - zt) ** 2)

    def gain(delta):
        def af(x):
            psi = 2 * math.pi * da * (math.cos(x) - 1) - math.pi / n
            return math.sin(n * psi / 2) / (n * math.sin(psi / 2))
        return gmin + (gmax - gmin) * abs(af(delta)) / abs(af(0.0))

    def wrap(a):
        return math.atan2(math.sin(a), math.cos(a))

    gam_r = math.atan2(yt - yr, xt - xr) + env_r
    gam_t = math.atan2(yr - yt, xr - xt) + env_t
    return (p_t + 20 * math.log10(lam) - 20 * math.log10(4 * math.pi) - 20 * math.log10(d)
            + gain(wrap(gam_t - th_t)) + gain(wrap(gam_r - th_r)))


def test_vectorised_rssi_equals_the_scalar_reference_for_random_geometries():
    rng = np.random.default_rng(3)
    n = 500
    tx_xyz = rng.uniform(-500, 500, (n, 3))
    rx_xyz = rng.uniform(-500, 500, (n, 3))
    th_t, th_r = rng.uniform(-math.pi, math.pi, n), rng.uniform(-math.pi, math.pi, n)
    env_t, env_r = rng.uniform(-0.3, 0.3, n), rng.uniform(-0.3, 0.3, n)
    ones = np.ones(n, bool)
    rssi, _ = mean_rssi_dbm(P, 20.0, 5.8e9, Geometry(tx_xyz, rx_xyz),
                            LinkSide(np.full(n, 12.0), np.full(n, -11.0), env_t, th_t, ones),
                            LinkSide(np.full(n, 12.0), np.full(n, -11.0), env_r, th_r, ones))
    ref = [scalar_rssi(20.0, 5.8e9, *tx_xyz[i], *rx_xyz[i], th_t[i], th_r[i], env_t[i],
                       env_r[i], 12.0, -11.0, 8, 0.1) for i in range(n)]
    assert np.allclose(rssi, ref, atol=1e-9)


def test_delivery_curve_limits():
    p = delivery_probability(np.array([-0.01, 0.0, 3.0, 20.0, 40.0]), 3.0, 1.0)
    assert p[0] == 0.0
    assert p[2] == pytest.approx(0.5)
    assert p[3] > 0.9999 and p[4] == pytest.approx(1.0)
    assert np.all(np.diff(p[1:]) > 0)


def test_blockage_adds_loss_only_when_the_line_of_sight_crosses_the_polygon():
    square = np.array([[40.0, -10.0], [60.0, -10.0], [60.0, 10.0], [40.0, 10.0]])
    a = np.array([[0.0, 0.0], [0.0, 50.0], [50.0, 0.0]])
    b = np.array([[100.0, 0.0], [100.0, 50.0], [200.0, 0.0]])
    loss = blockage_loss_db(a, b, ((square, 15.0),))
    assert loss.tolist() == [15.0, 0.0, 15.0]  # crossing, clear, starting inside


def test_shadowing_is_stationary_with_sigma_and_correlated_over_distance():
    rng = np.random.default_rng(8)
    s = shadowing_step(None, np.zeros(4000), 4.0, 50.0, rng)
    series = [s]
    for _ in range(200):
        s = shadowing_step(s, np.full(4000, 5.0), 4.0, 50.0, rng)
        series.append(s)
    arr = np.array(series)
    assert arr[-1].std() == pytest.approx(4.0, rel=0.05)
    lag1 = np.mean(arr[1:] * arr[:-1]) / np.mean(arr**2)
    assert lag1 == pytest.approx(math.exp(-5.0 / 50.0), abs=0.02)


def test_free_space_takes_scalars_and_arrays_alike():
    scalar = free_space_dbm(20.0, 5.8e9, 300.0)
    array = free_space_dbm(20.0, 5.8e9, np.array([300.0]))
    assert np.ndim(scalar) == 0 and float(scalar) == array[0]
