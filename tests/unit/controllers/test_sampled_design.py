"""The sampled-data design (docs/models.md 8.4): the discrete Riccati gains, the loop as the
companions run it, and its exact margins against brute force and the continuous limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg

from controllers.cooperative import CooperativeError, Graph, double_integrator, lqr_gain
from controllers.formation import sampled_plant
from controllers.riccati import dlqr_gain
from controllers.sampled import (
    rotation,
    sampled_game_gains,
    sampled_loop,
    sampled_lqr_gain,
    sampled_margins,
    strong_components,
)

Q, R = np.diag([1.0, 1.0, 2.0, 2.0]), 0.5 * np.eye(2)


def test_dlqr_solves_the_discrete_riccati_equation_as_lapack_does():
    for dt in (0.05, 0.5, 2.0):
        ad, bd = sampled_plant(dt)
        k, p = dlqr_gain(ad, bd, Q, R)
        ref = linalg.solve_discrete_are(ad, bd, Q, R)
        assert p == pytest.approx(ref, rel=1e-9, abs=1e-12)
        assert k == pytest.approx(np.linalg.solve(R + bd.T @ ref @ bd, bd.T @ ref @ ad),
                                  rel=1e-9)
        assert np.abs(np.linalg.eigvals(ad - bd @ k)).max() < 1.0
    with pytest.raises(CooperativeError, match="stabilisable"):
        dlqr_gain(np.diag([2.0, 1.0]), np.array([[0.0], [1.0]]), np.eye(2), np.eye(1))


def test_the_sampled_gain_tends_to_the_continuous_one():
    a, b = double_integrator(2)
    k_c = lqr_gain(a, b, Q, R)[0]
    err = [np.abs(sampled_lqr_gain(*sampled_plant(dt), Q, R, dt) - k_c).max()
           for dt in (0.1, 0.01, 0.001)]
    assert err[0] > err[1] > err[2] and err[2] < 2e-3 * np.abs(k_c).max()


def test_the_sampled_game_gain_is_the_lqr_gain_of_the_weighted_local_loop():
    g = Graph.from_edges([(1, 2), (3, 2)], pinned=[1, 3])  # 2 hears 1 and 3: d + g = 2
    ad, bd = sampled_plant(0.2)
    k = sampled_game_gains(g, ad, bd, Q, R, 0.2)
    two = g.labels.index(2)
    ref = sampled_lqr_gain(ad, bd, Q, R / 4.0, 0.2) / 2.0
    assert k[two] == pytest.approx(ref, rel=1e-12)
    # the local loop A_d - (d + g) B_d K is agent 2's optimal one: Schur
    assert np.abs(np.linalg.eigvals(ad - 2.0 * bd @ k[two])).max() < 1.0


def test_the_loop_state_carries_the_neighbours_last_inputs():
    """Agent 3 hears 2 (one tick old, predicted without its input); 2 is pinned. One step
    of the closed loop from an error on 2 alone, against the law written out."""
    g = Graph.from_edges([(2, 3)], pinned=[2])
    ad, bd = sampled_plant(0.5)
    k = sampled_lqr_gain(ad, bd, Q, R, 0.5)
    m = sampled_loop(g, ad, bd, k, gain=0.8, phase_rad=0.3)
    delta = np.array([1.0, -2.0, 0.5, 0.1, 0.0, 0.0, 0.0, 0.0])
    u_prev = np.array([0.3, -0.2, 0.7, 0.4])  # agents 2 and 3
    pert = rotation(0.8, 0.3)
    u2 = pert @ k @ -delta[:4]
    u3 = pert @ k @ (-(delta[4:] - delta[:4]) - bd @ u_prev[:2])
    nxt = m @ np.concatenate([delta, u_prev])
    assert nxt[8:] == pytest.approx(np.concatenate([u2, u3]), abs=1e-12)
    assert nxt[:4] == pytest.approx(ad @ delta[:4] + bd @ u2, abs=1e-12)
    assert nxt[4:8] == pytest.approx(ad @ delta[4:] + bd @ u3, abs=1e-12)


def test_strong_components_split_cycles_from_the_tree():
    adj = np.zeros((5, 5))
    for j, i in ((0, 1), (1, 2), (2, 1), (2, 3), (4, 3)):  # 1 <-> 2 a cycle
        adj[i, j] = 1.0
    assert strong_components(adj) == [(0,), (1, 2), (3,), (4,)]


def random_graph(rng) -> Graph:
    n = int(rng.integers(2, 5))
    edges = [(j, i) for i in range(1, n + 1) for j in range(1, n + 1)
             if i != j and rng.random() < 0.35]
    pinned = sorted(rng.choice(np.arange(1, n + 1), size=int(rng.integers(1, n + 1)),
                               replace=False).tolist())
    return Graph.from_edges(edges, pinned, agents=range(1, n + 1))


def stable(m: np.ndarray) -> bool:
    return bool(np.abs(np.linalg.eigvals(m)).max() < 1.0)


def network_loop(g: Graph, ad, bd, k, gain=1.0, phase=0.0) -> np.ndarray:
    """`sampled_loop` of the whole network written with Kronecker products (LAPACK): the
    brute force's own model of the law, sharing no code with the library's."""
    n = len(g.labels)
    ks = np.broadcast_to(k, (n, 2, 4)) if np.ndim(k) == 2 else k
    pk = linalg.block_diag(*(rotation(gain, phase) @ ki for ki in ks))
    f_delta = -pk @ np.kron(g.lg, np.eye(4))
    f_u = -pk @ np.kron(g.adjacency, bd)
    ib = np.kron(np.eye(n), bd)
    return np.block([[np.kron(np.eye(n), ad) + ib @ f_delta, ib @ f_u], [f_delta, f_u]])


def test_sampled_margins_match_a_brute_force_sweep_on_random_pinned_graphs():
    """100 random pinned graphs of 2-4 agents, LQR or game gains, dt 0.1-1 s: the whole
    network's closed loop (`network_loop`, no decomposition) is stable at every odd degree
    below the reported margin (halfway between the search's 2 deg grid points) and at 25
    gains across the reported range, and unstable just past each (0.5 deg, 1 %)."""
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 100:
        g = random_graph(rng)
        dt = float(rng.choice([0.1, 0.3, 0.5, 1.0]))
        ad, bd = sampled_plant(dt)
        game = bool(rng.random() < 0.5)
        if not g.spanning_tree():
            continue
        k = sampled_game_gains(g, ad, bd, Q, R, dt) if game \
            else sampled_lqr_gain(ad, bd, Q, R, dt)
        assert network_loop(g, ad, bd, k, 0.7, 0.4) == pytest.approx(
            sampled_loop(g, ad, bd, k, 0.7, 0.4), abs=1e-12)
        m = sampled_margins(g, ad, bd, k)
        if m.phase_margin_deg is None:  # a cycle can make the nominal loop unstable
            assert not stable(network_loop(g, ad, bd, k))
            continue
        checked += 1
        phase = m.phase_margin_deg
        for deg in np.arange(1.0, phase - 0.5, 2.0):  # between the search's grid points
            assert stable(network_loop(g, ad, bd, k, 1.0, math.radians(deg))), (g, deg)
        assert not stable(network_loop(g, ad, bd, k, 1.0, math.radians(phase + 0.5)))
        low, high = m.gain_margin_low, min(m.gain_margin_high, 1e3)
        for gain in np.geomspace(max(low, 1e-3) * 1.02, high / 1.02, 25):
            assert stable(network_loop(g, ad, bd, k, gain)), (g, gain)
        if low > 0.0:
            assert not stable(network_loop(g, ad, bd, k, low / 1.01))
        if math.isfinite(m.gain_margin_high):
            assert not stable(network_loop(g, ad, bd, k, m.gain_margin_high * 1.01))


def test_sampled_margins_tend_to_the_continuous_boundary_as_dt_goes_to_0():
    """With the continuous gains sampled ever finer, the phase margin of a graph with a
    cycle tends to the continuous network's exact one (its eigenvalues, bisected)."""
    g = Graph.from_edges([(1, 2), (2, 3), (3, 2)], pinned=[1])
    a, b = double_integrator(2)
    k = lqr_gain(a, b, Q, R)[0]
    n = len(g.labels)

    def hurwitz(phase):
        closed = np.kron(np.eye(n), a) - np.kron(g.lg, b @ rotation(1.0, phase) @ k)
        return np.linalg.eigvals(closed).real.max() < 0

    lo, hi = 0.0, math.pi
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if hurwitz(mid) else (lo, mid)
    continuous = math.degrees(lo)
    gaps = [abs(sampled_margins(g, *sampled_plant(dt), k).phase_margin_deg - continuous)
            for dt in (0.1, 0.01, 0.001)]
    assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 0.2, (continuous, gaps)
