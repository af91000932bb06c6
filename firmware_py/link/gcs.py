"""The ground-station links: MAVLink 2 to QGroundControl, MAVProxy, MAVSDK or ``auv-gcs``, as a real vehicle does.

- any number of links at once (``--gcs URL`` repeatable): UDP out/in, TCP server and client, serial
  (``transport.py``); each link is a MAVLink channel of its own (``channel.py``) with its own telemetry rates,
  as ArduPilot's serial ports are
- MAVLink routing between the links (``routing.py``): what is addressed to another system, or broadcast, is
  forwarded to the links where that system was seen (or to all), never back to the link it came on
- a bounded receive per update and link; every message dispatched to its protocol handler (commands, mission,
  params, guided, pilot, TIMESYNC, the ground station's HEARTBEAT, FTP refused with a NAK: ``ftp.py``) with the
  context of the link it came on (``context.py``): the answer goes back there; malformed or unexpected packets
  counted and dropped, and no exception from a handler ever leaves ``update`` (nothing a ground station sends
  can stop the vehicle)
- HEARTBEAT (MAV_TYPE_SUBMARINE, ArduSub-numbered custom modes, armed flag, system_status) and telemetry paced in
  vehicle time (``telemetry.py``), STATUSTEXT for events to every link (queued, split into chunks above 50
  characters)
- the ground-station-loss failsafe: no GCS HEARTBEAT on any link for FS_GCS_TIMEOUT wall seconds (also in
  lockstep) while armed -> FS_GCS_ACTION (0 continue, 1 hold = POSHOLD, 2 surface = SURFACE), a STATUSTEXT,
  Health.gcs_ok and the FAILSAFE_GCS bit; recovery is reported and the mode is left as it is

Usage::

    declare_link_params(params)                 # before loading parameter files: FS_GCS_*, MIS_*, GCS_*
    link = GcsLink(["udpout:127.0.0.1:14550", "tcpin:0.0.0.0:5760"], core, params, health, perf,
                   home_lat_deg=38.40, home_lon_deg=-9.30)
    while running:
        link.update(vehicle_time_us, wall_s)    # a scheduler task, >= 50 Hz; cheap when nothing is due
    link.statustext(mavlink.MAV_SEVERITY_INFO, "bye")
    link.close()                                # sends queued STATUSTEXTs first
"""
from __future__ import annotations

import collections
import math
import sys
import time
from pathlib import Path
from typing import Sequence

from pymavlink.dialects.v20 import common as mavlink

from auv_common.urls import LinkOpenError, check_port_free
from firmware_py.link.channel import Channel, TransportError
from firmware_py.link.commands import MODE_NAMES, MODE_POSHOLD, MODE_SURFACE, CommandHandler
from firmware_py.link.context import LinkContext, LinkStats, VehicleTime
from firmware_py.link.ftp import nak_payload
from firmware_py.link.guided import GuidedHandler
from firmware_py.link.mission_protocol import MissionProtocol
from firmware_py.link.param_protocol import ParamProtocol
from firmware_py.link.pilot import PILOT_PARAMS, PilotHandler
from firmware_py.link.routing import Routes, target_of
from auv_common.signing import Signing
from firmware_py.link.telemetry import CAPABILITIES, Telemetry
from firmware_py.link.transport import SERIAL_TX_BUFFER  # noqa: F401  (documented here before)
from firmware_py.mission.mission_file import MissionFileError, load_mission, save_mission
from firmware_py.mission.store import MissionItemError, MissionStore
from firmware_py.config.param_store import ParamStore
from firmware_py.config.params import ParamDef, ParamTable
from firmware_py.flight.topics import FAILSAFE_GCS

__all__ = ["GcsLink", "LinkError", "LinkStats", "LINK_PARAMS", "declare_link_params", "CAPABILITIES",
           "FS_CONTINUE", "FS_HOLD", "FS_SURFACE", "MAX_LINKS"]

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
    ParamDef("SYSID_MYGCS", 255.0, "", 1.0, 255.0,
             "The own ground station's system id (ArduSub's): only it pilots (MANUAL_CONTROL), sets GUIDED targets "
             "and keeps the ground-station failsafe quiet; other commands are open to any ground station", True),
    ParamDef("GCS_ARDUPILOT", 1.0, "", 0.0, 1.0,
             "HEARTBEAT autopilot: 1 MAV_AUTOPILOT_ARDUPILOTMEGA (ground stations show ArduSub mode names; home "
             "is mission item 0), 0 MAV_AUTOPILOT_GENERIC (the waypoints are items 0..N-1)", True),
)

MAX_LINKS = 8                   # --gcs links at once (ArduPilot has 8 MAVLink channels on most boards)
MAX_RX_PER_UPDATE = 64          # messages taken per update and link; the rest wait for the next one
RX_BUDGET_S = 0.001             # and at most this long spent on them, so a flood cannot stall the loop
MAX_STATUSTEXT_PER_UPDATE = 8
STATUSTEXT_QUEUE = 64


def declare_link_params(params: ParamTable) -> None:
    """Declare the link's parameters (FS_GCS_*, MIS_*, GCS_*, PILOT_*) unless they are declared already."""
    missing = [d for d in LINK_PARAMS + PILOT_PARAMS if d.name not in params]
    if missing:
        params.declare(missing)


class LinkError(ValueError):
    """The link cannot be opened; the message is one line naming the connection string."""


class GcsLink:
    """The vehicle's ground-station links (any number of ground stations on each, as on a real vehicle).

    Parameters
    ----------
    url : str or sequence of str
        One connection string or several (each a link of its own): ``udpout:HOST:PORT`` (default of the
        firmware, the ground station listens), ``udpin:HOST:PORT``, ``tcpin:HOST:PORT`` (a TCP server),
        ``tcp:HOST:PORT`` (a TCP client), or a serial device ``/dev/ttyUSB0,115200``.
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
    signing : Signing or None
        MAVLink 2 signing (``auv_common.signing``): with a key, every link signs what it sends and takes only well-signed
        frames; SETUP_SIGNING sets or changes the key. None: no signing at all (SETUP_SIGNING refused).
    trusted : collection of str
        The connection strings of links started as trusted (``--gcs-trusted``: a cable, the local machine): they
        also take unsigned frames, and an unsigned SETUP_SIGNING.
    """

    def __init__(self, url: str | Sequence[str], core, params: ParamTable, health, perf, home_lat_deg: float,
                 home_lon_deg: float, sysid: int = 1, param_store: ParamStore | None = None,
                 mission_file: str | None = None, signing: Signing | None = None, trusted=()):
        if not 1 <= int(sysid) <= 255:
            raise LinkError(f"--gcs: system id {sysid} outside 1..255")
        urls = [url] if isinstance(url, str) else list(url)
        if not urls:
            raise LinkError("--gcs: no link")
        if len(urls) > MAX_LINKS:
            raise LinkError(f"--gcs: {len(urls)} links, at most {MAX_LINKS}")
        self.urls = urls
        self.url = urls[0]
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
        self.mission_file = None if mission_file is None else Path(mission_file)
        self.mission_dirty = False     # the mission changed since it was last written to mission_file
        self.mission_error = ""        # the last error writing it
        self.time = VehicleTime()
        self._nav = None               # firmware_py.nav.navigator.Navigator (the process sets it: GcsLink.nav)
        try:
            store = MissionStore(home_lat_deg, home_lon_deg, on_change=self._mission_changed)
        except ValueError as e:
            raise LinkError(f"home: {e}") from None
        self._texts: collections.deque = collections.deque(maxlen=STATUSTEXT_QUEUE)
        self._text_id = 0
        self.texts_queued = 0                       # STATUSTEXTs queued so far (a mark for ``send_reason``)
        self._gcs_seen = False
        self._gcs_last_s = -math.inf
        self._fs_active = False
        self._fs_timeout_s = params.get("FS_GCS_TIMEOUT")
        self.channels: list[Channel] = []
        self.links: list[LinkContext] = []        # every channel's context, in --gcs order
        self.routes = Routes()
        self.signing = signing
        self.trusted = frozenset(trusted)
        self.signing_error = ""                   # the last key-store write error
        self._sign_tick_s = -math.inf
        for i, u in enumerate(urls):
            self._open(i, u)
        say = self.statustext
        ardupilot = self._ardupilot
        # the vehicle-wide handlers, wired to each other by callables (nobody reaches through the link)
        self.missions = mp = MissionProtocol(store, core, params, self.links, ardupilot=ardupilot,
                                             goto_item=self._goto_item, statustext=say)
        self.param_protocol = pp = ParamProtocol(params, self.links, statustext=say)
        self.commands = cmd = CommandHandler(
            core, health, self.param_store, statustext=say, ardupilot=ardupilot,
            waypoint_count=mp.waypoint_count, wire_count=mp.wire_count, set_current=mp.set_current,
            poll_events=mp.poll_events, send_current=mp.send_current, reposition=self._reposition,
            announce_params=pp.send_all)
        self.guided = GuidedHandler(core, home_lat_deg, home_lon_deg, decode_point=mp.decode_point,
                                    set_mode=cmd.set_mode, statustext=say, my_gcs=self._my_gcs)
        self.pilot = PilotHandler(core, params, self.sysid, statustext=say, my_gcs=self._my_gcs)
        for ch in self.channels:               # each link's own streams
            ch.ctx.streams = ch.telemetry = Telemetry(
                ch.ctx, core, health, perf, home_lat_deg, home_lon_deg, ardupilot=ardupilot,
                send_current=mp.send_current, waypoint=mp.waypoint, packet_loss=ch.packet_loss, signing=signing)
        params.on_change(self._on_param)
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
            "VISION_SPEED_ESTIMATE": self._on_vision_speed,
            "SETUP_SIGNING": self._on_setup_signing,
            **{name: self._mission_guard(fn) for name, fn in mp.handlers.items()},
        }
        self._handle_fn = self._handle

    # --- connections --------------------------------------------------------------------------------------
    def _open(self, index: int, url: str) -> None:
        if not isinstance(url, str) or not url.strip():
            self.close()
            raise LinkError("--gcs: empty connection string")
        try:
            check_port_free(url, "--gcs")       # a port another program holds: one line naming it
        except LinkOpenError as e:
            self.close()
            raise LinkError(str(e)) from None
        try:
            ch = Channel(index, url, self.sysid, self.compid, self.statustext, self.time, self._count_bad,
                         signing=self.signing, trusted=url in self.trusted, text_now=self.send_text_now,
                         reason=self.send_reason, queued=self._texts_queued)
        except TransportError as e:
            self.close()
            raise LinkError(f"--gcs {url}: {e}") from None
        except Exception as e:      # socket, serial and parse errors all mean "cannot open this"
            self.close()
            raise LinkError(f"--gcs {url}: cannot open: {e}".splitlines()[0]) from None
        self.channels.append(ch)
        self.links.append(ch.ctx)

    def _count_bad(self) -> None:
        self.health.gcs_bad += 1

    @property
    def stats(self) -> LinkStats:
        """Every link's counters added up (``channels[i].stats``: one link's)."""
        if len(self.channels) == 1:
            return self.channels[0].stats
        total = LinkStats()
        for ch in self.channels:
            total.add(ch.stats)
        return total

    @property
    def telemetry(self) -> Telemetry:
        """The first link's telemetry (``channels[i].telemetry``: any link's)."""
        return self.channels[0].telemetry

    @property
    def on_reboot(self):
        """callable(reboot: bool): MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN (the process sets it)."""
        return self.commands.on_reboot

    @on_reboot.setter
    def on_reboot(self, fn) -> None:
        self.commands.on_reboot = fn

    @property
    def vehicle_time_us(self) -> int:
        return self.time.us

    @property
    def wall_s(self) -> float:
        return self.time.wall_s

    def tx_msgs(self) -> int:
        """Messages framed by the vehicle on all links (routed ones not counted)."""
        return sum(ch.mav.total_packets_sent for ch in self.channels)

    def close(self) -> None:
        """Send what is queued (STATUSTEXTs, TCP and serial backlogs), then close every connection."""
        try:
            self._send_texts(len(self._texts))
            for ch in self.channels:
                ch.flush()
        finally:
            for ch in self.channels:
                try:
                    ch.close()
                except Exception:
                    pass

    # --- main entry ---------------------------------------------------------------------------------------
    def update(self, vehicle_time_us: int, wall_s: float) -> None:
        """Receive and handle what arrived on every link, run protocol timers, send the telemetry due at
        ``vehicle_time_us`` on each link.

        Parameters
        ----------
        vehicle_time_us : int
            Vehicle time (simulation time in lockstep), us: paces telemetry, stamps time_boot_ms/time_usec.
        wall_s : float
            A monotonic wall clock, s: protocol timeouts and the ground-station-loss failsafe.
        """
        t = self.time
        t.us = vehicle_time_us
        t.wall_s = wall_s
        signing = self.signing
        if signing is not None and signing.key is not None:
            if wall_s >= self._sign_tick_s:      # the outgoing timestamps follow the clock (once a second)
                self._sign_tick_s = wall_s + 1.0
                for ch in self.channels:
                    signing.tick_sender(ch.mav)
            text = signing.rejection_text(wall_s)
            if text is not None:
                self.statustext(mavlink.MAV_SEVERITY_WARNING, text)    # signed: a keyed station can trust it
        for ch in self.channels:
            if ch.pending():
                ch.receive(self._handle_fn, MAX_RX_PER_UPDATE, time.perf_counter() + RX_BUDGET_S)
        if self.missions.upload is not None:
            self.missions.update(wall_s)
        self._check_gcs(wall_s)
        self.pilot.update(wall_s)
        self.missions.poll_events()
        self.param_protocol.update()
        for ch in self.channels:
            ch.telemetry.update(vehicle_time_us, wall_s)
        if self._texts:
            self._send_texts(MAX_STATUSTEXT_PER_UPDATE)
        for ch in self.channels:
            ch.flush()

    def _handle(self, ch: Channel, m) -> None:
        stats = ch.stats
        src_sys, src_comp = m.get_srcSystem(), m.get_srcComponent()
        if src_sys == self.sysid and src_comp == self.compid:
            stats.rx_unexpected += 1            # our own messages echoed back
            return
        mtype = m.get_type()
        if len(self.channels) > 1 and self._route(ch, m, src_sys, src_comp):
            return                              # for another system only: forwarded, not ours
        fn = self._dispatch.get(mtype)
        if fn is None:
            stats.rx_unexpected += 1
            return
        try:
            fn(ch.ctx, m, self.time.wall_s)
        except Exception as e:               # a message no handler expected (wrong field values, ...): dropped
            stats.rx_errors += 1
            self.health.gcs_bad += 1
            stats.last_error = f"{mtype}: {type(e).__name__}: {e}"
            if stats.rx_errors <= 3:
                print(f"gcs link: dropped {mtype}: {type(e).__name__}: {e}", file=sys.stderr)

    def _route(self, ch: Channel, m, src_sys: int, src_comp: int) -> bool:
        """MAVLink routing: learn where the sender is, forward the message to the links it is meant for (never
        back to ``ch``). True when it is for another system or component only (not to be handled here)."""
        routes = self.routes
        routes.learn(src_sys, src_comp, ch.index)
        ts, tc = target_of(m)
        if ts == self.sysid and tc in (0, self.compid):
            if tc == 0:                              # every component of this system: ours, and any elsewhere
                self._forward(ch, m, routes.links_of(ts, 0, ch.index))
            return False
        if m.get_msgId() == mavlink.MAVLINK_MSG_ID_SETUP_SIGNING:
            return ts not in (0, self.sysid)         # a key never leaves the link it came on
        if ts == 0:                                  # broadcast: every other link, and ours too
            self._forward(ch, m, routes.all_but(ch.index, len(self.channels)))
            return False
        self._forward(ch, m, routes.links_of(ts, tc, ch.index))   # another system, or another component of ours
        return True

    def _forward(self, ch: Channel, m, targets) -> None:
        if not targets:
            return
        buf = m.get_msgbuf()
        for i in targets:
            self.channels[i].write_raw(buf)
        ch.stats.routed += 1

    def _mission_guard(self, fn):
        """Mission messages addressed to another system are not ours."""
        sysid = self.sysid

        def handler(ctx, m, wall_s):
            if getattr(m, "target_system", 0) not in (0, sysid):
                ctx.stats.rx_unexpected += 1
                return
            fn(ctx, m, wall_s)
        return handler

    def _ardupilot(self) -> bool:
        """True when HEARTBEAT announces MAV_AUTOPILOT_ARDUPILOTMEGA (param GCS_ARDUPILOT)."""
        return self.params.get("GCS_ARDUPILOT") >= 0.5

    ardupilot = property(_ardupilot)

    def _goto_item(self, ctx, m, wall_s: float) -> None:
        self.guided.goto_item(ctx, m, wall_s)

    def _reposition(self, ctx, p, m):
        return self.guided.reposition(ctx, p, m)

    @property
    def nav(self):
        """The navigator: DVL messages go to it, the commands' pre-arm check and the streams read it."""
        return self._nav

    @nav.setter
    def nav(self, value) -> None:
        self._nav = value
        self.commands.nav = value
        for ch in self.channels:
            ch.telemetry.nav = value

    # --- messages in --------------------------------------------------------------------------------------
    def _on_vision_speed(self, ctx, m, wall_s: float) -> None:
        """A DVL on the companion computer (a BlueOS driver): body-frame velocity over ground to the navigator,
        stamped with the vehicle time it arrives at (the companion's clock is not ours)."""
        nav = self.nav
        if nav is None or not all(math.isfinite(v) for v in (m.x, m.y, m.z)):
            return
        cov = getattr(m, "covariance", None)
        var = float(cov[0]) if cov else math.nan
        nav.on_dvl(self.time.us, float(m.x), float(m.y), float(m.z), var)

    def _my_gcs(self) -> int:
        return int(self.params.get("SYSID_MYGCS"))

    def _on_heartbeat(self, ctx, m, wall_s: float) -> None:
        # the failsafe watches the own ground station only (SYSID_MYGCS); with signing on, only a signed
        # HEARTBEAT gets here (an unsigned one is discovery at most: signing.py)
        if m.type == mavlink.MAV_TYPE_GCS and m.get_srcSystem() == self._my_gcs():
            self._gcs_seen = True
            self._gcs_last_s = wall_s

    def _on_setup_signing(self, ctx, m, wall_s: float) -> None:
        """SETUP_SIGNING: set, change or (all-zero key, timestamp 0) disable the key. Refused while armed; with
        a key active only a correctly signed one, or an unsigned one on a trusted link; with none, the first
        key is taken over any link (as on ArduPilot; ``--signing-key`` closes that window). Never forwarded,
        never logged; the key is kept in the store (``--signing-store``) before it is used."""
        if not ctx.for_us(m.target_system, m.target_component):
            return
        signing = self.signing
        say = ctx.statustext
        if signing is None:
            say(mavlink.MAV_SEVERITY_WARNING, "Signing setup refused: signing not available on this vehicle")
            return
        if self.core.armed:
            say(mavlink.MAV_SEVERITY_WARNING, "Signing setup refused: disarm first")
            return
        if signing.key is not None and not (ctx.signed or ctx.trusted):
            say(mavlink.MAV_SEVERITY_WARNING, "Signing setup refused: sign it with the current key (or use a "
                                              "trusted link)")
            return
        key = bytes(m.secret_key)
        off = not any(key)
        old_key = signing.key
        signing.set(None if off else key, 0 if off else m.initial_timestamp)
        if not signing.save():
            err = signing.store.last_error
            signing.set(old_key)                 # fail closed: the stored key stays the one in use
            self.signing_error = err
            say(mavlink.MAV_SEVERITY_ERROR, f"Signing setup failed: {err}; the key is unchanged")
            return
        for ch in self.channels:
            signing.arm_sender(ch.mav, ch.index)
        say(mavlink.MAV_SEVERITY_NOTICE, "Signing off" if signing.key is None else "Signing on: new key")

    def save_signing(self) -> bool:
        """Store the key and the signing clock (the process does it every 30 s and at shutdown); False when the
        write failed (``signing_error`` says why; the last good store stays, signing goes on)."""
        signing = self.signing
        if signing is None or signing.store is None:
            return True
        for ch in self.channels:
            signing.tick_sender(ch.mav)
        if signing.save():
            self.signing_error = ""
            return True
        self.signing_error = signing.store.last_error
        return False

    def _on_timesync(self, ctx, m, wall_s: float) -> None:
        if m.tc1 == 0:            # a request: answer with our clock (vehicle time, ns) and the sender's stamp
            ctx.mav.timesync_send(ctx.now_us * 1000, m.ts1)

    def _on_ftp(self, ctx, m, wall_s: float) -> None:
        """MAVLink FTP is not served: a NAK at once (``link/ftp.py``), so that clients fall back without waiting."""
        if not ctx.for_us(m.target_system, m.target_component):
            ctx.stats.rx_unexpected += 1
            return
        payload = nak_payload(m.payload)
        if payload is None:
            ctx.stats.rx_unexpected += 1
            return
        ctx.mav.file_transfer_protocol_send(0, m.get_srcSystem(), m.get_srcComponent(), payload)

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
    def statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT for every link (sent at the next update, or by ``close``); text above 50 characters
        is chunked."""
        text = " ".join(str(text).split())           # one line
        self._texts.append((int(severity), text))
        self.texts_queued += 1

    def _send_texts(self, n: int) -> None:
        while self._texts and n > 0:
            severity, text = self._texts.popleft()
            n -= 1
            self._send_text(severity, text, False)

    def _texts_queued(self) -> int:
        return self.texts_queued

    def send_reason(self, mark: int) -> int:
        """Send the last STATUSTEXT queued since ``mark`` (a ``texts_queued`` value) now, ahead of the queue, with
        a STATUSTEXT id, to every link; returns the id, 0 when nothing was queued since ``mark``.

        A refusal's answer (COMMAND_ACK result_param2, docs/mavlink.md) carries this id, and the text goes out
        before the answer, so a ground station shows the reason given for that refusal and no other text."""
        if self.texts_queued == mark or not self._texts:
            return 0
        severity, text = self._texts.pop()
        return self._send_text(severity, text, True)

    def send_text_now(self, severity: int, text: str) -> int:
        """A STATUSTEXT sent at once to every link, ahead of the queue, with an id (returned): the reason of a
        refusal whose answer follows (a refusing MISSION_ACK, the PARAM_VALUE that keeps the old value)."""
        self.statustext(severity, text)
        return self.send_reason(self.texts_queued - 1)

    def _send_text(self, severity: int, text: str, with_id: bool) -> int:
        """One STATUSTEXT to every link, chunked above 50 characters; returns its id (0: a single chunk sent
        without one)."""
        raw = text.encode("ascii", errors="replace")
        if len(raw) <= 50 and not with_id:
            for ctx in self.links:
                ctx.guarded_send(ctx.mav.statustext_send, severity, raw, 0, 0)
            return 0
        self._text_id = self._text_id % 65535 + 1     # id != 0: a text of one or more chunks (MAVLink 2)
        chunks = [raw[i:i + 50] for i in range(0, len(raw), 50)][:255]
        if len(chunks[-1]) == 50 and len(chunks) < 255:
            chunks.append(b"")                        # an empty chunk ends a text of a multiple of 50
        for ctx in self.links:
            for k, chunk in enumerate(chunks):
                ctx.guarded_send(ctx.mav.statustext_send, severity, chunk, self._text_id, k)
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
