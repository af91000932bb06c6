"""Which CPU to run on: the CPUs this process may use and the idlest of them, from /proc/stat (Linux).

- ``allowed_cpus() -> list[int]``: ``os.sched_getaffinity(0)``, sorted; [] where unknown.
- ``idle_ticks(text) -> {cpu: idle + iowait}``: the per-CPU idle counters of one /proc/stat reading.
- ``idlest_cpu(sample_s=0.1) -> int | None``: reads /proc/stat twice ``sample_s`` apart and returns the allowed
  CPU with the most idle time in between (the first allowed CPU if /proc/stat cannot be read, None if the
  allowed set is unknown). A lockstep plant/autopilot pair pinned to a busy CPU runs at a third of its speed.
"""
from __future__ import annotations

import os
import re
import time

__all__ = ["allowed_cpus", "idle_ticks", "idlest_of", "idlest_cpu"]

_CPU_LINE = re.compile(r"^cpu(\d+)\s+(.*)", re.MULTILINE)


def allowed_cpus() -> list[int]:
    try:
        return sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return []


def idle_ticks(text: str) -> dict[int, int]:
    """Per-CPU ``idle + iowait`` (fields 4 and 5 of a ``cpuN`` line) of one /proc/stat reading."""
    out = {}
    for m in _CPU_LINE.finditer(text):
        v = m.group(2).split()
        out[int(m.group(1))] = int(v[3]) + (int(v[4]) if len(v) > 4 else 0)
    return out


def idlest_of(cpus: list[int], before: dict[int, int], after: dict[int, int]) -> int | None:
    """The CPU of ``cpus`` whose idle counter grew most from ``before`` to ``after`` (ties: the lowest)."""
    if not cpus:
        return None
    known = [c for c in cpus if c in before and c in after]
    return max(known, key=lambda c: (after[c] - before[c], -c)) if known else cpus[0]


def _read_stat() -> str:
    try:
        with open("/proc/stat") as f:
            return f.read()
    except OSError:
        return ""


def idlest_cpu(sample_s: float = 0.1) -> int | None:
    """The allowed CPU with the most idle time over ``sample_s`` (see module docstring)."""
    cpus = allowed_cpus()
    if not cpus:
        return None
    before = idle_ticks(_read_stat())
    time.sleep(sample_s)
    return idlest_of(cpus, before, idle_ticks(_read_stat()))
