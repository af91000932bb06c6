"""Campaign benchmark: ``python -m firmware_py.bench --campaign [--json] [--quick]`` (key ``campaign``).

A benchmark is a tool, not flight code: it imports the ground station's campaign runner (``gcs.campaign``).

- ``inprocess_vs_lockstep``: the wall time of Table 1 (PID, the whole mission and its 60 s of station keeping)
  flown by the two real processes in lockstep over UDP (from the plant's first state to its exit) over that of
  the same flight in one process (``gcs.campaign.flight.fly``), measured in the same run; the two trajectories
  are checked equal tick for tick (``identical``).
- ``inprocess_realtime_factor``: simulated time over wall time of the in-process flight.
- ``pool_speedup_2``, ``dask_speedup_2``: the wall time of a small campaign (Table 1, both controllers, mild
  perturbations, one flight per batch) on 1 worker over that on 2 workers, for the local process pool and for a
  Dask ``LocalCluster`` (``dask_speedup_2`` is None without ``distributed``); ``dask_overhead`` is the Dask
  campaign's wall time on 2 workers over the pool's, minus 1.
- ``runs_per_min_per_core``: flights per minute per worker of the 2-worker pool campaign.

``run(quick)`` returns the dict of figures; ``targets(figures)`` the issue's targets, met or not.
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

__all__ = ["run", "targets", "format_table"]

_SPEC = """
name = "bench"
runs = {runs}
seed = 7
controllers = "both"
batch_runs = 1
[missions]
files = ["table1"]
[vehicle]
added_mass = {{ dist = "uniform", rel = 0.1 }}
[current]
speed_m_s = {{ dist = "uniform", low = 0.0, high = 0.1 }}
direction_deg = {{ dist = "uniform", low = 0.0, high = 360.0 }}
"""


def _campaign_wall(spec, workers: int, dask: str | None) -> float:
    from gcs.campaign.__main__ import run_campaign
    with tempfile.TemporaryDirectory(prefix="auv-bench-") as d:
        t0 = time.perf_counter()
        run_campaign(spec, Path(d), workers=workers, dask=dask, plots=False)
        return time.perf_counter() - t0


def run(quick: bool = False) -> dict:
    import numpy as np
    from gcs.campaign.flight import FlightSetup, fly
    from gcs.campaign.lockstep import fly_lockstep
    from gcs.campaign.spec import load_spec
    from gcs.missions import load_mission, table1_path

    out: dict = {}
    mission = load_mission(table1_path())
    fly(FlightSetup(mission, max_time_s=5.0))                     # warm up (imports, caches)
    r = fly(FlightSetup(mission, controller="pid"))
    sim_s = float(r.t_us[-1]) * 1e-6
    out["inprocess_flight_sim_s"] = round(sim_s, 2)
    out["inprocess_flight_wall_s"] = round(r.wall_s, 3)
    out["inprocess_realtime_factor"] = round(float(r.realtime_factor), 1)
    out["inprocess_us_per_tick"] = round(r.wall_s / r.ticks * 1e6, 1)
    with tempfile.TemporaryDirectory(prefix="auv-bench-") as d:
        log, wall = fly_lockstep(mission, "pid", sim_s, Path(d))
    same = fly(FlightSetup(mission, controller="pid", max_time_s=sim_s))
    out["lockstep_flight_wall_s"] = round(wall, 3)
    out["lockstep_realtime_factor"] = round(sim_s / wall, 1) if wall > 0 else None
    out["inprocess_vs_lockstep"] = round(wall / same.wall_s, 2) if same.wall_s > 0 else None
    out["identical"] = bool(len(log) == len(same.states) and np.array_equal(log["x"], same.states))

    runs = 2 if quick else 6
    d = tempfile.mkdtemp(prefix="auv-bench-spec-")
    path = Path(d) / "bench.toml"
    path.write_text(_SPEC.format(runs=runs))
    spec = load_spec(str(path))
    flights = runs * len(spec.labels())
    p1 = _campaign_wall(spec, 1, None)        # the local pool, 1 worker: inline in this process
    p2 = _campaign_wall(spec, 2, None)
    out["campaign_flights"] = flights
    out["pool_wall_s"] = {"1": round(p1, 2), "2": round(p2, 2)}
    out["pool_speedup_2"] = round(p1 / p2, 2)
    out["runs_per_min_per_core"] = round(flights / p2 * 60.0 / 2, 1)
    try:
        import distributed  # noqa: F401
        d1 = _campaign_wall(spec, 1, "local")
        d2 = _campaign_wall(spec, 2, "local")
        out["dask_wall_s"] = {"1": round(d1, 2), "2": round(d2, 2)}
        out["dask_speedup_2"] = round(d1 / d2, 2)
        out["dask_overhead"] = round(d2 / p2 - 1.0, 3)
    except ImportError:
        out["dask_wall_s"] = None
        out["dask_speedup_2"] = None
        out["dask_overhead"] = None
    out["cores"] = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    try:
        out["loadavg_1min"] = round(os.getloadavg()[0], 2)      # other load on the machine while measuring
    except OSError:
        out["loadavg_1min"] = None
    path.unlink()
    os.rmdir(d)
    return out


def targets(f: dict) -> list[tuple[str, bool, object]]:
    """(target, met, figure) for issue 12 section 6."""
    t = [("in-process flight >= 3x faster than the lockstep processes",
          f["inprocess_vs_lockstep"] is not None and f["inprocess_vs_lockstep"] >= 3.0, f["inprocess_vs_lockstep"]),
         ("in-process flight >= 250x real time", f["inprocess_realtime_factor"] >= 250.0,
          f["inprocess_realtime_factor"]),
         ("in-process flight equal to the lockstep flight at every tick", f["identical"], f["identical"]),
         ("process pool: 2 workers >= 1.7x one worker", f["pool_speedup_2"] >= 1.7, f["pool_speedup_2"])]
    if f.get("dask_speedup_2") is not None:
        t.append(("Dask LocalCluster: 2 workers >= 1.7x one worker", f["dask_speedup_2"] >= 1.7, f["dask_speedup_2"]))
        t.append(("Dask overhead over the pool < 10 %", f["dask_overhead"] < 0.10, f["dask_overhead"]))
    return [(name, bool(met), fig) for name, met, fig in t]


def format_table(f: dict) -> str:
    lines = ["campaign (issue 12)",
             f"  in-process Table 1 (PID, {f['inprocess_flight_sim_s']} s simulated): {f['inprocess_flight_wall_s']} s "
             f"wall, {f['inprocess_realtime_factor']}x real time, {f['inprocess_us_per_tick']} us per tick",
             f"  lockstep processes, same flight: {f['lockstep_flight_wall_s']} s wall "
             f"({f['lockstep_realtime_factor']}x real time); in-process {f['inprocess_vs_lockstep']}x faster; "
             f"identical: {f['identical']}",
             f"  campaign of {f['campaign_flights']} flights: pool {f['pool_wall_s']['1']} s on 1 worker, "
             f"{f['pool_wall_s']['2']} s on 2 (x{f['pool_speedup_2']}); {f['runs_per_min_per_core']} runs/min/core"]
    if f.get("dask_wall_s"):
        lines.append(f"  Dask LocalCluster: {f['dask_wall_s']['1']} s on 1 worker, {f['dask_wall_s']['2']} s on 2 "
                     f"(x{f['dask_speedup_2']}); overhead over the pool {f['dask_overhead'] * 100:.1f} %")
    lines.append(f"  load average while measuring: {f['loadavg_1min']} on {f['cores']} cores")
    for name, met, fig in targets(f):
        lines.append(f"  [{'met' if met else 'NOT met'}] {name}: {fig}")
    return "\n".join(lines)
