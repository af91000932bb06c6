"""Lockstep and real-time HIL server: the plant's side of the MAVLink link to the autopilot.

- ``open_link(url)`` opens the link from a pymavlink-style connection string: ``udpin:HOST:PORT`` (the
  default ``udpin:127.0.0.1:4560``; the peer is learned from its first valid MAVLink datagram),
  ``udpout:HOST:PORT``, ``udp:HOST:PORT`` (= udpin) or a serial device ``/dev/ttyX[,BAUD]``.
- ``HilServer`` offers the vehicle state as ODOMETRY, takes HIL_ACTUATOR_CONTROLS and integrates the plant:
  - lockstep (default): state(t_k) -> the reply echoing t_k -> integrate to t_k+1. A lost reply makes it
    re-send state(t_k) after a retry interval, so packet loss never changes the trajectory.
  - real time: integrate against the wall clock at the physics step, apply the latest command, zero
    thrust once the command is older than a timeout.
- Frames are checked and built by the autopilot's own framer (``auv_common.mavframe``: ``struct`` and
  ``fastcrc``, the CRC pymavlink itself uses) in preallocated buffers, so the exchange loop allocates
  nothing and both ends of the link read the wire the same way; the slow messages (HEARTBEAT, STATUSTEXT)
  go through pymavlink and share its sequence counter.
- Bad input is counted by category (``HilCounters``), never reaches the model unclamped, is reported by
  STATUSTEXT at most once a second and in the one-line summary on exit.

Usage sketch::

    auv = load_vehicle(None)
    server = HilServer(auv, open_link("udpin:127.0.0.1:4560"), HilConfig(rate_hz=50.0))
    server.run()                       # until stop() (SIGINT/SIGTERM in the CLI) or --max-time
    print(server.summary())

The wire conventions (channel order, scaling, frames) are those of ``docs/architecture.md``; the protocol
is described in ``docs/sitl.md`` ("HIL link").
"""
from __future__ import annotations

import math
import os
import select
import socket
import struct
import sys
import time
from dataclasses import dataclass, fields

import numpy as np

import sitl  # noqa: F401  (sets MAVLINK20/MAVLINK_DIALECT before pymavlink is imported)
from auv_common.mavframe import PAYLOAD_OFFSET, Framer, FrameWriter
from pymavlink.dialects.v20 import common as mavlink

__all__ = ["HilConfig", "HilCounters", "HilServer", "LinkError", "open_link", "UdpLink", "SerialLink",
           "STATE_LOG_DTYPE", "read_state_log", "physics_substeps", "DEFAULT_LISTEN", "SYSTEM_ID",
           "COMPONENT_ID", "PEER_SILENCE_S", "odometry_quaternion"]

DEFAULT_LISTEN = "udpin:127.0.0.1:4560"
SYSTEM_ID = 1                                   # the plant is part of vehicle 1 ...
COMPONENT_ID = mavlink.MAV_COMP_ID_PERIPHERAL   # ... as a peripheral (158): no parameter service
MAX_PHYSICS_DT_S = 0.010                        # issue 2: physics step <= 10 ms
DEFAULT_PHYSICS_DT_S = 0.005                    # default sub-step: 4 x 5 ms at 50 Hz
_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED     # 128
PEER_SILENCE_S = 1.0                            # udpin: another sender may take over a peer silent this long
_STOP_POLL_S = 0.05                             # longest blocking wait, so a stop request is seen promptly

_RX_CAPACITY = 1 << 17                          # any UDP datagram (<= 64 KiB) fits whole

_HIL_ID = mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS      # 93
_HIL_HEAD = struct.Struct("<QQffff")            # time_usec, flags, controls[0..3] (wire order)
_HIL_MODE_OFFSET = 80
_HEARTBEAT_ID = mavlink.MAVLINK_MSG_ID_HEARTBEAT

_ODO_ID = mavlink.MAVLINK_MSG_ID_ODOMETRY       # 331
_ODO_HEAD = struct.Struct("<Q13f")              # time_usec, x y z, q[4], vx vy vz, roll/pitch/yawspeed
_ODO_TAIL = struct.Struct("<42fBBBBb")          # covariances, frame_id, child_frame_id, reset, estimator, quality

STATE_LOG_DTYPE = np.dtype([("t_us", "<i8"), ("x", "<f8", (12,))])   # one record per control step
_LOG_RECORD = struct.Struct("<q12d")

_BAD = ("crc", "garbage", "unknown", "nan", "range", "stale", "dup", "future")


class LinkError(ValueError):
    """A connection string that cannot be opened; the message is one line naming it."""


@dataclass(slots=True)
class HilConfig:
    """Options of the HIL server (the CLI fills it; every field has its unit in the name)."""
    rate_hz: float = 50.0          # control rate: one ODOMETRY / HIL_ACTUATOR_CONTROLS exchange per period
    substeps: int = 0              # RK4 steps per control period; 0 -> the fewest giving a step <= 5 ms
    speedup: float = 0.0           # lockstep pace cap: 0 = as fast as possible, 1 = real time
    realtime: bool = False         # integrate against the wall clock instead of lockstep
    retry_s: float = 0.020         # lockstep: re-send the state after this long without its reply
    cmd_timeout_s: float = 0.5     # real time: zero thrust once the latest command is older than this
    max_time_s: float = math.inf   # stop once simulation time reaches this
    sysid: int = SYSTEM_ID
    compid: int = COMPONENT_ID
    log_states: str | None = None  # binary state log (STATE_LOG_DTYPE records), or None
    quiet: bool = False            # no "waiting for ..." lines on stderr


@dataclass(slots=True)
class HilCounters:
    """Everything the server counts; the first eight fields are bad input (``_BAD``)."""
    crc: int = 0          # frames whose CRC (with CRC_EXTRA) does not match
    garbage: int = 0      # runs of bytes that are no MAVLink frame, malformed headers, truncated frames
    unknown: int = 0      # frames with a message id the common dialect does not know
    nan: int = 0          # command channels that were NaN or +-inf (set to 0)
    range: int = 0        # command channels outside [-1, 1] (clamped)
    stale: int = 0        # replies stamped older than the awaited state (lockstep) or the last command
    dup: int = 0          # lockstep replies repeating the stamp already consumed
    future: int = 0       # lockstep replies stamped after the awaited state (never offered)
    other: int = 0        # valid frames of other message types (ignored)
    heartbeats: int = 0   # HEARTBEATs received
    replies: int = 0      # HIL_ACTUATOR_CONTROLS accepted
    steps: int = 0        # control periods integrated
    retries: int = 0      # lockstep: state re-sent after the peer's first reply
    offers: int = 0       # ODOMETRY frames sent
    timeouts: int = 0     # real time: a fresh command went stale (zero thrust until the next one)
    slips: int = 0        # real time: the integration fell behind the wall clock and resynchronized

    def bad_total(self) -> int:
        return sum(getattr(self, name) for name in _BAD)

    def bad_text(self) -> str:
        """Every bad-input category, e.g. ``2 crc, 0 garbage, ..., 0 future``."""
        return ", ".join(f"{getattr(self, name)} {name}" for name in _BAD)

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def physics_substeps(rate_hz: float, substeps: int = 0) -> tuple[int, int, float]:
    """Control period and physics step for a control rate.

    Parameters
    ----------
    rate_hz : control rate, Hz; its period must be a whole number of microseconds (stamps are integer us)
    substeps : RK4 steps per period; 0 picks the fewest that give a step <= 5 ms

    Returns
    -------
    (period_us, substeps, dt_s) with ``substeps * dt_s`` equal to the period and ``dt_s <= 10 ms``.
    Raises ``ValueError`` with a one-line message otherwise.
    """
    if not (math.isfinite(rate_hz) and 0.0 < rate_hz <= 1000.0):
        raise ValueError(f"--rate {rate_hz:g}: must be in (0, 1000] Hz")
    period_us = round(1e6 / rate_hz)
    if abs(period_us - 1e6 / rate_hz) > 1e-6:
        raise ValueError(f"--rate {rate_hz:g}: the control period must be a whole number of microseconds "
                         f"(e.g. 10, 20, 25, 40, 50, 100, 200 Hz)")
    if substeps == 0:
        substeps = max(1, math.ceil(period_us / (DEFAULT_PHYSICS_DT_S * 1e6) - 1e-9))
    if substeps < 1:
        raise ValueError(f"--substeps {substeps}: must be at least 1")
    dt_s = period_us / substeps / 1e6
    if dt_s > MAX_PHYSICS_DT_S + 1e-12:
        raise ValueError(f"--substeps {substeps}: the physics step {dt_s * 1e3:g} ms exceeds 10 ms at "
                         f"{rate_hz:g} Hz")
    return period_us, substeps, dt_s


def odometry_quaternion(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """ODOMETRY's q = (w, x, y, z), body -> NED, from the plant's zyx Euler angles (rad), in float64.

    The HIL server sends it as float32; an in-process flight (``gcs.campaign``) rounds the same numbers.
    """
    cr, sr = math.cos(0.5 * phi), math.sin(0.5 * phi)
    cp, sp = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cy, sy = math.cos(0.5 * psi), math.sin(0.5 * psi)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def read_state_log(path: str) -> np.ndarray:
    """The records of a ``--log-states`` file: fields ``t_us`` (int64) and ``x`` (12 float64 states)."""
    return np.fromfile(path, dtype=STATE_LOG_DTYPE)


# --------------------------------------------------------------------------------------------- links

class UdpLink:
    """A UDP socket; udpin learns its peer, udpout has a fixed one. ``write`` drops frames until a peer is known."""

    stream = False   # datagrams: a frame never spans two reads

    def __init__(self, url: str, host: str, port: int, listen: bool):
        self.url = url
        try:
            addr = socket.gethostbyname(host)
        except OSError as e:
            raise LinkError(f"--listen {url}: unknown host {host!r} ({e.strerror or e})") from None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        if listen:
            try:
                self.sock.bind((addr, port))
            except OSError as e:
                self.sock.close()
                raise LinkError(f"--listen {url}: cannot bind {addr}:{port} ({e.strerror or e})") from None
            self.peer = None
        else:
            self.peer = (addr, port)
        self.learns_peer = listen
        self.last_addr = None
        self._timeout = None
        self.sock.settimeout(0.0)
        self._timeout = 0.0
        self.send_errors = 0

    def read_into(self, buf, timeout_s: float) -> int:
        """Read one datagram into the writable buffer ``buf``, waiting up to ``timeout_s``; 0 if none came."""
        if timeout_s != self._timeout:
            self.sock.settimeout(timeout_s)
            self._timeout = timeout_s
        try:
            n, self.last_addr = self.sock.recvfrom_into(buf)
        except (TimeoutError, BlockingIOError, InterruptedError):
            return 0
        except OSError:          # e.g. ECONNREFUSED reported by an earlier ICMP: nothing to read
            return 0
        return n

    def write(self, data) -> None:
        if self.peer is not None:
            try:
                self.sock.sendto(data, self.peer)
            except OSError:      # peer gone or buffer full: the lockstep retry covers it
                self.send_errors += 1

    def describe_peer(self) -> str:
        return f"{self.peer[0]}:{self.peer[1]}" if self.peer is not None else "?"

    def close(self) -> None:
        self.sock.close()


class SerialLink:
    """A serial device (pyserial opens and configures it; reads and writes go to its descriptor)."""

    stream = True    # bytes: a frame may span reads
    learns_peer = False

    def __init__(self, url: str, device: str, baud: int):
        import serial
        self.url = url
        try:
            self.port = serial.Serial(device, baudrate=baud, timeout=0, write_timeout=0, exclusive=False)
        except (serial.SerialException, OSError, ValueError) as e:
            raise LinkError(f"--listen {url}: cannot open serial device ({e})") from None
        self.fd = self.port.fileno()
        self.peer = device
        self.last_addr = device
        self.send_errors = 0
        self._poll = select.poll()
        self._poll.register(self.fd, select.POLLIN)

    def read_into(self, buf, timeout_s: float) -> int:
        """Read what the device has into the writable buffer ``buf``, waiting up to ``timeout_s``; 0 if nothing."""
        if not self._poll.poll(max(0, math.ceil(timeout_s * 1000.0))):
            return 0
        try:
            return os.readv(self.fd, (buf,))
        except (BlockingIOError, InterruptedError):
            return 0

    def write(self, data) -> None:
        try:
            os.write(self.fd, data)
        except (BlockingIOError, OSError):
            self.send_errors += 1

    def describe_peer(self) -> str:
        return self.peer

    def close(self) -> None:
        self.port.close()


def open_link(url: str):
    """Open a pymavlink-style connection string (see the module docstring); raises ``LinkError``."""
    for prefix, listen in (("udpin:", True), ("udpout:", False), ("udp:", True)):
        if url.startswith(prefix):
            rest = url[len(prefix):]
            host, sep, port_s = rest.rpartition(":")
            if not sep or not host:
                raise LinkError(f"--listen {url}: expected {prefix}HOST:PORT")
            try:
                port = int(port_s)
            except ValueError:
                raise LinkError(f"--listen {url}: port {port_s!r} is not a number") from None
            if not 0 < port < 65536:
                raise LinkError(f"--listen {url}: port {port} out of range 1..65535")
            return UdpLink(url, host, port, listen)
    if url.startswith("/") or url.upper().startswith("COM"):
        device, sep, baud_s = url.partition(",")
        baud = 115200
        if sep:
            try:
                baud = int(baud_s)
            except ValueError:
                raise LinkError(f"--listen {url}: baud rate {baud_s!r} is not a number") from None
            if baud <= 0:
                raise LinkError(f"--listen {url}: baud rate must be positive")
        return SerialLink(url, device, baud)
    raise LinkError(f"--listen {url}: expected udpin:HOST:PORT, udpout:HOST:PORT or a serial device "
                    f"/dev/NAME[,BAUD]")


# --------------------------------------------------------------------------------------------- server

class HilServer:
    """The plant served over MAVLink HIL (see the module docstring for the protocol).

    Parameters
    ----------
    auv : the vehicle model (``sitl.vehicle.DoubleHullAuv``: ``command_to_thrust(commands, out)``)
    link : ``UdpLink`` or ``SerialLink`` from ``open_link``
    config : ``HilConfig``
    x0 : initial state (12,), ``[u v w p q r x y z phi theta psi]``; None -> at rest at the origin
    sim : an integrator (``sitl.integrate.Rk4``-like: ``step(thrust_n)``, ``x``); None -> ``Rk4(auv, dt_s, x0)``
    perturb : ``sitl.perturb.PlantPerturbation`` applied once per control period in lockstep (current, thruster
        efficiency and failure); None (default) is the nominal plant
    sensors : a ``sitl.sensors.SensorSuite`` or None (None: ODOMETRY only, exactly as without sensors). With one,
        every physics step is sampled; lockstep sends the frames due by t_k in one datagram with ODOMETRY(t_k)
        (before it, so the autopilot has them when its tick runs; a retry re-sends the whole datagram and the
        autopilot drops the stamps it has seen); real time sends them after the physics step that made them.
    """

    def __init__(self, auv, link, config: HilConfig | None = None, x0=None, sim=None, perturb=None, sensors=None):
        self.auv = auv
        self.perturb = perturb
        self.link = link
        self.cfg = cfg = config or HilConfig()
        self.period_us, self.substeps, self.dt_s = physics_substeps(cfg.rate_hz, cfg.substeps)
        if sim is None:
            from sitl.integrate import Rk4
            sim = Rk4(auv, dt_s=self.dt_s, x0=None if x0 is None else np.asarray(x0, dtype=float))
        self.sim = sim
        self.counters = HilCounters()
        self.max_time_us = math.inf if not math.isfinite(cfg.max_time_s) else round(cfg.max_time_s * 1e6)

        self._mav = mavlink.MAVLink(link, srcSystem=cfg.sysid, srcComponent=cfg.compid)
        self._cmd = np.zeros(4)          # sanitized normalized commands, [-1, 1]
        self._thrust = np.zeros(4)       # N, what the model gets (zero while disarmed)
        self._framer = Framer(_RX_CAPACITY)   # keeps an incomplete frame of a stream link for the next read
        self._odo = FrameWriter(_ODO_ID, cfg.sysid, cfg.compid)
        self._init_odometry_frame()
        self._log_buf = bytearray(_LOG_RECORD.size)
        self._log = open(cfg.log_states, "wb") if cfg.log_states else None
        self.sensors = sensors
        self._bundle = bytearray()       # lockstep with sensors: the frames of t_k, then ODOMETRY(t_k)
        self._bundle_k = -1
        self._bundle_n = 0
        if sensors is not None:
            self._sub_us = [round((i + 1) * self.period_us / self.substeps) for i in range(self.substeps)]
            sensors.sample(0, self.sim.x, self.sim.thrust_n)

        self.k = 0                       # control step index; state time t_k = k * period_us
        self.t_us = 0
        self._last_t_us = -1             # lockstep: stamp of the last consumed reply
        self._last_cmd_us = -1           # real time: stamp of the latest applied command
        self._answered = False           # lockstep: the peer has replied at least once
        self._stop_reason = None
        self._last_progress = time.monotonic()
        self._reported_bad = 0
        self._cmd_wall = -math.inf       # real time: wall time of the latest command
        self._cmd_fresh = False
        self._peer_heard = -math.inf     # udpin: wall time of the current peer's latest valid frame
        now = time.monotonic()
        self._next_timer = now           # heartbeat / STATUSTEXT / silence report, 1 Hz wall time
        self._offer_due = now            # lockstep: when state(t_k) is (re-)sent
        self._offered_k = -1
        self._pace_s = self.period_us / 1e6 / cfg.speedup if cfg.speedup > 0.0 else 0.0
        self._pace_anchor_wall, self._pace_anchor_k = now, 0
        self._next_step = now + self.dt_s   # real time: wall time of the next physics step
        self._max_lag_s = max(0.1, 5 * self.dt_s)
        self._phys_i = 0
        self._sent_k = -1
        self._log_state()

    # ------------------------------------------------------------------ public
    def stop(self, reason: str = "stopped") -> None:
        """Ask ``run`` to return (safe from a signal handler)."""
        if self._stop_reason is None:
            self._stop_reason = reason

    @property
    def t_s(self) -> float:
        return self.t_us / 1e6

    def run(self) -> None:
        """Serve until ``stop()`` or the maximum simulation time; then close the state log."""
        poll = self.poll
        try:
            while self._stop_reason is None:
                poll(_STOP_POLL_S)
        finally:
            self.close_log()

    def poll(self, max_wait_s: float = 0.0) -> None:
        """One turn of the server: read what came (waiting up to ``max_wait_s`` at most), then due work.

        ``run`` calls it in a loop; a test can drive the server one exchange at a time with it.
        """
        if self.cfg.realtime:
            self._poll_realtime(max_wait_s)
        else:
            self._poll_lockstep(max_wait_s)

    def close_log(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None

    def summary(self) -> str:
        """One line: ``sitl: stopped at t=12.340 s, 617 steps, 3 retries, bad: 2 crc, ...``."""
        c = self.counters
        line = (f"sitl: {self._stop_reason or 'stopped'} at t={self.t_s:.3f} s, {c.steps} steps, "
                f"{c.retries} retries, bad: {c.bad_text()}; {c.other} other, {c.heartbeats} heartbeats")
        if self.cfg.realtime:
            line += f", {c.timeouts} timeouts, {c.slips} slips"
        if self.sensors is not None:
            n = self.sensors.counts
            line += (f"; sensors: {n['imu']} imu, {n['dvl']} dvl ({n['dvl_no_lock']} without lock), "
                     f"{n['gps_fix']}/{n['gps']} gps with a fix")
        return line

    # ------------------------------------------------------------------ lockstep
    def _poll_lockstep(self, max_wait_s: float) -> None:
        """Eq. (1) integrated only on the autopilot's word: state(t_k) out, reply(t_k) in, RK4 to t_k+1."""
        now = time.monotonic()
        wait = (self._offer_due if self._offer_due < self._next_timer else self._next_timer) - now
        n = self.link.read_into(self._framer.room(), max_wait_s if wait > max_wait_s else
                                (wait if wait > 0.0 else 0.0))
        if n:
            k_before = self.k
            self._parse(n)
            if self.k != k_before:               # the awaited reply came: integrated to t_k+1
                if self.t_us >= self.max_time_us:
                    self._send_state()           # the autopilot sees the final state once
                    self._stop_reason = "finished"
                    return
                pace_s = self._pace_s
                if pace_s > 0.0:                 # --speedup: state k no earlier than anchor + k T / speedup
                    now = time.monotonic()
                    due = self._pace_anchor_wall + (self.k - self._pace_anchor_k) * pace_s
                    if due < now - pace_s:       # more than a period late: resync, no burst
                        self._pace_anchor_wall, self._pace_anchor_k = now, self.k
                        due = now
                    self._offer_due = due
                else:
                    self._offer_due = 0.0
        now = time.monotonic()
        if now >= self._next_timer:
            self._next_timer = self._timers(now, self._next_timer)
        if now >= self._offer_due:
            if self.link.peer is not None:
                if self._offered_k == self.k and self._answered:
                    self.counters.retries += 1
                self._offered_k = self.k
                self._send_state()
            self._offer_due = now + self.cfg.retry_s

    def _on_controls_lockstep(self, t_us: int, c0: float, c1: float, c2: float, c3: float, mode: int) -> bool:
        if t_us != self.t_us:
            c = self.counters
            if t_us == self._last_t_us:
                c.dup += 1
            elif t_us < self.t_us:
                c.stale += 1
            else:
                c.future += 1
            return False
        self._apply_command(c0, c1, c2, c3, mode)
        sim, thrust = self.sim, self._thrust
        if self.perturb is not None:
            self.perturb.apply(self.t_us * 1e-6, self.period_us * 1e-6, self.auv, thrust)
        sensors = self.sensors
        if sensors is None:
            i = self.substeps
            while i:                      # thrust held over the control period (zero-order hold)
                sim.step(thrust)
                i -= 1
        else:
            t0 = self.t_us
            for dt_us in self._sub_us:
                sim.step(thrust)
                sensors.sample(t0 + dt_us, sim.x, sim.thrust_n)
        self._last_t_us = t_us
        self._answered = True
        self.k += 1
        self.t_us = self.k * self.period_us
        self.counters.steps += 1
        self._last_progress = time.monotonic()
        self._log_state()
        return True

    # ------------------------------------------------------------------ real time
    def _poll_realtime(self, max_wait_s: float) -> None:
        """Eq. (1) integrated against the wall clock at the physics step; ODOMETRY at the control rate."""
        now = time.monotonic()
        next_step = self._next_step
        if now < next_step:
            wait = (next_step if next_step < self._next_timer else self._next_timer) - now
            n = self.link.read_into(self._framer.room(), max_wait_s if wait > max_wait_s else
                                    (wait if wait > 0.0 else 0.0))
            if n:
                self._parse(n)
            now = time.monotonic()
        if now >= self._next_timer:
            self._next_timer = self._timers(now, self._next_timer)
        if now >= next_step:
            if now - next_step > self._max_lag_s:   # far behind the wall clock: resync instead of bursting
                self.counters.slips += 1
                next_step = now
            if self._cmd_fresh and now - self._cmd_wall > self.cfg.cmd_timeout_s:
                self._cmd_fresh = False              # the autopilot went quiet: zero thrust
                self.counters.timeouts += 1
                self._thrust.fill(0.0)
            self.sim.step(self._thrust)
            self._next_step = next_step + self.dt_s
            self._phys_i += 1
            sensors = self.sensors
            if sensors is not None:
                t_phys = self.k * self.period_us + self._sub_us[self._phys_i - 1]
                sensors.sample(t_phys, self.sim.x, self.sim.thrust_n)
                if self.link.peer is not None:
                    sensors.pending(t_phys, self._mav, self.link.write)
            if self._phys_i == self.substeps:
                self._phys_i = 0
                self.k += 1
                self.t_us = self.k * self.period_us
                self.counters.steps += 1
                self._log_state()
                if self.t_us >= self.max_time_us:
                    self._stop_reason = "finished"
        if self._sent_k != self.k and self.link.peer is not None:
            self._send_state()
            self._sent_k = self.k

    def _on_controls_realtime(self, t_us: int, c0: float, c1: float, c2: float, c3: float, mode: int) -> bool:
        if t_us < self._last_cmd_us:              # in real time the stamp only orders the commands
            self.counters.stale += 1
            return False
        self._last_cmd_us = t_us
        self._apply_command(c0, c1, c2, c3, mode)
        self._cmd_wall = self._last_progress = time.monotonic()
        self._cmd_fresh = True
        return True

    # ------------------------------------------------------------------ shared
    def _apply_command(self, c0: float, c1: float, c2: float, c3: float, mode: int) -> None:
        """Sanitize the four normalized commands (NaN/inf -> 0, clamp to [-1, 1]), then thrust or zero."""
        cmd = self._cmd
        cmd[0] = self._clean(c0)
        cmd[1] = self._clean(c1)
        cmd[2] = self._clean(c2)
        cmd[3] = self._clean(c3)
        self.counters.replies += 1
        if mode & _ARMED:
            self.auv.command_to_thrust(cmd, self._thrust)   # +1 -> 120 N, -1 -> -85 N
        else:
            self._thrust.fill(0.0)

    def _clean(self, c: float) -> float:
        if not (c - c == 0.0):                    # NaN or +-inf
            self.counters.nan += 1
            return 0.0
        if c > 1.0:
            self.counters.range += 1
            return 1.0
        if c < -1.0:
            self.counters.range += 1
            return -1.0
        return c

    def _timers(self, now: float, due: float) -> float:
        """1 Hz wall-time work: HEARTBEAT, a STATUSTEXT if bad input grew, the silence report."""
        link = self.link
        if link.peer is not None:
            self._heartbeat()
            bad = self.counters.bad_total()
            if bad != self._reported_bad:
                self._reported_bad = bad
                self._statustext(mavlink.MAV_SEVERITY_WARNING, self._bad_report())
        silent_s = now - self._last_progress
        if silent_s >= 1.0 and not self.cfg.quiet:
            if link.peer is None:
                msg = f"sitl: waiting for a peer on {link.url} (no valid MAVLink received yet)"
            elif self.cfg.realtime:
                msg = (f"sitl: no HIL_ACTUATOR_CONTROLS from {link.describe_peer()} for {silent_s:.1f} s "
                       f"(zero thrust)")
            else:
                msg = (f"sitl: waiting for HIL_ACTUATOR_CONTROLS time_usec={self.t_us} from "
                       f"{link.describe_peer()} ({silent_s:.1f} s silent)")
            print(msg, file=sys.stderr, flush=True)
        due += 1.0
        return due if due > now else now + 1.0

    def _set_peer(self, addr) -> None:
        previous = self.link.peer
        self.link.peer = addr
        self._peer_heard = time.monotonic()
        if previous is not None and not self.cfg.quiet:
            print(f"sitl: peer is now {addr[0]}:{addr[1]} (was {previous[0]}:{previous[1]})", file=sys.stderr,
                  flush=True)
        self._heartbeat()

    def _heartbeat(self) -> None:
        self._mav.heartbeat_send(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                 mavlink.MAV_STATE_ACTIVE)

    def _bad_report(self) -> str:
        c = self.counters
        parts = [f"{getattr(c, name)} {name}" for name in _BAD if getattr(c, name)]
        return "sitl bad input: " + ", ".join(parts)

    def _statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT, split into 50-byte chunks sharing an id when longer (MAVLink 2 chunking)."""
        data = text.encode("ascii", "replace")
        if len(data) <= 50:
            self._mav.statustext_send(severity, data)
            return
        self._text_id = getattr(self, "_text_id", 0) % 65535 + 1
        for seq, start in enumerate(range(0, len(data), 50)):
            self._mav.statustext_send(severity, data[start:start + 50], self._text_id, seq)
        if len(data) % 50 == 0:            # a full last chunk: an empty one terminates the text
            self._mav.statustext_send(severity, b"", self._text_id, len(data) // 50)

    def _init_odometry_frame(self) -> None:
        """The constant payload tail (NaN covariances, frames, estimator, quality) written once."""
        nan = math.nan
        _ODO_TAIL.pack_into(self._odo.frame, PAYLOAD_OFFSET + _ODO_HEAD.size, *([nan] * 42),
                            mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, 0,
                            mavlink.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)

    def _send_state(self) -> None:
        """ODOMETRY for state(t_k): LOCAL_NED pose, body FRD velocities and rates, time_usec = t_k."""
        x = self.sim.x
        qw, qx, qy, qz = odometry_quaternion(x.item(9), x.item(10), x.item(11))   # zyx Euler -> body->NED
        odo = self._odo
        try:
            _ODO_HEAD.pack_into(odo.frame, PAYLOAD_OFFSET, self.t_us, x.item(6), x.item(7), x.item(8),
                                qw, qx, qy, qz, x.item(0), x.item(1), x.item(2), x.item(3), x.item(4), x.item(5))
        except (OverflowError, struct.error):
            raise RuntimeError(f"plant state diverged at t={self.t_s:.3f} s: {x.tolist()}") from None
        mav = self._mav
        if self.sensors is not None and not self.cfg.realtime:
            b = self._bundle
            if self._bundle_k != self.k:     # a new state: the sensor frames due by t_k go first
                self._bundle_k = self.k
                del b[:]
                self.sensors.pending(self.t_us, mav, b.extend)
                self._bundle_n = len(b)
            else:
                del b[self._bundle_n:]
            seq = mav.seq
            mav.seq = (seq + 1) & 0xFF
            b.extend(odo.seal(seq))
            self.link.write(b)
            self.counters.offers += 1
            return
        seq = mav.seq
        mav.seq = (seq + 1) & 0xFF        # one sequence with pymavlink's HEARTBEAT and STATUSTEXT
        self.link.write(odo.seal(seq))
        self.counters.offers += 1

    def _log_state(self) -> None:
        if self._log is not None:
            x = self.sim.x
            _LOG_RECORD.pack_into(self._log_buf, 0, self.t_us, x.item(0), x.item(1), x.item(2), x.item(3),
                                  x.item(4), x.item(5), x.item(6), x.item(7), x.item(8), x.item(9),
                                  x.item(10), x.item(11))
            self._log.write(self._log_buf)

    def _parse(self, n: int) -> None:
        """Check and dispatch the frames in the bytes just read (a datagram, or more of a serial stream)."""
        fr = self._framer
        fr.commit(n)
        link = self.link
        c = self.counters
        addr = link.last_addr
        while True:
            msg_id = fr.next()
            if msg_id < 0:
                break
            if link.learns_peer:
                if addr == link.peer:
                    self._peer_heard = time.monotonic()
                elif link.peer is None or time.monotonic() - self._peer_heard > PEER_SILENCE_S:
                    self._set_peer(addr)          # udpin: the first valid MAVLink names the peer, and a
                                                  # new sender takes over a peer silent for a while
            if msg_id == _HIL_ID:
                pl = fr.payload                   # zero-padded: MAVLink 2 may have trimmed trailing zeros
                t_us, _flags, c0, c1, c2, c3 = _HIL_HEAD.unpack_from(pl, 0)
                if self.cfg.realtime:
                    ok = self._on_controls_realtime(t_us, c0, c1, c2, c3, pl[_HIL_MODE_OFFSET])
                else:
                    ok = self._on_controls_lockstep(t_us, c0, c1, c2, c3, pl[_HIL_MODE_OFFSET])
                if ok and link.learns_peer and addr != link.peer:
                    self._set_peer(addr)          # an accepted reply: follow that autopilot at once
            elif msg_id == _HEARTBEAT_ID:
                c.heartbeats += 1
            else:
                c.other += 1
        if not link.stream:
            fr.discard_partial()                  # a datagram cut short is junk; a stream keeps it for more
        c.crc = fr.crc
        c.garbage = fr.garbage
        c.unknown = fr.unknown
