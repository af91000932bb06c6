"""A child process whose output goes to a log file, stopped by its PID.

- ``ChildProcess(args, log_path)``: start it in its own session (a Ctrl-C to the parent is not sent to it).
- ``stop()``: SIGINT (or the signal given), then SIGTERM, then SIGKILL, each with its own wait; returns the exit code.
- ``output()``, ``tail(n)``: what it wrote so far, also after ``stop()``.

Used wherever the project launches its own programs: ``auv-sim`` (gcs/sim.py), the loop benchmark
(bench_loop.py) and the tests.
"""
from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

__all__ = ["ChildProcess"]


class ChildProcess:
    """One child process with stdout and stderr in ``log_path``."""

    def __init__(self, args: list[str], log_path: Path, env: dict | None = None, cwd: Path | None = None,
                 stdin=None, preexec_fn=None):
        self.args = args
        self.log_path = Path(log_path)
        self._log = open(self.log_path, "wb")
        full_env = dict(os.environ, PYTHONUNBUFFERED="1")
        if env:
            full_env.update(env)
        self.popen = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT, stdin=stdin, env=full_env,
                                      cwd=None if cwd is None else str(cwd), start_new_session=True,
                                      preexec_fn=preexec_fn)
        self.pid = self.popen.pid

    def poll(self) -> int | None:
        return self.popen.poll()

    def alive(self) -> bool:
        return self.popen.poll() is None

    def output(self) -> str:
        """Everything the child wrote so far."""
        if not self._log.closed:
            self._log.flush()
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def tail(self, n: int = 8) -> list[str]:
        """The last ``n`` non-blank lines of its output."""
        return [ln for ln in self.output().splitlines() if ln.strip()][-n:]

    def stop(self, sig: int | None = signal.SIGINT, timeout_s: float = 10.0, grace_s: float = 3.0) -> int:
        """End the child by PID: ``sig`` and up to ``timeout_s``, then SIGTERM and SIGKILL with ``grace_s`` each.

        ``sig=None`` sends nothing first, only waits ``timeout_s`` (for a child already told to end, e.g. by EOF).
        """
        for s, t in ((sig, timeout_s), (signal.SIGTERM, grace_s), (signal.SIGKILL, grace_s)):
            if self.popen.poll() is not None:
                break
            if s is not None:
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
