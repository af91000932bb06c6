"""The mission store (ArduPilot ``AP_Mission``): what the ground station uploaded, validated and in local NED.

- hold the active mission: item 0 is home, items 1..N are MAV_CMD_NAV_WAYPOINT
- convert a MAVLink mission item (MISSION_ITEM_INT or the legacy float MISSION_ITEM) to local NED about home
  and back: global frames carry depth as negative altitude with home at the surface (ArduSub), MAV_FRAME_LOCAL_NED
  carries x/y in metres (scaled by 1e4 in MISSION_ITEM_INT) and z = depth down
- validate each item (frame, command, finite parameters, depth between the surface and the rated depth, distance
  from home) and name the MAV_MISSION_RESULT that refuses it
- replace the whole mission atomically: nothing changes unless every item is valid, then ``on_change`` is called
  with the new waypoints (the link hands them to ``AutopilotCore.set_mission``)

Usage::

    store = MissionStore(home_lat_deg=38.40, home_lon_deg=-9.30, limits=MissionLimits())
    item = store.decode(msg, is_int=True)      # MissionItem, or raises MissionItemError(result, text)
    store.replace([home_item, item1, ...])     # validates all, then swaps and calls on_change(waypoints)
    store.item_fields(seq, is_int=True)        # the fields of MISSION_ITEM(_INT) ``seq`` for a download

Frames and their meaning (documented in docs/mavlink.md):

==========================================  =========================  =======================================
frame                                       x, y                       z
==========================================  =========================  =======================================
MAV_FRAME_GLOBAL (0), GLOBAL_INT (5)        lat, lon (deg; 1e7 in INT)  altitude AMSL, m; home is at the surface
                                                                       at AMSL 0, so depth = -z
MAV_FRAME_GLOBAL_RELATIVE_ALT (3), _INT (6)  lat, lon                   altitude relative to home, m; depth = -z
MAV_FRAME_LOCAL_NED (1)                     north, east (m; 1e4 in INT)  down, m; depth = z
==========================================  =========================  =======================================
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

from auv_common import geo

from auv_common.frames import (FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT,  # noqa: F401
                                FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_LOCAL_NED, GLOBAL_FRAMES,
                                MAV_CMD_NAV_WAYPOINT, SUPPORTED_FRAMES)

__all__ = ["MissionItem", "MissionLimits", "MissionItemError", "MissionStore", "MAX_WAYPOINTS",
           "MAV_CMD_NAV_WAYPOINT", "FRAME_GLOBAL", "FRAME_LOCAL_NED", "FRAME_GLOBAL_RELATIVE_ALT",
           "FRAME_GLOBAL_INT", "FRAME_GLOBAL_RELATIVE_ALT_INT", "GLOBAL_FRAMES", "SUPPORTED_FRAMES"]

MAX_WAYPOINTS = 256          # the core's preallocated mission capacity (items 1..N); item 0 (home) comes on top


# MAV_MISSION_RESULT
MAV_MISSION_ACCEPTED = 0
MAV_MISSION_ERROR = 1
MAV_MISSION_UNSUPPORTED_FRAME = 2
MAV_MISSION_UNSUPPORTED = 3
MAV_MISSION_NO_SPACE = 4
MAV_MISSION_INVALID_PARAM1 = 6
MAV_MISSION_INVALID_PARAM2 = 7
MAV_MISSION_INVALID_PARAM3 = 8
MAV_MISSION_INVALID_PARAM4 = 9
MAV_MISSION_INVALID_PARAM5_X = 10
MAV_MISSION_INVALID_PARAM6_Y = 11
MAV_MISSION_INVALID_PARAM7 = 12
MAV_MISSION_INVALID_SEQUENCE = 13

_INT_SCALE_GLOBAL = 1e7      # MISSION_ITEM_INT x/y: degrees * 1e7
_INT_SCALE_LOCAL = 1e4       # MISSION_ITEM_INT x/y in local frames: metres * 1e4 (common.xml MISSION_ITEM_INT.x)
_INT32_MAX = 2 ** 31 - 1


class MissionItemError(ValueError):
    """A mission item (or a whole mission) refused; ``result`` is the MAV_MISSION_RESULT to send."""

    def __init__(self, result: int, text: str):
        super().__init__(text)
        self.result = result


@dataclass(frozen=True, slots=True)
class MissionLimits:
    """Validation limits; the link fills them from the MIS_* parameters."""
    max_depth_m: float = 3000.0      # rated depth (the vehicle's nominal diving depth)
    max_dist_m: float = 5000.0       # farthest horizontal distance from home a waypoint may lie
    max_radius_m: float = 500.0      # largest acceptance radius (param2)
    max_hold_s: float = 3600.0       # longest hold time (param1)


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One stored mission item, built by keyword.

    ``x`` and ``y`` are in natural units (degrees in global frames, metres in MAV_FRAME_LOCAL_NED) as float64,
    so an integer item is served back bit-for-bit; ``north_m``/``east_m``/``depth_m`` are the item in local NED
    about home (for item 0, home itself: 0, 0, 0).
    """
    seq: int
    frame: int
    command: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: float
    y: float
    z: float
    autocontinue: int = 1
    north_m: float = 0.0
    east_m: float = 0.0
    depth_m: float = 0.0

    @property
    def hold_s(self) -> float:
        """param1 hold time, s (NaN = unset = 0)."""
        return self.param1 if self.param1 == self.param1 else 0.0

    @property
    def radius_m(self) -> float:
        """param2 acceptance radius, m (0 or NaN = the core's default, COA = 2 L, eq. 3)."""
        return self.param2 if self.param2 == self.param2 else 0.0


def _check_param(value: float, lo: float, hi: float, result: int, what: str) -> None:
    """NaN means "unset" (MAVSDK fills unused params with NaN); infinities and values outside [lo, hi] refuse."""
    if value != value:
        return
    if not (lo <= value <= hi):
        raise MissionItemError(result, f"{what} {value:g} outside [{lo:g}, {hi:g}]")


class MissionStore:
    """The active mission (item 0 home + waypoints), replaced only as a whole.

    Parameters
    ----------
    home_lat_deg, home_lon_deg : float
        Home, the origin of local NED, at the surface (AMSL 0).
    limits : MissionLimits, optional
        Validation limits (read at every decode, so the link may replace it when MIS_* params change).
    on_change : callable(list[MissionItem]) or None
        Called with the new waypoints (items 1..N) after every successful ``replace`` or ``clear``.
    """

    def __init__(self, home_lat_deg: float, home_lon_deg: float, limits: MissionLimits | None = None,
                 on_change: Callable[[list[MissionItem]], None] | None = None):
        if not (math.isfinite(home_lat_deg) and math.isfinite(home_lon_deg)
                and -90.0 < home_lat_deg < 90.0 and -180.0 <= home_lon_deg <= 180.0):
            raise ValueError(f"home {home_lat_deg}, {home_lon_deg} is not a valid latitude, longitude")
        self.home_lat_deg = float(home_lat_deg)
        self.home_lon_deg = float(home_lon_deg)
        self.limits = limits or MissionLimits()
        self.on_change = on_change
        self.home = MissionItem(seq=0, frame=FRAME_GLOBAL, command=MAV_CMD_NAV_WAYPOINT, param1=0.0, param2=0.0,
                                param3=0.0, param4=0.0, x=self.home_lat_deg, y=self.home_lon_deg, z=0.0)
        self._items: list[MissionItem] = [self.home]
        self.version = 0          # incremented at every replace/clear

    # --- queries ------------------------------------------------------------------------------------------
    @property
    def count(self) -> int:
        """Number of MAVLink items including home (MISSION_COUNT.count of a download)."""
        return len(self._items)

    @property
    def waypoints(self) -> list[MissionItem]:
        """Items 1..N (a copy)."""
        return self._items[1:]

    def item(self, seq: int) -> MissionItem:
        return self._items[seq]

    def item_fields(self, seq: int, is_int: bool) -> dict:
        """Keyword fields (frame..mission_type minus targets) of MISSION_ITEM_INT (``is_int``) or MISSION_ITEM."""
        it = self._items[seq]
        if is_int:
            scale = _INT_SCALE_GLOBAL if it.frame in GLOBAL_FRAMES else _INT_SCALE_LOCAL
            x, y = int(round(it.x * scale)), int(round(it.y * scale))
        else:
            x, y = it.x, it.y
        return {"seq": seq, "frame": it.frame, "command": it.command, "current": 0, "autocontinue": it.autocontinue,
                "param1": it.param1, "param2": it.param2, "param3": it.param3, "param4": it.param4,
                "x": x, "y": y, "z": it.z}

    # --- decoding and validation --------------------------------------------------------------------------
    def decode(self, seq: int, frame: int, command: int, params: Sequence[float], x: float, y: float, z: float,
               is_int: bool, autocontinue: int = 1, label: str | None = None) -> MissionItem:
        """Validate one received item and convert it to local NED.

        Parameters
        ----------
        seq, frame, command : int
            ``seq`` in the store's numbering: item 0 is home, accepted whatever it holds and never used (home is
            the vehicle's); the waypoints are 1..N.
        params : sequence of 4 float
            param1 hold time (s), param2 acceptance radius (m), param3 pass radius (ignored), param4 yaw (ignored).
        x, y : float or int
            Degrees (global frames) or metres (LOCAL_NED), scaled by 1e7 resp. 1e4 when ``is_int``.
        z : float
            Altitude (global frames, m, up) or down (LOCAL_NED, m).

        label : str, optional
            What the error messages call the item (default ``item <seq>``; the link passes the item's number on
            the wire, which a generic autopilot's ground station counts from 0); "" for no name at all (a GUIDED
            target, which is not a mission item).

        Returns
        -------
        MissionItem

        Raises
        ------
        MissionItemError
            With the MAV_MISSION_RESULT that refuses the item.
        """
        p1, p2, p3, p4 = (float(p) for p in params)
        label = f"item {seq}" if label is None else label
        pre = f"{label}: " if label else ""              # the error messages' prefix
        if seq == 0:
            # ArduPilot-style ground stations send home as item 0; the vehicle's home is its own (--home)
            return self.home
        if command != MAV_CMD_NAV_WAYPOINT:
            raise MissionItemError(MAV_MISSION_UNSUPPORTED, f"{pre}command {command} not supported")
        if frame not in SUPPORTED_FRAMES:
            raise MissionItemError(MAV_MISSION_UNSUPPORTED_FRAME, f"{pre}frame {frame} not supported")
        lim = self.limits
        _check_param(p1, 0.0, lim.max_hold_s, MAV_MISSION_INVALID_PARAM1, f"{pre}hold time")
        _check_param(p2, 0.0, lim.max_radius_m, MAV_MISSION_INVALID_PARAM2, f"{pre}acceptance radius")
        if math.isinf(p3):
            raise MissionItemError(MAV_MISSION_INVALID_PARAM3, f"{pre}pass radius is infinite")
        if math.isinf(p4):
            raise MissionItemError(MAV_MISSION_INVALID_PARAM4, f"{pre}yaw is infinite")
        x, y, z = float(x), float(y), float(z)
        if not math.isfinite(x):
            raise MissionItemError(MAV_MISSION_INVALID_PARAM5_X, f"{pre}x is not finite")
        if not math.isfinite(y):
            raise MissionItemError(MAV_MISSION_INVALID_PARAM6_Y, f"{pre}y is not finite")
        if not math.isfinite(z):
            raise MissionItemError(MAV_MISSION_INVALID_PARAM7, f"{pre}z is not finite")
        if frame in GLOBAL_FRAMES:
            lat, lon = (x / _INT_SCALE_GLOBAL, y / _INT_SCALE_GLOBAL) if is_int else (x, y)
            if not -90.0 <= lat <= 90.0:
                raise MissionItemError(MAV_MISSION_INVALID_PARAM5_X, f"{pre}latitude {lat:g} out of range")
            if not -180.0 <= lon <= 180.0:
                raise MissionItemError(MAV_MISSION_INVALID_PARAM6_Y, f"{pre}longitude {lon:g} out of range")
            north, east = geo.ned_from_global(lat, lon, self.home_lat_deg, self.home_lon_deg)
            depth = -z               # AMSL and relative-to-home altitudes agree: home is at the surface, AMSL 0
            xs, ys = lat, lon
        else:
            north, east = (x / _INT_SCALE_LOCAL, y / _INT_SCALE_LOCAL) if is_int else (x, y)
            depth = z
            xs, ys = north, east
        dist = math.hypot(north, east)
        if dist > lim.max_dist_m:
            raise MissionItemError(MAV_MISSION_INVALID_PARAM5_X,
                                   f"{pre}{dist:.0f} m from home, beyond {lim.max_dist_m:.0f} m")
        if depth < 0.0:
            raise MissionItemError(MAV_MISSION_INVALID_PARAM7, f"{pre}{-depth:g} m above the surface")
        if depth > lim.max_depth_m:
            raise MissionItemError(MAV_MISSION_INVALID_PARAM7,
                                   f"{pre}depth {depth:g} m below the rated {lim.max_depth_m:g} m")
        if depth == 0.0:
            depth = 0.0              # -0.0 from "-altitude 0" prints oddly; the surface is +0
        return MissionItem(seq=seq, frame=frame, command=command, param1=p1, param2=p2, param3=p3, param4=p4,
                           x=xs, y=ys, z=z, autocontinue=int(autocontinue), north_m=north, east_m=east,
                           depth_m=depth)

    # --- replacement --------------------------------------------------------------------------------------
    def replace(self, items: Sequence[MissionItem]) -> None:
        """Make ``items`` (item 0 home, then the waypoints, each from ``decode``) the active mission, atomically.

        Raises MissionItemError (and changes nothing) if the sequence numbers are not 0..N or N is above
        MAX_WAYPOINTS. ``on_change`` runs after the swap; if it raises, the old mission is restored and the
        error propagates.
        """
        if len(items) - 1 > MAX_WAYPOINTS:
            raise MissionItemError(MAV_MISSION_NO_SPACE, f"{len(items) - 1} waypoints, at most {MAX_WAYPOINTS}")
        for i, it in enumerate(items):
            if it.seq != i:
                raise MissionItemError(MAV_MISSION_INVALID_SEQUENCE, f"item {i} has seq {it.seq}")
        new = [self.home] + list(items[1:])
        old = self._items
        self._items = new
        try:
            if self.on_change is not None:
                self.on_change(new[1:])
        except Exception:
            self._items = old
            raise
        self.version += 1

    def clear(self) -> None:
        """Remove every waypoint (home stays)."""
        self.replace([self.home])
