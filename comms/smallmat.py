"""Small dense linear algebra in a fixed order of operations: the same bits on every machine.

numpy's ``@``, ``dot`` and ``linalg`` (and numba's, which call the same
libraries) hand even a 2 x 2 product to OpenBLAS, which picks a kernel for the
CPU at run time (or as ``OPENBLAS_CORETYPE`` says). The kernels sum in
different orders, with or without fused multiply-adds, so the last bit of a
result depends on the machine; a filter or a learner that runs for minutes
then amplifies it into different estimates, plans and metrics for the same
seed. The onboard path's matrices are 2 x 2 to 5 x 5, where a library call
buys nothing, so it uses these instead:

* products: ``c_ij = sum_k a_ik b_kj`` summed over k in increasing order;
* Cholesky (Cholesky-Banachiewicz, row by row): for a symmetric positive
  definite A = L L^T,

      L_jj = sqrt(A_jj - sum_{k<j} L_jk^2),
      L_ij = (A_ij - sum_{k<j} L_ik L_jk) / L_jj     (i > j);

* solves by forward and back substitution on L; the inverse of an SPD matrix
  as L^-T L^-1 (column by column); log det A = 2 sum_j log L_jj.

Every sum runs in index order and every operation is a single IEEE-754
multiply, add, divide or square root, which round the same everywhere (numba
compiles them without fast-math, so nothing is reordered or fused). Each
function is plain Python on numpy arrays when called from Python and is
compiled into the numba kernels that call it (``register_jitable``), so the
compiled path and the reference path do the same arithmetic.

A matrix that is not positive definite raises ``np.linalg.LinAlgError`` as
numpy's ``cholesky`` does.
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable


@register_jitable
def dot(a, b) -> float:
    """sum_k a_k b_k of two vectors, in index order."""
    acc = 0.0
    for k in range(a.shape[0]):
        acc += a[k] * b[k]
    return acc


@register_jitable
def matmul(a, b):
    """A B of two 2-D arrays (m x n and n x p)."""
    m, n = a.shape
    p = b.shape[1]
    out = np.empty((m, p))
    for i in range(m):
        for j in range(p):
            acc = 0.0
            for k in range(n):
                acc += a[i, k] * b[k, j]
            out[i, j] = acc
    return out


@register_jitable
def matmul_bt(a, b):
    """A B^T of two 2-D arrays (m x n and p x n), without forming B^T."""
    m, n = a.shape
    p = b.shape[0]
    out = np.empty((m, p))
    for i in range(m):
        for j in range(p):
            acc = 0.0
            for k in range(n):
                acc += a[i, k] * b[j, k]
            out[i, j] = acc
    return out


@register_jitable
def matvec(a, x):
    """A x of a 2-D array and a vector."""
    m, n = a.shape
    out = np.empty(m)
    for i in range(m):
        acc = 0.0
        for k in range(n):
            acc += a[i, k] * x[k]
        out[i] = acc
    return out


def matvec_rows(a, xs):
    """``matvec(a, x)`` for every row x of ``xs`` (k x n), as the rows of a k x m array:
    the same operations in the same order, on columns of k values at once (from Python,
    k calls of `matvec` cost k times its element loop)."""
    m, n = a.shape
    out = np.empty((xs.shape[0], m))
    for i in range(m):
        acc = np.zeros(xs.shape[0])
        for k in range(n):
            acc += a[i, k] * xs[:, k]
        out[:, i] = acc
    return out


@register_jitable
def cholesky(a):
    """The lower factor L of a symmetric positive definite A = L L^T (A's lower half is read)."""
    low, ok = cholesky_checked(a)
    if not ok:
        raise np.linalg.LinAlgError("Matrix is not positive definite")
    return low


@register_jitable
def cholesky_checked(a):
    """`cholesky` that says instead of raising: (L, True), or (a partial L, False) when A is
    not positive definite (for compiled code, which cannot catch the error)."""
    n = a.shape[0]
    low = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            acc = a[i, j]
            for k in range(j):
                acc -= low[i, k] * low[j, k]
            if i == j:
                if not acc > 0.0:  # also NaN
                    return low, False
                low[i, i] = math.sqrt(acc)
            else:
                low[i, j] = acc / low[j, j]
    return low, True


@register_jitable
def solve_lower(low, b):
    """x with L x = b (forward substitution); b a vector."""
    n = low.shape[0]
    x = np.empty(n)
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= low[i, k] * x[k]
        x[i] = acc / low[i, i]
    return x


@register_jitable
def solve_upper_t(low, b):
    """x with L^T x = b (back substitution on the lower factor); b a vector."""
    n = low.shape[0]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for k in range(i + 1, n):
            acc -= low[k, i] * x[k]
        x[i] = acc / low[i, i]
    return x


@register_jitable
def cho_solve(low, b):
    """x with A x = b, given A's lower Cholesky factor; b a vector."""
    return solve_upper_t(low, solve_lower(low, b))


@register_jitable
def spd_inverse(a):
    """A^-1 of a symmetric positive definite A (`cho_inverse` of its Cholesky factor)."""
    return cho_inverse(cholesky(a))


@register_jitable
def cho_inverse(low):
    """A^-1 from A's lower Cholesky factor, column by column (symmetric to the bit: the upper
    half is the lower half's mirror)."""
    n = low.shape[0]
    inv = np.empty((n, n))
    e = np.zeros(n)
    for j in range(n):
        e[j] = 1.0
        col = cho_solve(low, e)
        e[j] = 0.0
        for i in range(n):
            inv[i, j] = col[i]
    for i in range(n):
        for j in range(i):
            inv[j, i] = inv[i, j]
    return inv


@register_jitable
def lu(a):
    """LU with partial pivoting of a square A (Doolittle, column by column, the largest
    |pivot| and the first of equals): (the factors packed in one array, the row order,
    the permutation's sign). A zero pivot raises ``np.linalg.LinAlgError`` (singular)."""
    n = a.shape[0]
    f = a.copy()
    order = np.arange(n)
    sign = 1.0
    for k in range(n):
        best = k
        for i in range(k + 1, n):
            if abs(f[i, k]) > abs(f[best, k]):
                best = i
        if f[best, k] == 0.0:
            raise np.linalg.LinAlgError("Singular matrix")
        if best != k:
            for j in range(n):
                f[k, j], f[best, j] = f[best, j], f[k, j]
            order[k], order[best] = order[best], order[k]
            sign = -sign
        for i in range(k + 1, n):
            f[i, k] /= f[k, k]
            for j in range(k + 1, n):
                f[i, j] -= f[i, k] * f[k, j]
    return f, order, sign


@register_jitable
def lu_solve(f, order, b):
    """x with A x = b from `lu`'s factors; b a vector."""
    n = f.shape[0]
    y = np.empty(n)
    for i in range(n):
        acc = b[order[i]]
        for k in range(i):
            acc -= f[i, k] * y[k]
        y[i] = acc
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= f[i, k] * y[k]
        y[i] = acc / f[i, i]
    return y


@register_jitable
def inverse(a):
    """A^-1 of a square A through `lu`, column by column."""
    n = a.shape[0]
    f, order, _sign = lu(a)
    inv = np.empty((n, n))
    e = np.zeros(n)
    for j in range(n):
        e[j] = 1.0
        col = lu_solve(f, order, e)
        e[j] = 0.0
        for i in range(n):
            inv[i, j] = col[i]
    return inv


@register_jitable
def abs_det(a) -> float:
    """|det A| through `lu` (0 for a singular A)."""
    try:
        f, _order, _sign = lu(a)
    except np.linalg.LinAlgError:
        return 0.0
    acc = 1.0
    for i in range(a.shape[0]):
        acc *= abs(f[i, i])
    return acc


@register_jitable
def logdet_from_cholesky(low) -> float:
    """log det A = 2 sum_j log L_jj."""
    acc = 0.0
    for j in range(low.shape[0]):
        acc += math.log(low[j, j])
    return 2.0 * acc


def _sym3_adjugate(upper):
    """The adjugate's upper triangle (adj00, adj01, adj02, adj11, adj12, adj22), the
    determinant and c00 of a stack of symmetric 3 x 3 matrices given by their upper
    triangles (B, 6), elementwise."""
    c = np.asarray(upper, dtype=float)
    a, b, cc, d, f, g = (c[:, k] for k in range(6))  # [[a b cc] [b d f] [cc f g]]
    adj00, adj01, adj02 = d * g - f * f, cc * f - b * g, b * f - cc * d
    adj11, adj12, adj22 = a * g - cc * cc, b * cc - a * f, a * d - b * b
    det = a * adj00 + b * adj01 + cc * adj02
    return (adj00, adj01, adj02, adj11, adj12, adj22), det, a


def sym3_inverse_quadratic(upper, vec) -> np.ndarray:
    """e^T C^-1 e for a stack of symmetric 3 x 3 matrices C, each given by its upper triangle
    (c00, c01, c02, c11, c12, c22), shape (B, 6), and vectors e, (B, 3): in closed form,
    e^T adj(C) e / det C, elementwise over the stack (numpy's elementwise operations round
    the same on every machine; a batched ``np.linalg.solve`` is LAPACK's). inf where
    det C = 0."""
    (adj00, adj01, adj02, adj11, adj12, adj22), det, _ = _sym3_adjugate(upper)
    e = np.asarray(vec, dtype=float)
    x, y, z = e[:, 0], e[:, 1], e[:, 2]
    quad = (x * x * adj00 + y * y * adj11 + z * z * adj22
            + 2.0 * (x * y * adj01 + x * z * adj02 + y * z * adj12))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = quad / det
    out[det == 0.0] = math.inf
    return out


def sym3_solve(upper, vec) -> np.ndarray:
    """C^-1 e for a stack of symmetric positive definite 3 x 3 matrices C, each given by
    its upper triangle (c00, c01, c02, c11, c12, c22), shape (B, 6), and vectors e,
    (B, 3): adj(C) e / det C, elementwise over the stack (as `sym3_inverse_quadratic`).
    inf in the rows whose C is not positive definite (a leading minor <= 0)."""
    (adj00, adj01, adj02, adj11, adj12, adj22), det, a = _sym3_adjugate(upper)
    e = np.asarray(vec, dtype=float)
    x, y, z = e[:, 0], e[:, 1], e[:, 2]
    out = np.stack([x * adj00 + y * adj01 + z * adj02, x * adj01 + y * adj11 + z * adj12,
                    x * adj02 + y * adj12 + z * adj22], axis=1)
    definite = (a > 0.0) & (adj22 > 0.0) & (det > 0.0)  # Sylvester's criterion
    with np.errstate(divide="ignore", invalid="ignore"):
        out = out / det[:, None]
    out[~definite] = math.inf
    return out
