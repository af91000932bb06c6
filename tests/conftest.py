"""Shared fixtures: free loopback ports and child processes that are always stopped by PID."""
from __future__ import annotations

import os
import socket
import sys
import time
from pathlib import Path

import pytest

from auv_common.child import ChildProcess

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "common")

REPO = Path(__file__).resolve().parent.parent


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Proc(ChildProcess):
    """A child process started by a test, in the repository; ``stop()`` ends it by PID (SIGINT, SIGTERM, SIGKILL)."""

    def __init__(self, args: list[str], log_path: Path, env: dict | None = None, cwd: Path | None = None):
        super().__init__(args, log_path, env=env, cwd=cwd or REPO)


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
