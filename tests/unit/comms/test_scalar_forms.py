"""The scalar forms of the formulas (for compiled kernels) against their array forms.

`controllers.pointing_compiled` compiles these with numba; if one drifted from the
array code, the batched companion would drift from the reference. Both the
plain Python function and its numba compilation are checked, on random inputs
covering every branch (multiples of 2 pi, the -pi edge; 1 to 8 elements; the
1 cm floor of the free-space formula). Tolerance: 1e-12 (the same operations in
the same order; libm's and numpy's cos may differ in the last bit).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from comms.angles import wrap_angle, wrap_angle_one
from comms.geometry import unicycle_step, unicycle_step_one
from comms.radio import Pattern, free_space_db, free_space_offset_db, free_space_one, gain_one
from controllers.pointing import _fly, fly_into
from estimators.rssi_model import RssiModel, link_geometry_one

RNG = np.random.default_rng(7)


@pytest.mark.parametrize("compiled", [False, True])
def test_wrap_angle_one_is_the_array_path(compiled):
    f = numba.njit(wrap_angle_one) if compiled else wrap_angle_one
    x = np.concatenate([RNG.uniform(-50.0, 50.0, 2000), [-math.pi, math.pi, 3 * math.pi,
                                                        -3 * math.pi, 0.0, 2 * math.pi]])
    expected = wrap_angle(x)
    got = np.array([f(float(v)) for v in x])
    np.testing.assert_array_equal(got, expected)
    assert np.all((got > -math.pi) & (got <= math.pi))


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("elements", [1, 2, 3, 4, 8])
def test_gain_one_is_the_pattern(compiled, elements):
    f = numba.njit(gain_one) if compiled else gain_one
    pattern = Pattern(elements, 0.25 if elements > 1 else 0.5)
    delta = RNG.uniform(-4.0, 4.0, 500)
    expected = pattern.gain_dbi(delta, 9.5, -12.0)
    got = np.array([f(float(d), 9.5, -12.0, elements, math.pi * pattern.spacing_wavelengths,
                      pattern.boresight_factor) for d in delta])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert abs(f(0.0, 9.5, -12.0, elements, math.pi * pattern.spacing_wavelengths,
                 pattern.boresight_factor) - 9.5) < 1e-12  # G(0) = G_max


@pytest.mark.parametrize("compiled", [False, True])
def test_free_space_one_is_free_space_db(compiled):
    f = numba.njit(free_space_one) if compiled else free_space_one
    d2 = np.concatenate([RNG.uniform(0.0, 1e6, 500), [0.0, 1e-5, 1e-4]])
    offset = free_space_offset_db(20.0, 2.4e9)
    expected = free_space_db(20.0, 2.4e9, d2)
    got = np.array([f(offset, float(v)) for v in d2])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert got[-3] == got[-1]  # below 1 cm the floor


@pytest.mark.parametrize("compiled", [False, True])
def test_fly_into_is_fly(compiled):
    f = numba.njit(fly_into) if compiled else fly_into
    for _ in range(20):
        x, y, phi = RNG.uniform(-500, 500), RNG.uniform(-500, 500), RNG.uniform(-4, 4)
        v, w = RNG.uniform(0, 20), RNG.uniform(-0.5, 0.5)
        steps, skip = int(RNG.integers(1, 15)), int(RNG.integers(0, 3))
        expected = _fly(x, y, phi, v, w, steps + skip, 0.1)[skip:]
        out = np.empty((steps, 2))
        f(out, x, y, phi, v, w, skip, 0.1)
        np.testing.assert_allclose(out, expected, rtol=0, atol=1e-9)


@pytest.mark.parametrize("compiled", [False, True])
def test_unicycle_step_one_is_the_array_step(compiled):
    f = numba.njit(unicycle_step_one) if compiled else unicycle_step_one
    n = 500
    x, y, phi = RNG.uniform(-1e3, 1e3, n), RNG.uniform(-1e3, 1e3, n), RNG.uniform(-4, 4, n)
    v, w = RNG.uniform(0, 20, n), RNG.uniform(-1, 1, n)
    expected = np.stack(unicycle_step(x, y, phi, v, w, 0.1), axis=1)
    got = np.array([f(*(float(a[i]) for a in (x, y, phi, v, w)), 0.1) for i in range(n)])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("compiled", [False, True])
def test_link_geometry_one_is_the_model(compiled):
    f = numba.njit(link_geometry_one) if compiled else link_geometry_one
    model = RssiModel(Pattern(4, 0.25), 20.0, 2.4e9, 9.0, -11.0, 0.2, 8.5, 3.0)
    own, peers = np.array([10.0, -20.0]), RNG.uniform(-800, 800, (300, 2))
    optimum, base = model.link_geometry(own, peers, 12.0)
    shift, _gmax, _gmin, peer_gain, offset, _sigma = model.scalars()
    got = np.array([f(float(px - own[0]), float(py - own[1]), 12.0, shift, offset, peer_gain)
                    for px, py in peers])
    np.testing.assert_allclose(got[:, 0], optimum, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[:, 1], base, rtol=0, atol=1e-12)
