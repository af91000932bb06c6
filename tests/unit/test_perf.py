"""Timing statistics: histogram bins and percentiles, task stats, the 1 Hz window, gc counting, no growth."""
from __future__ import annotations

import gc
import math
import tracemalloc

import pytest

from firmware_py.runtime.perf import Histogram, Perf, TaskStats


def test_histogram_bins_and_percentiles_bracket_the_truth():
    h = Histogram(lo_us=1.0, hi_us=1e6, bins_per_decade=20)
    assert len(h.counts) == 122
    assert h.percentile(99) == 0.0                  # empty
    values = [float(v) for v in range(1, 1001)]     # 1..1000 us
    for v in values:
        h.add(v)
    assert h.n == 1000 and h.max_us == 1000.0
    for p, exact in ((50, 500.0), (99, 990.0), (99.9, 999.0)):
        got = h.percentile(p)
        assert exact <= got <= exact * 10 ** (1 / 20) + 1e-9, (p, got)   # never low, at most one bin high
    assert h.percentile(100) == 1000.0              # capped by the exact max


def test_histogram_underflow_overflow_and_edges():
    h = Histogram()
    h.add(0.0)
    h.add(0.5)
    assert h.counts[0] == 2
    assert h.percentile(100) == 0.5
    h.add(5e6)                                      # 5 s: overflow bin, max kept exactly
    assert h.counts[-1] == 1
    assert h.percentile(100) == 5e6
    h.add(1.0)                                      # exactly the lower edge: first regular bin
    assert h.counts[1] == 1
    h.add(999_999.9)
    assert h.counts[120] == 1
    h.clear()
    assert h.n == 0 and sum(h.counts) == 0 and h.max_us == 0.0
    with pytest.raises(ValueError):
        Histogram(lo_us=10.0, hi_us=1.0)


def test_histogram_add_allocates_nothing_and_never_grows():
    h = Histogram()
    for v in (3.0, 30.0, 3e5):
        h.add(v)
    n_bins = len(h.counts)
    tracemalloc.start()
    try:
        for _ in range(3):           # warm-up: every bin the measured run touches is already above 256
            x = 1.0
            for i in range(10_000):
                h.add(x)
                x = x * 1.0007
        x = 1.0
        base, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for i in range(10_000):
            h.add(x)
            x = x * 1.0007
        cur, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(h.counts) == n_bins
    assert cur - base <= 64          # counts are int objects replaced in place: no growth
    assert peak - base <= 256


def test_histogram_merge_equals_one_histogram_of_everything():
    a, b, both = Histogram(), Histogram(), Histogram()
    for i in range(1, 500):
        a.add(float(i))
        both.add(float(i))
    for i in range(500, 2000, 3):
        b.add(float(i))
        both.add(float(i))
    a.merge_counts(b.counts, b.max_us)
    assert a.counts == both.counts and a.n == both.n and a.max_us == both.max_us
    for p in (50, 99, 99.9):
        assert a.percentile(p) == both.percentile(p)
    with pytest.raises(ValueError):
        a.merge_counts([1, 2, 3], 1.0)


def test_task_stats():
    t = TaskStats("nav", 10.0, 100.0)
    assert t.avg_us == 0.0
    assert t.add(50.0) is False
    assert t.add(150.0) is True
    assert (t.runs, t.min_us, t.max_us, t.avg_us, t.overruns) == (2, 50.0, 150.0, 100.0, 1)
    d = t.as_dict()
    assert d["name"] == "nav" and d["overruns"] == 1


def test_perf_window_report():
    p = Perf(50.0)
    ts = p.add_task("control", 0.0, 500.0)
    p.report(100.0)                         # opens the first window
    for _ in range(50):
        p.wake(20e-6)
        p.tick(0.002, 0.02)
        ts.add(100.0)
    p.wake(-5e-6)                           # early: counted as 0
    new = p.report(101.0)
    assert new == 0
    assert p.loop_hz == pytest.approx(50.0)
    assert p.load == pytest.approx(0.1)
    assert 20.0 <= p.wake_p99_us <= 20.0 * 1.13
    assert p.wake_max_us == pytest.approx(20.0)
    ts.add(900.0)
    assert p.report(102.0) == 1
    assert p.overruns == 1
    assert p.loop_hz == 0.0 and p.wake_p99_us == 0.0     # an empty window
    d = p.as_dict()
    assert d["ticks"] == 50 and d["wake_n"] == 51
    text = p.table()
    assert "control" in text and "p99" in text


def test_gc_counter_counts_collections():
    p = Perf(50.0)
    p.gc_hook_install()
    try:
        n0 = p.gc_count
        gc.collect()
        gc.collect()
        assert p.gc_count == n0 + 2
        assert p.gc_time_s > 0.0
    finally:
        p.gc_hook_remove()
    gc.collect()
    assert p.gc_count == n0 + 2


def test_overrun_text_fits_a_statustext():
    p = Perf(50.0)
    for name in ("control_step_long_name", "gcs_link", "perf"):
        p.add_task(name, 0.0, 10.0).add(10_000.0)
    assert p.report(1.0) == 3
    text = p.overrun_text()
    assert text.startswith("PERF overrun:") and len(text) <= 50
    assert not math.isnan(p.as_dict()["wake_p50_us"])


def test_overrun_text_names_the_worst_of_its_own_window_not_since_start():
    p = Perf(50.0)
    control = p.add_task("control", 0.0, 2000.0)
    link = p.add_task("gcs_link", 50.0, 2000.0)
    p.report(0.0)
    control.add(20277.0)                    # one bad tick, early on
    link.add(16956.0)
    assert p.report(1.0) == 2
    assert p.overrun_text() == "PERF overrun: control 20277/2000us, gcs_link 16956"[:50]
    for _ in range(50):                     # a quiet window: nothing to report
        control.add(100.0)
        link.add(80.0)
    assert p.report(2.0) == 0
    control.add(2412.0)                     # a small overrun later: named with its own figure
    link.add(90.0)
    assert p.report(3.0) == 1
    assert p.overrun_text() == "PERF overrun: control 2412/2000us"
    assert p.report(4.0) == 0               # empty window: the last report's line stays as it was
    assert p.overrun_text() == "PERF overrun: control 2412/2000us"
    # the since-start figures (--perf, as_dict) keep the worst run ever
    d = p.as_dict()
    assert [(t["name"], t["max_us"], t["overruns"]) for t in d["tasks"]] == [("control", 20277.0, 2),
                                                                            ("gcs_link", 16956.0, 1)]
    assert d["overruns"] == 3
    assert control.win_max_us == 0.0 and control.win_overruns == 0


def test_overrun_text_is_empty_before_any_overrun():
    p = Perf(50.0)
    p.add_task("control", 0.0, 2000.0).add(100.0)
    assert p.report(1.0) == 0
    assert p.overrun_text() == ""


def test_task_clock_bills_work_not_time_off_the_cpu():
    # a task that is off the CPU (here sleeping, as when preempted by another process) does not overrun its
    # budget; one that computes as long does
    import time
    from firmware_py.runtime.clock import FakeClock
    from firmware_py.runtime.perf import task_clock
    from firmware_py.runtime.scheduler import Scheduler, Task

    def off_cpu(dt_s):
        time.sleep(0.03)

    def on_cpu(dt_s):
        end = task_clock() + 0.03
        while task_clock() < end:
            pass

    perf = Perf(50.0)
    sched = Scheduler([Task("off", 0.0, 10_000.0, off_cpu), Task("on", 0.0, 10_000.0, on_cpu)], 50.0,
                      FakeClock(), perf, timer=task_clock)
    sched.start()
    sched.run_once()
    off, on = perf.tasks
    assert (off.runs, on.runs) == (1, 1)
    assert off.overruns == 0 and off.max_us < 10_000.0
    assert on.overruns == 1 and on.max_us >= 30_000.0
