"""A minimal lockstep autopilot for the HIL process tests, and the tests of the wire format it sees.

``Autopilot`` is what the other ``test_hil_*`` files drive ``python -m sitl`` with: a UDP socket, pymavlink
to decode every frame the plant sends (so its CRC, sequence numbers and fields are checked by an independent
implementation) and to encode the replies.
"""
from __future__ import annotations

import math
import signal
import socket
import time

import pytest

from tests.conftest import PYTHON

from pymavlink.dialects.v20 import common as mavlink   # noqa: E402  (conftest set MAVLINK20 first)

ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
LOCKSTEP = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
PERIOD_US = 20_000            # the default 50 Hz


def sitl_args(port: int, *extra: str) -> list[str]:
    return [PYTHON, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{port}", *extra]


class Autopilot:
    """Plays the autopilot's side of the plant link over UDP (udpout to the plant's udpin port)."""

    def __init__(self, port: int, sysid: int = 1, compid: int = mavlink.MAV_COMP_ID_AUTOPILOT1):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.server = ("127.0.0.1", port)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True
        self.received: list = []          # every message decoded from the plant, in order
        self.bad_frames = 0               # frames from the plant that pymavlink rejected
        self._pending: list = []          # decoded, not yet returned by recv()

    def close(self) -> None:
        self.sock.close()

    # -- sending
    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.server)

    def send(self, msg, force_mavlink1: bool = False) -> None:
        self.send_raw(msg.pack(self.mav, force_mavlink1=force_mavlink1))
        self.mav.seq = (self.mav.seq + 1) & 0xFF

    def hello(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC,
                                                    0, 0, mavlink.MAV_STATE_ACTIVE, 3))

    def controls_msg(self, t_us: int, controls, armed: bool = True):
        c = [float(v) for v in controls] + [0.0] * (16 - len(controls))
        return mavlink.MAVLink_hil_actuator_controls_message(t_us, c, ARMED if armed else 0, LOCKSTEP)

    def reply(self, t_us: int, controls, armed: bool = True) -> None:
        self.send(self.controls_msg(t_us, controls, armed))

    # -- receiving
    def recv(self, timeout_s: float):
        """The next message from the plant, or None after ``timeout_s``."""
        if self._pending:                 # a datagram may carry several frames (the sensors before ODOMETRY)
            return self._pending.pop(0)
        end = time.monotonic() + timeout_s
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(4096)
            except socket.timeout:
                return None
            for msg in self.rx.parse_buffer(data) or ():
                if msg.get_type() == "BAD_DATA":
                    self.bad_frames += 1
                    continue
                self.received.append(msg)
                self._pending.append(msg)
            if self._pending:
                return self._pending.pop(0)

    def recv_type(self, name: str, timeout_s: float):
        end = time.monotonic() + timeout_s
        while True:
            msg = self.recv(max(0.0, end - time.monotonic()))
            if msg is None or msg.get_type() == name:
                return msg

    def connect(self, timeout_s: float = 10.0):
        """Say hello until the plant offers its state; returns that first ODOMETRY."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.hello()
            msg = self.recv_type("ODOMETRY", 0.2)
            if msg is not None:
                return msg
        raise AssertionError(f"no ODOMETRY from the plant on port {self.server[1]} within {timeout_s} s")

    def step(self, odo, controls, armed: bool = True, timeout_s: float = 5.0):
        """Answer ``odo`` and return the next new state (a later stamp); re-offers of ``odo`` are skipped."""
        self.reply(odo.time_usec, controls, armed)
        end = time.monotonic() + timeout_s
        while True:
            msg = self.recv_type("ODOMETRY", max(0.0, end - time.monotonic()))
            assert msg is not None, f"no state after the reply to time_usec={odo.time_usec}"
            if msg.time_usec != odo.time_usec:
                return msg

    def fly(self, n: int, controls, armed: bool = True, odo=None):
        """Lockstep for ``n`` steps from ``odo`` (or a fresh connection); returns the ``n + 1`` states."""
        odo = odo if odo is not None else self.connect()
        states = [odo]
        for _ in range(n):
            odo = self.step(odo, controls, armed)
            states.append(odo)
        return states


@pytest.fixture
def autopilot(udp_port):
    ap = Autopilot(udp_port)
    yield ap
    ap.close()


def summary_line(text: str) -> str:
    lines = [ln for ln in text.splitlines() if ln.startswith("sitl: ") and " at t=" in ln]
    assert len(lines) == 1, f"expected one summary line in:\n{text}"
    return lines[0]


def stop_and_summary(proc, sig=signal.SIGINT) -> str:
    """Stop the plant by PID with ``sig``; it must exit 0 with one summary line. Returns that line."""
    rc = proc.stop(sig)
    out = log_text(proc)
    assert rc == 0, out
    return summary_line(out)


def log_text(proc) -> str:
    """Everything the process wrote (stdout and stderr), also after ``stop()`` closed the log."""
    return proc.log_path.read_text(errors="replace")


# --------------------------------------------------------------------------------------------- tests

def test_odometry_frames_follow_the_conventions(spawn, udp_port, autopilot):
    """ODOMETRY decodes with pymavlink (CRC, MAVLink 2), LOCAL_NED/BODY_FRD, stamps = k * 20 ms, q of the heading."""
    proc = spawn(sitl_args(udp_port, "--north", "3", "--east", "-4", "--depth", "5", "--heading-deg", "90"),
                 name="sitl")
    states = autopilot.fly(5, [0.0, 0.0, 0.0, 0.0], armed=False)
    first = states[0]
    assert first.get_srcSystem() == 1 and first.get_srcComponent() == mavlink.MAV_COMP_ID_PERIPHERAL
    assert first.get_header().mlen == 233              # full payload: MAVLink 2 frame, nothing truncated
    assert first.frame_id == mavlink.MAV_FRAME_LOCAL_NED
    assert first.child_frame_id == mavlink.MAV_FRAME_BODY_FRD
    assert first.estimator_type == mavlink.MAV_ESTIMATOR_TYPE_AUTOPILOT and first.quality == 100
    assert all(math.isnan(v) for v in first.pose_covariance + first.velocity_covariance)
    assert (first.x, first.y) == (3.0, -4.0)
    assert first.z == pytest.approx(5.0, abs=1e-6)
    qw, qx, qy, qz = first.q
    assert (qw, qz) == (pytest.approx(math.sqrt(0.5), abs=1e-6), pytest.approx(math.sqrt(0.5), abs=1e-6))
    assert abs(qx) < 1e-6 and abs(qy) < 1e-6
    assert [s.time_usec for s in states] == [k * PERIOD_US for k in range(6)]
    # one sequence counter for every frame the plant sends, ODOMETRY and HEARTBEAT alike
    seqs = [m.get_seq() for m in autopilot.received]
    assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:])), seqs
    assert autopilot.bad_frames == 0
    proc.stop()


def test_heartbeat_and_initial_state_offered_until_the_first_reply(spawn, udp_port, autopilot):
    """A silent autopilot still gets a 1 Hz HEARTBEAT (wall time) and the initial state, re-offered."""
    proc = spawn(sitl_args(udp_port, "--retry-ms", "20"), name="sitl")
    autopilot.connect()
    t0 = time.monotonic()
    beats, offers = [], []
    while time.monotonic() - t0 < 2.3:
        msg = autopilot.recv(0.5)
        if msg is None:
            continue
        if msg.get_type() == "HEARTBEAT":
            beats.append(time.monotonic())
            assert msg.type == mavlink.MAV_TYPE_SUBMARINE and msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID
        elif msg.get_type() == "ODOMETRY":
            offers.append(msg.time_usec)
    assert 2 <= len(beats) <= 4, beats                     # 1 Hz
    assert len(offers) > 20 and set(offers) == {0}         # the initial state, again and again
    out = stop_and_summary(proc)
    assert " 0 steps, 0 retries" in out                    # offers before the first reply are no retries
    assert "waiting for HIL_ACTUATOR_CONTROLS time_usec=0" in log_text(proc)


def test_udpout_sends_to_a_fixed_peer(spawn):
    """``--listen udpout:HOST:PORT``: the plant offers its state to that address without hearing first."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(10.0)
    try:
        port = sock.getsockname()[1]
        proc = spawn([PYTHON, "-m", "sitl", "--listen", f"udpout:127.0.0.1:{port}"], name="sitl")
        rx = mavlink.MAVLink(None)
        got = None
        while got is None:
            data, addr = sock.recvfrom(4096)
            got = next((m for m in rx.parse_buffer(data) or () if m.get_type() == "ODOMETRY"), None)
        assert got.time_usec == 0
        mav = mavlink.MAVLink(None, 1, 1)
        sock.sendto(mavlink.MAVLink_hil_actuator_controls_message(0, [0.0] * 16, 0, LOCKSTEP).pack(mav), addr)
        nxt = None
        while nxt is None or nxt.time_usec == 0:
            data, _ = sock.recvfrom(4096)
            nxt = next((m for m in rx.parse_buffer(data) or () if m.get_type() == "ODOMETRY"), nxt)
        assert nxt.time_usec == PERIOD_US
        proc.stop()
    finally:
        sock.close()
