"""Running a campaign: runs in batches, on a local process pool or a Dask cluster, streamed to disk.

- The plan: run k (0..runs-1) of every (group, controller) label, k-major, cut into batches of ``batch_runs``
  flights (a few seconds each, so that scheduling costs nothing next to flying). Batch b always holds the same
  flights, so its file name says what it holds.
- ``run_batch(spec, tasks)``: flies a batch in this process (the workers call it) and returns its rows and
  tracks. A flight that raises or exceeds the spec's ``wall_limit_s`` is a failed row with its error; the
  batch goes on.
- ``execute(...)``: the batches not yet on disk, on ``workers`` local processes (1: in this process) or on a
  Dask cluster (``--dask ADDRESS`` or ``local``); each finished batch is written at once, atomically
  (``batches/bNNNNN.json`` via a temporary file and ``os.replace``), in the order they finish
  (``as_completed``). Ctrl-C stops the workers; every batch already written stays, and ``--resume`` flies only
  the missing ones. The final files are built from the batch files alone, sorted by run and label, so they do
  not depend on the worker count, the backend or the order of completion.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from gcs.campaign.spec import Spec, World

__all__ = ["plan", "run_batch", "execute", "load_batches", "fly_world", "BATCH_DIR", "TRACK_EVERY", "CampaignError"]

BATCH_DIR = "batches"
TRACK_EVERY = 25          # ticks between the track samples kept for the plots (0.5 s at 50 Hz)


class CampaignError(RuntimeError):
    """A campaign that cannot go on (an output directory holding another campaign, a cluster that is not there)."""


def plan(spec: Spec) -> list[list[tuple]]:
    """The batches: lists of (run, label index) tasks, k-major."""
    labels = spec.labels()
    tasks = [(k, li) for k in range(spec.runs) for li in range(len(labels))]
    n = spec.batch_runs
    return [tasks[i:i + n] for i in range(0, len(tasks), n)]


def _perturbation(world: World):
    from sitl.perturb import GaussMarkovCurrent, PlantPerturbation
    cur, th = world.current, world.thrusters
    current = None
    if cur["speed_m_s"] > 0.0 or cur["gm_sigma_m_s"] > 0.0:
        rng = np.random.default_rng(np.random.SeedSequence(world.seed).spawn(2)[1])     # the flight's own stream
        current = GaussMarkovCurrent(cur["speed_m_s"], cur["direction_deg"], cur["gm_sigma_m_s"], cur["gm_tau_s"], rng)
    if current is None and all(e == 1.0 for e in th["efficiency"]) and th["fail_thruster"] < 0:
        return None
    return PlantPerturbation(current=current, efficiency=th["efficiency"], fail_thruster=th["fail_thruster"],
                             fail_time_s=th["fail_time_s"], fail_efficiency=th["fail_efficiency"])


def fly_world(spec: Spec, world: World, controller: str, params: dict):
    """One flight of ``world`` with ``controller`` and autopilot ``params``: (FlightResult, summarize() dict)."""
    from gcs.campaign.flight import FlightSetup, fly
    from gcs.summary import summarize
    from sitl.vehicle import DoubleHullAuv
    auv = DoubleHullAuv(world.vehicle, source=f"run {world.run}")
    ini = world.initial
    psi = math.radians(ini["heading_deg"])
    psi = math.atan2(math.sin(psi), math.cos(psi))
    x0 = auv.rest_state(ini["north_m"], ini["east_m"], psi)
    x0[0] = ini["speed_m_s"]
    sensors = None
    if spec.sensors is not None:            # [sensors]: the run's figures over the preset (sitl.sensors.with_figures)
        from sitl.sensors import with_figures
        sensors = with_figures(spec.sensors, world.sensors)
    setup = FlightSetup(world.mission, controller=controller, params=params, vehicle=auv, x0=x0,
                        perturb=_perturbation(world), rate_hz=spec.rate_hz, station_keep_s=spec.station_keep_s,
                        timeout_s=spec.timeout_s, wall_limit_s=spec.wall_limit_s, label=f"run{world.run}",
                        sensors=sensors, sensor_seed=world.sensor_seed)
    r = fly(setup)
    return r, summarize(r.flight, station_keep_s=spec.station_keep_s)


def _row(spec: Spec, world: World, label: str, controller: str, group: str, r=None, s=None, error: str = "") -> dict:
    from gcs.summary import track_errors, verdict
    row = {"run": world.run, "controller": controller, "seed": world.seed}
    if r is None:
        row.update(success=0, reason=f"error: {error}")
        metrics = {}
    else:
        ok, reason = verdict(s, r.end)
        if not ok and r.nav_failsafe:
            reason = f"navigation lost, then {reason}"
        row.update(success=int(ok), reason=reason)
        te = track_errors(r.flight)
        metrics = {"mission_time_s": s["mission_time_s"], "cross_track_rms_m": te["cross_track_rms_m"],
                   "depth_rms_m": te["depth_rms_m"], "energy_j": round(r.thrust_integral_ns, 3),
                   "cross_track_max_m": te["cross_track_max_m"], "depth_max_m": te["depth_max_m"],
                   "max_abs_pitch_deg": s["max_abs_pitch_deg"],
                   "max_abs_roll_deg": round(r.max_abs_roll_deg, 3),
                   "overshoot_m": s["overshoot_m"],
                   "saturated_share": round(r.saturated_ticks / r.ticks, 4) if r.ticks else None,
                   "waypoints_reached": len(r.flight.reached), "waypoints": len(r.waypoints),
                   "sim_time_s": round(float(r.t_us[-1]) * 1e-6, 3)}
    for key in METRICS:
        row[key] = metrics.get(key)
    row["group"], row["label"], row["mission"] = group, label, world.mission_name
    row.update(world.columns)
    nav = s.get("navigation") if s is not None else None
    if spec.sensors is not None:            # the estimate's error against the truth (gcs.summary), and the failsafe
        for key in NAV_METRICS:
            row[key] = None
        if nav is not None and nav.get("samples"):
            row["nav_horizontal_rms_m"] = nav["horizontal_rms_m"]
            row["nav_horizontal_max_m"] = nav["horizontal_max_m"]
            row["nav_depth_rms_m"] = nav["depth_rms_m"]
            row["nav_depth_max_m"] = nav["depth_max_m"]
        if r is not None:
            row["nav_failsafe"] = r.nav_failsafe
    return row


METRICS = ("mission_time_s", "cross_track_rms_m", "depth_rms_m", "energy_j", "cross_track_max_m", "depth_max_m",
           "max_abs_pitch_deg", "max_abs_roll_deg", "overshoot_m", "saturated_share", "waypoints_reached",
           "waypoints", "sim_time_s")
NAV_METRICS = ("nav_horizontal_rms_m", "nav_horizontal_max_m", "nav_depth_rms_m", "nav_depth_max_m", "nav_failsafe")


def run_batch(spec: Spec, b: int, tasks: list) -> dict:
    """Fly one batch (in a worker); returns {"batch", "rows", "tracks", "wall_s"} for its file."""
    labels = spec.labels()
    groups = [g for g, _ in spec.groups for _c in spec.controllers]
    t0 = time.perf_counter()
    rows, tracks = [], []
    worlds: dict = {}
    for k, li in tasks:
        label, ctl, params = labels[li]
        try:
            if k not in worlds:
                worlds = {k: spec.world(k)}
            world = worlds[k]
        except Exception as e:                               # a world that cannot be drawn: the run fails
            rows.append({"run": k, "controller": ctl, "seed": spec.run_seed(k), "success": 0,
                         "reason": f"error: {type(e).__name__}: {e}", "group": groups[li], "label": label})
            continue
        try:
            r, s = fly_world(spec, world, ctl, params)
            rows.append(_row(spec, world, label, ctl, groups[li], r, s))
            pos = r.flight.pos[::TRACK_EVERY]
            tracks.append({"run": k, "label": label, "mission": world.mission_name,
                           "success": rows[-1]["success"], "xyz": np.round(pos, 2).tolist()})
        except Exception as e:
            tb = traceback.extract_tb(e.__traceback__)[-1]
            rows.append(_row(spec, world, label, ctl, groups[li],
                             error=f"{type(e).__name__}: {e} ({Path(tb.filename).name}:{tb.lineno})"))
    return {"batch": b, "rows": rows, "tracks": tracks, "wall_s": time.perf_counter() - t0}


def _batch_path(out: Path, b: int) -> Path:
    return out / BATCH_DIR / f"b{b:05d}.json"


def _write_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "w") as f:
        json.dump(data, f, separators=(",", ":"))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def load_batches(out: Path, spec: Spec) -> dict[int, dict]:
    """The batch files on disk that belong to ``spec`` (a stray temporary or a torn file is ignored)."""
    d = out / BATCH_DIR
    got = {}
    if not d.is_dir():
        return got
    for p in sorted(d.glob("b*.json")):
        try:
            data = json.loads(p.read_text())
        except (OSError, ValueError):
            continue
        if data.get("spec") != spec.text_hash:
            raise CampaignError(f"{out}: holds batches of another campaign (spec {data.get('spec')}); "
                                f"use another --out")
        got[int(data["batch"])] = data
    return got


def execute(spec: Spec, out: Path, workers: int, dask: str | None = None, resume: bool = False,
            progress=None) -> dict:
    """Fly every batch not on disk yet (see the module docstring); returns {"batches", "flown", "wall_s", ...}."""
    out.mkdir(parents=True, exist_ok=True)
    (out / BATCH_DIR).mkdir(exist_ok=True)
    batches = plan(spec)
    have = load_batches(out, spec)
    if have and not resume:
        raise CampaignError(f"{out}: already holds {len(have)} finished batches of this campaign; "
                            f"--resume to finish it, or another --out")
    todo = [b for b in range(len(batches)) if b not in have]
    done_runs = sum(len(have[b]["rows"]) for b in have)
    ok_runs = sum(r["success"] for b in have for r in have[b]["rows"])
    total = sum(len(t) for t in batches)
    if progress is not None:
        progress.start(total, done_runs, ok_runs)
    t0 = time.perf_counter()
    worker_s = 0.0

    def finished(res: dict) -> None:
        nonlocal worker_s
        res["spec"] = spec.text_hash
        _write_atomic(_batch_path(out, res["batch"]), res)
        worker_s += res["wall_s"]
        if progress is not None:
            progress.update(len(res["rows"]), sum(r["success"] for r in res["rows"]))

    backend = "inline" if workers == 1 and dask is None else ("dask" if dask else "pool")
    if todo:
        if backend == "inline":
            for b in todo:
                finished(run_batch(spec, b, batches[b]))
        elif backend == "pool":
            _run_pool(spec, batches, todo, workers, finished)
        else:
            _run_dask(spec, batches, todo, workers, dask, finished)
    if progress is not None:
        progress.close()
    return {"backend": backend, "workers": workers, "batches": len(batches), "flown_batches": len(todo),
            "resumed_batches": len(have), "wall_s": time.perf_counter() - t0, "worker_s": worker_s}


_PRELOAD = ("gcs.campaign.runner", "gcs.campaign.flight", "gcs.summary")


def _run_pool(spec, batches, todo, workers, finished) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    ctx = multiprocessing.get_context("forkserver")     # no fork of a process that may have threads (tqdm, Dask)
    ctx.set_forkserver_preload(list(_PRELOAD))          # imported once, in the forkserver
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)
    procs: list = []
    try:
        futs = [ex.submit(run_batch, spec, b, batches[b]) for b in todo]
        procs = list((ex._processes or {}).values())
        for f in as_completed(futs):
            finished(f.result())
    except BaseException:
        procs = procs or list((ex._processes or {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:                                   # our own workers, by PID
            try:
                p.terminate()
            except (OSError, AttributeError, ValueError):
                pass
        raise
    ex.shutdown(wait=True)


def _worker_init() -> None:
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)       # Ctrl-C is the parent's: it stops us by PID


def _run_dask(spec, batches, todo, workers, address, finished) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise CampaignError("--dask needs the 'distributed' package: pip install 'auv-autopilot[cluster]'") from None
    cluster = None
    try:
        if address == "local":
            # the workers forked from the pool's forkserver, which has imported the flight code once (as the pool's
            # workers are), instead of spawned interpreters that each import it on their first task
            import multiprocessing
            import dask
            multiprocessing.get_context("forkserver").set_forkserver_preload(list(_PRELOAD))
            with dask.config.set({"distributed.worker.multiprocessing-method": "forkserver"}):
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, host="127.0.0.1", silence_logs=40)
            client = Client(cluster)
        else:
            try:
                client = Client(address, timeout="10s")
            except (OSError, TimeoutError) as e:
                raise CampaignError(f"--dask {address}: cannot reach the scheduler ({e})") from None
        try:
            futs = [client.submit(run_batch, spec, b, batches[b], pure=False, key=f"auv-{spec.text_hash}-b{b}")
                    for b in todo]
            for f in as_completed(futs):
                finished(f.result())
        except BaseException:
            client.cancel(futs)
            raise
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


class Progress:
    """Runs done, successes so far and the ETA: a tqdm bar on a terminal, nothing otherwise."""

    def __init__(self, stream=None, enabled: bool | None = None):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.bar = None
        self.ok = 0

    def start(self, total: int, done: int, ok: int) -> None:
        self.ok = ok
        if self.enabled:
            from tqdm import tqdm
            self.bar = tqdm(total=total, initial=done, unit="run", file=self.stream, dynamic_ncols=True)
            self.bar.set_postfix_str(f"ok {ok}")

    def update(self, n: int, ok: int) -> None:
        self.ok += ok
        if self.bar is not None:
            self.bar.update(n)
            self.bar.set_postfix_str(f"ok {self.ok}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
