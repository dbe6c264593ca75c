"""Unicycle kinematics of docs/models.md section 1 (ENU, heading from East counter-clockwise).

    x[k+1]   = x[k] + v cos(phi[k]) dt
    y[k+1]   = y[k] + v sin(phi[k]) dt
    phi[k+1] = phi[k] + omega dt

A maneuver that names a heading sets ``phi[k]`` first (random direction,
velocity overrides). In a torus airspace positions wrap into ``[0, B)``.
"""

from __future__ import annotations

from typing import NamedTuple

from comms.angles import wrap_angle
from comms.geometry import unicycle_step
from comms.scenario import Airspace
from vehicles.mobility import Maneuver


class Pose(NamedTuple):  # NamedTuples here: several are built per vehicle per tick
    x_m: float
    y_m: float
    z_m: float
    heading_rad: float


def apply_heading(pose: Pose, maneuver: Maneuver) -> Pose:
    """The pose with the maneuver's commanded heading, if it names one."""
    if maneuver.heading_rad is None:
        return pose
    return Pose(pose.x_m, pose.y_m, pose.z_m, wrap_angle(maneuver.heading_rad))


def integrate(pose: Pose, maneuver: Maneuver, dt_s: float, airspace: Airspace) -> Pose:
    """One step of the discrete dynamics from ``pose`` flying ``maneuver``."""
    x, y, heading = unicycle_step(pose.x_m, pose.y_m, pose.heading_rad, maneuver.speed_mps,
                                  maneuver.turn_rate_rps, dt_s)
    if airspace.kind == "torus":
        x %= airspace.size_m
        y %= airspace.size_m
    return Pose(x, y, pose.z_m, heading)
