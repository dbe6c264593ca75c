"""Cooperative tracking in the loop (docs/models.md 8.3-8.4): the designed graph and gains, the
live graph of delivering links, and one follower's controller.

The scenario's ``[cooperative]`` section names a leader and its followers, and for each
follower the agents whose states it uses (``hears``: an edge j -> i per entry, the
leader's sysid for a pinned follower). From that *designed* graph come the gains, once:
one local LQR gain for all (8.1), or one per follower from the graphical game (8.2), for
the plant as the companions run it (`sampled_plant`, ``plant = "sampled"``, the default:
the discrete Riccati equation at ``run.dt_s``) or for the continuous double integrator
(``plant = "continuous"``: its gains sampled, which diverges near dt = 1 s).
In flight the graph is the *live* one: edge j -> i counts while the delivered ratio of
j's state reports over the last ``window_s`` is at least ``delivery_threshold``
(`DeliveryWindow`), which is how a badly pointed antenna takes an edge out.

`FollowerControl` is one follower's law on what its companion knows (never truth): its
own filtered position and the flight controller's velocity, and its neighbours' estimates
(`estimators.neighbour`, one tick behind, so predicted one step on). With x = (p - c, v - c')
per agent (c the formation offset, 0 for the leader), the planar double integrator, and
eps_i = sum_j a_ij (x_j - x_i) + g_i (x_0 - x_i), it commands u_i = K_i eps_i as a
velocity setpoint v + u dt (SET_POSITION_TARGET_LOCAL_NED, velocity mask), after the
scenario's perturbation (gain, phase, delay) and the acceleration and speed limits.

Limits (8.4): the position part of eps_i is clipped to the radius at which it alone asks
for ``position_share`` of the acceleration limit (half by default). Out of place by more
than that, the follower closes along the straight line at the constant speed k_p radius /
k_v of its velocity loop, a first-order loop that keeps its direction under any phase
below 90 deg even when the acceleration limit binds (a saturated full-state loop under a
phase spirals: the limit lowers its gain, and gain and phase together leave the
guaranteed set). Within the radius the loop is linear and its margins are
`sampled_margins`'. Half leaves the velocity loop half the limit; the whole limit closes
twice as fast (a 100 m offset through a leader's 180 deg turn: 2.81 m on average against
3.42) but saturates sooner under a perturbation (README, "Cooperative tracking").

Feedforward: the neighbours' mean turn acceleration omega J v (their estimated turn rate;
the leader's own, which its companion shares over the air, `controllers.builtin_apps`).

Frames: ``frame = "world"`` takes the offsets as they are; ``"leader"`` rotates them with
the formation's heading psi (x_m ahead of the leader, y_m to its left), and the offset's
velocity c' = omega J c with the turn rate omega. The leader shares its own heading and
turn rate over the air, and each follower the frame it flies (`FRAME_HEADING`,
`FRAME_RATE`, moved on by their age): a follower takes the leader's if it hears it, else
a neighbour's; without any, the leader's estimate, or failing that the neighbour's
velocity: in a rigid formation turning at omega, j at body offset c_j flies at
heading psi + asin(omega c_j,x / v_j), which reads j's own corrections as a turn of the
frame (an error multiplied by the lever arm to the offsets).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from comms import smallmat
from comms.angles import wrap_angle
from comms.geometry import torus_delta
from comms.scenario import CooperativeConfig, Scenario
from comms.timebase import interval_ticks, ticks_in
from controllers.cooperative import Graph, double_integrator, graphical_game, lqr_gain
from controllers.sampled import (
    SampledMargins,
    sampled_game_gains,
    sampled_lqr_gain,
    sampled_margins,
)

#: the NAMED_VALUE_FLOAT names a follower shares its formation frame in, over the air
FRAME_HEADING, FRAME_RATE = "frm_hdg", "frm_rate"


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


def sampled_plant(dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """A_d, B_d of the planar plant as the companion drives it: a velocity setpoint v + u dt
    flown over the step (the flight controller takes it at once), so per axis v+ = v + u dt
    and p+ = p + v+ dt. State (p_x, p_y, v_x, v_y)."""
    eye, zero = np.eye(2), np.zeros((2, 2))
    return (np.block([[eye, dt_s * eye], [zero, eye]]),
            np.vstack([dt_s * dt_s * eye, dt_s * eye]))


def gains(coop: CooperativeConfig, dt_s: float) -> dict[int, np.ndarray]:
    """Each follower's gain K_i (2 x 4) from the designed graph: the one local LQR gain, or
    the graphical game's, for the plant sampled at ``dt_s`` (or the continuous one)."""
    a, b, q, r = weights(coop)
    graph = designed_graph(coop)
    if coop.plant == "sampled":
        ad, bd = sampled_plant(dt_s)
        if coop.design == "graphical_game":
            k = sampled_game_gains(graph, ad, bd, q, r, dt_s)
            return {label: k[n] for n, label in enumerate(graph.labels)}
        k = sampled_lqr_gain(ad, bd, q, r, dt_s)
        return {label: k for label in graph.labels}
    if coop.design == "graphical_game":
        k = graphical_game(graph, a, b, q, r).gains
        return {label: k[n] for n, label in enumerate(graph.labels)}
    k = lqr_gain(a, b, q, r)[0]
    return {label: k for label in graph.labels}


def loop_margins(coop: CooperativeConfig, graph: Graph, dt_s: float) -> SampledMargins:
    """The margins of the loop as it runs on ``graph`` (the live one, or the designed):
    the designed gains, sampled every ``dt_s``, neighbours one tick late."""
    k = gains(coop, dt_s)
    ad, bd = sampled_plant(dt_s)
    return sampled_margins(graph, ad, bd, np.array([k[label] for label in graph.labels]))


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
    """The delivery window in ticks: ``window_s``, and at least two ticks (one lost report
    of a one-tick window would take the edge out: at dt = 1 s with the default 1 s)."""
    return max(2, ticks_in(scn.cooperative.window_s, scn.run.dt_s))


@dataclass(frozen=True)
class AgentState:
    """What a follower uses of one agent at t_k: position and velocity (world, SI), and the
    turn rate where an estimate gives one."""

    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float
    turn_rps: float = 0.0

    @staticmethod
    def from_estimate(x, ahead_s: float) -> AgentState:
        """From a neighbour filter's state (x, y, heading, speed, turn rate), ``ahead_s``
        later along its turn (the estimates are one tick old when the law runs)."""
        px, py, heading, speed, rate = (float(v) for v in x[:5])
        turned = heading + rate * ahead_s
        if abs(rate) * ahead_s > 1e-9:
            px += speed / rate * (math.sin(turned) - math.sin(heading))
            py -= speed / rate * (math.cos(turned) - math.cos(heading))
        else:
            px += speed * math.cos(heading) * ahead_s
            py += speed * math.sin(heading) * ahead_s
        return AgentState(px, py, speed * math.cos(turned), speed * math.sin(turned), rate)

    @property
    def accel(self) -> tuple[float, float]:
        """The acceleration of its turn, omega J v (speed changes unknown)."""
        return -self.turn_rps * self.vy_mps, self.turn_rps * self.vx_mps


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
        self.k = gains(coop, self.dt)[sysid]
        self.hears = me.hears
        offsets = {f.sysid: (f.offset.x_m, f.offset.y_m) for f in coop.followers}
        offsets[coop.leader] = (0.0, 0.0)
        self.offset = offsets
        self.leader_frame = coop.frame == "leader"
        self.frame = (0.0, 0.0)  # the formation's heading and turn rate (frame = "leader")
        self.clip_m = coop.position_share * coop.accel_max_mps2 / _largest_singular(
            self.k[:, :2])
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

    def step(self, own: AgentState, reports: set[int], neighbours: dict[int, AgentState],
             shared: Mapping[int, tuple[float, float, float]] | None = None) -> Setpoint:
        """The setpoint for t_k..t_k+1. ``reports``: the agents whose state report arrived
        this tick; ``neighbours``: the estimates of the agents it hears (at t_k);
        ``shared``: the formation frames (heading, turn rate, age in s) those agents sent
        over the air (``frame = "leader"``; `frame` is this follower's, to share)."""
        for j in self.hears:
            self.windows[j].add(1.0 if j in reports else 0.0, self.expected_per_tick)
        live = [j for j in self.hears if j in neighbours and self.live(j)]
        if self.leader_frame and live:
            self.frame = self._frame(live, neighbours, shared or {})
        me = self._relative(own, self.sysid)
        eps = np.zeros(4)
        for j in live:
            d = self._relative(neighbours[j], j) - me
            if self.box_m is not None:
                d[:2] = torus_delta(d[:2], self.box_m)
            eps += d
        far = math.hypot(eps[0], eps[1])
        if far > self.clip_m:  # out of place: close at a constant speed (module docstring)
            eps[:2] *= self.clip_m / far
        u = smallmat.matvec(self.k, eps)
        if self.coop.feedforward and live:
            u += self._feedforward(live, neighbours)
        u = smallmat.matvec(self.perturb, u)
        self.in_flight.append(u)
        u = self.in_flight.popleft()
        norm = math.hypot(u[0], u[1])
        if norm > self.coop.accel_max_mps2:
            u = u * (self.coop.accel_max_mps2 / norm)
        v = np.array([own.vx_mps, own.vy_mps]) + u * self.dt
        speed = math.hypot(v[0], v[1])
        if speed > self.coop.speed_max_mps:
            v *= self.coop.speed_max_mps / speed
        return Setpoint(float(v[0]), float(v[1]), tuple(live))

    def _feedforward(self, live: list[int], neighbours: dict[int, AgentState]) -> np.ndarray:
        """The acceleration the formation asks of this follower: its live neighbours' mean
        turn acceleration omega J v, less their offsets' and plus its own. In the leader's
        frame omega is the frame's (a rigid formation turns as one: every member's
        velocity turns at omega, and the frame accelerates an offset c by -omega^2 c); in
        the world frame each neighbour's own estimated turn rate."""
        ax = ay = 0.0
        rate = self.frame[1]
        for j in live:
            s = neighbours[j]
            if self.leader_frame:
                a = (-rate * s.vy_mps, rate * s.vx_mps)
            else:
                a = s.accel
            ax, ay = ax + a[0], ay + a[1]
        ax, ay = ax / len(live), ay / len(live)
        if self.leader_frame:
            rate2 = rate * rate
            mx, my = self._offset_world(self.sysid)
            for j in live:
                wx, wy = self._offset_world(j)
                ax, ay = ax + rate2 * wx / len(live), ay + rate2 * wy / len(live)
            ax, ay = ax - rate2 * mx, ay - rate2 * my
        return np.array([ax, ay])

    def _offset_world(self, who: int) -> tuple[float, float]:
        cx, cy = self.offset[who]
        c, sn = math.cos(self.frame[0]), math.sin(self.frame[0])
        return c * cx - sn * cy, sn * cx + c * cy

    def _frame(self, live: list[int], neighbours: dict[int, AgentState],
               shared: Mapping[int, tuple[float, float, float]]) -> tuple[float, float]:
        """The formation's heading and turn rate (module docstring): as a live neighbour
        shared it over the air (the leader first: its own), moved on by its age; else from
        the leader's estimate; else from a live neighbour's estimated velocity."""
        order = sorted(live, key=lambda j: j != self.coop.leader)
        for j in order:
            if j in shared:
                heading, rate, age_s = shared[j]
                return wrap_angle(heading + rate * age_s), rate
        if self.coop.leader in live:
            s = neighbours[self.coop.leader]
            return math.atan2(s.vy_mps, s.vx_mps), s.turn_rps
        s = neighbours[live[0]]
        heading = math.atan2(s.vy_mps, s.vx_mps)
        speed = math.hypot(s.vx_mps, s.vy_mps)
        if speed > 0.0:
            heading -= math.asin(max(-1.0, min(1.0, s.turn_rps * self.offset[live[0]][0]
                                                / speed)))
        return heading, s.turn_rps

    def _relative(self, s: AgentState, who: int) -> np.ndarray:
        cx, cy = self.offset[who]
        if not self.leader_frame:
            return np.array([s.x_m - cx, s.y_m - cy, s.vx_mps, s.vy_mps])
        rate = self.frame[1]
        wx, wy = self._offset_world(who)
        return np.array([s.x_m - wx, s.y_m - wy, s.vx_mps + rate * wy, s.vy_mps - rate * wx])


def _largest_singular(m: np.ndarray) -> float:
    """The largest singular value of a 2 x 2 matrix, in closed form (fixed order)."""
    a, b, c, d = float(m[0, 0]), float(m[0, 1]), float(m[1, 0]), float(m[1, 1])
    total = a * a + b * b + c * c + d * d
    det = a * d - b * c
    return math.sqrt(0.5 * (total + math.sqrt(max(total * total - 4.0 * det * det, 0.0))))
