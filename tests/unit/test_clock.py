"""Clocks: lockstep stamp classification, the fake clock, sleep-then-spin deadlines, real-time set-up."""
from __future__ import annotations

import os

import pytest

from firmware_py.clock import (STAMP_BACKWARDS, STAMP_DUPLICATE, STAMP_NEW, FakeClock, LockstepClock,
                               MonotonicClock, realtime_setup)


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
