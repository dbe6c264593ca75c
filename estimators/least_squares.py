"""Bounded nonlinear least squares for a few parameters, in a fixed order of operations.

    minimise  C(p) = 1/2 ||r(p)||^2   subject to   lower <= p <= upper

for residuals r: R^n -> R^m with n small (the RSSI learner's n = 3) and m up to a
few hundred. It stands in for scipy's ``least_squares(method="trf")``, whose SVDs
and products run in OpenBLAS and so round differently on different CPUs; here
every sum is a numpy pairwise sum over the m rows (elementwise products, then
``np.sum``: the same bits on every machine) or a `comms.smallmat` loop.

The method is Levenberg-Marquardt with the step's box solved exactly:

* Jacobian J by central differences, h_i = eps^(1/3) max(1, |p_i|) (both points
  kept inside the box: a one-sided difference at a bound);
* the step d minimises the model 1/2 ||r + J d||^2 + lambda/2 ||d / s||^2 (s the
  parameters' characteristic scales, ``x_scale``) over lower <= p + d <= upper.
  The model is a strictly convex quadratic in d, so its box-constrained minimum
  is its unconstrained minimum when that lies in the box, and otherwise the best
  of the unconstrained minima over the faces of the box: every
  assignment of each parameter to "free", "at its lower bound" or "at its upper
  bound" (3^n of them) fixes some parameters and solves for the rest by
  Cholesky; the feasible one with the least model value is the step (exact,
  and deterministic; n <= 4 here);
* the step is taken when it lowers C; lambda then shrinks by
  max(1/3, 1 - (2 rho - 1)^3) with rho the ratio of actual to predicted decrease
  (Nielsen's rule), and otherwise grows by nu (2, 4, 8, ...) until a step lowers C;
* it stops when the projected gradient is below ``gtol`` (status 1), the
  decrease is below ``ftol`` C (status 2), the step below ``xtol`` (||p|| +
  xtol) (status 3), or after ``max_iterations`` (status 0). Status codes are
  scipy's, so a status > 0 is a solution.

The result's ``jac`` is J at the solution, for the caller's covariance.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache

import numba
import numpy as np

from comms import smallmat

EPS_CBRT = np.finfo(float).eps ** (1.0 / 3.0)


class LeastSquaresError(ValueError):
    """Inputs the solver cannot take."""


@dataclass(frozen=True)
class Solution:
    x: np.ndarray
    fun: np.ndarray  # r(x)
    jac: np.ndarray  # J(x), (m, n)
    cost: float  # 1/2 ||r(x)||^2
    status: int  # 1 gtol, 2 ftol, 3 xtol, 0 iterations exhausted (scipy's codes)
    evaluations: int

    @property
    def success(self) -> bool:
        return self.status > 0


def gram(jac: np.ndarray) -> np.ndarray:
    """J^T J, each entry a pairwise sum over the rows (the products of all the pairs of
    columns as rows of one array, each row summed as `np.sum` sums a vector)."""
    n = jac.shape[1]
    cols = np.ascontiguousarray(jac.T)
    i, j = _lower_pairs(n)
    sums = np.add.reduce(cols[i] * cols[j], axis=1)
    out = np.empty((n, n))
    out[i, j] = sums
    out[j, i] = sums
    return out


@cache
def _lower_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """`np.tril_indices(n)`, made once per n (making it took longer than the sums)."""
    return np.tril_indices(n)


def project(jac: np.ndarray, r: np.ndarray) -> np.ndarray:
    """J^T r, each entry a pairwise sum over the rows."""
    return np.add.reduce(np.ascontiguousarray(jac.T) * r, axis=1)


def apply(jac: np.ndarray, p: np.ndarray) -> np.ndarray:
    """J p, the columns added in order."""
    out = jac[:, 0] * p[0]
    for i in range(1, jac.shape[1]):
        out = out + jac[:, i] * p[i]
    return out


def block_scores(jac: np.ndarray, r: np.ndarray, times: np.ndarray, block_s: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per block of ``block_s`` of a three-parameter fit's rows (in time order, so a block's
    rows are consecutive): J_b^T J_b as its upper triangle (B, 6), and the score J_b^T r_b
    (B, 3)."""
    blocks = np.floor(times / block_s)
    starts = np.flatnonzero(np.concatenate([[True], blocks[1:] != blocks[:-1]]))
    upper = np.stack([np.add.reduceat(jac[:, i] * jac[:, j], starts)
                      for i in range(3) for j in range(i, 3)], axis=1)
    score = np.stack([np.add.reduceat(jac[:, i] * r, starts) for i in range(3)], axis=1)
    return upper, score


def block_meat(jac: np.ndarray, r: np.ndarray, times: np.ndarray, block_s: float
               ) -> np.ndarray:
    """sum over blocks of ``block_s`` of g_b g_b^T, g_b = J_b^T r_b (a block's score): the
    block sandwich's meat."""
    _, g = block_scores(jac, r, times, block_s)
    return np.sum(g[:, :, None] * g[:, None, :], axis=0)  # outer products, elementwise


def block_shifts(jac: np.ndarray, r: np.ndarray, times: np.ndarray, info: np.ndarray,
                 block_s: float) -> np.ndarray:
    """sum over the blocks of d_b d_b^T, d_b = (H - J_b^T J_b)^-1 J_b^T r_b (H = ``info``):
    how far the estimate moves when block b is left out (to first order), the block
    sandwich with each block's leverage taken out (CR3; with few blocks the plain
    sandwich, on residuals the fit has already bent towards, misses most of it). inf
    where a block holds all there is of a parameter."""
    upper, g = block_scores(jac, r, times, block_s)
    rest = np.array([info[i, j] for i in range(3) for j in range(i, 3)])[None, :] - upper
    d = smallmat.sym3_solve(rest, g)
    if not np.isfinite(d).all():
        return np.full((3, 3), math.inf)
    return np.sum(d[:, :, None] * d[:, None, :], axis=0)


def jacobian(fun: Callable[[np.ndarray], np.ndarray], p: np.ndarray, lower: np.ndarray,
             upper: np.ndarray, f0: np.ndarray | None = None,
             fun_many: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """Central differences of ``fun`` at ``p``, one-sided where a bound is nearer than the
    step (``f0``: fun(p), needed only then). ``fun_many``, if given, evaluates several
    points at once, (k, n) -> (k, m), each row as ``fun`` would: one call for all of them."""
    steps = []  # (up, down) points of each parameter
    for i in range(len(p)):
        h = EPS_CBRT * max(1.0, abs(float(p[i])))
        up, down = p.copy(), p.copy()
        up[i] = min(p[i] + h, upper[i])
        down[i] = max(p[i] - h, lower[i])
        steps.append((up, down))
    moved = [x for i, pair in enumerate(steps) for x in pair if x[i] != p[i]]
    if fun_many is not None and moved:
        values = iter(fun_many(np.stack(moved)))
        evaluate = lambda _x: next(values)  # noqa: E731 - in the order of ``moved``
    else:
        evaluate = fun
    centre = f0
    cols = []
    for i, (up, down) in enumerate(steps):
        f_up = evaluate(up) if up[i] > p[i] else None
        f_down = evaluate(down) if down[i] < p[i] else None
        if (f_up is None or f_down is None) and centre is None:
            centre = fun(p)
        f_up = centre if f_up is None else f_up
        f_down = centre if f_down is None else f_down
        cols.append((f_up - f_down) / (up[i] - down[i]))
    return np.stack(cols, axis=1)


@cache
def _faces(n: int) -> np.ndarray:
    """Every face of an n-box but the interior, as rows of -1 (at the lower bound), 0 (free)
    and 1 (at the upper), in `itertools.product`'s order."""
    return np.array(list(itertools.product((0, -1, 1), repeat=n))[1:], dtype=np.int64)


def _box_step(a: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """argmin_d g.d + 1/2 d^T A d over lo <= d <= hi, A positive definite (see the module)."""
    return _box_step_compiled(a, g, lo, hi, _faces(len(g)))


@numba.njit(cache=True)
def _box_step_compiled(a, g, lo, hi, faces):
    """`_box_step`, compiled: its faces tried in ``faces``' order (each a few 3 x 3 solves;
    in Python, most of a fit's time went to the calls around them)."""
    n = g.shape[0]
    # the unconstrained minimum, when it is inside the box, is the box's minimum too
    low, ok = smallmat.cholesky_checked(a)
    if ok:
        d = smallmat.cho_solve(low, -g)
        inside = True
        for i in range(n):
            if not (lo[i] <= d[i] <= hi[i]):
                inside = False
        if inside:
            return d
    best, best_value, found = np.zeros(n), math.inf, False
    for f in range(faces.shape[0]):
        d = np.zeros(n)
        n_free = 0
        for i in range(n):
            if faces[f, i] < 0:
                d[i] = lo[i]
            elif faces[f, i] > 0:
                d[i] = hi[i]
            else:
                n_free += 1
        if n_free:
            free = np.empty(n_free, dtype=np.int64)
            k = 0
            for i in range(n):
                if faces[f, i] == 0:
                    free[k] = i
                    k += 1
            rhs = np.empty(n_free)
            sub = np.empty((n_free, n_free))
            for r in range(n_free):
                i = free[r]
                acc = 0.0
                for j in range(n):  # the fixed parameters, in order
                    if faces[f, j] != 0:
                        acc += a[i, j] * d[j]
                rhs[r] = -g[i] - acc
                for c in range(n_free):
                    sub[r, c] = a[i, free[c]]
            low, ok = smallmat.cholesky_checked(sub)
            if not ok:
                continue
            x = smallmat.cho_solve(low, rhs)
            feasible = True
            for r in range(n_free):
                d[free[r]] = x[r]
                if x[r] < lo[free[r]] or x[r] > hi[free[r]]:
                    feasible = False
            if not feasible:
                continue
        value = smallmat.dot(g, d) + 0.5 * smallmat.dot(d, smallmat.matvec(a, d))
        if value < best_value:
            best, best_value, found = d, value, True
    return best if found else np.zeros(n)


def warm_up() -> None:
    """Compile (or load from the cache) the box step, before a fork server forks."""
    _box_step(np.eye(3), np.array([5.0, 0.0, -5.0]), -np.ones(3), np.ones(3))


def bounded_least_squares(fun: Callable[[np.ndarray], np.ndarray], x0: Sequence[float],
                          lower: Sequence[float], upper: Sequence[float], *,
                          x_scale: Sequence[float] | None = None, max_iterations: int = 100,
                          ftol: float = 1e-8, xtol: float = 1e-8, gtol: float = 1e-8,
                          fun_many: Callable[[np.ndarray], np.ndarray] | None = None
                          ) -> Solution:
    """Minimise 1/2 ||fun(p)||^2 over the box [lower, upper] from ``x0`` (see the module).

    ``fun_many``: ``fun`` of several points at once, (k, n) -> (k, m), each row to the bit
    what ``fun`` gives it; the Jacobian's points then go in one call (`jacobian`)."""
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    x = np.asarray(x0, dtype=float).copy()
    n = len(x)
    if not (1 <= n <= 4 and lo.shape == hi.shape == x.shape):
        raise LeastSquaresError(f"bounded_least_squares: expected 1 to 4 parameters with one "
                                f"lower and upper bound each, found x0 {x.shape}, lower "
                                f"{lo.shape}, upper {hi.shape}")
    if np.any(lo >= hi) or np.any(x < lo) or np.any(x > hi):
        raise LeastSquaresError(f"bounded_least_squares: expected lower < upper and x0 inside "
                                f"the box, found lower {lo}, upper {hi}, x0 {x}")
    scale = np.ones(n) if x_scale is None else np.asarray(x_scale, dtype=float)
    r = np.asarray(fun(x), dtype=float)
    cost = 0.5 * float(np.sum(r * r))
    evaluations, lam, status = 1, None, 0
    jac = None  # J at x, None once x has moved
    for _ in range(max_iterations):
        jac = jacobian(fun, x, lo, hi, r, fun_many)
        evaluations += 2 * n
        a, g = gram(jac), project(jac, r)
        # first-order optimality: the gradient projected on the box
        projected = np.where((x <= lo) & (g > 0) | (x >= hi) & (g < 0), 0.0, g)
        if float(np.max(np.abs(projected))) < gtol:
            status = 1
            break
        if lam is None:
            lam = 1e-3 * float(np.max(np.diag(a) * scale * scale))
            lam = lam if lam > 0.0 else 1e-3
        nu, taken = 2.0, False
        while lam < 1e16:
            damped = a + np.diag(lam / (scale * scale))
            d = _box_step(damped, g, lo - x, hi - x)
            x_new = np.clip(x + d, lo, hi)
            r_new = np.asarray(fun(x_new), dtype=float)
            evaluations += 1
            cost_new = 0.5 * float(np.sum(r_new * r_new))
            predicted = -(smallmat.dot(g, d) + 0.5 * smallmat.dot(d, smallmat.matvec(a, d)))
            if cost_new < cost and predicted > 0.0:
                rho = (cost - cost_new) / predicted
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                taken = True
                break
            lam *= nu
            nu *= 2.0
        if not taken:  # no step lowers the cost: x is a minimum to rounding
            status = 2
            break
        step = float(np.sqrt(np.sum((x_new - x) ** 2)))
        decrease = cost - cost_new
        x, r, cost, jac = x_new, r_new, cost_new, None
        if decrease < ftol * cost:
            status = 2
            break
        if step < xtol * (xtol + float(np.sqrt(np.sum(x * x)))):
            status = 3
            break
    if jac is None:  # the last step moved x: the caller's covariance needs J there
        jac = jacobian(fun, x, lo, hi, r, fun_many)
        evaluations += 2 * n
    return Solution(x, r, jac, cost, status, evaluations)
