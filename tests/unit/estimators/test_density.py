"""`Density` is exact on piecewise-smooth pdfs given as plain functions (no breakpoints).

Reference: the raw moments of a piecewise-linear pdf in closed form (each segment
m x + q on [x0, x1] contributes m (x1^(k+2) - x0^(k+2)) / (k+2) + q (x1^(k+1) -
x0^(k+1)) / (k+1)), and scipy's truncated normal. MPCM with n points is exact for
polynomials of degree 2n - 1, so its expectations of x^k, k < 2n, must match the
normalised moments; tolerance 1e-10 relative.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from estimators.mpcm import Density, collocate

N_POINTS = 5


def piecewise_linear(xs, ys):
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)

    def pdf(x):
        return np.interp(x, xs, ys)

    def moment(k):
        total = 0.0
        for x0, x1, y0, y1 in zip(xs[:-1], xs[1:], ys[:-1], ys[1:], strict=True):
            m = (y1 - y0) / (x1 - x0)
            q = y0 - m * x0
            total += m * (x1 ** (k + 2) - x0 ** (k + 2)) / (k + 2) \
                + q * (x1 ** (k + 1) - x0 ** (k + 1)) / (k + 1)
        return total

    return pdf, (float(xs[0]), float(xs[-1])), moment


CASES = {
    "triangular": piecewise_linear([1.0, 1.7, 3.0], [0.0, 2.0, 0.0]),
    "trapezoidal": piecewise_linear([-2.0, -0.5, 1.2, 2.0], [0.0, 1.0, 1.0, 0.0]),
    "piecewise linear": piecewise_linear([0.0, 0.3, 0.9, 1.4, 2.5], [0.5, 2.0, 0.2, 1.1, 0.4]),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_kinked_pdfs_give_exact_moments(name):
    pdf, support, moment = CASES[name]
    grid = collocate([Density(pdf, support)], [N_POINTS])
    mass = moment(0)
    for k in range(1, 2 * N_POINTS):
        got = grid.expect(lambda a, k=k: a[:, 0] ** k).mean
        assert got == pytest.approx(moment(k) / mass, rel=1e-10, abs=0.0), k


def test_a_truncated_normal_given_as_a_plain_function_is_exact():
    lo, hi, sigma = -1.0, 2.0, 0.8  # cut off inside a wider support: a jump at -1
    truth = stats.truncnorm(lo / sigma, hi / sigma, scale=sigma)

    def pdf(x):
        return np.where((x >= lo) & (x <= hi), np.exp(-0.5 * (x / sigma) ** 2), 0.0)

    grid = collocate([Density(pdf, (-3.0, 2.0))], [N_POINTS])
    for k in range(1, 2 * N_POINTS):
        got = grid.expect(lambda a, k=k: a[:, 0] ** k).mean
        assert got == pytest.approx(truth.moment(k), rel=1e-10, abs=1e-14), k


def test_breakpoints_give_the_same_answer_with_fewer_evaluations():
    pdf, support, moment = CASES["trapezoidal"]
    calls = {"plain": 0, "split": 0}

    def counted(which):
        def f(x):
            calls[which] += np.size(x)
            return pdf(x)
        return f

    plain = collocate([Density(counted("plain"), support)], [N_POINTS])
    split = collocate([Density(counted("split"), support, breakpoints=(-0.5, 1.2))],
                      [N_POINTS])
    for k in range(1, 2 * N_POINTS):
        a = plain.expect(lambda p, k=k: p[:, 0] ** k).mean
        b = split.expect(lambda p, k=k: p[:, 0] ** k).mean
        assert a == pytest.approx(b, rel=1e-10)
    assert calls["split"] < calls["plain"]
