"""The sampled-data design of cooperative tracking (docs/models.md 8.4): the loop as the
companions run it, its gains and its exact margins.

The companions run the law every dt on a plant x+ = A_d x + B_d u, and a neighbour's
state is one tick old, predicted on without its input. The local gains come from the
discrete Riccati equation (`sampled_lqr_gain`, `sampled_game_gains`), and
`sampled_margins` gives the exact gain and phase margins of that loop (`sampled_loop`:
the one-tick-old neighbours in its state) on a given graph (`controllers.cooperative`'s
`Graph`). A pure library, in a fixed order (`comms.smallmat`, `comms.eigen`): the gains
are what the followers fly and the margins go into ``formation.csv`` and the metrics.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from comms import smallmat
from comms.eigen import eigvals
from controllers.cooperative import Graph, per_agent, per_agent_gains
from controllers.riccati import CooperativeError, dlqr_gain


def sampled_lqr_gain(ad: np.ndarray, bd: np.ndarray, q, r, dt_s: float) -> np.ndarray:
    """The local LQR gain for the sampled plant x+ = A_d x + B_d u: the continuous cost's
    weights per step (Q dt, R dt), so the gain tends to the continuous R^-1 B^T P as
    dt -> 0; u = -K x (and the follower's u_i = K eps_i)."""
    return dlqr_gain(ad, bd, np.asarray(q, dtype=float) * dt_s,
                     np.asarray(r, dtype=float) * dt_s)[0]


def sampled_game_gains(graph: Graph, ad: np.ndarray, bd: np.ndarray, q, r,
                       dt_s: float) -> np.ndarray:
    """The graphical game's gains (8.2) for the sampled plant: agent i's Riccati equation
    is the discrete one with R_i scaled by 1 / (d_i + g_i)^2, as the continuous one is,
    and its policy u_i = K_i eps_i with K_i = K_lqr,i / (d_i + g_i) (so that the local
    loop A_d - (d_i + g_i) B_d K_i is agent i's optimal one). (N, m, n), agents in
    ``graph.labels`` order. The continuous game's cross-weights, which make it a Nash
    equilibrium, are derived for the continuous Hamiltonian; the sampled gains are the
    same design per agent, not a claim of a discrete-time equilibrium."""
    n_agents = len(graph.labels)
    qs, rs = (per_agent(name, v, n_agents) for name, v in (("q", q), ("r", r)))
    weight = graph.adjacency.sum(axis=1) + graph.pinning
    out = []
    for i, w in enumerate(weight):
        if w <= 0:
            raise CooperativeError(f"graphical_game: expected every agent to receive a state "
                                   f"(d_i + g_i > 0), found agent {graph.labels[i]} "
                                   "receiving none")
        out.append(sampled_lqr_gain(ad, bd, qs[i], rs[i] / w**2, dt_s) / w)
    return np.array(out)


def rotation(gain: float, phase_rad: float) -> np.ndarray:
    """gain R(phase): the perturbation of a planar input (docs/models.md 8.1: with identical
    axes, a rotation of the acceleration vector is the complex phase e^{j phase})."""
    c, s = math.cos(phase_rad), math.sin(phase_rad)
    return np.array([[gain * c, -gain * s], [gain * s, gain * c]])


def sampled_loop(graph: Graph, ad: np.ndarray, bd: np.ndarray, k: np.ndarray,
                 gain: float = 1.0, phase_rad: float = 0.0,
                 agents: Iterable[int] | None = None) -> np.ndarray:
    """The sampled network as the companions run it, xi+ = M xi with xi = (delta_1 .. delta_N,
    u_1(k-1) .. u_N(k-1)): each follower uses its own state at t_k and each neighbour's one
    tick old, predicted on at its velocity (x^_j(k) = A_d x_j(k-1) = x_j(k) - B_d u_j(k-1)),

        u_i(k) = P K_i ( -[(L + G) (x) I] delta(k) |_i - sum_j a_ij B_d u_j(k-1) ),
        delta(k+1) = (I (x) A_d) delta(k) + (I (x) B_d) u(k),

    with P = gain R(phase) on every follower's planar input (m = 2; the leader's own
    acceleration is exogenous and left out). ``agents`` (indices into ``graph.labels``):
    the block of those agents only, e.g. one strongly connected component. The model
    takes a neighbour's last input as unknown: the formation law's prediction along a
    neighbour's estimated turn and its turn-acceleration feedforward recover part of it
    (`controllers.formation`). On a tree both are feed-forward between components and do
    not move these margins; inside a cycle they are paths this model leaves out.

    Built block by block in `comms.smallmat`'s fixed order: the margins from it go into
    ``formation.csv`` and the metrics."""
    ad, bd = np.asarray(ad, dtype=float), np.asarray(bd, dtype=float)
    nx, nu = bd.shape
    if nu != 2 and phase_rad != 0.0:
        raise CooperativeError(f"sampled_loop: expected a planar input (2 axes) for a phase, "
                               f"found {nu}")
    pert = rotation(gain, phase_rad) if nu == 2 else gain * np.eye(nu)
    ks = per_agent_gains(graph, k)
    idx = list(range(len(graph.labels)) if agents is None else agents)
    size = len(idx)
    lg, adj = graph.lg, graph.adjacency
    out = np.zeros((size * (nx + nu), size * (nx + nu)))
    u0 = size * nx
    for r_, i in enumerate(idx):
        pk = smallmat.matmul(pert, ks[i])
        pkb = smallmat.matmul(pk, bd)
        bpk = smallmat.matmul(bd, pk)
        bpkb = smallmat.matmul(bd, pkb)
        rx, ru = slice(r_ * nx, (r_ + 1) * nx), slice(u0 + r_ * nu, u0 + (r_ + 1) * nu)
        out[rx, rx] += ad
        for c_, j in enumerate(idx):
            cx, cu = slice(c_ * nx, (c_ + 1) * nx), slice(u0 + c_ * nu, u0 + (c_ + 1) * nu)
            if lg[i, j] != 0.0:
                out[rx, cx] -= lg[i, j] * bpk
                out[ru, cx] -= lg[i, j] * pk
            if adj[i, j] != 0.0:
                out[rx, cu] -= adj[i, j] * bpkb
                out[ru, cu] -= adj[i, j] * pkb
    return out


def strong_components(adjacency: np.ndarray) -> list[tuple[int, ...]]:
    """The strongly connected components of the graph (edge j -> i where adjacency[i, j] >
    0), each sorted, in the order of their smallest member. The sampled loop is block
    triangular over them (a component hears others only as inputs), so its eigenvalues
    are the union of the components' blocks'."""
    n = adjacency.shape[0]
    reach = (np.asarray(adjacency) > 0).T | np.eye(n, dtype=bool)  # reach[j, i]: j -> i
    for via in range(n):  # Warshall's transitive closure, on booleans
        reach |= reach[:, via:via + 1] & reach[via:via + 1, :]
    seen, out = set(), []
    for i in range(n):
        if i not in seen:
            comp = tuple(j for j in range(n) if reach[i, j] and reach[j, i])
            seen.update(comp)
            out.append(comp)
    return out


#: the sampled margins' search: the phase in steps of this from 0 to 180 deg, the gain in
#: steps of this factor between the floor and the ceiling, then bisection to the boundary
PHASE_STEP_DEG = 2.0
GAIN_STEP = 1.25  # upwards; downwards (where a double integrator is rarely unstable) 2
GAIN_FLOOR, GAIN_CEILING = 1e-3, 1e3
_BISECTIONS = 20  # to 2e-6 deg and 2e-7 of the gain


@dataclass(frozen=True)
class SampledMargins:
    """The exact margins of the sampled loop (`sampled_loop`) on one graph: the phase, and
    the lowest and highest gain, at which a closed-loop eigenvalue reaches the unit circle
    (the other varied from 1 at a time). None throughout when the nominal loop is not
    stable (radius >= 1: e.g. an agent that hears no one, eigenvalue 1); gain_margin_low
    0.0 when no instability was found down to GAIN_FLOOR, gain_margin_high inf up to
    GAIN_CEILING. The stability boundary is searched on a grid (PHASE_STEP_DEG, GAIN_STEP;
    a factor 2 downwards) and then bisected: an unstable band narrower than a grid step
    would be missed (the tests sweep 100 random graphs 4-10 times finer and find none)."""

    radius: float  # of the nominal loop
    phase_margin_deg: float | None
    gain_margin_low: float | None
    gain_margin_high: float | None

    def to_json(self) -> dict:
        high = self.gain_margin_high
        return {"radius": self.radius, "phase_margin_deg": self.phase_margin_deg,
                "gain_margin_low": self.gain_margin_low,
                "gain_margin_high": None if high is None or math.isinf(high) else high}


def sampled_margins(graph: Graph, ad: np.ndarray, bd: np.ndarray,
                    k: np.ndarray) -> SampledMargins:
    """The sampled loop's margins, component by component (`strong_components`): the
    smallest phase margin, the highest lower and the lowest upper gain margin of any.
    Components with the same block (a tree's agents with the same gain and in-degree)
    are searched once."""
    seen: dict[bytes, SampledMargins] = {}
    found = []
    for comp in strong_components(graph.adjacency):
        block = sampled_loop(graph, ad, bd, k, agents=comp)
        key = block.tobytes()
        if key not in seen:
            # the loop is linear in the perturbation P = g (cos ph I + sin ph J): three
            # blocks give every (g, ph) by elementwise arithmetic (the same bits anywhere)
            zero = sampled_loop(graph, ad, bd, k, 0.0, agents=comp)
            cos_part = block - zero
            sin_part = sampled_loop(graph, ad, bd, k, 1.0, math.pi / 2, agents=comp) - zero
            seen[key] = _block_margins(
                lambda g, ph, z=zero, c=cos_part, s=sin_part:
                z + (g * math.cos(ph)) * c + (g * math.sin(ph)) * s)
        found.append(seen[key])
    if any(m.phase_margin_deg is None for m in found):
        return SampledMargins(max(m.radius for m in found), None, None, None)
    return SampledMargins(max(m.radius for m in found),
                          min(m.phase_margin_deg for m in found),
                          max(m.gain_margin_low for m in found),
                          min(m.gain_margin_high for m in found))


def spectral_radius(m: np.ndarray) -> float:
    """max |eigenvalue|, in a fixed order (`comms.eigen`)."""
    return float(np.abs(eigvals(m)).max())


def _block_margins(loop) -> SampledMargins:
    """The margins of one block; ``loop(gain, phase_rad)`` builds it."""
    radius = spectral_radius(loop(1.0, 0.0))
    if not radius < 1.0:
        return SampledMargins(radius, None, None, None)

    def stable_phase(deg: float) -> bool:
        return spectral_radius(loop(1.0, math.radians(deg))) < 1.0

    def stable_gain(log_g: float) -> bool:
        return spectral_radius(loop(math.exp(log_g), 0.0)) < 1.0

    steps = int(round(180.0 / PHASE_STEP_DEG))
    phase = _boundary(stable_phase, [s * PHASE_STEP_DEG for s in range(steps + 1)], 180.0)
    def log_grid(factor: float, end: float) -> list[float]:
        step = math.log(factor)
        return [s * step for s in range(int(math.ceil(math.log(end) / step)) + 1)]

    high = _boundary(stable_gain, log_grid(GAIN_STEP, GAIN_CEILING), math.inf)
    low = _boundary(stable_gain, [-x for x in log_grid(2.0, 1.0 / GAIN_FLOOR)], -math.inf)
    return SampledMargins(radius, phase, 0.0 if math.isinf(low) else math.exp(low),
                          math.inf if math.isinf(high) else math.exp(high))


def _boundary(stable, grid: list[float], none_found: float) -> float:
    """The first point along ``grid`` (stable at grid[0]) where ``stable`` fails, bisected
    between it and the last stable grid point; ``none_found`` when it holds all along."""
    last = grid[0]
    for x in grid[1:]:
        if not stable(x):
            ok, bad = last, x
            for _ in range(_BISECTIONS):
                mid = 0.5 * (ok + bad)
                ok, bad = (mid, bad) if stable(mid) else (ok, mid)
            return ok
        last = x
    return none_found

