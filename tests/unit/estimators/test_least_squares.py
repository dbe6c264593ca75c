"""estimators.least_squares: the bounded solver against scipy's trf on the same problems, its
bounds honoured, and its inputs checked."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from estimators.least_squares import LeastSquaresError, bounded_least_squares, gram


def pattern_problem(rng, n=200, truth=(11.5, 23.5, 0.2), noise=1.0):
    """The RSSI learner's shape: a gain pattern in (G_max, depth, shift) of sampled offsets."""
    off = rng.uniform(-0.8, 0.8, n)
    def model(p):
        return p[0] - p[1] * (1.0 - np.cos(off + p[2])) ** 0.7
    z = model(np.array(truth)) + noise * rng.normal(size=n)
    return (lambda p: z - model(p)), np.array(truth)


@pytest.mark.parametrize("seed", range(6))
def test_it_finds_the_minimum_scipys_trf_finds(seed):
    rng = np.random.default_rng(seed)
    fun, truth = pattern_problem(rng)
    lower, upper = [0.0, 1.0, -0.35], [11.5, 43.5, 0.35]
    x0 = [11.0, 20.0, 0.0]
    ours = bounded_least_squares(fun, x0, lower, upper, x_scale=[1.0, 1.0, 0.1])
    ref = least_squares(fun, x0, bounds=(lower, upper), method="trf", x_scale=[1.0, 1.0, 0.1],
                        xtol=1e-12, ftol=1e-12, gtol=1e-12)
    assert ours.success
    assert ours.cost <= ref.cost * (1 + 1e-9) + 1e-12
    assert np.allclose(ours.x, ref.x, atol=1e-5)
    assert np.allclose(gram(ours.jac), ref.jac.T @ ref.jac, rtol=1e-4, atol=1e-6)


def test_a_minimum_outside_the_box_ends_on_its_bound():
    rng = np.random.default_rng(3)
    fun, _ = pattern_problem(rng, truth=(11.5, 23.5, 0.5))  # the shift is past the bound
    sol = bounded_least_squares(fun, [11.0, 20.0, 0.0], [0.0, 1.0, -0.35], [11.5, 43.5, 0.35])
    assert sol.success and sol.x[2] == 0.35
    assert np.all(sol.x >= [0.0, 1.0, -0.35]) and np.all(sol.x <= [11.5, 43.5, 0.35])


def test_the_same_problem_gives_the_same_bits():
    a = bounded_least_squares(pattern_problem(np.random.default_rng(1))[0], [11.0, 20.0, 0.0],
                              [0.0, 1.0, -0.35], [11.5, 43.5, 0.35])
    b = bounded_least_squares(pattern_problem(np.random.default_rng(1))[0], [11.0, 20.0, 0.0],
                              [0.0, 1.0, -0.35], [11.5, 43.5, 0.35])
    assert a.x.tobytes() == b.x.tobytes() and a.jac.tobytes() == b.jac.tobytes()


def test_inputs_outside_its_contract_are_refused():
    with pytest.raises(LeastSquaresError, match="x0 inside"):
        bounded_least_squares(lambda p: p, [2.0], [0.0], [1.0])
    with pytest.raises(LeastSquaresError, match="1 to 4 parameters"):
        bounded_least_squares(lambda p: p, np.zeros(5), np.full(5, -1.0), np.ones(5))
