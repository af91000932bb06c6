"""Mission protocol over real UDP, in process: upload/download round trips, re-requests, timeouts, refusals."""
from __future__ import annotations

import math

import pytest

from firmware_py.link import mission_protocol as mp
from tests.link.gcs_harness import TABLE1, LinkBench, global_item, home_item, local_item, mavlink

NAN = float("nan")


def table1_global(**kw) -> list[dict]:
    return [home_item()] + [global_item(*p, **kw) for p in TABLE1]


def core_points(b: LinkBench) -> list[tuple]:
    return [(w.x, w.y, w.z, w.radius_m, w.hold_s) for w in b.core.mission()]


def assert_table1_in_core(b: LinkBench, radius=0.0, hold=0.0, tol=0.012):
    pts = core_points(b)
    assert len(pts) == 4
    for (x, y, z, r, h), (n, e, d) in zip(pts, TABLE1):
        assert (x, y, z) == pytest.approx((n, e, d), abs=tol)
        assert (r, h) == (radius, hold)


# ----------------------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("frame", [mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_INT,
                                   mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL])
def test_round_trip_global_frames(bench, frame):
    items = table1_global(frame=frame, param1=2.0, param2=3.0)
    assert bench.upload(items) == mavlink.MAV_MISSION_ACCEPTED
    assert_table1_in_core(bench, radius=3.0, hold=2.0)
    assert bench.expect("STATUSTEXT", lambda m: m.text == "Mission accepted: 4 waypoints")
    got = bench.download()
    assert [m.seq for m in got] == [0, 1, 2, 3, 4]
    assert (got[0].frame, got[0].x, got[0].y, got[0].z) == (mavlink.MAV_FRAME_GLOBAL, 384000000, -93000000, 0.0)
    for sent, m in zip(items[1:], got[1:]):
        assert (m.frame, m.command, m.x, m.y, m.z) == (frame, 16, sent["x"], sent["y"], sent["z"])
        assert (m.param1, m.param2, m.param3) == (2.0, 3.0, 0.0) and math.isnan(m.param4)
        assert m.mission_type == 0 and m.autocontinue == 1


def test_round_trip_local_ned_int_and_float(bench):
    items = [home_item()] + [local_item(*p) for p in TABLE1]
    assert bench.upload(items) == mavlink.MAV_MISSION_ACCEPTED
    assert_table1_in_core(bench, tol=1e-9)                      # metres * 1e4: exact for whole metres
    got = bench.download()
    for (n, e, d), m in zip(TABLE1, got[1:]):
        assert (m.frame, m.x, m.y, m.z) == (mavlink.MAV_FRAME_LOCAL_NED, round(n * 1e4), round(e * 1e4), d)
    # legacy float items: metres as they are
    floats = [dict(frame=mavlink.MAV_FRAME_GLOBAL, x=38.4, y=-9.3, z=0.0)] + [
        dict(frame=mavlink.MAV_FRAME_LOCAL_NED, x=n + 0.25, y=e - 0.5, z=d) for n, e, d in TABLE1]
    assert bench.upload(floats, use_int=False) == mavlink.MAV_MISSION_ACCEPTED
    want = [(n + 0.25, e - 0.5, d) for n, e, d in TABLE1]          # exact in float32
    assert [p[:3] for p in core_points(bench)] == want
    got = bench.download(use_int=False)
    assert [(m.x, m.y, m.z) for m in got[1:]] == want


def test_legacy_item_upload_is_answered_with_legacy_requests(bench):
    bench.gcs.mav.mission_count_send(1, 1, 3, 0)
    first = bench.expect({"MISSION_REQUEST_INT", "MISSION_REQUEST"})
    assert first.get_type() == "MISSION_REQUEST_INT" and first.seq == 0
    bench.send_item(dict(frame=0, x=38.4, y=-9.3, z=0.0), 0, use_int=False)
    nxt = bench.expect({"MISSION_REQUEST_INT", "MISSION_REQUEST"})
    assert nxt.get_type() == "MISSION_REQUEST" and nxt.seq == 1


def test_depth_is_negative_altitude_and_altitude_zero_is_the_surface(bench):
    items = [home_item(), global_item(5.0, 5.0, 0.0), global_item(6.0, 6.0, 2999.0)]
    assert bench.upload(items) == mavlink.MAV_MISSION_ACCEPTED
    assert [p[2] for p in core_points(bench)] == [0.0, 2999.0]


# ------------------------------------------------------------------------------------- lossy uploads
def test_a_dropped_request_is_sent_again(bench):
    items = table1_global()
    mav = bench.gcs.mav
    mav.mission_count_send(1, 1, len(items), 0)
    seen = []
    ignored = False
    while True:
        m = bench.expect({"MISSION_REQUEST_INT", "MISSION_ACK"})
        if m.get_type() == "MISSION_ACK":
            break
        seen.append((m.seq, round(bench.wall_s, 2)))
        if m.seq == 2 and not ignored:
            ignored = True                 # the ground station "loses" this request
            continue
        bench.send_item(items[m.seq], m.seq)
    assert m.type == mavlink.MAV_MISSION_ACCEPTED
    seqs = [s for s, _ in seen]
    assert seqs == [0, 1, 2, 2, 3, 4]
    (_, t_first), (_, t_again) = [x for x in seen if x[0] == 2]
    assert mp.RETRY_S <= t_again - t_first <= mp.RETRY_S + 0.1      # re-requested after ~300 ms of silence
    assert_table1_in_core(bench)


def test_a_late_duplicate_item_is_ignored_not_fatal(bench):
    """Our re-request crossed the ground station's (slow) answer: the item arrives twice."""
    items = table1_global()
    mav = bench.gcs.mav
    mav.mission_count_send(1, 1, len(items), 0)
    while True:
        m = bench.expect({"MISSION_REQUEST_INT", "MISSION_ACK"})
        if m.get_type() == "MISSION_ACK":
            break
        bench.send_item(items[m.seq], m.seq)
        if m.seq == 1:
            bench.send_item(items[1], 1)
    assert m.type == mavlink.MAV_MISSION_ACCEPTED and len(core_points(bench)) == 4


def test_the_last_item_repeated_after_the_ack_is_acknowledged_again(bench):
    items = table1_global()
    assert bench.upload(items) == mavlink.MAV_MISSION_ACCEPTED
    bench.flush()
    bench.send_item(items[-1], len(items) - 1)      # our ACK was lost: the ground station repeats the last item
    ack = bench.expect("MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED and len(core_points(bench)) == 4
    assert bench.link.missions.uploads_ok == 1


def test_an_interrupted_upload_times_out_and_keeps_the_old_mission(bench):
    assert bench.upload(table1_global()) == mavlink.MAV_MISSION_ACCEPTED
    old = core_points(bench)
    mav = bench.gcs.mav
    new = [home_item(), global_item(1, 1, 1), global_item(2, 2, 2), global_item(3, 3, 3)]
    mav.mission_count_send(1, 1, len(new), 0)
    for _ in range(2):
        m = bench.expect("MISSION_REQUEST_INT")
        bench.send_item(new[m.seq], m.seq)
    t_last = bench.wall_s
    ack = bench.expect("MISSION_ACK", max_steps=400)                # then the ground station goes silent
    assert ack.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert mp.TIMEOUT_S <= bench.wall_s - t_last <= mp.TIMEOUT_S + 0.1
    assert core_points(bench) == old and bench.link.missions.upload is None
    assert [(m.seq, m.x) for m in bench.download()][1:] == [(i + 1, it["x"]) for i, it in
                                                             enumerate(table1_global()[1:])]


def test_the_ground_station_may_cancel_its_upload(bench):
    assert bench.upload(table1_global()) == mavlink.MAV_MISSION_ACCEPTED
    old = core_points(bench)
    bench.gcs.mav.mission_count_send(1, 1, 3, 0)
    m = bench.expect("MISSION_REQUEST_INT")
    bench.send_item(home_item(), m.seq)
    bench.expect("MISSION_REQUEST_INT", lambda m: m.seq == 1)
    bench.gcs.mav.mission_ack_send(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0)
    bench.step(3)
    assert bench.link.missions.upload is None and core_points(bench) == old
    bench.flush()
    assert not [m for m in bench.collect(30) if m.get_type() == "MISSION_REQUEST_INT"]   # no more requests


def test_a_repeated_count_restarts_the_upload(bench):
    mav = bench.gcs.mav
    mav.mission_count_send(1, 1, 5, 0)
    bench.expect("MISSION_REQUEST_INT", lambda m: m.seq == 0)
    assert bench.upload([home_item(), global_item(3, 3, 3)]) == mavlink.MAV_MISSION_ACCEPTED
    assert len(core_points(bench)) == 1


# ------------------------------------------------------------------------------------------- refusals
BAD_ITEMS = [
    ("terrain frame", dict(frame=mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    ("loiter", dict(command=mavlink.MAV_CMD_NAV_LOITER_UNLIM), mavlink.MAV_MISSION_UNSUPPORTED),
    ("negative hold", dict(param1=-5.0), mavlink.MAV_MISSION_INVALID_PARAM1),
    ("infinite radius", dict(param2=math.inf), mavlink.MAV_MISSION_INVALID_PARAM2),
    ("infinite pass radius", dict(param3=-math.inf), mavlink.MAV_MISSION_INVALID_PARAM3),
    ("infinite yaw", dict(param4=math.inf), mavlink.MAV_MISSION_INVALID_PARAM4),
    ("latitude", dict(x=950000000), mavlink.MAV_MISSION_INVALID_PARAM5_X),
    ("longitude", dict(y=1850000000), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
    ("unreachable", dict(x=386000000), mavlink.MAV_MISSION_INVALID_PARAM5_X),      # 22 km north
    ("depth nan", dict(z=NAN), mavlink.MAV_MISSION_INVALID_PARAM7),
    ("above the surface", dict(z=3.0), mavlink.MAV_MISSION_INVALID_PARAM7),
    ("below rated depth", dict(z=-3500.0), mavlink.MAV_MISSION_INVALID_PARAM7),
]


@pytest.mark.parametrize("what, change, result", BAD_ITEMS, ids=[c[0] for c in BAD_ITEMS])
def test_a_bad_item_ends_the_upload_with_its_code_and_keeps_the_old_mission(bench, what, change, result):
    assert bench.upload(table1_global()) == mavlink.MAV_MISSION_ACCEPTED
    old = core_points(bench)
    items = table1_global()
    items[2] = {**items[2], **change}
    assert bench.upload(items) == result
    assert core_points(bench) == old
    assert bench.link.missions.upload is None
    assert bench.expect("STATUSTEXT", lambda m: m.text.startswith("Mission upload failed: item 2"))


def test_the_mission_depth_and_distance_limits_are_parameters(bench):
    bench.params.set("MIS_MAX_DEPTH", 15.0)
    assert bench.upload(table1_global()) == mavlink.MAV_MISSION_INVALID_PARAM7        # waypoint 2 is 20 m deep
    bench.params.set("MIS_MAX_DEPTH", 3000.0)
    bench.params.set("MIS_MAX_DIST", 50.0)
    assert bench.upload(table1_global()) == mavlink.MAV_MISSION_INVALID_PARAM5_X      # waypoint 3 is 70 m out
    bench.params.set("MIS_MAX_DIST", 5000.0)
    assert bench.upload(table1_global()) == mavlink.MAV_MISSION_ACCEPTED


def test_out_of_sequence_item_is_invalid_sequence(bench):
    assert bench.upload(table1_global()) == mavlink.MAV_MISSION_ACCEPTED
    old = core_points(bench)
    items = table1_global()
    bench.gcs.mav.mission_count_send(1, 1, len(items), 0)
    bench.expect("MISSION_REQUEST_INT")
    bench.send_item(items[0], 0)
    bench.expect("MISSION_REQUEST_INT", lambda m: m.seq == 1)
    bench.send_item(items[3], 3)                                   # skips 1 and 2
    assert bench.expect("MISSION_ACK").type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    assert core_points(bench) == old


def test_too_many_items_is_no_space(bench):
    bench.gcs.mav.mission_count_send(1, 1, 300, 0)
    assert bench.expect("MISSION_ACK").type == mavlink.MAV_MISSION_NO_SPACE
    assert bench.link.missions.upload is None


def test_a_second_uploader_is_denied_while_the_first_continues(bench):
    other = mavlink.MAVLink(bench.gcs, srcSystem=254, srcComponent=190)   # a second ground station on the link
    items = table1_global()
    bench.gcs.mav.mission_count_send(1, 1, len(items), 0)
    m = bench.expect("MISSION_REQUEST_INT")
    bench.send_item(items[0], 0)
    other.mission_count_send(1, 1, 2, 0)
    other.mission_clear_all_send(1, 1, 0)
    acks = []
    while True:
        m = bench.expect({"MISSION_REQUEST_INT", "MISSION_ACK"})
        if m.get_type() == "MISSION_ACK":
            acks.append((m.target_system, m.type))
            if m.target_system == 255:
                break
            continue
        bench.send_item(items[m.seq], m.seq)
    assert acks == [(254, mavlink.MAV_MISSION_DENIED), (254, mavlink.MAV_MISSION_DENIED),
                    (255, mavlink.MAV_MISSION_ACCEPTED)]
    assert len(core_points(bench)) == 4


def test_fence_and_rally_transfers_are_unsupported(bench):
    bench.gcs.mav.mission_count_send(1, 1, 3, mavlink.MAV_MISSION_TYPE_FENCE)
    ack = bench.expect("MISSION_ACK")
    assert (ack.type, ack.mission_type) == (mavlink.MAV_MISSION_UNSUPPORTED, mavlink.MAV_MISSION_TYPE_FENCE)
    bench.gcs.mav.mission_request_list_send(1, 1, mavlink.MAV_MISSION_TYPE_RALLY)
    ack = bench.expect("MISSION_ACK")
    assert (ack.type, ack.mission_type) == (mavlink.MAV_MISSION_UNSUPPORTED, mavlink.MAV_MISSION_TYPE_RALLY)


def test_a_mission_for_another_vehicle_is_not_ours(bench):
    bench.flush()
    bench.gcs.mav.mission_count_send(9, 1, 3, 0)
    assert not [m for m in bench.collect(10) if m.get_type().startswith("MISSION_REQUEST")]


# ------------------------------------------------------------------------------------------- download
def test_a_burst_of_download_requests_is_answered_item_by_item(bench):
    """MAVProxy asks for every item at once; any order, duplicates too."""
    assert bench.upload(table1_global()) == mavlink.MAV_MISSION_ACCEPTED
    bench.flush()
    mav = bench.gcs.mav
    mav.mission_request_list_send(1, 1, 0)
    assert bench.expect("MISSION_COUNT").count == 5
    for seq in (4, 0, 3, 1, 2, 2):
        mav.mission_request_int_send(1, 1, seq, 0)
    got = [bench.expect("MISSION_ITEM_INT") for _ in range(6)]
    assert [m.seq for m in got] == [4, 0, 3, 1, 2, 2]
    mav.mission_request_int_send(1, 1, 5, 0)                  # beyond the end
    assert bench.expect("MISSION_ACK").type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    mav.mission_ack_send(1, 1, 0, 0)
    bench.step(3)
    assert bench.link.stats.rx_errors == 0


def test_download_with_a_large_mission(bench):
    items = [home_item()] + [global_item(k * 0.5, -k * 0.25, 1 + k % 7) for k in range(1, 201)]
    assert bench.upload(items) == mavlink.MAV_MISSION_ACCEPTED
    bench.flush()
    mav = bench.gcs.mav
    mav.mission_request_list_send(1, 1, 0)
    assert bench.expect("MISSION_COUNT").count == 201
    for seq in range(201):
        mav.mission_request_int_send(1, 1, seq, 0)       # all 201 requests before the vehicle runs once
    got = {}
    for _ in range(201):
        m = bench.expect("MISSION_ITEM_INT")
        got[m.seq] = m
    assert sorted(got) == list(range(201))
    assert all((got[s].x, got[s].y, got[s].z) == (items[s]["x"], items[s]["y"], items[s]["z"]) for s in range(1, 201))


def test_clear_all(bench):
    assert bench.upload(table1_global()) == mavlink.MAV_MISSION_ACCEPTED
    bench.gcs.mav.mission_clear_all_send(1, 1, 0)
    assert bench.expect("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
    assert core_points(bench) == []
    got = bench.download()
    assert [m.seq for m in got] == [0]                         # home stays, as on ArduPilot
    assert bench.upload([home_item()] + [global_item(*TABLE1[0])]) == mavlink.MAV_MISSION_ACCEPTED
    assert bench.upload([]) == mavlink.MAV_MISSION_ACCEPTED           # MISSION_COUNT 0 also clears
    assert core_points(bench) == []


def test_mission_set_current_and_mission_current(bench):
    assert bench.upload(table1_global()) == mavlink.MAV_MISSION_ACCEPTED
    bench.flush()
    bench.gcs.mav.mission_set_current_send(1, 1, 3)
    cur = bench.expect("MISSION_CURRENT", lambda m: m.seq == 3)
    assert cur.total == 5 and bench.core.current_seq == 2
    assert cur.mission_state == mavlink.MISSION_STATE_PAUSED and cur.mission_mode == 0
    bench.gcs.mav.mission_set_current_send(1, 1, 7)
    assert bench.expect("STATUSTEXT", lambda m: "no such item" in m.text)
    assert bench.core.current_seq == 2
    bench.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    bench.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 3)
    bench.flush()
    cur = bench.expect("MISSION_CURRENT")
    assert cur.mission_state == mavlink.MISSION_STATE_ACTIVE and cur.mission_mode == 1


def test_item_reached_events_follow_the_core(bench):
    """The core accepts waypoints when the vehicle is inside the circle and the depth tolerance (eq. 6)."""
    assert bench.upload([home_item()] + [local_item(*p) for p in TABLE1]) == mavlink.MAV_MISSION_ACCEPTED
    bench.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert bench.command(mavlink.MAV_CMD_MISSION_START, 0, 0).result == mavlink.MAV_RESULT_ACCEPTED
    bench.flush()
    st = bench.core.state
    reached = []
    for n, e, d in TABLE1[:3]:
        st.x, st.y, st.z = n, e, d                # the vehicle "is" at the waypoint
        bench.core.step(0.02)
        reached.append(bench.expect("MISSION_ITEM_REACHED").seq)
        cur = bench.expect("MISSION_CURRENT", lambda m, r=reached[-1]: m.seq == r + 1)
        assert cur.total == 5
    assert reached == [1, 2, 3]
    assert bench.core.reached_count == 3


def test_qgc_wpl_file_uploaded_the_mavproxy_way(bench, tmp_path):
    """pymavlink's mavwp reads a QGC WPL 110 file (seq 0 home) and yields the items MAVProxy sends."""
    from pymavlink import mavwp
    from auv_common.geo import global_from_ned
    lines = ["QGC WPL 110", "0\t1\t0\t16\t0\t0\t0\t0\t38.4\t-9.3\t0\t1"]
    for i, (n, e, d) in enumerate(TABLE1, 1):
        lat, lon = global_from_ned(n, e, 38.40, -9.30)
        lines.append(f"{i}\t0\t3\t16\t0\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t{-d}\t1")
    path = tmp_path / "table1.waypoints"
    path.write_text("\n".join(lines) + "\n")
    wpl = mavwp.MAVWPLoader(target_system=1, target_component=1)
    assert wpl.load(str(path)) == 5
    bench.gcs.mav.mission_count_send(1, 1, wpl.count(), 0)
    while True:
        m = bench.expect({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"})
        if m.get_type() == "MISSION_ACK":
            break
        bench.gcs.mav.send(wpl.wp(m.seq))              # MISSION_ITEM (float), as loaded
    assert m.type == mavlink.MAV_MISSION_ACCEPTED
    assert wpl.wp(1).get_type() == "MISSION_ITEM"
    assert_table1_in_core(bench, tol=0.45)     # float32 latitude: steps of 3.8e-6 deg = 0.42 m at 38 deg


def test_a_download_during_an_upload_serves_the_active_mission(bench):
    assert bench.upload(table1_global()) == mavlink.MAV_MISSION_ACCEPTED
    bench.gcs.mav.mission_count_send(1, 1, 3, 0)                 # a new upload starts ...
    bench.expect("MISSION_REQUEST_INT", lambda m: m.seq == 0)
    bench.gcs.mav.mission_request_int_send(1, 1, 4, 0)           # ... and the old mission is still the one served
    m = bench.expect("MISSION_ITEM_INT")
    assert (m.seq, m.x, m.z) == (4, table1_global()[4]["x"], 0.0)
    assert bench.link.missions.upload is not None and len(core_points(bench)) == 4


# ------------------------------------------------------------------ generic autopilot: waypoints from seq 0
@pytest.fixture
def generic(bench):
    """GCS_ARDUPILOT = 0: the mission protocol's own numbering (PX4's), no home item on the wire."""
    bench.params.set("GCS_ARDUPILOT", 0.0)
    return bench


def test_generic_numbering_upload_download_round_trip(generic):
    b = generic
    items = [global_item(*p, param2=3.0) for p in TABLE1]        # no home item: seq 0 is the first waypoint
    assert b.upload(items) == mavlink.MAV_MISSION_ACCEPTED
    assert_table1_in_core(b, radius=3.0)
    assert b.expect("STATUSTEXT", lambda m: m.text == "Mission accepted: 4 waypoints")
    got = b.download()
    assert [m.seq for m in got] == [0, 1, 2, 3]
    for sent, m in zip(items, got):
        assert (m.frame, m.x, m.y, m.z, m.param2) == (sent["frame"], sent["x"], sent["y"], sent["z"], 3.0)
    assert [m.current for m in got] == [1, 0, 0, 0]               # the first waypoint is the current one
    b.gcs.mav.mission_request_int_send(1, 1, 4, 0)                  # one past the end
    assert b.expect("MISSION_ACK").type == mavlink.MAV_MISSION_INVALID_SEQUENCE


def test_generic_numbering_current_start_reached_and_errors(generic):
    b = generic
    assert b.upload([local_item(*p) for p in TABLE1]) == mavlink.MAV_MISSION_ACCEPTED
    b.flush()
    b.gcs.mav.mission_set_current_send(1, 1, 2)
    cur = b.expect("MISSION_CURRENT", lambda m: m.seq == 2)
    assert cur.total == 4 and b.core.current_seq == 2
    b.gcs.mav.mission_set_current_send(1, 1, 4)                     # no item 4 of 0..3
    assert b.expect("STATUSTEXT", lambda m: "no such item" in m.text)
    assert b.core.current_seq == 2
    b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert b.command(mavlink.MAV_CMD_MISSION_START, 0, 0).result == mavlink.MAV_RESULT_ACCEPTED
    assert b.core.current_seq == 0                                  # MISSION_START 0: the first waypoint
    assert b.command(mavlink.MAV_CMD_MISSION_START, 4, 0).result == mavlink.MAV_RESULT_DENIED
    b.flush()
    st = b.core.state
    n, e, d = TABLE1[0]
    st.x, st.y, st.z = n, e, d
    b.core.step(0.02)
    assert b.expect("MISSION_ITEM_REACHED").seq == 0
    assert b.expect("MISSION_CURRENT", lambda m: m.seq == 1).total == 4
    # an error names the item by its number on the wire
    items = [local_item(*p) for p in TABLE1]
    items[1] = {**items[1], "z": 5000.0}
    assert b.upload(items) == mavlink.MAV_MISSION_INVALID_PARAM7
    assert b.expect("STATUSTEXT", lambda m: m.text.startswith("Mission upload failed: item 1:"))
    assert len(core_points(b)) == 4                                 # the old mission stays


def test_generic_numbering_capacity(generic):
    from firmware_py.mission import store as ms
    b = generic
    b.gcs.mav.mission_count_send(1, 1, ms.MAX_WAYPOINTS + 1, 0)     # one more waypoint than the core holds
    assert b.expect("MISSION_ACK").type == mavlink.MAV_MISSION_NO_SPACE
    b.gcs.mav.mission_count_send(1, 1, ms.MAX_WAYPOINTS, 0)         # exactly as many: requested from seq 0
    assert b.expect("MISSION_REQUEST_INT").seq == 0
