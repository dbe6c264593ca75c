"""The graphical game of MODELS.md 8.2: per-agent Riccati solutions, distributed gains,
cross-weights, and a network that synchronises."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.cooperative import (
    CooperativeError,
    Graph,
    closed_loop,
    converges,
    double_integrator,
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
