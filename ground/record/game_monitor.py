"""The ground's view of a ``[game]`` (docs/models.md 9): capture, distances and each
player's cost, from truth; the learned policies against their reference, from the
companions' SWARM_GAME reports.

Per tick, with x per axis from truth (x = (p_E - p_P, v_P, v_E), velocities from the true
speed and heading) and the accelerations the vehicles flew over the step that ended at
the tick (SWARM_TRUTH's extension fields), the running cost of the step from t_k-1 is

    (x_k-1^T Q x_k-1 + r |u|^2 - gamma^2 |d|^2) dt     (both axes),

summed until the capture (the first tick the true distance is at most ``capture_m``; a
``capture`` event) or the run's end. The pursuer's cost is that sum and the evader's its
negative (zero-sum). ``value_at_start`` is what the reference P says the game is worth
from the first tick's true state, sum over the axes of x_0^T P x_0: the expected cost of
the linear game, for scale (saturated accelerations and estimated states make the flown
cost differ from it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from comms.scenario import Scenario
from controllers.pursuit import axis_states, from_upper


@dataclass
class _Report:
    relative_error: float
    iterations: int
    intervals: int
    points: int
    converged: bool
    reference: np.ndarray
    gain: list[float]


class GameMonitor:
    def __init__(self, scn: Scenario) -> None:
        g = scn.game
        self.cfg, self.dt = g, scn.run.dt_s
        self.q = np.diag([g.q_position, g.q_velocity, g.q_velocity])
        self.prev: tuple[np.ndarray, np.ndarray] | None = None
        self.first: tuple[np.ndarray, np.ndarray] | None = None
        self.cost = 0.0
        self.capture_s: float | None = None
        self.miss_m = math.inf
        self.final_m = math.nan
        self.reports: dict[int, _Report] = {}

    def report(self, sysid: int, msg) -> None:
        """A companion's SWARM_GAME."""
        self.reports[sysid] = _Report(float(msg.relative_error), int(msg.iterations),
                                      int(msg.intervals), int(msg.points),
                                      bool(msg.converged), from_upper(msg.reference),
                                      [float(k) for k in msg.gain])

    def step(self, tick: int, bodies: dict[int, Any]) -> list[dict[str, Any]]:
        """One tick's SWARM_TRUTH of the two players; the events it raises."""
        p, e = bodies.get(self.cfg.pursuer), bodies.get(self.cfg.evader)
        if p is None or e is None:
            return []
        x = axis_states(_state(p), _state(e))
        distance = math.hypot(float(x[0][0]), float(x[1][0]))
        self.final_m = distance
        self.miss_m = min(self.miss_m, distance)
        events = []
        if self.first is None:
            self.first = x
        elif self.capture_s is None and self.prev is not None:
            u = (p.accel_east_mps2, p.accel_north_mps2)
            d = (e.accel_east_mps2, e.accel_north_mps2)
            g = self.cfg
            stage = sum(_quad(self.q, xa) for xa in self.prev) \
                + g.r * (u[0] ** 2 + u[1] ** 2) - g.gamma**2 * (d[0] ** 2 + d[1] ** 2)
            self.cost += stage * self.dt
        if self.capture_s is None and distance <= self.cfg.capture_m:
            self.capture_s = round(tick * self.dt, 9)
            events.append({"t_s": self.capture_s, "kind": "capture",
                           "pursuer": self.cfg.pursuer, "evader": self.cfg.evader,
                           "distance_m": distance})
        self.prev = x
        return events

    def metrics(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "pursuer": self.cfg.pursuer, "evader": self.cfg.evader,
            "capture_time_s": self.capture_s,
            "miss_distance_m": None if math.isinf(self.miss_m) else self.miss_m,
            "final_distance_m": None if math.isnan(self.final_m) else self.final_m,
            "cost_pursuer": self.cost, "cost_evader": -self.cost,
            "learned": {str(s): {"role": "pursuer" if s == self.cfg.pursuer else "evader",
                                 "relative_error": r.relative_error,
                                 "iterations": r.iterations, "intervals": r.intervals,
                                 "points": r.points, "converged": r.converged,
                                 "gain": r.gain}
                        for s, r in sorted(self.reports.items())},
        }
        ref = next(iter(self.reports.values()), None)
        if ref is not None and self.first is not None:
            out["value_at_start"] = sum(_quad(ref.reference, xa) for xa in self.first)
        return out


def _state(body) -> tuple[float, float, float, float]:
    return (body.x_m, body.y_m, body.speed_mps * math.cos(body.heading_rad),
            body.speed_mps * math.sin(body.heading_rad))



def _quad(m: np.ndarray, x: np.ndarray) -> float:
    """x^T M x in index order (the metrics are the same bits on every machine)."""
    n = len(x)
    return sum(float(x[i]) * sum(float(m[i, j]) * float(x[j]) for j in range(n))
               for i in range(n))
