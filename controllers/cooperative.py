"""Cooperative tracking over a communication graph: local LQR gains and guaranteed margins.

docs/models.md section 8. Agents i = 1..N with x_i' = A x_i + B u_i track a leader
x_0' = A x_0 over a directed graph: ``a_ij > 0`` when i receives j's state (edge
j -> i), ``g_i > 0`` when i receives the leader's. With the Laplacian
L = D - A_adj and G = diag(g), the neighbourhood error is

    eps_i = sum_j a_ij (x_j - x_i) + g_i (x_0 - x_i),

and with u_i = K eps_i the global error obeys
delta' = (I (x) A - (L + G) (x) B K) delta: stable iff A - s B K is Hurwitz
for every eigenvalue s of L + G.

Local LQR design (8.1): K = R^-1 B^T P with P > 0 solving the continuous
algebraic Riccati equation. With lambda_R the smallest real part of the
eigenvalues of L + G (positive iff a spanning tree is rooted at a pinned
agent), the guaranteed margins are

    phase  +- arccos(1 / (2 lambda_R))     (none when lambda_R < 1/2)
    gain   [1 / (2 lambda_R), infinity)    (the loop gain may be scaled by any factor in it)

Graphical game (8.2): agent i's Riccati equation carries its in-degree and
pinning, A^T P_i + P_i A + Q_i - (d_i + g_i)^2 P_i B R_i^-1 B^T P_i = 0, and its
distributed policy is u_i = (d_i + g_i) R_i^-1 B^T P_i eps_i (docs/models.md writes
-(d_i + g_i) R_i^-1 B^T P_i delta_i with delta_i = -eps_i): one gain per agent.
The cross-weights Q~_ij and Q^_ij that decouple the coupled HJ equations are
returned with the design. Every function that takes a gain takes either one K
for all agents or an (N, m, n) array, one per agent.

The sampled-data design (8.4: the loop as the companions run it, its gains and exact
margins) is `controllers.sampled`.

A pure library: numpy and scipy, values in, values out; usable without the
simulator, like `estimators.mpcm`. What the companions fly with (the Riccati
solutions and the gains) and the margins the recorder reports are computed in a
fixed order (`controllers.riccati`, `comms.eigen`), so they are the same on every
machine; the other analyses (costs, simulations, robustness sweeps) use LAPACK.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy import linalg

from comms.eigen import eigvals
from comms.timebase import tick_at
from controllers.riccati import CooperativeError, lqr_gain, r_inv_bt_p


def double_integrator(dims: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """A, B of a double integrator per axis: x = (p, v), u the acceleration."""
    z, i = np.zeros((dims, dims)), np.eye(dims)
    return np.block([[z, i], [z, z]]), np.vstack([z, i])


@dataclass(frozen=True)
class Graph:
    """Agents ``labels``; ``adjacency[i, j] > 0``: agent i receives j's state; ``pinning[i] >
    0``: agent i receives the leader's."""

    labels: tuple[int, ...]
    adjacency: np.ndarray
    pinning: np.ndarray

    @classmethod
    def from_edges(cls, edges: Iterable[tuple[int, int]], pinned: Iterable[int],
                   agents: Iterable[int] = ()) -> Graph:
        """Unit weights; an edge (j, i) means i receives j's state."""
        edges, pinned = list(edges), list(pinned)
        labels = tuple(sorted({*agents, *pinned, *(x for e in edges for x in e)}))
        if not labels:
            raise CooperativeError("Graph: expected at least one agent, found none")
        index = {a: k for k, a in enumerate(labels)}
        adj = np.zeros((len(labels), len(labels)))
        for j, i in edges:
            if i == j:
                raise CooperativeError(f"Graph: expected edges between two agents, found {j}-{i}")
            adj[index[i], index[j]] = 1.0
        pin = np.zeros(len(labels))
        pin[[index[i] for i in pinned]] = 1.0
        return cls(labels, adj, pin)

    @property
    def laplacian(self) -> np.ndarray:
        return np.diag(self.adjacency.sum(axis=1)) - self.adjacency

    @property
    def lg(self) -> np.ndarray:
        """L + G."""
        return self.laplacian + np.diag(self.pinning)

    def spanning_tree(self) -> bool:
        """Every agent is reached from a pinned agent along edges j -> i."""
        reached = set(np.flatnonzero(self.pinning > 0).tolist())
        frontier = list(reached)
        while frontier:
            j = frontier.pop()
            for i in np.flatnonzero(self.adjacency[:, j] > 0).tolist():
                if i not in reached:
                    reached.add(i)
                    frontier.append(i)
        return len(reached) == len(self.labels)


@dataclass(frozen=True)
class Margins:
    """The guaranteed margins of a graph under local LQR feedback (None: no guarantee)."""

    eigenvalues: np.ndarray  # of L + G
    lambda_r: float  # smallest real part
    spanning_tree: bool
    phase_margin_deg: float | None  # +- this
    gain_margin_low: float | None  # the loop gain may be scaled by [this, infinity)

    def to_json(self) -> dict:
        return {"lambda_r": self.lambda_r, "spanning_tree": self.spanning_tree,
                "eigenvalues": [[float(z.real), float(z.imag)] for z in self.eigenvalues],
                "phase_margin_deg": self.phase_margin_deg, "gain_margin_low": self.gain_margin_low}


def margins(graph: Graph) -> Margins:
    """lambda_R of L + G and the margins docs/models.md 8.1 guarantees (none without a tree)."""
    eig = eigvals(graph.lg)  # fixed order: lambda_R goes into formation.csv and the metrics
    eig = eig[np.lexsort((eig.imag, eig.real))]
    lam = float(eig.real.min())
    tree = graph.spanning_tree()
    if not tree or lam <= 0:
        return Margins(eig, lam, tree, None, None)
    phase = math.degrees(math.acos(1.0 / (2.0 * lam))) if lam >= 0.5 else None
    return Margins(eig, lam, tree, phase, 1.0 / (2.0 * lam))


@dataclass(frozen=True)
class GameDesign:
    """The graphical game's solution (docs/models.md 8.2), agents in ``graph.labels`` order."""

    graph: Graph
    riccati: np.ndarray  # (N, n, n): P_i
    gains: np.ndarray  # (N, m, n): u_i = gains[i] @ eps_i
    q_tilde: dict[tuple[int, int], np.ndarray]  # by (i, j) labels, for each edge j -> i
    q_hat: dict[tuple[int, int], np.ndarray]


def graphical_game(graph: Graph, a: np.ndarray, b: np.ndarray, q, r,
                   r_cross=None) -> GameDesign:
    """Per-agent Riccati solutions, distributed gains and cross-weights of docs/models.md 8.2.

    ``q`` and ``r``: one matrix for every agent, or a sequence of one per agent;
    ``r_cross`` (R_ij, only in the cross-weight Q^_ij): one matrix, a mapping from (i, j)
    labels, or None for R_j. Agent i's Riccati equation is the LQR one with R_i scaled
    by 1 / (d_i + g_i)^2, so an agent that receives nothing (d_i + g_i = 0) has no
    design: that is an error naming it.
    """
    a, b = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (a, b))
    labels, n_agents = graph.labels, len(graph.labels)
    qs, rs = (per_agent(name, v, n_agents) for name, v in (("q", q), ("r", r)))
    weight = graph.adjacency.sum(axis=1) + graph.pinning  # d_i + g_i
    for i, w in enumerate(weight):
        if w <= 0:
            raise CooperativeError(f"graphical_game: expected every agent to receive a state "
                                   f"(d_i + g_i > 0), found agent {labels[i]} receiving none")
    riccati, gains = [], []
    for i in range(n_agents):
        _, p_i = lqr_gain(a, b, qs[i], rs[i] / weight[i] ** 2)
        riccati.append(p_i)
        gains.append(weight[i] * r_inv_bt_p(rs[i], b, p_i))
    neighbours = (graph.adjacency > 0).sum(axis=1)
    q_tilde, q_hat = {}, {}
    for i, j in zip(*np.nonzero(graph.adjacency), strict=True):
        a_ij, w_j = graph.adjacency[i, j], weight[j]
        r_j_inv_bt_pj = r_inv_bt_p(rs[j], b, riccati[j])
        key = (labels[i], labels[j])
        r_ij = _cross(r_cross, key, rs[j])
        q_tilde[key] = -neighbours[i] * a_ij * w_j * riccati[i] @ b @ r_j_inv_bt_pj
        q_hat[key] = -a_ij * w_j**2 * r_j_inv_bt_pj.T @ r_ij @ r_j_inv_bt_pj
    return GameDesign(graph, np.array(riccati), np.array(gains), q_tilde, q_hat)


def game_cost(design: GameDesign, a: np.ndarray, b: np.ndarray, q, r, agent: int,
              gains: np.ndarray, delta0: np.ndarray, r_cross=None) -> float:
    """J_i of ``agent`` (a label) when the agents use ``gains`` (N, m, n), from the global
    error e(0) = ``delta0`` (N, n) (x_i - x_0): the integral to infinity, exactly, from the
    Lyapunov equation of the closed loop (inf when it is not Hurwitz).

    The integrand is docs/models.md 8.2's, with delta_ij = (delta_i, delta_j) weighted by
    Q_ij = [[Q_i / N_i, Q~_ij / N_i], [Q~_ij^T / N_i, Q^_ij]], i.e.

        delta_i^T Q_i delta_i + u_i^T R_i u_i
          + sum_j a_ij (u_j^T R_ij u_j + (2 / N_i) delta_i^T Q~_ij delta_j
                        + delta_j^T Q^_ij delta_j),

    delta_i = sum_j a_ij (x_i - x_j) + g_i (x_i - x_0) and u_i = -K_i delta_i. The cross
    terms cancel exactly what agent i's neighbours' policies add to its Hamiltonian, so at
    the design's gains J_i = delta_i(0)^T P_i delta_i(0), and any other gain of agent i
    alone costs it (u_i - u_i*)^T R_i (u_i - u_i*) more along the way: a Nash equilibrium.
    """
    g = design.graph
    labels, n_agents = g.labels, len(g.labels)
    nx, nu = np.asarray(b).shape
    i = labels.index(agent)
    qs, rs = (per_agent(name, v, n_agents) for name, v in (("q", q), ("r", r)))
    s = np.kron(g.lg, np.eye(nx))  # delta = S e
    k_blk = linalg.block_diag(*np.asarray(gains, dtype=float))  # u = -K_blk delta
    closed = np.kron(np.eye(n_agents), a) - np.kron(np.eye(n_agents), b) @ k_blk @ s

    def pick(k: int, size: int) -> np.ndarray:
        e = np.zeros((size, n_agents * size))
        e[:, k * size:(k + 1) * size] = np.eye(size)
        return e

    ei = pick(i, nx)
    w_delta = ei.T @ qs[i] @ ei
    w_u = pick(i, nu).T @ rs[i] @ pick(i, nu)
    n_i = int((g.adjacency[i] > 0).sum())
    for j in np.flatnonzero(g.adjacency[i] > 0):
        key, ej, uj = (labels[i], labels[j]), pick(int(j), nx), pick(int(j), nu)
        cross = (2.0 / n_i) * ei.T @ design.q_tilde[key] @ ej
        w_delta = w_delta + 0.5 * (cross + cross.T) + ej.T @ design.q_hat[key] @ ej
        w_u = w_u + g.adjacency[i, j] * uj.T @ _cross(r_cross, key, rs[j]) @ uj
    weight = s.T @ (w_delta + k_blk.T @ w_u @ k_blk) @ s
    if np.linalg.eigvals(closed).real.max() >= 0:
        return math.inf
    x = linalg.solve_continuous_lyapunov(closed.T, -weight)
    e0 = np.asarray(delta0, dtype=float).reshape(-1)
    return float(e0 @ x @ e0)


def per_agent(name: str, value, n_agents: int) -> list[np.ndarray]:
    arr = np.asarray(value, dtype=float)
    if arr.ndim <= 2:
        return [np.atleast_2d(arr)] * n_agents
    if len(arr) != n_agents:
        raise CooperativeError(f"graphical_game: expected one {name} or {n_agents} (one per "
                               f"agent), found {len(arr)}")
    return list(arr)


def _cross(r_cross, key: tuple[int, int], r_j: np.ndarray) -> np.ndarray:
    if r_cross is None:
        return r_j
    if isinstance(r_cross, dict):
        if key not in r_cross:
            raise CooperativeError(f"graphical_game: expected R_ij for edge {key[1]}-{key[0]} "
                                   "in r_cross, found none")
        return np.atleast_2d(np.asarray(r_cross[key], dtype=float))
    return np.atleast_2d(np.asarray(r_cross, dtype=float))


def per_agent_gains(graph: Graph, k: np.ndarray) -> np.ndarray:
    """(N, m, n): one K for all agents broadcast, or one per agent checked."""
    n = len(graph.labels)
    k = np.asarray(k, dtype=float)
    ks = np.broadcast_to(k, (n, *k.shape)) if k.ndim == 2 else k
    if ks.shape[0] != n:
        raise CooperativeError(f"expected one gain or {n} (one per agent), found {ks.shape[0]}")
    return ks


def _gain_blocks(graph: Graph, b: np.ndarray, k: np.ndarray) -> np.ndarray:
    """blockdiag(B K_i): one K for all agents, or one per agent."""
    return linalg.block_diag(*(b @ ki for ki in per_agent_gains(graph, k)))


def closed_loop(graph: Graph, a: np.ndarray, b: np.ndarray, k: np.ndarray,
                perturbation: complex = 1.0) -> np.ndarray:
    """I (x) A - blockdiag(B K_i) ((L + G) (x) I): the global error dynamics (with one K,
    I (x) A - (L + G) (x) B K), the input perturbed by a gain and phase ``perturbation``
    (k e^{j phi}) on every channel."""
    n = len(graph.labels)
    nx = np.asarray(a).shape[0]
    return (np.kron(np.eye(n), a)
            - perturbation * _gain_blocks(graph, b, k) @ np.kron(graph.lg, np.eye(nx)))


def converges(graph: Graph, a: np.ndarray, b: np.ndarray, k: np.ndarray,
              perturbation: complex = 1.0) -> bool:
    """Whether the perturbed network's synchronisation error decays (Hurwitz closed loop)."""
    return bool(np.linalg.eigvals(closed_loop(graph, a, b, k, perturbation)).real.max() < 0)


@dataclass(frozen=True)
class Synchronisation:
    """A simulated run: times and each follower's error |x_i - x_0| (Euclidean, full state)."""

    t_s: np.ndarray  # (T,)
    errors: np.ndarray  # (T, N)

    def converged(self, fraction: float = 1e-3) -> bool:
        """Every follower's final error is below ``fraction`` of the largest initial one."""
        return bool(np.all(self.errors[-1] <= fraction * max(self.errors[0].max(), 1e-300)))


def simulate(graph: Graph, a: np.ndarray, b: np.ndarray, k: np.ndarray, x0: np.ndarray,
             leader_x0: np.ndarray, *, t_end_s: float, dt_s: float = 0.01,
             gain: float | np.ndarray = 1.0, delay_s: float = 0.0) -> Synchronisation:
    """The network under u_i = K_i eps_i (one K, or one per agent), each channel's input
    scaled by ``gain`` (a scalar or one per agent) and delayed by ``delay_s`` (rounded to
    whole steps).

    The controller is sampled every ``dt_s`` with a zero-order hold, and the plant is
    discretised exactly (x+ = Phi x + Gamma u, from one matrix exponential), so the
    only approximation is the sampling itself.
    """
    n = len(graph.labels)
    a, b, k = (np.asarray(m, dtype=float) for m in (a, b, k))
    ks = per_agent_gains(graph, k)
    x = np.array(x0, dtype=float).reshape(n, a.shape[0])
    x_lead = np.array(leader_x0, dtype=float).reshape(a.shape[0])
    if not (t_end_s > 0 and dt_s > 0 and delay_s >= 0):
        raise CooperativeError(f"simulate: expected t_end_s > 0, dt_s > 0, delay_s >= 0, found "
                               f"{t_end_s}, {dt_s}, {delay_s}")
    nx, nu = b.shape
    aug = np.zeros((nx + nu, nx + nu))
    aug[:nx, :nx], aug[:nx, nx:] = a * dt_s, b * dt_s
    e = linalg.expm(aug)
    phi, gamma = e[:nx, :nx], e[:nx, nx:]
    gains = np.broadcast_to(np.asarray(gain, dtype=float), (n,))
    steps, lag = tick_at(t_end_s, dt_s), tick_at(delay_s, dt_s)
    pending = [np.zeros((n, nu)) for _ in range(lag)]  # inputs in flight (delay)
    lg = graph.lg
    errors = np.empty((steps + 1, n))
    for step in range(steps + 1):
        delta = x - x_lead  # each follower's error against the leader
        errors[step] = np.linalg.norm(delta, axis=1)
        if step == steps:
            break
        eps = -(lg @ delta)  # eps_i = sum_j a_ij (x_j - x_i) + g_i (x_0 - x_i)
        pending.append(gains[:, None] * np.einsum("imn,in->im", ks, eps))
        u = pending.pop(0)
        x = x @ phi.T + u @ gamma.T
        x_lead = phi @ x_lead
    return Synchronisation(np.arange(steps + 1) * dt_s, errors)

