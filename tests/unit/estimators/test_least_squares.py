"""estimators.least_squares: the bounded solver against scipy's trf on the same problems, its
bounds honoured, and its inputs checked."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from estimators.least_squares import (
    LeastSquaresError,
    _box_step,
    bounded_least_squares,
    gram,
    jacobian,
)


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


def test_points_evaluated_together_give_the_bits_of_points_evaluated_one_by_one():
    fun, _ = pattern_problem(np.random.default_rng(2))
    many = lambda ps: np.stack([fun(p) for p in ps])  # noqa: E731
    args = ([11.0, 20.0, 0.0], [0.0, 1.0, -0.35], [11.5, 43.5, 0.35])
    one = bounded_least_squares(fun, *args)
    together = bounded_least_squares(fun, *args, fun_many=many)
    assert one.x.tobytes() == together.x.tobytes()
    assert one.jac.tobytes() == together.jac.tobytes()
    # at a bound the difference is one-sided: the centre stands in for the missing point
    p = np.array([11.5, 20.0, -0.35])
    lo, hi = np.array(args[1]), np.array(args[2])
    assert jacobian(fun, p, lo, hi, fun(p)).tobytes() \
        == jacobian(fun, p, lo, hi, fun(p), many).tobytes()


@pytest.mark.parametrize("seed", range(20))
def test_the_box_step_is_the_boxed_quadratics_minimum(seed):
    """Against a brute-force minimum over a fine grid of the box (the quadratic is convex,
    so the grid's best point is within a cell of the step)."""
    rng = np.random.default_rng(seed)
    m = rng.normal(size=(3, 3))
    a = m @ m.T + 0.1 * np.eye(3)
    g = rng.normal(scale=3.0, size=3)
    lo, hi = -rng.uniform(0.1, 1.0, 3), rng.uniform(0.1, 1.0, 3)
    d = _box_step(a, g, lo, hi)
    assert np.all(d >= lo) and np.all(d <= hi)
    axes = [np.linspace(lo[i], hi[i], 61) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    values = grid @ g + 0.5 * np.einsum("ki,ij,kj->k", grid, a, grid)
    value = g @ d + 0.5 * d @ a @ d
    assert value <= values.min() + 1e-12
    cell = max((hi - lo) / 60)
    assert np.linalg.norm(grid[np.argmin(values)] - d) < 3 * cell * np.linalg.cond(a) ** 0.5
