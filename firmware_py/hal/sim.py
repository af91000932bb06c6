"""The plant link (HIL): ODOMETRY in, HIL_ACTUATOR_CONTROLS out (PX4 SimulatorMavlink, ArduPilot SITL JSON).

- Opens any pymavlink connection string: ``udpout:127.0.0.1:4560`` (default: we send first, so the plant learns
  our address from our HEARTBEAT), ``udpin:``, ``tcp:``, or a serial device ``/dev/ttyX[,BAUD]`` (pyserial).
- Takes ODOMETRY (frame LOCAL_NED, child BODY_FRD): position, attitude quaternion -> Euler zyx, body velocities
  and rates, written in place into ``core.state``; ``time_usec`` is vehicle time.
- Lockstep: each new ``time_usec`` is one control tick (``on_tick``); a duplicate (the plant re-sent the state
  because our reply was lost) is answered from the cache with the same command, without a controller step; a
  backwards stamp (the plant restarted) resets the controllers (``core.reset()``) and is then a tick.
- Sends HIL_ACTUATOR_CONTROLS after each control step: ``time_usec`` echoed, ``flags`` LOCKSTEP in lockstep,
  ``mode`` MAV_MODE_FLAG_CUSTOM_MODE_ENABLED plus SAFETY_ARMED when armed, ``controls[0..3]`` = ``core.out.command``
  (zero while disarmed, in failsafe, or after the core's NaN guard tripped), ``controls[4..15]`` = 0.
- HEARTBEAT to the plant at start and at 1 Hz (wall time).
- Plant silence longer than ``timeout_s`` (wall time, also in lockstep) after a state was seen: thrust zero
  (``core.out`` zeroed by a core step on the now invalid state, which also resets the controllers, and a zero
  HIL_ACTUATOR_CONTROLS), ``Health.plant_ok`` False and FAILSAFE_PLANT set, a STATUSTEXT; the next new state
  clears it. Before the first state there is no failsafe, only ``plant_ok`` False (waiting for the plant).
- Sensor messages (``auv-sitl --sensors``): HIL_SENSOR, HIL_GPS and VISION_SPEED_ESTIMATE go to the navigator
  (``nav`` set: ``firmware_py.nav``); with NAV_SOURCE = ekf the ODOMETRY is the truth, kept in ``nav.truth``
  for scoring and SIM_STATE, and ``core.state`` is the filter's estimate (written by the control task).
- Malformed datagrams (bad CRC, junk, unknown ids), non-finite or badly framed states, and messages we do not
  use are counted (``Health.plant_bad``, ``counters``) and dropped.

The frames of the hot path are checked and built with ``mavframe`` (no pymavlink message objects per tick);
HEARTBEAT goes through pymavlink and shares its sequence counter.
"""
from __future__ import annotations

import math
import select
import struct
import sys
import time

import firmware_py  # noqa: F401  (MAVLINK20 / MAVLINK_DIALECT before pymavlink is imported)
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.runtime.clock import STAMP_BACKWARDS, STAMP_DUPLICATE, LockstepClock
from firmware_py.flight.topics import FAILSAFE_FAULT, FAILSAFE_PLANT
from firmware_py.nav.messages import HIL_GPS, HIL_SENSOR, VISION_SPEED
from firmware_py.nav.messages import dispatch as nav_dispatch
from auv_common.mavframe import PAYLOAD_OFFSET, Framer, FrameWriter
from auv_common.urls import DEFAULT_SIM_URL, LinkOpenError, check_port_free, check_url, exclusive

__all__ = ["SimLink", "LinkOpenError", "open_connection", "check_url", "DEFAULT_SIM_URL", "write_state"]


_ODO_ID = mavlink.MAVLINK_MSG_ID_ODOMETRY                     # 331
_HB_ID = mavlink.MAVLINK_MSG_ID_HEARTBEAT
_HIL_ID = mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS        # 93
# ODOMETRY wire order: time_usec, x, y, z, q[4], vx, vy, vz, rollspeed, pitchspeed, yawspeed, covariances...
_ODO_HEAD = struct.Struct("<Qfff4fffffff")
_ODO_FRAME_OFFSET = 8 + 4 * (3 + 4 + 6 + 21 + 21)             # frame_id, then child_frame_id: bytes 232, 233
_HIL_HEAD = struct.Struct("<QQffff")                           # time_usec, flags, controls[0..3]
_HIL_MODE_OFFSET = PAYLOAD_OFFSET + 8 + 8 + 16 * 4             # mode, the last payload byte
_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED                    # 128
_CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED            # 1
_LOCKSTEP = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP       # 1


def write_state(st, t_us: int, x: float, y: float, z: float, qw: float, qx: float, qy: float, qz: float,
                u: float, v: float, w: float, p: float, q: float, r: float, n2: float) -> None:
    """An accepted ODOMETRY into ``VehicleState`` ``st``: the quaternion (squared norm ``n2``) normalized and turned
    into zyx Euler angles, the rest copied; ``valid`` set. Also the in-process flight's path (``gcs.campaign``)."""
    inv = 1.0 / math.sqrt(n2)
    qw *= inv
    qx *= inv
    qy *= inv
    qz *= inv
    st.time_us = t_us
    st.x = x
    st.y = y
    st.z = z
    # Euler zyx from q = (w, x, y, z), body -> NED (docs/architecture.md)
    st.phi = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    s = 2.0 * (qw * qy - qz * qx)
    st.theta = math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)
    st.psi = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    st.u = u
    st.v = v
    st.w = w
    st.p = p
    st.q = q
    st.r = r
    st.valid = True


def open_connection(url: str, sysid: int, compid: int, what: str = "link"):
    """A pymavlink connection (``mavutil.mavfile``) for ``url``, or ``LinkOpenError`` naming the problem."""
    check_url(url, what)
    check_port_free(url, what)
    try:
        conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid,
                                          autoreconnect=False)
    except Exception as e:      # socket.gaierror, OSError (port in use), serial.SerialException ...
        raise LinkOpenError(f"{what}: cannot open {url!r}: {e}") from None
    exclusive(getattr(conn, "port", None))
    return conn


class SimLink:
    """The firmware's end of the HIL link.

    Usage::

        plant = SimLink("udpout:127.0.0.1:4560", core, health, perf, lockstep=True, timeout_s=1.0)
        plant.on_tick = scheduler.tick            # (t_s, dt_s, wall_s) for each new plant stamp (lockstep)
        plant.on_reset = scheduler.rebase         # (t_s) after a backwards stamp
        plant.heartbeat()
        while running:
            plant.poll(0.02)                      # lockstep: block on the socket up to 20 ms; new states tick
            scheduler.idle(time.monotonic())
        # the control task calls core.step(dt) then plant.send_actuators()
    """

    def __init__(self, url: str, core, health, perf, *, lockstep: bool = True, timeout_s: float = 1.0,
                 rate_hz: float = 50.0, sysid: int = 1, compid: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
                 notify=None, wall=time.monotonic):
        self.core = core
        self.health = health
        self.perf = perf
        self.lockstep = bool(lockstep)
        self.timeout_s = float(timeout_s)
        self.conn = open_connection(url, sysid, compid, "--sim")
        self.mav = self.conn.mav
        self._datagrams = isinstance(self.conn, mavutil.mavudp)
        self._sock = self.conn.port if self._datagrams else None
        self._udp_server = self._datagrams and bool(self.conn.udp_server)
        self._peer = None
        fd = getattr(self.conn, "fd", None)
        self._poller = None
        if fd is not None:
            self._poller = select.poll()
            self._poller.register(fd, select.POLLIN)
        self.framer = Framer()
        self.clock = LockstepClock(nominal_dt_s=1.0 / rate_hz)
        self._hil = FrameWriter(_HIL_ID, sysid, compid)
        self.notify = notify if notify is not None else _print_notice
        self.wall = wall
        self.on_tick = None            # callable(t_s, dt_s, wall_s): a new state in lockstep
        self.on_reset = None           # callable(t_s): vehicle time went backwards
        self.on_first_state = None     # callable(): the very first state is in core.state (before its tick)
        self.nav = None                # firmware_py.nav.navigator.Navigator: takes the sensor messages
        self.stamp_us = 0              # time_usec of the state being answered
        self.last_rx_wall = -math.inf  # wall time of the last new or repeated state
        self.counters = {"odometry": 0, "heartbeat": 0, "other": 0, "bad_state": 0, "sent": 0, "dup_answers": 0,
                         "sensor": 0}
        # the command last sent for stamp_us (lockstep duplicates are answered with exactly this)
        self._c0 = self._c1 = self._c2 = self._c3 = 0.0
        self._mode = _CUSTOM
        self._answered_us = -1
        self._rx_pc = 0.0

    # --- receive ------------------------------------------------------------------------------------------
    def poll(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` for data, then take everything there is; returns the number of new states."""
        if timeout_s > 0.0:
            if self._poller is not None:
                if not self._poller.poll(timeout_s * 1000.0):
                    return 0
            else:
                time.sleep(timeout_s)
        return self._read_all()

    def _read_all(self) -> int:
        conn = self.conn
        framer = self.framer
        sock = self._sock
        new = 0
        while True:
            if sock is not None:          # UDP: straight into the framer's buffer
                if self._udp_server:
                    n, addr = framer.recv_from(sock, True)
                    if n and addr != self._peer:
                        self._peer = addr              # udpin: pymavlink writes to every client it knows
                        conn.clients.add(addr)
                        conn.clients_last_alive[addr] = time.time()
                else:
                    n = framer.recv_from(sock)
                if not n:
                    return new
            else:                         # serial, TCP: through pymavlink's reader
                try:
                    data = conn.recv(4096)
                except OSError:           # e.g. ECONNRESET on a serial device that went away
                    data = b""
                if not data:
                    return new
                if isinstance(data, str):
                    data = data.encode("latin-1")
                framer.feed(data)
            self._rx_pc = time.perf_counter()
            wall_s = self.wall()
            while True:
                msg_id = framer.next()
                if msg_id < 0:
                    break
                if msg_id == _ODO_ID:
                    new += self._on_odometry(wall_s)
                elif msg_id == _HB_ID:
                    self.counters["heartbeat"] += 1
                elif (msg_id == HIL_SENSOR or msg_id == HIL_GPS or msg_id == VISION_SPEED) and self.nav is not None:
                    self.counters["sensor"] += 1
                    nav_dispatch(msg_id, framer.payload, self.nav)
                else:
                    self.counters["other"] += 1
            if self._datagrams:
                framer.discard_partial()
            self.health.plant_bad = framer.bad + self.counters["bad_state"]

    def _on_odometry(self, wall_s: float) -> int:
        pl = self.framer.payload
        self.counters["odometry"] += 1
        (t_us, x, y, z, qw, qx, qy, qz, u, v, w, p, q, r) = _ODO_HEAD.unpack_from(pl, 0)
        if (pl[_ODO_FRAME_OFFSET] != mavlink.MAV_FRAME_LOCAL_NED
                or pl[_ODO_FRAME_OFFSET + 1] != mavlink.MAV_FRAME_BODY_FRD
                or not math.isfinite(x + y + z + qw + qx + qy + qz + u + v + w + p + q + r)):
            self.counters["bad_state"] += 1
            return 0
        n2 = qw * qw + qx * qx + qy * qy + qz * qz
        if n2 < 0.25:                      # not a rotation (a unit quaternion sent as float32 is ~1)
            self.counters["bad_state"] += 1
            return 0
        health = self.health
        kind = self.clock.observe(t_us)
        self.last_rx_wall = wall_s
        if kind == STAMP_DUPLICATE:
            health.plant_dup += 1
            if self.lockstep and self._answered_us == t_us:
                self._resend()
            return 0
        if kind == STAMP_BACKWARDS:
            health.plant_back += 1
            self.core.reset()
            if self.nav is not None:
                self.nav.reset()
            if self.on_reset is not None:
                self.on_reset(t_us * 1e-6)
            self.notify(mavlink.MAV_SEVERITY_WARNING, f"plant time went back to {t_us * 1e-6:.3f} s: reset")
        nav = self.nav
        st = self.core.state if nav is None or nav.source == 0 else nav.truth   # NAV_SOURCE 1: the truth aside
        write_state(st, t_us, x, y, z, qw, qx, qy, qz, u, v, w, p, q, r, n2)
        self.stamp_us = t_us
        health.plant_rx += 1
        if not health.plant_ok:
            self._restored()
        if self.lockstep and self.on_tick is not None:
            self.on_tick(t_us * 1e-6, self.clock.dt_s, wall_s)
        return 1

    def _restored(self) -> None:
        health = self.health
        health.plant_ok = True
        if health.plant_seen:
            health.failsafe &= ~FAILSAFE_PLANT
            health.reason = "plant link restored"
            if not self.lockstep:
                self.core.reset()          # real time moved on while we were blind: no stale integrators
            self.notify(mavlink.MAV_SEVERITY_NOTICE, "plant link restored")
        else:
            health.plant_seen = True
            self.notify(mavlink.MAV_SEVERITY_INFO, "plant link up")
            if self.on_first_state is not None:
                self.on_first_state()

    # --- send ---------------------------------------------------------------------------------------------
    def output_allowed(self) -> bool:
        """Thrust may leave the autopilot: armed, plant state fresh, no NaN fault."""
        return self.core.armed and self.health.plant_ok and not self.core.fault

    def send_actuators(self) -> None:
        """HIL_ACTUATOR_CONTROLS for the current state from ``core.out.command`` (zero unless output_allowed)."""
        core = self.core
        if self.output_allowed():
            cmd = core.out.command
            self._c0 = cmd.item(0)
            self._c1 = cmd.item(1)
            self._c2 = cmd.item(2)
            self._c3 = cmd.item(3)
        else:
            self._c0 = self._c1 = self._c2 = self._c3 = 0.0
        self._mode = (_CUSTOM | _ARMED) if core.armed else _CUSTOM
        self._answered_us = self.stamp_us
        self._send(self._c0, self._c1, self._c2, self._c3, self._mode)
        rx = self._rx_pc
        if rx > 0.0:
            self.perf.latency_hist.add((time.perf_counter() - rx) * 1e6)
            self._rx_pc = 0.0

    def send_zero(self) -> None:
        """Zero thrust now (failsafe, shutdown); the lockstep cache keeps the command that answered the state."""
        self._send(0.0, 0.0, 0.0, 0.0, (_CUSTOM | _ARMED) if self.core.armed else _CUSTOM)

    def _resend(self) -> None:
        self.counters["dup_answers"] += 1
        self._send(self._c0, self._c1, self._c2, self._c3, self._mode)

    def _send(self, c0: float, c1: float, c2: float, c3: float, mode: int) -> None:
        hil = self._hil
        frame = hil.frame
        _HIL_HEAD.pack_into(frame, PAYLOAD_OFFSET, self.stamp_us, _LOCKSTEP if self.lockstep else 0,
                            c0, c1, c2, c3)
        frame[_HIL_MODE_OFFSET] = mode
        mav = self.mav
        seq = mav.seq
        mav.seq = (seq + 1) & 0xFF
        self.conn.write(hil.seal(seq))
        self.counters["sent"] += 1

    def heartbeat(self, dt_s: float = 0.0) -> None:
        """HEARTBEAT to the plant (a task at 1 Hz wall time; also the first datagram, for udpout)."""
        core = self.core
        base = _CUSTOM | (_ARMED if core.armed else 0)
        status = (mavlink.MAV_STATE_CRITICAL if self.health.failsafe else
                  mavlink.MAV_STATE_ACTIVE if core.armed else mavlink.MAV_STATE_STANDBY)
        try:
            self.mav.heartbeat_send(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC, base,
                                    int(core.mode), status)
        except OSError:
            pass

    # --- failsafe -----------------------------------------------------------------------------------------
    def check(self, wall_s: float) -> None:
        """Plant silence and core fault supervision (a wall-time task, e.g. 20 Hz)."""
        health = self.health
        if health.plant_ok and wall_s - self.last_rx_wall > self.timeout_s:
            health.plant_ok = False
            health.plant_timeouts += 1
            health.failsafe |= FAILSAFE_PLANT
            self.core.state.valid = False
            self.core.step(self.clock.nominal_dt_s)   # an invalid state: the core zeroes out and resets its loops
            text = f"plant silent > {self.timeout_s:g} s: thrust zero"
            health.reason = text
            self.send_zero()
            self.notify(mavlink.MAV_SEVERITY_CRITICAL, text)
        fault = bool(self.core.fault)
        if fault != bool(health.failsafe & FAILSAFE_FAULT):
            if fault:
                health.failsafe |= FAILSAFE_FAULT
                health.reason = "non-finite input: thrust zero"
                self.notify(mavlink.MAV_SEVERITY_CRITICAL, health.reason)
            else:
                health.failsafe &= ~FAILSAFE_FAULT
                health.reason = "fault cleared"
                self.notify(mavlink.MAV_SEVERITY_NOTICE, health.reason)

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass


def _print_notice(severity: int, text: str) -> None:
    print(f"firmware: {text}", file=sys.stderr)
