"""Random mobility models: the intent a UAV's autopilot is asked to fly (docs/models.md section 1).

Each model is a pair of pure functions on a frozen state: ``initial(cfg, rng)``
and ``step(cfg, state, rng, dt_s) -> (state, Maneuver)``. Draw order is fixed
so that the same stream always yields the same path.

* Smooth Turn: at each step the maneuver switches with probability
  ``P = 1 - exp(-dt / mean_hold)`` (or ``dt / mean_hold``, first order); on a
  switch it redraws ``v ~ U(v_min, v_max)`` and ``kappa ~ N(0, sigma_kappa^2)``.
  The turn rate is ``omega = v * kappa``.
* Random Direction: every ``travel_steps`` steps it draws a heading
  ``Theta ~ U[0, 2 pi)`` and flies it at constant speed.
* Hold: hover in place.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from comms.scenario import Mobility


class Maneuver(NamedTuple):
    """What to fly during the next step: speed, turn rate, and an optional new heading."""

    speed_mps: float
    turn_rate_rps: float = 0.0
    heading_rad: float | None = None  # set: fly this heading (random direction, overrides)


class SmoothTurnState(NamedTuple):
    speed_mps: float
    curvature_per_m: float
    switches: int = 0


class RandomDirectionState(NamedTuple):
    heading_rad: float
    steps_left: int


class HoldState(NamedTuple):
    pass


MobilityState = SmoothTurnState | RandomDirectionState | HoldState


def switch_probability(cfg: Mobility, dt_s: float) -> float:
    if cfg.switch == "first_order":
        return min(1.0, dt_s / cfg.mean_hold_s)
    return 1.0 - math.exp(-dt_s / cfg.mean_hold_s)


def _draw_turn(cfg: Mobility, rng: np.random.Generator) -> tuple[float, float]:
    speed = float(rng.uniform(cfg.speed_min_mps, cfg.speed_max_mps))
    curvature = float(rng.normal(cfg.curvature_mean_per_m, cfg.curvature_sigma_per_m))
    return speed, curvature


def initial(cfg: Mobility, rng: np.random.Generator) -> MobilityState:
    if cfg.model == "smooth_turn":
        speed, curvature = _draw_turn(cfg, rng)
        return SmoothTurnState(speed, curvature)
    if cfg.model == "random_direction":
        return RandomDirectionState(0.0, 0)
    return HoldState()


def step(cfg: Mobility, state: MobilityState, rng: np.random.Generator,
         dt_s: float) -> tuple[MobilityState, Maneuver]:
    """Advance the switching process by one step and return the maneuver to fly."""
    if isinstance(state, SmoothTurnState):
        if rng.random() < switch_probability(cfg, dt_s):
            speed, curvature = _draw_turn(cfg, rng)
            state = SmoothTurnState(speed, curvature, state.switches + 1)
        return state, Maneuver(state.speed_mps, state.speed_mps * state.curvature_per_m)
    if isinstance(state, RandomDirectionState):
        if state.steps_left <= 0:
            state = RandomDirectionState(float(rng.uniform(0.0, 2.0 * math.pi)),
                                         cfg.travel_steps)
        state = RandomDirectionState(state.heading_rad, state.steps_left - 1)
        return state, Maneuver(cfg.speed_mps, 0.0, state.heading_rad)
    return state, Maneuver(0.0)
