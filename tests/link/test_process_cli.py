"""``python -m firmware_py`` refuses bad arguments and files with one line naming the problem, exit code 2."""
from __future__ import annotations

import errno
import socket

import pytest

from tests.conftest import PYTHON

FW = [PYTHON, "-m", "firmware_py"]


def cases(tmp_path):
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("[LOOP\nRATE = 50\n")
    unknown_key = tmp_path / "unknown.toml"
    unknown_key.write_text("[LOOP]\nRATE = 50\nSPEED = 3\n")
    out_of_range = tmp_path / "range.toml"
    out_of_range.write_text("[PLANT]\nTIMEOUT = -4\n")
    bad_gains = tmp_path / "gains.toml"
    bad_gains.write_text("format_version = 99\n")
    bad_store = tmp_path / "store.toml"
    bad_store.write_text("[WP]\nKU = 99\n")
    deep_mission = tmp_path / "mission.toml"
    deep_mission.write_text("[[waypoint]]\nframe = 1\ncommand = 16\nparam1 = 0\nparam2 = 0\nparam3 = 0\n"
                            "param4 = 0\nx = 10.0\ny = 0.0\nz = 9000.0\nautocontinue = 1\n")
    return [
        (["--rate", "abc"], "--rate"),
        (["--rate", "5000"], "LOOP_RATE"),
        (["--param", "NO_SUCH_PARAM=1"], "NO_SUCH_PARAM"),
        (["--param", "LOOP_RATE"], "NAME=VALUE"),
        (["--param", "PLANT_TIMEOUT=nan"], "PLANT_TIMEOUT"),
        (["--params", str(tmp_path / "missing.toml")], "missing.toml"),
        (["--params", str(bad_toml)], "bad.toml"),
        (["--params", str(unknown_key)], "LOOP_SPEED"),
        (["--params", str(out_of_range)], "PLANT_TIMEOUT"),
        (["--gains", str(tmp_path / "nogains.toml")], "nogains.toml"),
        (["--gains", str(bad_gains)], "gains.toml"),
        (["--home", "100,0"], "--home"),
        (["--home", "38.4"], "--home"),
        (["--sim", "nonsense"], "--sim"),
        (["--sim", "udpout:127.0.0.1"], "--sim"),
        (["--sim", ""], "--sim"),
        (["--gcs", "/etc/hostname"], "--gcs"),
        (["--mode", "FLY"], "--mode"),
        (["--mode", "77"], "--mode"),
        (["--controller", "mpc"], "--controller"),
        (["--cpu", "-1"], "--cpu"),
        (["--duration", "0"], "--duration"),
        (["--realtime", "--lockstep"], "--lockstep"),
        (["--param-store", str(bad_store)], "--param-store"),
        (["--param-store", str(tmp_path / "no" / "dir" / "s.toml")], "does not exist"),
        (["--param-store", str(tmp_path)], "is a directory"),
        (["--mission-store", str(deep_mission)], "waypoint 1: depth 9000 m below the rated"),
        (["--mission-store", str(tmp_path / "no" / "m.toml")], "--mission-store"),
        (["--bogus"], "--bogus"),
    ]


def test_bad_arguments_one_line_exit_2(spawn, tmp_path, udp_port):
    todo = cases(tmp_path)
    # all at once: each start costs an interpreter, and they are independent
    procs = [(spawn(FW + ["--sim", f"udpout:127.0.0.1:{udp_port}", "--gcs", f"udpout:127.0.0.1:{udp_port}"] + args,
                    name=f"bad{i}"), args, needle) for i, (args, needle) in enumerate(todo)]
    failures = []
    for p, args, needle in procs:
        rc = p.popen.wait(30)
        out = p.output().strip()
        lines = out.splitlines()
        if rc != 2 or len(lines) != 1 or "Traceback" in out or needle not in out \
                or not lines[0].startswith("auv-firmware: error:"):
            failures.append(f"{args}: rc={rc} output={out!r}")
    assert not failures, "\n".join(failures)


def test_help_exits_0(spawn):
    p = spawn(FW + ["--help"], name="help")
    assert p.popen.wait(30) == 0
    out = p.output()
    for opt in ("--sim", "--gcs", "--params", "--param", "--gains", "--home", "--lockstep", "--realtime",
                "--rate", "--perf", "--controller", "--arm", "--mode", "--cpu", "--fifo"):
        assert opt in out


def test_default_plant_url_is_udp_4560(spawn, udp_port):
    # without --sim the firmware calls the plant at its documented default, udpout:127.0.0.1:4560
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        try:
            sock.bind(("127.0.0.1", 4560))
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                pytest.skip("127.0.0.1:4560 is in use on this machine")
            raise
        sock.settimeout(20.0)
        p = spawn(FW + ["--gcs", f"udpout:127.0.0.1:{udp_port}", "--duration", "3"], name="default-sim")
        data, _ = sock.recvfrom(4096)          # the 1 Hz HEARTBEAT to the plant, or the zero command
        assert data[0] == 0xFD                   # a MAVLink 2 frame
        assert p.popen.wait(30) == 0, p.output()
        assert "stopped (duration)" in p.output()
    finally:
        sock.close()
