"""Scheduler on a fake clock: absolute deadlines, slips and resync, dt, slow tasks, lockstep pacing."""
from __future__ import annotations

import math

import pytest

from firmware_py.runtime.clock import FakeClock
from firmware_py.runtime.perf import Perf
from firmware_py.runtime.scheduler import Scheduler, Task

T = 0.02  # 50 Hz


class Recorder:
    """A task that records (now, dt) and optionally spends fake time working."""

    def __init__(self, clock: FakeClock, work_s: float = 0.0):
        self.clock = clock
        self.work_s = work_s
        self.calls: list[tuple[float, float]] = []

    def __call__(self, dt_s: float) -> None:
        self.calls.append((self.clock.now(), dt_s))
        self.clock.advance(self.work_s)


def make(tasks_spec, rate_hz=50.0, lateness_s=0.0):
    clock = FakeClock(t0_s=500.0, lateness_s=lateness_s)
    perf = Perf(rate_hz)
    recs = {}
    tasks = []
    for name, rate, budget, work, wall in tasks_spec:
        recs[name] = Recorder(clock, work)
        tasks.append(Task(name, rate, budget, recs[name], wall=wall))
    sched = Scheduler(tasks, rate_hz, clock, perf, timer=clock.now)
    sched.start()
    return clock, perf, sched, recs


def test_deadlines_are_absolute_no_drift_with_late_wakeups_and_work():
    # every wake-up 300 us late and 4 ms of work per tick: a "sleep(period - elapsed)" loop would drift
    clock, perf, sched, recs = make([("control", 0, 5000, 0.004, False)], lateness_s=300e-6)
    t0 = sched.t0
    for _ in range(1001):
        sched.run_once()
    assert sched.k == 1000
    assert sched.tick_t == pytest.approx(t0 + 1000 * T, abs=1e-9)
    starts = [c[0] for c in recs["control"].calls]
    for k, s in enumerate(starts):
        assert s - (t0 + k * T) == pytest.approx(300e-6, abs=1e-9)
    assert perf.slips == 0 and perf.missed == 0
    assert perf.ticks == 1001
    assert perf.wake_hist.n == 1001
    assert 300 <= perf.wake_hist.percentile(99) <= 300 * 1.012   # 200 bins per decade: at most 1.2 % high


def test_stall_is_one_slip_and_resync_without_burst():
    clock, perf, sched, recs = make([("control", 0, 5000, 0.0, False)])
    t0 = sched.t0
    for _ in range(11):             # deadlines 0..10
        sched.run_once()
    clock.stall(3.3 * T)            # the next wake-up comes 3.3 periods late
    sched.run_once()
    assert perf.slips == 1
    assert perf.missed == 3         # deadlines 11, 12, 13 passed while stalled
    assert sched.k == 14            # the tick belongs to deadline 14 (the latest one passed)
    assert sched.tick_t == pytest.approx(t0 + 14 * T)
    # no burst: the following ticks come one period apart, on the original grid
    before = len(recs["control"].calls)
    for _ in range(20):
        sched.run_once()
    starts = [c[0] for c in recs["control"].calls[before:]]
    gaps = [b - a for a, b in zip(starts, starts[1:])]
    assert all(g == pytest.approx(T, abs=1e-9) for g in gaps)
    assert starts[0] == pytest.approx(t0 + 15 * T, abs=1e-9)
    assert perf.slips == 1
    # the stall shows in the lateness histogram
    assert perf.wake_hist.max_us == pytest.approx(3.3 * T * 1e6, rel=1e-6)


def test_resync_keeps_half_a_period_to_the_next_tick():
    clock, perf, sched, recs = make([("control", 0, 5000, 0.0, False)])
    t0 = sched.t0
    for _ in range(11):
        sched.run_once()
    clock.stall(3.9 * T)            # wakes at 14.9 T: deadline 15 would follow only 0.1 T later
    sched.run_once()
    assert sched.k == 14 and perf.slips == 1 and perf.missed == 3
    sched.run_once()
    assert sched.k == 16 and perf.missed == 4          # deadline 15 skipped as well
    starts = [c[0] for c in recs["control"].calls]
    assert starts[-1] - starts[-2] == pytest.approx(1.1 * T)
    assert starts[-1] == pytest.approx(t0 + 16 * T)
    sched.run_once()
    assert sched.k == 17 and perf.slips == 1


def test_late_by_less_than_a_period_is_not_a_slip():
    clock, perf, sched, recs = make([("control", 0, 5000, 0.0, False)])
    sched.run_once()
    sched.run_once()
    clock.stall(0.9 * T)
    sched.run_once()
    sched.run_once()
    assert perf.slips == 0 and perf.missed == 0
    assert sched.k == 3


def test_dt_is_the_scheduled_step_clamped_after_a_slip():
    clock, perf, sched, recs = make([("control", 0, 5000, 0.0, False)], lateness_s=150e-6)
    for _ in range(3):
        sched.run_once()
    clock.stall(5.2 * T)
    sched.run_once()                # deadline index jumps by 6: dt = 6 T, clamped to 2 T
    sched.run_once()
    dts = [c[1] for c in recs["control"].calls]
    assert dts[:3] == pytest.approx([T, T, T])
    assert dts[3] == pytest.approx(2 * T)
    assert dts[4] == pytest.approx(T)


def test_slow_tasks_run_at_their_rate_with_their_dt():
    clock, perf, sched, recs = make([("control", 0, 5000, 0.0, False),
                                     ("nav", 10, 5000, 0.0, False),
                                     ("report", 1, 5000, 0.0, True)])
    for _ in range(250):            # 5 s at 50 Hz
        sched.run_once()
    assert len(recs["control"].calls) == 250
    assert len(recs["nav"].calls) == 50
    assert len(recs["report"].calls) == 5
    nav_t = [c[0] for c in recs["nav"].calls]
    assert all(b - a == pytest.approx(0.1, abs=1e-9) for a, b in zip(nav_t, nav_t[1:]))
    assert all(dt == pytest.approx(0.1) for _, dt in recs["nav"].calls)
    assert all(dt == pytest.approx(1.0) for _, dt in recs["report"].calls)
    ts = {s.name: s for s in perf.tasks}
    assert ts["nav"].runs == 50 and ts["nav"].slips == 0


def test_overruns_counted_against_the_budget():
    clock, perf, sched, recs = make([("control", 0, 1000, 0.0, False)])
    sched.run_once()
    recs["control"].work_s = 0.0015      # 1500 us > 1000 us budget
    sched.run_once()
    sched.run_once()
    recs["control"].work_s = 0.0005
    sched.run_once()
    ts = perf.tasks[0]
    assert ts.runs == 4
    assert ts.overruns == 2
    assert ts.max_us == pytest.approx(1500)
    assert ts.min_us == pytest.approx(0.0)
    assert ts.avg_us == pytest.approx((0 + 1500 + 1500 + 500) / 4)
    assert perf.report(clock.now()) == 2
    assert perf.report(clock.now() + 1.0) == 0      # reported once
    assert "control" in perf.overrun_text()


def test_long_loops_counted():
    clock, perf, sched, recs = make([("control", 0, 50000, 0.0, False)])
    recs["control"].work_s = 1.3 * T
    sched.run_once()
    recs["control"].work_s = 1.1 * T
    sched.run_once()
    assert perf.long_loops == 1


def test_task_exception_is_counted_and_the_loop_goes_on(capsys):
    clock = FakeClock()
    perf = Perf(50.0)
    calls = []

    def bad(dt):
        raise RuntimeError("boom")

    sched = Scheduler([Task("bad", 0, 100, bad), Task("good", 0, 100, calls.append)], 50.0, clock, perf,
                      timer=clock.now)
    sched.start()
    for _ in range(5):
        sched.run_once()
    assert sched.errors("bad") == 5
    assert len(calls) == 5
    err = capsys.readouterr().err
    assert err.count("RuntimeError: boom") == 1


def test_lockstep_vehicle_paced_and_wall_paced_tasks():
    clock = FakeClock(t0_s=100.0)
    perf = Perf(50.0)
    recs = {n: Recorder(clock) for n in ("control", "link", "hb")}
    sched = Scheduler([Task("control", 0, 1000, recs["control"]), Task("link", 50, 1000, recs["link"]),
                       Task("hb", 1, 1000, recs["hb"], wall=True)], 50.0, clock, perf, timer=clock.now)
    sched.start(t_s=0.0)
    # 100x faster than real time: 500 ticks (10 s of vehicle time) in 0.1 s of wall time
    for k in range(1, 501):
        clock.advance(0.0002)
        sched.tick(k * T, T, clock.now())
    assert len(recs["control"].calls) == 500
    assert len(recs["link"].calls) == 500         # paced in vehicle time: 50 Hz of vehicle time
    assert len(recs["hb"].calls) == 1             # paced in wall time: once in 0.1 s (at start)
    assert all(dt == pytest.approx(T) for _, dt in recs["control"].calls)
    # the plant goes silent for 2 s of wall time: the link keeps running on wall time, the heartbeat too
    n_link = len(recs["link"].calls)
    for _ in range(200):
        clock.advance(0.01)
        sched.idle(clock.now())
    n_idle = len(recs["link"].calls) - n_link
    assert 2.0 / (1.5 * T) * 0.9 <= n_idle <= 2.0 / (1.5 * T) + 1      # every 1.5 periods of wall time
    assert len(recs["hb"].calls) == 3                                    # wall 100.1 s -> 102.1 s: at 101, 102
    assert len(recs["control"].calls) == 500                             # no control without a new state


def test_lockstep_backwards_time_rebase():
    clock = FakeClock(t0_s=100.0)
    perf = Perf(50.0)
    rec = Recorder(clock)
    sched = Scheduler([Task("nav", 10, 1000, rec)], 50.0, clock, perf, timer=clock.now)
    sched.start(t_s=0.0)
    for k in range(1, 101):
        sched.tick(50.0 + k * T, T, clock.now())   # plant time starts at 50 s: one resync, then 10 Hz
    assert len(rec.calls) == 20                     # at 50.02, 50.12, ..., 51.92
    assert perf.tasks[0].slips == 1
    sched.rebase(0.0)                               # the plant restarted at t = 0
    for k in range(50):
        sched.tick(k * T, T, clock.now())
    assert len(rec.calls) == 20 + 10                # at 0.0, 0.1, ..., 0.9
    assert perf.tasks[0].slips == 1


def test_set_rate_restarts_the_grid_at_the_current_tick():
    clock, perf, sched, recs = make([("control", 0, 5000, 0.0, False)])
    for _ in range(6):
        sched.run_once()
    t5 = sched.tick_t
    sched.set_rate(200.0)
    for _ in range(10):
        sched.run_once()
    assert sched.tick_t == pytest.approx(t5 + 10 * 0.005)
    assert recs["control"].calls[-1][1] == pytest.approx(0.005)
    assert perf.rate_hz == 200.0


def test_set_task_rate():
    clock, perf, sched, recs = make([("control", 0, 5000, 0.0, False), ("link", 10, 5000, 0.0, False)])
    for _ in range(50):                 # 1 s: 10 runs at 10 Hz
        sched.run_once()
    sched.set_task_rate("link", 25.0)
    for _ in range(50):                 # the next second at 25 Hz
        sched.run_once()
    assert len(recs["link"].calls) == 10 + 25
    assert perf.tasks[1].rate_hz == 25.0
    with pytest.raises(ValueError):
        sched.set_task_rate("control", 10.0)
    with pytest.raises(KeyError):
        sched.set_task_rate("nope", 10.0)


def test_bad_tables_rejected():
    clock = FakeClock()
    with pytest.raises(ValueError, match="unique"):
        Scheduler([Task("a", 0, 1, print), Task("a", 1, 1, print)], 50.0, clock, Perf(50.0))
    with pytest.raises(ValueError, match="wall-paced"):
        Scheduler([Task("a", 0, 1, print, wall=True)], 50.0, clock, Perf(50.0))
    with pytest.raises(ValueError, match="rate"):
        Scheduler([], 0.0, clock, Perf(50.0))
    with pytest.raises(ValueError, match="rate"):
        Scheduler([], math.nan, clock, Perf(50.0))
