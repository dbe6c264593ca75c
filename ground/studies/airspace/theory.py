"""Closed forms of docs/models.md section 7 for random-direction UAVs on a torus of side B.

Without a protocol the UAVs are independent and uniform, so the distance D
between two of them has the density

    f_D(d) = 2 pi d / B^2                             0 <= d < B/2
           = 4 d (pi/2 - 2 arccos(B / (2 d))) / B^2   B/2 <= d < B / sqrt(2)

and a pair collides (D <= d_c) with probability P_2 = pi d_c^2 / B^2; a fleet
of N (N (N - 1) / 2 independent pairs) with P_N = 1 - (1 - P_2)^(N (N-1) / 2).
Sense-and-stop doubles the density of neighbours inside the sensing range,
which gives the upper bounds on the pair and fleet probabilities and the
lower bound on capacity.
"""

from __future__ import annotations

import math
import sys

import numpy as np


def distance_pdf(d, box_m: float) -> np.ndarray:
    d = np.asarray(d, dtype=float)
    b = box_m
    out = np.zeros_like(d)
    inner = (d >= 0) & (d < b / 2)
    outer = (d >= b / 2) & (d < b / math.sqrt(2))
    out[inner] = 2 * math.pi * d[inner] / b**2
    with np.errstate(invalid="ignore"):
        out[outer] = 4 * d[outer] * (math.pi / 2 - 2 * np.arccos(b / (2 * d[outer]))) / b**2
    return out


def pair_collision(collide_m: float, box_m: float) -> float:
    return math.pi * collide_m**2 / box_m**2


def fleet_collision(n: int, collide_m: float, box_m: float) -> float:
    # -expm1(k log1p(-P2)): exact where 1 - P2 rounds to 1 (a small disc in a large box)
    return -math.expm1(n * (n - 1) / 2 * math.log1p(-pair_collision(collide_m, box_m)))


def capacity(threshold: float, collide_m: float, box_m: float) -> int:
    """The largest N with P_N <= threshold."""
    p2 = pair_collision(collide_m, box_m)
    if p2 <= 0.0:  # a disc too small for a double: no fleet size reaches the threshold
        return sys.maxsize
    # log_{1-P2}((1-Pt)^2), with log1p: 1 - P2 rounds to 1 for a small disc in a large box
    pairs = 2.0 * math.log1p(-threshold) / math.log1p(-p2)
    return min(sys.maxsize, math.floor(math.sqrt(pairs + 0.25) + 0.5))


def stop_pair_bound(collide_m: float, sense_m: float, speed_m: float, box_m: float) -> float:
    """Upper bound of the pair collision probability under sense-and-stop."""
    return 2 * math.pi * collide_m**2 / (math.pi * (sense_m - speed_m) ** 2 + box_m**2)


def stop_fleet_bound(n: int, collide_m: float, sense_m: float, speed_m: float,
                     box_m: float) -> float:
    return n * (n - 1) / 2 * stop_pair_bound(collide_m, sense_m, speed_m, box_m)


def stop_capacity_bound(threshold: float, collide_m: float, sense_m: float, speed_m: float,
                        box_m: float) -> int:
    """A lower bound of the capacity under sense-and-stop."""
    ratio = threshold * (math.pi * (sense_m - speed_m) ** 2 + box_m**2) / (math.pi * collide_m**2)
    return min(sys.maxsize, math.floor(math.sqrt(ratio + 0.25) + 0.5))


def theory(protocol: str, n: int, collide_m: float, sense_m: float, speed_m: float,
           box_m: float) -> tuple[float | None, str | None]:
    """(value, kind) of the fleet collision probability where section 7 has one."""
    if protocol == "none":
        return fleet_collision(n, collide_m, box_m), "exact"
    if protocol == "stop":
        return stop_fleet_bound(n, collide_m, sense_m, speed_m, box_m), "upper_bound"
    return None, None
