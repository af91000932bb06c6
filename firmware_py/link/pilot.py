"""The pilot's joystick: MANUAL_CONTROL into ``core.pilot`` (what QGroundControl sends ArduSub at 25 Hz or so).

- ``x`` forward and ``r`` yaw in [-1000, 1000], ``z`` throttle in [0, 1000] with 500 neutral (ArduSub's
  convention: above 500 is up); ``y`` (sway) is not actuated on this vehicle (no lateral thruster) and
  ignored; an axis sent as INT16_MAX is "not used" (MAVLink) and reads neutral. Values outside the ranges are
  clamped; the buttons are ignored.
- MANUAL: the sticks are the wrench, at full authority at full stick (``core._manual``). STABILIZE and ALT_HOLD
  (shaped by guidance): surge is a speed demand up to WP_KU, yaw turns the held heading at up to PILOT_YAW_RATE,
  heave (ALT_HOLD) moves the held depth at up to PILOT_CLIMB, each on its leash to the vehicle and reset to the
  vehicle's stopping point at release (docs/guidance.md). The other modes ignore the sticks.
- Pilot loss: no MANUAL_CONTROL for PILOT_TIMEOUT (wall) seconds sets the sticks to neutral (ArduSub's
  FS_PILOT_INPUT, "neutral"), said once in a STATUSTEXT; the next MANUAL_CONTROL takes over again.
- Only the ground station the vehicle follows is a pilot: MANUAL_CONTROL must name this vehicle as target and
  come from system SYSID_MYGCS (ArduSub's parameter, default 255); from any other system it is ignored and
  counted (``ignored_other``).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable

from pymavlink.dialects.v20 import common as mavlink

from firmware_py.config.params import ParamDef

if TYPE_CHECKING:   # pragma: no cover
    from firmware_py.link.context import LinkContext

__all__ = ["PilotHandler", "PILOT_PARAMS"]

_UNUSED = 32767                          # INT16_MAX: the axis is not used

PILOT_PARAMS: tuple[ParamDef, ...] = (
    ParamDef("PILOT_TIMEOUT", 3.0, "s", 0.1, 60.0,
             "MANUAL_CONTROL silence (wall time) after which the sticks read neutral"),
    ParamDef("PILOT_YAW_RATE", 30.0, "deg/s", 1.0, 180.0,
             "Heading change at full yaw stick in STABILIZE and ALT_HOLD"),
    ParamDef("PILOT_CLIMB", 0.5, "m/s", 0.05, 5.0, "Depth change at full heave stick in ALT_HOLD"),
)


def _axis(v: int, lo: float, hi: float, centre: float, half: float) -> float:
    if v == _UNUSED:
        return 0.0
    v = lo if v < lo else hi if v > hi else float(v)
    return (v - centre) / half


class PilotHandler:
    """MANUAL_CONTROL, from any link; the pilot-input timeout for the vehicle.

    Usage::

        pilot = PilotHandler(core, params, sysid, statustext=...)
        pilot.handle(ctx, msg, wall_s)     # MANUAL_CONTROL
        pilot.update(wall_s)               # every link update: the pilot-loss timeout
    """

    def __init__(self, core, params, sysid: int, *, statustext: Callable[[int, str], None],
                 my_gcs: Callable[[], int]):
        self.core = core
        self.params = params
        self.sysid = sysid
        self._say = statustext
        self._my_gcs = my_gcs
        self.received = 0
        self.ignored_other = 0            # MANUAL_CONTROL from a system other than SYSID_MYGCS
        self.timeouts = 0
        self._last_s = -math.inf
        self._live = False
        self._timeout_s = params.get("PILOT_TIMEOUT")
        self._rates(params.get("PILOT_YAW_RATE"), params.get("PILOT_CLIMB"))
        params.on_change(self._on_param)

    def _rates(self, yaw_deg_s: float, climb_m_s: float) -> None:
        pi = self.core.pilot
        pi.yaw_rate_rad_s = math.radians(yaw_deg_s)
        pi.climb_m_s = climb_m_s

    def _on_param(self, name: str, value: float) -> None:
        if name == "PILOT_TIMEOUT":
            self._timeout_s = value
        elif name in ("PILOT_YAW_RATE", "PILOT_CLIMB"):
            p = self.params
            self._rates(p.get("PILOT_YAW_RATE"), p.get("PILOT_CLIMB"))

    def handle(self, ctx: "LinkContext", m, wall_s: float) -> None:
        if m.target not in (0, self.sysid):
            ctx.stats.rx_unexpected += 1
            return
        if m.get_srcSystem() != self._my_gcs():
            self.ignored_other += 1
            return
        pi = self.core.pilot
        pi.surge = _axis(m.x, -1000.0, 1000.0, 0.0, 1000.0)
        pi.yaw = _axis(m.r, -1000.0, 1000.0, 0.0, 1000.0)
        pi.heave = _axis(m.z, 0.0, 1000.0, 500.0, 500.0)
        self.received += 1
        self._last_s = wall_s
        if not self._live:
            self._live = True
            if self.received > 1:
                self._say(mavlink.MAV_SEVERITY_INFO, "Pilot input back")

    def update(self, wall_s: float) -> None:
        if self._live and wall_s - self._last_s > self._timeout_s:
            self._live = False
            self.timeouts += 1
            pi = self.core.pilot
            pi.surge = pi.heave = pi.yaw = 0.0
            self._say(mavlink.MAV_SEVERITY_WARNING, f"Pilot input lost for {self._timeout_s:g} s: sticks neutral")
