"""Clocks: lockstep stamp classification, the fake clock, sleep-then-spin deadlines, real-time set-up."""
from __future__ import annotations

import os
import random
import tracemalloc

import pytest

from firmware_py.runtime.clock import (STAMP_BACKWARDS, STAMP_DUPLICATE, STAMP_NEW, FakeClock, LockstepClock,
                               MonotonicClock, SpinLead, realtime_setup)


def test_lockstep_new_duplicate_backwards():
    c = LockstepClock(nominal_dt_s=0.02, max_dt_s=0.25)
    assert not c.started
    assert c.observe(1_000_000) == STAMP_NEW
    assert c.started and c.now_us == 1_000_000 and c.dt_s == 0.02      # first stamp: nominal step
    assert c.observe(1_020_000) == STAMP_NEW
    assert c.dt_s == pytest.approx(0.02)
    assert c.observe(1_020_000) == STAMP_DUPLICATE
    assert c.now_us == 1_020_000
    assert c.observe(1_030_000) == STAMP_NEW
    assert c.dt_s == pytest.approx(0.01)                               # the plant's step, whatever it is
    assert c.now() == pytest.approx(1.03)
    assert c.observe(40_000) == STAMP_BACKWARDS
    assert c.now_us == 40_000 and c.dt_s == 0.02
    assert c.observe(60_000) == STAMP_NEW and c.dt_s == pytest.approx(0.02)
    assert c.observe(10_060_000) == STAMP_NEW
    assert c.dt_s == 0.25                                              # a gap is capped
    c.reset()
    assert not c.started
    assert c.observe(5) == STAMP_NEW and c.dt_s == 0.02


def test_fake_clock_sleep_lateness_and_stall():
    c = FakeClock(t0_s=10.0, lateness_s=0.001)
    c.sleep_until(10.5)
    assert c.now() == pytest.approx(10.501)
    c.sleep_until(10.0)                      # deadline passed: returns at once (plus lateness)
    assert c.now() == pytest.approx(10.502)
    c.stall(0.1)
    c.sleep_until(11.0)
    assert c.now() == pytest.approx(11.101)
    c.sleep_until(12.0)
    assert c.now() == pytest.approx(12.001)  # a stall is one-off
    c.advance(0.5)
    assert c.now() == pytest.approx(12.501)
    assert c.sleeps == 4


def test_monotonic_sleep_until_never_returns_early():
    # not a timing test: only that the deadline has passed on return (no upper bound asserted)
    c = MonotonicClock(spin_s=250e-6)
    for dt in (0.0, 1e-4, 3e-4, 2e-3):
        deadline = c.now() + dt
        c.sleep_until(deadline)
        assert c.now() >= deadline
    past = c.now() - 1.0
    c.sleep_until(past)
    assert c.now() >= past
    with pytest.raises(ValueError):
        MonotonicClock(spin_s=-1.0)


def test_spin_lead_follows_the_p99_of_the_wake_up_lateness():
    rng = random.Random(7)
    lead = SpinLead(floor_s=250e-6, cap_s=5e-3, period_s=0.01)
    assert lead.adaptive and lead.cap_s == pytest.approx(5e-3)
    assert lead.lead_s == pytest.approx(5e-3)           # starts at the cap, comes down as sleeps come back
    # a busy host: 97 % of sleeps 100-200 us late, 3 % 800-900 us late; p99 is in the late group
    for _ in range(20_000):
        lead.update((800e-6 if rng.random() < 0.03 else 100e-6) + rng.random() * 100e-6)
    assert 800e-6 - 100e-6 <= lead.q_s <= 900e-6 + 100e-6
    assert lead.lead_s == pytest.approx(250e-6 + lead.q_s)
    # the host calms down: 20-30 us; within a few thousand sleeps the lead is back to the floor plus that (the
    # estimate rides up to one step, 99 us, above the p99: each sleep above it lifts it by that much)
    for _ in range(3000):
        lead.update(20e-6 + rng.random() * 10e-6)
    assert 250e-6 <= lead.lead_s <= 250e-6 + 30e-6 + 100e-6
    assert lead.lead_max_s == pytest.approx(5e-3)


def test_spin_lead_cap_half_period_and_fixed_mode():
    lead = SpinLead(floor_s=250e-6, cap_s=2e-3, period_s=1e-3)     # 1 kHz: at most half the period
    assert lead.cap_s == pytest.approx(500e-6)
    for _ in range(1000):
        lead.update(5e-3)                                          # every sleep 5 ms late: a stalled host
    assert lead.lead_s == pytest.approx(500e-6)
    assert lead.q_s == pytest.approx(250e-6)                       # the estimate stops at what the cap uses
    for _ in range(100):
        lead.update(10e-6)
    assert lead.lead_s == pytest.approx(500e-6 - 100 * 1e-6)       # so it comes down at once
    lead.set_period(0.02)                                          # LOOP_RATE 50: the parameter's cap again
    assert lead.cap_s == pytest.approx(2e-3) and lead.lead_s == pytest.approx(400e-6)   # same estimate
    lead.set_max(0.0, 0.02)                                        # LOOP_SPIN_MAX_US 0: the fixed floor
    assert not lead.adaptive and lead.lead_s == pytest.approx(250e-6)
    lead.set_floor(1.5e-3)
    for _ in range(100):
        lead.update(5e-3)
    assert lead.lead_s == pytest.approx(1.5e-3)
    big = SpinLead(floor_s=800e-6, cap_s=2e-3, period_s=1e-3)      # a floor above the cap still holds
    big.update(1e-3)
    assert big.lead_s == pytest.approx(800e-6)
    for bad in ((-1.0, 1e-3, 0.01), (1e-4, -1.0, 0.01), (1e-4, 1e-3, 0.0)):
        with pytest.raises(ValueError):
            SpinLead(*bad)


def test_spin_lead_update_allocates_nothing():
    lead = SpinLead(floor_s=250e-6, cap_s=2e-3, period_s=0.01)
    xs = [1e-4 * (i % 13) for i in range(1000)]

    def traced(fn):
        """(peak, kept) bytes over 1000 calls of ``fn``, the measurement's own ints and tuples included."""
        for x in xs[:100]:
            fn(x)                                # traced warm-up
        floats = [i + 0.5 for i in range(400)]   # CPython's float free list full of traced floats
        del floats
        before, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        for x in xs:
            fn(x)
        after, peak = tracemalloc.get_traced_memory()
        return peak - before, after - before

    def nothing(x):
        pass

    tracemalloc.start()
    try:
        baseline = traced(nothing)
        updates = traced(lead.update)
    finally:
        tracemalloc.stop()
    assert lead.q_s > 0.0                        # the updates did move the estimate
    assert updates[0] == baseline[0], (updates, baseline)    # peak: not one block more than an empty call
    assert updates[1] <= baseline[1], (updates, baseline)


def test_realtime_setup_applies_or_explains():
    before = os.sched_getaffinity(0)
    try:
        cpu = min(before)
        r = realtime_setup(cpu=cpu, fifo=False)
        assert r["cpu"] == cpu and os.sched_getaffinity(0) == {cpu}
        r = realtime_setup(cpu=10_000, fifo=False)     # no such CPU: skipped with a note, nothing raised
        assert r["cpu"] is None and "10000" in r["notes"][0]
        assert os.sched_getaffinity(0) == {cpu}
    finally:
        os.sched_setaffinity(0, before)
