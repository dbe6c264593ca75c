"""Multivariate probabilistic collocation (MPCM), docs/models.md section 4: a public library API.

For independent inputs a_1..a_m with densities f_p, the n_p collocation points
of input p are the roots of its orthonormal polynomial h_p^{n_p} (three-term
Stieltjes recurrence for the inner product ``<u, w> = int u w f_p``). A map G
evaluated on the tensor grid of points (prod n_p runs) defines the reduced map

    G'(a) = sum_{q_p < n_p} b_q prod_p h_p^{q_p}(a_p),

whose mean ``b_0`` equals E[G] exactly when G is a polynomial of degree at most
2 n_p - 1 in each a_p; its variance is ``sum_{q != 0} b_q^2``.

The points and weights are those of Gauss quadrature for f_p (Golub-Welsch:
eigen-decomposition of the Jacobi matrix of the recurrence), and the
coefficients follow from the discrete orthogonality of Gauss quadrature,
``b_q = sum_k w_k G(a_k) prod_p h_p^{q_p}(a_{k,p})``, which solves the square
system ``Gamma b = G(points)`` exactly.

    grid = collocate([Uniform(10.0, 15.0), Normal(0.0, 0.01)], degrees=[2, 3])
    res = grid.expect(lambda a: a[:, 0] * np.cos(a[:, 1]))
    res.mean, res.variance, res.coefficients
"""

from __future__ import annotations

import abc
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import special

from comms.eigen import tridiagonal_eigen


class MpcmError(ValueError):
    """A degenerate input or a request the inputs cannot support."""


def _check_degree(n: int) -> None:
    if not isinstance(n, int | np.integer) or n < 1:
        raise MpcmError(f"degree: expected an integer >= 1 (points of the input), found {n!r}")


class Input(abc.ABC):
    """An uncertain input: its recurrence coefficients define everything else."""

    @abc.abstractmethod
    def recurrence(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """alpha_0..alpha_{n-1} and beta_0..beta_{n-1} (beta_0 = mass, here 1) of the monic
        orthogonal polynomials: p_{k+1} = (x - alpha_k) p_k - beta_k p_{k-1}."""

    def nodes_weights(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Gauss points and weights (summing to 1) by Golub-Welsch: the eigenvalues of the
        Jacobi matrix (alpha on the diagonal, sqrt(beta_k) beside it) and the squared first
        components of its unit eigenvectors (`comms.eigen.tridiagonal_eigen`)."""
        _check_degree(n)
        alpha, beta = self.recurrence(n)
        try:
            nodes, first = tridiagonal_eigen(alpha, np.sqrt(beta[1:]))
        except np.linalg.LinAlgError as exc:
            raise MpcmError(f"nodes_weights: {exc}") from None
        return nodes, first**2

    def orthonormal(self, x: np.ndarray, n: int) -> np.ndarray:
        """h^0..h^{n-1} at x, shaped (len(x), n), orthonormal under this input's density."""
        alpha, beta = self.recurrence(max(n, 1))
        x = np.asarray(x, dtype=float)
        h = np.zeros((len(x), n))
        h[:, 0] = 1.0
        if n > 1:
            h[:, 1] = (x - alpha[0]) / math.sqrt(beta[1])
        for k in range(1, n - 1):
            h[:, k + 1] = ((x - alpha[k]) * h[:, k] - math.sqrt(beta[k]) * h[:, k - 1]) \
                / math.sqrt(beta[k + 1])
        return h


@dataclass(frozen=True)
class Uniform(Input):
    low: float
    high: float

    def __post_init__(self):
        if not self.high > self.low:
            raise MpcmError(f"Uniform: expected low < high, found low={self.low}, "
                            f"high={self.high} (zero variance)")

    def recurrence(self, n):
        k = np.arange(n, dtype=float)
        half = (self.high - self.low) / 2.0
        beta = np.where(k == 0, 1.0, half**2 * k**2 / (4.0 * k**2 - 1.0))
        return np.full(n, (self.low + self.high) / 2.0), beta

    def nodes_weights(self, n):  # Legendre, exact fast path
        _check_degree(n)
        x, w = special.roots_legendre(n)
        half = (self.high - self.low) / 2.0
        return self.low + half * (x + 1.0), w / 2.0


@dataclass(frozen=True)
class Normal(Input):
    mean: float
    std: float

    def __post_init__(self):
        if not self.std > 0:
            raise MpcmError(f"Normal: expected std > 0, found {self.std} (zero variance)")

    def recurrence(self, n):
        k = np.arange(n, dtype=float)
        return np.full(n, float(self.mean)), np.where(k == 0, 1.0, self.std**2 * k)

    def nodes_weights(self, n):  # probabilists' Hermite, exact fast path
        _check_degree(n)
        x, w = special.roots_hermitenorm(n)
        return self.mean + self.std * x, w / w.sum()


@dataclass(frozen=True)
class Exponential(Input):
    rate: float  # mean 1 / rate

    def __post_init__(self):
        if not self.rate > 0:
            raise MpcmError(f"Exponential: expected rate > 0, found {self.rate}")

    def recurrence(self, n):
        k = np.arange(n, dtype=float)
        scale = 1.0 / self.rate
        return scale * (2.0 * k + 1.0), np.where(k == 0, 1.0, (scale * k) ** 2)

    def nodes_weights(self, n):  # Laguerre, exact fast path
        _check_degree(n)
        x, w = special.roots_laguerre(n)
        return x / self.rate, w / w.sum()


def _adaptive_pieces(pdf, lo: float, hi: float, breakpoints: tuple[float, ...],
                     n: int, rel: float = 1e-14, max_pieces: int = 20_000) -> np.ndarray:
    """(k, 2) subintervals on which an ``n``-point Gauss-Legendre rule integrates ``pdf``
    to ``rel`` of its mass: a piece is halved while its rule and the sum of its halves'
    disagree. Where the pdf is smooth the first split agrees to rounding; around a kink
    or a jump the pieces shrink geometrically (down to 1e-13 of the support, which
    bounds a jump's error), so no one has to say where they are."""
    x, w = special.roots_legendre(n)

    def rule(a: float, b: float) -> float:
        t = a + (b - a) * (x + 1.0) / 2.0
        return (b - a) / 2.0 * float(w @ np.asarray(pdf(t), dtype=float))

    edges = sorted({lo, hi, *breakpoints})
    work = [(a, b, rule(a, b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    tol = rel * max(abs(sum(v for _, _, v in work)), np.finfo(float).tiny)
    floor = 1e-13 * (hi - lo)
    done: list[tuple[float, float]] = []
    while work:
        a, b, whole = work.pop()
        m = 0.5 * (a + b)
        left, right = rule(a, m), rule(m, b)
        if abs(left + right - whole) <= tol or b - a <= floor \
                or len(done) + len(work) >= max_pieces:
            done += [(a, m), (m, b)]
        else:
            work += [(a, m, left), (m, b, right)]
    return np.array(done)


class Density(Input):
    """Any density on a finite interval (need not be normalised), or one given by moments.

    The recurrence comes from the Stieltjes procedure, whose inner products are
    sums over a composite Gauss-Legendre rule of ``points_per_piece`` points a
    piece, exact for the pdf's polynomial moments wherever the pdf is smooth. The
    pieces are found by adaptive bisection (`_adaptive_pieces`): it halves around
    kinks and jumps (a triangular or trapezoidal pdf, a normal cut off inside the
    support) until they no longer matter, so the pdf need not be smooth and
    nobody has to say where it is not. (scipy's ``quad`` gets the pdf's integral
    right with far fewer pieces, by extrapolation, but its pieces do not isolate
    a kink, and the moments need the pieces.) ``breakpoints`` (optional) are
    split at from the start, which saves the search.
    """

    def __init__(self, pdf: Callable[[np.ndarray], np.ndarray] | None,
                 support: tuple[float, float] | None, *, breakpoints: Sequence[float] = (),
                 points_per_piece: int = 24, _moments: Sequence[float] | None = None) -> None:
        self._moments = None if _moments is None else np.asarray(_moments, dtype=float)
        if self._moments is not None:
            return
        lo, hi = support
        if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
            raise MpcmError(f"Density: expected a finite support (low < high), found {support}")
        pieces = _adaptive_pieces(pdf, lo, hi, tuple(b for b in breakpoints if lo < b < hi),
                                  points_per_piece)
        x, w = special.roots_legendre(points_per_piece)
        a, b = pieces[:, :1], pieces[:, 1:]
        self._x = (a + (b - a) * (x + 1.0) / 2.0).ravel()
        weights = ((b - a) / 2.0 * w).ravel()
        values = np.asarray(pdf(self._x), dtype=float)
        if np.any(values < 0) or not np.isfinite(values).all():
            raise MpcmError("Density: the pdf must be finite and non-negative on its support")
        f = values * weights
        mass = f.sum()
        if not mass > 0:
            raise MpcmError("Density: the pdf has no mass on its support")
        self._w = f / mass
        mean = float(np.sum(self._w * self._x))
        if not float(np.sum(self._w * (self._x - mean) ** 2)) > 1e-24 * max(1.0, (hi - lo) ** 2):
            raise MpcmError("Density: all the mass sits at one point (zero variance)")

    @classmethod
    def from_moments(cls, moments: Sequence[float]) -> Density:
        """An input known by its raw moments m_0 (the mass), m_1, m_2, ..."""
        m = np.asarray(moments, dtype=float)
        if len(m) < 3:
            raise MpcmError(f"Density.from_moments: expected at least 3 moments "
                            f"(m_0, m_1, m_2), found {len(m)}")
        if not m[0] > 0:
            raise MpcmError(f"Density.from_moments: expected m_0 > 0, found {m[0]}")
        return cls(None, None, _moments=m / m[0])

    def recurrence(self, n):
        if self._moments is not None:
            return self._from_moments(n)
        alpha, beta = np.zeros(n), np.zeros(n)
        beta[0] = 1.0
        p_prev, p = np.zeros_like(self._x), np.ones_like(self._x)
        norm = 1.0
        for k in range(n):
            alpha[k] = np.sum(self._w * self._x * p * p) / norm
            if k + 1 < n:
                p_next = (self._x - alpha[k]) * p - (beta[k] if k else 0.0) * p_prev
                new_norm = np.sum(self._w * p_next * p_next)
                beta[k + 1] = new_norm / norm
                p_prev, p, norm = p, p_next, new_norm
        return alpha, beta

    def _from_moments(self, n):
        """Golub-Welsch from moments: Cholesky of the (n+1) x (n+1) Hankel matrix."""
        need = 2 * n + 1
        if len(self._moments) < need:
            raise MpcmError(f"Density.from_moments: {n} points need the moments m_0..m_{2 * n} "
                            f"({need} values), found {len(self._moments)}")
        hankel = np.array([[self._moments[i + j] for j in range(n + 1)] for i in range(n + 1)])
        try:
            r = np.linalg.cholesky(hankel).T
        except np.linalg.LinAlgError:
            raise MpcmError("Density.from_moments: the moments are not those of a density with "
                            f"at least {n + 1} points of support (degenerate)") from None
        alpha, beta = np.zeros(n), np.ones(n)
        for k in range(n):
            alpha[k] = r[k, k + 1] / r[k, k] - (r[k - 1, k] / r[k - 1, k - 1] if k else 0.0)
            if k + 1 < n:
                beta[k + 1] = (r[k + 1, k + 1] / r[k, k]) ** 2
        return alpha, beta


@dataclass(frozen=True)
class Expectation:
    mean: np.ndarray | float
    variance: np.ndarray | float
    coefficients: np.ndarray  # (prod n_p, *output shape), b_q in `multi_indices` order
    multi_indices: np.ndarray  # (prod n_p, m)

    @property
    def covariance(self) -> np.ndarray:
        """For vector outputs: sum_{q != 0} b_q b_q^T."""
        b = self.coefficients[1:].reshape(len(self.coefficients) - 1, -1)
        return b.T @ b


@dataclass(frozen=True)
class Grid:
    inputs: tuple[Input, ...]
    degrees: tuple[int, ...]
    points: np.ndarray  # (prod n_p, m)
    weights: np.ndarray  # (prod n_p,)
    basis: np.ndarray  # (prod n_p, prod n_p): [k, q] = prod_p h_p^{q_p}(a_{k,p})
    multi_indices: np.ndarray

    def expect(self, func: Callable[[np.ndarray], np.ndarray]) -> Expectation:
        """Mean, variance and reduced-map coefficients of ``func`` over the inputs.

        ``func`` takes all collocation points at once, (n_points, m), and returns
        (n_points, ...): scalars, vectors or matrices per point.
        """
        values = np.asarray(func(self.points), dtype=float)
        if values.shape[0] != len(self.points):
            raise MpcmError(f"expect: func must return one row per point ({len(self.points)}), "
                            f"found shape {values.shape}")
        flat = values.reshape(len(self.points), -1)
        b = (self.basis * self.weights[:, None]).T @ flat  # discrete orthogonality
        mean = b[0].reshape(values.shape[1:])
        variance = (b[1:] ** 2).sum(axis=0).reshape(values.shape[1:])
        if values.ndim == 1:
            mean, variance = float(mean), float(variance)
        return Expectation(mean, variance, b.reshape((len(b), *values.shape[1:])),
                           self.multi_indices)


def collocate(inputs: Sequence[Input], degrees: Sequence[int]) -> Grid:
    """The tensor grid of collocation points for independent ``inputs``."""
    inputs, degrees = tuple(inputs), tuple(int(d) for d in degrees)
    if len(inputs) != len(degrees) or not inputs:
        raise MpcmError(f"collocate: expected one degree per input, found {len(inputs)} inputs "
                        f"and {len(degrees)} degrees")
    for d in degrees:
        _check_degree(d)
    per_input = [inp.nodes_weights(d) for inp, d in zip(inputs, degrees, strict=True)]
    points = np.array(list(itertools.product(*(nw[0] for nw in per_input))))
    weights = np.array([math.prod(w) for w in itertools.product(*(nw[1] for nw in per_input))])
    index = np.array(list(itertools.product(*(range(d) for d in degrees))))
    basis = np.ones((len(points), len(index)))
    for p, (inp, d) in enumerate(zip(inputs, degrees, strict=True)):
        h = inp.orthonormal(points[:, p], d)  # (points, d)
        basis *= h[:, index[:, p]]
    return Grid(inputs, degrees, points, weights / weights.sum(), basis, index)
