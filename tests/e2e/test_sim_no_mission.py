"""``auv-sim --no-mission``: the vehicle comes up for an external ground station, in lockstep at real-time
pace unless told otherwise; a listener on the ground-station port sees the vehicle clock against the wall."""
from __future__ import annotations

import time

import pytest

import gcs  # noqa: F401
from pymavlink import mavutil

from tests.conftest import PYTHON, free_udp_port

pytestmark = pytest.mark.e2e


def _pace(spawn, tmp_path, *extra: str, window_s: float = 3.0) -> float:
    """Vehicle seconds per wall second seen on the ground-station link over ``window_s``."""
    port = free_udp_port()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    try:
        p = spawn([PYTHON, "-m", "gcs.sim", "--no-mission", "--gcs-port", str(port), "--tcp-port", "0", "--out", str(tmp_path / "v"),
                   *extra], name="auv-sim")
        first = conn.recv_match(type="SYSTEM_TIME", blocking=True, timeout=30)
        assert first is not None, p.output()[-2000:]
        w0, v0 = time.monotonic(), first.time_boot_ms
        last = first
        while time.monotonic() - w0 < window_s:
            m = conn.recv_match(type="SYSTEM_TIME", blocking=True, timeout=5)
            assert m is not None, p.output()[-2000:]
            last = m
        pace = (last.time_boot_ms - v0) / 1000.0 / (time.monotonic() - w0)
        assert p.alive(), p.output()[-2000:]
        assert p.stop() == 0
        return pace
    finally:
        conn.close()


def test_no_mission_runs_at_real_time_pace(spawn, tmp_path):
    pace = _pace(spawn, tmp_path)
    assert 0.5 < pace < 1.5, pace


def test_no_mission_with_speedup_0_runs_as_fast_as_it_can(spawn, tmp_path):
    pace = _pace(spawn, tmp_path, "--speedup", "0")
    assert pace > 3.0, pace
