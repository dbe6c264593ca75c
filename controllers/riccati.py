"""The algebraic Riccati equations and the LQR gains, in a fixed order (docs/models.md 8.1,
8.4 and section 10): what the formation's followers fly with is the same on every machine.

Continuous (`lqr_gain`, `care`):

    A^T P + P A + Q - P B R^-1 B^T P = 0,     K = R^-1 B^T P

solved by the matrix sign function of the Hamiltonian. Discrete (`dlqr_gain`, `dare`),
for the plant as the companion samples it, x+ = A x + B u:

    P = A^T P A - A^T P B (R + B^T P B)^-1 B^T P A + Q,     K = (R + B^T P B)^-1 B^T P A

solved by structure-preserving doubling. Every product and solve is `comms.smallmat`'s;
scipy's ``solve_continuous_are`` and ``solve_discrete_are`` (LAPACK) agree to 1e-9
(tested) but not to the bit across CPUs.
"""

from __future__ import annotations

import numpy as np

from comms import smallmat


class CooperativeError(ValueError):
    """A graph or a design that is ill-posed; the message says what was expected (raised
    here and by `controllers.cooperative`, which exports it)."""


def lqr_gain(a: np.ndarray, b: np.ndarray, q: np.ndarray,
             r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K = R^-1 B^T P and P, from A^T P + P A + Q - P B R^-1 B^T P = 0."""
    a, b, q, r, r_inv_bt = _design_inputs("lqr_gain", a, b, q, r)
    p = care(a, smallmat.matmul(b, r_inv_bt), q)
    return smallmat.matmul(r_inv_bt, p), p


def dlqr_gain(a: np.ndarray, b: np.ndarray, q: np.ndarray,
              r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K = (R + B^T P B)^-1 B^T P A and P, from the discrete algebraic Riccati equation of
    x+ = A x + B u with the stage cost x^T Q x + u^T R u (u = -K x is optimal)."""
    a, b, q, r, r_inv_bt = _design_inputs("dlqr_gain", a, b, q, r)
    p = dare(a, smallmat.matmul(b, r_inv_bt), q)
    bt_p = smallmat.matmul(np.ascontiguousarray(b.T), p)
    s = r + smallmat.matmul(bt_p, b)
    s_chol = smallmat.cholesky(0.5 * (s + s.T))
    bt_p_a = smallmat.matmul(bt_p, a)
    k = np.stack([smallmat.cho_solve(s_chol, col) for col in bt_p_a.T], axis=1)
    return k, p


def _design_inputs(caller: str, a, b, q, r) -> tuple[np.ndarray, ...]:
    """A, B, Q, R as 2-D float arrays of matching shapes, the weights checked, and R^-1 B^T
    (fixed order): what both Riccati designs start from."""
    a, b, q, r = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (a, b, q, r))
    n, m = b.shape
    for name, mat, shape in (("A", a, (n, n)), ("Q", q, (n, n)), ("R", r, (m, m))):
        if mat.shape != shape:
            raise CooperativeError(f"{caller}: expected {name} of shape {shape} (B is "
                                   f"{b.shape}), found {mat.shape}")
    _check_weights(q, r)
    r_chol = smallmat.cholesky(0.5 * (r + r.T))
    r_inv_bt = np.stack([smallmat.cho_solve(r_chol, col) for col in b], axis=1)
    return a, b, q, r, r_inv_bt


def dare(a: np.ndarray, g: np.ndarray, q: np.ndarray, *, tol: float = 1e-14,
         max_iterations: int = 100) -> np.ndarray:
    """The stabilising P of P = A^T P (I + G P)^-1 A + Q (G = B R^-1 B^T: the DARE of
    `dlqr_gain` by the matrix inversion lemma), by structure-preserving doubling (Chu, Fan,
    Lin and Wang 2004): from A_0 = A, G_0 = G, H_0 = Q,

        W = I + G_k H_k,   A_k+1 = A_k W^-1 A_k,   G_k+1 = G_k + A_k W^-1 G_k A_k^T,
        H_k+1 = H_k + A_k^T H_k W^-1 A_k,

    H_k converges quadratically to P when (A, B) is stabilisable and (A, Q) detectable
    (A_k = (A - B K)^(2^k) goes to 0). Only products and LU solves: `comms.smallmat`'s
    fixed order, as `care`."""
    n = a.shape[0]
    eye = np.eye(n)
    ak, gk, hk = a.copy(), g.copy(), q.copy()
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # diverging: judged below
            for _ in range(max_iterations):
                f, order, _sign = smallmat.lu(eye + smallmat.matmul(gk, hk))
                w_inv_a = np.stack([smallmat.lu_solve(f, order, col) for col in ak.T], axis=1)
                w_inv_g = np.stack([smallmat.lu_solve(f, order, col) for col in gk.T], axis=1)
                nxt_h = hk + smallmat.matmul(smallmat.matmul(np.ascontiguousarray(ak.T), hk),
                                             w_inv_a)
                gk = gk + smallmat.matmul(smallmat.matmul(ak, w_inv_g), np.ascontiguousarray(ak.T))
                ak = smallmat.matmul(ak, w_inv_a)
                change = np.abs(nxt_h - hk).sum(axis=0).max()
                hk = nxt_h
                if change <= tol * np.abs(hk).sum(axis=0).max():
                    break
            else:
                raise np.linalg.LinAlgError("the doubling iteration did not converge")
    except (np.linalg.LinAlgError, ZeroDivisionError, OverflowError) as exc:
        raise CooperativeError(f"dlqr_gain: expected (A, B) stabilisable and (A, Q) "
                               f"detectable, found no stabilising Riccati solution ({exc})"
                               ) from None
    p = 0.5 * (hk + hk.T)
    f, order, _sign = smallmat.lu(eye + smallmat.matmul(g, p))
    closed = np.stack([smallmat.lu_solve(f, order, col) for col in a.T], axis=1)
    residual = smallmat.matmul(smallmat.matmul(np.ascontiguousarray(a.T), p), closed) + q - p
    scale = max(1.0, float(np.abs(q).max()), float(np.abs(p).max()))
    if (not np.isfinite(p).all() or not _schur(closed)
            or np.abs(residual).max() > 1e-8 * scale):
        raise CooperativeError("dlqr_gain: expected (A, B) stabilisable and (A, Q) "
                               "detectable, found no stabilising Riccati solution")
    return p


def _schur(m: np.ndarray) -> bool:
    """Every eigenvalue of m inside the unit circle (a check, as `_hurwitz`)."""
    return bool(np.abs(np.linalg.eigvals(m)).max() < 1)


def _check_weights(q: np.ndarray, r: np.ndarray) -> None:
    """R positive definite and Q positive semi-definite, or a CooperativeError (a check:
    LAPACK's eigenvalues decide only whether to go on)."""
    if np.any(np.linalg.eigvalsh(0.5 * (r + r.T)) <= 0):
        raise CooperativeError("lqr_gain: expected R positive definite, found an eigenvalue <= 0")
    if np.any(np.linalg.eigvalsh(0.5 * (q + q.T)) < -1e-12):
        raise CooperativeError("lqr_gain: expected Q positive semi-definite, found a negative "
                               "eigenvalue")


def _hurwitz(m: np.ndarray) -> bool:
    """Every eigenvalue of m in the open left half-plane (a check, as `_check_weights`)."""
    return bool(np.linalg.eigvals(m).real.max() < 0)


def care(a: np.ndarray, g: np.ndarray, q: np.ndarray, *, tol: float = 1e-13,
         max_iterations: int = 100) -> np.ndarray:
    """The stabilising P of A^T P + P A - P G P + Q = 0 (G = B R^-1 B^T), by the matrix sign
    function of the Hamiltonian (Roberts 1971; Byers 1987, determinant scaling):

        H = [[A, -G], [-Q, -A^T]],   Z <- (c Z + (c Z)^-1) / 2,   c = |det Z|^(-1 / 2n),

    from Z = H to W = sign(H); [I; P] spans H's stable subspace, the null space of W + I,
    so [W12; W22 + I] P = -[W11 + I; W21], solved in the least-squares sense. Every step
    is `comms.smallmat`'s fixed-order arithmetic, so a design is the same bits on every
    machine (scipy's ``solve_continuous_are`` runs in LAPACK and BLAS, whose kernels round
    differently on different CPUs: measured, formation5's gains differed in the last
    bit between OpenBLAS's SkylakeX and Haswell kernels)."""
    n = a.shape[0]
    z = np.block([[a, -g], [-q, -a.T]])
    try:
        for _ in range(max_iterations):
            c = smallmat.abs_det(z) ** (-1.0 / (2 * n))
            nxt = 0.5 * (c * z + smallmat.inverse(c * z))
            change = np.abs(nxt - z).sum(axis=0).max()
            z = nxt
            if change <= tol * np.abs(z).sum(axis=0).max():
                break
        else:
            raise np.linalg.LinAlgError("the sign iteration did not converge")
        eye = np.eye(n)
        m = np.vstack([z[:n, n:], z[n:, n:] + eye])
        rhs = -np.vstack([z[:n, :n] + eye, z[n:, :n]])
        normal = smallmat.matmul(m.T, m)
        f, order, _sign = smallmat.lu(normal)
        mt_rhs = smallmat.matmul(m.T, rhs)
        p = np.stack([smallmat.lu_solve(f, order, col) for col in mt_rhs.T], axis=1)
    except (np.linalg.LinAlgError, ZeroDivisionError, OverflowError) as exc:
        raise CooperativeError(f"lqr_gain: expected (A, B) stabilisable and (A, Q) "
                               f"detectable, found no stabilising Riccati solution ({exc})"
                               ) from None
    p = 0.5 * (p + p.T)
    closed = a - smallmat.matmul(g, p)
    residual = smallmat.matmul(a.T, p) + smallmat.matmul(p, a) - smallmat.matmul(
        p, smallmat.matmul(g, p)) + q
    scale = max(1.0, float(np.abs(q).max()), float(np.abs(p).max()))
    if (not np.isfinite(p).all() or not _hurwitz(closed)
            or np.abs(residual).max() > 1e-8 * scale):
        raise CooperativeError("lqr_gain: expected (A, B) stabilisable and (A, Q) detectable, "
                               "found no stabilising Riccati solution")
    return p


def r_inv_bt_p(r: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """R^-1 B^T P in a fixed order (`comms.smallmat`; R symmetric positive definite)."""
    low = smallmat.cholesky(np.atleast_2d(0.5 * (r + r.T)))
    bt_p = smallmat.matmul(np.ascontiguousarray(b.T), p)
    return np.stack([smallmat.cho_solve(low, col) for col in bt_p.T], axis=1)
