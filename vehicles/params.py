"""The flight controller's parameter table: what a ground station lists, reads and sets.

Each parameter changes the simulation at run time: GPS noise, a GPS outage
switch (how a scripted or manual GPS denial reaches the vehicle), and the
antenna plates' rate limit. Values are floats on the wire (MAV_PARAM_TYPE_REAL32).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from comms.scenario import DenialWindow, Scenario


@dataclass(frozen=True)
class ParamSpec:
    name: str
    minimum: float
    maximum: float
    doc: str


GPS_DISABLE, GPS_SIGMA, PLATE_RATE_MAX = "SIM_GPS_DISABLE", "SIM_GPS_SIGMA", "PLATE_RATE_MAX"
SPECS = (
    ParamSpec(GPS_DISABLE, 0.0, 1.0, "1: the GPS produces no fix (fix_type 0)"),
    ParamSpec(GPS_SIGMA, 0.0, 100.0, "GPS noise per axis, metres"),
    ParamSpec(PLATE_RATE_MAX, 1.0, 720.0, "antenna plate rate limit, deg/s"),
)
BY_NAME = {p.name: p for p in SPECS}


def defaults(scn: Scenario) -> dict[str, float]:
    return {GPS_DISABLE: 0.0, GPS_SIGMA: scn.gps.sigma_m,
            PLATE_RATE_MAX: scn.antenna.plate_rate_max_dps}


def check(name: str, value: float) -> str | None:
    """None when ``name = value`` is acceptable, else the reason it is not."""
    spec = BY_NAME.get(name)
    if spec is None:
        return f"unknown parameter {name}"
    if not math.isfinite(value) or not spec.minimum <= value <= spec.maximum:
        return f"{name} must be in [{spec.minimum:g}, {spec.maximum:g}]"
    return None


def effective(scn: Scenario, sysid: int, values: dict[str, float]) -> Scenario:
    """The scenario as this vehicle's parameters make it."""
    gps = replace(scn.gps, sigma_m=values[GPS_SIGMA])
    if values[GPS_DISABLE] >= 0.5:
        gps = replace(gps, denied=(*gps.denied, DenialWindow(0.0, math.inf, (sysid,))))
    antenna = replace(scn.antenna, plate_rate_max_dps=values[PLATE_RATE_MAX])
    return replace(scn, gps=gps, antenna=antenna)
