"""Differential games under random parameters (docs/models.md section 9): the games, their
exact references, and the checks a learner starts from. A pure library; the learner is
`controllers.game_learning`.

A game is linear dynamics with inputs j = 1..J, each with its own B_j,

    x' = A(a) x + sum_j B_j u_j,     A(a) = A_0 + sum_p a_p A_p,

where a = (a_1..a_m) are independent random parameters with pdfs (`estimators.mpcm`
inputs). Each value i has the cost J_i = E int (x^T Q_i x + sum_j u_j^T R_ij u_j) dt, and
input j plays the policy that value ``owner[j]`` makes optimal,

    u_j = -1/2 R_(o_j j)^-1 B_j^T dV_(o_j)/dx     (= -K_j x for V = x^T P x).

* Zero-sum (`zero_sum`): inputs u (B) and d (C), one value with R_00 = R and
  R_01 = -gamma^2 I, both owned by it: u = -R^-1 B^T P x minimises, d = gamma^-2 C^T P x
  maximises. For a fixed a, P solves the game algebraic Riccati equation

      A^T P + P A + Q - P (B R^-1 B^T - gamma^-2 C C^T) P = 0        (`game_riccati`)

  whose stabilising solution P >= 0 exists only for gamma above the smallest feasible
  attenuation level (`smallest_gamma`).
* N-player nonzero-sum (`nash`): player i owns input i; at a fixed a the feedback Nash
  gains solve the coupled equations, with A_c = A - sum_j B_j K_j,

      A_c^T P_i + P_i A_c + Q_i + sum_j K_j^T R_ij K_j = 0,   K_i = R_ii^-1 B_i^T P_i
                                                              (`nash_riccati`).

Under random a the references are `controllers.game_expectation`'s (the interval game
and its expected-value solution).

Every product and solve is `comms.smallmat`'s fixed order (the gains a companion flies
are the same bits on every machine); LAPACK decides only checks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from comms import smallmat
from controllers.riccati import CooperativeError, care
from estimators import mpcm


class GameError(ValueError):
    """A game that is ill-posed or a request it cannot support; the message says what was
    expected and what was found."""


@dataclass(frozen=True)
class Game:
    kind: str  # "zero_sum" | "nash"
    a: np.ndarray  # A_0, (n, n)
    a_terms: tuple[np.ndarray, ...]  # A_p, one per parameter
    parameters: tuple[mpcm.Input, ...]
    b: tuple[np.ndarray, ...]  # B_j, (n, m_j), one per input
    q: tuple[np.ndarray, ...]  # Q_i, one per value
    r: tuple[tuple[np.ndarray, ...], ...]  # r[i][j] = R_ij
    owner: tuple[int, ...]  # the value whose gradient sets input j
    gamma: float | None = None  # zero-sum only
    names: tuple[str, ...] = ()  # of the inputs, for reports

    @property
    def n(self) -> int:
        return self.a.shape[0]

    @property
    def values(self) -> int:
        return len(self.q)

    def a_at(self, points: np.ndarray) -> np.ndarray:
        """A(a) at each row of ``points`` (k, m): (k, n, n), the terms added in order."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        out = np.broadcast_to(self.a, (len(points), self.n, self.n)).copy()
        for p, term in enumerate(self.a_terms):
            out = out + points[:, p, None, None] * term
        return out

    def mean_parameters(self) -> np.ndarray:
        """E[a] (one Gauss point per parameter is the mean)."""
        return np.array([float(inp.nodes_weights(1)[0][0]) for inp in self.parameters])


def _matrix(name: str, value, shape: tuple[int | None, int | None]) -> np.ndarray:
    m = np.atleast_2d(np.asarray(value, dtype=float))
    if m.ndim != 2 or any(s is not None and s != d for s, d in zip(shape, m.shape, strict=True)):
        want = " x ".join("any" if s is None else str(s) for s in shape)
        raise GameError(f"{name}: expected a {want} matrix, found shape {m.shape}")
    if not np.isfinite(m).all():
        raise GameError(f"{name}: expected finite entries, found {m.tolist()}")
    return m


def _common(a, a_terms, parameters) -> tuple[np.ndarray, tuple, tuple]:
    a = _matrix("A", a, (None, None))
    n = a.shape[0]
    if a.shape != (n, n):
        raise GameError(f"A: expected a square matrix, found shape {a.shape}")
    a_terms = tuple(_matrix(f"A_{p + 1}", t, (n, n)) for p, t in enumerate(a_terms))
    parameters = tuple(parameters)
    if len(a_terms) != len(parameters):
        raise GameError(f"parameters: expected one matrix A_p per random parameter, found "
                        f"{len(a_terms)} matrices and {len(parameters)} parameters")
    for inp in parameters:
        if not isinstance(inp, mpcm.Input):
            raise GameError(f"parameters: expected estimators.mpcm inputs, found {inp!r}")
    return a, a_terms, parameters


def _check_weights(name: str, m: np.ndarray, *, definite: bool, sign: float = 1.0) -> None:
    """Symmetric and (sign) definite / semi-definite: a check (LAPACK decides only that)."""
    if np.abs(m - m.T).max() > 1e-12 * max(1.0, np.abs(m).max()):
        raise GameError(f"{name}: expected a symmetric matrix, found {m.tolist()}")
    eig = np.linalg.eigvalsh(sign * m)
    if (definite and eig.min() <= 0) or (not definite and eig.min() < -1e-12):
        what = "positive definite" if definite else "positive semi-definite"
        raise GameError(f"{name}: expected {what}, found an eigenvalue {sign * eig.min():.4g}")


def zero_sum(a, b, c, q, r, gamma: float, *, a_terms: Sequence = (),
             parameters: Sequence[mpcm.Input] = ()) -> Game:
    """x' = A(a) x + B u + C d with J = E int (x^T Q x + u^T R u - gamma^2 |d|^2) dt,
    u minimising and d maximising."""
    a, a_terms, parameters = _common(a, a_terms, parameters)
    n = a.shape[0]
    b = _matrix("B", b, (n, None))
    c = _matrix("C", c, (n, None))
    q = _matrix("Q", q, (n, n))
    r = _matrix("R", r, (b.shape[1], b.shape[1]))
    _check_weights("Q", q, definite=False)
    _check_weights("R", r, definite=True)
    if not (isinstance(gamma, int | float) and math.isfinite(gamma) and gamma > 0):
        raise GameError(f"gamma: expected a positive number, found {gamma!r}")
    rd = -float(gamma) ** 2 * np.eye(c.shape[1])
    return Game("zero_sum", a, a_terms, parameters, (b, c), (q,), ((r, rd),), (0, 0),
                float(gamma), ("u", "d"))


def nash(a, b: Sequence, q: Sequence, r: Sequence[Sequence], *, a_terms: Sequence = (),
         parameters: Sequence[mpcm.Input] = ()) -> Game:
    """x' = A(a) x + sum_j B_j u_j with J_i = E int (x^T Q_i x + sum_j u_j^T R_ij u_j) dt,
    player i choosing u_i; ``r[i][j]`` = R_ij (R_ii positive definite, R_ij (j != i)
    positive semi-definite)."""
    a, a_terms, parameters = _common(a, a_terms, parameters)
    n = a.shape[0]
    players = len(b)
    if players < 1 or len(q) != players or len(r) != players:
        raise GameError(f"nash: expected one B, one Q and one row of R per player, found "
                        f"{len(b)} B, {len(q)} Q and {len(r)} rows of R")
    bs = tuple(_matrix(f"B_{j + 1}", bj, (n, None)) for j, bj in enumerate(b))
    qs = tuple(_matrix(f"Q_{i + 1}", qi, (n, n)) for i, qi in enumerate(q))
    rs = []
    for i, row in enumerate(r):
        if len(row) != players:
            raise GameError(f"R_{i + 1}: expected one weight per player ({players}), found "
                            f"{len(row)}")
        rs.append(tuple(_matrix(f"R_{i + 1}{j + 1}", rij, (bs[j].shape[1],) * 2)
                        for j, rij in enumerate(row)))
        _check_weights(f"Q_{i + 1}", qs[i], definite=False)
        for j, rij in enumerate(rs[-1]):
            _check_weights(f"R_{i + 1}{j + 1}", rij, definite=i == j)
    return Game("nash", a, a_terms, parameters, bs, qs, tuple(rs), tuple(range(players)),
                None, tuple(f"u{j + 1}" for j in range(players)))


# ---- fixed-order helpers -------------------------------------------------------------

def _t(m: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(m.T)


def _solve(a: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """A^-1 rhs (rhs a matrix), LU in a fixed order."""
    f, order, _sign = smallmat.lu(a)
    return np.stack([smallmat.lu_solve(f, order, col) for col in _t(rhs)], axis=1)


def _kron(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The Kronecker product A (x) B, elementwise."""
    (p, q), (r, s) = a.shape, b.shape
    return (a[:, None, :, None] * b[None, :, None, :]).reshape(p * r, q * s)


def _vec(m: np.ndarray) -> np.ndarray:
    return _t(m).ravel()  # column-major


def _unvec(v: np.ndarray, n: int) -> np.ndarray:
    p = _t(v.reshape(n, n))
    return 0.5 * (p + p.T)


def lyapunov(a: np.ndarray, m: np.ndarray) -> np.ndarray:
    """P with A^T P + P A + M = 0 (A Hurwitz), through the Kronecker form
    (I (x) A^T + A^T (x) I) vec P = -vec M."""
    n = a.shape[0]
    eye = np.eye(n)
    return _unvec(_solve(_kron(eye, _t(a)) + _kron(_t(a), eye), -_vec(m)[:, None])[:, 0], n)


def policy_gains(game: Game, ps: Sequence[np.ndarray]) -> tuple[np.ndarray, ...]:
    """K_j = R_(o_j j)^-1 B_j^T P_(o_j): u_j = -K_j x is the improved policy."""
    return tuple(_solve(game.r[o][j], smallmat.matmul(_t(game.b[j]), ps[o]))
                 for j, o in enumerate(game.owner))


def closed_loop(game: Game, a: np.ndarray, gains: Sequence[np.ndarray]) -> np.ndarray:
    out = a.copy()
    for bj, kj in zip(game.b, gains, strict=True):
        out = out - smallmat.matmul(bj, kj)
    return out


def stage_weights(game: Game, gains: Sequence[np.ndarray]) -> tuple[np.ndarray, ...]:
    """Q_i + sum_j K_j^T R_ij K_j: value i's running cost x^T (.) x under u_j = -K_j x."""
    out = []
    for i in range(game.values):
        w = game.q[i].copy()
        for j, kj in enumerate(gains):
            w = w + smallmat.matmul(_t(kj), smallmat.matmul(game.r[i][j], kj))
        out.append(0.5 * (w + w.T))
    return tuple(out)


# ---- references at a fixed parameter --------------------------------------------------

def _hurwitz(m: np.ndarray) -> bool:
    return bool(np.linalg.eigvals(m).real.max() < 0)  # a check


def _stabilising(game: Game, a: np.ndarray) -> np.ndarray | None:
    """The game ARE's stabilising P >= 0 at A, or None."""
    b, c = game.b
    g = smallmat.matmul(b, _solve(game.r[0][0], _t(b))) - smallmat.matmul(c, _t(c)) / game.gamma**2
    try:
        p = care(a, 0.5 * (g + g.T), game.q[0])
    except CooperativeError:
        return None
    if np.linalg.eigvalsh(p).min() < -1e-9 * max(1.0, np.abs(p).max()):  # a check
        return None
    return p


def game_riccati(game: Game, a: np.ndarray | None = None) -> np.ndarray:
    """The zero-sum game's stabilising P >= 0 at A (default A_0): the game ARE solved by
    the matrix sign function (`controllers.riccati.care` with the indefinite
    G = B R^-1 B^T - gamma^-2 C C^T). A GameError when gamma is not above the smallest
    feasible level."""
    if game.kind != "zero_sum":
        raise GameError(f"game_riccati: expected a zero-sum game, found {game.kind}")
    a = game.a if a is None else a
    p = _stabilising(game, a)
    if p is None:
        try:
            star = f"{smallest_gamma(game, a):.6g}"
        except GameError as exc:
            star = str(exc)
        raise GameError(f"gamma: expected a level above the smallest feasible one "
                        f"({star}), found {game.gamma:g}: the game Riccati equation has no "
                        f"stabilising solution P >= 0")
    return p


def smallest_gamma(game: Game, a: np.ndarray | None = None, *, rel_tol: float = 1e-9) -> float:
    """The smallest attenuation level gamma* at A for which the game ARE has a stabilising
    solution P >= 0 (bisection on log gamma; feasibility is monotone in gamma). 0 when
    every gamma is feasible (C = 0)."""
    if game.kind != "zero_sum":
        raise GameError(f"smallest_gamma: expected a zero-sum game, found {game.kind}")
    a = game.a if a is None else a

    def feasible(gamma: float) -> bool:
        return _stabilising(_with_gamma(game, gamma), a) is not None

    hi = 1.0
    while not feasible(hi):
        hi *= 4.0
        if hi > 1e12:
            raise GameError("smallest_gamma: expected (A, B) stabilisable and (A, Q) "
                            "detectable, found no feasible gamma up to 1e12")
    lo = hi
    while feasible(lo):
        lo /= 4.0
        if lo < 1e-12:
            return 0.0
    while hi - lo > rel_tol * hi:
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
    return hi


def _with_gamma(game: Game, gamma: float) -> Game:
    rd = -gamma**2 * np.eye(game.b[1].shape[1])
    return Game(game.kind, game.a, game.a_terms, game.parameters, game.b, game.q,
                ((game.r[0][0], rd),), game.owner, gamma, game.names)


def initial_gains(game: Game, a: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """A starting policy: every minimising input from one centralised LQR design of A
    (default the mean A) with the block-diagonal R_jj (x^T sum_i Q_i x), maximising inputs
    (the zero-sum d) at 0. It uses the nominal model; `mean_square_radius` checks it."""
    a = game.a_at(game.mean_parameters()[None, :])[0] if a is None else a
    minimisers = [j for j in range(len(game.b)) if game.kind == "nash" or j == 0]
    b_all = np.hstack([game.b[j] for j in minimisers])
    sizes = [game.b[j].shape[1] for j in minimisers]
    r_all = np.zeros((sum(sizes), sum(sizes)))
    at = 0
    for j, size in zip(minimisers, sizes, strict=True):
        r_all[at:at + size, at:at + size] = game.r[game.owner[j]][j]
        at += size
    q_all = sum(game.q) + 1e-9 * np.eye(game.n)  # detectable for any Q_i >= 0
    try:
        p = care(a, smallmat.matmul(b_all, _solve(r_all, _t(b_all))), q_all)
    except CooperativeError as exc:
        raise GameError(f"initial policy: expected (A, [B_j]) stabilisable, found {exc}"
                        ) from None
    k_all = _solve(r_all, smallmat.matmul(_t(b_all), p))
    out, at = [], 0
    for j in range(len(game.b)):
        size = game.b[j].shape[1]
        if j in minimisers:
            out.append(k_all[at:at + size])
            at += size
        else:
            out.append(np.zeros((size, game.n)))
    return tuple(out)


def nash_riccati(game: Game, a: np.ndarray | None = None, *,
                 initial: Sequence[np.ndarray] | None = None, tol: float = 1e-13,
                 max_iterations: int = 500) -> tuple[np.ndarray, ...]:
    """The coupled Riccati equations' solution at A (default A_0), by the Lyapunov
    iteration (Li and Gajic 1995): evaluate every value of the current gains exactly
    (`lyapunov`), improve every gain (`policy_gains`), until the P_i stop changing.
    The zero-sum game converges to `game_riccati`'s solution the same way."""
    a = game.a if a is None else a
    gains = initial_gains(game, a) if initial is None else tuple(initial)
    ps = None
    for _ in range(max_iterations):
        ac = closed_loop(game, a, gains)
        if not _hurwitz(ac):
            raise GameError("nash_riccati: expected the iteration to keep the closed loop "
                            "stable, found an unstable policy (no Nash solution reached "
                            "from this start)")
        nxt = tuple(lyapunov(ac, w) for w in stage_weights(game, gains))
        change = math.inf if ps is None else max(float(np.abs(n - p).max()) for n, p in
                                            zip(nxt, ps, strict=True))
        ps = nxt
        gains = policy_gains(game, ps)
        scale = max(float(np.abs(p).max()) for p in ps)
        if change <= tol * max(1.0, scale):
            return ps
    raise GameError(f"nash_riccati: expected the Lyapunov iteration to converge, found it "
                    f"still moving after {max_iterations} iterations")


def residuals(game: Game, ps: Sequence[np.ndarray], a: np.ndarray | None = None
              ) -> tuple[float, ...]:
    """Each value's Riccati residual max |A_c^T P_i + P_i A_c + Q_c,i| relative to
    max(1, |P_i|, |Q_i|), with the gains the P_i themselves imply (0 at the solution)."""
    a = game.a if a is None else a
    gains = policy_gains(game, ps)
    ac = closed_loop(game, a, gains)
    out = []
    for p, w, q in zip(ps, stage_weights(game, gains), game.q, strict=True):
        res = smallmat.matmul(_t(ac), p) + smallmat.matmul(p, ac) + w
        out.append(float(np.abs(res).max()) / max(1.0, float(np.abs(p).max()),
                                                  float(np.abs(q).max())))
    return tuple(out)


def reference(game: Game, a: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """The exact solution at a fixed A: `game_riccati` (zero-sum) or `nash_riccati`."""
    return (game_riccati(game, a),) if game.kind == "zero_sum" else nash_riccati(game, a)
