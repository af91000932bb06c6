"""What the two command lines (``auv-gcs``, ``auv-sim``) share: one-line usage errors (exit 2) and SIGTERM.

- ``UsageError``: a bad argument or file; ``Parser``: an ``ArgumentParser`` that raises it instead of printing
  its usage block; ``non_negative(name, v)``: the check of a duration or pace option.
- ``Terminated`` / ``on_term``: SIGTERM raised in the main thread, so that ``finally`` blocks stop children and
  flush logs; the exit code is ``128 + signum``.
"""
from __future__ import annotations

import argparse
import math

__all__ = ["UsageError", "Parser", "non_negative", "Terminated", "on_term"]


class UsageError(Exception):
    """A bad argument or file: exit code 2."""


class Parser(argparse.ArgumentParser):
    def error(self, message):   # one line, exit 2 (argparse would print the usage block too)
        raise UsageError(message)


def non_negative(name: str, v: float | None) -> None:
    """``UsageError`` unless ``v`` is None or a finite number >= 0."""
    if v is not None and not (math.isfinite(v) and v >= 0):
        raise UsageError(f"{name} must be a non-negative number, not {v}")


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that ``finally`` blocks run."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def on_term(signum, _frame):
    raise Terminated(signum)
