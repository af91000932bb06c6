"""``python -m sitl --realtime``: wall-clock integration, latest command applied, timeout to zero thrust."""
from __future__ import annotations

import time

import pytest

from tests.sitl.test_hil_support import Autopilot, log_text, sitl_args, stop_and_summary

pytestmark = pytest.mark.timing


def test_realtime_follows_the_wall_clock_and_zeroes_thrust_after_the_command_timeout(spawn, udp_port):
    proc = spawn(sitl_args(udp_port, "--realtime", "--cmd-timeout-ms", "300"), name="sitl")
    ap = Autopilot(udp_port)
    try:
        first = ap.connect()
        # 1 s of commands: answer every state with full forward thrust
        t0, s0 = time.monotonic(), first.time_usec
        odo, n_states = first, 0
        while time.monotonic() - t0 < 1.0:
            msg = ap.recv_type("ODOMETRY", 1.0)
            assert msg is not None
            assert msg.time_usec > odo.time_usec          # real time: every state is new
            odo, n_states = msg, n_states + 1
            ap.reply(odo.time_usec, [1.0, 1.0, 0.0, 0.0])
        wall = time.monotonic() - t0
        sim = (odo.time_usec - s0) / 1e6
        assert 0.7 < sim / wall < 1.3, (sim, wall)        # integrates against the wall clock
        assert 30 <= n_states / wall <= 70, n_states      # ODOMETRY at the 50 Hz control rate
        u_powered = odo.vx
        assert u_powered > 0.2
        ap.reply(odo.time_usec - 100_000, [1.0, 1.0, 0.0, 0.0])   # older than the last command: stale
        # then silence: after 0.3 s the plant zeroes the thrust and the vehicle slows down
        t_quiet = time.monotonic()
        peak, last = u_powered, odo
        while time.monotonic() - t_quiet < 2.1:              # long enough for a 1 Hz silence report
            msg = ap.recv_type("ODOMETRY", 1.0)
            assert msg is not None                        # the plant keeps time without the autopilot
            last = msg
            peak = max(peak, msg.vx)
        assert last.vx < peak                             # decelerating: no thrust any more
    finally:
        ap.close()
    line = stop_and_summary(proc)
    assert ", 1 timeouts, " in line, line
    assert "1 stale" in line
    assert "no HIL_ACTUATOR_CONTROLS from" in log_text(proc)


def test_realtime_runs_without_any_autopilot(spawn, udp_port):
    """No peer at all: it integrates (zero thrust) and ends at --max-time, reporting that it waited."""
    proc = spawn(sitl_args(udp_port, "--realtime", "--max-time", "1.2"), name="sitl")
    assert proc.popen.wait(10) == 0
    out = log_text(proc)
    assert "sitl: finished at t=1.200 s, 60 steps, " in out
    assert "waiting for a peer on udpin:127.0.0.1:" in out
