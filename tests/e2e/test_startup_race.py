"""A flight does not depend on scheduling luck at start-up, and a refusal is reported with its own reason.

- The plant comes up late (after the ground station has uploaded the mission and wants to arm): the flight waits
  for the vehicle to report itself ready instead of failing with TEMPORARILY_REJECTED.
- ``auv-sim`` flights while busy-loop processes compete for both CPUs all complete.
- A refusal's reason is the text the vehicle sent for it: not a text about something else sent meanwhile
  ("Mission accepted"), and a child of ``auv-sim`` that exits is reported with its own last line.
"""
from __future__ import annotations

import argparse
import math
import subprocess
import time

import pytest

import gcs  # noqa: F401
from pymavlink import mavutil

from gcs.client import LinkError, VehicleClient
from gcs.missions import Home, Mission, MissionItem
from gcs.missions.model import FRAME_LOCAL_NED
from tests.conftest import PYTHON, free_udp_port, wait_until

pytestmark = pytest.mark.e2e
mavlink = mavutil.mavlink
TINY = "x,y,z\n8,0,1\n"


def _firmware(spawn, sim_port: int, gcs_port: int):
    return spawn([PYTHON, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{sim_port}", "--gcs",
                  f"udpout:127.0.0.1:{gcs_port}"], name="firmware")


def _plant(spawn, sim_port: int):
    return spawn([PYTHON, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{sim_port}", "--quiet"], name="sitl")


def test_a_plant_that_starts_late_delays_the_flight_instead_of_failing_it(spawn, tmp_path):
    sim_port, gcs_port = free_udp_port(), free_udp_port()
    _firmware(spawn, sim_port, gcs_port)
    mission = tmp_path / "tiny.csv"
    mission.write_text(TINY)
    run = spawn([PYTHON, "-m", "gcs", "--connect", f"udpin:127.0.0.1:{gcs_port}", "--timeout", "30", "run",
                 str(mission), "--station-keep", "1"], name="auv-gcs-run")
    assert wait_until(lambda: "uploaded 1 waypoints" in run.output() or not run.alive(), 60), run.output()
    time.sleep(1.0)                       # the ground station now wants to arm; the vehicle has no state yet
    assert run.alive(), run.output()      # (it used to fail here: arm refused, TEMPORARILY_REJECTED)
    _plant(spawn, sim_port)
    rc = run.popen.wait(120)
    assert rc == 0, run.output()
    assert "mission complete: 1 waypoints" in run.output()


def test_flights_under_cpu_contention_complete(spawn, tmp_path):
    mission = tmp_path / "tiny.csv"
    mission.write_text(TINY)
    for k in range(2):                    # with the flight's own processes: more runnable than the CPUs here
        spawn([PYTHON, "-c", "while True: pass"], name=f"busy{k}")
    for i in range(2):
        r = subprocess.run([PYTHON, "-m", "gcs.sim", "--mission", str(mission), "--controller", "pid",
                            "--no-beta-compare", "--station-keep", "1", "--quiet", "--cpu", "7",
                            "--out", str(tmp_path / f"run{i}")], capture_output=True, text=True, timeout=240)
        assert r.returncode == 0, (i, r.stdout, r.stderr)
        assert "[pid] ok: mission complete" in r.stdout, r.stdout


@pytest.fixture
def no_plant(spawn):
    """The autopilot alone (its plant never answers); a client locked onto it."""
    sim_port, gcs_port = free_udp_port(), free_udp_port()
    _firmware(spawn, sim_port, gcs_port)
    c = VehicleClient(f"udpin:127.0.0.1:{gcs_port}")
    c.wait_heartbeat(30)
    yield c
    c.close()


def _upload_tiny(c: VehicleClient) -> None:
    c.upload_mission(Mission(items=(MissionItem(frame=FRAME_LOCAL_NED, x=8.0, y=0.0, z=1.0),)), Home(38.4, -9.3, 0))


def test_a_refusal_without_a_reason_shows_none_not_the_text_sent_meanwhile(no_plant):
    c = no_plant
    _upload_tiny(c)                        # "Mission accepted: 1 waypoint" goes out at the vehicle's next update
    with pytest.raises(LinkError) as e:
        c.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 2.0)     # param1 2: denied, the vehicle says nothing
    assert str(e.value) == "MAV_CMD_COMPONENT_ARM_DISARM refused: MAV_RESULT_DENIED"


def test_a_refusal_shows_the_text_sent_for_it(no_plant):
    c = no_plant
    _upload_tiny(c)
    with pytest.raises(LinkError) as e:
        c.arm(True, wait_s=0.5)
    assert str(e.value) == ("MAV_CMD_COMPONENT_ARM_DISARM refused: MAV_RESULT_TEMPORARILY_REJECTED "
                            "(Arming refused: no vehicle state (plant silent))")
    # the ACK names its reason: the STATUSTEXT id in result_param2, that text received before the ACK
    mark = c.statustext_count
    c.conn.mav.command_long_send(c.target_system, c.target_component, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                 1, 0, 0, 0, 0, 0, 0)
    ack = c.wait("COMMAND_ACK", 3, "COMMAND_ACK", cond=lambda m: m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result_param2 != 0
    texts = [(text, tid) for n, _sev, text, tid in c._texts_rx if n > mark]
    assert ("Arming refused: no vehicle state (plant silent)", ack.result_param2) in texts


def test_auv_gcs_goto_refused_after_a_failsafe_names_the_reposition_reason(spawn):
    """The ground station is lost while armed (SURFACE); the next ``auv-gcs goto`` brings "Ground station
    regained, mode SURFACE" and a refusal of the point: the error shows the refusal's reason, not that text."""
    sim_port, gcs_port = free_udp_port(), free_udp_port()
    spawn([PYTHON, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{sim_port}", "--speedup", "1", "--quiet"],
          name="sitl")
    spawn([PYTHON, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{sim_port}", "--gcs",
           f"udpout:127.0.0.1:{gcs_port}", "--param", "FS_GCS_ACTION=2", "--param", "FS_GCS_TIMEOUT=0.5"],
          name="firmware")
    url = f"udpin:127.0.0.1:{gcs_port}"
    r = subprocess.run([PYTHON, "-m", "gcs", "--connect", url, "--timeout", "30", "arm"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    time.sleep(2.0)                                   # no ground station for 4 x FS_GCS_TIMEOUT: SURFACE
    r = subprocess.run([PYTHON, "-m", "gcs", "--connect", url, "--timeout", "20", "goto", "1e7", "0", "5"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1, (r.stdout, r.stderr)
    err = [ln for ln in r.stderr.splitlines() if not ln.startswith("vehicle:")]
    assert err == ["auv-gcs: error: MAV_CMD_DO_REPOSITION refused: MAV_RESULT_DENIED "
                   "(Reposition refused: latitude 128.232 out of range)"], r.stderr


def test_a_child_that_exits_is_reported_with_its_own_message(tmp_path):
    """auv-sim checks --heading-deg itself now; here the plant gets a non-finite heading anyway (validation
    bypassed) and exits 2 at start, while the autopilot answers the ground station."""
    from gcs.sim import DEFAULT_HOME, RunSpec, fly_run
    from gcs.missions import load_mission
    mission = tmp_path / "tiny.csv"
    mission.write_text(TINY)
    a = argparse.Namespace(heading_deg=math.nan, home_obj=DEFAULT_HOME, realtime=False, speedup=0.0, rate=None,
                           param=[], no_pin=True, cpu=None, quiet=True, heartbeat_timeout=30.0,
                           mission_obj=load_mission(str(mission)), local=False, station_keep=1.0, timeout=None,
                           param_store=None, mission_store=None)
    ok, reason = fly_run(a, RunSpec("pid", "pid", []), tmp_path)
    assert not ok
    assert reason.startswith("sitl exited with code 2: "), reason
    assert "heading" in reason and "finite" in reason, reason
