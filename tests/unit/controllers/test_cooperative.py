"""Local LQR cooperative tracking (docs/models.md 8.1): gains, lambda_R, margins, the theorem."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.cooperative import (
    CooperativeError,
    Graph,
    converges,
    double_integrator,
    lqr_gain,
    margins,
    simulate,
)

A, B = double_integrator(2)
Q, R = np.eye(4), np.eye(2)
K, P = lqr_gain(A, B, Q, R)


def test_the_lqr_gain_solves_the_riccati_equation():
    residual = A.T @ P + P @ A + Q - P @ B @ np.linalg.solve(R, B.T) @ P
    assert np.abs(residual).max() < 1e-9
    assert np.all(np.linalg.eigvalsh(P) > 0) and np.allclose(K, np.linalg.solve(R, B.T @ P))


def test_a_directed_tree_pinned_at_its_root_has_the_single_agent_margins():
    tree = Graph.from_edges([(1, 2), (1, 3), (3, 4), (3, 5)], pinned=[1])
    m = margins(tree)
    assert m.spanning_tree and np.allclose(m.eigenvalues, 1.0) and m.lambda_r == pytest.approx(1.0)
    assert m.phase_margin_deg == pytest.approx(60.0) and m.gain_margin_low == pytest.approx(0.5)


def test_an_added_edge_or_pinned_agent_moves_lambda_r_as_the_eigenvalues_say():
    for edges, pinned in (([(1, 2), (2, 3), (3, 2)], [1]), ([(1, 2), (2, 3)], [1, 3]),
                          ([(1, 2), (2, 3), (1, 3), (3, 1)], [1])):
        g = Graph.from_edges(edges, pinned)
        n = len(g.labels)
        lg = np.zeros((n, n))  # built independently of Graph's Laplacian
        for j, i in edges:
            lg[i - 1, j - 1] -= 1.0
            lg[i - 1, i - 1] += 1.0
        for i in pinned:
            lg[i - 1, i - 1] += 1.0
        assert margins(g).lambda_r == pytest.approx(np.linalg.eigvals(lg).real.min())
    assert margins(Graph.from_edges([(1, 2), (2, 3), (3, 2)], [1])).lambda_r != pytest.approx(1.0)


def test_no_spanning_tree_gives_no_margin_explicitly():
    m = margins(Graph.from_edges([(1, 2)], pinned=[1], agents=[3]))  # 3 hears nobody
    assert not m.spanning_tree and m.phase_margin_deg is None and m.gain_margin_low is None
    assert m.to_json()["phase_margin_deg"] is None


def random_pinned_digraph(rng, n: int) -> Graph:
    """A random tree rooted at agent 1 (pinned), plus random extra edges and pins."""
    edges = {(int(rng.integers(1, i)), i) for i in range(2, n + 1)}
    for _ in range(int(rng.integers(0, n))):
        j, i = (int(v) for v in rng.choice(np.arange(1, n + 1), 2, replace=False))
        edges.add((j, i))
    pinned = {1, *(int(v) for v in rng.choice(np.arange(1, n + 1), int(rng.integers(0, 2))))}
    return Graph.from_edges(sorted(edges), sorted(pinned))


def test_every_perturbation_inside_the_guarantee_converges_over_200_graphs():
    rng = np.random.default_rng(19)
    checked = 0
    for _ in range(200):
        g = random_pinned_digraph(rng, int(rng.integers(2, 8)))
        m = margins(g)
        assert m.spanning_tree and m.gain_margin_low is not None
        for k in np.geomspace(m.gain_margin_low * (1 + 1e-6), 50.0, 6):
            assert converges(g, A, B, K, k), (g, k)
        if m.phase_margin_deg is not None:
            for phi in np.linspace(-1, 1, 5) * math.radians(m.phase_margin_deg) * (1 - 1e-6):
                assert converges(g, A, B, K, complex(math.cos(phi), math.sin(phi))), (g, phi)
        checked += 1
    assert checked == 200


def test_ill_posed_designs_say_what_was_expected():
    with pytest.raises(CooperativeError, match="R positive definite"):
        lqr_gain(A, B, Q, -np.eye(2))
    with pytest.raises(CooperativeError, match="shape"):
        lqr_gain(A, B, np.eye(3), R)
    with pytest.raises(CooperativeError, match="two agents"):
        Graph.from_edges([(1, 1)], [1])


def start(n: int, seed: int = 4):
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, 10.0, (n, 4)), np.array([0.0, 0.0, 2.0, -1.0])


def test_a_pinned_tree_synchronises_and_a_cut_off_agent_does_not():
    tree = Graph.from_edges([(1, 2), (2, 3), (3, 4)], pinned=[1])
    x0, lead = start(4)
    assert simulate(tree, A, B, K, x0, lead, t_end_s=30.0).converged()
    cut = Graph.from_edges([(1, 2), (2, 3)], pinned=[1], agents=[4])  # 4 hears nobody
    run = simulate(cut, A, B, K, x0, lead, t_end_s=30.0)
    assert not run.converged() and run.errors[-1, 3] > 1.0  # its error grows with time


def test_simulation_agrees_with_the_closed_loop_inside_and_outside_the_guarantee():
    rng = np.random.default_rng(8)
    for _ in range(20):  # a sample of the theorem's graphs, now in the time domain
        g = random_pinned_digraph(rng, int(rng.integers(2, 6)))
        x0, lead = start(len(g.labels), int(rng.integers(0, 1000)))
        k = margins(g).gain_margin_low * 1.01
        assert converges(g, A, B, K, k)
        assert simulate(g, A, B, K, x0, lead, t_end_s=60.0, gain=k).converged(1e-2)
    tree = Graph.from_edges([(1, 2)], pinned=[1])
    x0, lead = start(2)
    assert not simulate(tree, A, B, K, x0, lead, t_end_s=60.0, gain=-0.5).converged()


def test_an_input_delay_eats_the_phase_margin():
    tree = Graph.from_edges([(1, 2), (2, 3)], pinned=[1])
    x0, lead = start(3)
    assert simulate(tree, A, B, K, x0, lead, t_end_s=40.0, delay_s=0.1).converged()
    assert not simulate(tree, A, B, K, x0, lead, t_end_s=40.0, delay_s=1.5).converged()


def test_the_fixed_order_riccati_solution_is_scipys_to_rounding():
    from scipy import linalg

    from controllers.cooperative import lqr_gain

    rng = np.random.default_rng(21)
    for _ in range(20):
        n, m = rng.integers(1, 5), rng.integers(1, 3)
        a, b = rng.normal(size=(n, n)), rng.normal(size=(n, m))
        qq, rr = rng.normal(size=(n, n)), rng.normal(size=(m, m))
        q, r = qq @ qq.T + 0.1 * np.eye(n), rr @ rr.T + 0.5 * np.eye(m)
        k, p = lqr_gain(a, b, q, r)
        ref = linalg.solve_continuous_are(a, b, q, r)
        assert np.allclose(p, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
        assert np.allclose(k, np.linalg.solve(r, b.T @ ref), rtol=1e-8, atol=1e-9)
        assert np.array_equal(p, p.T)
