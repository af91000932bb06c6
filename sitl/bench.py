"""Benchmark of the SITL plant: ``python -m sitl.bench [--seconds S]`` prints one JSON object.

- ``rk4_steps_per_s``: fixed RK4 steps of the model per second, single-threaded (4 derivative evaluations each)
- ``rk4_steps_per_cpu_s``: the same per second of this process's CPU time (less sensitive to other load)
- ``derivatives_per_s``: ``DoubleHullAuv.derivatives`` calls per second through the public ndarray interface
- ``lockstep_exchanges_per_s``: ODOMETRY -> HIL_ACTUATOR_CONTROLS round trips per second between
  ``python -m sitl`` and a minimal pymavlink peer (``sitl.hil_bench``); null when that module is absent

Figures, not a test: they depend on the machine and its load.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from sitl.integrate import Rk4
from sitl.vehicle import load_vehicle

from auv_common.cli import Parser, parse

__all__ = ["rk4_steps_per_s", "derivatives_per_s", "main"]


def rk4_steps_per_s(seconds: float = 2.0, dt_s: float = 0.005, cpu: bool = False) -> float:
    """RK4 steps per second of wall time (``cpu``: of process CPU time), a turning dive in a current (every
    model term active)."""
    auv = load_vehicle()
    auv.current_ned = (0.2, -0.1, 0.0)
    sim = Rk4(auv, dt_s=dt_s)
    thrust = (100.0, 60.0, 40.0, 20.0)
    step = sim.step
    for _ in range(200):
        step(thrust)
    clock = time.process_time if cpu else time.perf_counter
    n, batch = 0, 2000
    t0 = clock()
    end = t0 + seconds
    while True:
        for _ in range(batch):
            step(thrust)
        n += batch
        t = clock()
        if t >= end:
            return n / (t - t0)


def derivatives_per_s(seconds: float = 1.0) -> float:
    """``derivatives(t, x, thrust_n, out)`` calls per second (ndarray in, ndarray out)."""
    auv = load_vehicle()
    x = auv.rest_state()
    x[0], x[8] = 0.8, 5.0
    out = np.empty(12)
    thrust = (60.0, 50.0, 10.0, 10.0)
    n, batch = 0, 2000
    t0 = time.perf_counter()
    end = t0 + seconds
    while True:
        for _ in range(batch):
            auv.derivatives(0.0, x, thrust, out)
        n += batch
        t = time.perf_counter()
        if t >= end:
            return n / (t - t0)


def _seconds(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {s!r}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {s!r}")
    return v


def main(argv: list[str] | None = None) -> int:
    ap = Parser(prog="python -m sitl.bench", description="SITL plant benchmark (prints JSON).")
    ap.add_argument("--seconds", type=_seconds, default=3.0, help="wall time per figure, s (default 3)")
    args = parse(ap, argv)
    out: dict = {"rk4_steps_per_s": round(rk4_steps_per_s(args.seconds), 1),
                 "rk4_steps_per_cpu_s": round(rk4_steps_per_s(min(args.seconds, 1.0), cpu=True), 1),
                 "derivatives_per_s": round(derivatives_per_s(min(args.seconds, 1.0)), 1)}
    try:
        from sitl.hil_bench import lockstep_exchanges_per_s
    except ImportError:
        out["lockstep_exchanges_per_s"] = None
        out["lockstep_note"] = "sitl.hil_bench not available"
    else:
        out["lockstep_exchanges_per_s"] = round(float(lockstep_exchanges_per_s(args.seconds)), 1)
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
