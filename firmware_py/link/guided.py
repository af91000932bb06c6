"""GUIDED-mode targets from a ground station or companion computer (what ArduSub takes in GUIDED).

- SET_POSITION_TARGET_LOCAL_NED: frames MAV_FRAME_LOCAL_NED (x north, y east, z down = depth, about home),
  MAV_FRAME_LOCAL_OFFSET_NED (the same, from the vehicle's position) and MAV_FRAME_BODY_OFFSET_NED (x forward,
  y right of the vehicle's heading, z down, from its position).
- SET_POSITION_TARGET_GLOBAL_INT: MAV_FRAME_GLOBAL_INT and GLOBAL_RELATIVE_ALT_INT (lat/lon 1e7, altitude up:
  depth = -alt with home at the surface, as in missions), and their float-frame numbers.
- MISSION_ITEM_INT / MISSION_ITEM with ``current = 2``: ArduPilot's "guided goto" (MAVProxy's ``guided LAT LON
  ALT``, QGroundControl's "Go to location"), any mission frame; answered with MISSION_ACK.
- MAV_CMD_DO_REPOSITION (from ``link/commands.py``): lat/lon/alt, NaN keeps that part of the current target;
  param2 bit 0 (MAV_DO_REPOSITION_FLAGS_CHANGE_MODE) enters GUIDED first (QGroundControl's "Go to location" and
  MAVSDK's ``goto_location`` set it).

A target is the point the vehicle goes to and keeps station about, as in POSHOLD (guidance eq. 7); only
positions are taken: a type_mask that ignores x, y and z (velocity, acceleration or attitude targets) is refused,
an ignored axis keeps the current target's value, and yaw is the guidance's own. Every target is validated like a
mission waypoint (finite, not above the surface, not deeper than MIS_MAX_DEPTH, within MIS_MAX_DIST of home).
Outside GUIDED the position-target messages are ignored (ArduSub does the same). Refusals and ignored targets
are counted and said in a STATUSTEXT at most once a second (a companion may stream targets at tens of Hz). An
accepted target is answered with POSITION_TARGET_LOCAL_NED, the target as the vehicle will fly it.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable

from pymavlink.dialects.v20 import common as mavlink

from auv_common import geo
from firmware_py.mission.store import (FRAME_GLOBAL, FRAME_LOCAL_NED, GLOBAL_FRAMES, MAV_CMD_NAV_WAYPOINT,
                                       MissionItemError)
from firmware_py.flight.modes import Mode

if TYPE_CHECKING:   # pragma: no cover
    from firmware_py.link.context import LinkContext

__all__ = ["GuidedHandler"]

FRAME_LOCAL_OFFSET_NED = 7
FRAME_BODY_OFFSET_NED = 9
_ALL_POS_IGNORED = 7                    # POSITION_TARGET_TYPEMASK_X/Y/Z_IGNORE: bits 1, 2, 4
# POSITION_TARGET_LOCAL_NED's type_mask: velocity, acceleration, yaw and yaw rate ignored
_FEEDBACK_MASK = 8 | 16 | 32 | 64 | 128 | 256 | 1024 | 2048
_TEXT_EVERY_S = 1.0


class GuidedHandler:
    """GUIDED targets, from any link (see the module docstring).

    What it acts on is given once: the core and home; the waypoint validation (the mission protocol's) and the
    mode change (the command handler's) are callables. Per message it gets the context of the link the message
    came in on, and answers there.

    Usage::

        guided = GuidedHandler(core, home_lat_deg, home_lon_deg, decode_point=..., set_mode=..., statustext=...)
        guided.handle_local(ctx, msg, wall_s)      # SET_POSITION_TARGET_LOCAL_NED
        guided.handle_global(ctx, msg, wall_s)     # SET_POSITION_TARGET_GLOBAL_INT
        guided.goto_item(ctx, msg, wall_s)         # MISSION_ITEM(_INT) with current = 2
        guided.reposition(ctx, p, m)               # MAV_CMD_DO_REPOSITION: (MAV_RESULT, after)
    """

    def __init__(self, core, home_lat_deg: float, home_lon_deg: float, *,
                 decode_point: Callable[[int, float, float, float, bool], tuple[float, float, float]],
                 set_mode: Callable[[int, str], int], statustext: Callable[[int, str], None],
                 my_gcs: Callable[[], int] = lambda: 255):
        self.core = core
        self.home_lat_deg = float(home_lat_deg)
        self.home_lon_deg = float(home_lon_deg)
        self._decode = decode_point
        self._set_mode = set_mode
        self._statustext = statustext
        self._my_gcs = my_gcs
        self.not_my_gcs = 0            # targets from a system other than SYSID_MYGCS: ignored
        self.accepted = 0
        self.refused = 0
        self.ignored = 0
        self._text_due = -math.inf

    # --- messages -----------------------------------------------------------------------------------------
    def handle_local(self, ctx: "LinkContext", m, wall_s: float) -> None:
        if not self._takes(ctx, m, wall_s):
            return
        st = self.core.state
        x, y, z = float(m.x), float(m.y), float(m.z)
        frame = m.coordinate_frame
        if frame == FRAME_LOCAL_NED:
            n, e, d = x, y, z
        elif frame == FRAME_LOCAL_OFFSET_NED:
            n, e, d = st.x + x, st.y + y, st.z + z
        elif frame == FRAME_BODY_OFFSET_NED:
            c, s = math.cos(st.psi), math.sin(st.psi)
            n, e, d = st.x + c * x - s * y, st.y + s * x + c * y, st.z + z
        else:
            self._refuse(wall_s, f"frame {frame} not supported (LOCAL_NED, LOCAL_OFFSET_NED, BODY_OFFSET_NED)")
            return
        n0, e0, d0 = self._target()                   # an ignored axis keeps the current target's value
        mask = m.type_mask
        self._apply_item(ctx, FRAME_LOCAL_NED, n0 if mask & 1 else n, e0 if mask & 2 else e, d0 if mask & 4 else d,
                         False, wall_s)

    def handle_global(self, ctx: "LinkContext", m, wall_s: float) -> None:
        if not self._takes(ctx, m, wall_s):
            return
        mask = m.type_mask
        frame = m.coordinate_frame
        if frame not in GLOBAL_FRAMES:
            self._refuse(wall_s, f"frame {frame} not supported (GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT)")
            return
        n0, e0, d0 = self._target()
        lat0, lon0 = geo.global_from_ned(n0, e0, self.home_lat_deg, self.home_lon_deg)
        lat = lat0 if mask & 1 else m.lat_int * 1e-7
        lon = lon0 if mask & 2 else m.lon_int * 1e-7
        alt = -d0 if mask & 4 else float(m.alt)
        self._apply_item(ctx, frame, lat, lon, alt, False, wall_s)

    def goto_item(self, ctx: "LinkContext", m, wall_s: float) -> None:
        """MISSION_ITEM(_INT) with current = 2: go there in GUIDED; MISSION_ACK ACCEPTED, or ERROR with a reason."""
        sysid, compid = m.get_srcSystem(), m.get_srcComponent()
        result = mavlink.MAV_MISSION_ACCEPTED
        if sysid != self._my_gcs():
            result = mavlink.MAV_MISSION_DENIED
            self.not_my_gcs += 1
            self._say(wall_s, f"Guided goto refused: system {sysid} is not SYSID_MYGCS {self._my_gcs()}")
        elif self.core.mode != Mode.GUIDED:
            result = mavlink.MAV_MISSION_ERROR
            self._say(wall_s, "Guided goto refused: not in GUIDED", force=True)
            self.ignored += 1
        elif m.command != MAV_CMD_NAV_WAYPOINT:
            result = mavlink.MAV_MISSION_UNSUPPORTED
            self._say(wall_s, f"Guided goto refused: command {m.command} (only 16 NAV_WAYPOINT)", force=True)
            self.refused += 1
        else:
            try:
                self._set(ctx, *self._decode(m.frame, m.x, m.y, m.z, m.get_type() == "MISSION_ITEM_INT"))
            except MissionItemError as e:
                result = e.result
                self._say(wall_s, f"Guided goto refused: {e}", force=True)
                self.refused += 1
        ctx.guarded_send(ctx.mav.mission_ack_send, sysid, compid, result, mavlink.MAV_MISSION_TYPE_MISSION)

    def reposition(self, ctx: "LinkContext", p, m):
        """MAV_CMD_DO_REPOSITION: (MAV_RESULT, action after the ACK)."""
        core = self.core
        flags = p[1] if p[1] == p[1] else 0.0
        if not (math.isfinite(flags) and flags == math.floor(flags) and 0 <= flags < 256):
            return mavlink.MAV_RESULT_DENIED, None
        change_mode = bool(int(flags) & 1)               # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        if core.mode != Mode.GUIDED and not change_mode:
            ctx.statustext(mavlink.MAV_SEVERITY_WARNING, "Reposition refused: not in GUIDED")
            return mavlink.MAV_RESULT_DENIED, None
        is_int = m.get_type() == "COMMAND_INT"
        frame = m.frame if is_int else FRAME_GLOBAL
        if frame not in GLOBAL_FRAMES:
            ctx.statustext(mavlink.MAV_SEVERITY_WARNING, f"Reposition refused: frame {frame} not supported")
            return mavlink.MAV_RESULT_DENIED, None
        n0, e0, d0 = self._target()
        lat0, lon0 = geo.global_from_ned(n0, e0, self.home_lat_deg, self.home_lon_deg)
        scale = 1e-7 if is_int else 1.0
        lat, lon, alt = p[4] * scale, p[5] * scale, p[6]
        if is_int and (p[4] == 0 and p[5] == 0):          # COMMAND_INT cannot carry NaN: 0, 0 means "unchanged"
            lat, lon = lat0, lon0
        if lat != lat or lon != lon:
            lat, lon = lat0, lon0
        if alt != alt:
            alt = -d0
        try:
            n, e, d = self._decode(frame, lat, lon, alt, False)
        except MissionItemError as err:
            self.refused += 1
            ctx.statustext(mavlink.MAV_SEVERITY_WARNING, f"Reposition refused: {err}")
            return mavlink.MAV_RESULT_DENIED, None
        if core.mode != Mode.GUIDED:
            result = self._set_mode(Mode.GUIDED, "GUIDED")
            if result != mavlink.MAV_RESULT_ACCEPTED:
                return result, None
        self._set(ctx, n, e, d)
        return mavlink.MAV_RESULT_ACCEPTED, None

    # --- internals ----------------------------------------------------------------------------------------
    def _takes(self, ctx: "LinkContext", m, wall_s: float) -> bool:
        """A SET_POSITION_TARGET_* for us, in GUIDED, with a position in it (else counted, said, dropped)."""
        if not ctx.for_us(m.target_system, m.target_component):
            ctx.stats.rx_unexpected += 1
            return False
        if m.get_srcSystem() != self._my_gcs():
            self.not_my_gcs += 1                       # only the own ground station steers (SYSID_MYGCS)
            return False
        if self.core.mode != Mode.GUIDED:
            self.ignored += 1
            self._say(wall_s, "Position target ignored: not in GUIDED")
            return False
        if m.type_mask & _ALL_POS_IGNORED == _ALL_POS_IGNORED:
            self._refuse(wall_s, "only position targets are supported")
            return False
        return True

    def _target(self) -> tuple[float, float, float]:
        """The current guided target (north, east, depth), or the vehicle's position before there is one."""
        core = self.core
        if core.guided_target is not None:
            return core.guided_target
        st = core.state
        return st.x, st.y, st.z

    def _apply_item(self, ctx, frame: int, x: float, y: float, z: float, is_int: bool, wall_s: float) -> None:
        try:
            self._set(ctx, *self._decode(frame, x, y, z, is_int))
        except MissionItemError as err:
            self._refuse(wall_s, err)

    def _set(self, ctx: "LinkContext", n: float, e: float, d: float) -> None:
        """The core's GUIDED target (applied at once in GUIDED), then POSITION_TARGET_LOCAL_NED as feedback."""
        self.core.set_guided_target(n, e, d)       # finite: decode_point has checked it
        self.accepted += 1
        ctx.guarded_send(_send_feedback, ctx, self.core.guided_target)

    def _refuse(self, wall_s: float, why: str) -> None:
        self.refused += 1
        self._say(wall_s, f"Position target refused: {why}")

    def _say(self, wall_s: float, text: str, force: bool = False) -> None:
        if force or wall_s >= self._text_due:
            self._text_due = wall_s + _TEXT_EVERY_S
            self._statustext(mavlink.MAV_SEVERITY_WARNING, text)


def _send_feedback(ctx: "LinkContext", target: tuple[float, float, float]) -> None:
    n, e, d = target
    ctx.mav.position_target_local_ned_send(int(ctx.now_us // 1000) & 0xFFFFFFFF, FRAME_LOCAL_NED,
                                           _FEEDBACK_MASK, n, e, d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
