"""Latitude/longitude <-> local NED about home, flat earth (the ArduPilot ``Location`` convention).

- ``ned_from_global``: (lat, lon) -> (north_m, east_m) about home
- ``global_from_ned``: the exact inverse of that map
- ``EARTH_RADIUS_M``: the sphere both use (ArduPilot ``RADIUS_OF_EARTH``)

The map is linear: north = dlat * R * pi/180, east = dlon * R * pi/180 * cos(home latitude), on a sphere of
radius 6378100 m. The ground station (``gcs``) uses the same formula, so a local waypoint sent as a global
mission item comes back to the same local point (exactly, up to the 1e-7 deg integer quantization of
MISSION_ITEM_INT: 1.1 cm north, 0.9 cm east at latitude 38 deg).

Accuracy against the WGS-84 ellipsoid (checked in ``tests/unit/test_mission_store.py`` with an exact
geodetic -> ECEF -> local ENU transformation): the error grows with the distance from home and is dominated
by the sphere's radius differing from the ellipsoid's radii of curvature: 0.67 % of the distance at the
equator, 0.28 % at latitude 38.4 deg (0.28 m at 100 m, 2.8 m at 1 km), 0.25 % at 60 deg; the flat-earth
neglect itself adds less than 0.1 % within 5 km. Inside the system (vehicle and its ground station) positions
are consistent; the error only shows when a mission is compared with a chart.
"""
from __future__ import annotations

import math

__all__ = ["EARTH_RADIUS_M", "ned_from_global", "global_from_ned"]

EARTH_RADIUS_M = 6378100.0                     # ArduPilot RADIUS_OF_EARTH, m
_M_PER_DEG = EARTH_RADIUS_M * math.pi / 180.0  # 111318.845 m per degree of latitude


def ned_from_global(lat_deg: float, lon_deg: float, home_lat_deg: float, home_lon_deg: float) -> tuple[float, float]:
    """North and east offsets of (lat, lon) from home.

    Parameters
    ----------
    lat_deg, lon_deg : float
        The point, degrees.
    home_lat_deg, home_lon_deg : float
        Home (the origin of local NED), degrees.

    Returns
    -------
    (north_m, east_m) : tuple of float
        Metres; the longitude difference is wrapped to [-180, 180) so the antimeridian is crossed correctly.
    """
    north_m = (lat_deg - home_lat_deg) * _M_PER_DEG
    east_m = _wrap_180(lon_deg - home_lon_deg) * _M_PER_DEG * math.cos(math.radians(home_lat_deg))
    return north_m, east_m


def global_from_ned(north_m: float, east_m: float, home_lat_deg: float, home_lon_deg: float) -> tuple[float, float]:
    """Latitude and longitude (degrees) of the point ``north_m``, ``east_m`` metres from home (inverse map)."""
    lat_deg = home_lat_deg + north_m / _M_PER_DEG
    lon_deg = _wrap_180(home_lon_deg + east_m / (_M_PER_DEG * math.cos(math.radians(home_lat_deg))))
    return lat_deg, lon_deg


def _wrap_180(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0
