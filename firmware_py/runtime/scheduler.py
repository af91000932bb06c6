"""Fixed-rate task table (ArduPilot AP_Scheduler, openpilot Ratekeeper).

- ``Task``       one row: name, rate (0 = every tick), time budget, ``fn(dt_s)``, and whether it is paced by wall time
- ``Scheduler``  absolute deadlines on an injected clock (deadline_k = t0 + k T, no drift); a wake-up later than
                 one period is a slip: counted, and the schedule skips the missed deadlines instead of bursting;
                 dt handed to every task; per-task timing into ``perf.TaskStats``

Two ways to drive it:

- wall-clock mode: ``run(should_stop)`` (or ``run_once()`` per tick) sleeps to each deadline and then ticks;
- lockstep mode: the plant link calls ``tick(t_s, dt_s, wall_s)`` for each new plant time stamp and the main loop
  calls ``idle(wall_s)`` while waiting, so wall-paced tasks (heartbeats, the 1 Hz report, failsafe checks) and,
  when vehicle time stalls, the vehicle-paced tasks keep running on wall time.

Slow tasks paced in vehicle time run when ``t_s`` reaches their next due time (on their own grid); if vehicle time
moves slower than wall time (the plant paused or slower than real time), they also run once their period has
passed 1.5 times over on the wall clock, so the ground-station link never starves.
"""
from __future__ import annotations

import sys
import time
import traceback
from dataclasses import dataclass
from typing import Callable

from firmware_py.runtime.perf import Perf, TaskStats

__all__ = ["Task", "Scheduler"]

WALL_FALLBACK = 1.5     # a vehicle-paced task also runs when this many of its periods passed on the wall clock


@dataclass(frozen=True, slots=True)
class Task:
    """One row of the task table (cf. SCHED_TASK(fn, rate_hz, max_time_micros, prio))."""
    name: str
    rate_hz: float                  # 0 -> every tick (the control step); else runs per this rate
    budget_us: float                # a run longer than this counts as an overrun
    fn: Callable[[float], None]     # called with dt_s, the time since its previous run (clamped, see Scheduler)
    wall: bool = False              # paced by wall time even in lockstep (heartbeats, reports, timeouts)


class Scheduler:
    """Runs a task table at a fixed rate on an injected clock.

    Parameters
    ----------
    tasks : sequence of Task
        In run order: every-tick tasks first (sensors in, control, outputs out), then the slower work.
    rate_hz : float
        Loop rate, Hz (the period T of the deadlines; in lockstep the nominal tick period).
    clock : object with ``now() -> float`` and ``sleep_until(t_s)``
        The wall clock (``clock.MonotonicClock``; ``clock.FakeClock`` in tests).
    perf : Perf
        Where the counters go; one ``TaskStats`` per task is added to it.
    timer : callable, optional
        Seconds for measuring task run times (default ``time.perf_counter``; tests pass the fake clock's ``now``).

    Usage::

        sched = Scheduler([Task("control", 0, 500, control), Task("gcs", 50, 2000, link_update)], 50.0,
                          MonotonicClock(), Perf(50.0))
        sched.start()
        sched.run(lambda: stopping)          # wall-clock mode

    dt passed to the tasks: every-tick tasks get the scheduled step (deadline minus previous deadline, so T, or a
    multiple of T after a slip), clamped to [0.5, 2] T (PX4's dt guard); in lockstep they get the plant's step
    as given to ``tick``. Slow tasks get the time since their previous run clamped to [0.5, 2] of their period.
    """

    def __init__(self, tasks, rate_hz: float, clock, perf: Perf, timer: Callable[[], float] | None = None):
        if not rate_hz > 0.0:
            raise ValueError(f"loop rate must be > 0 Hz, got {rate_hz!r}")
        self.clock = clock
        self.perf = perf
        self._timer = time.perf_counter if timer is None else timer
        self.tasks = tuple(tasks)
        names = [t.name for t in self.tasks]
        if len(set(names)) != len(names):
            raise ValueError(f"task names must be unique: {names}")
        for t in self.tasks:
            if t.rate_hz < 0.0 or (t.rate_hz == 0.0 and t.wall):
                raise ValueError(f"task {t.name}: rate must be > 0 Hz for a wall-paced task and >= 0 otherwise")
        self.stats: tuple[TaskStats, ...] = tuple(perf.add_task(t.name, t.rate_hz, t.budget_us) for t in self.tasks)
        self._fast = tuple(i for i, t in enumerate(self.tasks) if t.rate_hz == 0.0)
        self._slow = tuple(i for i, t in enumerate(self.tasks) if t.rate_hz > 0.0)
        n = len(self.tasks)
        self._fn = [t.fn for t in self.tasks]
        self._task_period = [1.0 / t.rate_hz if t.rate_hz > 0.0 else 0.0 for t in self.tasks]
        self._is_wall = [t.wall for t in self.tasks]
        self._next_t = [0.0] * n        # next due time in the task's own time base (vehicle or wall), s
        self._last_t = [0.0] * n        # time of its previous run, same base
        self._last_wall = [0.0] * n     # wall time of its previous run
        self._errors = [0] * n
        self.period_s = 1.0 / rate_hz
        self.rate_hz = float(rate_hz)
        self.t0 = 0.0                   # wall time of deadline 0
        self.k = 0                      # index of the current deadline
        self.tick_t = 0.0               # deadline of the current tick, wall s
        self.tick_dt = self.period_s    # dt handed to every-tick tasks in the current tick
        self.started = False
        self._skip_next = False

    # --- set-up -------------------------------------------------------------------------------------------
    def start(self, t_s: float | None = None, wall_s: float | None = None) -> None:
        """Deadline 0 is now (or ``wall_s``): the first tick runs at once; slow tasks fall due at once too.

        ``t_s`` is the vehicle time of that first tick (default 0).
        """
        wall = self.clock.now() if wall_s is None else wall_s
        t = 0.0 if t_s is None else t_s
        self.t0 = wall
        self.k = -1                     # the first wait_next() returns at once, for deadline 0 = t0
        self.tick_t = wall - self.period_s
        self.tick_dt = self.period_s
        self._skip_next = False
        for i in self._slow:
            base = wall if self._is_wall[i] else t
            self._next_t[i] = base
            self._last_t[i] = base - self._task_period[i]
            self._last_wall[i] = wall - self._task_period[i]
        self.started = True

    def set_rate(self, rate_hz: float) -> None:
        """Change the loop rate (slow path, e.g. a LOOP_RATE param change); the deadline grid restarts here."""
        if not rate_hz > 0.0:
            raise ValueError(f"loop rate must be > 0 Hz, got {rate_hz!r}")
        self.t0 = self.tick_t
        self.k = 0
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / rate_hz
        self.perf.rate_hz = self.rate_hz

    def set_task_rate(self, name: str, rate_hz: float) -> None:
        """Change a slow task's rate (slow path, e.g. a LINK_RATE param change); it falls due on its new grid."""
        for i, t in enumerate(self.tasks):
            if t.name == name:
                if t.rate_hz == 0.0 or not rate_hz > 0.0:
                    raise ValueError(f"task {name}: only a slow task's rate can change, to > 0 Hz")
                self._task_period[i] = 1.0 / rate_hz
                self.stats[i].rate_hz = float(rate_hz)
                return
        raise KeyError(name)

    def rebase(self, t_s: float) -> None:
        """Vehicle time jumped (the plant restarted): vehicle-paced tasks fall due from ``t_s`` on."""
        for i in self._slow:
            if not self._is_wall[i]:
                self._next_t[i] = t_s
                self._last_t[i] = t_s - self._task_period[i]

    # --- wall-clock mode ----------------------------------------------------------------------------------
    def wait_next(self) -> None:
        """Sleep to the next deadline; count lateness, and a slip (with resync) when later than one period.

        Sets ``tick_t`` (the deadline this tick belongs to) and ``tick_dt``.
        """
        period = self.period_s
        k = self.k + 1
        perf = self.perf
        if self._skip_next:
            # the tick that resynced ran less than half a period before this deadline: skip it too, so that
            # two ticks never come closer than half a period after a stall
            self._skip_next = False
            k += 1
            perf.missed += 1
        deadline = self.t0 + k * period
        clock = self.clock
        clock.sleep_until(deadline)
        woke = clock.now()
        late = woke - deadline
        perf.wake(late)
        if late > period:
            # a host pause or a long task: skip the deadlines that passed (no burst to "catch up"), keep the grid
            skip = int(late / period)
            k += skip
            deadline = self.t0 + k * period
            perf.slips += 1
            perf.missed += skip
            self._skip_next = deadline + period - woke < 0.5 * period
        perf.record_wake(k, woke)
        dt = deadline - self.tick_t
        lo = 0.5 * period
        hi = 2.0 * period
        self.tick_dt = lo if dt < lo else hi if dt > hi else dt
        self.tick_t = deadline
        self.k = k

    def run_once(self) -> None:
        """Wall-clock mode: wait for the next deadline, then run the tick (vehicle time = time since start)."""
        self.wait_next()
        t = self.tick_t
        self.tick(t - self.t0, self.tick_dt, t)

    def run(self, should_stop: Callable[[], bool]) -> None:
        """Wall-clock mode: tick until ``should_stop()`` is true (checked once per tick)."""
        if not self.started:
            self.start()
        while not should_stop():
            self.run_once()

    # --- both modes ---------------------------------------------------------------------------------------
    def tick(self, t_s: float, dt_s: float, wall_s: float) -> None:
        """One control tick at vehicle time ``t_s``: every-tick tasks with ``dt_s``, then the slow tasks due."""
        perf_counter = self._timer
        t_begin = perf_counter()
        stats = self.stats
        fns = self._fn
        for i in self._fast:
            a = perf_counter()
            try:
                fns[i](dt_s)
            except Exception:
                self._error(i)
            stats[i].add((perf_counter() - a) * 1e6)
        self._run_slow(t_s, wall_s, True)
        self.perf.tick(perf_counter() - t_begin, self.period_s, t_s, wall_s)

    def idle(self, wall_s: float) -> None:
        """Lockstep, no new plant state: run the slow tasks that are due on the wall clock."""
        self._run_slow(0.0, wall_s, False)

    def _run_slow(self, t_s: float, wall_s: float, ticking: bool) -> None:
        perf_counter = self._timer
        stats = self.stats
        next_t = self._next_t
        last_t = self._last_t
        last_wall = self._last_wall
        period_of = self._task_period
        is_wall = self._is_wall
        half_tick = 0.5 * self.period_s
        for i in self._slow:
            period = period_of[i]
            if is_wall[i]:
                now = wall_s
                due = now >= next_t[i] - 1e-9
            else:
                now = t_s
                due = ticking and now >= next_t[i] - half_tick
            if due:
                dt = now - last_t[i]
                if now - next_t[i] > period:
                    stats[i].slips += 1          # more than a period late: resync on this run
                    next_t[i] = now + period
                else:
                    next_t[i] += period
                last_t[i] = now
            elif not is_wall[i] and wall_s - last_wall[i] >= WALL_FALLBACK * period:
                dt = wall_s - last_wall[i]       # vehicle time stalled: keep the task alive on wall time
            else:
                continue
            last_wall[i] = wall_s
            lo = 0.5 * period
            hi = 2.0 * period
            dt = lo if dt < lo else hi if dt > hi else dt
            a = perf_counter()
            try:
                self._fn[i](dt)
            except Exception:
                self._error(i)
            stats[i].add((perf_counter() - a) * 1e6)

    def _error(self, i: int) -> None:
        """A task raised: count it, show the first traceback of each task, keep the loop running."""
        self._errors[i] += 1
        if self._errors[i] == 1:
            print(f"firmware: task {self.tasks[i].name} raised (further errors counted, not shown):",
                  file=sys.stderr)
            traceback.print_exc(file=sys.stderr)

    def errors(self, name: str) -> int:
        """Exceptions raised by task ``name`` so far."""
        for i, t in enumerate(self.tasks):
            if t.name == name:
                return self._errors[i]
        raise KeyError(name)
