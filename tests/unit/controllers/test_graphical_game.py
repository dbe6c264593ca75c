"""The graphical game of docs/models.md 8.2: per-agent Riccati solutions, distributed gains,
cross-weights, and a network that synchronises."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg as scipy_linalg

from controllers.cooperative import (
    CooperativeError,
    Graph,
    closed_loop,
    converges,
    double_integrator,
    game_cost,
    graphical_game,
    lqr_gain,
    simulate,
)

A, B = double_integrator(2)
Q, R = np.eye(4), np.eye(2)
# a tree pinned at 1, a chord 2 -> 3 and a cycle 4 -> 5 -> 4: in-degrees 0..2
EDGES = [(1, 2), (1, 3), (2, 3), (3, 4), (4, 5), (5, 4)]
GRAPH = Graph.from_edges(EDGES, pinned=[1])


def test_each_agent_solves_its_own_riccati_equation():
    game = graphical_game(GRAPH, A, B, Q, R)
    weight = GRAPH.adjacency.sum(axis=1) + GRAPH.pinning  # d_i + g_i: 1, 1, 2, 2, 1
    assert weight.tolist() == [1.0, 1.0, 2.0, 2.0, 1.0]
    for i, p in enumerate(game.riccati):
        residual = A.T @ p + p @ A + Q - weight[i] ** 2 * p @ B @ np.linalg.solve(R, B.T) @ p
        assert np.abs(residual).max() < 1e-9
        assert np.all(np.linalg.eigvalsh(p) > 0)
        np.testing.assert_allclose(game.gains[i], weight[i] * np.linalg.solve(R, B.T @ p),
                                   rtol=1e-12)
    # an agent with d_i + g_i = 1 has the local LQR gain itself
    k_lqr, _ = lqr_gain(A, B, Q, R)
    np.testing.assert_allclose(game.gains[0], k_lqr, rtol=1e-9)
    # and a weight of 2 is the LQR design of the loop whose input enters as 2 B
    np.testing.assert_allclose(game.gains[2], lqr_gain(A, 2.0 * B, Q, R)[0], rtol=1e-9)


def test_the_policy_is_distributed_and_the_network_synchronises():
    """Block (i, j) of the closed loop is zero unless i receives j (or i == j): each agent
    uses its own and its neighbours' states only. The closed loop is Hurwitz, and a
    simulated run from scattered starts converges; with every agent's input gain halved
    it still does (the individual loops are LQR loops)."""
    game = graphical_game(GRAPH, A, B, Q, R)
    cl = closed_loop(GRAPH, A, B, game.gains)
    n = A.shape[0]
    for i in range(5):
        for j in range(5):
            block = cl[i * n:(i + 1) * n, j * n:(j + 1) * n]
            if i != j and GRAPH.adjacency[i, j] == 0:
                assert not block.any(), (i, j)
    assert np.linalg.eigvals(cl).real.max() < 0
    assert converges(GRAPH, A, B, game.gains, perturbation=0.5)
    rng = np.random.default_rng(1)
    run = simulate(GRAPH, A, B, game.gains, rng.normal(0, 50, (5, 4)), np.zeros(4),
                   t_end_s=60.0, dt_s=0.01)
    assert run.converged(1e-3)


def test_the_cross_weights_follow_the_formulas():
    """Q^_ij = -a_ij (d_j + g_j)^2 P_j B R_j^-1 R_ij R_j^-1 B^T P_j is negative semi-definite
    for R_ij > 0; Q~_ij = -N_i a_ij (d_j + g_j) P_i B R_j^-1 B^T P_j, checked for one edge."""
    r_cross = {(i, j): 3.0 * np.eye(2) for j, i in EDGES}
    game = graphical_game(GRAPH, A, B, Q, R, r_cross)
    assert set(game.q_hat) == {(i, j) for j, i in EDGES}
    for m in game.q_hat.values():
        assert np.linalg.eigvalsh(0.5 * (m + m.T)).max() < 1e-9
    p3, p2 = game.riccati[2], game.riccati[1]  # agents 3 (two in-neighbours) and 2
    expected = -2 * 1.0 * 1.0 * p3 @ B @ B.T @ p2
    np.testing.assert_allclose(game.q_tilde[(3, 2)], expected, rtol=1e-12)
    np.testing.assert_allclose(game.q_hat[(3, 2)], -3.0 * p2 @ B @ B.T @ p2, rtol=1e-12)


def test_per_agent_weights_and_ill_posed_inputs():
    qs = np.stack([np.eye(4) * (1 + i) for i in range(5)])
    game = graphical_game(GRAPH, A, B, qs, R)
    assert not np.allclose(game.riccati[0], game.riccati[1])  # same weight, other Q
    with pytest.raises(CooperativeError, match="agent 9 receiving none"):
        graphical_game(Graph.from_edges([(1, 2)], pinned=[1], agents=[9]), A, B, Q, R)
    with pytest.raises(CooperativeError, match="one q or 5"):
        graphical_game(GRAPH, A, B, qs[:3], R)
    with pytest.raises(CooperativeError, match="R_ij for edge 1-2"):
        graphical_game(GRAPH, A, B, Q, R, {(3, 1): np.eye(2)})


# --------------------------------------------------------------- Nash, numerically
R_CROSS = {(i, j): 3.0 * np.eye(2) for j, i in EDGES}


def running_cost(game, i, e, gains):
    """Agent i's integrand at global errors ``e`` (T, N, n), from the definitions: the
    local errors delta, the policies u = -K delta, and the cross-weighted terms."""
    g = GRAPH
    delta = np.einsum("ij,tjn->tin", g.lg, e)
    u = -np.einsum("imn,tin->tim", gains, delta)
    n_i = int((g.adjacency[i] > 0).sum())
    r = np.einsum("tn,nm,tm->t", delta[:, i], Q, delta[:, i]) \
        + np.einsum("tm,mk,tk->t", u[:, i], R, u[:, i])
    for j in np.flatnonzero(g.adjacency[i] > 0):
        key = (g.labels[i], g.labels[j])
        r += np.einsum("tm,mk,tk->t", u[:, j], R_CROSS[key], u[:, j])
        r += (2.0 / n_i) * np.einsum("tn,nm,tm->t", delta[:, i], game.q_tilde[key], delta[:, j])
        r += np.einsum("tn,nm,tm->t", delta[:, j], game.q_hat[key], delta[:, j])
    return r, delta, u


def test_the_policies_satisfy_the_coupled_hj_equations():
    """H_i = r_i + dV_i/dt = 0 with V_i = delta_i^T P_i delta_i, at random states, every
    agent playing its policy: the cross-weights cancel the neighbours' inputs."""
    game = graphical_game(GRAPH, A, B, Q, R, R_CROSS)
    e = np.random.default_rng(3).normal(0.0, 10.0, (50, 5, 4))
    for i in range(5):
        r, delta, u = running_cost(game, i, e, game.gains)
        w = GRAPH.adjacency[i].sum() + GRAPH.pinning[i]
        d_delta = delta[:, i] @ A.T + w * u[:, i] @ B.T \
            - np.einsum("j,tjm->tm", GRAPH.adjacency[i], u) @ B.T
        hamiltonian = r + 2.0 * np.einsum("tn,nm,tm->t", delta[:, i], game.riccati[i], d_delta)
        assert np.abs(hamiltonian).max() < 1e-9 * np.abs(r).max()


def test_the_cost_is_the_value_and_matches_a_long_numerical_integration():
    game = graphical_game(GRAPH, A, B, Q, R, R_CROSS)
    e0 = np.random.default_rng(5).normal(0.0, 10.0, (5, 4))
    delta0 = GRAPH.lg @ e0
    closed = closed_loop(GRAPH, A, B, game.gains)
    dt, steps = 0.005, 16_000  # 80 s: every error below 1e-6 of its start
    phi = scipy_linalg.expm(closed * dt)
    e = np.empty((steps + 1, 20))
    e[0] = e0.reshape(-1)
    for k in range(steps):
        e[k + 1] = phi @ e[k]
    assert np.abs(e[-1]).max() < 1e-6 * np.abs(e0).max()
    for i, label in enumerate(GRAPH.labels):
        exact = game_cost(game, A, B, Q, R, label, game.gains, e0, R_CROSS)
        assert exact == pytest.approx(delta0[i] @ game.riccati[i] @ delta0[i], rel=1e-9)
        r, _, _ = running_cost(game, i, e.reshape(-1, 5, 4), game.gains)
        integrated = float(np.sum(0.5 * (r[1:] + r[:-1])) * dt)
        assert integrated == pytest.approx(exact, rel=1e-4)


def test_no_agent_lowers_its_own_cost_by_changing_its_gain_alone():
    """>= 100 random unilateral changes per agent (gain entries scaled by 1 + N(0, 0.3), and
    a third scaled wholesale by U(0.2, 3)): none costs that agent less (unstable ones cost
    infinity); the smallest increase is reported in the assertion message."""
    game = graphical_game(GRAPH, A, B, Q, R, R_CROSS)
    rng = np.random.default_rng(13)
    e0 = rng.normal(0.0, 10.0, (5, 4))
    for i, label in enumerate(GRAPH.labels):
        best = game_cost(game, A, B, Q, R, label, game.gains, e0, R_CROSS)
        gains = game.gains.copy()
        smallest = math.inf
        for trial in range(120):
            k = game.gains[i] * (1.0 + 0.3 * rng.normal(size=game.gains[i].shape))
            if trial % 3 == 0:
                k = float(rng.uniform(0.2, 3.0)) * game.gains[i]
            gains[i] = k
            smallest = min(smallest, game_cost(game, A, B, Q, R, label, gains, e0, R_CROSS)
                           - best)
        gains[i] = game.gains[i]
        assert smallest > 0.0, (label, smallest)
