"""MPCM against exact moments (polynomials), Monte Carlo (non-polynomial maps) and its errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from estimators.mpcm import Density, Exponential, MpcmError, Normal, Uniform, collocate

# exact raw moments E[a^k] of each test input, k = 0..8
U = Uniform(10.0, 15.0)
N = Normal(0.3, 0.7)
E = Exponential(2.0)
BETA = Density(lambda x: x * (1 - x) ** 2, (0.0, 1.0))  # Beta(2, 3), unnormalised
TRUNC = Density(lambda x: np.exp(-0.5 * (x / 0.8) ** 2), (-1.0, 2.0))  # truncated normal

EXACT = {
    "uniform": (U, lambda k: (15.0 ** (k + 1) - 10.0 ** (k + 1)) / (5.0 * (k + 1))),
    "normal": (N, lambda k: stats.norm(0.3, 0.7).moment(k)),
    "exponential": (E, lambda k: math.factorial(k) / 2.0**k),
    "beta": (BETA, lambda k: stats.beta(2, 3).moment(k)),
    "truncnorm": (TRUNC, lambda k: stats.truncnorm(-1 / 0.8, 2 / 0.8, scale=0.8).moment(k)),
}


@pytest.mark.parametrize("name", sorted(EXACT))
@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_mean_is_exact_up_to_degree_2n_minus_1_and_not_at_2n(name, n):
    inp, moment = EXACT[name]
    grid = collocate([inp], [n])
    assert grid.weights.sum() == pytest.approx(1.0, abs=1e-14)
    for k in range(2 * n):
        got = grid.expect(lambda a, k=k: a[:, 0] ** k).mean
        assert got == pytest.approx(moment(k), rel=1e-10, abs=1e-10), (name, n, k)
    # degree 2n: h_n^2 has mean exactly 1, but h_n vanishes at every collocation point
    wrong = grid.expect(lambda a: inp.orthonormal(a[:, 0], n + 1)[:, n] ** 2).mean
    assert abs(wrong - 1.0) > 0.5


def test_two_inputs_tensor_grid_is_exact_per_input_degree():
    grid = collocate([U, N], degrees=[2, 3])
    assert grid.points.shape == (6, 2) and grid.weights.shape == (6,)
    # degree 3 in the uniform, 5 in the normal: exact
    res = grid.expect(lambda a: a[:, 0] ** 3 * a[:, 1] ** 5 + a[:, 0] * a[:, 1])
    mu = EXACT["uniform"][1](3) * EXACT["normal"][1](5) + 12.5 * 0.3
    assert res.mean == pytest.approx(mu, rel=1e-10)


def test_variance_is_exact_for_a_polynomial_in_the_span():
    # G = a (degree 1 < n = 2): Var = variance of the input
    res = collocate([U], [2]).expect(lambda a: a[:, 0])
    assert res.variance == pytest.approx(25.0 / 12.0, rel=1e-12)
    res = collocate([U, E], [2, 2]).expect(lambda a: a[:, 0] * a[:, 1])
    # Var(XY) for independent X, Y: E[X^2] E[Y^2] - (E X E Y)^2
    ex2, ey2 = EXACT["uniform"][1](2), EXACT["exponential"][1](2)
    assert res.variance == pytest.approx(ex2 * ey2 - (12.5 * 0.5) ** 2, rel=1e-10)


def test_inputs_given_only_by_moments_match_the_density():
    m = [stats.beta(2, 3).moment(k) for k in range(9)]
    by_moments = collocate([Density.from_moments(m)], [4])
    by_density = collocate([BETA], [4])
    assert np.allclose(by_moments.points, by_density.points, atol=1e-8)
    assert np.allclose(by_moments.weights, by_density.weights, atol=1e-8)


def smooth_turn_position(a: np.ndarray, t_s: float) -> np.ndarray:
    """Position after t_s of constant speed v and curvature k from the origin heading East."""
    v, k = a[:, 0], a[:, 1]
    w = v * k
    small = np.abs(w) < 1e-12
    ws = np.where(small, 1.0, w)
    x = np.where(small, v * t_s, np.sin(ws * t_s) * v / ws)
    y = np.where(small, 0.0, (1 - np.cos(ws * t_s)) * v / ws)
    return np.stack([x, y], axis=1)


# after 10 s the heading has turned by up to v k t ~ 4 rad: the map is far from polynomial
# in the curvature and needs more points there (16 runs suffice at 1 s)
@pytest.mark.parametrize("t_s,degrees", [(1.0, [3, 3]), (10.0, [5, 10])])
def test_smooth_turn_position_mean_and_variance_agree_with_monte_carlo(t_s, degrees):
    inputs = [Uniform(10.0, 15.0), Normal(0.0, 0.01)]
    res = collocate(inputs, degrees).expect(lambda a: smooth_turn_position(a, t_s))
    rng = np.random.default_rng(5)
    samples = np.stack([rng.uniform(10, 15, 1_000_000), rng.normal(0, 0.01, 1_000_000)], 1)
    pos = smooth_turn_position(samples, t_s)
    mc_mean, mc_var = pos.mean(axis=0), pos.var(axis=0)
    se_mean = pos.std(axis=0) / 1000.0  # standard error with 10^6 samples
    assert np.all(np.abs(res.mean - mc_mean) < 4 * se_mean + 1e-9)
    # the variance estimate of 10^6 samples has a relative standard error ~ 0.2 % here
    assert np.allclose(res.variance, mc_var, rtol=0.02)
    assert res.covariance.shape == (2, 2)


def test_matrix_outputs():
    res = collocate([U], [3]).expect(lambda a: np.einsum("i,jk->ijk", a[:, 0], np.eye(2)))
    assert res.mean.shape == (2, 2)
    assert np.allclose(res.mean, 12.5 * np.eye(2))


@pytest.mark.parametrize("bad", [
    lambda: Uniform(1.0, 1.0),
    lambda: Normal(0.0, 0.0),
    lambda: Exponential(0.0),
    lambda: Density(lambda x: np.zeros_like(x), (0.0, 1.0)),
    lambda: Density(lambda x: x, (0.0, math.inf)),
    lambda: collocate([U], [0]),
    lambda: collocate([U, N], [2]),
    lambda: collocate([Density.from_moments([1.0, 0.5, 0.3])], [3]),
    lambda: collocate([Density.from_moments([1.0, 2.0, 4.0, 8.0, 16.0])], [2]),
])
def test_degenerate_inputs_raise_clear_errors(bad):
    with pytest.raises(MpcmError):
        bad()


def test_tridiagonal_eigen_matches_lapack_and_keeps_unit_first_components():
    from comms.eigen import tridiagonal_eigen

    rng = np.random.default_rng(12)
    for n in range(1, 10):
        for scale in (1.0, 1e-3, 1e-9):  # nearly decoupled blocks too
            d, e = rng.normal(size=n), scale * rng.normal(size=n - 1)
            values, first = tridiagonal_eigen(d, e)
            ref_values, ref_vectors = np.linalg.eigh(np.diag(d) + np.diag(e, 1) + np.diag(e, -1))
            assert np.allclose(values, ref_values, atol=1e-13 * max(1.0, np.abs(d).max()))
            assert np.allclose(first**2, ref_vectors[0] ** 2, atol=1e-12)
            assert abs((first**2).sum() - 1.0) < 1e-13
