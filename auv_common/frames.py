"""MAVLink numbers the mission protocol's two ends share (common.xml), spelled out so neither end imports
pymavlink for them: the waypoint command and the coordinate frames this vehicle takes.

- global frames carry depth as negative altitude, home at the surface (ArduSub); MAV_FRAME_LOCAL_NED carries
  north, east, down in metres about home.
"""
from __future__ import annotations

__all__ = ["MAV_CMD_NAV_WAYPOINT", "FRAME_GLOBAL", "FRAME_LOCAL_NED", "FRAME_GLOBAL_RELATIVE_ALT",
           "FRAME_GLOBAL_INT", "FRAME_GLOBAL_RELATIVE_ALT_INT", "GLOBAL_FRAMES", "SUPPORTED_FRAMES"]

MAV_CMD_NAV_WAYPOINT = 16
FRAME_GLOBAL = 0
FRAME_LOCAL_NED = 1
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
GLOBAL_FRAMES = frozenset((FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT))
SUPPORTED_FRAMES = GLOBAL_FRAMES | {FRAME_LOCAL_NED}
