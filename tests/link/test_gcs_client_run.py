"""``auv-gcs run`` and ``auv-gcs plot`` against the real autopilot and plant (lockstep, as fast as possible): a short
mission flown to completion with plain progress lines, a timeout reported as a one-line failure, the session's
tlog plotted."""
from __future__ import annotations

import subprocess

import pytest

from tests.conftest import PYTHON


def start_vehicle(spawn, *fw_extra: str) -> str:
    from tests.conftest import free_udp_port
    sim_port, gcs_port = free_udp_port(), free_udp_port()
    spawn([PYTHON, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{sim_port}", "--quiet"], name="sitl")
    spawn([PYTHON, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{sim_port}", "--gcs",
           f"udpout:127.0.0.1:{gcs_port}", *fw_extra], name="firmware")
    return f"udpin:127.0.0.1:{gcs_port}"


@pytest.fixture
def vehicle(spawn):
    return start_vehicle(spawn)


def run_mission(url: str, tmp_path, csv: str, station_keep_s: float):
    """``auv-gcs run`` of a CSV mission with a tlog; (the finished process, the tlog's path)."""
    mission = tmp_path / "mission.csv"
    mission.write_text(csv)
    tlog = tmp_path / "run.tlog"
    r = subprocess.run([PYTHON, "-m", "gcs", "--connect", url, "--timeout", "30", "--tlog", str(tlog), "run",
                        str(mission), "--station-keep", f"{station_keep_s:g}"], capture_output=True, text=True,
                       timeout=180)
    assert r.returncode == 0, (r.stdout, r.stderr)
    return r, tlog


def test_run_flies_a_short_mission_and_the_log_plots(vehicle, tmp_path):
    r, tlog = run_mission(vehicle, tmp_path, "x,y,z\n8,0,1\n", 5)
    out = r.stdout
    assert "\r" not in out and "\x1b" not in out               # not a TTY: plain lines, no bar
    assert "uploaded 1 waypoints" in out and "waypoint 1/1 reached" in out
    assert "mission complete: 1 waypoints in" in out and "station keeping 5." in out
    assert any(ln.startswith("t=") and "wp 1/1" in ln and "thrust [" in ln for ln in out.splitlines())
    png = tmp_path / "fig.png"
    p = subprocess.run([PYTHON, "-m", "gcs", "plot", str(tlog), "--out", str(png), "--labels", "short"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000

    from gcs.summary import load_flight, summarize
    s = summarize(load_flight(tlog))
    assert s["waypoints"][0]["miss_distance_m"] <= s["waypoints"][0]["radius_m"]
    assert s["station_keeping"]["duration_s"] >= 5.0


def test_run_timeout_is_a_one_line_failure(vehicle, tmp_path):
    mission = tmp_path / "far.toml"
    mission.write_text("[[waypoint]]\nx = 200.0\ny = 0.0\nz = 5.0\n")
    r = subprocess.run([PYTHON, "-m", "gcs", "--connect", vehicle, "--timeout", "30", "run", str(mission),
                        "--timeout", "3"], capture_output=True, text=True, timeout=180)
    assert r.returncode == 1, (r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("vehicle:")]
    assert lines == ["auv-gcs: run failed: timeout: waypoint 1/1 not reached after 3 s of vehicle time"], r.stderr


def test_run_against_a_generic_autopilot_numbers_from_zero(spawn, tmp_path):
    # GCS_ARDUPILOT = 0: no home item, MISSION_ITEM_REACHED 0 and 1 are waypoints 1 and 2, in the run and in the log
    url = start_vehicle(spawn, "--param", "GCS_ARDUPILOT=0")
    r, tlog = run_mission(url, tmp_path, "x,y,z\n8,0,1\n8,6,2\n", 2)
    assert "uploaded 2 waypoints" in r.stdout
    assert "waypoint 1/2 reached" in r.stdout and "waypoint 2/2 reached" in r.stdout
    assert "mission complete: 2 waypoints in" in r.stdout

    from gcs.summary import load_flight, summarize
    fl = load_flight(tlog)
    assert [seq for seq, _ in fl.reached] == [1, 2]
    assert len(fl.waypoints) == 2                                # both uploaded items are waypoints (no home)
    for w, want in zip(fl.waypoints, [(8.0, 0.0, 1.0), (8.0, 6.0, 2.0)]):
        assert w[:3] == pytest.approx(want, abs=0.02)              # through 1e-7 degrees and back
    s = summarize(fl)
    assert [w["seq"] for w in s["waypoints"]] == [1, 2]
    assert all(w["miss_distance_m"] <= w["radius_m"] for w in s["waypoints"])
