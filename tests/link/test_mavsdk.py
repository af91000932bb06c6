"""MAVSDK (the native binding, ``mavsdk`` 4.x: libmavsdk in the wheel), unchanged, against the real plant and
firmware processes.

MAVSDK connects to the firmware's ground-station link the way a MAVSDK application connects to ArduSub: it must
find an autopilot, see an ArduPilot submarine, read telemetry (position at home, attitude, armed state), read,
set and list parameters, upload a mission with MISSION_ITEM_INT (ArduPilot's convention: item 0 is home and the
vehicle overwrites it) and download the same items back, and arm and disarm with MAV_CMD_COMPONENT_ARM_DISARM.
What the vehicle did is checked on the vehicle too, by a pymavlink client that MAVSDK forwards the link to.

MAVSDK 4.1 has no table of ArduSub's flight modes ("Cannot translate flight mode to ArduPilot mode, for MAV_TYPE:
12", the same against ArduSub): against the default ArduPilot HEARTBEAT, ``mission_raw.start_mission()`` fails
and ``telemetry.flight_mode()`` reads UNKNOWN. With ``GCS_ARDUPILOT = 0`` MAVSDK sends PX4's mode encoding, which
the vehicle decodes (``docs/mavlink.md``): the second test starts the mission, holds position and goes to a point
(``goto_location``: GUIDED) that way
(``flight_mode()`` still reads UNKNOWN: the HEARTBEAT's custom mode stays ArduSub's number). Every process is
stopped by PID.
"""
from __future__ import annotations

import math
import time

import pytest

from auv_common.geo import global_from_ned
from tests.conftest import free_udp_port, wait_until
from tests.fwproc import firmware_args, sitl_args

mavsdk = pytest.importorskip("mavsdk", minversion="4", reason="mavsdk 4.x is not installed (the test extra has it)")

from mavsdk import ComponentType, Configuration, ForwardingOption, Mavsdk  # noqa: E402
from mavsdk.autopilot import Autopilot  # noqa: E402
from mavsdk.plugins.action.action import Action  # noqa: E402
from mavsdk.plugins.mission_raw.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.param.param import Param  # noqa: E402
from mavsdk.plugins.telemetry.telemetry import Telemetry  # noqa: E402
from mavsdk.vehicle import Vehicle  # noqa: E402
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
pytestmark = pytest.mark.e2e

HOME = (38.40, -9.30)
LEGS = ((30.0, 0.0, 5.0), (30.0, 30.0, 10.0), (0.0, 30.0, 5.0))     # (north m, east m, depth m)
EARTH_R = 6378137.0


def latlon(north: float, east: float) -> tuple[int, int]:
    lat = HOME[0] + math.degrees(north / EARTH_R)
    lon = HOME[1] + math.degrees(east / (EARTH_R * math.cos(math.radians(HOME[0]))))
    return int(round(lat * 1e7)), int(round(lon * 1e7))


def mission_items() -> list[MissionItem]:
    """Home at seq 0 (MAV_FRAME_GLOBAL), then the legs in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, depth as -altitude."""
    x0, y0 = latlon(0.0, 0.0)
    items = [MissionItem(seq=0, frame=mavlink.MAV_FRAME_GLOBAL, command=mavlink.MAV_CMD_NAV_WAYPOINT, current=0,
                         autocontinue=1, x=x0, y=y0, z=0.0, mission_type=mavlink.MAV_MISSION_TYPE_MISSION)]
    for i, (n, e, depth) in enumerate(LEGS, start=1):
        x, y = latlon(n, e)
        items.append(MissionItem(seq=i, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                 command=mavlink.MAV_CMD_NAV_WAYPOINT, current=int(i == 1), autocontinue=1,
                                 param2=3.0, x=x, y=y, z=-depth, mission_type=mavlink.MAV_MISSION_TYPE_MISSION))
    return items


def heartbeat(obs, cond, timeout_s: float):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = obs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == 1 and cond(m):
            return m
    raise AssertionError(f"no such vehicle HEARTBEAT within {timeout_s} s")


def start(spawn, *fw_extra: str):
    """Plant and firmware processes, MAVSDK on the vehicle's link, and a pymavlink observer that MAVSDK forwards
    the link to and from (as MAVProxy's --out would): (firmware, sdk, observer, MAVSDK's System)."""
    plant_port, gcs_port, obs_port = free_udp_port(), free_udp_port(), free_udp_port()
    fw = spawn(firmware_args(plant_port, gcs_port, "--home", f"{HOME[0]},{HOME[1]}", *fw_extra), name="fw")
    spawn(sitl_args(plant_port, "--speedup", "1", "--quiet"), name="sitl")
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    obs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{obs_port}", source_system=250, source_component=190,
                                     dialect="common")
    try:
        assert int(sdk.add_any_connection_with_forwarding(f"udpin://127.0.0.1:{gcs_port}",
                                                          ForwardingOption.ON)) == 0      # ConnectionResult.SUCCESS
        assert int(sdk.add_any_connection_with_forwarding(f"udpout://127.0.0.1:{obs_port}",
                                                          ForwardingOption.ON)) == 0
        vehicle = sdk.first_autopilot(30.0)
        assert vehicle is not None, fw.output()
    except BaseException:
        obs.close()
        sdk.destroy()
        raise
    return fw, sdk, obs, vehicle


def test_mavsdk_connects_reads_sets_uploads_and_arms(spawn):
    fw, sdk, obs, vehicle = start(spawn)
    try:
        assert vehicle.is_connected() and vehicle.get_system_id() == 1
        assert vehicle.autopilot_type() == Autopilot.ARDUPILOT
        assert vehicle.vehicle_type() == Vehicle.SUBMARINE

        tel = Telemetry(vehicle)
        def position():
            p = tel.position()
            return p if math.isfinite(p.latitude_deg) and p.latitude_deg != 0.0 else None

        pos = wait_until(position, 15)
        assert pos, "no position from GLOBAL_POSITION_INT"
        assert pos.latitude_deg == pytest.approx(HOME[0], abs=1e-5)
        assert pos.longitude_deg == pytest.approx(HOME[1], abs=1e-5)
        assert -1.0 < pos.relative_altitude_m < 0.5                 # at the surface (depth is -altitude)
        def attitude():
            a = tel.attitude_euler()
            return a if math.isfinite(a.roll_deg) else None      # NaN until the first ATTITUDE arrived

        att = wait_until(attitude, 15)
        assert att, "no attitude from ATTITUDE"
        assert abs(att.roll_deg) < 5.0 and abs(att.pitch_deg) < 5.0
        assert tel.armed() is False

        par = Param(vehicle)
        assert par.get_param_float("LOOP_RATE") == pytest.approx(50.0)
        par.set_param_float("WP_KU", 0.7)
        assert par.get_param_float("WP_KU") == pytest.approx(0.7, abs=1e-6)
        every = par.get_all_params()
        names = {p.name for p in every.float_params} | {p.name for p in every.int_params}
        assert {"LOOP_RATE", "WP_KU", "PLANT_TIMEOUT", "LOOP_SPIN_MAX_US"} <= names
        by_name = {p.name: p.value for p in every.float_params}
        assert by_name["WP_KU"] == pytest.approx(0.7, abs=1e-6)

        # the vehicle's own view: its HEARTBEAT through the forwarding, and its answer to the observer's request
        heartbeat(obs, lambda m: m.type == mavlink.MAV_TYPE_SUBMARINE, 10)
        obs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

        mission = MissionRaw(vehicle)
        sent = mission_items()
        mission.upload_mission(sent)
        got = mission.download_mission()
        assert len(got) == len(sent)
        for a, b in zip(got[1:], sent[1:]):                          # item 0 is the vehicle's home
            assert (a.seq, a.frame, a.command) == (b.seq, b.frame, b.command)
            assert abs(a.x - b.x) <= 1 and abs(a.y - b.y) <= 1
            assert a.z == pytest.approx(b.z, abs=1e-3)
            assert a.param2 == pytest.approx(3.0)
        assert abs(got[0].x - sent[0].x) <= 1 and abs(got[0].y - sent[0].y) <= 1
        obs.mav.mission_request_list_send(1, 1, mavlink.MAV_MISSION_TYPE_MISSION)
        cnt = obs.recv_match(type="MISSION_COUNT", blocking=True, timeout=10)
        assert cnt is not None and cnt.get_srcSystem() == 1 and cnt.count == len(sent)
        obs.mav.mission_ack_send(1, 1, mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_MISSION)

        action = Action(vehicle)
        action.arm()
        assert wait_until(lambda: tel.armed(), 10)
        heartbeat(obs, lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 10)
        action.disarm()
        assert wait_until(lambda: not tel.armed(), 10)
        heartbeat(obs, lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 10)
        assert fw.alive(), fw.output()
    finally:
        obs.close()
        sdk.destroy()


def test_mavsdk_changes_modes_with_a_generic_autopilot(spawn):
    # GCS_ARDUPILOT = 0: the HEARTBEAT announces a generic autopilot, MAVSDK then speaks PX4's mode encoding
    # (main mode AUTO + sub-mode MISSION, AUTO + LOITER), which the vehicle decodes to AUTO and POSHOLD
    fw, sdk, obs, vehicle = start(spawn, "--param", "GCS_ARDUPILOT=0")
    try:
        assert vehicle.autopilot_type() != Autopilot.ARDUPILOT
        heartbeat(obs, lambda m: m.autopilot == mavlink.MAV_AUTOPILOT_GENERIC and m.custom_mode == 19, 10)
        mission = MissionRaw(vehicle)
        legs = mission_items()[1:]                    # a generic autopilot's mission has no home item
        for i, it in enumerate(legs):
            it.seq, it.current = i, int(i == 0)
        mission.upload_mission(legs)
        got = mission.download_mission()
        assert [(g.seq, g.x, g.y, g.z) for g in got] == [(it.seq, it.x, it.y, it.z) for it in legs]
        action = Action(vehicle)
        action.arm()
        mission.start_mission()
        hb = heartbeat(obs, lambda m: m.custom_mode == 3, 10)                     # AUTO
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert wait_until(lambda: mission.mission_progress().current == 0, 10)   # flying to the first leg
        action.hold()
        heartbeat(obs, lambda m: m.custom_mode == 16, 10)                         # POSHOLD
        # goto_location: MAV_CMD_DO_REPOSITION with the change-mode flag: GUIDED, the point its target
        lat, lon = global_from_ned(20.0, -10.0, *HOME)
        action.goto_location(lat, lon, -4.0, float("nan"))          # AMSL -4 m: 4 m deep, home at the surface
        pt = obs.recv_match(type="POSITION_TARGET_LOCAL_NED", blocking=True, timeout=10)
        assert pt is not None
        assert (pt.x, pt.y, pt.z) == (pytest.approx(20.0, abs=0.05), pytest.approx(-10.0, abs=0.05), 4.0)
        heartbeat(obs, lambda m: m.custom_mode == 4, 10)                          # GUIDED
        action.disarm()
        heartbeat(obs, lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 10)
        assert fw.alive(), fw.output()
    finally:
        obs.close()
        sdk.destroy()
