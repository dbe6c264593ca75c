"""Eigenvalues of small matrices in a fixed order of operations: the same bits on every machine.

``np.linalg.eigh`` and ``eigvals`` are LAPACK's, whose BLAS calls round
differently on different CPUs (see `comms.smallmat`). Two problems reach the
outputs: the Gauss points of MPCM (`estimators.mpcm`, Golub-Welsch: a symmetric
tridiagonal matrix, `tridiagonal_eigen`) and the live graph's L + G
(`controllers.cooperative.margins`: a small general matrix, `eigvals`). Both are
the classic EISPACK algorithms on Python floats, every operation one IEEE-754
operation in a fixed order.
"""

from __future__ import annotations

import math

import numpy as np


def _pythag(a: float, b: float) -> float:
    """sqrt(a^2 + b^2) without overflow or underflow."""
    a, b = abs(a), abs(b)
    if a > b:
        return a * math.sqrt(1.0 + (b / a) ** 2)
    return 0.0 if b == 0.0 else b * math.sqrt(1.0 + (a / b) ** 2)


def tridiagonal_eigen(diagonal, off_diagonal, max_sweeps: int = 60):
    """Eigenvalues (ascending) of the symmetric tridiagonal matrix with ``diagonal`` (n) and
    ``off_diagonal`` (n - 1), and the first component of each unit eigenvector.

    The implicit QL algorithm with Wilkinson shifts (EISPACK's ``imtql2``; Press et al.,
    Numerical Recipes, section 11.3, ``tqli``), on Python floats: every operation is one
    IEEE-754 operation in a fixed order, so the Gauss points are the same bits on every
    machine (``np.linalg.eigh`` hands even a 3 x 3 matrix to LAPACK and BLAS, whose
    kernels round differently on different CPUs). Golub-Welsch needs only the first row
    of the eigenvectors, so only that row of the accumulated rotations is kept.
    """
    d = [float(v) for v in diagonal]
    n = len(d)
    e = [float(v) for v in off_diagonal] + [0.0]
    z = [1.0] + [0.0] * (n - 1)  # the first row of the accumulated rotations
    eps = np.finfo(float).eps
    for low in range(n):
        for sweep in range(max_sweeps + 1):
            m = low
            while m < n - 1 and abs(e[m]) > eps * (abs(d[m]) + abs(d[m + 1])):
                m += 1
            if m == low:
                break
            if sweep == max_sweeps:
                raise np.linalg.LinAlgError(f"tridiagonal_eigen: no convergence in {max_sweeps} "
                                            f"sweeps (diagonal {d}, off-diagonal {e[:-1]})")
            g = (d[low + 1] - d[low]) / (2.0 * e[low])
            r = _pythag(g, 1.0)
            g = d[m] - d[low] + e[low] / (g + math.copysign(r, g))
            s = c = 1.0
            p = 0.0
            i = m - 1
            while i >= low:
                f, b = s * e[i], c * e[i]
                r = _pythag(f, g)
                e[i + 1] = r
                if r == 0.0:  # underflow: deflate and start again
                    d[i + 1] -= p
                    e[m] = 0.0
                    break
                s, c = f / r, g / r
                g = d[i + 1] - p
                r = (d[i] - g) * s + 2.0 * c * b
                p = s * r
                d[i + 1] = g + p
                g = c * r - b
                z[i], z[i + 1] = c * z[i] - s * z[i + 1], s * z[i] + c * z[i + 1]
                i -= 1
            if r == 0.0 and i >= low:
                continue
            d[low] -= p
            e[low] = g
            e[m] = 0.0
    order = sorted(range(n), key=lambda k: d[k])
    return np.array([d[k] for k in order]), np.array([z[k] for k in order])


def eigvals(a) -> np.ndarray:
    """The eigenvalues of a small real square matrix (complex, in no particular order), in a
    fixed order of operations: reduction to upper Hessenberg form by stabilised elementary
    similarity transforms, then the shifted QR algorithm with Francis double steps (EISPACK's
    ``elmhes`` and ``hqr``; Press et al., Numerical Recipes, 2nd ed., sections 11.5-11.6),
    on Python floats. ``np.linalg.eigvals`` is LAPACK's ``dgeev``, whose BLAS calls round
    differently on different CPUs. For the graph matrices of a formation (tens of agents)."""
    m = np.array(a, dtype=float)
    n = m.shape[0]
    if m.shape != (n, n):
        raise ValueError(f"eigvals: expected a square matrix, found shape {m.shape}")
    # 1-based, as the references write it: row and column 0 unused
    h = [[0.0] * (n + 1)] + [[0.0] + [float(v) for v in row] for row in m]
    _elmhes(h, n)
    for i in range(3, n + 1):  # the multipliers elmhes leaves below the subdiagonal
        for j in range(1, i - 1):
            h[i][j] = 0.0
    wr, wi = _hqr(h, n)
    return np.array([complex(wr[i], wi[i]) for i in range(1, n + 1)])


def _elmhes(a: list[list[float]], n: int) -> None:
    for m in range(2, n):
        x, i = 0.0, m
        for j in range(m, n + 1):
            if abs(a[j][m - 1]) > abs(x):
                x, i = a[j][m - 1], j
        if i != m:
            for j in range(m - 1, n + 1):
                a[i][j], a[m][j] = a[m][j], a[i][j]
            for j in range(1, n + 1):
                a[j][i], a[j][m] = a[j][m], a[j][i]
        if x != 0.0:
            for i in range(m + 1, n + 1):
                y = a[i][m - 1]
                if y != 0.0:
                    y /= x
                    a[i][m - 1] = y
                    for j in range(m, n + 1):
                        a[i][j] -= y * a[m][j]
                    for j in range(1, n + 1):
                        a[j][m] += y * a[j][i]


def _hqr(a: list[list[float]], n: int, max_iterations: int | None = None):
    if max_iterations is None:  # per eigenvalue; clusters near one value need many
        max_iterations = max(60, 30 * n)  # (the sampled formation loop at dt = 1 ms: 300)
    wr, wi = [0.0] * (n + 1), [0.0] * (n + 1)
    anorm = sum(abs(a[i][j]) for i in range(1, n + 1) for j in range(max(i - 1, 1), n + 1))
    nn, t = n, 0.0
    while nn >= 1:
        its = 0
        while True:
            l = nn  # noqa: E741 (the references' name)
            while l >= 2:
                s = abs(a[l - 1][l - 1]) + abs(a[l][l])
                if s == 0.0:
                    s = anorm
                if abs(a[l][l - 1]) + s == s:
                    a[l][l - 1] = 0.0
                    break
                l -= 1  # noqa: E741
            x = a[nn][nn]
            if l == nn:  # one root found
                wr[nn], wi[nn] = x + t, 0.0
                nn -= 1
            else:
                y = a[nn - 1][nn - 1]
                w = a[nn][nn - 1] * a[nn - 1][nn]
                if l == nn - 1:  # two roots found
                    p = 0.5 * (y - x)
                    q = p * p + w
                    z = math.sqrt(abs(q))
                    x += t
                    if q >= 0.0:
                        z = p + math.copysign(z, p)
                        wr[nn - 1] = wr[nn] = x + z
                        if z != 0.0:
                            wr[nn] = x - w / z
                        wi[nn - 1] = wi[nn] = 0.0
                    else:
                        wr[nn - 1] = wr[nn] = x + p
                        wi[nn - 1], wi[nn] = -z, z
                    nn -= 2
                else:
                    if its == max_iterations:
                        raise np.linalg.LinAlgError("eigvals: no convergence")
                    if its in (10, 20):  # exceptional shift
                        t += x
                        for i in range(1, nn + 1):
                            a[i][i] -= x
                        s = abs(a[nn][nn - 1]) + abs(a[nn - 1][nn - 2])
                        y = x = 0.75 * s
                        w = -0.4375 * s * s
                    its += 1
                    _francis_step(a, l, nn, x, y, w)
            if not l < nn - 1:
                break
    return wr, wi


def _francis_step(a: list[list[float]], l: int, nn: int, x: float, y: float,  # noqa: E741
                  w: float) -> None:
    """One double-shift QR step on rows and columns l..nn (Numerical Recipes' ``hqr``)."""
    m = nn - 2
    while m >= l:
        z = a[m][m]
        r, s = x - z, y - z
        p = (r * s - w) / a[m + 1][m] + a[m][m + 1]
        q = a[m + 1][m + 1] - z - r - s
        r = a[m + 2][m + 1]
        s = abs(p) + abs(q) + abs(r)
        p, q, r = p / s, q / s, r / s
        if m == l:
            break
        u = abs(a[m][m - 1]) * (abs(q) + abs(r))
        v = abs(p) * (abs(a[m - 1][m - 1]) + abs(z) + abs(a[m + 1][m + 1]))
        if u + v == v:
            break
        m -= 1
    for i in range(m + 2, nn + 1):
        a[i][i - 2] = 0.0
        if i != m + 2:
            a[i][i - 3] = 0.0
    for k in range(m, nn):
        if k != m:
            p, q = a[k][k - 1], a[k + 1][k - 1]
            r = a[k + 2][k - 1] if k != nn - 1 else 0.0
            x = abs(p) + abs(q) + abs(r)
            if x != 0.0:
                p, q, r = p / x, q / x, r / x
        s = math.copysign(math.sqrt(p * p + q * q + r * r), p)
        if s == 0.0:
            continue
        if k == m:
            if l != m:
                a[k][k - 1] = -a[k][k - 1]
        else:
            a[k][k - 1] = -s * x
        p += s
        x, y, z = p / s, q / s, r / s
        q, r = q / p, r / p
        for j in range(k, nn + 1):
            p = a[k][j] + q * a[k + 1][j]
            if k != nn - 1:
                p += r * a[k + 2][j]
                a[k + 2][j] -= p * z
            a[k + 1][j] -= p * y
            a[k][j] -= p * x
        for i in range(l, min(nn, k + 3) + 1):
            p = x * a[i][k] + y * a[i][k + 1]
            if k != nn - 1:
                p += z * a[i][k + 2]
                a[i][k + 2] -= p * r
            a[i][k + 1] -= p * q
            a[i][k] -= p
