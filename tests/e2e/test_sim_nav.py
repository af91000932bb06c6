"""End to end on the navigation filter: ``auv-sim --nav ekf --sensors typical`` flies Table 1 with the real plant
(simulated sensors), the autopilot on its estimate and the ground station, and is judged from the plant's truth
(SIM_STATE in the tlog): every waypoint in order, station keeping held, the navigation error reported."""
from __future__ import annotations

import json
import math

import pytest
from pymavlink import mavutil

import gcs  # noqa: F401
from gcs.missions import load_mission, table1_path
from tests.conftest import PYTHON, Proc

pytestmark = pytest.mark.e2e
mavlink = mavutil.mavlink


@pytest.fixture(scope="module")
def nav_sim(tmp_path_factory):
    out = tmp_path_factory.mktemp("navsim")
    p = Proc([PYTHON, "-m", "gcs.sim", "--nav", "ekf", "--sensors", "typical", "--seed", "2", "--controller", "pid",
              "--no-beta-compare", "--out", str(out / "run"), "--quiet"], out / "auv-sim.log")
    try:
        rc = p.popen.wait(600)
    finally:
        rc = p.stop()
    return {"rc": rc, "log": p.log_path.read_text(), "dir": out / "run",
            "summary": json.loads((out / "run" / "summary.json").read_text())}


def test_table1_on_the_filter_with_typical_sensors_judged_from_the_truth(nav_sim):
    assert nav_sim["rc"] == 0, nav_sim["log"][-3000:]
    s = nav_sim["summary"]["pid"]
    assert s["checks"]["reached_in_order"] and s["checks"]["station_keeping"], s["checks"]
    assert all(s["checks"].values()), s["checks"]
    nav = s["navigation"]
    assert nav["judged_from"] == "truth (SIM_STATE)" and nav["samples"] > 5000
    assert 0.0 < nav["horizontal_rms_m"] < 3.0 and nav["horizontal_max_m"] < 5.0
    assert nav["depth_rms_m"] < 0.1
    assert "navigation error" in nav_sim["log"]


def test_the_tlog_holds_estimate_and_truth_and_the_estimate_is_not_the_truth(nav_sim):
    """Independent of gcs.summary: pair each LOCAL_POSITION_NED (estimate) with the SIM_STATE after it."""
    mlog = mavutil.mavlink_connection(str(nav_sim["dir"] / "flight-pid.tlog"))
    est, pairs, kinds = None, [], set()
    home = load_mission(table1_path()).home
    while (m := mlog.recv_msg()) is not None:
        if m.get_srcSystem() != 1:
            continue
        t = m.get_type()
        kinds.add(t)
        if t == "LOCAL_POSITION_NED":
            est = (m.x, m.y, m.z) if m.time_boot_ms > 2000 else None    # after the 1 s alignment
        elif t == "SIM_STATE" and est is not None:
            north = (m.lat_int / 1e7 - home.lat_deg) * 6378100.0 * math.pi / 180.0
            pairs.append((est, north, -m.alt))
            est = None
    assert {"ESTIMATOR_STATUS", "SCALED_IMU", "SCALED_PRESSURE", "GPS_RAW_INT", "SIM_STATE"} <= kinds
    assert len(pairs) > 5000
    dn = [abs(e[0] - n) for e, n, _ in pairs]
    dz = [abs(e[2] - z) for e, _, z in pairs]
    assert max(dn) > 0.05 and max(dn) < 5.0         # a real estimate: close to the truth, never equal to it
    assert max(dz) < 0.1


def test_auv_gcs_plot_judges_from_the_truth_and_reports_the_navigation_error(nav_sim, tmp_path):
    import subprocess
    r = subprocess.run([PYTHON, "-m", "gcs", "plot", str(nav_sim["dir"] / "flight-pid.tlog"), "--out",
                        str(tmp_path / "fig.png")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "fig.png").stat().st_size > 10_000
    line = next(ln for ln in r.stdout.splitlines() if "navigation error" in ln)
    rms = nav_sim["summary"]["pid"]["navigation"]["horizontal_rms_m"]
    assert "judged from the truth" in line and f"horizontal RMS {rms:.3f} m" in line
