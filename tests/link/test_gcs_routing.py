"""Several ground-station links in one GcsLink: routing between them, answers on the link that asked, stream
rates per link. Real loopback UDP; the link's clocks are simulated and advanced by the test (no sleeps)."""
from __future__ import annotations

import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.flight.core import AutopilotCore
from firmware_py.config.gains import load_gains
from firmware_py.link.gcs import GcsLink, LinkError
from firmware_py.link.routing import MAX_ROUTES, Routes, target_of
from firmware_py.config.params import build_default_table
from firmware_py.runtime.perf import Perf
from firmware_py.flight.topics import Health
from tests.conftest import free_udp_port

HOME = (38.40, -9.30)


class Station:
    """A pymavlink ground station on one of the vehicle's udpout links."""

    def __init__(self, sysid: int, compid: int = 190):
        self.port = free_udp_port()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}", source_system=sysid,
                                               source_component=compid, dialect="common")
        self.sysid = sysid
        self.inbox: list = []

    @property
    def mav(self):
        return self.conn.mav

    def drain(self) -> list:
        while True:
            m = self.conn.recv_match(blocking=False)
            if m is None:
                return self.inbox
            if m.get_type() != "BAD_DATA":
                self.inbox.append(m)

    def take(self, mtype: str, cond=None) -> list:
        self.drain()
        got = [m for m in self.inbox if m.get_type() == mtype and (cond is None or cond(m))]
        self.inbox = [m for m in self.inbox if m not in got]
        return got


class Bench:
    def __init__(self, n: int = 3):
        gains = load_gains()
        self.params = build_default_table(gains)
        self.core = AutopilotCore(self.params, gains)
        self.health = Health()
        self.core.state.valid = True
        self.health.plant_ok = self.health.plant_seen = True
        self.st = [Station(250 + i) for i in range(n)]
        self.link = GcsLink([f"udpout:127.0.0.1:{s.port}" for s in self.st], self.core, self.params, self.health,
                            Perf(50.0), *HOME)
        self.t_us, self.wall_s = 0, 1000.0
        self.step(5)
        for s in self.st:                       # every station answers the vehicle: its address is learned
            assert wait_for(lambda s=s: s.drain() and s.conn.clients, self), "no vehicle datagram"
            s.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self.step(5)
        self.flush()

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.t_us += 20_000
            self.wall_s += 0.02
            self.link.update(self.t_us, self.wall_s)

    def flush(self) -> None:
        for s in self.st:
            s.drain()
            s.inbox.clear()

    def close(self) -> None:
        self.link.close()
        for s in self.st:
            s.conn.close()


def wait_for(pred, bench: Bench, steps: int = 200):
    for _ in range(steps):
        v = pred()
        if v:
            return v
        bench.step()
        time.sleep(0.001)
    return pred()


@pytest.fixture
def bench():
    b = Bench()
    yield b
    b.close()


def test_a_broadcast_reaches_every_other_link_and_never_comes_back(bench):
    a, b, c = bench.st
    a.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    bench.step(3)
    for other in (b, c):
        assert wait_for(lambda o=other: o.take("HEARTBEAT", lambda m: m.get_srcSystem() == 250), bench)
    bench.step(20)
    assert not a.take("HEARTBEAT", lambda m: m.get_srcSystem() == 250)     # never echoed back
    assert bench.link.channels[0].stats.routed >= 1


def test_a_message_for_another_system_goes_only_where_that_system_was_seen(bench):
    a, b, c = bench.st
    bench.flush()
    a.mav.command_long_send(251, 0, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    got = wait_for(lambda: b.take("COMMAND_LONG"), bench)
    assert got and got[0].get_srcSystem() == 250 and got[0].target_system == 251
    bench.step(20)
    assert not c.take("COMMAND_LONG") and not a.take("COMMAND_LONG")
    assert not bench.core.armed and not a.take("COMMAND_ACK")             # not for the vehicle: not handled
    a.mav.command_long_send(77, 0, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)   # never seen
    bench.step(20)
    assert not b.take("COMMAND_LONG") and not c.take("COMMAND_LONG")


def test_a_command_for_the_vehicle_is_answered_on_the_link_that_asked_and_not_forwarded(bench):
    a, b, c = bench.st
    bench.flush()
    b.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = wait_for(lambda: b.take("COMMAND_ACK"), bench)
    assert ack and ack[0].result == mavlink.MAV_RESULT_ACCEPTED and bench.core.armed
    bench.step(20)
    assert not a.take("COMMAND_ACK") and not c.take("COMMAND_ACK")
    assert not a.take("COMMAND_LONG") and not c.take("COMMAND_LONG")
    # the event is everyone's: the STATUSTEXT goes to every link
    for s in (a, b, c):
        assert wait_for(lambda s=s: s.take("STATUSTEXT", lambda m: m.text == "Armed"), bench)


def test_mission_and_parameters_answer_on_the_link_that_asked(bench):
    a, b, c = bench.st
    bench.flush()
    c.mav.mission_request_list_send(1, 1, 0)
    assert wait_for(lambda: c.take("MISSION_COUNT"), bench)
    c.mav.param_request_read_send(1, 1, b"WP_KU", -1)
    assert wait_for(lambda: c.take("PARAM_VALUE"), bench)
    c.mav.param_request_list_send(1, 1)
    n = len(bench.params)
    assert wait_for(lambda: len(c.take("PARAM_VALUE")) > 0, bench)
    bench.step(2 * n // 20 + 5)
    c.drain()
    assert not a.take("MISSION_COUNT") and not b.take("MISSION_COUNT")
    assert not a.take("PARAM_VALUE") and not b.take("PARAM_VALUE")
    # an upload runs on its own link: a second station on another link with the same ids is refused meanwhile
    c.mav.mission_count_send(1, 1, 2, 0)
    assert wait_for(lambda: c.take("MISSION_REQUEST_INT"), bench)
    a.mav.mission_count_send(1, 1, 2, 0)
    ack = wait_for(lambda: a.take("MISSION_ACK"), bench)
    assert ack and ack[0].type == mavlink.MAV_MISSION_DENIED
    assert not c.take("MISSION_ACK")
    # a PARAM_SET's new value goes to everyone (ArduPilot's convention), the answer first to the one who asked
    bench.flush()
    b.mav.param_set_send(1, 1, b"WP_KU", 0.6, mavlink.MAV_PARAM_TYPE_REAL32)
    for s in (a, b, c):
        got = wait_for(lambda s=s: s.take("PARAM_VALUE", lambda m: m.param_id == "WP_KU"), bench)
        assert got and got[0].param_value == pytest.approx(0.6)


def test_stream_rates_are_per_link(bench):
    a, b, c = bench.st
    a.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mavlink.MAVLINK_MSG_ID_ATTITUDE,
                            -1, 0, 0, 0, 0, 0)                  # off, on link a only
    assert wait_for(lambda: a.take("COMMAND_ACK"), bench)
    bench.flush()
    bench.step(100)                                             # 2 s of vehicle time
    time.sleep(0.05)
    assert len(a.take("ATTITUDE")) == 0
    assert 18 <= len(b.take("ATTITUDE")) <= 21 and 18 <= len(c.take("ATTITUDE")) <= 21
    assert bench.link.channels[0].telemetry.interval_of(mavlink.MAVLINK_MSG_ID_ATTITUDE) == -1
    assert bench.link.channels[1].telemetry.interval_of(mavlink.MAVLINK_MSG_ID_ATTITUDE) == 100_000


def test_routes_are_bounded_and_the_oldest_make_room():
    r = Routes()
    for k in range(MAX_ROUTES + 5):
        r.learn(100 + k, 1, k % 3)
    table = r.table()
    assert len(table) == MAX_ROUTES and r.evicted == 5 and (100, 1, 0) not in table
    assert r.links_of(100 + MAX_ROUTES + 4, 0, exclude=99) == ((MAX_ROUTES + 4) % 3,)
    assert r.links_of(100 + MAX_ROUTES + 4, 0, exclude=(MAX_ROUTES + 4) % 3) == ()     # never back


def test_target_of_reads_the_routing_fields():
    mav = mavlink.MAVLink(None, 255, 190)
    assert target_of(mav.command_long_encode(7, 3, 400, 0, 1, 0, 0, 0, 0, 0, 0)) == (7, 3)
    assert target_of(mav.manual_control_encode(9, 0, 0, 500, 0, 0)) == (9, 0)
    assert target_of(mav.heartbeat_encode(6, 8, 0, 0, 0)) == (0, 0)
    assert target_of(mav.param_request_list_encode(4, 0)) == (4, 0)


def test_links_that_cannot_open_are_one_line_errors():
    gains = load_gains()
    params = build_default_table(gains)
    core = AutopilotCore(params, gains)
    port = free_udp_port()
    with pytest.raises(LinkError, match=r"--gcs: udpin:127\.0\.0\.1:\d+: UDP port \d+ is already in use"):
        import socket
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
            taken.bind(("127.0.0.1", port))
            GcsLink([f"udpout:127.0.0.1:{free_udp_port()}", f"udpin:127.0.0.1:{port}"], core, params, Health(),
                    None, *HOME)
    with pytest.raises(LinkError, match="at most 8"):
        GcsLink([f"udpout:127.0.0.1:{1000 + k}" for k in range(9)], core, params, Health(), None, *HOME)


def test_setup_signing_is_never_forwarded(bench):
    a, b, c = bench.st
    bench.flush()
    a.mav.setup_signing_send(251, 0, [7] * 32, 0)           # for station b's system: still not forwarded
    a.mav.setup_signing_send(0, 0, [7] * 32, 0)             # broadcast: not forwarded either
    bench.step(20)
    time.sleep(0.02)
    assert not b.take("SETUP_SIGNING") and not c.take("SETUP_SIGNING")
    a.mav.command_long_send(251, 0, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert wait_for(lambda: b.take("COMMAND_LONG"), bench)   # while other messages for it are


def test_a_serial_ground_station_link(tmp_path):
    """The serial transport on a pseudo-terminal: a station on the other end gets the HEARTBEAT and an answer."""
    import os
    import pty
    import tty
    master, slave = pty.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    gains = load_gains()
    params = build_default_table(gains)
    core = AutopilotCore(params, gains)
    link = GcsLink(os.ttyname(slave) + ",115200", core, params, Health(), Perf(50.0), *HOME)
    rx = mavlink.MAVLink(None)
    tx = mavlink.MAVLink(None, 255, 190)
    got: list = []
    try:
        t = 0
        for _ in range(200):
            t += 20_000
            link.update(t, 1000.0 + t * 1e-6)
            try:
                data = os.read(master, 4096) if __import__("select").select([master], [], [], 0)[0] else b""
            except OSError:
                data = b""
            got += [m for m in (rx.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
            if any(m.get_type() == "HEARTBEAT" for m in got):
                break
        assert any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 for m in got)
        os.write(master, tx.param_request_read_encode(1, 1, b"WP_KU", -1).pack(tx))
        for _ in range(200):
            t += 20_000
            link.update(t, 1000.0 + t * 1e-6)
            data = os.read(master, 4096) if __import__("select").select([master], [], [], 0)[0] else b""
            got += [m for m in (rx.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
            if any(m.get_type() == "PARAM_VALUE" for m in got):
                break
        pv = [m for m in got if m.get_type() == "PARAM_VALUE"]
        assert pv and pv[0].param_id == "WP_KU" and link.stats.rx_msgs == 1
    finally:
        link.close()
        os.close(master)
        os.close(slave)
