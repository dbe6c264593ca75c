"""Angles and the frame conventions of swarmlink, in one place.

Inside the models: ENU local tangent plane, heading ``phi`` measured from +x
(East) counter-clockwise, radians. Scenario files: compass degrees, clockwise
from North. MAVLink: NED, yaw from North clockwise, radians or degrees.
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable

TWO_PI = 2.0 * math.pi


def wrap_angle(angle_rad):
    """Wrap an angle (scalar or array) to (-pi, pi].

    The one helper used for every angle difference in the project (a test fails
    on a second one). Scalars take libm's ``fmod``; arrays subtract the nearest
    whole turn (``rint``), a third of the cost of a floating remainder on the
    channel's link arrays, then move -pi to pi. Never modifies its argument.
    """
    if isinstance(angle_rad, np.ndarray):
        if angle_rad.ndim == 0:
            return np.asarray(wrap_angle(float(angle_rad)))
        turns = angle_rad * (1.0 / TWO_PI)
        np.rint(turns, out=turns)
        turns *= -TWO_PI
        turns += angle_rad
        turns[turns <= -math.pi] += TWO_PI
        return turns
    wrapped = math.fmod(angle_rad + math.pi, TWO_PI)
    if wrapped < 0.0:
        wrapped += TWO_PI
    wrapped -= math.pi
    return wrapped + TWO_PI if wrapped <= -math.pi else wrapped


@register_jitable
def wrap_angle_one(angle_rad: float) -> float:
    """`wrap_angle`'s array arithmetic (the nearest whole turn subtracted) on one float: the
    form compiled kernels use, so that their angles round as the array code's do. Plain
    Python when called from Python; numba compiles it into a kernel that calls it."""
    t = -np.rint(angle_rad * (1.0 / TWO_PI)) * TWO_PI + angle_rad
    return t + TWO_PI if t <= -math.pi else t


def compass_deg_to_enu_rad(heading_deg: float) -> float:
    """Compass heading (deg, clockwise from North) to ENU heading (rad from East, CCW)."""
    return wrap_angle(math.radians(90.0 - heading_deg))


def enu_rad_to_compass_deg(heading_enu_rad: float) -> float:
    """ENU heading (rad from East, CCW) to compass heading in [0, 360) degrees."""
    return (90.0 - math.degrees(heading_enu_rad)) % 360.0


def enu_to_ned_yaw_rad(heading_enu_rad: float) -> float:
    """ENU heading to MAVLink NED yaw (rad from North, clockwise), wrapped to (-pi, pi]."""
    return wrap_angle(math.pi / 2.0 - heading_enu_rad)


def ned_yaw_to_enu_rad(yaw_ned_rad: float) -> float:
    """MAVLink NED yaw (rad from North, clockwise) to ENU heading, wrapped to (-pi, pi]."""
    return wrap_angle(math.pi / 2.0 - yaw_ned_rad)


def body_cw_deg_to_ccw_rad(yaw_deg: float) -> float:
    """Body-relative yaw in degrees, clockwise positive (scenario, gimbal), to CCW radians."""
    return wrap_angle(-math.radians(yaw_deg))
