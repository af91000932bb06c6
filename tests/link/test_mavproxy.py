"""MAVProxy, unchanged, against the real plant and firmware processes.

MAVProxy 1.8.75 (the ``test`` extra) connects to the firmware's ground-station link, and the test types into its
shell through a pipe: ``param fetch``, ``param show``, ``param set``, ``wp load`` of a QGC WPL 110 file, ``wp
list``, ``mode POSHOLD``, ``arm throttle``, ``mode GUIDED`` and ``guided LAT LON ALT``, ``disarm``, ``reboot``. It checks MAVProxy's own output (no "fence breach", no FTP timeouts:
the parameters arrive at once) and the vehicle itself, through a pymavlink client on a MAVProxy output: the
parameter really changed, the HEARTBEAT shows custom_mode 16 (POSHOLD) and the armed bit.

MAVProxy runs in its interactive mode with stdin a pipe: with ``--non-interactive`` it never reads stdin.
Its logs and state go to the test's temp directory (``--state-basedir``, cwd). Every process is stopped by PID.
"""
from __future__ import annotations

import re
import subprocess
import time
from pathlib import Path

import pytest

from auv_common.child import ChildProcess
from auv_common.geo import global_from_ned
from tests.conftest import PYTHON, free_udp_port, wait_until
from tests.fwproc import firmware_args, sitl_args

try:
    import MAVProxy  # noqa: F401
except ImportError:
    pytest.skip("MAVProxy is not installed (pip install -e '.[test]' installs it)", allow_module_level=True)

from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
pytestmark = pytest.mark.e2e

HOME = (38.40, -9.30)
# (north m, east m, depth m): a short dive to the north-east and back
LEGS = ((30.0, 0.0, 5.0), (30.0, 30.0, 10.0), (0.0, 30.0, 5.0))


class MavproxyShell(ChildProcess):
    """``mavproxy.py`` as a child process: commands in through a pipe, everything it prints into a log file."""

    def __init__(self, args: list[str], cwd: Path):
        super().__init__(args, cwd / "mavproxy.out", cwd=cwd, stdin=subprocess.PIPE)

    def send(self, line: str) -> int:
        """Type one command; returns the output length before it, for ``wait`` to look only after it."""
        mark = len(self.output())
        self.popen.stdin.write((line + "\n").encode())
        self.popen.stdin.flush()
        return mark

    def wait(self, pattern: str, timeout_s: float, since: int = 0) -> re.Match:
        """The first match of ``pattern`` in the output after offset ``since``; fails with the output."""
        rx = re.compile(pattern)
        m = wait_until(lambda: rx.search(self.output(), since), timeout_s)
        assert m, f"no {pattern!r} from MAVProxy within {timeout_s} s:\n{self.output()[-3000:]}"
        return m

    def stop(self) -> int:
        """EOF on its shell ends MAVProxy; then SIGTERM, then SIGKILL, by PID."""
        try:
            self.popen.stdin.close()
        except OSError:
            pass
        return super().stop(None, timeout_s=10.0, grace_s=5.0)

def write_wpl(path: Path) -> list[tuple[float, float, float]]:
    """A QGC WPL 110 file: home (seq 0) and the legs, depth as negative altitude relative to home; returns
    (lat, lon, alt) per item."""
    items = [(HOME[0], HOME[1], 0.0)]
    for north, east, depth in LEGS:
        lat, lon = global_from_ned(north, east, *HOME)
        items.append((lat, lon, -depth))
    lines = ["QGC WPL 110"]
    for seq, (lat, lon, alt) in enumerate(items):
        frame = mavlink.MAV_FRAME_GLOBAL if seq == 0 else mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        hold, radius = (0.0, 0.0) if seq == 0 else (0.0, 3.0)
        lines.append("\t".join(str(v) for v in (seq, int(seq == 0), frame, mavlink.MAV_CMD_NAV_WAYPOINT, hold, radius,
                                                0.0, 0.0, f"{lat:.8f}", f"{lon:.8f}", f"{alt:.6f}", 1)))
    path.write_text("\n".join(lines) + "\n")
    return items


def watch(obs, cond, timeout_s: float, what: str):
    """Receive on the observer until ``cond(msg)`` holds; fails after the timeout."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = obs.recv_match(blocking=True, timeout=0.2)
        if m is not None and cond(m):
            return m
    raise AssertionError(f"observer: no {what} within {timeout_s} s")


def test_mavproxy_drives_the_vehicle(spawn, tmp_path):
    plant_port, gcs_port, obs_port = free_udp_port(), free_udp_port(), free_udp_port()
    mission_file = tmp_path / "dive.waypoints"
    items = write_wpl(mission_file)
    fw = spawn(firmware_args(plant_port, gcs_port, "--home", f"{HOME[0]},{HOME[1]}"), name="fw")
    spawn(sitl_args(plant_port, "--speedup", "1", "--quiet"), name="sitl")
    obs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{obs_port}", source_system=254, source_component=190,
                                     dialect="common")
    state = tmp_path / "mavproxy"
    state.mkdir()
    mp = MavproxyShell([PYTHON, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{gcs_port}",
                        f"--out=udpout:127.0.0.1:{obs_port}", f"--state-basedir={state}"], tmp_path)
    try:
        mp.wait(r"Detected vehicle 1:1", 30)
        mp.wait(r"Mode MANUAL", 10)
        # at connect MAVProxy fetches the parameters, by FTP first: the NAK sends it to PARAM_REQUEST_LIST at once
        n_params = int(mp.wait(r"Received (\d+) parameters", 8).group(1))
        watch(obs, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1, 10, "vehicle HEARTBEAT")
        obs.mav.param_request_read_send(1, 1, b"LOOP_RATE", -1)
        pv = watch(obs, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "LOOP_RATE", 10, "PARAM_VALUE")
        assert pv.param_count == n_params and pv.param_value == 50.0

        t = time.monotonic()
        mark = mp.send("param fetch")
        mp.wait(rf"Received {n_params} parameters", 8, mark)
        fetch_s = time.monotonic() - t

        mark = mp.send("param show LOOP_RATE")
        mp.wait(r"LOOP_RATE\s+50(\.0+)?\b", 5, mark)

        mp.send("param set WP_KU 0.7")
        # the vehicle's answer to the PARAM_SET (forwarded to the observer), then asked once more by the observer
        watch(obs, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "WP_KU"
              and abs(m.param_value - 0.7) < 1e-6, 10, "PARAM_VALUE WP_KU 0.7")
        obs.mav.param_request_read_send(1, 1, b"WP_KU", -1)
        pv = watch(obs, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "WP_KU", 10, "WP_KU")
        assert pv.param_value == pytest.approx(0.7, abs=1e-6)
        mark = mp.send("param show WP_KU")
        mp.wait(r"WP_KU\s+0\.69999", 5, mark)

        mark = mp.send(f"wp load {mission_file}")
        mp.wait(rf"Sent all {len(items)} waypoints", 15, mark)
        mark = mp.send("wp list")
        mp.wait(r"Saved waypoints to", 15, mark)
        listed = re.findall(r"^16 (\d+) (-?[\d.]+) (-?[\d.]+) (-?[\d.]+) p1=", mp.output()[mark:], re.M)
        assert len(listed) == len(items), mp.output()[mark:]
        for (frame, lat, lon, alt), (lat0, lon0, alt0) in zip(listed[1:], items[1:]):   # item 0: home
            assert float(lat) == pytest.approx(lat0, abs=2e-7) and float(lon) == pytest.approx(lon0, abs=2e-7)
            assert float(alt) == pytest.approx(alt0, abs=0.01)

        mark = mp.send("mode POSHOLD")
        mp.wait(r"Mode POSHOLD", 10, mark)
        hb = watch(obs, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 and m.custom_mode == 16,
                   5, "HEARTBEAT in POSHOLD")
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED

        mark = mp.send("arm throttle")
        mp.wait(r"COMPONENT_ARM_DISARM: ACCEPTED", 10, mark)
        mp.wait(r"\bARMED\b", 10, mark)
        hb = watch(obs, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1
                   and m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 5, "armed HEARTBEAT")
        assert hb.custom_mode == 16 and hb.type == mavlink.MAV_TYPE_SUBMARINE

        mark = mp.send("mode GUIDED")
        mp.wait(r"Mode GUIDED", 10, mark)
        lat, lon = global_from_ned(20.0, 10.0, *HOME)
        mark = mp.send(f"guided {lat:.7f} {lon:.7f} -4")   # a MISSION_ITEM_INT with current = 2, 4 m deep
        pt = watch(obs, lambda m: m.get_type() == "POSITION_TARGET_LOCAL_NED", 10, "the guided target")
        assert (pt.x, pt.y, pt.z) == (pytest.approx(20.0, abs=0.05), pytest.approx(10.0, abs=0.05), 4.0)

        mark = mp.send("reboot")                       # refused while armed
        mp.wait(r"PREFLIGHT_REBOOT_SHUTDOWN: TEMPORARILY_REJECTED", 10, mark)
        mark = mp.send("disarm")
        mp.wait(r"COMPONENT_ARM_DISARM: ACCEPTED", 10, mark)
        mark = mp.send("reboot")
        mp.wait(r"PREFLIGHT_REBOOT_SHUTDOWN: ACCEPTED", 10, mark)
        assert wait_until(lambda: "stopped (reboot)" in fw.output(), 10), fw.output()
        # the same process boots again: a fresh vehicle (MANUAL, disarmed) that MAVProxy keeps talking to
        hb = watch(obs, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 and m.custom_mode == 19,
                   20, "HEARTBEAT after the reboot")
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        obs.mav.param_request_read_send(1, 1, b"WP_KU", -1)
        pv = watch(obs, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "WP_KU", 10, "WP_KU")
        assert pv.param_value == pytest.approx(0.8, abs=1e-6)   # no --param-store: the start-up value again

        out = mp.output()
        assert "fence breach" not in out
        assert "timed out" not in out                  # FTP: request timed out
        assert "Unable to find parameter" not in out
        assert fetch_s < 5.0, fetch_s                  # two FTP timeouts would take longer
        assert fw.alive(), fw.output()
    finally:
        obs.close()
        mp.stop()
    assert list(state.glob("**/mav.tlog")), "MAVProxy wrote its log elsewhere"
