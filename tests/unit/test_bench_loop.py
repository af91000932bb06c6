"""The loop benchmark's arithmetic: cyclictest's histogram read as the loop counts, runs merged, targets judged."""
from __future__ import annotations

import shutil

import pytest

from firmware_py.bench.loop import (_merge_cyclictest, _merge_loop, cyclictest_args, format_table, parse_cyclictest,
                                    targets)
from firmware_py.runtime.perf import WAKE_BINS_PER_DECADE, Histogram


def cyclictest_output(hist: dict[int, int], overflow: int = 0, max_us: int = 0) -> str:
    """What ``cyclictest -q -h N`` prints: one line per microsecond bucket, then the summary comments."""
    lines = ["# Histogram"]
    lines += [f"{us:06d} {hist.get(us, 0):06d}" for us in range(0, max(hist) + 2)]
    lines += ["# Total: 000001000", "# Min Latencies: 00003", "# Avg Latencies: 00010",
              f"# Max Latencies: {max_us:05d}", f"# Histogram Overflows: {overflow:05d}", "# Histogram Overflow at cycle number:"]
    return "\n".join(lines) + "\n"


def test_parse_percentiles_late_samples_and_missed_deadlines():
    # 1000 samples at a 1000 us interval: 980 at 5 us, 10 at 800 us, 6 at 1500 us (one deadline skipped each),
    # 4 at 3200 us (three each)
    out = cyclictest_output({5: 980, 800: 10, 1500: 6, 3200: 4}, max_us=3200)
    r = parse_cyclictest(out, 1000)
    assert r["samples"] == 1000
    assert r["p50_us"] == 5.0
    assert r["p99_us"] == 800.0           # the 990th sample
    assert r["p999_us"] == 3200.0
    assert r["max_us"] == 3200.0
    assert r["late_samples"] == 10        # later than one interval: the loop's slips
    assert r["missed"] == 6 * 1 + 4 * 3   # deadlines skipped: the loop's missed
    assert parse_cyclictest("nothing here\n", 1000) is None


def test_overflows_count_as_late_and_merge_adds_runs():
    a = parse_cyclictest(cyclictest_output({10: 99}, overflow=1, max_us=150_000), 20_000)
    b = parse_cyclictest(cyclictest_output({12: 100}, max_us=12), 20_000)
    assert a["late_samples"] == 1 and a["missed"] == 1 and a["samples"] == 100
    m = _merge_cyclictest([a, None, b], 20_000)
    assert m["runs"] == 2 and m["samples"] == 200 and m["missed"] == 1 and m["max_us"] == 150_000
    assert m["p50_us"] == 12.0 and m["p99_us"] == 12.0    # 99 at 10 us, 100 at 12 us: the 100th is at 12
    assert m["p999_us"] == 150_000.0                          # the 200th: the overflow, read as the max
    assert _merge_cyclictest([None], 1000) is None


def test_merge_loop_runs():
    def run(values, missed, wall, cpu, lead_us=300.0):
        h = Histogram(bins_per_decade=WAKE_BINS_PER_DECADE)
        for v in values:
            h.add(v)
        return {"wake_hist_counts": h.counts, "wake_max_us": h.max_us, "ticks": len(values), "missed": missed,
                "slips": missed, "wall_s": wall, "cpu_s": cpu, "overruns": 0, "gc_collections": 0,
                "rss_growth_kib": 4, "realtime_setup": {"fifo": True, "cpu": 1}, "tasks": [{"avg_us": 50.0}],
                "spin": {"adaptive": True, "floor_us": 250.0, "cap_us": 2000.0, "lead_us": lead_us,
                         "lead_max_us": 2000.0 if lead_us > 1000 else lead_us, "sleep_overshoot_p99_us": lead_us - 250}}
    m = _merge_loop([run([5.0] * 99 + [900.0], 0, 2.0, 0.1, 1250.0), run([5.0] * 100, 2, 2.0, 0.3, 350.0)])
    assert m["ticks"] == 200 and m["missed"] == 2 and m["missed_fraction"] == pytest.approx(2 / 202)
    assert m["cpu_percent"] == pytest.approx(10.0)
    assert 5.0 <= m["wake_p50_us"] <= 5.0 * 1.012 and m["wake_max_us"] == 900.0
    assert m["runs"] == 2 and m["fifo"] and m["rss_growth_kib"] == 4
    assert m["spin_adaptive"] and m["spin_lead_max_us"] == 2000.0 and m["spin_lead_us"] == pytest.approx(800.0)
    assert m["sleep_overshoot_p99_us"] == pytest.approx(550.0)


def test_targets_met_and_short():
    res = {"loop": {"100": {"wake_p99_us": 500.0, "cyclictest_p99_us": 650.0, "missed": 0, "ticks": 6000,
                            "seconds": 60.0, "cyclictest": {"missed": 0, "samples": 6000}},
                    "1000": {"missed_fraction": 0.002, "missed": 120, "ticks": 59880,
                             "cyclictest": {"missed": 30, "samples": 60000}}},
           "lockstep": {"sim_s": 600.0, "gc_collections": 0, "rss_growth_kib": 2048,
                        "realtime_factor": {"pid": 60.0, "lqr": 45.0}}}
    got = {name: met for name, met, _ in targets(res)}
    assert got["100 Hz: p99 wake-up <= cyclictest p99"] is True
    assert got["100 Hz: 0 missed deadlines in 60 s"] is True
    assert got["1 kHz: <= 0.1 % missed deadlines"] is False
    assert got["lockstep mission (600 s simulated): 0 garbage collections"] is True
    assert got["lockstep mission: RSS growth < 1 MiB"] is False
    assert got["lockstep Table 1 at 50 Hz, PID: >= 50x real time"] is True
    assert got["lockstep Table 1 at 50 Hz, LQR: >= 50x real time"] is False
    res["loop"]["100"]["cyclictest_p99_us"] = None
    res["loop"]["100"]["cyclictest"] = None
    got = {name: met for name, met, _ in targets(res)}
    assert got["100 Hz: p99 wake-up <= cyclictest p99"] is None       # not measured, not "short"


def test_cyclictest_command_line():
    args = cyclictest_args(20_000, 3.0, 1, priority=40)
    if shutil.which("cyclictest") is None:
        assert args is None
    else:
        assert args[1:] == ["-q", "-m", "-p", "40", "-i", "20000", "-l", "150", "-h", "100000", "-a", "1"]


def test_format_table_prints_each_rate_and_each_target():
    loop_r = {"wake_p50_us": 3.7, "wake_p99_us": 109.6, "wake_p999_us": 1023.3, "wake_max_us": 2439.0, "missed": 0,
              "ticks": 5995, "overruns": 7, "cpu_percent": 18.2, "gc_collections": 0, "rss_growth_kib": 64,
              "spin_lead_us": 1727.0, "cyclictest_p99_us": 1163.0, "p99_ratio": 0.094, "seconds": 60.0,
              "cyclictest": {"missed": 8, "samples": 6000}}
    run = {"realtime_factor": 57.7, "sim_s": 600.0, "latency_p50_us": 56.0, "latency_p99_us": 316.0,
           "gc_collections": 0, "rss_growth_kib": 4, "plant_link_msgs_per_s": 5767.0, "gcs_link_msgs_per_s": 4167.0}
    res = {"loop": {"100": loop_r},
           "lockstep": {"runs": {"pid": run}, "realtime_factor": {"pid": 57.7}, "realtime_factor_unpinned": 26.4,
                        "cpu": 0, "sim_s": 600.0, "gc_collections": 0, "rss_growth_kib": 4},
           "plant_rk4_steps_per_s": 30349.0}
    text = format_table(res)
    row = next(ln for ln in text.splitlines() if ln.startswith("100 Hz"))
    assert row.split() == ["100", "Hz", "3.7", "109.6", "1023.3", "2439.0", "0", "5995", "7", "18.2", "0", "64",
                           "1727", "1163", "0.09"]
    assert "lockstep pid: 57.7x real time" in text and "plant RK4: 30349 steps/s" in text
    assert "[met] 100 Hz: p99 wake-up <= cyclictest p99: 109.6 us vs 1163 us" in text
    assert "[met] lockstep Table 1 at 50 Hz, PID: >= 50x real time: 57.7x" in text
