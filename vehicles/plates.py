"""Antenna plates: yaw-only gimbals turned by a rate-limited motor (docs/models.md section 2).

World-frame boresight ``theta = phi + yaw_body``; the plate rate
``omega_plate`` is limited to ``|omega_plate| <= omega_max``, so

    theta[k+1] = theta[k] + (omega_plate[k] + omega_body[k]) dt.

A plate is driven either by a rate command (held until replaced) or by a yaw
target, in the body frame or locked in the world frame, that it turns towards
at up to the maximum rate without overshooting.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from comms.angles import wrap_angle


class Plate(NamedTuple):
    plate_id: int  # 1-based gimbal device id
    peer: int
    yaw_body_rad: float  # counter-clockwise, relative to the body
    rate_cmd_rps: float = 0.0
    target_body_rad: float | None = None
    target_world_rad: float | None = None
    last_rate_rps: float = 0.0

    def heading_world(self, body_heading_rad: float) -> float:
        return wrap_angle(body_heading_rad + self.yaw_body_rad)


def command_rate(plate: Plate, rate_rps: float) -> Plate:
    return plate._replace(rate_cmd_rps=rate_rps, target_body_rad=None, target_world_rad=None)


def command_yaw(plate: Plate, yaw_rad: float, world_frame: bool) -> Plate:
    if world_frame:
        return plate._replace(target_world_rad=wrap_angle(yaw_rad), target_body_rad=None,
                              rate_cmd_rps=0.0)
    return plate._replace(target_body_rad=wrap_angle(yaw_rad), target_world_rad=None,
                          rate_cmd_rps=0.0)


def advance(plate: Plate, body_heading_rad: float, body_turn_rate_rps: float, dt_s: float,
            rate_max_rps: float) -> Plate:
    """One step of the plate motor; ``body_heading_rad`` is the heading at the step start."""
    if plate.target_world_rad is not None:
        # the body turns during the step: aim at the target relative to the body at its end
        body_end = body_heading_rad + body_turn_rate_rps * dt_s
        error = wrap_angle(plate.target_world_rad - body_end - plate.yaw_body_rad)
        rate = error / dt_s
    elif plate.target_body_rad is not None:
        rate = wrap_angle(plate.target_body_rad - plate.yaw_body_rad) / dt_s
    else:
        rate = plate.rate_cmd_rps
    rate = max(-rate_max_rps, min(rate_max_rps, rate))
    if not math.isfinite(rate):
        rate = 0.0
    return plate._replace(yaw_body_rad=wrap_angle(plate.yaw_body_rad + rate * dt_s),
                          last_rate_rps=rate)
