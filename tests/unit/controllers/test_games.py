"""Differential games under random parameters (docs/models.md section 9): the references
against closed forms and LAPACK, and integral-RL policy iteration against the references,
on-policy and off-policy, with the expectation at MPCM points or by Monte Carlo."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg

from controllers import game_expectation, games
from controllers.game_learning import Basis, learn
from controllers.games import GameError
from estimators import mpcm

LEARN_TOL = 1e-4  # the issue's: learned W within 1e-4 relative of the Riccati solution


def aircraft(drag: float = 1.0, gamma: float = 2.0, random: bool = False) -> games.Game:
    """The seed's example, v' = -K v + F_u + F_d, Q = R = 1; K ~ U(0.5, 1.5) if random."""
    if random:
        return games.zero_sum([[0.0]], [[1.0]], [[1.0]], [[1.0]], [[1.0]], gamma,
                              a_terms=[[[-1.0]]], parameters=[mpcm.Uniform(0.5, 1.5)])
    return games.zero_sum([[-drag]], [[1.0]], [[1.0]], [[1.0]], [[1.0]], gamma)


def random_system(seed: int = 3, n: int = 4) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, n)) * 0.5
    a -= (np.linalg.eigvals(a).real.max() + 0.4) * np.eye(n)  # stable
    return a, rng.normal(size=(n, 2)), 0.5 * rng.normal(size=(n, 1))


def rel(a, b) -> float:
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max())


def test_the_zero_sum_riccati_solution_against_its_closed_form_and_gamma_star():
    # scalar: (1/R - 1/gamma^2) P^2 + 2 K P - Q = 0, gamma* = 1 / sqrt(1/R + K^2/Q)
    for drag, gamma in ((1.0, 2.0), (0.5, 1.2), (2.0, 5.0)):
        g = aircraft(drag, gamma)
        p = games.game_riccati(g)[0, 0]
        s = 1.0 - 1.0 / gamma**2
        assert p == pytest.approx((-drag + math.sqrt(drag**2 + s)) / s, rel=1e-12)
        assert games.smallest_gamma(g) == pytest.approx(1 / math.sqrt(1 + drag**2), rel=1e-8)
    with pytest.raises(GameError, match=r"gamma: expected a level above the smallest feasible "
                                        r"one \(0\.7071"):
        games.game_riccati(aircraft(1.0, 0.7))


def test_the_zero_sum_riccati_solution_satisfies_its_equation_and_meets_lapack():
    a, b, c = random_system()
    q, r = np.diag([1.0, 2.0, 0.5, 1.0]), np.diag([1.0, 0.5])
    g = games.zero_sum(a, b, c, q, r, 3.0)
    p = games.game_riccati(g)
    big_g = b @ np.linalg.solve(r, b.T) - c @ c.T / 9.0
    res = a.T @ p + p @ a + q - p @ big_g @ p
    assert np.abs(res).max() <= 1e-9 * np.abs(p).max()
    assert games.residuals(g, (p,))[0] <= 1e-9
    assert np.linalg.eigvals(a - big_g @ p).real.max() < 0
    # gamma -> infinity: the LQR Riccati equation, as LAPACK solves it
    p_inf = games.game_riccati(games.zero_sum(a, b, c, q, r, 1e8))
    assert rel(p_inf, linalg.solve_continuous_are(a, b, q, r)) <= 1e-9
    star = games.smallest_gamma(g)
    assert 0 < star < 3.0
    games.game_riccati(games.zero_sum(a, b, c, q, r, star * 1.001))
    with pytest.raises(GameError, match="smallest feasible"):
        games.game_riccati(games.zero_sum(a, b, c, q, r, star * 0.999))


def nash_game(players: int = 2, seed: int = 5) -> games.Game:
    a, _, _ = random_system(seed)
    rng = np.random.default_rng(seed + 1)
    bs = [rng.normal(size=(4, 1)) for _ in range(players)]
    qs = [(i + 1.0) * np.eye(4) for i in range(players)]
    rs = [[(1.0 if i == j else 0.3 + 0.1 * j) * np.eye(1) for j in range(players)]
          for i in range(players)]
    return games.nash(a, bs, qs, rs)


@pytest.mark.parametrize("players", [2, 3])
def test_the_nash_solution_satisfies_every_coupled_equation(players):
    g = nash_game(players)
    ps = games.nash_riccati(g)
    ks = [np.linalg.solve(g.r[i][i], g.b[i].T @ ps[i]) for i in range(players)]
    ac = g.a - sum(b @ k for b, k in zip(g.b, ks, strict=True))
    for i in range(players):
        res = ac.T @ ps[i] + ps[i] @ ac + g.q[i] + sum(
            ks[j].T @ g.r[i][j] @ ks[j] for j in range(players))
        assert np.abs(res).max() <= 1e-8 * max(1.0, np.abs(ps[i]).max())
    assert max(games.residuals(g, ps)) <= 1e-8
    assert np.linalg.eigvals(ac).real.max() < 0
    # one player only: the coupled equations are that player's LQR Riccati equation
    solo = games.nash(g.a, g.b[:1], g.q[:1], [[g.r[0][0]]])
    assert rel(games.nash_riccati(solo)[0],
               linalg.solve_continuous_are(g.a, g.b[0], g.q[0], g.r[0][0])) <= 1e-9


@pytest.mark.parametrize("off_policy", [False, True], ids=["on_policy", "off_policy"])
@pytest.mark.parametrize("which", ["aircraft", "random4", "nash2"])
def test_irl_learns_the_riccati_solution_at_a_fixed_parameter(which, off_policy):
    if which == "aircraft":
        g = aircraft()
    elif which == "random4":
        a, b, c = random_system()
        g = games.zero_sum(a, b, c, np.eye(4), np.eye(2), 3.0)
    else:
        g = nash_game(2)
    ref = games.reference(g)
    got = learn(g, 0.5, off_policy=off_policy, seed=2)
    assert got.converged and got.iterations <= 15
    for p_learned, p_ref in zip(got.values, ref, strict=True):
        assert rel(p_learned, p_ref) <= LEARN_TOL
    assert got.mean_square_radius < 1.0
    assert got.cost.method == ("off_policy" if off_policy else "fixed")
    if off_policy:  # recorded once, re-used by every iteration
        assert got.cost.intervals == got.cost.states
    else:
        assert got.cost.intervals == got.iterations * got.cost.states


def test_a_quartic_basis_learns_the_quadratic_value_with_zero_higher_terms():
    a, b, c = random_system(n=2)
    g = games.zero_sum(a, b, c, np.eye(2), np.eye(2), 3.0)
    basis = Basis.polynomial(2, degree=4)
    assert len(basis.terms) == 3 + 5
    got = learn(g, 0.5, basis=basis, seed=1)
    assert got.converged
    assert rel(got.values[0], games.game_riccati(g)) <= LEARN_TOL
    quartic = got.weights[0][[len(t) == 4 for t in basis.terms]]
    assert np.abs(quartic).max() <= 1e-5 * np.abs(got.weights[0]).max()


def test_the_expected_solution_is_exact_without_parameters_and_tends_to_the_mean_plant():
    g = aircraft()
    assert rel(game_expectation.expected_solution(g, 0.5).values[0], games.game_riccati(g)) <= 1e-10
    gr = aircraft(random=True)
    mean_a = gr.a_at(gr.mean_parameters()[None, :])[0]
    fine = game_expectation.expected_solution(gr, 0.005)
    # a redrawn every T: the interval's second-order terms in T vanish as T -> 0
    assert rel(fine.values[0], games.game_riccati(gr, mean_a)) <= 1e-3
    coarse = game_expectation.expected_solution(gr, 2.0)
    assert rel(coarse.values[0], games.game_riccati(gr, mean_a)) > 1e-2
    assert coarse.reference_error <= 1e-12


def test_mpcm_learning_reaches_the_expected_reference_where_monte_carlo_does_not():
    """MPCM with 3 points (the issue allows 10) lands within 1 % (here: 1e-5) of the
    expected-value reference; Monte Carlo with 100x its simulated intervals is still off by
    more than 100x MPCM's error in every one of 5 seeds (its error falls as
    1/sqrt(draws): ~9 % at one draw per state)."""
    g = aircraft(random=True)
    ref = game_expectation.expected_solution(g, 0.5).values[0]
    mp = learn(g, 0.5, points=3, seed=0)
    err_mpcm = rel(mp.values[0], ref)
    assert err_mpcm <= 1e-5
    for seed in range(5):
        mc = learn(g, 0.5, monte_carlo=100 * 3, states=mp.cost.states, seed=seed)
        assert mc.cost.intervals >= 100 * mp.cost.intervals * mc.iterations / mp.iterations
        assert rel(mc.values[0], ref) > 100 * err_mpcm
    # one point is the mean parameter: the Jensen gap, not the expectation
    assert rel(learn(g, 0.5, points=1).values[0], ref) > 1e-2


def test_two_random_parameters_on_a_tensor_grid():
    a, b, c = random_system()
    terms = [np.diag([-1.0, 0, 0, 0]), np.diag([0, 0, -1.0, 0])]
    g = games.zero_sum(a, b, c, np.eye(4), np.eye(2), 3.0, a_terms=terms,
                       parameters=[mpcm.Uniform(-0.3, 0.3), mpcm.Normal(0.0, 0.2)])
    ref = game_expectation.expected_solution(g, 0.5, points=20)
    got = learn(g, 0.5, points=[3, 3], seed=4)
    assert got.cost.points_per_interval == 9
    assert rel(got.values[0], ref.values[0]) <= 1e-3


def test_bad_games_and_policies_are_refused_with_what_was_expected():
    with pytest.raises(GameError, match="gamma: expected a positive number"):
        games.zero_sum([[-1.0]], [[1.0]], [[1.0]], [[1.0]], [[1.0]], -1.0)
    with pytest.raises(GameError, match=r"R: expected positive definite"):
        games.zero_sum([[-1.0]], [[1.0]], [[1.0]], [[1.0]], [[0.0]], 2.0)
    with pytest.raises(GameError, match=r"B: expected a 1 x any matrix"):
        games.zero_sum([[-1.0]], [[1.0], [2.0]], [[1.0]], [[1.0]], [[1.0]], 2.0)
    with pytest.raises(GameError, match="one matrix A_p per random parameter"):
        games.zero_sum([[-1.0]], [[1.0]], [[1.0]], [[1.0]], [[1.0]], 2.0,
                       parameters=[mpcm.Uniform(0, 1)])
    with pytest.raises(GameError, match="stabilising in the mean"):
        learn(aircraft(), 0.5, initial=[[[-3.0]], [[0.0]]])
    with pytest.raises(GameError, match="smallest feasible"):
        learn(aircraft(gamma=0.5), 0.5)
    with pytest.raises(GameError, match="off_policy: expected a game at a fixed parameter"):
        learn(aircraft(random=True), 0.5, off_policy=True)


def test_learning_is_deterministic():
    g = aircraft(random=True)
    one, two = learn(g, 0.5, points=3, seed=7), learn(g, 0.5, points=3, seed=7)
    assert one.weights[0].tobytes() == two.weights[0].tobytes()
    assert one.history == two.history


def test_the_basis_gradient_and_quadratic_weights_agree():
    basis = Basis.polynomial(3, degree=4)
    rng = np.random.default_rng(0)
    w, x = rng.normal(size=len(basis.terms)), rng.normal(size=(5, 3))
    h = 1e-6
    num = np.stack([(basis(x + h * e) @ w - basis(x - h * e) @ w) / (2 * h)
                    for e in np.eye(3)], axis=-1)
    assert basis.gradient(x, w) == pytest.approx(num, rel=1e-6, abs=1e-8)
    p = np.array([[2.0, 0.5, -1.0], [0.5, 1.0, 0.2], [-1.0, 0.2, 3.0]])
    wq = Basis.polynomial(3).quadratic_weights(p)
    assert Basis.polynomial(3)(x) @ wq == pytest.approx(np.einsum("si,ij,sj->s", x, p, x))
    assert Basis.polynomial(3).quadratic_matrix(wq) == pytest.approx(p)
