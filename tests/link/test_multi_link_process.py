"""Three ground stations at once on the real processes: ``auv-firmware --gcs udpout:... --gcs tcpin:... --gcs
udpin:...`` with the plant, MAVProxy on the TCP server (as on sim_vehicle.py's 5760) and two pymavlink stations
on the UDP links. Routing between them, answers on the link that asked, and a TCP client that vanishes or a UDP
station that falls silent costs the other links nothing."""
from __future__ import annotations

import json
import socket
import time

import pytest

from tests.conftest import PYTHON, free_udp_port, wait_until
from tests.fwproc import sitl_args

try:
    import MAVProxy  # noqa: F401
except ImportError:
    pytest.skip("MAVProxy is not installed (pip install -e '.[test]' installs it)", allow_module_level=True)

from pymavlink import mavutil  # noqa: E402

from tests.link.test_mavproxy import MavproxyShell  # noqa: E402

mavlink = mavutil.mavlink
pytestmark = pytest.mark.e2e


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def recv_all(conn, seconds: float) -> list:
    """Everything ``conn`` receives over ``seconds``."""
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        m = conn.recv_match(blocking=True, timeout=0.05)
        if m is not None and m.get_type() != "BAD_DATA":
            out.append(m)
    return out


def watch(conn, cond, timeout_s: float, what: str):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = conn.recv_match(blocking=True, timeout=0.1)
        if m is not None and cond(m):
            return m
    raise AssertionError(f"no {what} within {timeout_s} s")


def count(msgs, mtype: str, src: int = 1) -> int:
    return sum(1 for m in msgs if m.get_type() == mtype and m.get_srcSystem() == src)


def test_three_ground_stations_one_of_them_mavproxy(spawn, tmp_path):
    plant, port_a, port_b, port_c = free_udp_port(), free_udp_port(), free_tcp_port(), free_udp_port()
    perf = tmp_path / "perf.json"
    fw = spawn([PYTHON, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{plant}",
                "--gcs", f"udpout:127.0.0.1:{port_a}", "--gcs", f"tcpin:127.0.0.1:{port_b}",
                "--gcs", f"udpin:127.0.0.1:{port_c}", "--perf-json", str(perf)], name="fw")
    spawn(sitl_args(plant, "--speedup", "1", "--quiet"), name="sitl")
    a = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port_a}", source_system=250, source_component=190,
                                   dialect="common")
    c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port_c}", source_system=251, source_component=190,
                                   dialect="common")
    state = tmp_path / "mavproxy"
    state.mkdir()
    mp = MavproxyShell([PYTHON, "-m", "MAVProxy.mavproxy", f"--master=tcp:127.0.0.1:{port_b}",
                        f"--state-basedir={state}"], tmp_path)
    try:
        watch(a, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, 20, "vehicle HEARTBEAT on A")
        a.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        c.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)   # the vehicle learns C
        watch(c, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, 10, "vehicle HEARTBEAT on C")
        mp.wait(r"Detected vehicle 1:1", 30)
        mp.wait(r"Received \d+ parameters", 15)        # MAVProxy's parameter fetch, on the TCP link

        # routing: each station's broadcast HEARTBEAT reaches the others, never itself
        a.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        watch(c, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 250, 5, "A's HEARTBEAT on C")
        watch(c, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 255, 5, "MAVProxy's HEARTBEAT on C")
        c.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        got = recv_all(a, 2.0)
        assert count(got, "HEARTBEAT", 251) >= 1 and count(got, "HEARTBEAT", 255) >= 1
        assert count(got, "HEARTBEAT", 250) == 0
        # a message for station C's system goes to C only, and the vehicle does not take it
        a.mav.command_long_send(251, 0, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        m = watch(c, lambda m: m.get_type() == "COMMAND_LONG", 5, "the forwarded COMMAND_LONG on C")
        assert m.get_srcSystem() == 250 and m.target_system == 251

        # answers on the link that asked; stream rates per link
        c.mav.param_request_read_send(1, 1, b"WP_KU", -1)
        c.mav.mission_request_list_send(1, 1, 0)
        c.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mavlink.MAVLINK_MSG_ID_ATTITUDE,
                                1_000_000, 0, 0, 0, 0, 0)              # 1 Hz on C only
        got_c = recv_all(c, 3.0)
        got_a = recv_all(a, 2.0)
        assert count(got_c, "PARAM_VALUE") >= 1 and count(got_c, "MISSION_COUNT") == 1
        assert count(got_a, "PARAM_VALUE") == 0 and count(got_a, "MISSION_COUNT") == 0
        assert count(got_a, "ATTITUDE") >= 15                           # 10 Hz
        recv_all(c, 0.2)                                                # what C's socket held meanwhile
        assert count(recv_all(c, 2.0), "ATTITUDE") <= 3                 # 1 Hz

        # MAVProxy flies the mode; everyone sees it
        mark = mp.send("mode POSHOLD")
        mp.wait(r"Mode POSHOLD", 10, mark)
        watch(a, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 and m.custom_mode == 16, 5,
              "POSHOLD on A")

        # MAVProxy vanishes (killed: its TCP connection drops); the UDP links go on as before
        mp.popen.kill()
        mp.popen.wait(10)
        got_a = recv_all(a, 2.0)
        assert count(got_a, "ATTITUDE") >= 15, count(got_a, "ATTITUDE")
        a.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 19, 0, 0, 0, 0, 0)   # MANUAL
        ack = watch(a, lambda m: m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_DO_SET_MODE, 5,
                    "COMMAND_ACK on A")
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        # a new TCP client is served at once
        b = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port_b}", source_system=252, dialect="common")
        try:
            hb = watch(b, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, 5, "HEARTBEAT on B")
            assert hb.custom_mode == 19
        finally:
            b.close()

        # station C falls silent and goes away (its port closed: the vehicle's datagrams to it are refused)
        c.close()
        got_a = recv_all(a, 2.0)
        assert count(got_a, "ATTITUDE") >= 15
        assert fw.alive(), fw.output()
    finally:
        a.close()
        mp.stop()
    assert fw.stop() == 0
    report = json.loads(perf.read_text())
    links = report["gcs_links"]
    assert [link["url"].split(":")[0] for link in links] == ["udpout", "tcpin", "udpin"]
    assert all(link["rx_errors"] == 0 for link in links), links
    assert links[0]["routed"] >= 2 and links[2]["routed"] >= 1
    assert report["gcs"]["rx_msgs"] == sum(link["rx_msgs"] for link in links)


def test_a_tcp_client_that_stops_reading_costs_the_other_links_nothing(spawn, tmp_path):
    """A TCP client that connects and never reads: the vehicle queues a bounded amount for it, then drops
    messages for it (counted); the UDP link keeps its full rate and the loop keeps its pace."""
    plant, port_a, port_b = free_udp_port(), free_udp_port(), free_tcp_port()
    perf = tmp_path / "perf.json"
    fw = spawn([PYTHON, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{plant}",
                "--gcs", f"udpout:127.0.0.1:{port_a}", "--gcs", f"tcpin:127.0.0.1:{port_b}",
                "--perf-json", str(perf)], name="fw")
    spawn(sitl_args(plant, "--speedup", "0", "--quiet"), name="sitl")       # as fast as it can: lots of telemetry
    a = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port_a}", source_system=250, dialect="common")
    stuck = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    try:
        watch(a, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, 20, "vehicle HEARTBEAT")
        assert wait_until(lambda: stuck.connect_ex(("127.0.0.1", port_b)) in (0, 106), 5)   # 106: EISCONN
        t0 = None
        att = 0
        end = time.monotonic() + 6.0
        while time.monotonic() < end:
            m = a.recv_match(type="ATTITUDE", blocking=True, timeout=0.2)
            if m is None:
                continue
            if t0 is None:
                t0 = m.time_boot_ms
            att += 1
            last = m.time_boot_ms
        vehicle_s = (last - t0) / 1000.0
        assert vehicle_s > 10.0                         # the vehicle ran far faster than real time all along
        assert att >= 0.8 * 10 * vehicle_s, (att, vehicle_s)     # and link A kept its 10 Hz of vehicle time
        assert fw.alive(), fw.output()
    finally:
        a.close()
    assert fw.stop() == 0
    stuck.close()
    tcp = json.loads(perf.read_text())["gcs_links"][1]
    assert tcp["tx_dropped"] > 0, tcp
