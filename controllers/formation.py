"""Cooperative tracking in the loop (docs/models.md 8.3): the designed graph and gains, the live
graph of delivering links, and one follower's controller.

The scenario's ``[cooperative]`` section names a leader and its followers, and for each
follower the agents whose states it uses (``hears``: an edge j -> i per entry, the
leader's sysid for a pinned follower). From that *designed* graph come the gains, once:
one local LQR gain for all (8.1), or one per follower from the graphical game (8.2).
In flight the graph is the *live* one: edge j -> i counts while the delivered ratio of
j's state reports over the last ``window_s`` is at least ``delivery_threshold``
(`DeliveryWindow`), which is how a badly pointed antenna takes an edge out.

`FollowerControl` is one follower's law on what its companion knows (never truth): its
own filtered position and the flight controller's velocity, and its neighbours' estimates
(`estimators.neighbour`, one tick behind, so predicted one step on). With x = (p - c, v)
per agent (c the formation offset, 0 for the leader), the planar double integrator, and
eps_i = sum_j a_ij (x_j - x_i) + g_i (x_0 - x_i), it commands u_i = K_i eps_i as a
velocity setpoint v + u dt (SET_POSITION_TARGET_LOCAL_NED, velocity mask), after the
scenario's perturbation (gain, phase, delay) and the acceleration and speed limits.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from comms import smallmat
from comms.geometry import torus_delta
from comms.scenario import CooperativeConfig, Scenario
from comms.timebase import interval_ticks, ticks_in
from controllers.cooperative import Graph, double_integrator, graphical_game, lqr_gain


def designed_graph(coop: CooperativeConfig) -> Graph:
    """The graph the scenario asks for: agents are the followers, the leader pins."""
    return live_graph(coop, {(j, f.sysid) for f in coop.followers for j in f.hears})


def live_graph(coop: CooperativeConfig, edges: set[tuple[int, int]]) -> Graph:
    """The graph of the edges (j, i) that deliver; an edge from the leader pins i."""
    return Graph.from_edges(sorted(e for e in edges if e[0] != coop.leader),
                            sorted(i for j, i in edges if j == coop.leader),
                            agents=[f.sysid for f in coop.followers])


def weights(coop: CooperativeConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A, B, Q, R of the planar double integrator, state (p_x, p_y, v_x, v_y)."""
    a, b = double_integrator(2)
    q = np.diag([coop.q_position] * 2 + [coop.q_velocity] * 2)
    return a, b, q, coop.r * np.eye(2)


def gains(coop: CooperativeConfig) -> dict[int, np.ndarray]:
    """Each follower's gain K_i (2 x 4) from the designed graph: the one local LQR gain, or
    the graphical game's (d_i + g_i) R^-1 B^T P_i."""
    a, b, q, r = weights(coop)
    graph = designed_graph(coop)
    if coop.design == "graphical_game":
        k = graphical_game(graph, a, b, q, r).gains
        return {label: k[n] for n, label in enumerate(graph.labels)}
    k = lqr_gain(a, b, q, r)[0]
    return {label: k for label in graph.labels}


def sampled_radius(coop: CooperativeConfig, dt_s: float) -> float:
    """Spectral radius of the designed network as the companions run it: the continuous
    gains sampled every ``dt_s``, the acceleration integrated into a velocity setpoint
    (v+ = v + u dt, p+ = p + v+ dt). At least 1: the formation diverges at this step
    (neighbour-estimate lag, perturbation and limits aside)."""
    graph = designed_graph(coop)
    n = len(graph.labels)
    k = gains(coop)
    k_blk = np.zeros((2 * n, 4 * n))
    for i, label in enumerate(graph.labels):
        k_blk[2 * i:2 * i + 2, 4 * i:4 * i + 4] = k[label]
    eye = np.eye(2)
    step = np.block([[eye, dt_s * eye], [np.zeros((2, 2)), eye]])  # per agent, u = 0
    inject = np.vstack([dt_s * dt_s * eye, dt_s * eye])
    closed = np.kron(np.eye(n), step) - np.kron(np.eye(n), inject) @ k_blk \
        @ np.kron(graph.lg, np.eye(4))
    return float(np.abs(np.linalg.eigvals(closed)).max())


class DeliveryWindow:
    """The delivered ratio of a stream over the last ``ticks`` ticks (0 with nothing sent)."""

    def __init__(self, ticks: int) -> None:
        self._got: deque[float] = deque(maxlen=ticks)
        self._sent: deque[float] = deque(maxlen=ticks)

    def add(self, delivered: float, sent: float) -> None:
        self._got.append(delivered)
        self._sent.append(sent)

    @property
    def ratio(self) -> float:
        sent = sum(self._sent)
        return sum(self._got) / sent if sent > 0 else 0.0


def window_ticks(scn: Scenario) -> int:
    return ticks_in(scn.cooperative.window_s, scn.run.dt_s)


@dataclass(frozen=True)
class AgentState:
    """What a follower uses of one agent at t_k: position and velocity (world, SI)."""

    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float

    @staticmethod
    def from_estimate(x, ahead_s: float) -> AgentState:
        """From a neighbour filter's state (x, y, heading, speed, ...), ``ahead_s`` later
        at its velocity (the estimates are one tick old when the law runs)."""
        vx, vy = float(x[3]) * math.cos(x[2]), float(x[3]) * math.sin(x[2])
        return AgentState(float(x[0]) + vx * ahead_s, float(x[1]) + vy * ahead_s, vx, vy)


@dataclass(frozen=True)
class Setpoint:
    vx_mps: float  # east
    vy_mps: float  # north
    used: tuple[int, ...]  # the agents whose states entered eps_i this tick


class FollowerControl:
    """One follower's cooperative tracking law (pure: values in, a velocity setpoint out)."""

    def __init__(self, scn: Scenario, sysid: int) -> None:
        coop = scn.cooperative
        me = coop.follower(sysid)
        if me is None:
            raise ValueError(f"FollowerControl: expected a follower's sysid, found {sysid}")
        self.coop, self.sysid, self.dt = coop, sysid, scn.run.dt_s
        self.k = gains(coop)[sysid]
        self.hears = me.hears
        offsets = {f.sysid: (f.offset.x_m, f.offset.y_m) for f in coop.followers}
        offsets[coop.leader] = (0.0, 0.0)
        self.offset = offsets
        airspace = scn.world.airspace
        self.box_m = airspace.torus_m
        # each neighbour relays its GPS_RAW_INT: this many reports per tick when all arrive
        every = interval_ticks(scn.telemetry.rate_hz("GPS_RAW_INT"), self.dt)
        self.expected_per_tick = 1.0 / every if every else 0.0
        self.windows = {j: DeliveryWindow(window_ticks(scn)) for j in self.hears}
        p = coop.perturbation
        phase = math.radians(p.phase_deg)
        c, s = math.cos(phase), math.sin(phase)
        self.perturb = p.gain * np.array([[c, -s], [s, c]])  # u -> gain R(phase) u
        lag = ticks_in(p.delay_s, self.dt, minimum=0)
        self.in_flight: deque[np.ndarray] = deque([np.zeros(2)] * lag)

    def live(self, j: int) -> bool:
        return self.windows[j].ratio >= self.coop.delivery_threshold

    def step(self, own: AgentState, reports: set[int],
             neighbours: dict[int, AgentState]) -> Setpoint:
        """The setpoint for t_k..t_k+1. ``reports``: the agents whose state report arrived
        this tick; ``neighbours``: the estimates of the agents it hears (at t_k)."""
        for j in self.hears:
            self.windows[j].add(1.0 if j in reports else 0.0, self.expected_per_tick)
        me = self._relative(own, self.sysid)
        eps = np.zeros(4)
        used = []
        for j in self.hears:
            if j in neighbours and self.live(j):
                other = self._relative(neighbours[j], j)
                d = other - me
                if self.box_m is not None:
                    d[:2] = torus_delta(d[:2], self.box_m)
                eps += d
                used.append(j)
        u = smallmat.matvec(self.perturb, smallmat.matvec(self.k, eps))
        self.in_flight.append(u)
        u = self.in_flight.popleft()
        norm = math.hypot(u[0], u[1])
        if norm > self.coop.accel_max_mps2:
            u = u * (self.coop.accel_max_mps2 / norm)
        v = np.array([own.vx_mps, own.vy_mps]) + u * self.dt
        speed = math.hypot(v[0], v[1])
        if speed > self.coop.speed_max_mps:
            v *= self.coop.speed_max_mps / speed
        return Setpoint(float(v[0]), float(v[1]), tuple(used))

    def _relative(self, s: AgentState, who: int) -> np.ndarray:
        cx, cy = self.offset[who]
        return np.array([s.x_m - cx, s.y_m - cy, s.vx_mps, s.vy_mps])
