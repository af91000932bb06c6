"""Clocks for the fixed-rate loop; the scheduler never reads time any other way.

- ``SpinLead``        how long before a deadline to stop sleeping: a floor plus the online p99 of the sleep's overshoot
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

__all__ = ["SpinLead", "MonotonicClock", "FakeClock", "LockstepClock", "STAMP_NEW", "STAMP_DUPLICATE",
           "STAMP_BACKWARDS", "realtime_setup"]

STAMP_NEW = 0          # time_usec later than the last one: one control tick
STAMP_DUPLICATE = 1    # equal to the last one: the plant re-sent a state (our reply was lost)
STAMP_BACKWARDS = 2    # earlier than the last one: the plant was restarted or reset


class SpinLead:
    """How long before a deadline the loop stops sleeping: a fixed floor plus the kernel's recent wake-up lateness.

    The loop asks the kernel to wake it ``lead_s`` before the deadline and spins the rest. The lead must cover
    the kernel's (and, in a virtual machine, the host's) wake-up lateness, which changes with the host's load:
    on this machine the p99 of a 100 Hz sleep came back 100-200 us late in quiet hours and 600-1600 us late in
    busy ones (a vCPU that idles halts, and the host takes that long to run it again). A fixed 250 us lead then
    lands the loop's p99 on the host's figure; spinning a fixed 1.5 ms costs 15 % of a core at 100 Hz in every
    hour. This estimates the p99 of the sleep's overshoot online and uses ``floor + p99`` as the lead, capped:

        q <- q + eta * p        if overshoot > q      (stochastic-approximation quantile: at equilibrium
        q <- q - eta * (1 - p)  otherwise              a fraction 1 - p of the overshoots lies above q)
        lead = min(cap, floor_s + q)

    with p = 0.99 and eta = 100 us (q climbs 99 us per overshoot above it and falls 1 us per one below, i.e.
    100 us per second at 100 Hz; it rides up to one step above the true p99). It starts at the cap and comes
    down, so the seconds the estimate takes to settle cost CPU, not late wake-ups. ``cap_s`` (``LOOP_SPIN_MAX_US``,
    and at most half the period, so the loop sleeps at least half of every tick and SCHED_FIFO's throttling at
    95 % of a CPU never engages) bounds the CPU it can cost, and q never exceeds what the cap lets it use (a host
    stall of seconds does not leave it minutes to come down); the floor holds even above the cap.
    ``cap_s <= floor_s`` gives the fixed lead ``floor_s``. Plain floats: an update allocates nothing.

    Usage::

        lead = SpinLead(floor_s=250e-6, cap_s=2e-3, period_s=0.01)
        wake_at = deadline - lead.lead_s
        ...                                   # sleep until wake_at, read the clock
        lead.update(woke - wake_at)
    """
    __slots__ = ("floor_s", "max_s", "cap_s", "q_s", "lead_s", "lead_max_s")

    P = 0.99          # the quantile of the overshoot the lead covers
    MAX_DUTY = 0.5    # the lead is at most this fraction of the period
    ETA_S = 100e-6    # step of the quantile estimate, s

    def __init__(self, floor_s: float = 250e-6, cap_s: float = 2e-3, period_s: float = 0.02):
        if not floor_s >= 0.0:
            raise ValueError(f"floor_s must be >= 0, got {floor_s!r}")
        if not cap_s >= 0.0:
            raise ValueError(f"cap_s must be >= 0, got {cap_s!r}")
        if not period_s > 0.0:
            raise ValueError(f"period_s must be > 0, got {period_s!r}")
        self.floor_s = float(floor_s)
        self.max_s = float(cap_s)
        self.cap_s = 0.0
        self.q_s = 0.0            # estimate of the sleep overshoot's p99, s
        self.lead_s = 0.0
        self.lead_max_s = 0.0     # largest lead used since start, s
        self.set_period(period_s)
        if self.adaptive:         # start at the cap and come down: no late wake-up while the estimate settles
            self.q_s = self.cap_s - self.floor_s if self.cap_s > self.floor_s else 0.0
            self._apply()

    @property
    def adaptive(self) -> bool:
        return self.max_s > self.floor_s

    def set_period(self, period_s: float) -> None:
        """The loop's period changed: the cap is at most ``MAX_DUTY`` of it."""
        half = self.MAX_DUTY * period_s
        self.cap_s = self.max_s if self.max_s < half else half
        self._apply()

    def set_floor(self, floor_s: float) -> None:
        self.floor_s = float(floor_s)
        self._apply()

    def set_max(self, cap_s: float, period_s: float) -> None:
        self.max_s = float(cap_s)
        self.set_period(period_s)

    def update(self, overshoot_s: float) -> None:
        """One sleep came back ``overshoot_s`` after the time asked for."""
        if overshoot_s > self.q_s:
            q = self.q_s + self.ETA_S * self.P
            room = self.cap_s - self.floor_s
            if q > room:
                q = room if room > 0.0 else 0.0
            self.q_s = q
        else:
            q = self.q_s - self.ETA_S * (1.0 - self.P)
            self.q_s = q if q > 0.0 else 0.0
        self._apply()

    def _apply(self) -> None:
        lead = self.floor_s
        if self.max_s > self.floor_s:           # adaptive; the floor always holds, the cap bounds the rest
            lead += self.q_s
            top = self.cap_s if self.cap_s > self.floor_s else self.floor_s
            if lead > top:
                lead = top
        self.lead_s = lead
        if lead > self.lead_max_s:
            self.lead_max_s = lead


class MonotonicClock:
    """Wall clock for the real-time loop.

    ``sleep_until(t)`` sleeps until ``lead.lead_s`` before ``t`` and then busy-waits, so the kernel's timer slack
    and wake-up latency no longer land on the deadline; each sleep's overshoot feeds ``SpinLead``, which keeps
    the lead just above the wake-up lateness of the last seconds. Measured on this 2-core machine at 100 Hz with
    SCHED_FIFO against the plant, host busy (``docs/performance.md``): a fixed 250 us lead gave a p99 lateness of
    1259 us for 4.6 % of a core, the adaptive lead 193 us for 19.4 %; on a quiet host a fixed 250 us gives about 3 us.

    Usage::

        clock = MonotonicClock(spin_s=250e-6, spin_max_s=2e-3, period_s=0.01)
        t = clock.now()
        clock.sleep_until(t + 0.01)
    """
    __slots__ = ("lead",)

    def __init__(self, spin_s: float = 250e-6, spin_max_s: float = 0.0, period_s: float = 0.02):
        if not spin_s >= 0.0:
            raise ValueError(f"spin_s must be >= 0, got {spin_s!r}")
        self.lead = SpinLead(spin_s, spin_max_s, period_s)

    @staticmethod
    def now() -> float:
        """Monotonic time, s."""
        return time.monotonic()

    def sleep_until(self, t_s: float) -> None:
        """Return at or just after ``t_s`` (monotonic s); returns at once if it has passed."""
        wake_s = t_s - self.lead.lead_s
        remaining = wake_s - time.monotonic()
        if remaining > 0.0:
            time.sleep(remaining)
            self.lead.update(time.monotonic() - wake_s)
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
