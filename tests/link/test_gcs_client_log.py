"""``auv-gcs log``: every frame a vehicle sent before SIGTERM is in the .tlog (and the CSV), readable by pymavlink.
The test itself plays the vehicle over real UDP."""
from __future__ import annotations

import csv
import signal

import gcs  # noqa: F401
from pymavlink import mavutil

from gcs.tlog import read_tlog
from tests.conftest import PYTHON

mavlink = mavutil.mavlink
N = 600


def test_log_keeps_everything_received_on_sigterm(spawn, udp_port, tmp_path):
    tlog, state = tmp_path / "f.tlog", tmp_path / "f.csv"
    # a flush period longer than the test: only the exit path can put the tail on disk
    p = spawn([PYTHON, "-m", "gcs", "--connect", f"udpin:127.0.0.1:{udp_port}", "log", "--out", str(tlog),
               "--csv", str(state), "--flush-s", "3600"], name="gcs-log")
    veh = mavutil.mavlink_connection(f"udpout:127.0.0.1:{udp_port}", source_system=1, source_component=1)
    try:
        answered = None
        for _ in range(300):       # our heartbeat until the logger answers with its own (it is listening)
            veh.mav.heartbeat_send(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 129, 3, 4)
            answered = veh.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1)
            if answered is not None:
                break
        assert answered is not None and answered.type == mavlink.MAV_TYPE_GCS, p.output()
        for i in range(N):
            veh.mav.local_position_ned_send(i * 20, float(i), 0.5 * i, 1.0, 0.1, 0.0, 0.0)
        veh.mav.statustext_send(mavlink.MAV_SEVERITY_INFO, b"last message")
        rc = p.stop(signal.SIGTERM)
    finally:
        veh.close()
    out = p.log_path.read_text()
    assert rc == 0, out
    assert "stopped by SIGTERM" in out
    msgs = [m for m in read_tlog(tlog) if m.get_srcSystem() == 1]
    pos = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    assert [m.time_boot_ms for m in pos] == [i * 20 for i in range(N)]
    assert msgs[-1].get_type() == "STATUSTEXT" and msgs[-1].text == "last message"
    sent_by_logger = [m for m in read_tlog(tlog) if m.get_srcSystem() == 255]
    assert sent_by_logger and all(m.get_type() == "HEARTBEAT" for m in sent_by_logger)   # both directions logged
    rows = list(csv.DictReader(open(state)))
    assert len(rows) == N and float(rows[-1]["x_m"]) == N - 1 and rows[-1]["time_s"] == f"{(N - 1) * 0.02:.3f}"
