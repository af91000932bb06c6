"""``python -m sitl`` command line: every bad argument gives one line naming it and exit code 2.

The full table runs ``main(argv)`` in this process (the same code path, no interpreter start-up per case);
a subset runs the real ``python -m sitl`` process to show the same one line, exit code and no traceback.
"""
from __future__ import annotations

import socket

import pytest

from sitl.__main__ import main
from tests.conftest import PYTHON
from tests.sitl.test_hil_support import log_text


def _run(spawn, args):
    proc = spawn([PYTHON, "-m", "sitl", *args], name="sitl-cli")
    rc = proc.popen.wait(20)
    proc.stop()
    return rc, log_text(proc)


def _run_inline(capsys, args):
    try:
        rc = main(list(args))
    except SystemExit as e:
        rc = e.code
    out = capsys.readouterr()
    return rc, out.out + out.err


@pytest.mark.parametrize("args, names", [
    (["--rate", "30"], "--rate 30"),
    (["--rate", "0"], "--rate"),
    (["--rate", "fast"], "--rate 'fast'"),
    (["--rate", "2000"], "--rate 2000"),
    (["--substeps", "1"], "--substeps 1"),          # 20 ms physics step at 50 Hz: too long
    (["--speedup", "-1"], "--speedup"),
    (["--speedup", "nan"], "--speedup"),
    (["--realtime", "--speedup", "2"], "--speedup"),
    (["--current", "1,2"], "--current"),
    (["--current", "1,2,x"], "--current"),
    (["--x0", "1,2,3"], "--x0"),
    (["--x0", ",".join(["0"] * 12), "--north", "3"], "--x0"),
    (["--heading-deg", "inf"], "--heading-deg"),
    (["--listen", "tcp:127.0.0.1:5760"], "--listen tcp:127.0.0.1:5760"),
    (["--listen", "udpin:127.0.0.1:99999"], "--listen udpin:127.0.0.1:99999"),
    (["--listen", "udpin:127.0.0.1"], "--listen udpin:127.0.0.1"),
    (["--listen", "/dev/does-not-exist"], "--listen /dev/does-not-exist"),
    (["--sysid", "0"], "--sysid"),
    (["--retry-ms", "0"], "--retry-ms"),
    (["--max-time", "-3"], "--max-time"),
    (["--log-states", "/nonexistent-dir/states.bin"], "--log-states"),
    (["--no-such-option"], "--no-such-option"),
])
def test_bad_argument_gives_one_line_and_exit_code_2(capsys, args, names):
    rc, out = _run_inline(capsys, args)
    lines = out.strip().splitlines()
    assert rc == 2, out
    assert len(lines) == 1 and lines[0].startswith("sitl: error: ") and names in lines[0], out


@pytest.mark.parametrize("args, names", [
    (["--rate", "30"], "--rate 30"),
    (["--x0", ",".join(["0"] * 12), "--north", "3"], "--x0"),
    (["--listen", "tcp:127.0.0.1:5760"], "--listen tcp:127.0.0.1:5760"),
    (["--no-such-option"], "--no-such-option"),
])
def test_bad_argument_to_the_process_gives_one_line_and_exit_code_2(spawn, args, names):
    rc, out = _run(spawn, args)
    lines = out.strip().splitlines()
    assert rc == 2, out
    assert len(lines) == 1 and lines[0].startswith("sitl: error: ") and names in lines[0], out


def test_bad_vehicle_file_gives_one_line_and_exit_code_2(spawn, tmp_path):
    missing = tmp_path / "missing.toml"
    rc, out = _run(spawn, ["--vehicle", str(missing)])
    assert rc == 2 and len(out.strip().splitlines()) == 1 and "missing.toml" in out, out
    broken = tmp_path / "broken.toml"
    broken.write_text("this is = = not toml\n")
    rc, out = _run(spawn, ["--vehicle", str(broken)])
    assert rc == 2 and len(out.strip().splitlines()) == 1 and "broken.toml" in out, out
    assert "Traceback" not in out


def test_a_port_in_use_is_a_one_line_error(spawn):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        rc, out = _run(spawn, ["--listen", f"udpin:127.0.0.1:{port}"])
    assert rc == 2, out
    assert out.strip() == f"sitl: error: --listen udpin:127.0.0.1:{port}: cannot bind 127.0.0.1:{port} " \
                          f"(Address already in use)"


def test_help_lists_the_options(capsys):
    rc, out = _run_inline(capsys, ["--help"])
    assert rc == 0
    for opt in ("--listen", "--vehicle", "--rate", "--speedup", "--realtime", "--current", "--x0", "--north",
                "--depth", "--heading-deg", "--max-time", "--cpu", "--log-states"):
        assert opt in out
