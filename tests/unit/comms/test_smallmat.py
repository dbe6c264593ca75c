"""comms.smallmat: fixed-order small linear algebra against numpy's LAPACK (to rounding), the
same bits compiled and in plain Python, and singular or indefinite input refused."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from comms import smallmat
from comms.eigen import eigvals


def spd(rng, n):
    a = rng.normal(size=(n, n))
    return a @ a.T + 0.1 * np.eye(n)


def sym3_cases(seed, n=50):
    """n random SPD 3 x 3 matrices as upper triangles (what the sym3_ functions take), and
    n random vectors."""
    rng = np.random.default_rng(seed)
    uppers, vecs = [], []
    for _ in range(n):
        c = spd(rng, 3)
        uppers.append([c[0, 0], c[0, 1], c[0, 2], c[1, 1], c[1, 2], c[2, 2]])
        vecs.append(rng.normal(size=3))
    return uppers, vecs


def full3(u):
    """The symmetric 3 x 3 matrix of an upper triangle."""
    return np.array([[u[0], u[1], u[2]], [u[1], u[3], u[4]], [u[2], u[4], u[5]]])


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_products_and_factorisations_agree_with_numpy_to_rounding(n):
    rng = np.random.default_rng(n)
    a, b, x = rng.normal(size=(n, n + 1)), rng.normal(size=(n + 1, 3)), rng.normal(size=n + 1)
    assert np.allclose(smallmat.matmul(a, b), a @ b, rtol=1e-14, atol=1e-14)
    assert np.allclose(smallmat.matmul_bt(a, b.T), a @ b, rtol=1e-14, atol=1e-14)
    assert np.allclose(smallmat.matvec(a, x), a @ x, rtol=1e-14, atol=1e-14)
    xs = rng.normal(size=(7, n + 1)) * 10.0 ** rng.integers(-8, 8, size=(7, n + 1))
    rows = smallmat.matvec_rows(a, xs)  # row by row the bits of matvec, not just close
    assert np.array_equal(rows, np.stack([smallmat.matvec(a, row) for row in xs]))
    assert smallmat.dot(x, x) == pytest.approx(float(x @ x), rel=1e-14)
    s = spd(rng, n)
    low = smallmat.cholesky(s)
    assert np.allclose(low, np.linalg.cholesky(s), rtol=1e-12, atol=1e-12)
    assert np.array_equal(low, np.tril(low))
    inv = smallmat.spd_inverse(s)
    assert np.allclose(inv, np.linalg.inv(s), rtol=1e-10, atol=1e-10)
    assert np.array_equal(inv, inv.T)  # symmetric to the bit
    assert smallmat.logdet_from_cholesky(low) == pytest.approx(np.linalg.slogdet(s)[1],
                                                               rel=1e-12, abs=1e-12)
    rhs = rng.normal(size=n)
    assert np.allclose(smallmat.cho_solve(low, rhs), np.linalg.solve(s, rhs), rtol=1e-10)
    g = rng.normal(size=(n, n)) + n * np.eye(n)
    assert np.allclose(smallmat.inverse(g), np.linalg.inv(g), rtol=1e-10, atol=1e-12)
    assert smallmat.abs_det(g) == pytest.approx(abs(np.linalg.det(g)), rel=1e-12)


def test_compiled_and_plain_python_give_the_same_bits():
    @numba.njit
    def compiled(s, pxz, y):
        low = smallmat.cholesky(s)
        inv = smallmat.cho_inverse(low)
        gain = smallmat.matmul(pxz, inv)
        return smallmat.matvec(gain, y), smallmat.logdet_from_cholesky(low), smallmat.inverse(s)

    rng = np.random.default_rng(4)
    s, pxz, y = spd(rng, 3), rng.normal(size=(5, 3)), rng.normal(size=3)
    low = smallmat.cholesky(s)
    plain = (smallmat.matvec(smallmat.matmul(pxz, smallmat.cho_inverse(low)), y),
             smallmat.logdet_from_cholesky(low), smallmat.inverse(s))
    fast = compiled(s, pxz, y)
    assert np.array_equal(fast[0], plain[0]) and fast[1] == plain[1]
    assert np.array_equal(fast[2], plain[2])


def test_not_positive_definite_and_singular_are_refused():
    with pytest.raises(np.linalg.LinAlgError):
        smallmat.cholesky(np.array([[1.0, 2.0], [2.0, 1.0]]))
    with pytest.raises(np.linalg.LinAlgError):
        smallmat.cholesky(np.array([[math.nan]]))
    with pytest.raises(np.linalg.LinAlgError):
        smallmat.inverse(np.array([[1.0, 2.0], [2.0, 4.0]]))
    assert smallmat.abs_det(np.zeros((2, 2))) == 0.0


def test_the_closed_form_nees_equals_a_solve_and_a_singular_covariance_is_inf():
    covs, errs = sym3_cases(9)
    covs.append([0.0] * 6)
    errs.append(np.ones(3))
    out = smallmat.sym3_inverse_quadratic(covs, errs)
    for u, e, got in zip(covs[:-1], errs[:-1], out[:-1], strict=True):
        assert got == pytest.approx(float(e @ np.linalg.solve(full3(u), e)), rel=1e-10)
    assert out[-1] == math.inf


def test_the_closed_form_solve_equals_a_solve_and_an_indefinite_matrix_is_inf():
    covs, vecs = sym3_cases(10)
    covs += [[1.0, 0.0, 0.0, -1.0, 0.0, 1.0], [1.0, 2.0, 0.0, 1.0, 0.0, 1.0]]  # indefinite
    vecs += [np.ones(3), np.ones(3)]
    out = smallmat.sym3_solve(covs, vecs)
    for u, e, got in zip(covs[:-2], vecs[:-2], out[:-2], strict=True):
        np.testing.assert_allclose(got, np.linalg.solve(full3(u), e), rtol=1e-9, atol=1e-12)
    assert np.isinf(out[-2:]).all()


def test_eigvals_match_lapack_on_general_and_graph_matrices():
    rng = np.random.default_rng(5)
    for n in range(1, 13):
        a = rng.normal(size=(n, n))
        ours, ref = np.sort_complex(eigvals(a)), np.sort_complex(np.linalg.eigvals(a))
        assert np.allclose(ours, ref, atol=1e-12 * max(1.0, np.abs(ref).max()))
    # L + G of a pinned directed ring of 6 (distinct eigenvalues 2 - e^(2 pi i k / 6))
    lap = 2.0 * np.eye(6) - np.roll(np.eye(6), 1, axis=1)
    expected = 2.0 - np.exp(2j * np.pi * np.arange(6) / 6)
    assert np.allclose(np.sort_complex(eigvals(lap)), np.sort_complex(expected),
                       atol=1e-12)
    # a triangular matrix: its diagonal, exactly
    tri = np.triu(rng.normal(size=(5, 5)))
    assert sorted(eigvals(tri).real) == sorted(np.diag(tri))


def test_the_checked_cholesky_says_what_the_raising_one_raises():
    s = np.array([[4.0, 2.0], [2.0, 3.0]])
    low, ok = smallmat.cholesky_checked(s)
    assert ok and low.tobytes() == smallmat.cholesky(s).tobytes()
    assert not smallmat.cholesky_checked(np.array([[1.0, 2.0], [2.0, 1.0]]))[1]
    assert not smallmat.cholesky_checked(np.array([[math.nan]]))[1]
