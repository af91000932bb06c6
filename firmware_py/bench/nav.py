"""Benchmark of the navigation filter (``firmware_py/nav/ekf.py``): the step time and the bytes it allocates.

``nav_part(steps)`` returns the figures; ``python -m firmware_py.bench --core`` includes them:

- ``ekf_step_us_median`` / ``_p99``: one IMU prediction (the filter's per-sample work, 200 Hz in ``typical``)
- ``ekf_update_{depth,heading,dvl,gps,gravity}_us_median``: one update of each aiding sensor (gravity: the
  unaided gravity reference)
- ``ekf_alloc_peak_bytes``: the traced peak above a no-op harness's while a sensor sequence is replayed (a
  prediction every step, a depth and a heading update every 4, a DVL update every 25, a GPS update every 40, a gravity update every 200);
  any temporary a step makes shows here at its size. ``ekf_alloc_bytes_per_step``: the growth of that peak per
  added step between a stretch and one four times longer (anything a step keeps shows here).
  ``ekf_alloc_traced_steps``

The input is a synthetic, deterministic sequence (a vehicle turning slowly at constant speed), so the benchmark
needs nothing but the filter. Target: <= 50 us per step, 0 B.
"""
from __future__ import annotations

import gc
import math
import time
import tracemalloc

import numpy as np

from firmware_py.nav.ekf import ErrorStateEkf, chi2_gate

__all__ = ["nav_part", "nav_targets", "format_nav"]

_DT = 0.005


def _filter() -> ErrorStateEkf:
    e = ErrorStateEkf()
    e.reset(0.0, 0.0, 5.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return e


def _inputs(n: int):
    """(imu[n, 6], aiding values) of a vehicle at 1 m/s turning at 0.02 rad/s, with small noise (seeded)."""
    rng = np.random.default_rng(1)
    imu = np.zeros((n, 6))
    imu[:, 1] = 0.02 * 1.0                    # centripetal specific force r u along body y
    imu[:, 2] = -9.81
    imu[:, 5] = 0.02
    imu += rng.standard_normal((n, 6)) * 1e-3
    return imu


def _time(fn, n: int, times: np.ndarray) -> tuple[float, float]:
    clock = time.perf_counter_ns
    for k in range(n):
        t0 = clock()
        fn(k)
        times[k] = clock() - t0
    return (round(float(np.median(times[:n])) / 1e3, 3), round(float(np.percentile(times[:n], 99)) / 1e3, 3))


def _sequence(e: ErrorStateEkf, g1: float, g2: float, g3: float):
    """One step of the mixed sequence: the prediction and the updates due at step k."""
    def step(k: int, ax: float, ay: float, az: float, gx: float, gy: float, gz: float) -> None:
        e.predict(ax, ay, az, gx, gy, gz, _DT)
        if k % 4 == 0:
            e.update_depth(5.0, 4e-6, g1)
            e.update_heading(0.27, 0.0, 0.34, 0.0, 1.4e-4, g1)
        if k % 25 == 0:
            e.update_velocity_body(1.0, 0.0, 0.0, 1e-4, g3)
        if k % 40 == 0:
            e.update_ne(e.px, e.py, 4.0, g2)
        if k % 200 == 0:
            e.update_gravity(ax, ay, az, 2.5e-3, g3)     # the unaided gravity reference, once a second
    return step


def _traced(step, rows: list, warm: int = 200) -> tuple[int, int]:
    """Peak traced bytes above the baseline while ``rows[warm:]`` (tuples: k and the six IMU values, made
    beforehand) are replayed through ``step`` (free lists primed and held, as ``firmware_py.bench.traced_bytes``
    does for the core), and the GC runs meanwhile."""
    runs = []

    def on_gc(phase, info):
        runs.append(phase)

    tracemalloc.start()
    try:
        for (k, ax, ay, az, gx, gy, gz) in rows[:warm]:
            step(k, ax, ay, az, gx, gy, gz)
        gc.collect()
        gc.disable()
        spare = [float(i) + 0.5 for i in range(200)]
        del spare
        keep = [tuple(range(m)) for m in range(1, 21) for _ in range(2100)] + [[] for _ in range(200)]
        keep += [{} for _ in range(200)]
        gc.enable()
        gc.collect(0)
        gc.callbacks.append(on_gc)
        tracemalloc.reset_peak()
        base, _ = tracemalloc.get_traced_memory()
        for (k, ax, ay, az, gx, gy, gz) in rows[warm:]:
            step(k, ax, ay, az, gx, gy, gz)
        _, peak = tracemalloc.get_traced_memory()
        del keep
    finally:
        tracemalloc.stop()
        if on_gc in gc.callbacks:
            gc.callbacks.remove(on_gc)
    return peak - base, len(runs) // 2


def nav_part(steps: int = 20_000) -> dict:
    g1, g2, g3 = chi2_gate(5.0, 1), chi2_gate(10.0, 2), chi2_gate(5.0, 3)
    imu = _inputs(steps)
    times = np.empty(steps, dtype=np.int64)
    res: dict = {"ekf_steps": steps}
    e = _filter()

    def predict(k: int) -> None:
        row = imu[k]
        e.predict(row.item(0), row.item(1), row.item(2), row.item(3), row.item(4), row.item(5), _DT)
    res["ekf_step_us_median"], res["ekf_step_us_p99"] = _time(predict, steps, times)
    m = min(steps, 5000)
    e = _filter()
    res["ekf_update_depth_us_median"] = _time(lambda k: e.update_depth(5.0, 4e-6, g1), m, times)[0]
    res["ekf_update_heading_us_median"] = _time(lambda k: e.update_heading(0.27, 0.0, 0.34, 0.0, 1.4e-4, g1), m,
                                                times)[0]
    res["ekf_update_dvl_us_median"] = _time(lambda k: e.update_velocity_body(1.0, 0.0, 0.0, 1e-4, g3), m, times)[0]
    res["ekf_update_gps_us_median"] = _time(lambda k: e.update_ne(e.px, e.py, 4.0, g2), m, times)[0]
    res["ekf_update_gravity_us_median"] = _time(lambda k: e.update_gravity(0.0, 0.02, -9.81, 2.5e-3, g3), m,
                                                times)[0]
    n_alloc = max(4000, min(steps, 20_000))
    rows = [(k, *(float(v) for v in imu[k % steps])) for k in range(n_alloc)]
    peaks = []
    gc_runs = 0
    for rs in (rows[:n_alloc // 4], rows):
        extra, runs = _traced(_sequence(_filter(), g1, g2, g3), rs)
        harness, _ = _traced(lambda k, ax, ay, az, gx, gy, gz: None, rs)
        peaks.append(max(0, extra - harness))
        gc_runs += runs
    # the peak above the harness's over the whole stretch (any transient object of a step shows here), and its
    # growth per added step (a step that keeps anything shows there)
    res["ekf_alloc_peak_bytes"] = peaks[1]
    res["ekf_alloc_bytes_per_step"] = max(0, peaks[1] - peaks[0]) / (n_alloc - n_alloc // 4)
    res["ekf_alloc_traced_steps"] = n_alloc - 200
    res["ekf_gc_runs_during_traced_steps"] = gc_runs
    return res


def nav_targets(res: dict) -> list[tuple[str, bool, str]]:
    m = res["ekf_step_us_median"]
    b = res["ekf_alloc_bytes_per_step"]
    return [("ekf step median <= 50 us", m <= 50.0, f"{m} us"),
            ("ekf 0 bytes allocated per step", b == 0, f"{b} B/step, peak {res['ekf_alloc_peak_bytes']} B")]


def format_nav(res: dict) -> str:
    lines = [f"navigation filter (15-state error-state EKF), {res['ekf_steps']} predictions",
             f"  prediction: median {res['ekf_step_us_median']} us, p99 {res['ekf_step_us_p99']} us",
             f"  updates (median): depth {res['ekf_update_depth_us_median']} us, heading "
             f"{res['ekf_update_heading_us_median']} us, DVL {res['ekf_update_dvl_us_median']} us, GPS "
             f"{res['ekf_update_gps_us_median']} us, gravity {res['ekf_update_gravity_us_median']} us",
             f"  allocated per step: {res['ekf_alloc_bytes_per_step']} B, peak {res['ekf_alloc_peak_bytes']} B over "
             f"{res['ekf_alloc_traced_steps']} steps; "
             f"GC runs: {res['ekf_gc_runs_during_traced_steps']}"]
    for name, met, fig in nav_targets(res):
        lines.append(f"  [{'met' if met else 'SHORT'}] {name}: {fig}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_nav(nav_part()))
