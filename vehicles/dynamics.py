"""A vehicle whose velocity is a state, under a drag that may switch at random
(docs/models.md section 9: the plant of the stochastic games).

    v' = -K(t) v + a,     p' = v

``a`` is the commanded acceleration, held over a step: an acceleration setpoint, or the
autopilot's velocity hold toward the flown maneuver's velocity v_t,
a = K_nominal v_t + (v_t - v) / track_s (it compensates the drag it assumes, the pdf's
mean, not the true K), clipped to |a| <= accel_max. With K and a constant over the step
the step is exact: with e = exp(-K dt) and g = (1 - e) / K,

    v+ = e v + g a,     p+ = p + g v + (dt - g) / K a          (K -> 0: v + a dt, ...).

The drag K(t) is constant, or a switching process: drawn from its pdf at t = 0 and redrawn
at each step with probability 1 - exp(-dt / mean_hold_s). Its truth reaches the recording
(SWARM_TRUTH's drag_per_s), never onboard code. Pure functions on named tuples, as
`vehicles.mobility`; the draws come from the vehicle's own dynamics stream.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from comms.scenario import Dynamics, Pdf


class DragState(NamedTuple):
    value_per_s: float
    switches: int = 0


def draw(pdf: Pdf, rng: np.random.Generator) -> float:
    """One draw from ``pdf`` (a normal one clipped at 0: the scenario's check puts 0 at
    least 4 standard deviations below its mean)."""
    if pdf.kind == "uniform":
        return float(rng.uniform(pdf.values[0], pdf.values[1]))
    if pdf.kind == "normal":
        return max(0.0, float(rng.normal(pdf.values[0], pdf.values[1])))
    return float(rng.exponential(1.0 / pdf.values[0]))


def initial(cfg: Dynamics, rng: np.random.Generator) -> DragState:
    d = cfg.drag
    return DragState(d.value if d.model == "constant" else draw(d.pdf, rng))


def step(cfg: Dynamics, state: DragState, rng: np.random.Generator, dt_s: float) -> DragState:
    """The drag for the next step (one uniform draw per step, switching or not)."""
    d = cfg.drag
    if d.model == "constant":
        return state
    if rng.random() < 1.0 - math.exp(-dt_s / d.mean_hold_s):
        return DragState(draw(d.pdf, rng), state.switches + 1)
    return state


def clip(ax: float, ay: float, limit: float) -> tuple[float, float]:
    norm = math.hypot(ax, ay)
    if norm <= limit:
        return ax, ay
    return ax * limit / norm, ay * limit / norm


def velocity_hold(cfg: Dynamics, v: tuple[float, float],
                  target: tuple[float, float]) -> tuple[float, float]:
    """The autopilot's acceleration toward ``target`` (before the clip)."""
    k = cfg.nominal_drag
    return (k * target[0] + (target[0] - v[0]) / cfg.track_s,
            k * target[1] + (target[1] - v[1]) / cfg.track_s)


def fly(x: float, y: float, v: tuple[float, float], a: tuple[float, float], k: float,
        dt_s: float) -> tuple[float, float, tuple[float, float]]:
    """The exact step of v' = -K v + a, p' = v with K and a held (the module docstring)."""
    kdt = k * dt_s
    if kdt < 1e-8:  # no drag: the double integrator (to first order in K dt)
        return (x + v[0] * dt_s + 0.5 * a[0] * dt_s**2, y + v[1] * dt_s + 0.5 * a[1] * dt_s**2,
                (v[0] + a[0] * dt_s, v[1] + a[1] * dt_s))
    e = math.exp(-kdt)
    g = -math.expm1(-kdt) / k
    h = (dt_s - g) / k
    return (x + g * v[0] + h * a[0], y + g * v[1] + h * a[1],
            (e * v[0] + g * a[0], e * v[1] + g * a[1]))
