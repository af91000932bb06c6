"""How long the loop benchmark runs each rate: issue 6's 100 Hz target is "0 missed deadlines in 60 s"."""
from __future__ import annotations

from firmware_py.bench.loop import LOOP_PIECE_S, loop_plan, targets


def test_full_run_gives_100_hz_60_s_and_every_rate_at_least_20_s():
    plan = loop_plan()
    assert set(plan) == {50, 100, 1000}
    assert plan[100][0] >= 60.0
    assert all(seconds >= 20.0 for seconds, _ in plan.values())
    for seconds, pieces in plan.values():      # interleaved with cyclictest in pieces of about 5 s
        assert pieces >= 2 and abs(seconds / pieces - LOOP_PIECE_S) <= 1.0


def test_quick_run_is_short():
    plan = loop_plan(quick=True)
    assert set(plan) == {50, 100, 1000}
    assert all(seconds <= 5.0 and pieces == 1 for seconds, pieces in plan.values())
    assert sum(seconds for seconds, _ in plan.values()) <= 15.0


def test_100_hz_target_is_not_judged_on_a_short_run():
    r = {"wake_p99_us": 500.0, "cyclictest_p99_us": 650.0, "missed": 0, "ticks": 300, "seconds": 3.0,
         "cyclictest": {"missed": 0, "samples": 300}}
    got = {name: (met, fig) for name, met, fig in targets({"loop": {"100": r}})}
    met, fig = got["100 Hz: 0 missed deadlines in 60 s"]
    assert met is None and "in 3 s" in fig
    r.update(seconds=60.2, ticks=6020)
    assert {n: m for n, m, _ in targets({"loop": {"100": r}})}["100 Hz: 0 missed deadlines in 60 s"] is True
    r.update(missed=1)
    assert {n: m for n, m, _ in targets({"loop": {"100": r}})}["100 Hz: 0 missed deadlines in 60 s"] is False
