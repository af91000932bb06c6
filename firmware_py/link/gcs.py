"""The ground-station link: MAVLink 2 to QGroundControl, MAVProxy, MAVSDK or ``auv-gcs``, as a real vehicle does.

- open any pymavlink connection string (``udpout:``, ``udpin:``, ``tcp:``, a serial device ``/dev/ttyX,115200``)
- a bounded receive per update; every message dispatched to its protocol handler (commands, mission, params,
  TIMESYNC, the ground station's HEARTBEAT, FTP refused with a NAK: ``ftp.py``); malformed or unexpected packets counted and dropped, and no
  exception from a handler ever leaves ``update`` (nothing a ground station sends can stop the vehicle)
- HEARTBEAT (MAV_TYPE_SUBMARINE, ArduSub-numbered custom modes, armed flag, system_status) and telemetry paced in
  vehicle time (``telemetry.py``), STATUSTEXT for events (queued, split into chunks above 50 characters)
- the ground-station-loss failsafe: no GCS HEARTBEAT for FS_GCS_TIMEOUT wall seconds (also in lockstep) while
  armed -> FS_GCS_ACTION (0 continue, 1 hold = POSHOLD, 2 surface = SURFACE), a STATUSTEXT, Health.gcs_ok and the
  FAILSAFE_GCS bit; recovery is reported and the mode is left as it is

Usage::

    declare_link_params(params)                 # before loading parameter files: FS_GCS_*, MIS_*, GCS_*
    link = GcsLink("udpout:127.0.0.1:14550", core, params, health, perf, home_lat_deg=38.40, home_lon_deg=-9.30)
    while running:
        link.update(vehicle_time_us, wall_s)    # a scheduler task, >= 50 Hz; cheap when nothing is due
    link.statustext(mavlink.MAV_SEVERITY_INFO, "bye")
    link.close()                                # sends queued STATUSTEXTs first
"""
from __future__ import annotations

import collections
import math
import os
import select
import socket
import sys
import time
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from auv_common.urls import LinkOpenError, check_port_free, exclusive
from firmware_py.link import fastpack as fp
from firmware_py.link.commands import MODE_NAMES, MODE_POSHOLD, MODE_SURFACE, CommandHandler
from firmware_py.link.ftp import nak_payload
from firmware_py.link.guided import GuidedHandler
from firmware_py.link.pilot import PILOT_PARAMS, PilotHandler
from firmware_py.link.mission_protocol import MissionProtocol
from firmware_py.link.param_protocol import ParamProtocol
from firmware_py.link.telemetry import Telemetry
from firmware_py.mission.mission_file import MissionFileError, load_mission, save_mission
from firmware_py.mission.store import MissionItemError, MissionStore
from firmware_py.config.param_store import ParamStore
from firmware_py.config.params import ParamDef, ParamTable
from firmware_py.flight.topics import FAILSAFE_GCS

__all__ = ["GcsLink", "LinkError", "LinkStats", "LINK_PARAMS", "declare_link_params", "CAPABILITIES",
           "FS_CONTINUE", "FS_HOLD", "FS_SURFACE"]

FS_CONTINUE, FS_HOLD, FS_SURFACE = 0, 1, 2
_FS_MODE = {FS_HOLD: MODE_POSHOLD, FS_SURFACE: MODE_SURFACE}
_FS_TEXT = {FS_CONTINUE: "continuing", FS_HOLD: "holding position", FS_SURFACE: "surfacing"}

LINK_PARAMS: tuple[ParamDef, ...] = (
    ParamDef("FS_GCS_ACTION", 0.0, "", 0.0, 2.0,
             "Ground-station loss failsafe while armed: 0 continue (an AUV is autonomous), 1 hold (POSHOLD), "
             "2 surface (SURFACE)", True),
    ParamDef("FS_GCS_TIMEOUT", 5.0, "s", 0.5, 600.0,
             "Ground-station HEARTBEAT silence (wall time) that triggers the failsafe"),
    ParamDef("MIS_MAX_DEPTH", 3000.0, "m", 0.0, 3000.0,
             "Deepest waypoint accepted; the vehicle is rated to 3000 m"),
    ParamDef("MIS_MAX_DIST", 5000.0, "m", 1.0, 100000.0,
             "Farthest horizontal distance of a waypoint from home"),
    ParamDef("GCS_ARDUPILOT", 1.0, "", 0.0, 1.0,
             "HEARTBEAT autopilot: 1 MAV_AUTOPILOT_ARDUPILOTMEGA (ground stations show ArduSub mode names; home "
             "is mission item 0), 0 MAV_AUTOPILOT_GENERIC (the waypoints are items 0..N-1)", True),
)

CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED     # GUIDED targets (link/guided.py)
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)

MAX_RX_PER_UPDATE = 64          # messages taken per update; the rest wait in the socket for the next one
RX_BUDGET_S = 0.001             # and at most this long spent on them, so a flood cannot stall the loop
UDP_RCVBUF = 1 << 20            # bytes asked for the UDP receive buffer (room for a burst of requests)
MAX_STATUSTEXT_PER_UPDATE = 8
STATUSTEXT_QUEUE = 64
SERIAL_TX_BUFFER = 64 * 1024    # bytes held back when a serial device is full (then whole messages are dropped)
_SWVER = (0 << 24) | (1 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_DEV   # 0.1.0-dev


def declare_link_params(params: ParamTable) -> None:
    """Declare the link's parameters (FS_GCS_*, MIS_*, GCS_*, PILOT_*) unless they are declared already."""
    missing = [d for d in LINK_PARAMS + PILOT_PARAMS if d.name not in params]
    if missing:
        params.declare(missing)


class LinkError(ValueError):
    """The link cannot be opened; the message is one line naming the connection string."""


class LinkStats:
    """Counters of one link (read by the process for its exit report)."""
    __slots__ = ("rx_msgs", "rx_bad", "rx_unexpected", "rx_errors", "tx_dropped", "tx_errors", "last_error")

    def __init__(self) -> None:
        self.rx_msgs = 0          # messages taken
        self.rx_bad = 0           # malformed frames (bad CRC, truncated, garbage): dropped
        self.rx_unexpected = 0    # well-formed but unknown, not for us, or out of protocol: dropped
        self.rx_errors = 0        # a handler raised on a message (counted, the message dropped)
        self.tx_dropped = 0       # messages not sent: the serial device was full
        self.tx_errors = 0        # a message could not be built or written
        self.last_error = ""

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__slots__}


class GcsLink:
    """One MAVLink link to ground stations (any number of them share it, as on a real vehicle).

    Parameters
    ----------
    url : str
        A pymavlink connection string: ``udpout:HOST:PORT`` (default of the firmware, the ground station listens),
        ``udpin:HOST:PORT``, ``tcp:HOST:PORT``, or a serial device ``/dev/ttyUSB0,115200``.
    core : AutopilotCore
        Read for telemetry; commanded through ``arm``, ``set_mode``, ``set_mission``, ``set_current``.
    params : ParamTable
        Served over PARAM_*; the link's own parameters are declared here if the process has not done it.
    health : Health
        Read for system_status and SYS_STATUS; the link writes ``gcs_ok``, ``gcs_bad`` and the FAILSAFE_GCS bit.
    perf : Perf or None
        Read for the NAMED_VALUE_FLOAT values (LOOP_HZ, WAKE_P99, ...) and SYS_STATUS load.
    home_lat_deg, home_lon_deg : float
        Home, at the surface: the origin of local NED.
    sysid : int
        This vehicle's MAVLink system id (component MAV_COMP_ID_AUTOPILOT1).
    param_store : ParamStore or None
        Persistent storage for MAV_CMD_PREFLIGHT_STORAGE; None: one without a file (reset works, read and
        write are refused).
    mission_file : str or None
        Keep the mission in this file across restarts (``load_stored_mission``, ``flush_mission``); None: not kept.
    """

    def __init__(self, url: str, core, params: ParamTable, health, perf, home_lat_deg: float, home_lon_deg: float,
                 sysid: int = 1, param_store: ParamStore | None = None, mission_file: str | None = None):
        if not 1 <= int(sysid) <= 255:
            raise LinkError(f"--gcs: system id {sysid} outside 1..255")
        self.url = url
        self.core = core
        self.params = params
        self.health = health
        self.perf = perf
        self.sysid = int(sysid)
        self.compid = mavlink.MAV_COMP_ID_AUTOPILOT1
        self.home_lat_deg = float(home_lat_deg)
        self.home_lon_deg = float(home_lon_deg)
        declare_link_params(params)
        # MAV_CMD_PREFLIGHT_STORAGE works on this; without a file a reset still restores the start-up values
        self.param_store = param_store if param_store is not None else ParamStore(params)
        self.on_reboot = None          # callable(reboot: bool): MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN (the process sets it)
        self.mission_file = None if mission_file is None else Path(mission_file)
        self.mission_dirty = False     # the mission changed since it was last written to mission_file
        self.mission_error = ""        # the last error writing it
        self.stats = LinkStats()
        self.vehicle_time_us = 0
        self.wall_s = 0.0
        try:
            store = MissionStore(home_lat_deg, home_lon_deg, on_change=self._mission_changed)
        except ValueError as e:
            raise LinkError(f"home: {e}") from None
        self.conn = self._open(url)
        self.mav = self.conn.mav
        self.fast = fp.FastSender(self.conn)        # framing for the periodic streams (same seq and ids as mav)
        self._serial_fd = -1
        self._tx_pending = bytearray()
        if isinstance(self.conn, mavutil.mavserial):
            self._serial_fd = self.conn.port.fileno()
            self.conn.write = self._serial_write      # never block the loop on a full serial device
        # datagram links frame per datagram; byte streams (serial, TCP) parse across reads
        self._recv = self._recv_datagram if isinstance(self.conn, mavutil.mavudp) else self.conn.recv_msg
        # "anything to read?" costs one poll(0) instead of a failing recvfrom and a parser call
        self._poller = select.poll()
        self._poll_fd = None
        self._texts: collections.deque = collections.deque(maxlen=STATUSTEXT_QUEUE)
        self._text_id = 0
        self.texts_queued = 0                       # STATUSTEXTs queued so far (a mark for ``send_reason``)
        self._gcs_seen = False
        self._gcs_last_s = -math.inf
        self._fs_active = False
        self._fs_timeout_s = params.get("FS_GCS_TIMEOUT")
        params.on_change(self._on_param)
        self.missions = MissionProtocol(self, store)
        self.commands = CommandHandler(self)
        self.param_protocol = ParamProtocol(self)
        self.telemetry = Telemetry(self)
        self.guided = GuidedHandler(self)
        self.pilot = PilotHandler(self)
        pp, cmd, mp = self.param_protocol, self.commands, self.missions
        self._dispatch = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": cmd.handle_command,
            "COMMAND_INT": cmd.handle_command,
            "SET_MODE": cmd.handle_set_mode,
            "PARAM_REQUEST_LIST": pp.handle_request_list,
            "PARAM_REQUEST_READ": pp.handle_request_read,
            "PARAM_SET": pp.handle_set,
            "TIMESYNC": self._on_timesync,
            "FILE_TRANSFER_PROTOCOL": self._on_ftp,
            "SET_POSITION_TARGET_LOCAL_NED": self.guided.handle_local,
            "SET_POSITION_TARGET_GLOBAL_INT": self.guided.handle_global,
            "MANUAL_CONTROL": self.pilot.handle,
            **{name: self._mission_guard(fn) for name, fn in mp.handlers.items()},
        }

    # --- connection ---------------------------------------------------------------------------------------
    def _open(self, url: str):
        if not isinstance(url, str) or not url.strip():
            raise LinkError("--gcs: empty connection string")
        try:
            check_port_free(url, "--gcs")
        except LinkOpenError as e:
            raise LinkError(str(e)) from None
        try:
            conn = mavutil.mavlink_connection(url, source_system=self.sysid, source_component=self.compid,
                                              dialect="common", autoreconnect=False, retries=0)
        except Exception as e:      # socket, serial and parse errors all mean "cannot open this"
            raise LinkError(f"--gcs {url}: cannot open: {e}".splitlines()[0]) from None
        if not hasattr(conn, "mav") or not hasattr(conn, "write") or isinstance(conn, mavutil.mavlogfile):
            raise LinkError(f"--gcs {url}: not a link (a log file?)")
        conn.robust_parsing = True
        conn.mav.robust_parsing = True
        if isinstance(conn, mavutil.mavudp):
            exclusive(conn.port)                  # a second listener on our port is refused, not served
            try:     # room for a burst (MAVProxy requests every mission item at once); capped by rmem_max
                conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF)
            except OSError:
                pass
        return conn

    def _readable(self) -> bool:
        """True when the connection has bytes to read (or cannot be polled). Follows a changing fd (tcpin)."""
        fd = self.conn.fd
        if fd != self._poll_fd:
            if self._poll_fd is not None:
                self._poller.unregister(self._poll_fd)
                self._poll_fd = None
            if not isinstance(fd, int) or fd < 0:
                return True
            self._poller.register(fd, select.POLLIN)
            self._poll_fd = fd
        return bool(self._poller.poll(0))

    def _recv_datagram(self):
        """The next message of a datagram link: what is left of the last datagram first, then a new datagram.

        A MAVLink frame never spans datagrams, so the partial frame a truncated datagram leaves in the parser is
        dropped (counted as malformed) before the next datagram is parsed; pymavlink would otherwise glue the
        two together and lose the next good message too.
        """
        conn = self.conn
        mav = conn.mav
        if mav.buf_len() > 0:
            m = mav.parse_char(b"")
            if m is not None:
                conn.post_message(m)
                return m
            if mav.buf_len() > 0:
                self.stats.rx_bad += 1
                self.health.gcs_bad += 1
                mav.buf = bytearray()
                mav.buf_index = 0
                mav.expected_length = mavlink.HEADER_LEN_V1 + 2
                mav.have_prefix_error = False
        data = conn.recv()               # mavudp.recv also learns ground-station addresses (udpin)
        if not data:
            return None
        m = mav.parse_char(data)
        if m is not None:
            conn.post_message(m)
        return m

    def _serial_write(self, buf) -> int:
        """Non-blocking write to a serial device; whole messages are queued, never partly dropped."""
        pending = self._tx_pending
        if len(pending) + len(buf) > SERIAL_TX_BUFFER:
            self.stats.tx_dropped += 1
        else:
            pending += buf
        self._flush_serial()
        return len(buf)

    def _flush_serial(self) -> None:
        pending = self._tx_pending
        while pending:
            try:
                n = os.write(self._serial_fd, pending)
            except BlockingIOError:
                return
            except OSError as e:       # the device went away: drop what is queued, keep the vehicle flying
                self.stats.tx_errors += 1
                self.stats.last_error = f"serial write: {e}"
                pending.clear()
                return
            if n <= 0:
                return
            del pending[:n]

    def close(self) -> None:
        """Send what is queued (STATUSTEXTs, a serial backlog), then close the connection."""
        try:
            self._send_texts(len(self._texts))
            if self._serial_fd >= 0:
                self._flush_serial()
        finally:
            try:
                self.conn.close()
            except Exception:
                pass

    # --- main entry ---------------------------------------------------------------------------------------
    def update(self, vehicle_time_us: int, wall_s: float) -> None:
        """Receive and handle what arrived, run protocol timers, send the telemetry due at ``vehicle_time_us``.

        Parameters
        ----------
        vehicle_time_us : int
            Vehicle time (simulation time in lockstep), us: paces telemetry, stamps time_boot_ms/time_usec.
        wall_s : float
            A monotonic wall clock, s: protocol timeouts and the ground-station-loss failsafe.
        """
        self.vehicle_time_us = vehicle_time_us
        self.wall_s = wall_s
        if self._readable() or self.mav.buf_len() > 0:
            recv = self._recv
            stats = self.stats
            clock = time.perf_counter
            end = clock() + RX_BUDGET_S
            for _ in range(MAX_RX_PER_UPDATE):
                if clock() > end:                  # a flood: the rest waits for the next update
                    break
                try:
                    m = recv()
                except Exception as e:     # a socket or serial error, or a parser corner case: drop, go on
                    stats.rx_bad += 1
                    self.health.gcs_bad += 1
                    stats.last_error = f"receive: {e}"
                    break
                if m is None:
                    break
                self._handle(m, wall_s)
        if self.missions.upload is not None:
            self.missions.update(wall_s)
        self._check_gcs(wall_s)
        self.pilot.update(wall_s)
        self.missions.poll_events()
        self.param_protocol.update()
        self.telemetry.update(vehicle_time_us, wall_s)
        if self._texts:
            self._send_texts(MAX_STATUSTEXT_PER_UPDATE)
        if self._tx_pending:
            self._flush_serial()

    def _handle(self, m, wall_s: float) -> None:
        stats = self.stats
        mtype = m.get_type()
        if mtype == "BAD_DATA":
            stats.rx_bad += 1
            self.health.gcs_bad += 1
            return
        stats.rx_msgs += 1
        if m.get_srcSystem() == self.sysid and m.get_srcComponent() == self.compid:
            stats.rx_unexpected += 1            # our own messages echoed back
            return
        fn = self._dispatch.get(mtype)
        if fn is None:
            stats.rx_unexpected += 1
            return
        try:
            fn(m, wall_s)
        except Exception as e:               # a message no handler expected (wrong field values, ...): dropped
            stats.rx_errors += 1
            self.health.gcs_bad += 1
            stats.last_error = f"{mtype}: {type(e).__name__}: {e}"
            if stats.rx_errors <= 3:
                print(f"gcs link: dropped {mtype}: {type(e).__name__}: {e}", file=sys.stderr)

    def _mission_guard(self, fn):
        """Mission messages addressed to another system are not ours."""
        def handler(m, wall_s):
            if getattr(m, "target_system", 0) not in (0, self.sysid):
                self.stats.rx_unexpected += 1
                return
            fn(m, wall_s)
        return handler

    def guarded_send(self, fn, *args) -> None:
        """Call a message builder; a build or write error is counted, never raised into the loop."""
        try:
            fn(*args)
        except Exception as e:
            self.stats.tx_errors += 1
            self.stats.last_error = f"send {getattr(fn, '__name__', fn)}: {type(e).__name__}: {e}"

    # --- messages in --------------------------------------------------------------------------------------
    def _on_heartbeat(self, m, wall_s: float) -> None:
        if m.type == mavlink.MAV_TYPE_GCS:
            self._gcs_seen = True
            self._gcs_last_s = wall_s

    def _on_timesync(self, m, wall_s: float) -> None:
        if m.tc1 == 0:            # a request: answer with our clock (vehicle time, ns) and the sender's stamp
            self.mav.timesync_send(self.vehicle_time_us * 1000, m.ts1)

    def _on_ftp(self, m, wall_s: float) -> None:
        """MAVLink FTP is not served: a NAK at once (``link/ftp.py``), so that clients fall back without waiting."""
        if m.target_system not in (0, self.sysid) or m.target_component not in (0, self.compid):
            self.stats.rx_unexpected += 1
            return
        payload = nak_payload(m.payload)
        if payload is None:
            self.stats.rx_unexpected += 1
            return
        self.mav.file_transfer_protocol_send(0, m.get_srcSystem(), m.get_srcComponent(), payload)

    # --- ground-station-loss failsafe ---------------------------------------------------------------------
    def _on_param(self, name: str, value: float) -> None:
        if name == "FS_GCS_TIMEOUT":
            self._fs_timeout_s = value

    def _check_gcs(self, wall_s: float) -> None:
        if not self._gcs_seen:
            return
        health = self.health
        lost = wall_s - self._gcs_last_s > self._fs_timeout_s
        if lost == self._fs_active and (lost or health.gcs_ok):
            return                                   # no change
        if lost and not self._fs_active:
            self._fs_active = True
            health.gcs_ok = False
            action = int(self.params.get("FS_GCS_ACTION"))
            core = self.core
            if action != FS_CONTINUE:
                health.failsafe |= FAILSAFE_GCS
            if action != FS_CONTINUE and core.armed:
                core.set_mode(_FS_MODE[action])
                what = _FS_TEXT[action]
            else:
                what = "continuing" if core.armed else "disarmed, no action"
            health.reason = f"GCS lost: {what}"
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, f"Failsafe: ground station lost, {what}")
        elif not lost and (self._fs_active or not health.gcs_ok):
            if self._fs_active:
                self._fs_active = False
                health.failsafe &= ~FAILSAFE_GCS
                health.reason = "GCS regained"
                self.statustext(mavlink.MAV_SEVERITY_INFO,
                                f"Ground station regained, mode {MODE_NAMES.get(self.core.mode, self.core.mode)}")
            health.gcs_ok = True

    # --- messages out -------------------------------------------------------------------------------------
    @property
    def ardupilot(self) -> bool:
        """True when HEARTBEAT announces MAV_AUTOPILOT_ARDUPILOTMEGA (param GCS_ARDUPILOT)."""
        return self.params.get("GCS_ARDUPILOT") >= 0.5

    def send_heartbeat(self, now_us: int = 0) -> None:
        core, health = self.core, self.health
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if core.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if health.failsafe or core.fault:
            status = mavlink.MAV_STATE_CRITICAL
        elif core.armed:
            status = mavlink.MAV_STATE_ACTIVE
        else:
            status = mavlink.MAV_STATE_STANDBY
        autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA if self.ardupilot else mavlink.MAV_AUTOPILOT_GENERIC
        self.fast.send(fp.HEARTBEAT, mavlink.MAV_TYPE_SUBMARINE, autopilot, base, int(core.mode), status, 3)

    def send_autopilot_version(self, now_us: int = 0) -> None:
        self.mav.autopilot_version_send(CAPABILITIES, _SWVER, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sysid)

    def statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (sent at the next update, or by ``close``); text above 50 characters is chunked."""
        text = " ".join(str(text).split())           # one line
        self._texts.append((int(severity), text))
        self.texts_queued += 1

    def send_reason(self, mark: int) -> int:
        """Send the last STATUSTEXT queued since ``mark`` (a ``texts_queued`` value) now, ahead of the queue, with
        a STATUSTEXT id; returns the id, 0 when nothing was queued since ``mark``.

        A refusal's answer (COMMAND_ACK result_param2, docs/mavlink.md) carries this id, and the text goes out
        before the answer, so a ground station shows the reason given for that refusal and no other text."""
        if self.texts_queued == mark or not self._texts:
            return 0
        severity, text = self._texts.pop()
        return self._send_text(severity, text, True)

    def send_text_now(self, severity: int, text: str) -> int:
        """A STATUSTEXT sent at once, ahead of the queue, with an id (returned): the reason of a refusal whose
        answer follows (a refusing MISSION_ACK, the PARAM_VALUE that keeps the old value)."""
        self.statustext(severity, text)
        return self.send_reason(self.texts_queued - 1)

    def _send_texts(self, n: int) -> None:
        while self._texts and n > 0:
            severity, text = self._texts.popleft()
            n -= 1
            self._send_text(severity, text, False)

    def _send_text(self, severity: int, text: str, with_id: bool) -> int:
        """One STATUSTEXT, chunked above 50 characters; returns its id (0: a single chunk sent without one)."""
        raw = text.encode("ascii", errors="replace")
        if len(raw) <= 50 and not with_id:
            self.guarded_send(self.mav.statustext_send, severity, raw, 0, 0)
            return 0
        self._text_id = self._text_id % 65535 + 1     # id != 0: a text of one or more chunks (MAVLink 2)
        chunks = [raw[i:i + 50] for i in range(0, len(raw), 50)][:255]
        if len(chunks[-1]) == 50 and len(chunks) < 255:
            chunks.append(b"")                        # an empty chunk ends a text of a multiple of 50
        for k, chunk in enumerate(chunks):
            self.guarded_send(self.mav.statustext_send, severity, chunk, self._text_id, k)
        return self._text_id

    # --- mission hand-over to the core --------------------------------------------------------------------
    def _mission_changed(self, items) -> None:
        """MissionStore.on_change: the complete, validated mission goes to the core (items 1..N as waypoints)."""
        from firmware_py.flight.core import Waypoint
        self.core.set_mission([Waypoint(x=it.north_m, y=it.east_m, z=it.depth_m, radius_m=it.radius_m,
                                        hold_s=it.hold_s) for it in items])
        if self.mission_file is not None:
            self.mission_dirty = True             # written by the process's 1 Hz storage task (flush_mission)

    # --- the mission kept across restarts (--mission-store) ------------------------------------------------
    def load_stored_mission(self) -> int:
        """At start: the stored mission (if the file exists), validated like an upload about this home and these
        limits, becomes the active one. Returns its waypoint count; ``MissionFileError`` (one line) otherwise."""
        path = self.mission_file
        if path is None or not path.exists():
            return 0
        rows = load_mission(path)
        store = self.missions.store
        store.limits = self.missions.limits()
        items = [store.home]
        for i, r in enumerate(rows, 1):
            try:
                items.append(store.decode(i, r["frame"], r["command"],
                                          (r["param1"], r["param2"], r["param3"], r["param4"]),
                                          r["x"], r["y"], r["z"], is_int=False, autocontinue=r["autocontinue"],
                                          label=f"waypoint {i}"))
            except MissionItemError as e:
                raise MissionFileError(f"{path}: {e}") from None
        try:
            store.replace(items)
        except MissionItemError as e:
            raise MissionFileError(f"{path}: {e}") from None
        self.mission_dirty = False
        return len(rows)

    def flush_mission(self) -> bool:
        """Write the mission file if the mission changed; False when that failed (``mission_error`` says why)."""
        if not self.mission_dirty or self.mission_file is None:
            return True
        try:
            save_mission(self.mission_file, self.missions.store.waypoints)
        except OSError as e:
            self.mission_error = f"mission store {self.mission_file}: {e.strerror or e}"
            return False
        self.mission_dirty = False
        self.mission_error = ""
        return True
