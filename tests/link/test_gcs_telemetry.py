"""Telemetry over real UDP, in process: rates in vehicle time, SET_MESSAGE_INTERVAL, contents; the GCS-loss failsafe."""
from __future__ import annotations

import collections
import math

import pytest

from auv_common.geo import global_from_ned
from firmware_py.link.telemetry import PERF_NAMES, ned_velocity, pwm_from_command
from firmware_py.flight.topics import FAILSAFE_GCS
from tests.link.gcs_harness import TABLE1, LinkBench, global_item, home_item, mavlink

MSG = mavlink


def counts(msgs) -> collections.Counter:
    return collections.Counter(m.get_type() for m in msgs)


DEFAULT_HZ = {"ATTITUDE": 10, "LOCAL_POSITION_NED": 10, "GLOBAL_POSITION_INT": 10, "SERVO_OUTPUT_RAW": 10,
              "ACTUATOR_OUTPUT_STATUS": 10, "VFR_HUD": 5, "NAV_CONTROLLER_OUTPUT": 5, "HEARTBEAT": 1,
              "SYS_STATUS": 1, "SYSTEM_TIME": 1, "MISSION_CURRENT": 1, "HOME_POSITION": 0.2}


@pytest.mark.parametrize("speedup", [1.0, 50.0])
def test_default_rates_are_in_vehicle_time(bench, speedup):
    """10 s of vehicle time give the same counts whether the wall clock runs at 1x or 1/50 of it."""
    dt_us = 20_000
    msgs = bench.collect(500, dt_us=dt_us, dwall_s=dt_us * 1e-6 / speedup)
    c = counts(msgs)
    for name, hz in DEFAULT_HZ.items():
        assert abs(c[name] - 10 * hz) <= 1, (name, c[name])
    assert c["NAMED_VALUE_FLOAT"] == pytest.approx(10 * len(PERF_NAMES), abs=len(PERF_NAMES))
    # time_boot_ms carries vehicle time: ATTITUDE stamps 100 ms apart
    stamps = [m.time_boot_ms for m in msgs if m.get_type() == "ATTITUDE"]
    assert {b - a for a, b in zip(stamps, stamps[1:])} == {100}
    assert abs(stamps[-1] - bench.t_us // 1000) <= 100


def test_heartbeat_and_sys_status_keep_coming_when_the_vehicle_clock_stands_still(bench):
    """Lockstep with a silent plant: vehicle time frozen, the ground station must still see the vehicle."""
    msgs = bench.collect(250, dt_us=0, dwall_s=0.02)               # 5 wall seconds, no vehicle time
    c = counts(msgs)
    assert 4 <= c["HEARTBEAT"] <= 6 and 4 <= c["SYS_STATUS"] <= 6
    assert c["ATTITUDE"] == 0 and c["LOCAL_POSITION_NED"] == 0     # vehicle-time streams wait


def test_a_backwards_vehicle_clock_restarts_the_streams(bench):
    bench.collect(100)                                              # t = 2 s
    bench.t_us = 0                                                  # the plant restarted
    msgs = bench.collect(50)                                        # 1 s of the new vehicle time
    stamps = [m.time_boot_ms for m in msgs if m.get_type() == "ATTITUDE"]
    assert len(stamps) == 10 and stamps[0] <= 40 and stamps == sorted(stamps)


def test_set_message_interval_changes_disables_and_restores(bench):
    c = MSG.MAV_CMD_SET_MESSAGE_INTERVAL
    att, lp = MSG.MAVLINK_MSG_ID_ATTITUDE, MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    assert bench.command(c, att, 50_000).result == MSG.MAV_RESULT_ACCEPTED         # 20 Hz
    assert bench.command(c, lp, -1).result == MSG.MAV_RESULT_ACCEPTED              # off
    assert bench.command(c, MSG.MAVLINK_MSG_ID_HOME_POSITION, 1_000_000).result == MSG.MAV_RESULT_ACCEPTED
    n = counts(bench.collect(250))                                                 # 5 s
    assert abs(n["ATTITUDE"] - 100) <= 1 and n["LOCAL_POSITION_NED"] == 0 and abs(n["HOME_POSITION"] - 5) <= 1
    assert bench.command(MSG.MAV_CMD_GET_MESSAGE_INTERVAL, lp).result == MSG.MAV_RESULT_ACCEPTED
    assert bench.expect("MESSAGE_INTERVAL", lambda m: m.message_id == lp).interval_us == -1
    bench.command(MSG.MAV_CMD_GET_MESSAGE_INTERVAL, att)
    assert bench.expect("MESSAGE_INTERVAL", lambda m: m.message_id == att).interval_us == 50_000
    assert bench.command(c, att, 0).result == MSG.MAV_RESULT_ACCEPTED               # default again
    assert bench.command(c, lp, 0).result == MSG.MAV_RESULT_ACCEPTED
    n = counts(bench.collect(250))
    assert abs(n["ATTITUDE"] - 50) <= 1 and abs(n["LOCAL_POSITION_NED"] - 50) <= 1


def test_set_message_interval_refusals(bench):
    c = MSG.MAV_CMD_SET_MESSAGE_INTERVAL
    assert bench.command(c, MSG.MAVLINK_MSG_ID_HIL_GPS, 100_000).result == MSG.MAV_RESULT_DENIED   # not a stream
    assert bench.command(c, MSG.MAVLINK_MSG_ID_ATTITUDE, -7).result == MSG.MAV_RESULT_DENIED
    assert bench.command(c, MSG.MAVLINK_MSG_ID_ATTITUDE, float("nan")).result == MSG.MAV_RESULT_DENIED
    bench.command(MSG.MAV_CMD_GET_MESSAGE_INTERVAL, MSG.MAVLINK_MSG_ID_HIL_GPS)
    assert bench.expect("MESSAGE_INTERVAL").interval_us == 0                          # 0 = not supported
    n = counts(bench.collect(100))
    assert abs(n["ATTITUDE"] - 20) <= 1                                               # unchanged


def test_a_fast_rate_is_limited_by_the_link_update_rate(bench):
    bench.command(MSG.MAV_CMD_SET_MESSAGE_INTERVAL, MSG.MAVLINK_MSG_ID_ATTITUDE, 1000)     # asks for 1 kHz
    n = counts(bench.collect(100))                                                     # updates at 50 Hz
    assert abs(n["ATTITUDE"] - 100) <= 1                                               # once per update, no burst


def test_contents_follow_the_vehicle_state(bench):
    st = bench.core.state
    st.x, st.y, st.z = 12.5, -7.25, 4.5
    st.phi, st.theta, st.psi = 0.05, -0.1, -2.0
    st.u, st.v, st.w = 0.8, 0.05, -0.02
    st.p, st.q, st.r = 0.01, 0.02, -0.03
    out = bench.core.out
    out.thrust_n[:] = [120.0, -85.0, 30.0, 0.0]
    out.command[:] = [1.0, -1.0, 0.25, 0.0]
    bench.flush()
    att = bench.expect("ATTITUDE")
    assert (att.roll, att.pitch, att.yaw) == pytest.approx((0.05, -0.1, -2.0), abs=1e-6)
    assert (att.rollspeed, att.pitchspeed, att.yawspeed) == pytest.approx((0.01, 0.02, -0.03), abs=1e-6)
    lp = bench.expect("LOCAL_POSITION_NED")
    vn, ve, vd = ned_velocity(0.05, -0.1, -2.0, 0.8, 0.05, -0.02)
    assert (lp.x, lp.y, lp.z) == pytest.approx((12.5, -7.25, 4.5), abs=1e-5)
    assert (lp.vx, lp.vy, lp.vz) == pytest.approx((vn, ve, vd), abs=1e-5)
    gp = bench.expect("GLOBAL_POSITION_INT")
    lat, lon = global_from_ned(12.5, -7.25, 38.40, -9.30)
    assert (gp.lat, gp.lon) == (round(lat * 1e7), round(lon * 1e7))
    assert gp.relative_alt == -4500 and gp.alt == -4500                  # relative_alt = -depth, mm
    assert gp.hdg == round(math.degrees(-2.0) % 360 * 100)
    assert (gp.vx, gp.vy, gp.vz) == (round(vn * 100), round(ve * 100), round(vd * 100))
    hud = bench.expect("VFR_HUD")
    assert hud.heading == int(round(math.degrees(-2.0) % 360)) and hud.alt == pytest.approx(-4.5)
    assert hud.airspeed == pytest.approx(0.8) and hud.throttle == 100
    so = bench.expect("SERVO_OUTPUT_RAW")
    assert (so.servo1_raw, so.servo2_raw, so.servo3_raw, so.servo4_raw) == (1900, 1100, 1600, 1500)
    ao = bench.expect("ACTUATOR_OUTPUT_STATUS")
    assert ao.active == 0b1111 and ao.actuator[:4] == [120.0, -85.0, 30.0, 0.0]
    assert ao.time_usec % 100_000 == 0 and 0 < ao.time_usec <= bench.t_us          # vehicle time, us


def test_nav_controller_output_reports_the_guidance_errors(bench):
    assert bench.upload([home_item()] + [global_item(*p) for p in TABLE1]) == MSG.MAV_MISSION_ACCEPTED
    bench.command(MSG.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    bench.command(MSG.MAV_CMD_MISSION_START, 0, 0)
    st = bench.core.state
    st.x, st.y, st.z, st.u = 0.0, 0.0, 2.0, 0.3
    bench.core.step(0.02)
    sp = bench.core.setpoint
    bench.flush()
    nav = bench.expect("NAV_CONTROLLER_OUTPUT")
    assert nav.wp_dist == round(math.hypot(10, 20))                      # to waypoint 1 at (10, 20)
    assert nav.target_bearing == round(math.degrees(math.atan2(20, 10)))
    assert nav.nav_bearing == round(math.degrees(sp.psi_r))
    assert nav.alt_error == pytest.approx(2.0 - sp.z_r)                  # depth error: z - z_r
    assert nav.aspd_error == pytest.approx(sp.u_d - 0.3, abs=1e-6)
    assert nav.xtrack_error == pytest.approx(sp.xtrack_m, abs=1e-6)
    assert nav.nav_pitch == pytest.approx(math.degrees(sp.theta_r), abs=1e-4)


def test_pwm_mapping():
    assert [pwm_from_command(c) for c in (-1.0, -0.5, 0.0, 0.5, 1.0, 3.0, float("nan"))] == \
        [1100, 1300, 1500, 1700, 1900, 1900, 1500]


def test_perf_values_as_named_value_floats(bench):
    bench.perf.loop_hz = 49.5
    bench.perf.wake_p99_us = 123.0
    bench.perf.gc_count = 2
    bench.perf.spin_lead_us = 750.0
    bench.flush()
    got = {}
    while len(got) < len(PERF_NAMES):
        m = bench.expect("NAMED_VALUE_FLOAT")
        got[m.name] = m.value
    assert got["LOOP_HZ"] == 49.5 and got["WAKE_P99"] == 123.0 and got["GC_COUNT"] == 2.0
    assert got["SPIN_LEAD"] == 750.0
    assert set(got) == {n for n, _ in PERF_NAMES}


def test_long_statustext_is_chunked_and_a_short_one_is_not(bench):
    bench.link.statustext(MSG.MAV_SEVERITY_INFO, "short one")
    text = "a long event text " * 6                       # 108 characters
    bench.link.statustext(MSG.MAV_SEVERITY_NOTICE, text + "\nwith a newline")
    bench.flush()
    bench.step()
    msgs = [m for m in bench.take() if m.get_type() == "STATUSTEXT"]
    assert msgs[0].text == "short one" and msgs[0].id == 0
    chunks = msgs[1:]
    assert len(chunks) == 3 and len({m.id for m in chunks}) == 1 and chunks[0].id != 0
    assert [m.chunk_seq for m in chunks] == [0, 1, 2]
    assert "".join(m.text for m in chunks) == " ".join((text + " with a newline").split())
    # exactly 100 characters: two full chunks, then an empty one ends the text
    bench.link.statustext(MSG.MAV_SEVERITY_INFO, "y" * 100)
    bench.flush()
    bench.step()
    chunks = [m for m in bench.take() if m.get_type() == "STATUSTEXT"]
    assert [len(m.text) for m in chunks] == [50, 50, 0] and [m.chunk_seq for m in chunks] == [0, 1, 2]
    assert len({m.id for m in chunks}) == 1


def test_sys_status_reports_health_and_counters(bench):
    bench.perf.load = 0.25
    bench.flush()
    s = bench.expect("SYS_STATUS")
    assert s.load == 250 and s.onboard_control_sensors_health & MSG.MAV_SYS_STATUS_SENSOR_3D_GYRO
    assert s.voltage_battery == 65535 and s.battery_remaining == -1
    bench.health.plant_ok = False
    bench.flush()
    s = bench.expect("SYS_STATUS")
    assert not s.onboard_control_sensors_health & MSG.MAV_SYS_STATUS_SENSOR_3D_GYRO     # no state: unhealthy
    assert s.onboard_control_sensors_present & MSG.MAV_SYS_STATUS_SENSOR_3D_GYRO


# ------------------------------------------------------------------------------------ GCS-loss failsafe
def _fly_auto(b: LinkBench) -> None:
    assert b.upload([home_item()] + [global_item(*p) for p in TABLE1]) == MSG.MAV_MISSION_ACCEPTED
    assert b.command(MSG.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == MSG.MAV_RESULT_ACCEPTED
    assert b.command(MSG.MAV_CMD_MISSION_START, 0, 0).result == MSG.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize("action, mode", [(2, 9), (1, 16), (0, 3)])
def test_ground_station_loss_failsafe(bench, action, mode):
    bench.params.set("FS_GCS_ACTION", action)
    bench.params.set("FS_GCS_TIMEOUT", 3.0)
    _fly_auto(bench)
    bench.step(60)
    assert bench.health.gcs_ok and bench.core.mode == 3
    bench.auto_heartbeat = False
    t_lost = bench.wall_s
    while bench.health.gcs_ok:                         # heartbeats stop (wall time advances, vehicle time too)
        bench.step()
        assert bench.wall_s - t_lost < 5.0
    assert 2.0 <= bench.wall_s - t_lost <= 3.1         # last heartbeat <= 1 s before t_lost, timeout 3 s
    assert bench.core.mode == mode and bench.core.armed
    if action:
        assert bench.health.failsafe & FAILSAFE_GCS
        assert bench.expect("HEARTBEAT", lambda m: m.system_status == MSG.MAV_STATE_CRITICAL).custom_mode == mode
    sev, text = bench.expect_text(lambda t: t.startswith("Failsafe"))
    assert sev == MSG.MAV_SEVERITY_CRITICAL and "ground station lost" in text
    # the ground station comes back: reported, failsafe cleared, the mode left as it is
    bench.auto_heartbeat = True
    bench.gcs.mav.heartbeat_send(MSG.MAV_TYPE_GCS, MSG.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    bench.step()
    assert bench.health.gcs_ok and not bench.health.failsafe & FAILSAFE_GCS and bench.core.mode == mode
    assert bench.expect_text(lambda t: t.startswith("Ground station regained"))


def test_failsafe_uses_wall_time_also_when_vehicle_time_stands_still(bench):
    bench.params.set("FS_GCS_ACTION", 1)
    bench.params.set("FS_GCS_TIMEOUT", 2.0)
    _fly_auto(bench)
    bench.auto_heartbeat = False
    bench.step(120, dt_us=0, dwall_s=0.025)            # 3 wall seconds, lockstep plant silent too
    assert not bench.health.gcs_ok and bench.core.mode == 16


def test_no_failsafe_before_any_ground_station_was_seen():
    b = LinkBench()
    try:
        b.params.set("FS_GCS_ACTION", 2)
        b.auto_heartbeat = False
        b.expect("HEARTBEAT")                          # the vehicle talks, nobody answers
        b.core.arm(True)
        b.core.set_mode(16)
        b.step(300, dwall_s=0.05)                      # 15 s
        assert b.core.mode == 16 and not b.health.failsafe and not b.health.gcs_ok
    finally:
        b.close()


def test_non_gcs_heartbeats_do_not_count(bench):
    bench.params.set("FS_GCS_ACTION", 1)
    bench.params.set("FS_GCS_TIMEOUT", 1.0)
    _fly_auto(bench)
    bench.auto_heartbeat = False
    for _ in range(100):                               # an onboard computer keeps talking, the GCS is gone
        bench.gcs.mav.heartbeat_send(MSG.MAV_TYPE_ONBOARD_CONTROLLER, MSG.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        bench.step(dwall_s=0.05)
    assert not bench.health.gcs_ok and bench.core.mode == 16


@pytest.mark.parametrize("cls, fields", [
    ("ATTITUDE", (1234, 0.1, -0.2, 3.0, 0.01, 0.02, 0.0)),
    ("LOCAL_POSITION_NED", (99, 1.5, -2.5, 3000.0, 0.0, 0.0, 0.0)),
    ("GLOBAL_POSITION_INT", (1, 384000000, -93000000, -4500, -4500, 10, -3, 2, 18000)),
    ("VFR_HUD", (0.8, 0.8, 359, 100, -10.0, 0.0)),
    ("NAV_CONTROLLER_OUTPUT", (0.0, -20.0, -180, 179, 65535, -1.5, 0.25, 0.0)),
    ("SERVO_OUTPUT_RAW", (5, 0, 1500, 1600, 1100, 1900) + (0,) * 12),
    ("ACTUATOR_OUTPUT_STATUS", (2 ** 40, 15, [120.0, -85.0, 0.0, 0.0] + [0.0] * 28)),
    ("NAMED_VALUE_FLOAT", (55, b"LOOP_HZ", 49.5)),
    ("NAMED_VALUE_FLOAT", (55, b"WAKE_P99XX", 0.0)),
    ("SYS_STATUS", (1, 2, 3, 250, 65535, -1, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0)),
    ("SYSTEM_TIME", (1700000000000000, 2 ** 32 - 1)),
    ("HEARTBEAT", (12, 3, 129, 16, 4, 3)),
])
def test_fast_framing_is_byte_identical_to_pymavlink(cls, fields):
    from firmware_py.link import fastpack as fp
    frames = []

    class Sink:
        def write(self, buf):
            frames.append(bytes(buf))

    sink = Sink()
    sink.mav = MSG.MAVLink(sink, srcSystem=1, srcComponent=1)
    fast = fp.FastSender(sink)
    klass = getattr(fp, cls)
    for seq in (0, 255):
        sink.mav.seq = seq
        fast.send(klass, *fields)
        sink.mav.seq = seq
        getattr(sink.mav, cls.lower() + "_send")(*fields)
        assert frames[-2] == frames[-1]
        assert sink.mav.seq == (seq + 1) % 256
    # and pymavlink decodes it
    m = MSG.MAVLink(None).parse_char(frames[-2])
    assert m is not None and m.get_type() == cls


def test_sys_status_health_bits_follow_ardupilot_not_present_is_healthy(bench):
    """A missing health bit reads as a failure to ground stations even when the subsystem is absent (MAVProxy:
    "fence breach" without GEOFENCE health); health is set for everything not failing, present or not."""
    bench.flush()
    s = bench.expect("SYS_STATUS")
    absent = (MSG.MAV_SYS_STATUS_GEOFENCE, MSG.MAV_SYS_STATUS_LOGGING, MSG.MAV_SYS_STATUS_TERRAIN,
              MSG.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE, MSG.MAV_SYS_STATUS_SENSOR_GPS,
              MSG.MAV_SYS_STATUS_SENSOR_RC_RECEIVER, MSG.MAV_SYS_STATUS_SENSOR_BATTERY)
    for bit in absent:
        assert not s.onboard_control_sensors_present & bit and not s.onboard_control_sensors_enabled & bit, bit
        assert s.onboard_control_sensors_health & bit, bit
    assert not s.onboard_control_sensors_health & MSG.MAV_SYS_STATUS_EXTENSION_USED
    # the warning module's set: AS, MAG, INS, AHRS, TERR, LOG, FEN all healthy on a vehicle with a fresh state
    for bit in (MSG.MAV_SYS_STATUS_SENSOR_3D_MAG, MSG.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
                MSG.MAV_SYS_STATUS_SENSOR_3D_GYRO, MSG.MAV_SYS_STATUS_AHRS):
        assert s.onboard_control_sensors_present & s.onboard_control_sensors_health & bit, bit
    # pre-arm: present and enabled, healthy exactly when arming needs no force (a fresh state, no NaN fault)
    pre = MSG.MAV_SYS_STATUS_PREARM_CHECK
    assert s.onboard_control_sensors_present & s.onboard_control_sensors_enabled & pre
    assert s.onboard_control_sensors_health & pre
    motors = MSG.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    assert s.onboard_control_sensors_health & motors
    bench.health.plant_ok = False
    bench.flush()
    s = bench.expect("SYS_STATUS")
    assert not s.onboard_control_sensors_health & pre
    assert s.onboard_control_sensors_health & MSG.MAV_SYS_STATUS_GEOFENCE        # still no breach
    assert bench.command(MSG.MAV_CMD_COMPONENT_ARM_DISARM, 1).result != MSG.MAV_RESULT_ACCEPTED
    bench.health.plant_ok = True
    bench.core.fault = True
    bench.flush()
    s = bench.expect("SYS_STATUS")
    assert not s.onboard_control_sensors_health & pre and not s.onboard_control_sensors_health & motors
    assert s.onboard_control_sensors_health & MSG.MAV_SYS_STATUS_SENSOR_3D_GYRO
