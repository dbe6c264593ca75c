"""The shared plane geometry: the scalar and array paths agree, and the ranges hold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from comms.angles import wrap_angle
from comms.geometry import torus_delta, unicycle_step


def test_torus_delta_is_the_nearest_image_in_half_open_range():
    d = np.array([-150.0, -50.0, -49.0, 0.0, 50.0, 51.0, 149.0, 250.0])
    out = torus_delta(d, 100.0)
    assert np.all(out > -50.0) and np.all(out <= 50.0)
    assert out.tolist() == pytest.approx([50.0, 50.0, -49.0, 0.0, 50.0, -49.0, 49.0, 50.0])
    assert [torus_delta(float(x), 100.0) for x in d] == pytest.approx(out.tolist())
    assert torus_delta(d, None) is d  # open airspace: the plain difference
    assert d[0] == -150.0  # the argument is left alone


def test_unicycle_step_scalar_and_array_paths_agree():
    rng = np.random.default_rng(3)
    x, y, phi = rng.normal(size=(3, 50)) * np.array([[100.0], [100.0], [3.0]])
    v, w = rng.uniform(0.0, 15.0, 50), rng.normal(0.0, 0.2, 50)
    ax, ay, aphi = unicycle_step(x, y, phi, v, w, 0.1)
    for i in range(50):
        sx, sy, sphi = unicycle_step(float(x[i]), float(y[i]), float(phi[i]), float(v[i]),
                                     float(w[i]), 0.1)
        assert (sx, sy) == pytest.approx((ax[i], ay[i]), rel=1e-15, abs=1e-12)
        assert abs(wrap_angle(sphi - aphi[i])) < 1e-12
    assert np.all(aphi > -math.pi) and np.all(aphi <= math.pi)


def test_a_full_circle_of_unicycle_steps_comes_back():
    x, y, phi = 0.0, 0.0, 0.0
    v, w, dt = 10.0, 2 * math.pi / 100.0, 1.0  # 100 steps of 1 s make one turn
    for _ in range(100):
        x, y, phi = unicycle_step(x, y, phi, v, w, dt)
    assert (x, y) == pytest.approx((0.0, 0.0), abs=1e-9) and abs(phi) < 1e-12
