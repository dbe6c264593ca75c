"""Learning a game online by policy iteration with integral reinforcement learning, the
expectation over random parameters taken at MPCM points (docs/models.md section 9).

The value of the current policies is V_i(x) = W_i^T phi(x) on a polynomial basis
(`controllers.game_basis.Basis`: every monomial of even degree 2..D). Over an interval of
length T, with the parameter held and drawn from its pdf,

    V_i(x(t)) = E_a[ int_t^{t+T} r_i dt + V_i(x(t+T)) ].                         (IRL)

* **On-policy** (`learn`): from each of S sampled states x(t), the plant is simulated
  over [t, t + T] at every point of a (MPCM: the Gauss points and weights of
  `controllers.game_expectation.mpcm_points`; or Monte Carlo draws, equal weights), and the
  weighted mean of int r_i + V_i(x(t+T)) gives V_i(x(t)). W_i is the least-squares
  solution over the states, with phi(x(t)) as instruments (the LSTD form, which stays
  unbiased when x(t+T) is random: ordinary least squares would regress on a noisy
  regressor). The policies improve as u_j = -1/2 R_(o_j j)^-1 B_j^T dV_(o_j)/dx (B_j is
  known, A(a) is not used), until W stops changing.
* **Off-policy** (`learn(..., off_policy=True)`, a fixed a, quadratic basis): the data
  are recorded once, under a behaviour policy u_b,j = -K_0,j x + e_j(t) with exploring
  sums of four sinusoids e_j (random frequencies in [0.5, 5] rad/s, each of amplitude
  ``state_scale``), and every iteration re-uses them. Along the behaviour path
  x' = A_pi x + sum_j B_j (u_b,j - u_pi,j), so with U_ij = B_j^T P_i,

      x^T P_i x |_t^{t+T} - 2 sum_j int (u_b,j + K_j x)^T U_ij x dt = -int x^T Q_c,i x dt,

  linear in P_i and the U_ij: neither A nor B is needed, and K_j = R_(o_j j)^-1 U_(o_j j).

For a quadratic basis and a fixed a the fixed point is the Riccati solution
(`controllers.games.reference`), for any T; under random a it is the expected-value
solution for T (`controllers.game_expectation.expected_solution`) with the expectation as exact as
the points are (MPCM: exact for integrands of degree 2n-1 in each parameter).

The plant is integrated by classical Runge-Kutta, ``steps`` per interval, the running
costs as extra states. ``Cost`` counts what was spent: the points per interval, the
simulated intervals and the integration steps, for the MPCM-against-Monte-Carlo
comparison (benchmarks/bench_games.py). Every sum is elementwise numpy or a
`comms.smallmat` solve, in a fixed order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from comms import smallmat
from controllers import game_expectation, games
from controllers.game_basis import Basis
from controllers.game_expectation import Points, weighted_sum
from controllers.games import Game, GameError
from estimators.least_squares import gram, project


@dataclass(frozen=True)
class Cost:
    method: str  # "mpcm" | "monte_carlo" | "fixed" | "off_policy"
    points_per_interval: int
    states: int
    intervals: int  # simulated intervals, all iterations
    steps: int  # Runge-Kutta steps, all iterations

    def to_json(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Learned:
    basis: Basis
    weights: tuple[np.ndarray, ...]  # W_i
    history: tuple[float, ...]  # max relative change of W per iteration
    converged: bool
    cost: Cost
    mean_square_radius: float  # of the final policy (quadratic basis), at the points

    @property
    def iterations(self) -> int:
        return len(self.history)

    @property
    def values(self) -> tuple[np.ndarray, ...]:
        """P_i from the degree-2 part of each W_i."""
        return tuple(self.basis.quadratic_matrix(w) for w in self.weights)


def _apply(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A x for a batch of x (..., n), A (p, n) or batched (..., p, n) matching x's leading
    axes: the columns added in order (elementwise numpy, no BLAS)."""
    out = a[..., :, 0] * x[..., 0:1]
    for k in range(1, x.shape[-1]):
        out = out + a[..., :, k] * x[..., k:k + 1]
    return out


def _quad(m: np.ndarray, x: np.ndarray, y: np.ndarray | None = None) -> np.ndarray:
    """x^T M y per row, (...), in order."""
    mx = _apply(m, x if y is None else y)
    out = x[..., 0] * mx[..., 0]
    for k in range(1, x.shape[-1]):
        out = out + x[..., k] * mx[..., k]
    return out


def _rk4(f, x: np.ndarray, t0: np.ndarray | float, h: float, steps: int):
    """x(t0 + steps h) and the integral of f's second output, by classical Runge-Kutta."""
    acc = None
    for s in range(steps):
        t = t0 + s * h
        k1, g1 = f(t, x)
        k2, g2 = f(t + h / 2, x + (h / 2) * k1)
        k3, g3 = f(t + h / 2, x + (h / 2) * k2)
        k4, g4 = f(t + h, x + h * k3)
        x = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
        inc = (h / 6) * (g1 + 2 * g2 + 2 * g3 + g4)
        acc = inc if acc is None else acc + inc
    return x, acc


class _Policy:
    """u_j(x) = -1/2 R_(o_j j)^-1 B_j^T dV_(o_j)/dx, or -K_j x before the first update."""

    def __init__(self, game: Game, basis: Basis, weights=None, gains=None):
        self.game, self.basis, self.weights, self.gains = game, basis, weights, gains
        self.half_rinv_bt = [0.5 * games._solve(game.r[o][j], games._t(game.b[j]))
                             for j, o in enumerate(game.owner)]

    def __call__(self, x: np.ndarray) -> list[np.ndarray]:
        if self.weights is None:
            return [-_apply(k, x) for k in self.gains]
        grads = [self.basis.gradient(x, w) for w in self.weights]
        return [-_apply(m, grads[o]) for m, o in zip(self.half_rinv_bt, self.game.owner,
                                                     strict=True)]


def _dynamics(game: Game, a_points: np.ndarray, policy: _Policy):
    """f(t, x) for the batch x (k points, s states, n): x' and the running costs r_i."""
    def f(_t, x):
        us = policy(x)
        dx = _apply(a_points, x)
        for bj, uj in zip(game.b, us, strict=True):
            dx = dx + _apply(bj, uj)
        rs = []
        for i in range(game.values):
            r = _quad(game.q[i], x)
            for j, uj in enumerate(us):
                r = r + _quad(game.r[i][j], uj)
            rs.append(r)
        return dx, np.stack(rs, axis=-1)
    return f


def _solve_lstd(instruments: np.ndarray, regressors: np.ndarray, y: np.ndarray) -> np.ndarray:
    """w with sum_r z_r (x_r^T w - y_r) = 0 (instruments z, regressors x), fixed order."""
    p = regressors.shape[1]
    m = np.empty((p, p))
    for i in range(p):
        for j in range(p):
            m[i, j] = np.sum(instruments[:, i] * regressors[:, j])
    rhs = project(instruments, y)
    try:
        f, order, _sign = smallmat.lu(m)
    except np.linalg.LinAlgError:
        raise GameError("learn: expected data that excite every basis term, found a "
                        "singular regression (more states, or a smaller basis)") from None
    return smallmat.lu_solve(f, order, rhs)


def _check_common(game: Game, horizon_s, steps, states, max_iterations):
    if not (isinstance(horizon_s, int | float) and math.isfinite(horizon_s) and horizon_s > 0):
        raise GameError(f"horizon_s: expected a positive interval length T, found "
                        f"{horizon_s!r}")
    for name, v in (("steps", steps), ("max_iterations", max_iterations)):
        if not (isinstance(v, int) and v >= 1):
            raise GameError(f"{name}: expected an integer >= 1, found {v!r}")
    if states is not None and not (isinstance(states, int) and states >= 1):
        raise GameError(f"states: expected an integer >= 1, found {states!r}")


def _check_gamma(game: Game, points: Points) -> None:
    if game.kind != "zero_sum":
        return
    for a in game.a_at(points.values):
        games.game_riccati(game, a)  # a GameError naming gamma* where it is infeasible


def learn(game: Game, horizon_s: float, *, points: int | Sequence[int] = 3,
          monte_carlo: int | None = None, basis: Basis | None = None,
          states: int | None = None, steps: int = 20, tolerance: float = 1e-10,
          max_iterations: int = 40, seed: int = 0,
          initial: Sequence[np.ndarray] | None = None, off_policy: bool = False,
          state_scale: float = 1.0) -> Learned:
    """Learn the game's values by IRL policy iteration (the module docstring).

    ``points``: MPCM points per parameter (ignored for a game without parameters; the
    initial policy is checked at them, also for Monte Carlo);
    ``monte_carlo``: instead, that many draws of the parameters per state (held for the
    whole run: a sample-average problem); ``states``: sampled x(t) per iteration (default
    4 x the basis size), from N(0, state_scale^2 I) with ``seed``; ``initial``: starting
    gains K_j (default `controllers.games.initial_gains`, checked stabilising in the mean).
    """
    _check_common(game, horizon_s, steps, states, max_iterations)
    basis = Basis.polynomial(game.n) if basis is None else basis
    if basis.n != game.n:
        raise GameError(f"basis: expected {game.n} variables, found {basis.n}")
    rng = np.random.default_rng(seed)
    check_points = game_expectation.mpcm_points(game, points)
    _check_gamma(game, check_points)
    gains = games.initial_gains(game) if initial is None else tuple(
        np.atleast_2d(np.asarray(k, dtype=float)) for k in initial)
    radius = game_expectation.mean_square_radius(game, gains, horizon_s, check_points)
    if radius >= 1.0:
        raise GameError(f"initial policy: expected it stabilising in the mean, found the "
                        f"mean-square spectral radius {radius:.4g} >= 1 over an interval")
    if off_policy:
        return _learn_off_policy(game, horizon_s, basis, states, steps, tolerance,
                                 max_iterations, rng, gains, state_scale, check_points)
    s = 4 * len(basis.terms) if states is None else states
    x0 = rng.normal(0.0, state_scale, (s, game.n))
    if monte_carlo is not None:
        if not (isinstance(monte_carlo, int) and monte_carlo >= 1):
            raise GameError(f"monte_carlo: expected draws per state >= 1, found "
                            f"{monte_carlo!r}")
        if not game.parameters:
            raise GameError("monte_carlo: expected a game with random parameters, found none")
        draws = np.stack([np.stack([game_expectation.sample(inp, rng, monte_carlo)
                                    for inp in game.parameters], axis=-1) for _ in range(s)])
        a_pts = game.a_at(draws.reshape(-1, len(game.parameters))).reshape(
            s, monte_carlo, game.n, game.n).transpose(1, 0, 2, 3)  # (draws, states, n, n)
        weights = np.full(monte_carlo, 1.0 / monte_carlo)
        method, per = "monte_carlo", monte_carlo
    else:
        pts = game_expectation.mpcm_points(game, points)
        a_pts = game.a_at(pts.values)[:, None]  # (points, 1, n, n): shared by the states
        weights, method, per = pts.weights, pts.method, len(pts.weights)
    x_batch = np.broadcast_to(x0, (per, s, game.n))
    phi0 = basis(x0)
    policy = _Policy(game, basis, gains=gains)
    ws, history, converged = None, [], False
    h = horizon_s / steps
    for _ in range(max_iterations):
        x_end, rho = _rk4(_dynamics(game, a_pts, policy), x_batch, 0.0, h, steps)
        mean_phi_end = weighted_sum(weights, basis(x_end))  # (s, p)
        mean_rho = weighted_sum(weights, rho)  # (s, values)
        nxt = tuple(_solve_lstd(phi0, phi0 - mean_phi_end, mean_rho[:, i])
                    for i in range(game.values))
        change = _change(nxt, ws)
        ws = nxt
        history.append(change)
        policy = _Policy(game, basis, weights=ws)
        if change <= tolerance:
            converged = True
            break
    cost = Cost(method, per, s, len(history) * per * s, len(history) * per * s * steps)
    final = games.policy_gains(game, [basis.quadratic_matrix(w) for w in ws])
    radius = (game_expectation.mean_square_radius(game, final, horizon_s, check_points)
              if basis.quadratic else math.nan)
    return Learned(basis, ws, tuple(history), converged, cost, radius)


def _change(nxt, prev) -> float:
    if prev is None:
        return math.inf
    return max(float(np.abs(n - p).max()) / max(1e-300, float(np.abs(n).max()))
               for n, p in zip(nxt, prev, strict=True))


def _exploration(rng: np.random.Generator, s: int, m: int, scale: float):
    """e(t) = scale sum_k sin(w_k t + c_k), 4 random frequencies in [0.5, 5] rad/s per
    state and channel."""
    freq = rng.uniform(0.5, 5.0, (s, m, 4))
    phase = rng.uniform(0.0, 2 * math.pi, (s, m, 4))

    def e(t):
        return scale * np.sin(freq * t + phase).sum(axis=-1)  # (s, m)
    return e


def _learn_off_policy(game, horizon_s, basis, states, steps, tolerance, max_iterations, rng,
                      gains, state_scale, check_points) -> Learned:
    if game.parameters:
        raise GameError("off_policy: expected a game at a fixed parameter (the recorded "
                        "intervals were flown at one a), found random parameters")
    if not basis.quadratic:
        raise GameError("off_policy: expected the quadratic basis, found higher degrees")
    n = game.n
    sizes = [bj.shape[1] for bj in game.b]
    unknowns = len(basis.terms) + n * sum(sizes)
    s = 4 * unknowns if states is None else states
    x0 = rng.normal(0.0, state_scale, (s, n))
    t0 = rng.uniform(0.0, 20.0, s)[:, None, None]  # each interval at its own point of e(t)
    explore = [_exploration(rng, s, m, state_scale) for m in sizes]
    behaviour = [np.asarray(k, dtype=float) for k in gains]

    def f(t, x):
        us = [-_apply(k, x) + e(t) for k, e in zip(behaviour, explore, strict=True)]
        dx = _apply(game.a, x)
        for bj, uj in zip(game.b, us, strict=True):
            dx = dx + _apply(bj, uj)
        xx = (x[:, :, None] * x[:, None, :]).reshape(s, n * n)
        ux = [(uj[:, :, None] * x[:, None, :]).reshape(s, -1) for uj in us]
        return dx, np.concatenate([xx, *ux], axis=1)

    h = horizon_s / steps
    x_end, integrals = _rk4(f, x0, t0, h, steps)
    sxx = integrals[:, :n * n].reshape(s, n, n)  # int x x^T
    sux, at = [], n * n
    for m in sizes:
        sux.append(integrals[:, at:at + m * n].reshape(s, m, n))  # int u_b,j x^T
        at += m * n
    dphi = basis(x_end) - basis(x0)
    ws, history, converged = None, [], False
    current = behaviour
    for _ in range(max_iterations):
        new_ws, us = [], []
        for w in games.stage_weights(game, current):
            cols = [dphi]
            for j, m in enumerate(sizes):
                v = sux[j] + _batch_mm(current[j], sxx)  # int (u_b,j + K_j x) x^T, (s, m, n)
                cols.append(-2.0 * v.reshape(s, m * n))
            theta = np.concatenate(cols, axis=1)
            y = -np.sum((w[None] * sxx).reshape(s, -1), axis=1)
            try:
                sol = smallmat.cho_solve(smallmat.cholesky(gram(theta)), project(theta, y))
            except np.linalg.LinAlgError:
                raise GameError("off_policy: expected exploration that excites every "
                                "unknown, found a singular regression") from None
            new_ws.append(sol[:len(basis.terms)])
            us.append(_split(sol[len(basis.terms):], sizes, n))
        current = tuple(games._solve(game.r[o][j], us[o][j]) for j, o in enumerate(game.owner))
        nxt = tuple(new_ws)
        change = _change(nxt, ws)
        ws = nxt
        history.append(change)
        if change <= tolerance:
            converged = True
            break
    cost = Cost("off_policy", 1, s, s, s * steps)  # recorded once, re-used every iteration
    radius = game_expectation.mean_square_radius(game, current, horizon_s, check_points)
    return Learned(basis, ws, tuple(history), converged, cost, radius)


def _batch_mm(k: np.ndarray, sxx: np.ndarray) -> np.ndarray:
    """K S for each S in the batch (s, n, n): (s, m, n), in order."""
    out = k[None, :, 0, None] * sxx[:, None, 0, :]
    for c in range(1, k.shape[1]):
        out = out + k[None, :, c, None] * sxx[:, None, c, :]
    return out


def _split(v: np.ndarray, sizes: Sequence[int], n: int) -> list[np.ndarray]:
    out, at = [], 0
    for m in sizes:
        out.append(v[at:at + m * n].reshape(m, n))
        at += m * n
    return out


def learned_gains(game: Game, learned: Learned) -> tuple[np.ndarray, ...]:
    """K_j of the learned values' quadratic parts (u_j = -K_j x)."""
    return games.policy_gains(game, learned.values)
