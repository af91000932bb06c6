"""ChildProcess: output kept after stop, and the SIGINT -> SIGTERM -> SIGKILL escalation by PID."""
from __future__ import annotations

import signal
import sys

from auv_common.child import ChildProcess
from tests.conftest import wait_until


def _started(tmp_path, name: str, code: str) -> ChildProcess:
    c = ChildProcess([sys.executable, "-c", code], tmp_path / f"{name}.log")
    assert wait_until(lambda: "ready" in c.output(), 10.0), c.output()
    return c


def test_sigint_stops_a_well_behaved_child_and_its_output_survives_stop(tmp_path):
    c = _started(tmp_path, "a", "import sys, time; print('ready', flush=True); time.sleep(60)")
    rc = c.stop(timeout_s=5.0)
    assert rc != 0 and rc != -signal.SIGKILL          # ended by the SIGINT (KeyboardInterrupt), not killed
    assert not c.alive()
    assert c.tail(1) == [c.output().splitlines()[-1]]  # readable after the log was closed
    assert "ready" in c.output()


def test_a_child_ignoring_sigint_and_sigterm_is_killed(tmp_path):
    code = ("import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
            "signal.signal(signal.SIGTERM, signal.SIG_IGN); print('ready', flush=True); time.sleep(60)")
    c = _started(tmp_path, "b", code)
    assert c.stop(timeout_s=0.2, grace_s=0.2) == -signal.SIGKILL
    assert not c.alive()


def test_sigterm_is_tried_before_sigkill(tmp_path):
    code = ("import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
            "print('ready', flush=True); time.sleep(60)")
    c = _started(tmp_path, "c", code)
    assert c.stop(timeout_s=0.2, grace_s=5.0) == -signal.SIGTERM
