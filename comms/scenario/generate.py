"""Scenario documents made in code: a ring of N UAVs, each linked to its two ring neighbours."""

from __future__ import annotations

import math
from typing import Any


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
