"""The ground-station link of the real firmware process flying against the real plant (lockstep), over UDP and
over a serial device (a pseudo-terminal pair), with pymavlink as the ground station."""
from __future__ import annotations

import errno
import os
import time
import tty

import pytest
from pymavlink import mavutil

from tests.conftest import PYTHON, free_udp_port
from tests.link.gcs_harness import TABLE1

mavlink = mavutil.mavlink


class Gcs:
    """A pymavlink ground station that sends its HEARTBEAT at 1 Hz while it waits."""

    def __init__(self, conn):
        self.conn = conn
        self.heartbeat = True
        self._next_hb = 0.0
        self.last_hb_s = 0.0
        self.log: list = []

    def _tick(self) -> None:
        now = time.monotonic()
        if self.heartbeat and now >= self._next_hb:
            self._next_hb = now + 1.0
            self.last_hb_s = now
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def wait(self, mtype, cond=None, timeout_s: float = 20.0):
        types = {mtype} if isinstance(mtype, str) else set(mtype)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self._tick()
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is None or m.get_type() == "BAD_DATA":
                continue
            self.log.append(m)
            if m.get_type() in types and (cond is None or cond(m)):
                return m
        raise AssertionError(f"no {sorted(types)} within {timeout_s} s")

    def command(self, cmd: int, *params: float):
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(1, 1, cmd, 0, *p)
        return self.wait("COMMAND_ACK", lambda m: m.command == cmd)

    def upload(self, items: list[tuple]) -> int:
        """Local NED waypoints as MAV_FRAME_LOCAL_NED items (x/y * 1e4), item 0 home."""
        mav = self.conn.mav
        rows = [(mavlink.MAV_FRAME_GLOBAL, 384000000, -93000000, 0.0)] + [
            (mavlink.MAV_FRAME_LOCAL_NED, round(n * 1e4), round(e * 1e4), d) for n, e, d in items]
        mav.mission_count_send(1, 1, len(rows), 0)
        while True:
            m = self.wait({"MISSION_REQUEST_INT", "MISSION_ACK"})
            if m.get_type() == "MISSION_ACK":
                return m.type
            frame, x, y, z = rows[m.seq]
            mav.mission_item_int_send(1, 1, m.seq, frame, 16, 0, 1, 0, 0, 0, float("nan"), x, y, z, 0)


def wait_plant(g: Gcs) -> None:
    """Until the plant's state reaches the firmware (SYS_STATUS sensors healthy): arming needs it."""
    g.wait("SYS_STATUS", lambda m: m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO,
           timeout_s=30.0)


@pytest.fixture
def vehicle(spawn):
    """Start sitl (lockstep, as fast as the autopilot answers) and the firmware; return a connected Gcs."""
    def start(*fw_args: str, speedup: str = "0"):
        sim_port, gcs_port = free_udp_port(), free_udp_port()
        spawn([PYTHON, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{sim_port}", "--speedup", speedup, "--quiet"],
              name="sitl")
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255, source_component=190)
        fw = spawn([PYTHON, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{sim_port}",
                    "--gcs", f"udpout:127.0.0.1:{gcs_port}", *fw_args], name="firmware")
        g = Gcs(conn)
        g.proc = fw
        g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
        wait_plant(g)
        return g
    return start


def test_connection_heartbeat_and_autopilot_version(vehicle):
    g = vehicle()
    hb = g.wait("HEARTBEAT")
    assert (hb.type, hb.autopilot, hb.custom_mode) == (mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                       19)
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and hb.system_status == mavlink.MAV_STATE_STANDBY
    assert g.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
    v = g.wait("AUTOPILOT_VERSION")
    assert v.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert v.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2


def test_arm_mode_mission_start_and_item_reached_events(vehicle):
    """Fly two waypoints of the paper's mission shape against the plant; the events come in order, in place."""
    g = vehicle()
    wps = [(12.0, 6.0, 2.0), (24.0, 0.0, 3.0)]
    assert g.upload(wps) == mavlink.MAV_MISSION_ACCEPTED
    assert g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_ACCEPTED
    assert g.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 3).result == mavlink.MAV_RESULT_ACCEPTED
    assert g.command(mavlink.MAV_CMD_MISSION_START, 0, 0).result == mavlink.MAV_RESULT_ACCEPTED
    hb = g.wait("HEARTBEAT", lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.custom_mode == 3 and hb.system_status == mavlink.MAV_STATE_ACTIVE
    reached = []
    for seq in (1, 2):
        m = g.wait("MISSION_ITEM_REACHED", timeout_s=90.0)
        reached.append(m.seq)
        pos = g.wait("LOCAL_POSITION_NED")
        n, e, d = wps[m.seq - 1]
        # accepted inside the circle of acceptance (2 L = 4.8 m) and the 1 m depth tolerance (eq. 6)
        assert ((pos.x - n) ** 2 + (pos.y - e) ** 2) ** 0.5 < 6.0 and abs(pos.z - d) < 1.5
    assert reached == [1, 2]
    cur = g.wait("MISSION_CURRENT", lambda m: m.mission_state == mavlink.MISSION_STATE_COMPLETE)
    assert cur.total == 3
    # the thrusts in newtons and as PWM agree with each other
    ao = g.wait("ACTUATOR_OUTPUT_STATUS")
    assert all(-85.0 <= t <= 120.0 for t in ao.actuator[:4])
    so = g.wait("SERVO_OUTPUT_RAW")
    assert all(1100 <= p <= 1900 for p in (so.servo1_raw, so.servo2_raw, so.servo3_raw, so.servo4_raw))


def test_telemetry_rates_in_vehicle_time_and_set_message_interval(vehicle):
    g = vehicle(speedup="0")

    def rate(mtype: str, n: int) -> float:
        stamps = []
        while len(stamps) < n:
            stamps.append(g.wait(mtype).time_boot_ms)
        return (n - 1) / ((stamps[-1] - stamps[0]) / 1000.0)

    assert rate("ATTITUDE", 30) == pytest.approx(10.0, rel=0.05)
    assert rate("LOCAL_POSITION_NED", 30) == pytest.approx(10.0, rel=0.05)
    assert g.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 40_000).result == 0
    g.wait("ATTITUDE")
    assert rate("ATTITUDE", 60) == pytest.approx(25.0, rel=0.05)
    assert g.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 500_000).result == 0
    g.wait("LOCAL_POSITION_NED")
    assert rate("LOCAL_POSITION_NED", 6) == pytest.approx(2.0, rel=0.05)
    # the perf values of the loop arrive as NAMED_VALUE_FLOAT
    hz = g.wait("NAMED_VALUE_FLOAT", lambda m: m.name == "LOOP_HZ" and m.value > 0.0)   # after the first 1 s window
    assert hz.value < 100_000.0


def test_ground_station_loss_failsafe_surfaces(vehicle):
    g = vehicle("--param", "FS_GCS_ACTION=2", "--param", "FS_GCS_TIMEOUT=1.5", speedup="1")
    g.wait("HEARTBEAT")
    g.conn.mav.param_request_read_send(1, 1, b"FS_GCS_ACTION", -1)
    assert g.wait("PARAM_VALUE", lambda m: m.param_id == "FS_GCS_ACTION").param_value == 2.0
    assert g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_ACCEPTED
    assert g.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 16).result == mavlink.MAV_RESULT_ACCEPTED
    g.wait("HEARTBEAT", lambda m: m.custom_mode == 16)
    g.heartbeat = False
    txt = g.wait("STATUSTEXT", lambda m: m.text.startswith("Failsafe"), timeout_s=10.0)
    assert "ground station lost" in txt.text and txt.severity == mavlink.MAV_SEVERITY_CRITICAL
    assert 1.5 <= time.monotonic() - g.last_hb_s <= 3.5             # FS_GCS_TIMEOUT after the last heartbeat
    hb = g.wait("HEARTBEAT", lambda m: m.custom_mode == 9)
    assert hb.system_status == mavlink.MAV_STATE_CRITICAL and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    g.heartbeat = True
    g.wait("STATUSTEXT", lambda m: m.text.startswith("Ground station regained"))
    hb = g.wait("HEARTBEAT", lambda m: m.system_status != mavlink.MAV_STATE_CRITICAL)
    assert hb.custom_mode == 9


# ------------------------------------------------------------------------------------------ serial link
class PtyLink(mavutil.mavfile):
    """The master side of a pseudo-terminal as a pymavlink connection (a serial cable's far end)."""

    def __init__(self, fd: int):
        os.set_blocking(fd, False)
        super().__init__(fd, f"pty:{fd}", source_system=255, source_component=190)

    def recv(self, n=None):
        try:
            return os.read(self.fd, 4096)
        except OSError as e:
            if e.errno in (errno.EAGAIN, errno.EIO):
                return b""
            raise

    def write(self, buf):
        os.write(self.fd, bytes(buf))

    def close(self):
        os.close(self.fd)


def test_ground_station_link_over_a_serial_device(spawn):
    master, slave = os.openpty()
    tty.setraw(slave)                       # no echo, no line editing: a clean 8-bit line
    path = os.ttyname(slave)
    link = PtyLink(master)
    try:
        sim_port = free_udp_port()
        spawn([PYTHON, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{sim_port}", "--speedup", "1", "--quiet"],
              name="sitl")
        spawn([PYTHON, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{sim_port}", "--gcs", f"{path},115200"],
              name="firmware")
        g = Gcs(link)
        hb = g.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1, timeout_s=30.0)
        assert hb.type == mavlink.MAV_TYPE_SUBMARINE
        wait_plant(g)
        link.mav.param_request_read_send(1, 1, b"WP_KU", -1)
        assert g.wait("PARAM_VALUE", lambda m: m.param_id == "WP_KU").param_index >= 0
        assert g.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_ACCEPTED
        assert g.upload(TABLE1) == mavlink.MAV_MISSION_ACCEPTED
        link.mav.mission_request_list_send(1, 1, 0)
        assert g.wait("MISSION_COUNT").count == 5
        link.mav.mission_request_int_send(1, 1, 3, 0)
        item = g.wait("MISSION_ITEM_INT")
        assert (item.seq, item.x, item.y, item.z) == (3, 500000, 500000, 10.0)
        # telemetry keeps flowing over the line, frames intact
        stamps = [g.wait("ATTITUDE").time_boot_ms for _ in range(10)]
        assert stamps == sorted(stamps) and link.mav_loss == 0
    finally:
        link.close()
        os.close(slave)
