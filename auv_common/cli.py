"""The command line of every program (auv-firmware, auv-sitl, auv-gcs, auv-sim, the design tool, the
benchmarks): one-line usage errors with exit code 2, and SIGTERM.

- ``UsageError``: a bad argument or file; ``Parser``: an ``ArgumentParser`` that raises it instead of printing
  its usage block; ``fail(prog, e)``: print ``PROG: error: MESSAGE`` on stderr and return 2;
  ``parse(parser, argv)``: parse, or print the one line and exit 2 (for programs with nothing else to clean up);
  ``non_negative(name, v)``: the check of a duration or pace option; ``add_version(parser)``: ``--version``,
  the installed package's version (``importlib.metadata``).
- ``Terminated`` / ``on_term``: SIGTERM raised in the main thread, so that ``finally`` blocks stop children and
  flush logs; the exit code is ``128 + signum``.
"""
from __future__ import annotations

import argparse
import math
import sys
from importlib import metadata

__all__ = ["UsageError", "Parser", "fail", "parse", "non_negative", "add_version", "package_version",
           "Terminated", "on_term"]

DISTRIBUTION = "auv-autopilot"      # the name pyproject.toml installs the three programs under


class UsageError(Exception):
    """A bad argument or file: exit code 2."""


class Parser(argparse.ArgumentParser):
    """``ArgumentParser`` whose errors raise ``UsageError`` (argparse would print its usage block and exit)."""

    def error(self, message):
        raise UsageError(message)


def fail(prog: str, error) -> int:
    """Print ``PROG: error: MESSAGE`` (one line) on stderr; returns the usage exit code, 2."""
    print(f"{prog}: error: {error}", file=sys.stderr)
    return 2


def parse(parser: argparse.ArgumentParser, argv=None, name: str | None = None) -> argparse.Namespace:
    """``parser.parse_args(argv)``, or the one-line error (``NAME: error: ...``, NAME defaulting to the
    parser's prog) and ``SystemExit(2)``."""
    try:
        return parser.parse_args(argv)
    except UsageError as e:
        raise SystemExit(fail(name or parser.prog, e)) from None


def non_negative(name: str, v: float | None) -> None:
    """``UsageError`` unless ``v`` is None or a finite number >= 0."""
    if v is not None and not (math.isfinite(v) and v >= 0):
        raise UsageError(f"{name} must be a non-negative number, not {v}")


def package_version() -> str:
    """The installed version of the project (pyproject.toml's ``version``), "unknown" when it is not installed."""
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return "unknown"


def add_version(parser: argparse.ArgumentParser) -> None:
    """``--version``: print ``PROG VERSION (auv-autopilot)`` and exit 0."""
    parser.add_argument("--version", action="version",
                        version=f"%(prog)s {package_version()} ({DISTRIBUTION})",
                        help="print the version and exit")


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that ``finally`` blocks run."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def on_term(signum, _frame):
    raise Terminated(signum)
