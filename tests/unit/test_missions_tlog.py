"""Flight logs: the .tlog writer (read back by pymavlink and mavlogdump), the state CSV, the judgement of a
flight from its log (waypoint times, miss distances, depth errors, overshoot, station keeping, limits), and
the Fig. 7 plot, on a flight whose geometry is known exactly (real MAVLink frames, synthesized trajectory)."""
from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import gcs  # noqa: F401
from pymavlink import mavutil

from auv_common.geo import global_from_ned
from gcs.plot import plot_tlogs
from gcs.summary import conclusions, load_flight, summarize
from gcs.tlog import CSV_COLUMNS, Recorder, TlogWriter, read_tlog

mavlink = mavutil.mavlink
HOME = (38.40, -9.30)
WPS = [(10.0, 0.0, 5.0), (10.0, 20.0, 5.0), (30.0, 20.0, 0.0)]
# the path flown: vertices, and at which vertex each waypoint is accepted
PATH = [(0.0, 0.0, 0.0), (8.0, 0.0, 4.5), (10.0, 2.0, 5.0), (10.0, 17.0, 5.0), (10.0, 20.0, 5.0),
        (28.0, 20.0, 0.5), (29.0, 20.5, 0.0), (29.0, 19.5, 0.0)]
ACCEPT_AT = {1: 1, 2: 3, 3: 5}
T_START = 10.0


def _frames(vehicle_time_offset=T_START):
    """(wall_s, message) pairs of a whole flight: start at t=10 s, 1 m/s along PATH, station keeping 70 s."""
    veh = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs_mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    out = []

    def v(msg):
        out.append((veh, msg))

    def g(msg):
        out.append((gcs_mav, msg))

    v(mavlink.MAVLink_heartbeat_message(12, 3, 129, 3, 4, 3))
    v(mavlink.MAVLink_param_value_message(b"VEH_LENGTH", 2.4, 9, 3, 0))
    v(mavlink.MAVLink_param_value_message(b"WP_RADIUS", 0.0, 9, 3, 1))
    v(mavlink.MAVLink_home_position_message(int(HOME[0] * 1e7), int(HOME[1] * 1e7), 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))
    g(mavlink.MAVLink_mission_count_message(1, 1, len(WPS) + 1, 0))
    g(mavlink.MAVLink_mission_item_int_message(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0,
                                               int(HOME[0] * 1e7), int(HOME[1] * 1e7), 0.0, 0))
    for seq, (n, e, d) in enumerate(WPS, start=1):
        lat, lon = global_from_ned(n, e, *HOME)
        g(mavlink.MAVLink_mission_item_int_message(1, 1, seq, 6, 16, 0, 1, 0, 0, 0, 0,
                                                   int(round(lat * 1e7)), int(round(lon * 1e7)), -d, 0))
    # before the start: out-of-limits values that must not count
    v(mavlink.MAVLink_attitude_message(int(5e3), 0.0, math.radians(30.0), 0.0, 0, 0, 0))
    v(mavlink.MAVLink_actuator_output_status_message(int(5e6), 15, [130.0, 0, 0, 0] + [0.0] * 28))
    v(mavlink.MAVLink_local_position_ned_message(int(T_START * 1e3), 0, 0, 0, 0, 0, 0))
    v(mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_MISSION_START, 0, 0, 0, 255, 190))
    # the mission: 10 Hz samples at 1 m/s along PATH
    t = vehicle_time_offset
    for i in range(len(PATH) - 1):
        a, b = np.array(PATH[i]), np.array(PATH[i + 1])
        seg = float(np.linalg.norm(b - a))
        steps = max(1, int(round(seg / 0.1)))
        for k in range(steps):
            p = a + (b - a) * k / steps
            ms = int(round(t * 1000))
            v(mavlink.MAVLink_local_position_ned_message(ms, *p, 0.5, 0.0, 0.0))
            v(mavlink.MAVLink_attitude_message(ms, 0.0, math.radians(15.0 * math.sin(t)), 0.0, 0, 0, 0))
            v(mavlink.MAVLink_actuator_output_status_message(ms * 1000, 15, [110.0 * math.sin(t), -50.0, 0, 0]
                                                             + [0.0] * 28))
            t += seg / steps
        for seq, vertex in ACCEPT_AT.items():
            if vertex == i + 1:
                ms = int(round(t * 1000))
                v(mavlink.MAVLink_local_position_ned_message(ms, *b, 0.5, 0.0, 0.0))
                v(mavlink.MAVLink_mission_item_reached_message(seq))
    last = np.array(PATH[-1])
    for k in range(700):                       # station keeping: 70 s within 1 m of (29, 20)
        ms = int(round(t * 1000))
        p = last + np.array([0.0, 0.5 * math.sin(k / 10), 0.0])
        v(mavlink.MAVLink_local_position_ned_message(ms, *p, 0, 0, 0))
        t += 0.1
    for name, val in (("LOOP_HZ", 50.0), ("LOOP_HZ", 49.0), ("LOOP_HZ", 51.0), ("OVERRUNS", 0.0),
                      ("OVERRUNS", 2.0), ("WAKE_P99", 40.0), ("WAKE_P99", 80.0)):
        v(mavlink.MAVLink_named_value_float_message(int(t * 1000), name.encode(), val))
    return [(mav, msg) for mav, msg in out]


@pytest.fixture
def flight_tlog(tmp_path) -> Path:
    path = tmp_path / "flight-test.tlog"
    rec = Recorder(path, tmp_path / "state.csv")
    for mav, msg in _frames():
        msg.pack(mav)
        if mav.srcSystem == 255:
            rec.on_sent(msg)
        else:
            rec.on_message(msg)
    rec.close()
    return path


def test_tlog_is_standard(flight_tlog, tmp_path):
    n_written = len(_frames())
    msgs = list(read_tlog(flight_tlog))
    assert len(msgs) == n_written
    data = flight_tlog.read_bytes()
    assert data[8] == 0xFD                        # 8-byte timestamp, then a MAVLink 2 frame
    stamp = int.from_bytes(data[:8], "big")
    assert abs(stamp / 1e6 - msgs[0]._timestamp) < 1e-3
    dump = subprocess.run([sys.executable, str(Path(sys.executable).parent / "mavlogdump.py"), "--types",
                           "MISSION_ITEM_REACHED", str(flight_tlog)], capture_output=True, text=True, timeout=60)
    assert dump.returncode == 0, dump.stderr
    assert dump.stdout.count("MISSION_ITEM_REACHED") == 3


def test_state_csv_has_a_row_per_position(flight_tlog, tmp_path):
    rows = list(csv.DictReader(open(tmp_path / "state.csv")))
    n_pos = sum(1 for m in read_tlog(flight_tlog) if m.get_type() == "LOCAL_POSITION_NED")
    assert len(rows) == n_pos and tuple(rows[0].keys()) == CSV_COLUMNS
    assert float(rows[-1]["x_m"]) == pytest.approx(29.0)
    assert rows[-1]["armed"] == "1" and rows[-1]["custom_mode"] == "3"


def test_summary_judges_the_flight_geometry(flight_tlog):
    fl = load_flight(flight_tlog)
    assert fl.start_s == pytest.approx(T_START)
    assert [tuple(round(c, 2) for c in w[:3]) for w in fl.waypoints] == WPS     # global items back to local
    s = summarize(fl)
    w1, w2, w3 = s["waypoints"]
    # path lengths to the acceptance vertices at 1 m/s
    legs = [float(np.linalg.norm(np.subtract(PATH[i + 1], PATH[i]))) for i in range(len(PATH) - 1)]
    assert w1["time_s"] == pytest.approx(legs[0], abs=2e-3)
    assert w3["time_s"] == pytest.approx(sum(legs[:5]), abs=2e-3)
    assert s["mission_time_s"] == w3["time_s"]
    assert w1["miss_distance_m"] == pytest.approx(2.0, abs=0.02) and w1["depth_error_m"] == pytest.approx(0.5, abs=0.02)
    assert w2["miss_distance_m"] == pytest.approx(3.0, abs=0.02) and w2["depth_error_m"] == pytest.approx(0.0, abs=0.02)
    assert w3["miss_distance_m"] == pytest.approx(2.0, abs=0.02) and w3["depth_error_m"] == pytest.approx(0.5, abs=0.02)
    assert w1["radius_m"] == pytest.approx(4.8)                                 # 2 L, eq. (3)
    # overshoot of a turn: widest swing from the line switch point -> next waypoint (hand geometry)
    assert w1["overshoot_m"] == pytest.approx(_dist_to_line((10, 2), (8, 0), (10, 20)), abs=0.02)
    assert w2["overshoot_m"] == pytest.approx(_dist_to_line((10, 20), (10, 17), (30, 20)), abs=0.02)
    assert w3["overshoot_m"] == pytest.approx(0.0, abs=0.02)          # stopped 1 m short of the last waypoint
    assert s["overshoot_m"] == pytest.approx((w1["overshoot_m"] + w2["overshoot_m"]) / 2, abs=2e-3)
    sk = s["station_keeping"]
    assert sk["duration_s"] == pytest.approx(70.0 + legs[5] + legs[6], abs=0.2)
    assert sk["max_radius_m"] == pytest.approx(2.0, abs=0.02)            # the acceptance point is the farthest
    assert s["max_thrust_n"] <= 110.0 and s["max_thrust_n"] > 100.0   # the 130 N before the start is excluded
    assert s["min_thrust_n"] == pytest.approx(-110.0, abs=1.0)
    assert 14.0 < s["max_abs_pitch_deg"] <= 15.0                       # the 30 deg before the start is excluded
    loop = s["loop"]
    assert set(loop) == {"rate_hz", "ticks_per_wall_s", "realtime_factor", "overruns", "wake_p99_us"}
    assert loop["rate_hz"] == pytest.approx(10.0, rel=0.02)     # the 0.1 s spacing of the synthesized samples
    assert (loop["ticks_per_wall_s"], loop["overruns"], loop["wake_p99_us"]) == (50.0, 2.0, 80.0)
    c = s["checks"]
    assert c["reached_in_order"] and c["within_coa"] and c["within_depth_tol"] and c["pitch_limit"]
    assert c["station_keeping"]
    assert not c["thrust_limits"]                                      # -110 N is beyond the 85 N reverse limit


def _dist_to_line(p, a, b) -> float:
    (px, py), (ax, ay), (bx, by) = p, a, b
    return abs((px - ax) * (by - ay) - (py - ay) * (bx - ax)) / math.hypot(bx - ax, by - ay)


def test_conclusions_compare_runs():
    runs = {"pid": {"mission_time_s": 120.0, "overshoot_m": 1.0}, "lqr": {"mission_time_s": 100.0, "overshoot_m": 0.5},
            "lqr_beta0": {"mission_time_s": 90.0, "overshoot_m": 2.0}}
    c = conclusions(runs)
    assert c["lqr_faster_than_pid"] and c["lqr_beta_reduces_overshoot"]
    assert "pid_beta_reduces_overshoot" not in c
    runs["lqr"]["mission_time_s"] = 130.0
    assert not conclusions(runs)["lqr_faster_than_pid"]


def test_plot_is_a_png(flight_tlog, tmp_path):
    out = plot_tlogs([flight_tlog, flight_tlog], tmp_path / "fig7.png", labels=["LQR", "PID"])
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert width > 800 and height > 600 and len(data) > 20_000
    with pytest.raises(ValueError):
        plot_tlogs([flight_tlog], tmp_path / "x.png", labels=["a", "b"])


def test_plot_waypoints_from_a_mission_file(flight_tlog, tmp_path):
    from gcs.missions import Home, load_mission, table1_path
    import dataclasses
    g = dataclasses.replace(load_mission(table1_path()).to_global(Home(*HOME)), home=None)
    out = plot_tlogs([flight_tlog], tmp_path / "m.png", mission=g)       # placed about the log's HOME_POSITION
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("rate_hz, drop_every", [(50.0, 37), (50.0, 0), (400.0, 0), (10.0, 5)])
def test_loop_rate_is_judged_on_the_vehicle_clock_and_the_pace_against_the_wall(tmp_path, rate_hz, drop_every):
    """Lockstep at 40x: positions once per tick after MISSION_START (some frames lost), the autopilot's LOOP_HZ
    in wall ticks; before the start the default 4 Hz stream must not count."""
    veh = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    w = TlogWriter(tmp_path / "pace.tlog")
    wall0, pace = 1.7e9, 40.0

    def put(msg, t_s):
        msg.pack(veh)
        w.write(msg, wall_s=wall0 + t_s / pace)

    put(mavlink.MAVLink_heartbeat_message(12, 3, 129, 3, 4, 3), 0.0)
    for k in range(8):
        put(mavlink.MAVLink_local_position_ned_message(250 * k, 0, 0, 0, 0, 0, 0), k * 0.25)
    put(mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_MISSION_START, 0, 0, 0, 255, 190), 2.0)
    n = int(10.0 * rate_hz)
    for k in range(n + 1):
        t = 2.0 + k / rate_hz
        if drop_every and k % drop_every == 1:
            continue
        put(mavlink.MAVLink_local_position_ned_message(int(t * 1000 + 1e-6), 0.01 * k, 0, 0, 0, 0, 0), t)
    for v in (2000.0, 2100.0, 1900.0):
        put(mavlink.MAVLink_named_value_float_message(12000, b"LOOP_HZ", v), 12.0)
    put(mavlink.MAVLink_named_value_float_message(12000, b"OVERRUNS", 3.0), 12.0)
    w.close()
    loop = summarize(load_flight(tmp_path / "pace.tlog"))["loop"]
    assert loop["rate_hz"] == pytest.approx(rate_hz, rel=2e-3)
    assert loop["realtime_factor"] == pytest.approx(pace, rel=1e-3)
    assert loop["ticks_per_wall_s"] == 2000.0 and loop["overruns"] == 3.0 and loop["wake_p99_us"] is None


def test_loop_rate_is_judged_over_the_mission_not_the_idle_start():
    """Before the mission the lockstep loop idles and reports LOOP_HZ 0; a slow start under CPU load once
    made those zeros the median (ticks_per_wall_s 0.0 for a 127x flight)."""
    from gcs.summary import Flight, _loop
    fl = Flight(path="x")
    fl.t = np.arange(0.0, 30.0, 0.02)
    fl.t_wall = fl.t / 100.0
    fl.loop = {"LOOP_HZ": [(0.5, 0.0), (1.5, 0.0), (2.5, 0.0), (3.5, 0.0), (6.0, 0.0), (7.0, 0.0), (8.0, 0.0),
                           (10.0, 5000.0), (20.0, 5000.0)]}
    loop = _loop(fl, 5.0, 25.0)
    assert loop["ticks_per_wall_s"] == 5000.0
    assert loop["realtime_factor"] == pytest.approx(100.0, rel=1e-3)
