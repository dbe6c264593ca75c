"""A game under random parameters, evaluated over intervals (docs/models.md 9.2): the
expected-value reference the learner (`controllers.game_learning`) is checked against.

The learner evaluates a policy over intervals of length T with the parameter held for the
interval and drawn from its pdf. For linear policies u_j = -K_j x the value of that
process is x^T P_i x with, for each value,

    P_i = E_a[ int_0^T Phi^T(s) Q_c,i Phi(s) ds + Phi^T(T) P_i Phi(T) ],  Phi(s) = e^{A_c(a) s}

(`evaluate`: a Stein equation; Phi and the integral from one exponential per point, Van
Loan's block). Policy iteration with that exact evaluation and the improvement of
`controllers.games` converges to `expected_solution`: exact for a parameter redrawn every
T seconds, tending to the Riccati solution of the mean A as T -> 0. A policy is
stabilising in the mean (mean-square) when the spectral radius of E[Phi(T)^T (x) Phi(T)^T]
is below 1 (`mean_square_radius`). The expectations are sums over `Points`: MPCM points
(`mpcm_points`) or, for the learner's Monte Carlo, draws (`sample`). Fixed order
throughout (`comms.smallmat`, `comms.eigen`, elementwise numpy).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from comms.eigen import eigvals
from controllers.games import (
    Game,
    GameError,
    closed_loop,
    initial_gains,
    policy_gains,
    stage_weights,
)
from controllers.games import _kron as kronecker
from controllers.games import _solve as solve
from controllers.games import _unvec as unvec
from controllers.games import _vec as vec
from estimators import mpcm

REFERENCE_POINTS = 40  # Gauss points per parameter for the expected-value reference


@dataclass(frozen=True)
class Points:
    """Parameter values and their weights: MPCM points, Monte Carlo draws or one value."""
    values: np.ndarray  # (k, m)
    weights: np.ndarray  # (k,), summing to 1
    method: str  # "mpcm" | "monte_carlo" | "fixed"


def mpcm_points(game: Game, degrees: int | Sequence[int]) -> Points:
    """The MPCM (Gauss) points of the game's parameters: ``degrees`` per parameter."""
    if not game.parameters:
        return Points(np.zeros((1, 0)), np.ones(1), "fixed")
    if isinstance(degrees, int | np.integer):
        degrees = [int(degrees)] * len(game.parameters)
    try:
        grid = mpcm.collocate(game.parameters, degrees)
    except mpcm.MpcmError as exc:
        raise GameError(f"points: {exc}") from None
    return Points(grid.points, grid.weights, "mpcm")


def sample(inp: mpcm.Input, rng: np.random.Generator, size: int) -> np.ndarray:
    """Draws from one of the named pdfs (Monte Carlo needs a sampler, MPCM does not)."""
    if isinstance(inp, mpcm.Uniform):
        return rng.uniform(inp.low, inp.high, size)
    if isinstance(inp, mpcm.Normal):
        return rng.normal(inp.mean, inp.std, size)
    if isinstance(inp, mpcm.Exponential):
        return rng.exponential(1.0 / inp.rate, size)
    raise GameError(f"monte carlo: expected a Uniform, Normal or Exponential parameter, "
                    f"found {type(inp).__name__}")


def batch_matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A_k B_k for stacks (..., p, q) and (..., q, r): the q products added in index order
    (elementwise numpy, the same bits on every machine)."""
    out = a[..., :, 0, None] * b[..., None, 0, :]
    for k in range(1, a.shape[-1]):
        out = out + a[..., :, k, None] * b[..., None, k, :]
    return out


def batch_expm(m: np.ndarray) -> np.ndarray:
    """e^M_k for a stack (k, n, n): scaling and squaring a degree-18 Taylor polynomial of
    M_k / 2^s_k with ||M_k / 2^s_k||_1 <= 1/2 (truncation below 1e-21 relative), each
    matrix with its own s_k, in a fixed order."""
    norms = np.abs(m).sum(axis=-2).max(axis=-1)
    s = np.where(norms > 0.5, np.ceil(np.log2(np.maximum(norms, 0.5) / 0.5)), 0).astype(int)
    x = m / (2.0 ** s)[:, None, None]
    eye = np.broadcast_to(np.eye(m.shape[-1]), m.shape)
    out, term = eye.copy(), eye.copy()
    for k in range(1, 19):
        term = batch_matmul(term, x) / k
        out = out + term
    for step in range(int(s.max(initial=0))):
        out = np.where((step < s)[:, None, None], batch_matmul(out, out), out)
    return out


def interval_moments(game: Game, gains: Sequence[np.ndarray], horizon_s: float,
                     points: Points) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """E[Phi^T (x) Phi^T] and each value's E[M_i] over the points, with Phi = e^{A_c T} and
    M_i = int_0^T Phi^T(s) Q_c,i Phi(s) ds from one exponential per point and value (Van
    Loan: exp([[-A_c^T, Q_c], [0, A_c]] T) = [[., Phi^-T M_i], [0, Phi]])."""
    n = game.n
    ac = np.stack([closed_loop(game, a, gains) for a in game.a_at(points.values)])
    act = np.ascontiguousarray(np.swapaxes(ac, -1, -2))
    k = len(ac)
    kron = np.zeros((n * n, n * n))
    ms = []
    for i, w in enumerate(stage_weights(game, gains)):
        big = np.zeros((k, 2 * n, 2 * n))
        big[:, :n, :n], big[:, :n, n:], big[:, n:, n:] = -act, w, ac
        e = batch_expm(big * horizon_s)
        phi = e[:, n:, n:]
        phit = np.ascontiguousarray(np.swapaxes(phi, -1, -2))
        m = batch_matmul(phit, e[:, :n, n:])
        ms.append(weighted_sum(points.weights, 0.5 * (m + np.swapaxes(m, -1, -2))))
        if i == 0:
            for wk, pk in zip(points.weights, phit, strict=True):
                kron = kron + wk * kronecker(pk, pk)
    return kron, tuple(ms)


def weighted_sum(weights: np.ndarray, stack) -> np.ndarray:
    """sum_k w_k stack[k], in order (the expectation over points)."""
    out = weights[0] * stack[0]
    for w, v in zip(weights[1:], stack[1:], strict=True):
        out = out + w * v
    return out


def mean_square_radius(game: Game, gains: Sequence[np.ndarray], horizon_s: float,
                       points: Points) -> float:
    """The spectral radius of E[Phi^T (x) Phi^T] over the points: below 1, the policy is
    stabilising in the mean (mean-square) for a parameter redrawn every T."""
    return _radius(interval_moments(game, gains, horizon_s, points)[0])


def _radius(kron: np.ndarray) -> float:
    return float(np.abs(eigvals(kron)).max())


def evaluate(game: Game, gains: Sequence[np.ndarray], horizon_s: float, points: Points,
             moments=None) -> tuple[np.ndarray, ...]:
    """Each value's P_i of the policy u_j = -K_j x over intervals of T with the parameter
    redrawn each interval: (I - E[Phi^T (x) Phi^T]) vec P_i = vec E[M_i]."""
    n = game.n
    kron, ms = interval_moments(game, gains, horizon_s, points) if moments is None else moments
    lhs = np.eye(n * n) - kron
    return tuple(unvec(solve(lhs, vec(m)[:, None])[:, 0], n) for m in ms)


@dataclass(frozen=True)
class Solution:
    values: tuple[np.ndarray, ...]  # P_i
    gains: tuple[np.ndarray, ...]  # K_j
    iterations: int
    reference_error: float  # |P(40 points) - P(30 points)| / |P|: the quadrature's own error


def expected_solution(game: Game, horizon_s: float, *, points: int = REFERENCE_POINTS,
                      initial: Sequence[np.ndarray] | None = None, tol: float = 1e-13,
                      max_iterations: int = 200) -> Solution:
    """The expected-value reference under random a (the module docstring): policy
    iteration with exact interval evaluation (`evaluate`) at ``points`` Gauss points per
    parameter; ``reference_error`` compares it with 3/4 as many points."""
    if not (isinstance(horizon_s, int | float) and horizon_s > 0):
        raise GameError(f"horizon_s: expected a positive interval length T, found "
                        f"{horizon_s!r}")
    grid = mpcm_points(game, points)
    gains = initial_gains(game) if initial is None else tuple(initial)
    ps = None
    for it in range(1, max_iterations + 1):
        moments = interval_moments(game, gains, horizon_s, grid)
        if _radius(moments[0]) >= 1.0:
            raise GameError("expected_solution: expected policies stabilising in the mean, "
                            "found an iterate that is not (gamma too small, or no "
                            "solution reached from this start)")
        nxt = evaluate(game, gains, horizon_s, grid, moments)
        change = 0.0 if ps is None else max(float(np.abs(n - p).max()) for n, p in
                                            zip(nxt, ps, strict=True))
        ps = nxt
        gains = policy_gains(game, ps)
        if it > 1 and change <= tol * max(1.0, max(float(np.abs(p).max()) for p in ps)):
            break
    else:
        raise GameError(f"expected_solution: expected the iteration to converge, found it "
                        f"still moving after {max_iterations} iterations")
    error = 0.0
    if game.parameters and points > 1:
        coarse = evaluate(game, gains, horizon_s, mpcm_points(game, max(1, 3 * points // 4)))
        error = max(float(np.abs(c - p).max() / max(1e-300, np.abs(p).max()))
                    for c, p in zip(coarse, ps, strict=True))
    return Solution(ps, gains, it, error)
