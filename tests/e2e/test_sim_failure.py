"""``auv-sim`` when things go wrong: a child killed mid-mission is reported with its last output and the run fails;
SIGTERM to the launcher stops every child; bad arguments are one-line errors. No process is left behind."""
from __future__ import annotations

import os
import re
import signal
import subprocess

import pytest

from tests.conftest import PYTHON, wait_until

pytestmark = pytest.mark.e2e


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:   # a zombie is not a process left behind, but it should not exist either once reaped
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def _children(text: str) -> tuple[int, int]:
    m = re.search(r"started sitl pid (\d+), firmware pid (\d+)", text)
    return (int(m.group(1)), int(m.group(2))) if m else (0, 0)


@pytest.mark.parametrize("victim", ["firmware", "sitl"])
def test_a_child_killed_mid_mission_is_reported(spawn, tmp_path, victim):
    p = spawn([PYTHON, "-m", "gcs.sim", "--out", str(tmp_path / "run"), "--controller", "pid",
               "--no-beta-compare", "--speedup", "2"], name="auv-sim")
    assert wait_until(lambda: "mission started" in p.output() or not p.alive(), 120), p.output()
    sitl_pid, fw_pid = _children(p.output())
    assert sitl_pid and fw_pid and _alive(sitl_pid) and _alive(fw_pid), p.output()
    os.kill(fw_pid if victim == "firmware" else sitl_pid, signal.SIGKILL)
    p.popen.wait(60)
    out = p.output()
    assert p.popen.returncode == 1, out
    assert f"{victim} (pid {fw_pid if victim == 'firmware' else sitl_pid}) exited with code -9; last output:" in out
    assert f"[pid] FAILED: {victim} exited with code -9" in out
    assert f"  {victim}| " in out                          # its last output lines are shown
    assert not _alive(sitl_pid) and not _alive(fw_pid)
    assert (tmp_path / "run" / "flight-pid.tlog").stat().st_size > 0   # the log of the failed run is kept
    assert (tmp_path / "run" / "summary.json").is_file()


def test_sigterm_stops_every_child(spawn, tmp_path):
    p = spawn([PYTHON, "-m", "gcs.sim", "--out", str(tmp_path / "run"), "--controller", "lqr",
               "--no-beta-compare", "--speedup", "2"], name="auv-sim")
    assert wait_until(lambda: "mission started" in p.output() or not p.alive(), 120), p.output()
    sitl_pid, fw_pid = _children(p.output())
    assert _alive(sitl_pid) and _alive(fw_pid)
    rc = p.stop(signal.SIGTERM)
    assert rc == 128 + signal.SIGTERM
    assert "terminated; children stopped" in p.log_path.read_text()
    assert not _alive(sitl_pid) and not _alive(fw_pid)


def test_no_mission_leaves_the_vehicle_to_an_external_gcs(spawn, tmp_path, udp_port):
    import gcs  # noqa: F401
    from gcs.client import VehicleClient

    p = spawn([PYTHON, "-m", "gcs.sim", "--no-mission", "--gcs-port", str(udp_port), "--tcp-port", "0", "--out", str(tmp_path / "run"),
               "--speedup", "1"], name="auv-sim")
    with VehicleClient(f"udpin:127.0.0.1:{udp_port}") as c:    # as QGroundControl would listen
        hb = c.wait_heartbeat(60)
        assert hb.type == 12                                       # MAV_TYPE_SUBMARINE
        home = c.get_home()
        assert (round(home.lat_deg, 6), round(home.lon_deg, 6)) == (38.4, -9.3)
    sitl_pid, fw_pid = _children(p.output())
    rc = p.stop(signal.SIGINT)
    assert rc == 0
    assert not _alive(sitl_pid) and not _alive(fw_pid)


@pytest.mark.parametrize("args, text", [
    (["--home", "91,0"], "--home: '91,0' is out of range"),
    (["--controller", "mpc"], "invalid choice: 'mpc'"),
    (["--param", "ALLOC_BETA"], "--param: expected NAME=VALUE"),
    (["--mission", "/no/such.plan"], "/no/such.plan: cannot read"),
    (["--speedup", "-2"], "--speedup must be a non-negative number"),
])
def test_bad_arguments_are_one_line_errors(args, text):
    r = subprocess.run([PYTHON, "-m", "gcs.sim", *args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and text in lines[0] and "Traceback" not in r.stderr, r.stderr
