"""End to end: ``auv-sim`` runs the three real processes over UDP in lockstep and flies the paper's Table 1 with
PID and LQR (and both again with beta = 0); the section 3 results are checked by parsing the tlogs with pymavlink
here, independently of ``gcs.summary``, and against ``summary.json``."""
from __future__ import annotations

import functools
import json
import math

import pytest

import gcs  # noqa: F401
from pymavlink import mavutil

from gcs.missions import load_mission, table1_path
from tests.conftest import PYTHON, Proc

pytestmark = pytest.mark.e2e
mavlink = mavutil.mavlink
WPS = load_mission(table1_path()).local_points()


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    p = Proc([PYTHON, "-m", "gcs.sim", "--out", str(out / "run"), "--quiet"], out / "auv-sim.log")
    try:
        rc = p.popen.wait(900)
    finally:
        rc = p.stop()
    log = p.log_path.read_text()
    return {"rc": rc, "log": log, "dir": out / "run", "summary": json.loads((out / "run" / "summary.json").read_text())}


@functools.lru_cache(maxsize=8)
def _flight(path):
    """Independent parse of one tlog: positions, reach events, start, pitch, thrusts, params."""
    mlog = mavutil.mavlink_connection(str(path))
    f = {"pos": [], "reached": [], "start": None, "pitch": [], "thrust": [], "params": {}}
    pending = []
    while True:
        m = mlog.recv_msg()
        if m is None:
            break
        if m.get_srcSystem() != 1:
            continue
        t = m.get_type()
        if t == "LOCAL_POSITION_NED":
            s = m.time_boot_ms / 1000.0
            f["pos"].append((s, m.x, m.y, m.z))
            for ev in pending:
                if ev == "start":
                    f["start"] = s
                else:
                    f["reached"].append((ev, s, m.x, m.y, m.z))
            pending.clear()
        elif t == "MISSION_ITEM_REACHED":
            pending.append(m.seq)
        elif t == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_MISSION_START and m.result == 0:
            pending.append("start")
        elif t == "ATTITUDE":
            f["pitch"].append((m.time_boot_ms / 1000.0, math.degrees(m.pitch)))
        elif t == "ACTUATOR_OUTPUT_STATUS":
            f["thrust"].append((m.time_usec / 1e6, tuple(m.actuator[:4])))
        elif t == "PARAM_VALUE":
            f["params"][m.param_id] = m.param_value
    mlog.close()
    return f   # read-only by the tests (cached)


def test_the_simulation_succeeds_and_writes_its_outputs(sim):
    assert sim["rc"] == 0, sim["log"][-3000:]
    s = sim["summary"]
    assert {"pid", "lqr", "pid_beta0", "lqr_beta0", "conclusions"} <= set(s)
    for name in ("pid", "lqr"):
        assert s[name]["ok"] and all(s[name]["checks"].values()), (name, s[name]["checks"], s[name]["reason"])
        for key in ("waypoints", "mission_time_s", "station_keeping", "max_thrust_n", "min_thrust_n",
                    "max_abs_pitch_deg", "loop"):
            assert key in s[name]
        loop = s[name]["loop"]
        assert set(loop) == {"rate_hz", "ticks_per_wall_s", "realtime_factor", "overruns", "wake_p99_us"}
        assert loop["rate_hz"] == pytest.approx(50.0, rel=0.01), loop              # vehicle time, the 50 Hz loop
        assert loop["realtime_factor"] > 2.0, loop                                  # lockstep as fast as it goes
        # the autopilot's wall-clock tick count agrees with the pace judged from the log (loosely: 1 s windows)
        assert 0.5 < loop["ticks_per_wall_s"] / (loop["rate_hz"] * loop["realtime_factor"]) < 2.0, loop
    assert "LQR faster than PID" in sim["log"] and "lqr" in sim["log"] and "mission s" in sim["log"]
    assert "x real" in sim["log"] and "ticks/wall s" in sim["log"]
    png = (sim["dir"] / "fig7.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


@pytest.mark.parametrize("ctl", ["pid", "lqr"])
def test_waypoints_reached_in_order_within_coa_and_depth_tolerance(sim, ctl):
    f = _flight(sim["dir"] / f"flight-{ctl}.tlog")
    radius = 2.0 * f["params"]["VEH_LENGTH"] if f["params"].get("WP_RADIUS", 0.0) == 0.0 else f["params"]["WP_RADIUS"]
    assert [seq for seq, *_ in f["reached"]] == [1, 2, 3, 4]
    for (seq, _t, x, y, z) in f["reached"]:
        wx, wy, wz = WPS[seq - 1]
        assert math.hypot(x - wx, y - wy) <= radius + 1e-3, (seq, x, y)      # eq. (3)
        assert abs(z - wz) < 1.0, (seq, z)                                    # eq. (6)
    # summary.json agrees with this independent reading
    times = [t - f["start"] for _s, t, *_ in f["reached"]]
    got = [w["time_s"] for w in sim["summary"][ctl]["waypoints"]]
    assert got == pytest.approx(times, abs=1e-3)


@pytest.mark.parametrize("ctl", ["pid", "lqr"])
def test_station_keeping_thrust_and_pitch_limits(sim, ctl):
    f = _flight(sim["dir"] / f"flight-{ctl}.tlog")
    t4 = f["reached"][-1][1]
    after = [(t, x, y) for t, x, y, _z in f["pos"] if t >= t4]
    assert after[-1][0] - t4 >= 60.0 - 0.05
    wx, wy, _wz = WPS[-1]
    neighbourhood = 2.0 * f["params"]["VEH_LENGTH"] + f["params"].get("SK_HYST", 1.0)
    assert max(math.hypot(x - wx, y - wy) for _t, x, y in after) <= neighbourhood
    run = [th for t, th in f["thrust"] if f["start"] <= t <= after[-1][0]]
    assert run and max(max(th) for th in run) <= 120.0 and min(min(th) for th in run) >= -85.0
    pitch = [p for t, p in f["pitch"] if f["start"] <= t <= after[-1][0]]
    assert pitch and max(abs(p) for p in pitch) <= 20.0


def test_lqr_is_faster_than_pid(sim):
    times = {}
    for ctl in ("pid", "lqr"):
        f = _flight(sim["dir"] / f"flight-{ctl}.tlog")
        times[ctl] = f["reached"][-1][1] - f["start"]
    assert times["lqr"] < times["pid"], times
    c = sim["summary"]["conclusions"]
    assert c["lqr_faster_than_pid"] and c["lqr_mission_time_s"] == pytest.approx(times["lqr"], abs=1e-3)


def test_allocation_law_reduces_overshoot(sim):
    s = sim["summary"]
    for ctl in ("pid", "lqr"):
        b, z = s[ctl]["overshoot_m"], s[f"{ctl}_beta0"]["overshoot_m"]
        assert b is not None and z is not None and b < z, (ctl, b, z)
        assert s[f"{ctl}_beta0"]["params"]["ALLOC_BETA"] == 0.0 and s[ctl]["params"]["ALLOC_BETA"] > 0.0
    assert s["conclusions"]["pid_beta_reduces_overshoot"] and s["conclusions"]["lqr_beta_reduces_overshoot"]


@pytest.mark.parametrize("ctl", ["pid", "lqr"])
def test_in_process_flight_is_judged_like_auv_sim(sim, ctl):
    """The campaign's in-process flight, judged by the same gcs.summary functions from what its autopilot saw,
    gives auv-sim's figures (auv-sim's vehicle idles at rest before MISSION_START and samples ATTITUDE at a lower
    rate, hence the small tolerances)."""
    from gcs.campaign.flight import FlightSetup, fly
    from gcs.summary import summarize, verdict
    r = fly(FlightSetup(load_mission(table1_path()), controller=ctl))
    s, ref = summarize(r.flight), sim["summary"][ctl]
    assert verdict(s, r.end) == (True, "ok") and all(ref["checks"].values())
    assert s["mission_time_s"] == pytest.approx(ref["mission_time_s"], abs=0.05)
    assert [w["time_s"] for w in s["waypoints"]] == pytest.approx([w["time_s"] for w in ref["waypoints"]], abs=0.05)
    assert s["overshoot_m"] == pytest.approx(ref["overshoot_m"], abs=0.02)
    assert s["station_keeping"]["max_radius_m"] == pytest.approx(ref["station_keeping"]["max_radius_m"], abs=0.05)
    assert s["max_abs_pitch_deg"] >= ref["max_abs_pitch_deg"] - 0.05      # every tick vs ATTITUDE's samples
