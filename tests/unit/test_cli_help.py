"""What the programs say about themselves: ``--version`` (the installed package's version), help texts with
their defaults and descriptions, ``--check`` (auv-firmware, auv-sitl) and the design tool, which never drops a
gains file into the working directory unasked."""
from __future__ import annotations

import re
import subprocess
from importlib import metadata

import pytest

from tests.conftest import PYTHON

PROGRAMS = {"auv-sim": "gcs.sim", "auv-gcs": "gcs", "auv-firmware": "firmware_py", "auv-sitl": "sitl",
            "python -m firmware_py.design": "firmware_py.design"}


def _run(*args: str, cwd=None, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([PYTHON, "-m", *args], capture_output=True, text=True, timeout=timeout_s, cwd=cwd)


def _help(*args: str) -> str:
    r = _run(*args, "--help")
    assert r.returncode == 0, r.stderr
    return " ".join(r.stdout.split())          # argparse wraps lines: compare on single spaces


@pytest.mark.parametrize("prog", PROGRAMS)
def test_version(prog):
    r = _run(PROGRAMS[prog], "--version")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"{prog} {metadata.version('auv-autopilot')} (auv-autopilot)"


def test_auv_sim_help_describes_every_option_with_its_default():
    text = _help("gcs.sim")
    assert "--controller {pid,lqr,both} the controller flown: pid, lqr, or both (default: an LQR run and a PID run" \
        in text
    assert "--station-keep S station keeping after the last waypoint, vehicle s (default 60" in text
    assert "--timeout S give up a run after S vehicle seconds (default: the path length at 0.2 m/s" in text
    assert "--heartbeat-timeout S wait this long for the vehicle's first heartbeat, and as long for it to be " \
           "ready to arm (default 30 s)" in text
    assert "--gcs-port P with --no-mission: the UDP port the vehicle's" in text and "(default 14550" in text


def _described(text: str) -> list[str]:
    """Entries of a help text (options, positionals, commands) that have no description."""
    bare, section = [], None
    lines = [ln for ln in text.splitlines() if ln.strip()]
    for i, ln in enumerate(lines):
        if not ln.startswith(" "):
            section = ln.rstrip(":") if ln.endswith(":") else None
            continue
        indent = 4 if section == "commands" else 2
        if section not in ("options", "positional arguments", "commands") or len(ln) - len(ln.lstrip()) != indent:
            continue
        has_text = re.search(r"\S\s{2,}\S", ln.strip()) is not None
        continued = i + 1 < len(lines) and len(lines[i + 1]) - len(lines[i + 1].lstrip()) > indent + 2
        if not has_text and not continued:
            bare.append(ln.strip())
    return bare


@pytest.mark.parametrize("command", ["", "upload", "download", "clear", "arm", "disarm", "mode", "start", "reboot",
                                     "goto", "param", "run", "log", "plot"])
def test_auv_gcs_every_command_option_and_positional_is_described(command):
    args = ["gcs"] + ([command] if command else []) + ["--help"]
    r = _run(*args)
    assert r.returncode == 0, r.stderr
    assert _described(r.stdout) == [], r.stdout
    if command:       # a description under the usage line, not only the entry in the command list
        body = r.stdout.split("\n\n")
        assert len(body) >= 2 and body[1].strip() and not body[1].startswith(("positional", "options")), r.stdout


@pytest.mark.parametrize("module, args, message", [
    ("firmware_py", ["--param", "NOPE=1"], "auv-firmware: error: --param: unknown parameter 'NOPE'"),
    ("firmware_py", ["--rate", "5000"], "auv-firmware: error: --rate: LOOP_RATE: value 5000 is out of range"),
    ("sitl", ["--rate", "30"], "sitl: error: --rate 30: the control period must be a whole number of microseconds"),
])
def test_check_refuses_what_a_start_would(module, args, message):
    r = _run(module, *args, "--check")
    assert r.returncode == 2 and r.stderr.strip().startswith(message), r.stderr


@pytest.mark.parametrize("module, args", [("firmware_py", ["--controller", "lqr"]), ("sitl", ["--rate", "50"])])
def test_check_accepts_a_good_command_line_and_opens_nothing(module, args, udp_port):
    import socket
    url = f"udpin:127.0.0.1:{udp_port}"
    extra = ["--sim", url] if module == "firmware_py" else ["--listen", url]
    r = _run(module, *args, *extra, "--check")
    assert r.returncode == 0 and r.stdout == "" and r.stderr == "", (r.stdout, r.stderr)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:    # the port was never held
        s.bind(("127.0.0.1", udp_port))


def test_design_without_a_destination_refuses_and_writes_nothing(tmp_path):
    r = _run("firmware_py.design", cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert lines == ["python -m firmware_py.design: error: where should the gains go? give --out FILE, --install "
                     "(the packaged file the autopilot loads) or --no-write (with --json or --report to see the "
                     "design)"], r.stderr
    assert list(tmp_path.iterdir()) == []


def test_design_json_alone_prints_the_document_and_writes_no_gains_file(tmp_path):
    import json
    r = _run("firmware_py.design", "--json", cwd=tmp_path, timeout_s=180)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["acceptance"]["passed"] is True
    assert list(tmp_path.iterdir()) == []


def test_docs_design_values_are_the_parameter_defaults():
    """docs/simulation.md's table of design values against the autopilot's parameter table (it gave ALLOC_BETA
    0.02 where the code has 0.05)."""
    from pathlib import Path

    from firmware_py.config.gains import load_gains
    from firmware_py.config.params import build_default_table
    table = build_default_table(load_gains())
    text = (Path(__file__).resolve().parents[2] / "docs" / "simulation.md").read_text()
    section = text.split("## Design values the paper does not give", 1)[1].split("\n## ", 1)[0]
    checked = 0
    for row in section.splitlines():
        cells = [c.strip() for c in row.strip().strip("|").split("|")]
        if len(cells) < 3 or not cells[1].startswith("`"):
            continue
        names = re.findall(r"`([A-Z_]+)`", cells[1])
        values = [float(re.match(r"[-+0-9.eE]+", v.strip()).group()) for v in cells[2].split(",")]
        assert len(names) == len(values), row
        for name, value in zip(names, values):
            assert table.get(name) == pytest.approx(value, rel=1e-6), (name, value, table.get(name))
            checked += 1
    assert checked >= 7
