"""Seeded smooth-turn paths with GPS noise, flown by the vehicles' own mobility code."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from comms.angles import wrap_angle
from comms.scenario import Mobility
from vehicles import mobility


@dataclass(frozen=True)
class Path:
    truth: np.ndarray  # (steps, 3): x, y, phi at each tick
    maneuver: np.ndarray  # (steps, 2): v, omega flown from each tick to the next
    gps: np.ndarray  # (steps, 2): noisy fixes
    cfg: Mobility
    dt_s: float = 0.1

    def segments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The realised maneuvers: speed, curvature and holding time of each segment."""
        change = np.flatnonzero((np.diff(self.maneuver, axis=0) != 0).any(axis=1)) + 1
        starts = np.concatenate([[0], change])
        speed = self.maneuver[starts, 0]
        curvature = self.maneuver[starts, 1] / speed
        holds = np.diff(starts) * self.dt_s  # completed segments only
        return speed, curvature, holds


def smooth_turn(seed: int, steps: int, dt_s: float = 0.1, gps_sigma_m: float = 1.0,
                cfg: Mobility | None = None) -> Path:
    cfg = cfg or Mobility(model="smooth_turn")
    rng = np.random.default_rng(seed)
    state = mobility.initial(cfg, rng)
    x, y, phi = 0.0, 0.0, float(rng.uniform(-math.pi, math.pi))
    truth, man, gps = [], [], []
    for _ in range(steps):
        state, m = mobility.step(cfg, state, rng, dt_s)
        truth.append((x, y, phi))
        man.append((m.speed_mps, m.turn_rate_rps))
        gps.append((x + gps_sigma_m * rng.standard_normal(),
                    y + gps_sigma_m * rng.standard_normal()))
        x += m.speed_mps * math.cos(phi) * dt_s
        y += m.speed_mps * math.sin(phi) * dt_s
        phi = wrap_angle(phi + m.turn_rate_rps * dt_s)
    return Path(np.array(truth), np.array(man), np.array(gps), cfg, dt_s)
