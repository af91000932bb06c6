"""``auv-gcs run`` and ``auv-gcs plot`` against the real autopilot and plant (lockstep, as fast as possible): a short
mission flown to completion with plain progress lines, a timeout reported as a one-line failure, the session's
tlog plotted."""
from __future__ import annotations

import subprocess

import pytest

from tests.conftest import PYTHON


@pytest.fixture
def vehicle(spawn, tmp_path):
    from tests.conftest import free_udp_port
    sim_port, gcs_port = free_udp_port(), free_udp_port()
    spawn([PYTHON, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{sim_port}", "--quiet"], name="sitl")
    spawn([PYTHON, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{sim_port}", "--gcs",
           f"udpout:127.0.0.1:{gcs_port}"], name="firmware")
    return f"udpin:127.0.0.1:{gcs_port}"


def test_run_flies_a_short_mission_and_the_log_plots(vehicle, tmp_path):
    mission = tmp_path / "short.csv"
    mission.write_text("x,y,z\n8,0,1\n")
    tlog = tmp_path / "run.tlog"
    r = subprocess.run([PYTHON, "-m", "gcs", "--connect", vehicle, "--timeout", "30", "--tlog", str(tlog), "run",
                        str(mission), "--station-keep", "5"], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, (r.stdout, r.stderr)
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
