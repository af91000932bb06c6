"""``python -m sitl`` in lockstep, driven by a minimal pymavlink autopilot: motion, retries, stamps, stop."""
from __future__ import annotations

import math
import os
import select
import signal
import time
import tty

import numpy as np
import pytest

from sitl.hil import read_state_log
from tests.conftest import PYTHON
from tests.sitl.test_hil_support import (PERIOD_US, Autopilot, log_text, mavlink, sitl_args,
                                         stop_and_summary, summary_line)

FORWARD = [1.0, 1.0, 0.0, 0.0]
ZERO = [0.0, 0.0, 0.0, 0.0]


def _yaw(odo) -> float:
    qw, qx, qy, qz = odo.q
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _pitch(odo) -> float:
    qw, qx, qy, qz = odo.q
    return math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx))))


def test_full_forward_thrust_moves_north_and_disarmed_thrust_does_nothing(spawn, udp_port):
    proc = spawn(sitl_args(udp_port), name="sitl")
    ap = Autopilot(udp_port)
    try:
        disarmed = ap.fly(25, FORWARD, armed=False)
        assert [s.time_usec for s in disarmed] == [k * PERIOD_US for k in range(26)]
        assert abs(disarmed[-1].x) < 1e-3 and abs(disarmed[-1].vx) < 1e-3   # thrust only while armed
        armed = ap.fly(50, FORWARD, armed=True, odo=disarmed[-1])
    finally:
        ap.close()
    u = [s.vx for s in armed]
    assert all(b > a for a, b in zip(u, u[1:10]))          # full thrust accelerates from rest
    assert armed[-1].vx > 0.3                               # 1 s of 240 N
    assert armed[-1].x > 0.1 and abs(armed[-1].y) < 1e-3    # heading north: x grows, y stays
    assert abs(_yaw(armed[-1])) < 1e-3                      # equal thrust: no turn
    assert armed[-1].time_usec == 75 * PERIOD_US
    assert " 75 steps, " in stop_and_summary(proc)


def _fly_fresh(spawn, port, n, controls, *extra):
    proc = spawn(sitl_args(port, *extra), name="sitl")
    ap = Autopilot(port)
    try:
        return ap.fly(n, controls)
    finally:
        ap.close()
        proc.stop()


def test_channel_order_and_signs(spawn, udp_port):
    """controls[0] port > [1] starboard turns to starboard (psi grows); [2]+[3] push down; aft > fore pitches up."""
    turn = _fly_fresh(spawn, udp_port, 50, [1.0, 0.0, 0.0, 0.0])[-1]
    assert turn.yawspeed > 0.0 and _yaw(turn) > 0.01        # tau6 = b (T0 - T1) > 0: bow to starboard
    dive = _fly_fresh(spawn, udp_port, 50, [0.0, 0.0, 1.0, 1.0])
    assert dive[-1].vz > 0.0 and dive[-1].z > dive[0].z + 0.05   # tau3 = T2 + T3 > 0: down
    pitch = _fly_fresh(spawn, udp_port, 10, [0.0, 0.0, 0.0, 1.0], "--depth", "10")[-1]
    assert pitch.pitchspeed > 0.0 and _pitch(pitch) > 0.0   # tau5 = a (T3 - T2) > 0: nose up


def _fly_logged(spawn, port, log, n, drop_at=(), replies=None):
    """Fly n steps with a logged plant; skip the first offer of each state in drop_at. Returns (states, gaps)."""
    proc = spawn(sitl_args(port, "--log-states", str(log), "--retry-ms", "20"), name="sitl")
    ap = Autopilot(port)
    gaps = {}
    try:
        odo = ap.connect()
        states = [odo]
        for k in range(n):
            controls = replies(k) if replies else [0.8, 0.3, 0.5, -0.2]
            if k in drop_at:                    # this reply is "lost": wait for the state to come again
                t_first = time.monotonic()
                again = ap.recv_type("ODOMETRY", 5.0)
                assert again is not None and again.time_usec == odo.time_usec
                gaps[k] = time.monotonic() - t_first
                assert (again.x, again.vx, again.q) == (odo.x, odo.vx, odo.q)   # the same state re-sent
            odo = ap.step(odo, controls)
            states.append(odo)
    finally:
        ap.close()
    return states, gaps, stop_and_summary(proc)


def test_a_dropped_reply_is_resent_and_the_trajectory_is_bit_identical(spawn, udp_port, tmp_path):
    clean, _, _ = _fly_logged(spawn, udp_port, tmp_path / "clean.bin", 60)
    lossy, gaps, summary = _fly_logged(spawn, udp_port, tmp_path / "lossy.bin", 60, drop_at=(0, 10, 37))
    a = (tmp_path / "clean.bin").read_bytes()
    b = (tmp_path / "lossy.bin").read_bytes()
    assert len(a) == 61 * 104 and a == b                    # every state bit for bit
    assert [(s.time_usec, s.x, s.vx, s.z) for s in clean] == [(s.time_usec, s.x, s.vx, s.z) for s in lossy]
    retries = int(summary.split(" retries")[0].rsplit(" ", 1)[1])
    assert retries >= 2                                    # k = 10 and 37 (k = 0 precedes the first reply)
    assert all(g >= 0.012 for g in gaps.values()), gaps    # re-sent after the retry interval, not at once
    log = read_state_log(tmp_path / "lossy.bin")
    assert list(log["t_us"]) == [k * PERIOD_US for k in range(61)]
    assert np.all(np.diff(log["x"][:, 6]) > 0.0)           # moving north all along


def test_stale_duplicate_and_future_stamps_are_counted_and_ignored(spawn, udp_port, tmp_path):
    ref, _, _ = _fly_logged(spawn, udp_port, tmp_path / "ref.bin", 6)
    proc = spawn(sitl_args(udp_port, "--log-states", str(tmp_path / "noisy.bin")), name="sitl")
    ap = Autopilot(udp_port)
    try:
        odo = ap.connect()
        for k in range(6):
            if k == 3:                              # awaiting t3; t2 was consumed last
                ap.reply(2 * PERIOD_US, [-1.0, -1.0, -1.0, -1.0])     # duplicate of the last reply
                ap.reply(0, [-1.0, -1.0, -1.0, -1.0])                 # stale
                ap.reply(9 * PERIOD_US, [-1.0, -1.0, -1.0, -1.0])     # a stamp never offered
            odo = ap.step(odo, [0.8, 0.3, 0.5, -0.2])
    finally:
        ap.close()
    summary = stop_and_summary(proc)
    assert "1 stale, 1 dup, 1 future" in summary, summary
    assert " 6 steps, " in summary
    assert (tmp_path / "noisy.bin").read_bytes() == (tmp_path / "ref.bin").read_bytes()
    assert (odo.time_usec, odo.x, odo.vx) == (ref[-1].time_usec, ref[-1].x, ref[-1].vx)


def test_max_time_ends_the_run_with_a_summary(spawn, udp_port):
    proc = spawn(sitl_args(udp_port, "--max-time", "0.5", "--cpu", "4095"), name="sitl")   # no such CPU: unpinned
    ap = Autopilot(udp_port)
    try:
        odo = ap.connect()
        for _ in range(25):
            odo = ap.step(odo, FORWARD)
        assert odo.time_usec == 500_000               # the final state is sent once
        assert proc.popen.wait(10) == 0               # and the plant ends on its own
    finally:
        ap.close()
    line = summary_line(log_text(proc))
    assert line.startswith("sitl: finished at t=0.500 s, 25 steps, ")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_ends_the_run_cleanly_with_one_summary_line(spawn, udp_port, sig):
    proc = spawn(sitl_args(udp_port, "--cpu", "0"), name="sitl")
    ap = Autopilot(udp_port)
    try:
        ap.fly(10, FORWARD)
    finally:
        ap.close()
    line = stop_and_summary(proc, sig)
    assert line.startswith(f"sitl: stopped by {sig.name} at t=0.200 s, 10 steps, ")
    assert "bad: 0 crc, 0 garbage, 0 unknown, 0 nan, 0 range, 0 stale, 0 dup, 0 future; 0 other" in line
    assert "Traceback" not in log_text(proc)


@pytest.mark.timing
def test_speedup_caps_the_pace(spawn, udp_port):
    """--speedup 2: 1 s of simulation takes at least about 0.5 s of wall time (loose bounds)."""
    proc = spawn(sitl_args(udp_port, "--speedup", "2"), name="sitl")
    ap = Autopilot(udp_port)
    try:
        odo = ap.fly(2, ZERO)[-1]
        t0 = time.monotonic()
        ap.fly(50, ZERO, odo=odo)
        wall = time.monotonic() - t0
    finally:
        ap.close()
    assert 0.45 <= wall < 5.0, wall
    proc.stop()


def test_the_plant_follows_an_autopilot_that_restarts_on_a_new_port(spawn, udp_port):
    """A restarted autopilot (new port) gets the awaited state once the old one is silent; a reply takes over at once."""
    proc = spawn(sitl_args(udp_port), name="sitl")
    first, second, third = Autopilot(udp_port), Autopilot(udp_port), Autopilot(udp_port)
    try:
        odo = first.fly(3, FORWARD)[-1]
        first.close()                                   # the autopilot dies; a new one says hello
        again = second.connect()                        # offered after PEER_SILENCE_S (1 s) of silence
        assert again.time_usec == odo.time_usec == 3 * PERIOD_US
        odo = second.fly(3, FORWARD, odo=again)[-1]
        third.reply(odo.time_usec, FORWARD)             # an accepted reply moves the link immediately
        nxt = third.recv_type("ODOMETRY", 5.0)
        assert nxt is not None and nxt.time_usec == 7 * PERIOD_US
    finally:
        second.close()
        third.close()
    assert " 7 steps, " in stop_and_summary(proc)
    assert "sitl: peer is now 127.0.0.1:" in log_text(proc)


def test_current_drifts_the_unpowered_vehicle(spawn, udp_port):
    proc = spawn(sitl_args(udp_port, "--current", "0,0.5,0"), name="sitl")
    ap = Autopilot(udp_port)
    try:
        end = ap.fly(150, ZERO, armed=False)[-1]
    finally:
        ap.close()
    assert end.y > 0.05 and abs(end.x) < 0.5 * end.y     # a current toward the east carries it east
    proc.stop()


def test_serial_link_over_a_pseudo_terminal(spawn):
    """``--listen /dev/pts/N``: the same lockstep over a byte stream (frames may arrive split)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    path = os.ttyname(slave)
    try:
        proc = spawn([PYTHON, "-m", "sitl", "--listen", f"{path},115200"], name="sitl")
        rx = mavlink.MAVLink(None)
        mav = mavlink.MAVLink(None, 1, 1)

        def next_state(after_us: int, timeout_s: float = 10.0):
            end = time.monotonic() + timeout_s
            while time.monotonic() < end:
                r, _, _ = select.select([master], [], [], 0.2)
                if not r:
                    continue
                for m in rx.parse_buffer(os.read(master, 4096)) or ():
                    if m.get_type() == "ODOMETRY" and m.time_usec > after_us:
                        return m
            raise AssertionError("no ODOMETRY over the pseudo-terminal")

        odo = next_state(-1)
        assert odo.time_usec == 0
        for k in range(5):
            frame = mavlink.MAVLink_hil_actuator_controls_message(odo.time_usec, FORWARD + [0.0] * 12,
                                                                  128, 1).pack(mav)
            mav.seq += 1
            os.write(master, frame[:7])              # a frame split over two writes
            os.write(master, frame[7:])
            odo = next_state(odo.time_usec)
            assert odo.time_usec == (k + 1) * PERIOD_US
        assert odo.vx > 0.0
        line = stop_and_summary(proc)
        assert " 5 steps, " in line and "bad: 0 crc, 0 garbage" in line
    finally:
        os.close(master)
        os.close(slave)
