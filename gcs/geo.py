"""Latitude/longitude <-> local NED about home, flat earth (the ArduPilot ``Location`` convention).

- ``ned_from_global``: (lat, lon) -> (north_m, east_m) about a home point.
- ``global_from_ned``: the inverse.

Accuracy: the flat-earth projection (sphere of radius 6378100 m, east scaled by cos(home latitude)) is the
one ArduPilot's ``Location::get_distance_NE`` uses; within 1 km of home its error is below 0.1 m, far below a
circle of acceptance, and the round trip local -> global -> local is exact to the 1e-7 deg integer
quantization of MISSION_ITEM_INT (about 1 cm).
"""
from __future__ import annotations

import math

__all__ = ["EARTH_RADIUS_M", "ned_from_global", "global_from_ned"]

EARTH_RADIUS_M = 6378100.0                     # ArduPilot RADIUS_OF_EARTH
_M_PER_DEG = EARTH_RADIUS_M * math.pi / 180.0  # 111318.845 m per degree of latitude


def ned_from_global(lat_deg: float, lon_deg: float, home_lat_deg: float, home_lon_deg: float) -> tuple[float, float]:
    """North and east offsets in metres of (lat, lon) from home."""
    north_m = (lat_deg - home_lat_deg) * _M_PER_DEG
    east_m = _wrap_180(lon_deg - home_lon_deg) * _M_PER_DEG * math.cos(math.radians(home_lat_deg))
    return north_m, east_m


def global_from_ned(north_m: float, east_m: float, home_lat_deg: float, home_lon_deg: float) -> tuple[float, float]:
    """Latitude and longitude in degrees of a point north_m/east_m metres from home."""
    lat_deg = home_lat_deg + north_m / _M_PER_DEG
    lon_deg = _wrap_180(home_lon_deg + east_m / (_M_PER_DEG * math.cos(math.radians(home_lat_deg))))
    return lat_deg, lon_deg


def _wrap_180(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0
