"""Ground-station link in process over real UDP: HEARTBEAT, AUTOPILOT_VERSION, commands, modes, robustness."""
from __future__ import annotations

import math
import random
import socket

import pytest

from tests.link.gcs_harness import TABLE1, LinkBench, global_item, home_item, mavlink

NAN = float("nan")
CMD = mavlink


def _upload_table1(b: LinkBench) -> None:
    assert b.upload([home_item()] + [global_item(*p) for p in TABLE1]) == mavlink.MAV_MISSION_ACCEPTED


def _heartbeat(b: LinkBench):
    b.flush()
    return b.expect("HEARTBEAT", max_steps=200)


# ------------------------------------------------------------------------------------------- heartbeat
def test_heartbeat_fields_follow_arming_mode_and_failsafe(bench):
    hb = _heartbeat(bench)
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1
    assert hb.type == mavlink.MAV_TYPE_SUBMARINE
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode == mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.custom_mode == 19 and hb.system_status == mavlink.MAV_STATE_STANDBY
    assert hb.mavlink_version == 3
    assert bench.command(CMD.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_ACCEPTED
    assert bench.command(CMD.MAV_CMD_DO_SET_MODE, 1, 16).result == mavlink.MAV_RESULT_ACCEPTED
    hb = _heartbeat(bench)
    assert hb.base_mode == mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == 16 and hb.system_status == mavlink.MAV_STATE_ACTIVE
    bench.health.failsafe = 1                           # e.g. the plant link raised FAILSAFE_PLANT
    assert _heartbeat(bench).system_status == mavlink.MAV_STATE_CRITICAL
    bench.health.failsafe = 0
    bench.params.set("GCS_ARDUPILOT", 0)
    assert _heartbeat(bench).autopilot == mavlink.MAV_AUTOPILOT_GENERIC


def test_pymavlink_reads_arducopter_style_mode_names(bench):
    """With MAV_AUTOPILOT_ARDUPILOTMEGA + MAV_TYPE_SUBMARINE, pymavlink (and MAVProxy) name the modes as ArduSub."""
    bench.command(CMD.MAV_CMD_DO_SET_MODE, 1, 16)
    _heartbeat(bench)
    assert bench.gcs.flightmode == "POSHOLD"
    bench.command(CMD.MAV_CMD_DO_SET_MODE, 1, 9)
    _heartbeat(bench)
    assert bench.gcs.flightmode == "SURFACE"


@pytest.mark.parametrize("how", ["request_message", "capabilities"])
def test_autopilot_version_capabilities(bench, how):
    if how == "request_message":
        ack = bench.command(CMD.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    else:
        ack = bench.command(CMD.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    v = bench.expect("AUTOPILOT_VERSION")
    for cap in (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT, mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST, mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
                mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT):
        assert v.capabilities & cap, cap
    assert not v.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert not v.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    assert v.flight_sw_version >> 16 == 1 and v.uid == 1          # 0.1.0, sysid


# --------------------------------------------------------------------------------------------- commands
def test_unknown_command_is_unsupported_at_once(bench):
    bench.flush()
    bench.gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 10)
    bench.step()                                          # one update answers it
    acks = [m for m in bench.take() if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1 and acks[0].command == mavlink.MAV_CMD_NAV_TAKEOFF
    assert acks[0].result == mavlink.MAV_RESULT_UNSUPPORTED
    assert (acks[0].target_system, acks[0].target_component) == (255, 190)


def test_commands_for_another_vehicle_are_ignored(bench):
    bench.flush()
    bench.gcs.mav.command_long_send(7, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    msgs = bench.collect(5)
    assert not [m for m in msgs if m.get_type() == "COMMAND_ACK"] and not bench.core.armed
    # broadcast (target 0) is for everyone
    assert bench.command(CMD.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_ACCEPTED


def test_arm_disarm_and_its_refusals(bench):
    c = CMD.MAV_CMD_COMPONENT_ARM_DISARM
    assert bench.command(c, NAN).result == mavlink.MAV_RESULT_DENIED          # param1 unset
    assert bench.command(c, 0.5).result == mavlink.MAV_RESULT_DENIED
    bench.health.plant_ok = False                                              # no vehicle state
    assert bench.command(c, 1).result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED and not bench.core.armed
    assert bench.command(c, 1, 21196).result == mavlink.MAV_RESULT_ACCEPTED and bench.core.armed   # forced
    bench.health.plant_ok = True
    assert bench.command(c, 0, NAN, NAN, NAN, NAN, NAN, NAN).result == mavlink.MAV_RESULT_ACCEPTED
    assert not bench.core.armed
    assert bench.command(c, 1, use_int=True).result == mavlink.MAV_RESULT_ACCEPTED and bench.core.armed
    assert bench.expect("STATUSTEXT", lambda m: m.text == "Armed")


@pytest.mark.parametrize("mode", [19, 0, 2, 16, 9])
def test_set_mode_arudsub_numbers(bench, mode):
    ack = bench.command(CMD.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and bench.core.mode == mode
    assert _heartbeat(bench).custom_mode == mode


def test_set_mode_refusals(bench):
    f = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert bench.command(CMD.MAV_CMD_DO_SET_MODE, f, 3).result == mavlink.MAV_RESULT_DENIED   # AUTO, no mission
    assert bench.command(CMD.MAV_CMD_DO_SET_MODE, f, 99).result == mavlink.MAV_RESULT_DENIED
    assert bench.command(CMD.MAV_CMD_DO_SET_MODE, f, 2.5).result == mavlink.MAV_RESULT_DENIED
    assert bench.command(CMD.MAV_CMD_DO_SET_MODE, f, NAN).result == mavlink.MAV_RESULT_DENIED
    assert bench.command(CMD.MAV_CMD_DO_SET_MODE, 0, 16).result == mavlink.MAV_RESULT_DENIED  # no custom flag
    assert bench.core.mode == 19


@pytest.mark.parametrize("main, sub, ardupilot, expected", [
    (4, 4, 1, 3),          # PX4 AUTO.MISSION -> AUTO
    (4, 3, 1, 16),         # PX4 AUTO.LOITER  -> POSHOLD
    (1, 0, 1, 19),         # PX4 MANUAL       -> MANUAL
    (2, 0, 1, 2),          # PX4 ALTCTL       -> ALT_HOLD (ArduSub 2 too)
    (7, 0, 1, 0),          # PX4 STABILIZED   -> STABILIZE
    (3, 0, 0, 16),         # PX4 POSCTL to a generic autopilot -> POSHOLD
    (3, 0, 1, 3),          # the same number to an ArduPilot-type autopilot is ArduSub AUTO
    (3, NAN, 1, 3),        # NaN sub-mode is unset
])
def test_set_mode_px4_main_sub_encoding(bench, main, sub, ardupilot, expected):
    _upload_table1(bench)
    bench.params.set("GCS_ARDUPILOT", ardupilot)
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED   # as MAVSDK sends it
    ack = bench.command(CMD.MAV_CMD_DO_SET_MODE, base, main, sub)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and bench.core.mode == expected
    assert not bench.core.armed                        # the armed bit of base_mode does not arm


def test_px4_modes_without_a_meaning_here_are_denied(bench):
    f = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    for main, sub in ((4, 5), (4, 6), (6, 0), (5, 0), (4, 0)):     # RTL, LAND, OFFBOARD, ACRO, AUTO without sub
        ack = bench.command(CMD.MAV_CMD_DO_SET_MODE, f, main, sub)
        if (main, sub) == (4, 0):
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED and bench.core.mode == 4   # ArduSub GUIDED
        else:
            assert ack.result == mavlink.MAV_RESULT_DENIED, (main, sub)


def test_legacy_set_mode_message(bench):
    f = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    bench.gcs.mav.set_mode_send(1, f, 16)
    ack = bench.expect("COMMAND_ACK", lambda m: m.command == mavlink.MAVLINK_MSG_ID_SET_MODE)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and bench.core.mode == 16
    _upload_table1(bench)
    bench.gcs.mav.set_mode_send(1, f, (4 << 16) | (4 << 24))        # PX4 packing: AUTO.MISSION
    ack = bench.expect("COMMAND_ACK", lambda m: m.command == mavlink.MAVLINK_MSG_ID_SET_MODE)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and bench.core.mode == 3
    bench.gcs.mav.set_mode_send(1, 0, 19)
    ack = bench.expect("COMMAND_ACK", lambda m: m.command == mavlink.MAVLINK_MSG_ID_SET_MODE)
    assert ack.result == mavlink.MAV_RESULT_DENIED and bench.core.mode == 3


def test_mission_start(bench):
    c = CMD.MAV_CMD_MISSION_START
    assert bench.command(c, 0, 0).result == mavlink.MAV_RESULT_DENIED and bench.core.mode == 19    # no mission
    _upload_table1(bench)
    bench.flush()
    assert bench.command(c, NAN, NAN).result == mavlink.MAV_RESULT_ACCEPTED
    assert bench.core.mode == 3 and bench.core.current_seq == 0
    assert bench.expect("MISSION_CURRENT").seq == 1
    assert bench.command(c, 3, 0).result == mavlink.MAV_RESULT_ACCEPTED and bench.core.current_seq == 2
    assert bench.command(c, 9, 0).result == mavlink.MAV_RESULT_DENIED and bench.core.current_seq == 2


def test_do_set_mission_current(bench):
    c = CMD.MAV_CMD_DO_SET_MISSION_CURRENT
    assert bench.command(c, 1).result == mavlink.MAV_RESULT_DENIED           # no mission
    _upload_table1(bench)
    bench.flush()
    assert bench.command(c, 3).result == mavlink.MAV_RESULT_ACCEPTED and bench.core.current_seq == 2
    assert bench.expect("MISSION_CURRENT", lambda m: m.seq == 3).total == 5
    assert bench.command(c, 2, use_int=True).result == mavlink.MAV_RESULT_ACCEPTED and bench.core.current_seq == 1
    assert bench.command(c, 5).result == mavlink.MAV_RESULT_DENIED and bench.core.current_seq == 1
    assert bench.command(c, -1).result == mavlink.MAV_RESULT_ACCEPTED and bench.core.current_seq == 1   # no change
    assert bench.command(c, 0).result == mavlink.MAV_RESULT_ACCEPTED and bench.core.current_seq == 0    # 0 -> first


def test_get_home_position(bench):
    assert bench.command(CMD.MAV_CMD_GET_HOME_POSITION).result == mavlink.MAV_RESULT_ACCEPTED
    h = bench.expect("HOME_POSITION")
    assert (h.latitude, h.longitude, h.altitude) == (384000000, -93000000, 0)
    assert (h.x, h.y, h.z) == (0.0, 0.0, 0.0)


def test_request_message_of_a_stream_and_of_nothing(bench):
    bench.flush()
    assert bench.command(CMD.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION).result == 0
    assert bench.expect("HOME_POSITION")
    ack = bench.command(CMD.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HIL_GPS)
    assert ack.result == mavlink.MAV_RESULT_DENIED


def test_timesync_is_answered_with_vehicle_time(bench):
    bench.flush()
    bench.gcs.mav.timesync_send(0, 123456789)
    m = bench.expect("TIMESYNC", lambda m: m.tc1 != 0)
    assert m.ts1 == 123456789
    assert abs(m.tc1 - bench.t_us * 1000) <= 2 * bench.dt_us * 1000
    # an answer (tc1 != 0) is not answered again
    bench.flush()
    bench.gcs.mav.timesync_send(5, 6)
    assert not [m for m in bench.collect(5) if m.get_type() == "TIMESYNC"]


# ------------------------------------------------------------------------------------------ robustness
def _vehicle_addr(b: LinkBench):
    return next(iter(b.gcs.clients))


def test_malformed_packets_are_counted_and_dropped(bench):
    addr = _vehicle_addr(bench)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        good = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        frame = bytearray(good.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(good))
        frame[-3] ^= 0xFF                                   # break the CRC
        s.sendto(bytes(frame), addr)
        s.sendto(b"\xfd\x09garbage-that-is-not-mavlink", addr)
        s.sendto(bytes(range(256)), addr)
        frame2 = bytearray(good.heartbeat_encode(6, 8, 0, 0, 0).pack(good))
        s.sendto(bytes(frame2[:7]), addr)                   # truncated
        before = bench.link.stats.rx_bad
        bench.collect(5)
        assert bench.link.stats.rx_bad > before
        assert bench.health.gcs_bad >= bench.link.stats.rx_bad - before
        assert not bench.core.armed                         # the broken ARM did nothing
        # the link still works
        assert bench.command(CMD.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_ACCEPTED
    finally:
        s.close()


def test_fuzzed_messages_never_escape_update(bench):
    """Random well-formed messages of every handled type with hostile field values, and random bytes."""
    rng = random.Random(4)
    mav = bench.gcs.mav
    floats = [0.0, -1.0, 1.0, 1e30, -1e30, math.inf, -math.inf, NAN, 3.0, 16.0, 400.0, 65535.0]
    ints = [0, 1, 2, 255, 65535, 2 ** 31 - 1, -2 ** 31]
    addr = _vehicle_addr(bench)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    senders = [
        lambda: mav.command_long_send(1, 1, rng.choice([400, 176, 300, 224, 511, 512, 410, 520, 510, 22]), 0,
                                      *[rng.choice(floats) for _ in range(7)]),
        lambda: mav.command_int_send(1, 1, rng.choice([0, 5, 99]), rng.choice([400, 176, 224, 511]), 0, 0,
                                     *[rng.choice(floats) for _ in range(4)], rng.choice(ints), rng.choice(ints),
                                     rng.choice(floats)),
        lambda: mav.set_mode_send(1, rng.choice([0, 1, 255]), rng.choice([0, 3, 16, 2 ** 32 - 1, 0x04040000])),
        lambda: mav.mission_count_send(1, 1, rng.choice([0, 1, 3, 65535]), rng.choice([0, 1, 2, 255])),
        lambda: mav.mission_item_int_send(1, 1, rng.choice([0, 1, 2, 3, 65535]), rng.choice([0, 1, 3, 5, 6, 10]),
                                          rng.choice([16, 17, 0]), 0, 1, *[rng.choice(floats) for _ in range(4)],
                                          rng.choice(ints), rng.choice(ints), rng.choice(floats), 0),
        lambda: mav.mission_item_send(1, 1, rng.choice([0, 1, 2]), rng.choice([0, 1, 3]), 16, 0, 1,
                                      *[rng.choice(floats) for _ in range(7)], 0),
        lambda: mav.mission_request_int_send(1, 1, rng.choice([0, 1, 7, 65535]), rng.choice([0, 1])),
        lambda: mav.mission_request_send(1, 1, rng.choice([0, 1, 65535]), 0),
        lambda: mav.mission_request_list_send(1, 1, rng.choice([0, 2])),
        lambda: mav.mission_clear_all_send(1, 1, rng.choice([0, 1])),
        lambda: mav.mission_set_current_send(1, 1, rng.choice([0, 1, 65535])),
        lambda: mav.mission_ack_send(1, 1, rng.choice([0, 1, 15]), 0),
        lambda: mav.param_request_read_send(1, 1, rng.choice([b"WP_KU", b"", b"\xff\xfe", b"X" * 16]),
                                            rng.choice([-1, 0, 5, 32767, -32768])),
        lambda: mav.param_set_send(1, 1, rng.choice([b"WP_KU", b"CTL_TYPE", b"NOPE", b"FS_GCS_ACTION"]),
                                   rng.choice(floats), rng.choice([6, 9, 0, 200])),
        lambda: mav.param_request_list_send(1, 1),
        lambda: mav.timesync_send(rng.choice(ints), rng.choice(ints)),
        lambda: mav.heartbeat_send(rng.choice([6, 1, 12]), 8, 0, 0, 0),
        lambda: raw.sendto(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))), addr),
    ]
    try:
        for _ in range(600):
            rng.choice(senders)()
            if rng.random() < 0.3:
                bench.step()
        bench.step(50)
    finally:
        raw.close()
    st = bench.link.stats
    assert st.rx_msgs > 300 and st.rx_errors == 0 and st.tx_errors == 0, st.last_error
    # and the vehicle still answers
    bench.flush()
    assert bench.command(CMD.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0


def test_pymavlink_high_level_helpers_as_mavproxy_uses_them(bench):
    """mavutil's own set_mode (ArduSub names through the heartbeat's type) and arducopter_arm work unchanged."""
    g = bench.gcs
    g.target_system, g.target_component = 1, 1
    _heartbeat(bench)
    assert "POSHOLD" in g.mode_mapping() and g.mode_mapping()["SURFACE"] == 9
    g.set_mode("POSHOLD")
    assert bench.expect("COMMAND_ACK", lambda m: m.command == CMD.MAV_CMD_DO_SET_MODE).result == 0
    g.arducopter_arm()
    assert bench.expect("COMMAND_ACK", lambda m: m.command == CMD.MAV_CMD_COMPONENT_ARM_DISARM).result == 0
    _heartbeat(bench)
    assert g.motors_armed() and g.flightmode == "POSHOLD"


def test_tcp_server_link_follows_the_accepted_connection():
    """--gcs tcpin:...: the ground station connects later; the link polls the accepted socket, not the listener."""
    from tests.conftest import free_udp_port
    from pymavlink import mavutil
    port = free_udp_port()          # a free UDP port number is almost always free for TCP as well
    b = LinkBench(url=f"tcpin:127.0.0.1:{port}")
    try:
        b.step(5)                                   # nobody connected yet: nothing breaks
        g = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190,
                                       retries=0)
        try:
            g.mav.command_long_send(1, 1, CMD.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            for _ in range(200):
                b.step()
                m = g.recv_match(type="COMMAND_ACK", blocking=False)
                if m is not None:
                    break
            assert m is not None and m.result == mavlink.MAV_RESULT_ACCEPTED and b.core.armed
        finally:
            g.close()
    finally:
        b.close()


def test_a_flood_is_taken_in_bounded_slices(bench):
    """250 requests at once (what a default-sized UDP receive buffer holds): each update takes at most
    MAX_RX_PER_UPDATE of them, and all are answered in the end."""
    from firmware_py.link import gcs as gcs_mod
    bench.flush()
    for _ in range(250):
        bench.gcs.mav.param_request_read_send(1, 1, b"WP_KU", -1)
    before = bench.link.stats.rx_msgs
    bench.link.update(bench.t_us, bench.wall_s)
    taken = bench.link.stats.rx_msgs - before
    assert 1 <= taken <= gcs_mod.MAX_RX_PER_UPDATE
    got = 0
    for _ in range(400):
        bench.step()
        got = len([m for m in bench.inbox if m.get_type() == "PARAM_VALUE"])
        if got >= 250:
            break
    assert bench.link.stats.rx_msgs - before == 250 and got == 250


def test_link_traffic_leaves_no_cyclic_garbage(bench):
    """The process runs with the collector disabled (gc.freeze + gc.disable): the link must not create cycles."""
    import gc
    items = [home_item()] + [global_item(*p) for p in TABLE1]
    bench.upload(items)
    bench.download()
    gc.collect()
    gc.disable()
    try:
        for _ in range(2):
            bench.upload(items)
            bench.download()
            bench.download(use_int=False)
            bench.command(CMD.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            bench.command(CMD.MAV_CMD_DO_SET_MODE, 1, 16)
            bench.command(CMD.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            bench.command(CMD.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 50_000)
            bench.command(CMD.MAV_CMD_NAV_TAKEOFF)                      # unsupported
            bench.gcs.mav.param_request_list_send(1, 1)
            bench.gcs.mav.param_set_send(1, 1, b"WP_KU", 99.0, 9)      # refused
            bench.gcs.mav.timesync_send(0, 5)
            bench.link.statustext(6, "x" * 120)                         # chunked
            bad = list(items)
            bad[2] = {**bad[2], "z": 5.0}                               # above the surface: refused
            assert bench.upload(bad) == mavlink.MAV_MISSION_INVALID_PARAM7
            bench.step(100)
            bench.flush()
        assert gc.collect() == 0
    finally:
        gc.enable()
