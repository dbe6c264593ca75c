"""Scenarios made in code: a ring of N UAVs, each linked to its two ring neighbours; and the
shifted pair of the step-size acceptance (overrides of acda_pair)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def ring(n: int, *, name: str | None = None, radius_m: float | None = None,
         duration_s: float = 60.0) -> dict[str, Any]:
    """A TOML-ready document: N smooth-turn UAVs on a circle, heading along it,
    the radio topology a ring, one antenna per neighbour pointed at it."""
    if n < 3:
        raise ValueError(f"a ring needs at least 3 UAVs, found {n}")
    radius = radius_m if radius_m is not None else max(150.0, 300.0 * n / (2 * math.pi))
    vehicles = []
    for i in range(n):
        a = 2 * math.pi * i / n
        x, y = radius * math.cos(a), radius * math.sin(a)
        heading = (-math.degrees(a)) % 360.0  # compass heading tangent to the circle
        peers = (n if i == 0 else i, 1 if i == n - 1 else i + 2)  # sysids are i + 1
        mounts = []
        for peer in peers:
            b = 2 * math.pi * (peer - 1) / n
            bearing = math.degrees(math.atan2(radius * math.cos(b) - x,
                                              radius * math.sin(b) - y))  # compass to peer
            mounts.append({"peer": peer, "yaw_deg": (bearing - heading + 180.0) % 360.0 - 180.0})
        vehicles.append({
            "sysid": i + 1,
            "start": {"x_m": x, "y_m": y, "alt_m": 100.0, "heading_deg": heading},
            "mobility": {"model": "smooth_turn", "speed_min_mps": 10.0, "speed_max_mps": 15.0,
                         "curvature_sigma_per_m": 0.01, "mean_hold_s": 20.0},
            "antennas": mounts})
    links = [[i + 1, (i + 1) % n + 1] for i in range(n)]
    return {"run": {"name": name or f"ring{n}", "duration_s": duration_s},
            "radio": {"topology": links}, "vehicle": vehicles}


#: acda_pair's plate yaws (body frame, compass) that point each UAV at its peer at t = 0
PAIR_AIM_DEG = {1: 71.6, 2: 161.6}


def shifted_pair(seed: int, dt_s: float, controller: str, *,
                 duration_s: float = 120.0) -> tuple[str, ...]:
    """``--set`` overrides of acda_pair: the antenna-control acceptance of the step-size issue.

    Per seed, each side's environment shifted by 10-20 deg (random sign) and each plate
    starting up to 90 deg off the bearing to its peer; no GPS denial; the transmit power
    10 dB above acda_pair's, because two smooth-turn UAVs drift apart (300 m at the start,
    often 600-900 m after 2 min) and with acda_pair's margin the link would end by range,
    which no pointing fixes. The draws depend on the seed only, so every controller and
    step size sees the same pair.
    """
    rng = np.random.default_rng(1000 + seed)
    sets = [f"run.seed={seed}", f"run.dt_s={dt_s}", f"run.duration_s={duration_s}",
            "gps.denied=[]", "radio.tx_power_dbm=10",
            f"onboard.antenna_controller={controller}"]
    for sysid, peer in ((1, 2), (2, 1)):
        shift = float(rng.uniform(10.0, 20.0) * rng.choice([-1.0, 1.0]))
        yaw = PAIR_AIM_DEG[sysid] + float(rng.uniform(-90.0, 90.0))
        sets += [f"vehicle.{sysid}.environment.shift_deg={shift:.3f}",
                 f"vehicle.{sysid}.antennas=[{{ peer = {peer}, yaw_deg = {yaw:.3f} }}]"]
    return tuple(sets)
