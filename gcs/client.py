"""A scriptable MAVLink ground-station client (pymavlink): the vehicle side is any MAVLink 2 autopilot.

- ``VehicleClient(url)``: opens any pymavlink connection string (``udpin:127.0.0.1:14550`` by default, ``udpout:``,
  ``tcp:``, a serial device ``/dev/ttyUSB0,57600``), sends a GCS HEARTBEAT at 1 Hz between waits (the vehicle has a
  ground-station-loss failsafe), feeds every frame, received and sent, to a recorder (the .tlog).
- ``wait_heartbeat``: locks onto the first vehicle (not a GCS) and its system/component ids.
- Mission micro-protocol: ``upload_mission`` (MISSION_COUNT, answer each MISSION_REQUEST_INT/MISSION_REQUEST,
  MISSION_ACK), ``download_mission`` (MISSION_REQUEST_LIST, MISSION_REQUEST_INT per item with retries),
  ``clear_mission``; seq 0 is home on the wire when the vehicle announces ArduPilot (``home_on_wire``), the
  first waypoint otherwise (the mission protocol's own numbering, PX4's).
- Commands (COMMAND_LONG, retried with ``confirmation`` until COMMAND_ACK): ``arm``, ``set_mode`` (ArduSub mode
  names), ``start_mission``, ``get_home``; parameters: ``param_list``, ``param_get``, ``param_set``.
- MAVLink 2 signing (``signing_key``): everything sent is signed, its timestamp following the clock at every
  message (also across retries, so a session idle for minutes still gets through); what the vehicle sends is
  checked by the vehicle's own verifier (``auv_common.signing``), and unsigned or wrongly signed frames are
  dropped; when the vehicle goes silent that way, the error says the likely reason (wrong key, vehicle not
  signing). SETUP_SIGNING is never written to the .tlog.
- ``arm`` waits for the vehicle to report itself ready (SYS_STATUS pre-arm check) and retries a temporarily
  rejected arm, within ``wait_s``; a refusal's reason is the STATUSTEXT the vehicle sent for it (named by the
  COMMAND_ACK's ``result_param2``, else a warning received between request and answer), never an unrelated
  one (``refusal_reason``).
- A listening UDP URL whose port another program holds is a ``ConnectError``; the port we hold is ours alone.
- Every failure raises ``LinkError`` with a one-line reason (no vehicle, refused, timed out).

Usage::

    with VehicleClient("udpin:127.0.0.1:14550", recorder=rec) as c:
        c.wait_heartbeat(timeout_s=10)
        home = c.get_home()
        c.upload_mission(mission.to_global(home), home)
        c.arm(True); c.set_mode("AUTO"); c.start_mission()
"""
from __future__ import annotations

import collections
import math
import socket
import time

from pymavlink import mavutil

from auv_common.urls import LinkOpenError, check_port_free, check_url, exclusive
from gcs.missions.model import (FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT,
                                FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_LOCAL_NED, GLOBAL_FRAMES, Home, Mission,
                                MissionItem)
from auv_common.signing import REASONS, SIGNED, Signing, wall_timestamp
from gcs.tlog import vehicle_time_ms

__all__ = ["VehicleClient", "LinkError", "ConnectError", "MODES", "mode_number", "mode_name", "to_wire", "from_wire",
           "DEFAULT_URL"]

mavlink = mavutil.mavlink
DEFAULT_URL = "udpin:127.0.0.1:14550"

# ArduSub custom mode numbers (ArduSub/mode.h), the names QGroundControl and MAVProxy show.
MODES = {"STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "SURFACE": 9, "POSHOLD": 16, "MANUAL": 19}
_MODE_NAMES = {v: k for k, v in MODES.items()}

_INT_FRAME = {FRAME_GLOBAL: FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT: FRAME_GLOBAL_RELATIVE_ALT_INT}
_FLOAT_FRAME = {v: k for k, v in _INT_FRAME.items()}
_LOCAL_SCALE = 1e4     # MISSION_ITEM_INT x/y in MAV_FRAME_LOCAL_NED: metres * 1e4 (common.xml)
_GLOBAL_SCALE = 1e7    # degrees * 1e7
_PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK


class LinkError(RuntimeError):
    """A one-line reason why a ground-station operation failed."""


class ConnectError(LinkError):
    """The connection string cannot be opened (bad syntax, unknown device, port in use)."""


def mode_number(name: str) -> int:
    """ArduSub custom mode number of ``name`` (case-insensitive); LinkError lists the valid names."""
    key = name.strip().upper()
    if key not in MODES:
        raise LinkError(f"unknown mode {name!r} (valid: {', '.join(MODES)})")
    return MODES[key]


def mode_name(number: int) -> str:
    return _MODE_NAMES.get(number, f"MODE({number})")


def _enum_name(enum: str, value: int) -> str:
    e = mavlink.enums.get(enum, {}).get(value)
    return e.name if e is not None else str(value)


def to_wire(item: MissionItem) -> dict:
    """MISSION_ITEM_INT fields of a mission item (global: 1e7 deg, alt = -depth; local NED: 1e4 m, z = depth)."""
    if item.frame in GLOBAL_FRAMES:
        frame = _INT_FRAME.get(item.frame, item.frame)
        x, y = int(round(item.x * _GLOBAL_SCALE)), int(round(item.y * _GLOBAL_SCALE))
    elif item.frame == FRAME_LOCAL_NED:
        frame = FRAME_LOCAL_NED
        x, y = int(round(item.x * _LOCAL_SCALE)), int(round(item.y * _LOCAL_SCALE))
    else:
        raise LinkError(f"frame {item.frame} cannot be sent")
    return dict(frame=frame, command=item.command, param1=float(item.hold_s), param2=float(item.radius_m),
                param3=0.0, param4=0.0, x=x, y=y, z=float(item.z))


def from_wire(msg) -> MissionItem:
    """A MISSION_ITEM_INT (or legacy MISSION_ITEM) back into a MissionItem (frames stored in their float form)."""
    is_int = msg.get_type() == "MISSION_ITEM_INT"
    frame = _FLOAT_FRAME.get(msg.frame, msg.frame)
    if frame in GLOBAL_FRAMES:
        x, y = (msg.x / _GLOBAL_SCALE, msg.y / _GLOBAL_SCALE) if is_int else (msg.x, msg.y)
    else:
        x, y = (msg.x / _LOCAL_SCALE, msg.y / _LOCAL_SCALE) if is_int else (msg.x, msg.y)
    return MissionItem(frame=frame, x=x, y=y, z=float(msg.z), hold_s=float(msg.param1), radius_m=float(msg.param2),
                       command=msg.command)


def _open(url: str, sysid: int, compid: int):
    """pymavlink connection; a serial ``DEVICE,BAUD`` is split as MAVProxy does. A malformed string or a UDP port
    another program listens on is a ``ConnectError`` (one line); the port we listen on is ours alone."""
    try:
        check_url(url, "--connect")
        check_port_free(url, "--connect")
    except LinkOpenError as e:
        raise ConnectError(str(e)) from None
    baud = 115200
    if not url.split(":", 1)[0] in ("udpin", "udpout", "udp", "tcp", "tcpin", "udpbcast") and "," in url:
        url, b = url.rsplit(",", 1)
        try:
            baud = int(b)
        except ValueError:
            raise ConnectError(f"bad baud rate {b!r} in connection string {url},{b}") from None
    try:
        conn = mavutil.mavlink_connection(url, baud=baud, source_system=sysid, source_component=compid)
    except Exception as e:   # pymavlink raises OSError, SerialException, ValueError... for a bad device
        raise ConnectError(f"cannot open {url}: {getattr(e, 'strerror', None) or e}") from None
    exclusive(getattr(conn, "port", None))
    return conn


class VehicleClient:
    """One ground-station link to one vehicle."""

    def __init__(self, url: str = DEFAULT_URL, *, sysid: int = 255, compid: int = mavlink.MAV_COMP_ID_MISSIONPLANNER,
                 recorder=None, heartbeat_period_s: float = 1.0, on_statustext=None,
                 signing_key: bytes | None = None, signing_clock=wall_timestamp):
        self.url = url
        self.conn = _open(url, sysid, compid)
        self.sysid, self.compid = sysid, compid
        self.recorder = recorder
        self.on_statustext = on_statustext
        self.target_system = 0
        self.target_component = 0
        self.heartbeat_period_s = heartbeat_period_s
        self._next_hb = 0.0
        self.last: dict[str, object] = {}           # latest message of each type from the vehicle
        self.statustexts: collections.deque = collections.deque(maxlen=50)
        self.statustext_count = 0                    # STATUSTEXTs received so far (``statustext_since``)
        self._texts_rx: collections.deque = collections.deque(maxlen=50)   # (count, severity, text, id)
        self._chunks: dict[int, list[str]] = {}      # chunked STATUSTEXTs being joined, by id
        self.vehicle_time_ms = 0                     # latest vehicle-time stamp seen (time_boot_ms)
        self.last_rx_wall = 0.0
        self.bad_frames = 0
        self.hooks: list = []                        # fn(msg) for every message from the vehicle, in order
        self.armed = False
        self.custom_mode = -1
        self.home_on_wire = True           # until a HEARTBEAT says otherwise (wait_heartbeat)
        self.system_status = 0
        self._grow_rcvbuf()
        if recorder is not None:
            self.conn.mav.set_send_callback(self._sent)
        self.signing_clock = signing_clock       # the signing timestamp now (10 us since 2015): injectable
        self.verifier: Signing | None = None     # set while we sign: judges every frame from the vehicle
        self.refused = 0                         # frames from the vehicle dropped by the verifier
        self._refused_now: dict[str, int] = {}   # ... by reason, since the last frame taken
        self._send = self.conn.mav.send
        self.conn.mav.send = self._signed_send
        if signing_key is not None:
            self.enable_signing(signing_key)

    # -- signing -----------------------------------------------------------------------------------------------
    def enable_signing(self, key: bytes) -> None:
        """Sign everything from now on with ``key``, and take only frames from the vehicle signed with it."""
        s = self.conn.mav.signing
        s.secret_key = bytes(key)
        s.sign_outgoing = True
        s.link_id = 0
        s.timestamp = max(s.timestamp, self.signing_clock())
        # pymavlink's own receive check is not used (it stores a stream's timestamp before it has checked the
        # signature): it lets every frame through, and the verifier below decides
        s.allow_unsigned_callback = lambda mav, msg_id: True
        self.conn.mav.check_signature = lambda msgbuf, src_system, src_component: True
        self.verifier = Signing(bytes(key), wall=self.signing_clock)

    def disable_signing(self) -> None:
        s = self.conn.mav.signing
        s.secret_key = None
        s.sign_outgoing = False
        s.allow_unsigned_callback = None
        self.conn.mav.__dict__.pop("check_signature", None)
        self.verifier = None

    def _signed_send(self, mavmsg, force_mavlink1: bool = False) -> None:
        s = self.conn.mav.signing
        if s.sign_outgoing:                      # the timestamp follows the clock at every message
            now = self.signing_clock()
            if s.timestamp < now:
                s.timestamp = now
        self._send(mavmsg, force_mavlink1=force_mavlink1)

    def signing_hint(self) -> str:
        """Why the vehicle's frames are being dropped, or ""."""
        r = self._refused_now
        if self.verifier is None or not r:
            return ""
        r = {k: r.get(k, 0) for k in ("bad_signature", "unsigned", "mavlink1", "replay", "old_stream")}
        if r["bad_signature"]:
            return (f"the vehicle's frames are refused: {r['bad_signature']} with a bad signature (a different key "
                    f"on the vehicle?)")
        if r["unsigned"] or r["mavlink1"]:
            return (f"the vehicle's frames are refused: {r['unsigned'] + r['mavlink1']} unsigned (the vehicle is "
                    f"not signing: set its key with 'auv-gcs signing setup')")
        return f"the vehicle's frames are refused: {r['replay'] + r['old_stream']} replayed or too old"

    # -- plumbing --------------------------------------------------------------------------------------------
    def _grow_rcvbuf(self, size: int = 8 << 20) -> None:
        # At a lockstep speed-up of 100x telemetry arrives in bursts of thousands of small datagrams a second;
        # the default 208 KiB buffer holds only a few hundred of them.
        sock = getattr(self.conn, "port", None)
        if not isinstance(sock, socket.socket):
            return
        for opt in (getattr(socket, "SO_RCVBUFFORCE", 33), socket.SO_RCVBUF):
            try:
                sock.setsockopt(socket.SOL_SOCKET, opt, size)
                return
            except OSError:
                continue

    def _sent(self, msg) -> None:
        if msg.get_type() != "SETUP_SIGNING":        # a key never goes into a log
            self.recorder.on_sent(msg)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:
            pass

    def send_heartbeat(self) -> None:
        # (udpin learns the peer's address from its first datagram; before that pymavlink sends nowhere)
        self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                     mavlink.MAV_STATE_ACTIVE)

    def pump(self, timeout_s: float = 0.0):
        """Receive one message (waiting up to ``timeout_s``), keep the heartbeat going; the message or None."""
        end = time.monotonic() + timeout_s
        while True:
            now = time.monotonic()
            if now >= self._next_hb:
                self._next_hb = now + self.heartbeat_period_s
                self.send_heartbeat()
            try:
                msg = self.conn.recv_msg()
            except (OSError, ValueError) as e:     # ICMP port unreachable on udpout, a closed serial device
                if isinstance(e, ConnectionRefusedError):
                    msg = None
                else:
                    raise LinkError(f"link {self.url}: {e}") from None
            if msg is not None:
                if msg.get_type() == "BAD_DATA":
                    self.bad_frames += 1
                    continue
                v = self.verifier
                if v is not None and msg.get_srcSystem() != self.sysid:
                    verdict = v.check(msg.get_msgbuf(), 0)
                    if verdict != SIGNED:            # unsigned or wrongly signed: not from our vehicle
                        self.refused += 1
                        why = "unsigned" if verdict >= 0 else REASONS[-1 - verdict]
                        self._refused_now[why] = self._refused_now.get(why, 0) + 1
                        continue
                    self._refused_now.clear()
                self._on_message(msg)
                return msg
            left = end - time.monotonic()
            if left <= 0:
                return None
            self.conn.select(min(left, max(0.0, self._next_hb - time.monotonic()) + 1e-3, 0.1))

    def _on_message(self, msg) -> None:
        if self.recorder is not None and msg.get_type() != "SETUP_SIGNING":
            self.recorder.on_message(msg)
        if msg.get_srcSystem() == self.sysid:
            return                                  # our own echo (a loopback serial, a hub)
        self.last_rx_wall = time.monotonic()
        t = msg.get_type()
        self.last[t] = msg
        ms = vehicle_time_ms(msg)
        if ms is not None and t != "SYSTEM_TIME":
            self.vehicle_time_ms = ms
        if t == "HEARTBEAT" and msg.type != mavlink.MAV_TYPE_GCS and msg.get_srcSystem() == self.target_system:
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.custom_mode = msg.custom_mode
            self.system_status = msg.system_status
        elif t == "STATUSTEXT":
            text = self._whole_text(msg)
            if text is not None:
                self.statustexts.append((self.vehicle_time_ms, msg.severity, text))
                self.statustext_count += 1
                self._texts_rx.append((self.statustext_count, msg.severity, text, getattr(msg, "id", 0)))
                if self.on_statustext is not None:
                    self.on_statustext(msg.severity, text)
        for hook in self.hooks:
            hook(msg)

    def _whole_text(self, msg) -> str | None:
        """A STATUSTEXT's text, MAVLink 2 chunks (same ``id`` != 0, ``chunk_seq`` 0, 1, ...) joined: None until
        the last chunk (shorter than 50 characters; an empty one ends a text of a multiple of 50)."""
        text = msg.text
        tid = getattr(msg, "id", 0)
        if not tid:
            return text
        parts = self._chunks.setdefault(tid, [])
        if msg.chunk_seq != len(parts):              # a lost chunk: start again from this one
            parts.clear()
            if msg.chunk_seq != 0:
                self._chunks.pop(tid, None)
                return text
        parts.append(text)
        if len(text) < 50:
            return "".join(self._chunks.pop(tid))
        return None

    @property
    def vehicle_time_s(self) -> float:
        return self.vehicle_time_ms / 1000.0

    def wait(self, types, timeout_s: float, what: str, cond=None):
        """The next message of one of ``types`` from the vehicle satisfying ``cond``; LinkError after timeout."""
        types = {types} if isinstance(types, str) else set(types)
        end = time.monotonic() + timeout_s
        while True:
            left = end - time.monotonic()
            if left <= 0:
                hint = self.signing_hint()
                raise LinkError(hint if hint else f"no {what} within {timeout_s:g} s")
            msg = self.pump(left)
            if msg is None or msg.get_type() not in types or msg.get_srcSystem() == self.sysid:
                continue
            if self.target_system and msg.get_srcSystem() != self.target_system:
                continue
            if cond is None or cond(msg):
                return msg

    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        return ts in (0, self.sysid)

    def last_statustext(self, since_ms: int | None = None) -> str:
        for t_ms, _sev, text in reversed(self.statustexts):
            if since_ms is None or t_ms >= since_ms:
                return text
        return ""

    def statustext_since(self, count: int, wait_s: float = 0.0) -> str:
        """The latest STATUSTEXT after the first ``count`` (``statustext_count`` taken before a request), waiting
        up to ``wait_s`` for one: the vehicle says why after its answer (its texts go out at its next update)."""
        end = time.monotonic() + wait_s
        while self.statustext_count <= count:
            left = end - time.monotonic()
            if left <= 0:
                return ""
            self.pump(left)
        return self.statustexts[-1][2]

    def refusal_reason(self, mark: int, text_id: int = 0, wait_s: float = 0.5) -> str:
        """The text a vehicle gave as the reason of a refusal, "" when it gave none.

        ``mark`` is ``statustext_count`` taken before the request was sent. With ``text_id`` (COMMAND_ACK
        result_param2, which this project's autopilot sets to the STATUSTEXT id of the reason it sent just
        before the ACK) the text of that id, waited for up to ``wait_s``; without, the last STATUSTEXT of
        severity WARNING or worse received after the request and before its answer (the texts received so
        far). Never an older text, nor one sent about something else after the answer (docs/gcs.md).
        """
        if text_id:
            end = time.monotonic() + wait_s
            while True:
                for count, _sev, text, tid in reversed(self._texts_rx):
                    if count > mark and tid == text_id:
                        return text
                left = end - time.monotonic()
                if left <= 0:
                    return ""
                self.pump(left)
        for count, sev, text, _tid in reversed(self._texts_rx):
            if count <= mark:
                break
            if sev <= mavlink.MAV_SEVERITY_WARNING:
                return text
        return ""

    # -- vehicle -----------------------------------------------------------------------------------------------
    def wait_heartbeat(self, timeout_s: float = 10.0):
        """Lock onto the first vehicle heartbeat (any MAV_TYPE but GCS)."""
        try:
            hb = self.wait("HEARTBEAT", timeout_s, "vehicle heartbeat on " + self.url,
                           cond=lambda m: m.type != mavlink.MAV_TYPE_GCS and m.autopilot != mavlink.MAV_AUTOPILOT_INVALID)
        except LinkError:
            hint = self.signing_hint()
            raise LinkError(f"no vehicle heartbeat on {self.url} within {timeout_s:g} s"
                            + (f": {hint}" if hint else "")) from None
        self.target_system, self.target_component = hb.get_srcSystem(), hb.get_srcComponent()
        self.armed = bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        self.custom_mode, self.system_status = hb.custom_mode, hb.system_status
        # ArduPilot numbers home as mission item 0 and the waypoints from 1; other autopilots from 0
        self.home_on_wire = hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        self.send_heartbeat()
        return hb

    def command(self, cmd: int, *params: float, timeout_s: float = 1.0, retries: int = 3, check: bool = True,
                position: tuple[int, int, int] | None = None, busy_s: float = 0.0) -> int:
        """COMMAND_LONG until its COMMAND_ACK; returns MAV_RESULT (raises LinkError unless ACCEPTED if ``check``).

        ``position`` = (frame, x, y): send COMMAND_INT instead, with x and y as integers (lat/lon x 1e7) and
        params 1-4 and 7 (z) from ``params``. ``busy_s``: a MAV_RESULT_TEMPORARILY_REJECTED ("retrying later
        should work", common.xml) is sent again every 0.2 s for up to ``busy_s`` seconds before it counts.
        The refusal's reason is ``refusal_reason``'s.
        """
        deadline = time.monotonic() + busy_s
        while True:
            texts = self.statustext_count
            result, ack = self._command_once(cmd, params, timeout_s, retries, position)
            if result != mavlink.MAV_RESULT_TEMPORARILY_REJECTED or time.monotonic() + 0.2 > deadline:
                break
            self._idle(0.2)
        if check and result != mavlink.MAV_RESULT_ACCEPTED:
            why = self.refusal_reason(texts, getattr(ack, "result_param2", 0))
            raise LinkError(f"{_enum_name('MAV_CMD', cmd)} refused: {_enum_name('MAV_RESULT', result)}"
                            + (f" ({why})" if why else ""))
        return result

    def _idle(self, wait_s: float) -> None:
        """Receive (and heartbeat) for ``wait_s`` seconds."""
        end = time.monotonic() + wait_s
        while (left := end - time.monotonic()) > 0:
            self.pump(left)

    def _command_once(self, cmd: int, params, timeout_s: float, retries: int, position):
        """(MAV_RESULT, COMMAND_ACK) of one command, resent with a rising ``confirmation`` while no ACK comes."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        name = _enum_name("MAV_CMD", cmd)
        for confirmation in range(retries):
            if position is None:
                self.conn.mav.command_long_send(self.target_system, self.target_component, cmd, confirmation, *p)
            else:
                frame, x, y = position
                self.conn.mav.command_int_send(self.target_system, self.target_component, frame, cmd, 0, 0,
                                               *p[:4], int(x), int(y), p[6])
            try:
                while True:
                    ack = self.wait("COMMAND_ACK", timeout_s, f"COMMAND_ACK for {name}",
                                    cond=lambda m: m.command == cmd and self._for_us(m))
                    if ack.result != mavlink.MAV_RESULT_IN_PROGRESS:
                        break
            except LinkError:
                continue
            return ack.result, ack
        hint = self.signing_hint()
        raise LinkError(f"no COMMAND_ACK for {name} after {retries} tries" + (f": {hint}" if hint else ""))

    def ready_to_arm(self) -> bool | None:
        """What the latest SYS_STATUS says of the vehicle's pre-arm check (MAV_SYS_STATUS_PREARM_CHECK, which
        QGroundControl shows as "Ready To Arm"): True healthy, False failing, None not reported (no SYS_STATUS
        yet, or a vehicle that does not report the check)."""
        ss = self.last.get("SYS_STATUS")
        if ss is None or not ss.onboard_control_sensors_present & _PREARM:
            return None
        return bool(ss.onboard_control_sensors_health & _PREARM)

    def wait_ready_to_arm(self, timeout_s: float, check=None) -> bool:
        """Wait until the vehicle reports its pre-arm check healthy (``ready_to_arm``), asking for SYS_STATUS
        every 0.25 s (MAV_CMD_REQUEST_MESSAGE) rather than waiting for its 1 Hz stream. True when ready or when
        the vehicle does not report the check (no SYS_STATUS within 2 s, or one without the check), False at
        ``timeout_s``. ``check()`` may return a reason (str) to stop waiting: LinkError with it."""
        start = time.monotonic()
        end = start + timeout_s
        next_ask = 0.0
        while True:
            ready = self.ready_to_arm()
            if ready or (ready is None and ("SYS_STATUS" in self.last or time.monotonic() - start > 2.0)):
                return True
            if check is not None and (why := check()):
                raise LinkError(why)
            now = time.monotonic()
            if now >= end:
                return False
            if now >= next_ask:
                next_ask = now + 0.25
                self.conn.mav.command_long_send(self.target_system, self.target_component,
                                                mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                mavlink.MAVLINK_MSG_ID_SYS_STATUS, 0, 0, 0, 0, 0, 0)
            self.pump(min(0.05, end - now))

    def arm(self, flag: bool = True, wait_s: float = 10.0, check=None) -> None:
        """Arm (``flag``) or disarm. Arming first waits up to ``wait_s`` for the vehicle to report itself ready
        (``wait_ready_to_arm``: an autopilot that has no state from its sensors or plant yet refuses), and a
        MAV_RESULT_TEMPORARILY_REJECTED is tried again until then: a start-up that is slower than usual (a busy
        CPU) delays the flight instead of failing it. The refusal left at ``wait_s`` is raised with its reason."""
        t0 = time.monotonic()
        if flag:
            self.wait_ready_to_arm(wait_s, check)
        left = wait_s - (time.monotonic() - t0) if flag else 0.0
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if flag else 0.0, busy_s=max(0.0, left))
        self.armed = flag

    def set_mode(self, mode: str | int) -> int:
        number = mode_number(mode) if isinstance(mode, str) else int(mode)
        self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
        self.custom_mode = number
        return number

    def start_mission(self) -> None:
        self.command(mavlink.MAV_CMD_MISSION_START, 0, 0)

    def get_home(self, timeout_s: float = 3.0) -> Home:
        """HOME_POSITION, requested with MAV_CMD_REQUEST_MESSAGE (GET_HOME_POSITION as a fallback)."""
        for attempt in range(3):
            try:
                if attempt % 2 == 0:
                    self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION,
                                 timeout_s=timeout_s / 3)
                else:
                    self.command(mavlink.MAV_CMD_GET_HOME_POSITION, timeout_s=timeout_s / 3)
                hp = self.wait("HOME_POSITION", timeout_s / 3, "HOME_POSITION")
                return Home(hp.latitude / _GLOBAL_SCALE, hp.longitude / _GLOBAL_SCALE, hp.altitude / 1000.0)
            except LinkError:
                hp = self.last.get("HOME_POSITION")
                if hp is not None:
                    return Home(hp.latitude / _GLOBAL_SCALE, hp.longitude / _GLOBAL_SCALE, hp.altitude / 1000.0)
        raise LinkError("the vehicle sent no HOME_POSITION")

    # -- mission -------------------------------------------------------------------------------------------------
    def upload_mission(self, mission: Mission, home: Home, timeout_s: float = 15.0) -> int:
        """Upload home (seq 0, to an ArduPilot vehicle) and the waypoints; returns the item count sent (N + 1, or N
        without home)."""
        items = []
        if self.home_on_wire:
            items.append(dict(frame=FRAME_GLOBAL, command=16, param1=0.0, param2=0.0, param3=0.0, param4=0.0,
                              x=int(round(home.lat_deg * _GLOBAL_SCALE)), y=int(round(home.lon_deg * _GLOBAL_SCALE)),
                              z=float(home.alt_m)))
        items += [to_wire(it) for it in mission.items]
        count = len(items)
        mtype = mavlink.MAV_MISSION_TYPE_MISSION
        texts = self.statustext_count
        self.conn.mav.mission_count_send(self.target_system, self.target_component, count, mtype)
        end = time.monotonic() + timeout_s
        last_progress = time.monotonic()
        requested = set()
        while True:
            now = time.monotonic()
            if now > end:
                raise LinkError(f"mission upload timed out after {timeout_s:g} s ({len(requested)}/{count} items sent)")
            try:
                msg = self.wait(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), 0.5, "mission request",
                                cond=lambda m: self._for_us(m) and getattr(m, "mission_type", 0) == mtype)
            except LinkError:
                if not requested and now - last_progress > 1.0:
                    self.conn.mav.mission_count_send(self.target_system, self.target_component, count, mtype)
                    last_progress = now
                elif requested and now - last_progress > 5.0:
                    raise LinkError(f"mission upload stalled: the vehicle stopped requesting items "
                                    f"({len(requested)}/{count} sent)") from None
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type == mavlink.MAV_MISSION_ACCEPTED and len(requested) == count:
                    return count
                if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                    continue                        # a stale ACK from an earlier transfer
                why = self.refusal_reason(texts)
                raise LinkError(f"mission upload refused: {_enum_name('MAV_MISSION_RESULT', msg.type)}"
                                + (f" ({why})" if why else ""))
            seq = msg.seq
            if not 0 <= seq < count:
                raise LinkError(f"mission upload: the vehicle requested item {seq} of {count}")
            requested.add(seq)
            last_progress = time.monotonic()
            it = items[seq]
            self.conn.mav.mission_item_int_send(self.target_system, self.target_component, seq, it["frame"],
                                                it["command"], 0, 1, it["param1"], it["param2"], it["param3"],
                                                it["param4"], it["x"], it["y"], it["z"], mtype)

    def download_mission(self, timeout_s: float = 15.0) -> tuple[Home | None, Mission]:
        """Download the mission; home from seq 0 of an ArduPilot vehicle, else from HOME_POSITION (None when the
        vehicle holds no items, or sends no home)."""
        mtype = mavlink.MAV_MISSION_TYPE_MISSION
        cnt = None
        for _ in range(4):
            self.conn.mav.mission_request_list_send(self.target_system, self.target_component, mtype)
            try:
                cnt = self.wait("MISSION_COUNT", 1.0, "MISSION_COUNT",
                                cond=lambda m: self._for_us(m) and getattr(m, "mission_type", 0) == mtype)
                break
            except LinkError:
                continue
        if cnt is None:
            raise LinkError("no MISSION_COUNT: the vehicle did not answer MISSION_REQUEST_LIST")
        got: dict[int, object] = {}
        end = time.monotonic() + timeout_s
        for seq in range(cnt.count):
            for _attempt in range(6):
                if time.monotonic() > end:
                    raise LinkError(f"mission download timed out at item {seq}/{cnt.count}")
                self.conn.mav.mission_request_int_send(self.target_system, self.target_component, seq, mtype)
                try:
                    got[seq] = self.wait(("MISSION_ITEM_INT", "MISSION_ITEM"), 0.5, f"mission item {seq}",
                                         cond=lambda m, s=seq: m.seq == s and self._for_us(m))
                    break
                except LinkError:
                    continue
            else:
                raise LinkError(f"mission download: no item {seq} after 6 requests")
        self.conn.mav.mission_ack_send(self.target_system, self.target_component, mavlink.MAV_MISSION_ACCEPTED, mtype)
        home = None
        items = []
        for seq in range(cnt.count):
            m = got[seq]
            if seq == 0 and self.home_on_wire:
                it = from_wire(m)
                home = Home(it.x, it.y, it.z)
            else:
                items.append(from_wire(m))
        if not self.home_on_wire and items:
            try:
                home = self.get_home()
            except LinkError:
                home = None
        return home, Mission(items=tuple(items), home=home, source=self.url)

    def clear_mission(self, timeout_s: float = 3.0) -> None:
        mtype = mavlink.MAV_MISSION_TYPE_MISSION
        for _ in range(3):
            self.conn.mav.mission_clear_all_send(self.target_system, self.target_component, mtype)
            try:
                ack = self.wait("MISSION_ACK", timeout_s / 3, "MISSION_ACK", cond=self._for_us)
            except LinkError:
                continue
            if ack.type != mavlink.MAV_MISSION_ACCEPTED:
                raise LinkError(f"mission clear refused: {_enum_name('MAV_MISSION_RESULT', ack.type)}")
            return
        raise LinkError("no MISSION_ACK for MISSION_CLEAR_ALL")

    # -- parameters ------------------------------------------------------------------------------------------------
    def param_list(self, timeout_s: float = 20.0) -> list[tuple[str, float, int]]:
        """Every parameter as (name, value, MAV_PARAM_TYPE), in index order; missing indices are re-read."""
        self.conn.mav.param_request_list_send(self.target_system, self.target_component)
        got: dict[int, tuple[str, float, int]] = {}
        total = None
        end = time.monotonic() + timeout_s
        while total is None or len(got) < total:
            if time.monotonic() > end:
                raise LinkError(f"param list timed out ({len(got)}/{total if total is not None else '?'} received)")
            try:
                pv = self.wait("PARAM_VALUE", 0.5, "PARAM_VALUE")
            except LinkError:
                if total is None:
                    self.conn.mav.param_request_list_send(self.target_system, self.target_component)
                else:
                    for i in range(total):
                        if i not in got:
                            self.conn.mav.param_request_read_send(self.target_system, self.target_component,
                                                                  b"", i)
                continue
            total = pv.param_count
            if 0 <= pv.param_index < total:
                got[pv.param_index] = (pv.param_id, float(pv.param_value), pv.param_type)
        return [got[i] for i in range(total)]

    def param_get(self, name: str, timeout_s: float = 3.0) -> tuple[float, int]:
        """(value, MAV_PARAM_TYPE) of one parameter, read by name."""
        name = name.strip().upper()
        for _ in range(3):
            self.conn.mav.param_request_read_send(self.target_system, self.target_component, name.encode(), -1)
            try:
                pv = self.wait("PARAM_VALUE", timeout_s / 3, f"PARAM_VALUE {name}", cond=lambda m: m.param_id == name)
                return float(pv.param_value), pv.param_type
            except LinkError:
                continue
        raise LinkError(f"parameter {name}: no answer (unknown to the vehicle?)")

    def param_set(self, name: str, value: float, timeout_s: float = 3.0, ptype: int | None = None) -> float:
        """Set a parameter; returns the value the vehicle reports, LinkError if it kept another value.

        ``ptype`` (MAV_PARAM_TYPE) saves reading the parameter first when the caller knows it (from a list).
        """
        name = name.strip().upper()
        if not math.isfinite(value):
            raise LinkError(f"parameter {name}: {value} is not a finite number")
        if ptype is None:
            _old, ptype = self.param_get(name, timeout_s)
        texts = self.statustext_count
        for _ in range(3):
            self.conn.mav.param_set_send(self.target_system, self.target_component, name.encode(), float(value), ptype)
            try:
                pv = self.wait("PARAM_VALUE", timeout_s / 3, f"PARAM_VALUE {name}", cond=lambda m: m.param_id == name)
            except LinkError:
                continue
            if not math.isclose(pv.param_value, value, rel_tol=1e-6, abs_tol=1e-6):
                why = self.refusal_reason(texts)
                raise LinkError(f"parameter {name}: vehicle refused {value:g}, kept {pv.param_value:g}"
                                + (f" ({why})" if why else ""))
            return float(pv.param_value)
        raise LinkError(f"parameter {name}: no PARAM_VALUE after PARAM_SET")

    def goto(self, lat_deg: float, lon_deg: float, depth_m: float, timeout_s: float = 3.0) -> None:
        """MAV_CMD_DO_REPOSITION (COMMAND_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT, altitude = -depth) with the flag that
        enters GUIDED: the vehicle goes there and keeps station. LinkError when it refused."""
        self.command(mavlink.MAV_CMD_DO_REPOSITION, -1.0, float(mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE), 0.0,
                     math.nan, 0.0, 0.0, -float(depth_m), timeout_s=timeout_s,
                     position=(mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, round(lat_deg * 1e7), round(lon_deg * 1e7)))

    def reboot(self, timeout_s: float = 3.0) -> str:
        """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, param1 1: reboot the autopilot. Returns what it said (STATUSTEXT),
        LinkError when it refused (e.g. armed)."""
        texts = self.statustext_count
        self.command(mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1.0, timeout_s=timeout_s, retries=1)
        return self.statustext_since(texts, 1.0)

    def param_storage(self, action: int, timeout_s: float = 3.0) -> str:
        """MAV_CMD_PREFLIGHT_STORAGE, param1 = ``action``: 1 writes the vehicle's parameter store, 2 resets every
        parameter to the vehicle's defaults (param2 -1: no mission action). Returns what the vehicle said about
        it (its STATUSTEXT), LinkError when it refused."""
        texts = self.statustext_count
        self.command(mavlink.MAV_CMD_PREFLIGHT_STORAGE, float(action), -1.0, timeout_s=timeout_s)
        return self.statustext_since(texts, 1.0)
