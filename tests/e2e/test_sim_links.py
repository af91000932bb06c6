"""``auv-sim --no-mission`` with its default links (UDP out to the ground-station port, a TCP server) and one
more ``--out URL``: three ground stations see the vehicle at once, and what one commands the others see."""
from __future__ import annotations

import socket
import time

import pytest

import gcs  # noqa: F401
from pymavlink import mavutil

from tests.conftest import PYTHON, free_udp_port

pytestmark = pytest.mark.e2e


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _heartbeat(conn, timeout_s: float, cond=lambda m: True):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if m is not None and m.get_srcSystem() == 1 and cond(m):
            return m
    return None


def test_no_mission_serves_udp_tcp_and_an_out_link_at_once(spawn, tmp_path):
    udp, tcp, out = free_udp_port(), _free_tcp_port(), free_udp_port()
    qgc = mavutil.mavlink_connection(f"udpin:127.0.0.1:{udp}", source_system=255, dialect="common")
    extra = mavutil.mavlink_connection(f"udpin:127.0.0.1:{out}", source_system=254, dialect="common")
    p = spawn([PYTHON, "-m", "gcs.sim", "--no-mission", "--gcs-port", str(udp), "--tcp-port", str(tcp),
               "--out", f"udpout:127.0.0.1:{out}", "--out", str(tmp_path / "v")], name="auv-sim")
    tcp_gcs = None
    try:
        assert _heartbeat(qgc, 60) is not None, p.output()[-2000:]
        assert _heartbeat(extra, 10) is not None
        tcp_gcs = mavutil.mavlink_connection(f"tcp:127.0.0.1:{tcp}", source_system=253, dialect="common")
        assert _heartbeat(tcp_gcs, 10) is not None
        assert f"tcpin:127.0.0.1:{tcp}" in p.output() and f"udpout:127.0.0.1:{out}" in p.output()
        # a mode change from the TCP station is seen on the two UDP links
        tcp_gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 16, 0, 0, 0, 0, 0)  # POSHOLD
        for conn in (qgc, extra):
            assert _heartbeat(conn, 10, lambda m: m.custom_mode == 16) is not None
        assert p.alive()
        assert p.stop() == 0
    finally:
        for conn in (qgc, extra, tcp_gcs):
            if conn is not None:
                conn.close()
