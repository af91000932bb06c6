"""MAVLink commands (COMMAND_LONG, COMMAND_INT) and the legacy SET_MODE message, vehicle side.

- every COMMAND_LONG / COMMAND_INT addressed to this vehicle is answered by one COMMAND_ACK; an unknown command
  at once with MAV_RESULT_UNSUPPORTED; a NaN parameter means "unset" (MAVSDK sends NaN for unused params)
- supported: COMPONENT_ARM_DISARM, DO_SET_MODE, MISSION_START, DO_SET_MISSION_CURRENT, SET_MESSAGE_INTERVAL,
  GET_MESSAGE_INTERVAL, REQUEST_MESSAGE, GET_HOME_POSITION, REQUEST_AUTOPILOT_CAPABILITIES, PREFLIGHT_STORAGE,
  PREFLIGHT_REBOOT_SHUTDOWN (when the process gave the link ``on_reboot``), DO_REPOSITION (``link/guided.py``)
- flight modes in ArduSub numbering (the HEARTBEAT custom_mode), and the PX4 main/sub-mode encoding that MAVSDK
  sends to an autopilot it does not take for ArduPilot (``decode_mode``)

Mode decoding (documented in docs/mavlink.md):

1. A non-zero sub-mode (DO_SET_MODE param3, or bits 24-31 of a SET_MODE custom_mode) means PX4:
   AUTO(4).MISSION(4) -> AUTO, AUTO(4).LOITER(3) -> POSHOLD.
2. Otherwise an ArduSub mode number we implement is taken as such: STABILIZE 0, ALT_HOLD 2, AUTO 3, GUIDED 4,
   SURFACE 9, POSHOLD 16, MANUAL 19.
3. Otherwise a PX4 main mode: MANUAL 1 -> MANUAL, ALTCTL 2 -> ALT_HOLD, POSCTL 3 -> POSHOLD,
   STABILIZED 7 -> STABILIZE.
The one value both encodings use differently is 3 with no sub-mode (ArduSub AUTO, PX4 POSCTL): it follows the
autopilot the HEARTBEAT announces (GCS_ARDUPILOT = 1: ArduSub AUTO; 0, a generic autopilot: PX4 POSCTL).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable

from pymavlink.dialects.v20 import common as mavlink

from firmware_py.flight.modes import Mode
from firmware_py.config.params import ParamError

if TYPE_CHECKING:   # pragma: no cover
    from firmware_py.link.context import LinkContext

__all__ = ["CommandHandler", "decode_mode", "MODE_NAMES", "MODE_STABILIZE", "MODE_ALT_HOLD", "MODE_AUTO",
           "MODE_GUIDED", "MODE_SURFACE", "MODE_POSHOLD", "MODE_MANUAL"]

# ArduSub custom-mode numbers (firmware_py.flight.modes)
MODE_STABILIZE = Mode.STABILIZE
MODE_ALT_HOLD = Mode.ALT_HOLD
MODE_AUTO = Mode.AUTO
MODE_GUIDED = Mode.GUIDED
MODE_SURFACE = Mode.SURFACE
MODE_POSHOLD = Mode.POSHOLD
MODE_MANUAL = Mode.MANUAL
MODE_NAMES = Mode.NAMES

# PX4 main modes and AUTO sub-modes (px4_custom_mode.h)
PX4_MANUAL, PX4_ALTCTL, PX4_POSCTL, PX4_AUTO, PX4_STABILIZED = 1, 2, 3, 4, 7
PX4_AUTO_LOITER, PX4_AUTO_MISSION = 3, 4
_PX4_MAIN = {PX4_MANUAL: MODE_MANUAL, PX4_ALTCTL: MODE_ALT_HOLD, PX4_POSCTL: MODE_POSHOLD,
             PX4_STABILIZED: MODE_STABILIZE}
_PX4_AUTO_SUB = {PX4_AUTO_MISSION: MODE_AUTO, PX4_AUTO_LOITER: MODE_POSHOLD}

_NOT_REFUSED = (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS)

ARM_FORCE_MAGIC = 21196     # COMPONENT_ARM_DISARM param2: arm/disarm whatever the checks say

# PREFLIGHT_STORAGE_PARAMETER_ACTION (common.xml; 2 is PARAM_RESET_CONFIG_DEFAULT, once PARAM_RESET_FACTORY_DEFAULT)
PARAM_READ_PERSISTENT, PARAM_WRITE_PERSISTENT, PARAM_RESET_DEFAULT, PARAM_RESET_SENSOR, PARAM_RESET_ALL = 0, 1, 2, 3, 4


def _set(x: float) -> bool:
    """A command parameter that was given (NaN = unset)."""
    return x == x


def _int(x: float, lo: int, hi: int) -> int | None:
    """An integer-valued parameter within [lo, hi], else None (NaN, infinities, fractions, out of range)."""
    if not (x == x and lo <= x <= hi) or x != math.floor(x):
        return None
    return int(x)


def decode_mode(custom_mode: float, sub_mode: float, ardupilot: bool) -> int | None:
    """The ArduSub-numbered mode meant by a DO_SET_MODE/SET_MODE, or None (see the module docstring)."""
    main = _int(custom_mode, 0, 0xFFFFFFFF)
    if main is None:
        return None
    sub = _int(sub_mode, 0, 0xFFFFFFFF) if _set(sub_mode) else 0
    if sub is None:
        return None
    if sub != 0:
        return _PX4_AUTO_SUB.get(sub) if main == PX4_AUTO else _PX4_MAIN.get(main)
    if main == MODE_AUTO:
        return MODE_AUTO if ardupilot else MODE_POSHOLD
    if main in MODE_NAMES:
        return main
    return _PX4_MAIN.get(main)


class CommandHandler:
    """COMMAND_LONG / COMMAND_INT dispatch and SET_MODE, for every link (the ACK goes back on the link that asked).

    What it acts on is given once: the core, the health record and the parameter store; what it asks of the
    mission protocol, the guided handler and the parameter protocol are callables. Per message it gets the
    context of the link the message came in on (``context.py``).

    Usage::

        cmds = CommandHandler(core, health, param_store, statustext=..., ardupilot=..., ...)
        cmds.handle_command(ctx, msg, wall_s)     # COMMAND_LONG or COMMAND_INT
        cmds.handle_set_mode(ctx, msg, wall_s)    # SET_MODE
    """

    def __init__(self, core, health, param_store, *, statustext: Callable[[int, str], None],
                 ardupilot: Callable[[], bool], waypoint_count: Callable[[], int], wire_count: Callable[[], int],
                 set_current: Callable[[int], bool], poll_events: Callable[[], None],
                 send_current: Callable[["LinkContext", int], None],
                 reposition: Callable[["LinkContext", tuple, object], tuple],
                 announce_params: Callable[[], None]):
        self.core = core
        self.health = health
        self.param_store = param_store
        self._say = statustext
        self._ardupilot = ardupilot
        self._waypoint_count = waypoint_count
        self._wire_count = wire_count
        self._set_current = set_current
        self._poll_events = poll_events
        self._send_current = send_current
        self._reposition = reposition
        self._announce_params = announce_params
        self.on_reboot = None          # callable(reboot: bool): MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN (the process sets it)
        self.nav = None                # firmware_py.nav.navigator.Navigator: the filter's pre-arm check (the process sets it)
        self.handlers = {
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            mavlink.MAV_CMD_DO_SET_MODE: self._do_set_mode,
            mavlink.MAV_CMD_MISSION_START: self._mission_start,
            mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_mission_current,
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
            mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_message_interval,
            mavlink.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            mavlink.MAV_CMD_GET_HOME_POSITION: self._get_home_position,
            mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._request_capabilities,
            mavlink.MAV_CMD_PREFLIGHT_STORAGE: self._preflight_storage,
            mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: self._reboot_shutdown,
            mavlink.MAV_CMD_DO_REPOSITION: reposition,
        }
        self.acks = 0

    def handle_command(self, ctx: "LinkContext", m, wall_s: float) -> None:
        """COMMAND_LONG or COMMAND_INT: run the handler, answer with COMMAND_ACK on the link that asked."""
        if not ctx.for_us(m.target_system, m.target_component):
            return
        if m.get_type() == "COMMAND_INT":
            p = (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z)
        else:
            p = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        fn = self.handlers.get(m.command)
        mark = ctx.texts_queued()
        if fn is None:
            result, after = mavlink.MAV_RESULT_UNSUPPORTED, None
        else:
            result, after = fn(ctx, p, m)
        self.acks += 1
        # a refusal's reason goes out before its ACK, which names it by its STATUSTEXT id in result_param2
        reason = 0 if result in _NOT_REFUSED else ctx.send_reason(mark)
        ctx.mav.command_ack_send(m.command, result, 0, reason, m.get_srcSystem(), m.get_srcComponent())
        if after is not None:                 # the requested message follows its ACK
            after()

    # --- commands: each returns (MAV_RESULT, an action to run after the ACK or None) -----------------------
    def _arm_disarm(self, ctx, p, m):
        core = self.core
        if not _set(p[0]) or p[0] not in (0.0, 1.0):
            return mavlink.MAV_RESULT_DENIED, None
        arm = p[0] == 1.0
        force = _set(p[1]) and p[1] == ARM_FORCE_MAGIC
        if arm and not force and not (self.health.plant_ok and not core.fault):
            ctx.statustext(mavlink.MAV_SEVERITY_WARNING, "Arming refused: no vehicle state (plant silent)")
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, None
        nav = self.nav
        why = nav.arming_check() if arm and not force and nav is not None else ""
        if why:                               # a pre-arm check, as ArduSub's: the filter must be aligned
            ctx.statustext(mavlink.MAV_SEVERITY_WARNING, f"Arming refused: {why}")
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, None
        was = core.armed
        core.arm(arm)
        if core.armed != arm:
            return mavlink.MAV_RESULT_FAILED, None
        if was != arm:
            ctx.statustext(mavlink.MAV_SEVERITY_INFO, "Armed" if arm else "Disarmed")
        return mavlink.MAV_RESULT_ACCEPTED, None

    def set_mode(self, mode: int | None, what: str) -> int:
        """Enter ``mode`` (an ArduSub number, None: not decodable); the MAV_RESULT, said in a STATUSTEXT."""
        core, say = self.core, self._say
        if mode is None:
            say(mavlink.MAV_SEVERITY_WARNING, f"Mode {what} not supported")
            return mavlink.MAV_RESULT_DENIED
        was = core.mode
        if mode == MODE_GUIDED and was != MODE_GUIDED:
            core.clear_guided_target()      # as ArduSub: GUIDED starts by holding where it is entered
        if not core.set_mode(mode):
            say(mavlink.MAV_SEVERITY_WARNING, f"Mode {MODE_NAMES.get(mode, mode)} refused")
            return mavlink.MAV_RESULT_DENIED
        if was != mode:
            say(mavlink.MAV_SEVERITY_INFO, f"Mode {MODE_NAMES.get(mode, mode)}")
        self._poll_events()
        return mavlink.MAV_RESULT_ACCEPTED

    def _do_set_mode(self, ctx, p, m):
        base = p[0]
        base = _int(base, 0, 255)
        if base is None or not base & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_DENIED, None    # only custom modes (ArduSub numbers or PX4 main/sub)
        mode = decode_mode(p[1], p[2], self._ardupilot())
        return self.set_mode(mode, f"{p[1]:g}/{p[2]:g}"), None

    def handle_set_mode(self, ctx: "LinkContext", m, wall_s: float) -> None:
        """Legacy SET_MODE message; answered like ArduPilot does, with a COMMAND_ACK for command id 11."""
        if m.target_system not in (0, ctx.sysid):
            return
        cm = m.custom_mode
        if cm > 0xFFFF:                          # PX4 packs main mode in bits 16-23 and sub-mode in 24-31
            main, sub = (cm >> 16) & 0xFF, (cm >> 24) & 0xFF
        else:
            main, sub = cm, 0
        mark = ctx.texts_queued()
        if not m.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result = mavlink.MAV_RESULT_DENIED
        else:
            result = self.set_mode(decode_mode(float(main), float(sub), self._ardupilot()), f"{main}/{sub}")
        reason = 0 if result in _NOT_REFUSED else ctx.send_reason(mark)
        ctx.mav.command_ack_send(mavlink.MAVLINK_MSG_ID_SET_MODE, result, 0, reason, m.get_srcSystem(),
                                 m.get_srcComponent())

    def _mission_start(self, ctx, p, m):
        if self._waypoint_count() == 0:
            ctx.statustext(mavlink.MAV_SEVERITY_WARNING, "Mission start refused: no mission")
            return mavlink.MAV_RESULT_DENIED, None
        # param1: the first item on the wire's numbering (ArduPilot: 1..N, 0 meaning 1; generic: 0..N-1)
        first = _int(p[0], 0, self._wire_count() - 1) if _set(p[0]) else 0
        if first is None:
            return mavlink.MAV_RESULT_DENIED, None
        result = self.set_mode(MODE_AUTO, "AUTO")
        if result == mavlink.MAV_RESULT_ACCEPTED:
            self._set_current(first)
            self._poll_events()
        return result, None

    def _set_mission_current(self, ctx, p, m):
        if not _set(p[0]) or p[0] == -1:
            return mavlink.MAV_RESULT_ACCEPTED, None          # -1 / unset: no change of item
        seq = _int(p[0], 0, 65535)
        if seq is None or not self._set_current(seq):
            return mavlink.MAV_RESULT_DENIED, None
        send_current = self._send_current
        return mavlink.MAV_RESULT_ACCEPTED, lambda: ctx.guarded_send(send_current, ctx, ctx.now_us)

    def _set_message_interval(self, ctx, p, m):
        msg_id = _int(p[0], 0, 0xFFFFFF)
        if msg_id is None or not _set(p[1]):
            return mavlink.MAV_RESULT_DENIED, None
        ok = ctx.streams.set_interval(msg_id, p[1], ctx.now_us)       # this link's rate only
        return (mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_DENIED), None

    def _get_message_interval(self, ctx, p, m):
        msg_id = _int(p[0], 0, 0xFFFFFF)
        if msg_id is None:
            return mavlink.MAV_RESULT_DENIED, None
        return mavlink.MAV_RESULT_ACCEPTED, lambda: ctx.guarded_send(
            ctx.mav.message_interval_send, msg_id, ctx.streams.interval_of(msg_id))

    def _request_message(self, ctx, p, m):
        msg_id = _int(p[0], 0, 0xFFFFFF)
        if msg_id is None:
            return mavlink.MAV_RESULT_DENIED, None
        streams = ctx.streams
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return mavlink.MAV_RESULT_ACCEPTED, lambda: ctx.guarded_send(streams.send_autopilot_version, 0)
        other = _int(p[1], 0, 0xFFFFFF)
        if msg_id == mavlink.MAVLINK_MSG_ID_MESSAGE_INTERVAL and other is not None:
            return mavlink.MAV_RESULT_ACCEPTED, lambda: ctx.guarded_send(
                ctx.mav.message_interval_send, other, streams.interval_of(other))
        if msg_id in streams.streams:
            return mavlink.MAV_RESULT_ACCEPTED, lambda: streams.send_now(msg_id, ctx.now_us)
        return mavlink.MAV_RESULT_DENIED, None

    def _get_home_position(self, ctx, p, m):
        return mavlink.MAV_RESULT_ACCEPTED, lambda: ctx.streams.send_now(
            mavlink.MAVLINK_MSG_ID_HOME_POSITION, ctx.now_us)

    def _request_capabilities(self, ctx, p, m):
        if _set(p[0]) and p[0] == 0:
            return mavlink.MAV_RESULT_ACCEPTED, None            # param1 0: "do not send"
        return mavlink.MAV_RESULT_ACCEPTED, lambda: ctx.guarded_send(ctx.streams.send_autopilot_version, 0)

    def _preflight_storage(self, ctx, p, m):
        """MAV_CMD_PREFLIGHT_STORAGE, param1 (PREFLIGHT_STORAGE_PARAMETER_ACTION): 0 read the store, 1 write it,
        2 and 4 reset every parameter to its start-up value, 3 (sensor calibration) nothing to reset; unset or -1
        no parameter action. param2 (missions) is ignored: ``--mission-store`` writes every accepted mission.
        Pre-flight only, as the command's definition says: refused while armed."""
        say = ctx.statustext
        if not _set(p[0]) or p[0] == -1:
            return mavlink.MAV_RESULT_ACCEPTED, None
        action = _int(p[0], 0, 4)
        if action is None:
            return mavlink.MAV_RESULT_DENIED, None
        if self.core.armed:
            say(mavlink.MAV_SEVERITY_WARNING, "Parameter storage refused: disarm first")
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, None
        store = self.param_store
        if action == PARAM_RESET_SENSOR:
            say(mavlink.MAV_SEVERITY_INFO, "No sensor calibration parameters to reset")
            return mavlink.MAV_RESULT_ACCEPTED, None
        if action in (PARAM_READ_PERSISTENT, PARAM_WRITE_PERSISTENT) and store.path is None:
            say(mavlink.MAV_SEVERITY_WARNING, "No parameter store (start with --param-store FILE)")
            return mavlink.MAV_RESULT_DENIED, None
        try:
            if action == PARAM_WRITE_PERSISTENT:
                store.save()
                say(mavlink.MAV_SEVERITY_INFO, f"Parameters stored ({len(store.stored)} changed)")
                return mavlink.MAV_RESULT_ACCEPTED, None
            if action == PARAM_READ_PERSISTENT:
                changed = store.reload()
                text = f"Parameters read from store ({len(changed)} changed)"
            else:
                changed = store.reset()
                text = f"Parameters reset to defaults ({len(changed)} changed)"
        except (ParamError, OSError) as e:
            say(mavlink.MAV_SEVERITY_ERROR, f"Parameter storage failed: {_reason(e)}")
            return mavlink.MAV_RESULT_FAILED, None
        if store.last_error:
            say(mavlink.MAV_SEVERITY_ERROR, store.last_error)
        say(mavlink.MAV_SEVERITY_INFO, text)
        # values changed on the vehicle's side: announce them all on every link, as a PARAM_REQUEST_LIST would
        return mavlink.MAV_RESULT_ACCEPTED, (self._announce_params if changed else None)

    def _reboot_shutdown(self, ctx, p, m):
        """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, param1 (the autopilot): 0 nothing, 1 reboot, 2 shut down; 3 (to the
        bootloader) and the other components' params are not ours. Refused while armed. The ACK goes out first;
        the process then stops as on SIGTERM (thrust zero, parameters stored) and, for a reboot, starts again."""
        if not _set(p[0]) or p[0] == 0:
            return mavlink.MAV_RESULT_ACCEPTED, None
        action = _int(p[0], 1, 3)
        if action is None:
            return mavlink.MAV_RESULT_DENIED, None
        on_reboot = self.on_reboot
        if action == 3 or on_reboot is None:             # no bootloader; an in-process link cannot restart
            return mavlink.MAV_RESULT_UNSUPPORTED, None
        if self.core.armed:
            ctx.statustext(mavlink.MAV_SEVERITY_WARNING, "Reboot refused: disarm first")
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, None
        reboot = action == 1
        ctx.statustext(mavlink.MAV_SEVERITY_NOTICE, "Rebooting" if reboot else "Shutting down")
        return mavlink.MAV_RESULT_ACCEPTED, lambda: on_reboot(reboot)


def _reason(e: Exception) -> str:
    if isinstance(e, OSError):
        return f"{e.filename or ''}: {e.strerror or e}".lstrip(": ")
    return str(e)
