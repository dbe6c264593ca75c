"""Plane geometry every package shares: differences in a torus airspace, the unicycle step.

Scalars go through ``math`` (the vehicles' per-tick path, where numpy's call
overhead would cost more than the arithmetic), arrays through numpy; the two
paths compute the same expression in the same order.
"""

from __future__ import annotations

import functools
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


def pairwise_deltas(xy_m: np.ndarray, box_m: float | None) -> tuple[np.ndarray, np.ndarray]:
    """dx, dy of every ordered pair, wrapped in a torus of side ``box_m`` (None: open), for
    positions ``xy_m`` shaped (..., N, 2): [..., i, j] = position of j minus position of i
    (N x N arrays, as BlueSky keeps them)."""
    x, y = xy_m[..., 0], xy_m[..., 1]
    return (torus_delta(x[..., None, :] - x[..., :, None], box_m),
            torus_delta(y[..., None, :] - y[..., :, None], box_m))


@functools.cache
def pairs_of(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The pairs i < j of n items (``np.triu_indices(n, 1)``, which builds them from an
    n x n mask every call), computed once per n. Read-only: callers index with them."""
    i, j = np.triu_indices(n, 1)
    i.flags.writeable = j.flags.writeable = False
    return i, j


def pair_deltas(xy_m: np.ndarray, box_m: float | None) -> tuple[np.ndarray, np.ndarray]:
    """dx, dy of the pairs i < j of `pairs_of` (position of j minus position of i), wrapped
    as `pairwise_deltas`, for positions shaped (..., N, 2): shaped (..., N (N - 1) / 2)."""
    i, j = pairs_of(xy_m.shape[-2])
    return (torus_delta(xy_m[..., j, 0] - xy_m[..., i, 0], box_m),
            torus_delta(xy_m[..., j, 1] - xy_m[..., i, 1], box_m))


def unicycle_step(x_m, y_m, heading_rad, speed_mps, turn_rate_rps, dt_s: float):
    """One step of docs/models.md 1.1: (x, y, heading) after ``dt_s``, the heading wrapped.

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
    `wrap_angle_one`): the form compiled kernels use (`estimators.neighbour_compiled`,
    `estimators.own_filter_compiled`)."""
    x = x_m + speed_mps * math.cos(heading_rad) * dt_s
    y = y_m + speed_mps * math.sin(heading_rad) * dt_s
    return x, y, wrap_angle_one(heading_rad + turn_rate_rps * dt_s)
