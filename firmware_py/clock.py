"""Clocks for the fixed-rate loop; the scheduler never reads time any other way.

- ``MonotonicClock``  wall-clock mode: ``time.monotonic`` seconds; ``sleep_until`` sleeps, then spins to the deadline
- ``FakeClock``       tests: time moves only when told to (``sleep_until`` jumps, plus injected lateness)
- ``LockstepClock``   lockstep mode: vehicle time is the plant's ODOMETRY ``time_usec``; classifies each stamp
                      as new, duplicate (a retry: answer from the cache) or backwards (the plant restarted)
- ``realtime_setup``  SCHED_FIFO and CPU affinity when permitted, quietly skipped otherwise

Times are plain float seconds (the float free list means reading the clock allocates nothing on the heap).
"""
from __future__ import annotations

import os
import time

__all__ = ["MonotonicClock", "FakeClock", "LockstepClock", "STAMP_NEW", "STAMP_DUPLICATE", "STAMP_BACKWARDS",
           "realtime_setup"]

STAMP_NEW = 0          # time_usec later than the last one: one control tick
STAMP_DUPLICATE = 1    # equal to the last one: the plant re-sent a state (our reply was lost)
STAMP_BACKWARDS = 2    # earlier than the last one: the plant was restarted or reset


class MonotonicClock:
    """Wall clock for the real-time loop.

    ``sleep_until(t)`` sleeps until ``spin_s`` before ``t`` and then busy-waits: the kernel's timer slack and
    wake-up latency (about 60-200 us here) then no longer land on the deadline. Measured on this 2-core machine
    at 100 Hz: sleep alone gives a p99 wake-up lateness of about 190 us, sleep + a 250 us spin about 3 us
    (with SCHED_FIFO), at the cost of ``spin_s`` of CPU per tick (2.5 % at 100 Hz, 25 % at 1 kHz).

    Usage::

        clock = MonotonicClock(spin_s=250e-6)
        t = clock.now()
        clock.sleep_until(t + 0.02)
    """
    __slots__ = ("spin_s",)

    def __init__(self, spin_s: float = 250e-6):
        if not spin_s >= 0.0:
            raise ValueError(f"spin_s must be >= 0, got {spin_s!r}")
        self.spin_s = float(spin_s)

    @staticmethod
    def now() -> float:
        """Monotonic time, s."""
        return time.monotonic()

    def sleep_until(self, t_s: float) -> None:
        """Return at or just after ``t_s`` (monotonic s); returns at once if it has passed."""
        remaining = t_s - time.monotonic() - self.spin_s
        if remaining > 0.0:
            time.sleep(remaining)
        while time.monotonic() < t_s:
            pass


class FakeClock:
    """A clock that moves only when told to; for unit tests of the scheduler (no real sleeping).

    ``sleep_until(t)`` jumps to ``max(now, t) + lateness_s`` where ``lateness_s`` is what the test injects,
    optionally once (``stall(extra_s)`` adds a one-off delay to the next wake-up, like a host pause).
    """
    __slots__ = ("t", "lateness_s", "_stall_s", "sleeps")

    def __init__(self, t0_s: float = 1000.0, lateness_s: float = 0.0):
        self.t = float(t0_s)
        self.lateness_s = float(lateness_s)
        self._stall_s = 0.0
        self.sleeps = 0

    def now(self) -> float:
        return self.t

    def advance(self, dt_s: float) -> None:
        """Time passes (as if a task ran for ``dt_s``)."""
        self.t += dt_s

    def stall(self, extra_s: float) -> None:
        """The next wake-up comes ``extra_s`` late (a one-off pause of the whole process)."""
        self._stall_s += extra_s

    def sleep_until(self, t_s: float) -> None:
        self.sleeps += 1
        if t_s > self.t:
            self.t = t_s
        self.t += self.lateness_s + self._stall_s
        self._stall_s = 0.0


class LockstepClock:
    """Vehicle time in lockstep: the plant owns time, and each ODOMETRY ``time_usec`` is "now".

    ``observe(stamp_us)`` classifies the stamp against the last one and, for a new or backwards stamp,
    makes it current; ``dt_s`` is then the step since the previous stamp (for the first stamp, and after a
    backwards jump, ``nominal_dt_s``), capped at ``max_dt_s`` so that a gap in the plant's time (a restart
    with another initial time) does not feed one huge step to the integrators.
    """
    __slots__ = ("now_us", "dt_s", "nominal_dt_s", "max_dt_s", "_started")

    def __init__(self, nominal_dt_s: float = 0.02, max_dt_s: float = 0.25):
        self.now_us = 0
        self.dt_s = nominal_dt_s
        self.nominal_dt_s = nominal_dt_s
        self.max_dt_s = max_dt_s
        self._started = False

    @property
    def started(self) -> bool:
        """True once a stamp has been observed."""
        return self._started

    def now(self) -> float:
        """Vehicle time, s."""
        return self.now_us * 1e-6

    def observe(self, stamp_us: int) -> int:
        """Classify ``stamp_us`` (STAMP_NEW, STAMP_DUPLICATE or STAMP_BACKWARDS) and advance to it."""
        if not self._started:
            self._started = True
            self.now_us = stamp_us
            self.dt_s = self.nominal_dt_s
            return STAMP_NEW
        if stamp_us == self.now_us:
            return STAMP_DUPLICATE
        if stamp_us < self.now_us:
            self.now_us = stamp_us
            self.dt_s = self.nominal_dt_s
            return STAMP_BACKWARDS
        dt_s = (stamp_us - self.now_us) * 1e-6
        self.dt_s = dt_s if dt_s < self.max_dt_s else self.max_dt_s
        self.now_us = stamp_us
        return STAMP_NEW

    def reset(self) -> None:
        """Forget the last stamp (the next one counts as the first)."""
        self._started = False
        self.now_us = 0
        self.dt_s = self.nominal_dt_s


def realtime_setup(cpu: int | None = None, fifo: bool = False, priority: int = 50) -> dict:
    """Pin the process to ``cpu`` and ask for SCHED_FIFO at ``priority``; what is not permitted is skipped.

    Parameters
    ----------
    cpu : int or None
        CPU index for ``os.sched_setaffinity``; None leaves the affinity alone.
    fifo : bool
        Request ``SCHED_FIFO``. Needs CAP_SYS_NICE (or root); without it the request is quietly skipped.
    priority : int
        SCHED_FIFO priority, 1..99.

    Returns
    -------
    dict
        ``{"cpu": int | None, "fifo": bool, "notes": [str, ...]}``: what was actually applied, and why not.
    """
    applied = {"cpu": None, "fifo": False, "notes": []}
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            applied["cpu"] = cpu
        except (OSError, AttributeError, ValueError) as e:
            applied["notes"].append(f"cpu {cpu} not applied: {e}")
    if fifo:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            applied["fifo"] = True
        except (OSError, AttributeError) as e:
            applied["notes"].append(f"SCHED_FIFO not applied: {e}")
    return applied
