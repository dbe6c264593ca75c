"""Local tangent plane <-> geodetic conversion around the scenario's home point.

A spherical-Earth local tangent plane: accurate to centimetres over the few
kilometres a swarm scenario spans, and exactly invertible, which is what the
simulation needs (SI metres inside, degrees only on the MAVLink wire).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

EARTH_RADIUS_M = 6_378_137.0


@functools.lru_cache(maxsize=16)
def home_of(world) -> Home:
    """The scenario's home point (`comms.scenario.WorldConfig`'s ``home_*``), built once per
    world (telemetry asks for it every tick)."""
    return Home(world.home_lat_deg, world.home_lon_deg, world.home_alt_m)


@dataclass(frozen=True)
class Home:
    lat_deg: float
    lon_deg: float
    alt_m: float

    @functools.cached_property
    def _east_m(self) -> float:
        """Metres per radian of longitude at home (every vehicle converts every tick)."""
        return EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))

    def to_geodetic(self, x_m: float, y_m: float, up_m: float) -> tuple[float, float, float]:
        """ENU metres (x east, y north, up) to (lat_deg, lon_deg, alt_m above MSL)."""
        lat = self.lat_deg + math.degrees(y_m / EARTH_RADIUS_M)
        lon = self.lon_deg + math.degrees(x_m / self._east_m)
        return lat, lon, self.alt_m + up_m

    def to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m above MSL) to ENU metres relative to home."""
        y = math.radians(lat_deg - self.lat_deg) * EARTH_RADIUS_M
        x = (
            math.radians(lon_deg - self.lon_deg)
            * EARTH_RADIUS_M
            * math.cos(math.radians(self.lat_deg))
        )
        return x, y, alt_m - self.alt_m
