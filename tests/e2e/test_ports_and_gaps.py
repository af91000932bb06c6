"""Two listeners on one port: a UDP port already taken is a one-line error (exit 2) for ``auv-gcs``, the autopilot
and ``auv-sim --no-mission``, and the port a program listens on is refused to the next one even when that one asks
for SO_REUSEADDR (as pymavlink does). ``auv-gcs plot`` draws a gap in a log as a gap, and says so."""
from __future__ import annotations

import signal
import socket
import subprocess

import numpy as np
import pytest

import gcs  # noqa: F401
from pymavlink import mavutil

from gcs.tlog import Recorder
from tests.conftest import PYTHON, free_udp_port, wait_until

pytestmark = pytest.mark.e2e
mavlink = mavutil.mavlink


def _one_line(r: subprocess.CompletedProcess, code: int = 2) -> str:
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def _reuse_bind(port: int) -> OSError | None:
    """Bind 127.0.0.1:port as pymavlink does (SO_REUSEADDR); the error, or None when it bound."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind(("127.0.0.1", port))
        return None
    except OSError as e:
        return e
    finally:
        s.close()


def test_auv_gcs_log_beside_a_listener_on_its_port(spawn, tmp_path):
    port = free_udp_port()
    first = spawn([PYTHON, "-m", "gcs", "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "60", "log",
                   "--out", str(tmp_path / "first.tlog")], name="auv-gcs-log")
    assert wait_until(lambda: _reuse_bind(port) is not None or not first.alive(), 30), first.output()
    assert first.alive(), first.output()      # it holds the port: a pymavlink-style bind is refused
    tlog = tmp_path / "second.tlog"
    r = subprocess.run([PYTHON, "-m", "gcs", "--connect", f"udpin:127.0.0.1:{port}", "log", "--out", str(tlog)],
                       capture_output=True, text=True, timeout=60)
    assert _one_line(r) == (f"auv-gcs: error: --connect: udpin:127.0.0.1:{port}: UDP port {port} is already in "
                            f"use (another ground station, logger or vehicle listens there)")
    assert not tlog.exists()


def test_a_port_held_by_another_program_is_refused(tmp_path):
    port = free_udp_port()
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)     # QGroundControl, MAVProxy, pymavlink
    other.bind(("0.0.0.0", port))
    try:
        r = subprocess.run([PYTHON, "-m", "gcs", "--connect", f"udpin:127.0.0.1:{port}", "arm"],
                           capture_output=True, text=True, timeout=60)
        assert _one_line(r).endswith(f"UDP port {port} is already in use (another ground station, logger or "
                                     f"vehicle listens there)")
        r = subprocess.run([PYTHON, "-m", "firmware_py", "--gcs", f"udpin:127.0.0.1:{port}", "--sim",
                            f"udpout:127.0.0.1:{free_udp_port()}"], capture_output=True, text=True, timeout=60)
        assert _one_line(r) == (f"auv-firmware: error: --gcs: udpin:127.0.0.1:{port}: UDP port {port} is already "
                                f"in use (another ground station, logger or vehicle listens there)")
        r = subprocess.run([PYTHON, "-m", "firmware_py", "--sim", f"udpin:127.0.0.1:{port}", "--gcs",
                            f"udpout:127.0.0.1:{free_udp_port()}"], capture_output=True, text=True, timeout=60)
        assert "UDP port" in _one_line(r) and "already in use" in r.stderr
    finally:
        other.close()


def test_a_second_no_mission_vehicle_on_one_port_is_refused(spawn, tmp_path):
    port = free_udp_port()
    first = spawn([PYTHON, "-m", "gcs.sim", "--no-mission", "--gcs-port", str(port), "--out", str(tmp_path / "a")],
                  name="auv-sim-1")
    assert wait_until(lambda: "vehicle started" in first.output() or not first.alive(), 60), first.output()
    r = subprocess.run([PYTHON, "-m", "gcs.sim", "--no-mission", "--gcs-port", str(port), "--out",
                        str(tmp_path / "b")], capture_output=True, text=True, timeout=60)
    assert _one_line(r) == (f"auv-sim: error: --gcs-port {port}: UDP port {port} is already in use by another "
                            f"auv-sim --no-mission vehicle (stop it, or choose another --gcs-port)")
    assert "started sitl" not in r.stdout and not (tmp_path / "b").exists()
    assert first.alive()
    assert first.stop(signal.SIGTERM) == 0      # its normal end, as Ctrl-C (it used to be 143)


def _gap_log(path, gap_from_s: float = 20.0, gap_to_s: float = 50.0):
    """A log of 10 Hz positions along north, 0..70 s of vehicle time, none between the two times."""
    veh = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    rec = Recorder(path)
    hb = mavlink.MAVLink_heartbeat_message(12, 3, 129, 3, 4, 3)
    hb.pack(veh)
    rec.on_message(hb)
    for t in np.arange(0.0, 70.0, 0.1):
        if gap_from_s < t < gap_to_s:
            continue
        m = mavlink.MAVLink_local_position_ned_message(int(round(t * 1000)), 0.5 * t, 0.0, 2.0, 0.5, 0.0, 0.0)
        m.pack(veh)
        rec.on_message(m)
    rec.close()


def test_plot_draws_a_gap_as_a_gap(tmp_path):
    from gcs.plot import _broken, gaps
    from gcs.summary import load_flight
    tlog = tmp_path / "gap.tlog"
    _gap_log(tlog)
    fl = load_flight(tlog)
    assert gaps(fl.t) == [(pytest.approx(20.0), pytest.approx(50.0))]
    t, p = _broken(fl.t, fl.pos)                       # what plot_flights draws
    nan = np.flatnonzero(np.isnan(t))
    assert len(nan) == 1 and t[nan[0] - 1] == pytest.approx(20.0) and t[nan[0] + 1] == pytest.approx(50.0)
    assert np.isnan(p[nan[0]]).all()
    assert not len(gaps(fl.t[fl.t <= 20.0]))          # 10 Hz samples: no gap
    png = tmp_path / "fig.png"
    r = subprocess.run([PYTHON, "-m", "gcs", "plot", str(tlog), "--out", str(png)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert f"{tlog}: no samples for 30.0 s (vehicle time 20.0 to 50.0 s; a gap is over 1.0 s): drawn as a gap" \
        in r.stdout.splitlines(), r.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_tcp_port_already_listened_on_is_a_one_line_error():
    other = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    other.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    other.bind(("127.0.0.1", 0))
    other.listen()
    port = other.getsockname()[1]
    try:
        r = subprocess.run([PYTHON, "-m", "gcs", "--connect", f"tcpin:127.0.0.1:{port}", "arm"],
                           capture_output=True, text=True, timeout=60)
        assert _one_line(r) == f"auv-gcs: error: cannot open tcpin:127.0.0.1:{port}: Address already in use"
        r = subprocess.run([PYTHON, "-m", "firmware_py", "--gcs", f"tcpin:127.0.0.1:{port}", "--sim",
                            f"udpout:127.0.0.1:{free_udp_port()}"], capture_output=True, text=True, timeout=60)
        assert _one_line(r).startswith(f"auv-firmware: error: --gcs tcpin:127.0.0.1:{port}: cannot open: ")
        assert "Address already in use" in r.stderr
    finally:
        other.close()
