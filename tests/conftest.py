"""Shared fixtures: free loopback ports and child processes that are always stopped by PID."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "common")

REPO = Path(__file__).resolve().parent.parent


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Proc:
    """A child process started by a test; ``stop()`` ends it by PID (SIGINT, then SIGTERM, then SIGKILL)."""

    def __init__(self, args: list[str], log_path: Path, env: dict | None = None, cwd: Path | None = None):
        self.args = args
        self.log_path = log_path
        self._log = open(log_path, "wb")
        full_env = dict(os.environ)
        full_env.setdefault("PYTHONUNBUFFERED", "1")
        if env:
            full_env.update(env)
        self.popen = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT, env=full_env,
                                      cwd=str(cwd or REPO), start_new_session=True)
        self.pid = self.popen.pid

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 10.0) -> int:
        """Stop the process by PID and return its exit code."""
        for s, t in ((sig, timeout_s), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.popen.poll() is not None:
                break
            try:
                os.kill(self.pid, s)
            except ProcessLookupError:
                break
            try:
                self.popen.wait(t)
            except subprocess.TimeoutExpired:
                continue
        rc = self.popen.wait(5)
        self._log.close()
        return rc


@pytest.fixture
def spawn(tmp_path):
    """``spawn(args, name=...)`` starts a child; every child is stopped by PID at teardown, pass or fail."""
    procs: list[Proc] = []

    def _spawn(args: list[str], name: str = "proc", env: dict | None = None, cwd: Path | None = None) -> Proc:
        p = Proc(args, tmp_path / f"{name}-{len(procs)}.log", env=env, cwd=cwd)
        procs.append(p)
        return p

    yield _spawn
    for p in reversed(procs):
        p.stop()


@pytest.fixture
def udp_port() -> int:
    return free_udp_port()


PYTHON = sys.executable


def wait_until(pred, timeout_s: float, interval_s: float = 0.02):
    """Poll ``pred`` until it returns a truthy value or the timeout passes; returns the last value."""
    end = time.monotonic() + timeout_s
    while True:
        v = pred()
        if v or time.monotonic() > end:
            return v
        time.sleep(interval_s)
