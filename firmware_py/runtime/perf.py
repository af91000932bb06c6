"""Timing statistics of the fixed-rate loop, in fixed-size structures (ArduPilot AP::PerfInfo, PX4 perf counters).

- ``Histogram``  log-spaced bins from 1 us to 1 s (20 per decade), an underflow and an overflow bin; percentiles
- ``TaskStats``  per task: runs, min/avg/max us, overruns over its budget, slips (started a period late), and
                 the same worst case and overrun count per 1 Hz window
- ``task_clock`` the clock task run times are measured on: this thread's CPU time, so that time the process spends
                 off the CPU (preempted, the host's steal) is not billed to the task that happened to be running
- ``Perf``       loop counters (ticks, slips, missed deadlines, long loops), wake-up lateness (cumulative and per
                 1 Hz window), the garbage-collection counter, the 1 Hz report and the ``--perf`` table

Nothing here grows while the loop runs: counts live in lists sized at construction. The ground-station link reads
the plain attributes ``loop_hz``, ``load``, ``wake_p50_us``, ``wake_p99_us``, ``wake_max_us``, ``overruns``,
``slips``, ``missed``, ``ticks``, ``gc_count``, ``spin_lead_us`` (the values of the last 1 Hz window; totals for
the counters).
"""
from __future__ import annotations

import gc
import math
import time
from array import array

__all__ = ["WAKE_BINS_PER_DECADE", "Histogram", "TaskStats", "Perf", "task_clock"]

# Task run times and the loop's busy time are CPU time of the loop's thread (clock_gettime(CLOCK_THREAD_CPUTIME_ID),
# about 0.5 us a call here), not wall time. Measured in a lockstep run with plant and autopilot on one CPU: the
# wall-time "overruns" of the control task (up to 20 ms against its 2 ms budget) had used 40-180 us of CPU (2 of 50,
# on a machine busy with other work, 3.1-3.3 ms: those still count) and contained one involuntary context switch
# and no voluntary one, or no switch at all (the host's steal): the HIL_ACTUATOR_CONTROLS sendto wakes the plant,
# which preempts the sender inside the call, runs its step, and whatever else is runnable on that CPU runs before
# the autopilot gets it back. That is the plant's and other processes' time, not the task's work. Wall-time effects
# stay visible where they matter: wake-up lateness, slips and missed deadlines (real time), and the ODOMETRY ->
# HIL_ACTUATOR_CONTROLS latency (lockstep), which are all measured on the wall clock.
task_clock = time.thread_time

# The wake-up histogram since start is read against cyclictest's exact microseconds (issue 6): 200 bins per decade
# report a percentile at most 1.2 % high (1,202 counters); the 1 Hz window keeps the default 20 (at most 12 % high).
WAKE_BINS_PER_DECADE = 200


class Histogram:
    """Counts of durations (us) in log-spaced bins; percentiles are read as the upper edge of a bin.

    Bin 0 holds x < lo_us, bin i (1 <= i <= n) holds lo * 10**((i-1)/bpd) <= x < lo * 10**(i/bpd), bin n+1
    holds x >= hi_us. With 20 bins per decade a percentile is reported at most 12 % high (200: 1.2 %) and never low
    (the exact maximum is kept separately and caps every percentile).
    """
    __slots__ = ("counts", "n", "max_us", "lo_us", "hi_us", "bpd", "_nbins", "_edges")

    def __init__(self, lo_us: float = 1.0, hi_us: float = 1e6, bins_per_decade: int = 20):
        if not (0.0 < lo_us < hi_us) or bins_per_decade < 1:
            raise ValueError("need 0 < lo_us < hi_us and bins_per_decade >= 1")
        self.lo_us = float(lo_us)
        self.hi_us = float(hi_us)
        self.bpd = int(bins_per_decade)
        self._nbins = int(round(math.log10(hi_us / lo_us) * bins_per_decade))
        self.counts = [0] * (self._nbins + 2)
        # upper edges: bin 0 -> lo, bin i -> lo*10^(i/bpd), overflow -> inf (capped by max_us when read)
        self._edges = [self.lo_us * 10.0 ** (i / self.bpd) for i in range(self._nbins + 1)] + [math.inf]
        self.n = 0
        self.max_us = 0.0

    def add(self, x_us: float) -> None:
        """Count one duration (us). Allocation-free for float input."""
        if x_us < self.lo_us:
            i = 0
        elif x_us >= self.hi_us:
            i = self._nbins + 1
        else:
            i = 1 + int(math.log10(x_us / self.lo_us) * self.bpd)
            if i > self._nbins:       # rounding at the top edge
                i = self._nbins
        self.counts[i] += 1
        self.n += 1
        if x_us > self.max_us:
            self.max_us = x_us

    def percentile(self, p: float) -> float:
        """Upper bin edge at quantile ``p`` in [0, 100], us; 0.0 when empty; never above the exact max."""
        if self.n == 0:
            return 0.0
        rank = math.ceil(self.n * p / 100.0)
        if rank < 1:
            rank = 1
        acc = 0
        for i, c in enumerate(self.counts):
            acc += c
            if acc >= rank:
                e = self._edges[i]
                return e if e < self.max_us else self.max_us
        return self.max_us

    def merge_counts(self, counts, max_us: float) -> None:
        """Add another histogram's counts (same bins) and maximum, e.g. from several runs."""
        if len(counts) != len(self.counts):
            raise ValueError(f"{len(counts)} bins, this histogram has {len(self.counts)}")
        for i, c in enumerate(counts):
            self.counts[i] += int(c)
            self.n += int(c)
        if max_us > self.max_us:
            self.max_us = max_us

    def clear(self) -> None:
        counts = self.counts
        for i in range(len(counts)):
            counts[i] = 0
        self.n = 0
        self.max_us = 0.0


class TaskStats:
    """One task's counters (AP::PerfInfo TaskInfo); fixed size.

    ``max_us`` and ``overruns`` count since start; ``win_max_us`` and ``win_overruns`` the current 1 Hz window
    (``Perf.report`` closes it); ``rep_max_us`` and ``rep_overruns`` are those of the latest window that had an
    overrun in any task, the figures the PERF STATUSTEXT names.
    """
    __slots__ = ("name", "rate_hz", "budget_us", "runs", "min_us", "max_us", "total_us", "overruns", "slips",
                 "win_max_us", "win_overruns", "rep_max_us", "rep_overruns")

    def __init__(self, name: str, rate_hz: float, budget_us: float):
        self.name = name
        self.rate_hz = rate_hz
        self.budget_us = budget_us
        self.runs = 0
        self.min_us = math.inf
        self.max_us = 0.0
        self.total_us = 0.0
        self.overruns = 0     # runs longer than budget_us
        self.slips = 0        # runs that started more than one of the task's periods late
        self.win_max_us = 0.0     # the current 1 Hz window
        self.win_overruns = 0
        self.rep_max_us = 0.0     # the latest reported window with an overrun
        self.rep_overruns = 0

    def add(self, us: float) -> bool:
        """Count one run of ``us`` microseconds; True if it overran its budget."""
        self.runs += 1
        self.total_us += us
        if us < self.min_us:
            self.min_us = us
        if us > self.max_us:
            self.max_us = us
        if us > self.win_max_us:
            self.win_max_us = us
        if us > self.budget_us:
            self.overruns += 1
            self.win_overruns += 1
            return True
        return False

    @property
    def avg_us(self) -> float:
        return self.total_us / self.runs if self.runs else 0.0

    def as_dict(self) -> dict:
        return {"name": self.name, "rate_hz": self.rate_hz, "budget_us": self.budget_us, "runs": self.runs,
                "min_us": self.min_us if self.runs else 0.0, "avg_us": self.avg_us, "max_us": self.max_us,
                "overruns": self.overruns, "slips": self.slips}


class Perf:
    """Loop and task statistics; the scheduler writes them, the 1 Hz report and ``--perf`` read them.

    Usage::

        perf = Perf(rate_hz=50.0)
        stats = perf.add_task("control", 0.0, 500.0)     # one TaskStats per scheduler task
        perf.gc_hook_install()                           # count garbage collections from now on
        ...                                              # the scheduler calls perf.wake(...), stats.add(...)
        new_overruns = perf.report(wall_s)               # once a second: window figures, then reset the window
        print(perf.table())
    """
    LONG_LOOP_FACTOR = 1.2   # a loop counts as "long" past 1.2x its period (ArduPilot PerfInfo)
    TICK_RING = 4096         # wake-ups kept in the tick ring (82 s at 50 Hz, 4 s at 1 kHz)

    def __init__(self, rate_hz: float):
        self.rate_hz = float(rate_hz)
        self.tasks: list[TaskStats] = []
        self.wake_hist = Histogram(bins_per_decade=WAKE_BINS_PER_DECADE)   # wake-up lateness since start, us
        self.wake_win = Histogram()           # the same, current 1 Hz window
        self.latency_hist = Histogram()       # lockstep: ODOMETRY received -> HIL_ACTUATOR_CONTROLS sent, us
        self.ticks = 0                        # control ticks since start
        self.first_tick_t = self.last_tick_t = 0.0         # vehicle time of the first and latest tick, s
        self.first_tick_wall = self.last_tick_wall = 0.0   # their wall (monotonic) times, s
        self.slips = 0                        # late-by-more-than-a-period events (the schedule resynced)
        self.missed = 0                       # deadlines skipped by those resyncs
        self.long_loops = 0                   # ticks whose work took more than 1.2 periods
        self.overruns = 0                     # task runs over budget, all tasks
        self.gc_count = 0                     # garbage collections seen through gc.callbacks
        self.gc_time_s = 0.0
        # window figures published at 1 Hz
        self.loop_hz = 0.0                    # ticks per wall second over the last window
        self.load = 0.0                       # busy fraction of the loop over the last window, 0..1 (task clock)
        self.wake_p50_us = 0.0
        self.wake_p99_us = 0.0
        self.wake_max_us = 0.0
        self.spin_lead_us = 0.0               # the wall-clock loop's spin lead, us (set by its owner; 0 in lockstep)
        self._win_t0 = math.nan
        self._win_ticks = 0
        self._win_busy_s = 0.0
        self._gc_t0 = 0.0
        self._gc_hooked = False
        # a ring of the last TICK_RING wake-ups (grid index, wall time) for checking the grid from outside
        self.tick_ring_k = array("q", bytes(8 * self.TICK_RING))
        self.tick_ring_t = array("d", bytes(8 * self.TICK_RING))
        self._ring_n = 0

    # --- written by the scheduler -------------------------------------------------------------------------
    def add_task(self, name: str, rate_hz: float, budget_us: float) -> TaskStats:
        ts = TaskStats(name, rate_hz, budget_us)
        self.tasks.append(ts)
        return ts

    def wake(self, late_s: float) -> None:
        """One wake-up, ``late_s`` seconds after its deadline (negative = early, counted as 0)."""
        us = late_s * 1e6 if late_s > 0.0 else 0.0
        self.wake_hist.add(us)
        self.wake_win.add(us)

    def record_wake(self, k: int, wall_s: float) -> None:
        """Wall time of the wake-up for deadline ``k`` into the ring (overwrites the oldest)."""
        i = self._ring_n % self.TICK_RING
        self.tick_ring_k[i] = k
        self.tick_ring_t[i] = wall_s
        self._ring_n += 1

    def tick_log(self) -> list[tuple[int, float]]:
        """The wake-ups in the ring, oldest first, as (deadline index, wall time s)."""
        n = min(self._ring_n, self.TICK_RING)
        start = self._ring_n - n
        return [(self.tick_ring_k[(start + j) % self.TICK_RING], self.tick_ring_t[(start + j) % self.TICK_RING])
                for j in range(n)]

    def tick(self, busy_s: float, period_s: float, t_s: float = 0.0, wall_s: float = 0.0) -> None:
        """One control tick at vehicle time ``t_s`` (wall ``wall_s``) whose tasks took ``busy_s`` in all."""
        if self.ticks == 0:
            self.first_tick_t = t_s
            self.first_tick_wall = wall_s
        self.last_tick_t = t_s
        self.last_tick_wall = wall_s
        self.ticks += 1
        self._win_ticks += 1
        self._win_busy_s += busy_s
        if busy_s > self.LONG_LOOP_FACTOR * period_s:
            self.long_loops += 1

    # --- garbage collection counter -----------------------------------------------------------------------
    def _on_gc(self, phase: str, info: dict) -> None:
        if phase == "start":
            self.gc_count += 1
            self._gc_t0 = time.perf_counter()
        else:
            self.gc_time_s += time.perf_counter() - self._gc_t0

    def gc_hook_install(self) -> None:
        """Count every collection (automatic or explicit) from now on."""
        if not self._gc_hooked:
            gc.callbacks.append(self._on_gc)
            self._gc_hooked = True

    def gc_hook_remove(self) -> None:
        if self._gc_hooked:
            gc.callbacks.remove(self._on_gc)
            self._gc_hooked = False

    # --- 1 Hz report --------------------------------------------------------------------------------------
    def report(self, wall_s: float) -> int:
        """Close the current window at wall time ``wall_s``; returns the number of overruns in it.

        A window with an overrun becomes the one ``overrun_text`` names (each task's worst run and overruns in
        that window); then every task's window figures start again from zero, as ArduPilot's PERF does each report.
        """
        self.overruns = sum(t.overruns for t in self.tasks)
        in_window = 0
        for t in self.tasks:
            in_window += t.win_overruns
        if in_window:
            for t in self.tasks:
                t.rep_max_us = t.win_max_us
                t.rep_overruns = t.win_overruns
        for t in self.tasks:
            t.win_max_us = 0.0
            t.win_overruns = 0
        if self._win_t0 == self._win_t0:      # not NaN: a window is open
            span = wall_s - self._win_t0
            if span > 0.0:
                self.loop_hz = self._win_ticks / span
                self.load = self._win_busy_s / span
        self.wake_p50_us = self.wake_win.percentile(50.0)
        self.wake_p99_us = self.wake_win.percentile(99.0)
        self.wake_max_us = self.wake_win.max_us
        self.wake_win.clear()
        self._win_t0 = wall_s
        self._win_ticks = 0
        self._win_busy_s = 0.0
        return in_window

    def overrun_text(self) -> str:
        """A STATUSTEXT line (ArduPilot "PERF" style, <= 50 characters) naming the tasks that overran their budget
        in the latest window that had an overrun, worst first, with their worst run in that window; "" if none."""
        worst = [t for t in self.tasks if t.rep_overruns]
        if not worst:
            return ""
        worst.sort(key=lambda t: t.rep_max_us - t.budget_us, reverse=True)
        parts = [f"{t.name} {t.rep_max_us:.0f}/{t.budget_us:.0f}us" for t in worst[:2]]
        return ("PERF overrun: " + ", ".join(parts))[:50]

    # --- summaries ----------------------------------------------------------------------------------------
    def as_dict(self) -> dict:
        """Every figure since start (JSON-friendly)."""
        self.overruns = sum(t.overruns for t in self.tasks)
        h = self.wake_hist
        return {"rate_hz": self.rate_hz, "ticks": self.ticks, "slips": self.slips, "missed": self.missed,
                "long_loops": self.long_loops, "overruns": self.overruns, "gc_collections": self.gc_count,
                "gc_time_s": self.gc_time_s,
                "wake_p50_us": h.percentile(50.0), "wake_p99_us": h.percentile(99.0),
                "wake_p999_us": h.percentile(99.9), "wake_max_us": h.max_us, "wake_n": h.n,
                "wake_hist_counts": list(h.counts),
                "latency_p50_us": self.latency_hist.percentile(50.0),
                "latency_p99_us": self.latency_hist.percentile(99.0),
                "latency_max_us": self.latency_hist.max_us, "latency_n": self.latency_hist.n,
                "task_clock": "thread_cpu",
                "first_tick_t_s": self.first_tick_t, "last_tick_t_s": self.last_tick_t,
                "first_tick_wall_s": self.first_tick_wall, "last_tick_wall_s": self.last_tick_wall,
                "realtime_factor": self.realtime_factor(),
                "tasks": [t.as_dict() for t in self.tasks]}

    def realtime_factor(self) -> float:
        """Vehicle time over wall time between the first and the latest tick (lockstep speed); 0 if unknown."""
        span = self.last_tick_wall - self.first_tick_wall
        return (self.last_tick_t - self.first_tick_t) / span if span > 0.0 else 0.0

    def table(self) -> str:
        """The timing table printed on exit (``--perf``)."""
        d = self.as_dict()
        lines = [f"timing: {d['ticks']} ticks at {self.rate_hz:g} Hz, {d['slips']} slips, {d['missed']} missed, "
                 f"{d['long_loops']} long loops, {d['overruns']} overruns, {d['gc_collections']} gc",
                 f"wake-up lateness: p50 {d['wake_p50_us']:.1f} us, p99 {d['wake_p99_us']:.1f} us, "
                 f"p99.9 {d['wake_p999_us']:.1f} us, max {d['wake_max_us']:.1f} us ({d['wake_n']} wake-ups)",
                 f"state-to-command latency: p50 {d['latency_p50_us']:.1f} us, p99 {d['latency_p99_us']:.1f} us, "
                 f"max {d['latency_max_us']:.1f} us ({d['latency_n']} states)",
                 f"{'task':<12}{'rate_hz':>8}{'runs':>10}{'min_us':>10}{'avg_us':>10}{'max_us':>10}"
                 f"{'budget':>8}{'overrun':>9}{'slips':>7}"]
        for t in d["tasks"]:
            rate = "tick" if t["rate_hz"] == 0 else f"{t['rate_hz']:g}"
            lines.append(f"{t['name']:<12}{rate:>8}{t['runs']:>10}{t['min_us']:>10.1f}{t['avg_us']:>10.1f}"
                         f"{t['max_us']:>10.1f}{t['budget_us']:>8.0f}{t['overruns']:>9}{t['slips']:>7}")
        return "\n".join(lines)
