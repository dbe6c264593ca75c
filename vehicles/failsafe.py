"""The ground-station failsafe: hold when a ground station that was there goes silent.

A ground station that has sent a HEARTBEAT (type MAV_TYPE_GCS) is there; once no such
heartbeat has arrived for more than ``[gcs] heartbeat_timeout_s`` of sim time, and
``[gcs] failsafe = "hold"``, the flight controller holds (hovers) and says so once
(STATUSTEXT, critical). A heartbeat that comes back clears the failsafe; the hold then
stays until a command resumes the mobility intent, as on a real autopilot. Pure: the
sim time and what arrived in, the decision out.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class GcsFailsafe:
    timeout_s: float
    hold: bool  # the scenario's failsafe is "hold"
    last_heartbeat_s: float | None = None  # sim time of the last ground-station HEARTBEAT
    active: bool = False

    def step(self, t_s: float, gcs_heartbeat: bool) -> bool:
        """This tick (sim time ``t_s``; a ground-station heartbeat arrived or not): True when
        the failsafe triggers now (hold, and say so)."""
        if gcs_heartbeat:
            self.last_heartbeat_s = t_s
            self.active = False
        lost = self.last_heartbeat_s is not None and t_s - self.last_heartbeat_s > self.timeout_s
        if lost and not self.active and self.hold:
            self.active = True
            return True
        return False
