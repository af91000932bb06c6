"""GUIDED targets over the ground-station link, in process over real UDP: SET_POSITION_TARGET_LOCAL_NED and
_GLOBAL_INT, ArduPilot's guided goto (MISSION_ITEM_INT with current = 2) and MAV_CMD_DO_REPOSITION."""
from __future__ import annotations

import math

import pytest

from auv_common.geo import global_from_ned
from firmware_py.flight.modes import Mode
from tests.link.gcs_harness import HOME, TABLE1, LinkBench, global_item, home_item, mavlink

NAN = float("nan")
POS_ONLY = 0b110111111000                      # velocity, acceleration, yaw and yaw rate ignored


def _guided(b: LinkBench, x=0.0, y=0.0, z=0.0, psi=0.0) -> None:
    st = b.core.state
    st.x, st.y, st.z, st.psi = x, y, z, psi
    assert b.command(mavlink.MAV_CMD_DO_SET_MODE, 1, Mode.GUIDED).result == mavlink.MAV_RESULT_ACCEPTED
    assert b.core.mode == Mode.GUIDED


def _local(b: LinkBench, x, y, z, frame=mavlink.MAV_FRAME_LOCAL_NED, mask=POS_ONLY, target=1) -> None:
    b.gcs.mav.set_position_target_local_ned_send(0, target, 1, frame, mask, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0)
    b.step()


def _hold_point(b: LinkBench) -> tuple[float, float, float]:
    g = b.core.guidance
    return g.tx, g.ty, g.tz


def test_local_targets_in_three_frames_and_their_feedback(bench):
    _guided(bench, 5.0, 5.0, 2.0, psi=math.pi / 2)   # heading east
    assert _hold_point(bench) == (5.0, 5.0, 2.0)      # GUIDED starts by holding where it is entered
    bench.flush()
    _local(bench, 40.0, -20.0, 8.0)
    assert _hold_point(bench) == (40.0, -20.0, 8.0)
    fb = bench.expect("POSITION_TARGET_LOCAL_NED")
    assert (fb.x, fb.y, fb.z, fb.coordinate_frame) == (40.0, -20.0, 8.0, mavlink.MAV_FRAME_LOCAL_NED)
    _local(bench, 10.0, 0.0, 1.0, frame=mavlink.MAV_FRAME_LOCAL_OFFSET_NED)
    assert _hold_point(bench) == pytest.approx((15.0, 5.0, 3.0))
    _local(bench, 10.0, 2.0, 0.0, frame=mavlink.MAV_FRAME_BODY_OFFSET_NED)   # 10 m ahead (east), 2 m right (south)
    assert _hold_point(bench) == pytest.approx((3.0, 15.0, 2.0))
    # an ignored axis keeps the current target's value: a depth-only change
    _local(bench, 0.0, 0.0, 6.0, mask=POS_ONLY | 0b011)
    assert _hold_point(bench) == pytest.approx((3.0, 15.0, 6.0))
    assert bench.link.guided.accepted == 4


def test_a_global_target_is_converted_about_home(bench):
    _guided(bench)
    lat, lon = global_from_ned(30.0, -10.0, *HOME)
    bench.gcs.mav.set_position_target_global_int_send(0, 1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                       POS_ONLY, round(lat * 1e7), round(lon * 1e7), -12.0,
                                                       0, 0, 0, 0, 0, 0, 0, 0)
    bench.step()
    n, e, d = _hold_point(bench)
    assert n == pytest.approx(30.0, abs=0.02) and e == pytest.approx(-10.0, abs=0.02) and d == 12.0


def test_bad_or_ignored_targets_change_nothing_and_say_why_once_a_second(bench):
    _guided(bench, 1.0, 2.0, 3.0)
    _local(bench, 0.0, 0.0, -4.0)                                             # above the surface
    assert _hold_point(bench) == (1.0, 2.0, 3.0)
    _, text = bench.expect_text(lambda t: t.startswith("Position target refused"))
    assert "above the surface" in text and "item" not in text
    _local(bench, 9000.0, 0.0, 5.0)                                           # a second refusal in the same second
    _local(bench, 0.0, 0.0, 0.0, mask=0b111)                                  # velocity only: not supported
    _local(bench, 0.0, 0.0, 0.0, frame=mavlink.MAV_FRAME_BODY_FRD)            # frame 12
    _local(bench, 7.0, 7.0, 7.0, target=9)                                    # another vehicle's
    _local(bench, NAN, 1.0, 1.0)                                              # not finite
    _local(bench, 1.0, float("inf"), 1.0, frame=mavlink.MAV_FRAME_LOCAL_OFFSET_NED)
    assert _hold_point(bench) == (1.0, 2.0, 3.0)
    g = bench.link.guided
    assert (g.refused, g.accepted) == (6, 0)
    texts = [m for m in bench.take() if m.get_type() == "STATUSTEXT"]
    assert texts == []                                                        # said once in that second
    bench.step(60)                                                            # 1.2 s later: said again
    _local(bench, 9000.0, 0.0, 5.0)
    _, text = bench.expect_text(lambda t: t.startswith("Position target refused"))
    assert "from home" in text
    # outside GUIDED a target is ignored, as ArduSub does
    assert bench.command(mavlink.MAV_CMD_DO_SET_MODE, 1, Mode.POSHOLD).result == mavlink.MAV_RESULT_ACCEPTED
    before = _hold_point(bench)
    bench.step(60)
    _local(bench, 20.0, 20.0, 5.0)
    assert _hold_point(bench) == before and g.ignored == 1
    bench.expect_text(lambda t: t == "Position target ignored: not in GUIDED")


def test_guided_goto_mission_item_is_acked_and_leaves_the_mission_alone(bench):
    assert bench.upload([home_item()] + [global_item(*p) for p in TABLE1]) == mavlink.MAV_MISSION_ACCEPTED
    mission = bench.core.mission()
    bench.flush()
    bench.send_item(global_item(25.0, 35.0, 6.0, current=2), 0)                # not in GUIDED: refused
    bench.step()
    assert bench.expect("MISSION_ACK").type == mavlink.MAV_MISSION_ERROR
    _guided(bench)
    bench.send_item(global_item(25.0, 35.0, 6.0, current=2), 0)
    bench.step()
    assert bench.expect("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
    n, e, d = _hold_point(bench)
    assert n == pytest.approx(25.0, abs=0.02) and e == pytest.approx(35.0, abs=0.02) and d == 6.0
    bench.send_item(global_item(25.0, 35.0, 5000.0, current=2), 0)             # below the rated depth
    bench.step()
    assert bench.expect("MISSION_ACK").type == mavlink.MAV_MISSION_INVALID_PARAM7
    assert bench.core.mission() == mission and bench.link.missions.store.count == len(TABLE1) + 1


def test_do_reposition_changes_mode_when_asked_and_keeps_unset_parts(bench):
    bench.core.state.x, bench.core.state.y, bench.core.state.z = 2.0, 3.0, 4.0
    lat, lon = global_from_ned(-15.0, 12.0, *HOME)
    x, y = round(lat * 1e7), round(lon * 1e7)
    c = mavlink.MAV_CMD_DO_REPOSITION
    # not in GUIDED and no change-mode flag: denied
    assert bench.command(c, -1, 0, 0, NAN, 0, 0, -5.0, use_int=True, x=x, y=y).result == mavlink.MAV_RESULT_DENIED
    assert bench.core.mode != Mode.GUIDED
    ack = bench.command(c, -1, 1, 0, NAN, 0, 0, -5.0, use_int=True, x=x, y=y)   # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and bench.core.mode == Mode.GUIDED
    n, e, d = _hold_point(bench)
    assert n == pytest.approx(-15.0, abs=0.02) and e == pytest.approx(12.0, abs=0.02) and d == 5.0
    # COMMAND_LONG, degrees; NaN altitude keeps the depth, NaN lat/lon keep the position
    lat2, lon2 = global_from_ned(1.0, 1.0, *HOME)
    assert bench.command(c, -1, 0, 0, NAN, lat2, lon2, NAN).result == mavlink.MAV_RESULT_ACCEPTED
    n, e, d = _hold_point(bench)
    assert n == pytest.approx(1.0, abs=0.02) and e == pytest.approx(1.0, abs=0.02) and d == 5.0
    assert bench.command(c, -1, 0, 0, NAN, NAN, NAN, -9.0).result == mavlink.MAV_RESULT_ACCEPTED
    n, e, d = _hold_point(bench)
    assert n == pytest.approx(1.0, abs=0.02) and e == pytest.approx(1.0, abs=0.02) and d == 9.0
    assert bench.command(c, -1, 0, 0, NAN, lat2, lon2, 3.0).result == mavlink.MAV_RESULT_DENIED   # above surface
    assert bench.command(c, -1, 0, 0, NAN, float("inf"), lon2, -3.0).result == mavlink.MAV_RESULT_DENIED
    assert bench.command(c, -1, 0.5, 0, NAN, lat2, lon2, -3.0).result == mavlink.MAV_RESULT_DENIED   # bad flags
    assert _hold_point(bench)[2] == 9.0


def test_entering_guided_again_holds_where_it_is_entered(bench):
    _guided(bench)
    _local(bench, 40.0, 0.0, 5.0)
    assert _hold_point(bench) == (40.0, 0.0, 5.0)
    assert bench.command(mavlink.MAV_CMD_DO_SET_MODE, 1, Mode.POSHOLD).result == mavlink.MAV_RESULT_ACCEPTED
    _guided(bench, 7.0, 8.0, 1.0)
    assert _hold_point(bench) == (7.0, 8.0, 1.0)
