"""Onboard sense-and-avoid: one UAV's protocol decision from what it sensed, and its commands.

The UAV knows its own position (its flight controller's navigation solution)
and the traffic its sensor reported (ADSB_VEHICLE); it runs the fleet
protocol of `controllers.avoidance` on itself plus that traffic and keeps its
own row. `SenseAndAvoid.update` returns the command to give the flight
controller when the action changes (or, when steering, at every tick, since
a velocity setpoint lapses): hold, resume, or fly a velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.avoidance import FOLLOW, STEER, STOP, decide


@dataclass(frozen=True)
class Command:
    kind: str  # "hold", "resume" or "velocity"
    vx_east_mps: float = 0.0
    vy_north_mps: float = 0.0


@dataclass
class SenseAndAvoid:
    protocol: str
    sense_m: float
    speed_mps: float  # the speed to fly while steering
    box_m: float | None  # torus side, None for open airspace
    action: int = FOLLOW
    intruder: int | None = None

    def update(self, own_xy: tuple[float, float], traffic: dict[int, tuple[float, float]],
               rng: np.random.Generator) -> tuple[Command | None, str | None]:
        """The command to send now (or None), and an event: "start", "end" or None."""
        ids = sorted(traffic)
        pos = np.array([[own_xy, *[traffic[i] for i in ids]]], dtype=float).reshape(1, -1, 2)
        d = decide(self.protocol, pos, self.sense_m, self.box_m, rng)
        action, heading = int(d.action[0, 0]), float(d.heading_rad[0, 0])
        j = int(d.intruder[0, 0])
        previous, self.action = self.action, action
        self.intruder = ids[j - 1] if j > 0 else None
        event = "start" if previous == FOLLOW and action != FOLLOW else \
            "end" if previous != FOLLOW and action == FOLLOW else None
        if action == STOP:
            return (Command("hold") if previous != STOP else None), event
        if action == STEER:
            return Command("velocity", self.speed_mps * math.cos(heading),
                           self.speed_mps * math.sin(heading)), event
        return (Command("resume") if previous != FOLLOW else None), event
