"""The in-memory mission every file format reads into and writes from.

- ``MissionItem``: one MAV_CMD_NAV_WAYPOINT, in a global frame (lat/lon/altitude) or in MAV_FRAME_LOCAL_NED
  (north/east/depth in metres), with its hold time and acceptance radius.
- ``Mission``: an optional home (lat, lon, alt) and the waypoints (seq 1..N; seq 0 on the wire is home).
- ``MissionFileError``: the one-line error a reader raises: ``file:line: field: what is wrong``.
- Conversions between local and global missions about a home point (``to_global``, ``to_local``).

Depth convention (ArduSub): global items carry depth as negative altitude relative to home at the surface,
so altitude 0 is the surface and -10 m is 10 m deep; local items carry z = depth, positive down.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from auv_common.geo import global_from_ned, ned_from_global
from auv_common.frames import (FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT,
                               FRAME_LOCAL_NED, GLOBAL_FRAMES, MAV_CMD_NAV_WAYPOINT, SUPPORTED_FRAMES)

__all__ = ["MissionItem", "Mission", "Home", "MissionFileError", "FRAME_GLOBAL", "FRAME_LOCAL_NED",
           "FRAME_GLOBAL_RELATIVE_ALT", "GLOBAL_FRAMES", "CMD_NAV_WAYPOINT", "frame_name"]

# MAV_FRAME numbers (common.xml), the same table the autopilot's mission store validates against; the _INT
# variants are what MISSION_ITEM_INT carries on the wire.
CMD_NAV_WAYPOINT = MAV_CMD_NAV_WAYPOINT

_FRAME_NAMES = {FRAME_GLOBAL: "GLOBAL", FRAME_LOCAL_NED: "LOCAL_NED", FRAME_GLOBAL_RELATIVE_ALT: "GLOBAL_RELATIVE_ALT",
                FRAME_GLOBAL_INT: "GLOBAL_INT", FRAME_GLOBAL_RELATIVE_ALT_INT: "GLOBAL_RELATIVE_ALT_INT"}


def frame_name(frame: int) -> str:
    return _FRAME_NAMES.get(frame, str(frame))


class MissionFileError(ValueError):
    """A mission file that cannot be read; the message is one line naming file, line and field."""

    def __init__(self, path, line: int | None, field_name: str | None, problem: str):
        where = str(path) + (f":{line}" if line else "")
        super().__init__(f"{where}: {field_name}: {problem}" if field_name else f"{where}: {problem}")
        self.path, self.line, self.field, self.problem = str(path), line, field_name, problem


@dataclass(frozen=True, slots=True)
class Home:
    """Home at the surface: latitude and longitude in degrees, altitude AMSL in metres (0 for the sea surface)."""
    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    @staticmethod
    def valid(lat_deg: float, lon_deg: float) -> bool:
        """A latitude and longitude on the globe (finite, |lat| <= 90, |lon| <= 180), as every reader checks."""
        return math.isfinite(lat_deg) and math.isfinite(lon_deg) and -90 <= lat_deg <= 90 and -180 <= lon_deg <= 180


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One MAV_CMD_NAV_WAYPOINT.

    Global frames: ``x`` latitude deg, ``y`` longitude deg, ``z`` altitude m (= -depth, relative to home).
    MAV_FRAME_LOCAL_NED: ``x`` north m, ``y`` east m, ``z`` depth m (down). ``hold_s`` is param1,
    ``radius_m`` param2 (0: the vehicle's default circle of acceptance, 2 L, eq. 3).
    """
    frame: int
    x: float
    y: float
    z: float
    hold_s: float = 0.0
    radius_m: float = 0.0
    command: int = CMD_NAV_WAYPOINT

    @property
    def is_global(self) -> bool:
        return self.frame in GLOBAL_FRAMES

    @property
    def depth_m(self) -> float:
        """Depth below the surface at home, m (positive down)."""
        return -self.z if self.is_global else self.z


@dataclass(frozen=True, slots=True)
class Mission:
    """Home (None when the file has none) and the waypoints in order (seq 1..N on the wire)."""
    items: tuple[MissionItem, ...]
    home: Home | None = None
    source: str = ""
    meta: dict = field(default_factory=dict, compare=False)

    @property
    def is_local(self) -> bool:
        return bool(self.items) and all(not it.is_global for it in self.items)

    def to_global(self, home: Home) -> "Mission":
        """Every item in MAV_FRAME_GLOBAL_RELATIVE_ALT about ``home`` (altitude = -depth)."""
        out = []
        for it in self.items:
            if it.is_global:
                out.append(it)
            else:
                lat, lon = global_from_ned(it.x, it.y, home.lat_deg, home.lon_deg)
                out.append(replace(it, frame=FRAME_GLOBAL_RELATIVE_ALT, x=lat, y=lon, z=0.0 - it.z))
        return replace(self, items=tuple(out), home=self.home or home)

    def to_local(self, home: Home) -> "Mission":
        """Every item in MAV_FRAME_LOCAL_NED about ``home`` (z = depth)."""
        out = []
        for it in self.items:
            if it.is_global:
                n, e = ned_from_global(it.x, it.y, home.lat_deg, home.lon_deg)
                depth = -it.z if it.frame in (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT) \
                    else home.alt_m - it.z
                out.append(replace(it, frame=FRAME_LOCAL_NED, x=n, y=e, z=depth))
            else:
                out.append(it)
        return replace(self, items=tuple(out), home=self.home or home)

    def local_points(self, home: Home | None = None) -> list[tuple[float, float, float]]:
        """(north_m, east_m, depth_m) of each waypoint; global items need a home."""
        if not self.is_local:
            home = home or self.home
            if home is None:
                raise ValueError("a global mission needs a home to be placed in local NED")
            return [(it.x, it.y, it.z) for it in self.to_local(home).items]
        return [(it.x, it.y, it.z) for it in self.items]


def check_item(path, line: int | None, label: str, item: MissionItem) -> MissionItem:
    """Common validation of one item read from a file; raises MissionFileError."""
    if item.command != CMD_NAV_WAYPOINT:
        raise MissionFileError(path, line, f"{label}.command",
                               f"command {item.command} is not supported (only 16 MAV_CMD_NAV_WAYPOINT)")
    if item.frame not in SUPPORTED_FRAMES:
        raise MissionFileError(path, line, f"{label}.frame", f"frame {item.frame} is not supported "
                               "(0 GLOBAL, 1 LOCAL_NED, 3 GLOBAL_RELATIVE_ALT, 5/6 their _INT forms)")
    for name in ("x", "y", "z", "hold_s", "radius_m"):
        if not math.isfinite(getattr(item, name)):
            raise MissionFileError(path, line, f"{label}.{name}", "not a finite number")
    if item.is_global:
        if not -90.0 <= item.x <= 90.0:
            raise MissionFileError(path, line, f"{label}.latitude", f"{item.x} is outside [-90, 90] deg")
        if not -180.0 <= item.y <= 180.0:
            raise MissionFileError(path, line, f"{label}.longitude", f"{item.y} is outside [-180, 180] deg")
    if item.depth_m < 0.0 and item.frame != FRAME_GLOBAL and item.frame != FRAME_GLOBAL_INT:
        raise MissionFileError(path, line, f"{label}.depth", f"{item.depth_m:g} m is above the surface")
    if item.hold_s < 0.0:
        raise MissionFileError(path, line, f"{label}.hold_s", "negative hold time")
    if item.radius_m < 0.0:
        raise MissionFileError(path, line, f"{label}.radius_m", "negative acceptance radius")
    return item
