"""Plane geometry every package shares: differences in a torus airspace, the unicycle step.

Scalars go through ``math`` (the vehicles' per-tick path, where numpy's call
overhead would cost more than the arithmetic), arrays through numpy; the two
paths compute the same expression in the same order.
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable

from comms.angles import wrap_angle, wrap_angle_one


def torus_delta(delta_m, box_m: float | None):
    """A coordinate difference in a torus of side ``box_m`` (None: open), wrapped to the
    nearest image, in (-box/2, box/2]. Scalar or array; never modifies its argument."""
    if box_m is None:
        return delta_m
    if isinstance(delta_m, np.ndarray):
        d = delta_m - box_m * np.rint(delta_m / box_m)  # rint: 5x cheaper than np.mod here
        d[d <= -box_m / 2.0] += box_m
        return d
    d = math.remainder(delta_m, box_m)
    return d + box_m if d <= -box_m / 2.0 else d


def unicycle_step(x_m, y_m, heading_rad, speed_mps, turn_rate_rps, dt_s: float):
    """One step of MODELS.md 1.1: (x, y, heading) after ``dt_s``, the heading wrapped.

        x' = x + v cos(phi) dt,   y' = y + v sin(phi) dt,   phi' = wrap(phi + omega dt)
    """
    if isinstance(heading_rad, np.ndarray):
        x = x_m + speed_mps * np.cos(heading_rad) * dt_s
        y = y_m + speed_mps * np.sin(heading_rad) * dt_s
        return x, y, wrap_angle(np.asarray(heading_rad + turn_rate_rps * dt_s, dtype=float))
    x = x_m + speed_mps * math.cos(heading_rad) * dt_s
    y = y_m + speed_mps * math.sin(heading_rad) * dt_s
    return x, y, wrap_angle(heading_rad + turn_rate_rps * dt_s)


@register_jitable
def unicycle_step_one(x_m: float, y_m: float, heading_rad: float, speed_mps: float,
                      turn_rate_rps: float, dt_s: float) -> tuple[float, float, float]:
    """`unicycle_step`'s array arithmetic on floats (the heading wrapped as arrays are, by
    `wrap_angle_one`): the form compiled kernels use (`estimators.kernels`)."""
    x = x_m + speed_mps * math.cos(heading_rad) * dt_s
    y = y_m + speed_mps * math.sin(heading_rad) * dt_s
    return x, y, wrap_angle_one(heading_rad + turn_rate_rps * dt_s)
