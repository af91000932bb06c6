"""The loop, lockstep and link parts of ``python -m firmware_py.bench`` (issue 6), with the physical limits beside.

- ``loop_part``: the real firmware process in wall-clock mode against the real plant process (``sitl --realtime``)
  at 50 Hz, 100 Hz and 1 kHz (60 s at 100 Hz, 20 s at the others; ``--quick`` 3 s each): wake-up lateness p50/p99/p99.9/max, missed deadlines, overruns, CPU %, garbage
  collections, RSS growth; interleaved with it, ``cyclictest`` (rt-tests, the C reference) at the same interval
  on the same CPU with the same priority, and the ratio of the two p99s (None when cyclictest is absent).
- ``lockstep_part``: the Table 1 mission flown in lockstep with PID and with LQR: real-time factor (vehicle time
  over wall time), ODOMETRY-received to HIL_ACTUATOR_CONTROLS-sent latency p50/p99, garbage collections, RSS
  growth, MAVLink messages per second through the plant link and the ground-station link.
- ``plant_part``: the plant's RK4 steps per second (``sitl.bench``).
- ``targets``: each issue-6 target as met or short, with the figure.

Every child process is started here and stopped by its PID. The firmware reports through ``--perf-json``.
``python -m firmware_py.bench_loop [--json] [--quick] [--part loop|lockstep|plant]``; ``firmware_py.bench.suite``
(the core part's owner) runs these parts through ``run_parts``.
"""
from __future__ import annotations

import json
import re
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

from auv_common.child import ChildProcess
from auv_common.cpu import allowed_cpus, idlest_cpu

from auv_common.cli import Parser, UsageError, fail, parse

__all__ = ["loop_plan", "loop_part", "lockstep_part", "plant_part", "cyclictest", "cyclictest_args", "parse_cyclictest", "targets",
           "run_parts", "main"]

PY = sys.executable
RATES = (50, 100, 1000)
# seconds of firmware per rate (cyclictest gets as many beside it): issue 6 judges 100 Hz by "0 missed deadlines
# in 60 s" and asks for at least 20 s at each rate
LOOP_SECONDS = {50: 20.0, 100: 60.0, 1000: 20.0}
LOOP_PIECE_S = 5.0          # loop and cyclictest alternate in pieces of this length
QUICK_LOOP_SECONDS = 3.0    # --quick: one piece of this length per rate
FORCE_ARM = 21196.0


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Child(ChildProcess):
    """A benchmark's child process with its output in the work directory; ``stop()`` ends it by PID."""

    def __init__(self, args: list[str], workdir: Path, name: str):
        super().__init__(args, workdir / f"{name}.log")


# --- cyclictest ---------------------------------------------------------------------------------------------
def cyclictest_args(interval_us: int, seconds: float, cpu: int | None, priority: int = 50) -> list[str] | None:
    """The cyclictest command line for ``seconds`` at ``interval_us`` (histogram to 100 ms); None if absent."""
    exe = shutil.which("cyclictest")
    if exe is None:
        return None
    loops = max(1, int(seconds * 1e6 / interval_us))
    args = [exe, "-q", "-m", "-p", str(priority), "-i", str(int(interval_us)), "-l", str(loops), "-h", "100000"]
    if cpu is not None:
        args += ["-a", str(cpu)]
    return args


def parse_cyclictest(out: str, interval_us: int) -> dict | None:
    """p50/p99/p99.9/max latency (us), late samples and missed deadlines from cyclictest's histogram output."""
    hist = {}
    overflow = 0
    max_us = 0.0
    for line in out.splitlines():
        m = re.match(r"^(\d{6})\s+(\d+)", line)
        if m:
            hist[int(m.group(1))] = int(m.group(2))
            continue
        m = re.match(r"# Histogram Overflows:\s+(\d+)", line)
        if m:
            overflow = int(m.group(1))
        m = re.match(r"# Max Latencies:\s+(\d+)", line)
        if m:
            max_us = float(m.group(1))
    if sum(hist.values()) + overflow == 0:
        return None
    return {**_summary(hist, overflow, max_us, interval_us), "hist": hist, "overflow": overflow}


def cyclictest(interval_us: int, seconds: float, cpu: int | None, priority: int = 50) -> dict | None:
    """cyclictest at ``interval_us`` for ``seconds``: p50/p99/p99.9/max latency, us; None if not installed.

    ``late_samples`` counts samples later than one interval (the firmware's ``slips``), ``missed`` the deadlines
    they skipped (the firmware's ``missed``).
    """
    args = cyclictest_args(interval_us, seconds, cpu, priority)
    if args is None:
        return None
    try:
        out = subprocess.run(args, capture_output=True, text=True, timeout=seconds * 3 + 30).stdout
    except (subprocess.TimeoutExpired, OSError):
        return None
    return parse_cyclictest(out, interval_us)


def _late(hist: dict[int, int], overflow: int, interval_us: int) -> dict:
    """Samples later than one interval (the firmware's slips) and the deadlines they skipped (its ``missed``).

    cyclictest, like the firmware's loop, moves its next deadline past "now" after a late wake-up, so a sample
    late by L us stands for floor(L / interval) deadlines that passed unserved (overflows counted once each).
    """
    late = sum(c for us, c in hist.items() if us > interval_us) + overflow
    missed = sum(c * (us // interval_us) for us, c in hist.items() if us >= interval_us) + overflow
    return {"late_samples": late, "missed": missed}


def _merge_cyclictest(runs: list[dict], interval_us: int) -> dict | None:
    """One summary of several cyclictest runs (their histograms added)."""
    runs = [r for r in runs if r is not None]
    if not runs:
        return None
    hist: dict[int, int] = {}
    for r in runs:
        for us, c in r["hist"].items():
            hist[us] = hist.get(us, 0) + c
    overflow = sum(r["overflow"] for r in runs)
    max_us = max(r["max_us"] for r in runs)
    return {**_summary(hist, overflow, max_us, interval_us), "runs": len(runs)}


def _summary(hist: dict[int, int], overflow: int, max_us: float, interval_us: int) -> dict:
    """p50/p99/p99.9/max (us), sample count, late samples and missed deadlines of a cyclictest histogram."""
    n = sum(hist.values()) + overflow

    def pct(p: float) -> float:
        rank = max(1, int(n * p / 100.0 + 0.999999))
        acc = 0
        for us in sorted(hist):
            acc += hist[us]
            if acc >= rank:
                return float(us)
        return max_us

    return {"p50_us": pct(50), "p99_us": pct(99), "p999_us": pct(99.9), "max_us": max_us, "samples": n,
            **_late(hist, overflow, interval_us)}


# --- the loop against the plant -----------------------------------------------------------------------------
def _loop_once(rate_hz: int, seconds: float, workdir: Path, fw_cpu: int | None, plant_cpu: int | None,
               params: tuple[str, ...] = ()) -> dict:
    plant_port, gcs_port = _free_port(), _free_port()
    pj = workdir / f"loop{rate_hz}.json"
    plant_args = [PY, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{plant_port}", "--realtime",
                  "--rate", str(rate_hz), "--quiet"]
    if plant_cpu is not None:
        plant_args += ["--cpu", str(plant_cpu)]
    fw_args = [PY, "-m", "firmware_py", "--realtime", "--rate", str(rate_hz), "--sim",
               f"udpout:127.0.0.1:{plant_port}", "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--arm", "--mode",
               "POSHOLD", "--fifo", "--duration", str(seconds), "--perf-json", str(pj)]
    if fw_cpu is not None:
        fw_args += ["--cpu", str(fw_cpu)]
    for p in params:
        fw_args += ["--param", p]
    plant = _Child(plant_args, workdir, f"sitl{rate_hz}")
    fw = _Child(fw_args, workdir, f"fw{rate_hz}")
    try:
        fw.popen.wait(seconds + 60)
    except subprocess.TimeoutExpired:
        pass
    finally:
        fw.stop()
        plant.stop()
    try:
        return json.loads(pj.read_text())
    except (OSError, ValueError):
        raise RuntimeError(f"firmware at {rate_hz} Hz wrote no report:\n{fw.output()[-2000:]}") from None


def _merge_loop(runs: list[dict]) -> dict:
    """One summary of several firmware runs at one rate (histograms and counters added)."""
    from firmware_py.runtime.perf import WAKE_BINS_PER_DECADE, Histogram
    h = Histogram(bins_per_decade=WAKE_BINS_PER_DECADE)
    for d in runs:
        h.merge_counts(d["wake_hist_counts"], d["wake_max_us"])
    ticks = sum(d["ticks"] for d in runs)
    missed = sum(d["missed"] for d in runs)
    wall = sum(d["wall_s"] for d in runs)
    cpu = sum(d["cpu_s"] for d in runs)
    return {"wake_p50_us": h.percentile(50), "wake_p99_us": h.percentile(99), "wake_p999_us": h.percentile(99.9),
            "wake_max_us": h.max_us, "missed": missed, "slips": sum(d["slips"] for d in runs), "ticks": ticks,
            "missed_fraction": missed / (ticks + missed) if ticks else 0.0,
            "overruns": sum(d["overruns"] for d in runs), "cpu_percent": 100.0 * cpu / wall if wall > 0 else 0.0,
            "gc_collections": sum(d["gc_collections"] for d in runs),
            "rss_growth_kib": max(d["rss_growth_kib"] for d in runs), "seconds": wall, "runs": len(runs),
            "fifo": all(d["realtime_setup"]["fifo"] for d in runs), "cpu": runs[0]["realtime_setup"]["cpu"],
            "control_avg_us": sum(d["tasks"][0]["avg_us"] * d["ticks"] for d in runs) / ticks if ticks else 0.0,
            # the spin lead (clock.SpinLead): its largest in any piece, and its mean at the end of the pieces
            "spin_adaptive": all(d["spin"]["adaptive"] for d in runs),
            "spin_lead_max_us": max(d["spin"]["lead_max_us"] for d in runs),
            "spin_lead_us": sum(d["spin"]["lead_us"] for d in runs) / len(runs),
            "sleep_overshoot_p99_us": sum(d["spin"]["sleep_overshoot_p99_us"] for d in runs) / len(runs)}


def loop_plan(quick: bool = False, rates=RATES) -> dict[int, tuple[float, int]]:
    """(seconds, pieces) per rate: ``LOOP_SECONDS`` in pieces of about ``LOOP_PIECE_S``, or one short piece."""
    if quick:
        return {rate: (QUICK_LOOP_SECONDS, 1) for rate in rates}
    plan = {}
    for rate in rates:
        seconds = LOOP_SECONDS.get(rate, 20.0)
        plan[rate] = (seconds, max(1, int(round(seconds / LOOP_PIECE_S))))
    return plan


def loop_part(plan: dict[int, tuple[float, int]] | None = None, workdir: Path | None = None,
              params: tuple[str, ...] = ()) -> dict:
    """The wall-clock loop at each rate of ``plan`` (default ``loop_plan()``) beside cyclictest at the same
    interval; keyed by rate (str).

    The host of a virtual machine steals CPU time in bursts of seconds, so the two are interleaved in pieces
    (loop, cyclictest, loop, cyclictest, ...) of ``seconds / pieces`` each, and each side's pieces are added up:
    both see the same weather. ``params`` (``NAME=VALUE``) go to each firmware run as ``--param``.
    """
    plan = loop_plan() if plan is None else plan
    cpus = allowed_cpus()
    fw_cpu = cpus[-1] if cpus else None
    plant_cpu = cpus[0] if len(cpus) > 1 else None
    out = {}
    with tempfile.TemporaryDirectory(prefix="fwbench-") as tmp:
        wd = Path(workdir or tmp)
        for rate, (seconds, pieces) in plan.items():
            interval = int(round(1e6 / rate))
            piece = seconds / pieces
            fw_runs, ct_runs = [], []
            for _ in range(pieces):
                fw_runs.append(_loop_once(rate, piece, wd, fw_cpu, plant_cpu, params))
                ct_runs.append(cyclictest(interval, piece, fw_cpu))
            r = _merge_loop(fw_runs)
            ct = _merge_cyclictest(ct_runs, interval)
            r["cyclictest_p99_us"] = ct["p99_us"] if ct else None
            r["cyclictest"] = ct
            r["p99_ratio"] = (r["wake_p99_us"] / ct["p99_us"]) if ct and ct["p99_us"] > 0 else None
            out[str(rate)] = r
    return out


# --- lockstep: the Table 1 mission ----------------------------------------------------------------------------
def _lockstep_once(controller: str, sim_s: float, workdir: Path, cpu: int | None) -> dict:
    from gcs.client import VehicleClient
    from gcs.missions import load_mission, table1_path
    from gcs.missions.model import Home
    from pymavlink import mavutil
    mavlink = mavutil.mavlink

    plant_port, gcs_port = _free_port(), _free_port()
    pj = workdir / f"lockstep-{controller}.json"
    fw_args = [PY, "-m", "firmware_py", "--sim", f"udpout:127.0.0.1:{plant_port}", "--gcs",
               f"udpout:127.0.0.1:{gcs_port}", "--controller", controller, "--perf-json", str(pj)]
    plant_args = [PY, "-m", "sitl", "--listen", f"udpin:127.0.0.1:{plant_port}", "--max-time", str(sim_s),
                  "--quiet"]
    if cpu is not None:                    # a lockstep pair on one CPU: each wake-up of the other side is cheap
        fw_args += ["--cpu", str(cpu)]
        plant_args += ["--cpu", str(cpu)]
    gcs = VehicleClient(f"udpin:127.0.0.1:{gcs_port}")
    fw = _Child(fw_args, workdir, f"fw-{controller}")
    plant = None
    try:
        gcs.wait_heartbeat(timeout_s=30)
        mission = load_mission(table1_path())
        gcs.upload_mission(mission, mission.home or Home(38.40, -9.30))
        gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, FORCE_ARM)
        gcs.set_mode("AUTO")
        gcs.close()                        # telemetry at 50x would only queue up in a socket nobody reads
        plant = _Child(plant_args, workdir, f"sitl-{controller}")
        plant.popen.wait(sim_s + 120)
    finally:
        gcs.close()
        if plant is not None:
            plant.stop()
        fw.stop()
    d = json.loads(pj.read_text())
    span = d["last_tick_wall_s"] - d["first_tick_wall_s"]
    p = d["plant"]
    plant_msgs = p["odometry"] + p["heartbeat"] + p["other"] + p["sent"]
    return {"realtime_factor": d["realtime_factor"], "latency_p50_us": d["latency_p50_us"],
            "latency_p99_us": d["latency_p99_us"], "gc_collections": d["gc_collections"],
            "rss_growth_kib": d["rss_growth_kib"], "ticks": d["ticks"], "sim_s": d["last_tick_t_s"],
            "plant_link_msgs_per_s": plant_msgs / span if span > 0 else 0.0,
            "gcs_link_msgs_per_s": d["gcs"]["tx_msgs"] / span if span > 0 else 0.0,
            "control_avg_us": d["tasks"][0]["avg_us"], "gcs_link_avg_us": d["tasks"][1]["avg_us"]}


def lockstep_part(sim_s: float = 600.0, workdir: Path | None = None) -> dict:
    """Table 1 in lockstep for PID and LQR (``sim_s`` simulated seconds each; 600 s = the 10-minute mission).

    Plant and firmware share one CPU, the idlest at the start (a lockstep pair spends its time waking the other
    side, which is cheapest on one CPU); one more PID run with both left to the kernel's scheduler is reported as
    ``realtime_factor_unpinned`` (on a host whose other load comes and goes either can win).
    """
    runs = {}
    with tempfile.TemporaryDirectory(prefix="fwbench-") as tmp:
        wd = Path(workdir or tmp)
        cpu = idlest_cpu(0.5)
        for ctl in ("pid", "lqr"):
            runs[ctl] = _lockstep_once(ctl, sim_s, wd, cpu)
        free = _lockstep_once("pid", sim_s, wd, None)
    return {"realtime_factor": {c: r["realtime_factor"] for c, r in runs.items()},
            "realtime_factor_unpinned": free["realtime_factor"], "cpu": cpu,
            "latency_p50_us": max(r["latency_p50_us"] for r in runs.values()),
            "latency_p99_us": max(r["latency_p99_us"] for r in runs.values()),
            "gc_collections": sum(r["gc_collections"] for r in runs.values()),
            "rss_growth_kib": max(r["rss_growth_kib"] for r in runs.values()),
            "sim_s": sim_s, "runs": runs}


def plant_part(seconds: float = 2.0) -> dict:
    from sitl.bench import rk4_steps_per_s
    return {"plant_rk4_steps_per_s": rk4_steps_per_s(seconds)}


# --- targets --------------------------------------------------------------------------------------------------
def targets(res: dict) -> list[tuple[str, bool | None, str]]:
    """(target, met (None: not measured), figure) for each issue-6 process target found in ``res`` (the control
    step's targets are ``bench.core_targets``)."""
    out = []
    loop = res.get("loop", {})
    r = loop.get("100")
    if r:
        ct = r["cyclictest_p99_us"]
        out.append(("100 Hz: p99 wake-up <= cyclictest p99", None if ct is None else r["wake_p99_us"] <= ct,
                    f"{r['wake_p99_us']:.1f} us vs " + ("no cyclictest" if ct is None else f"{ct:.0f} us")))
        ctm = r["cyclictest"]
        # judged only on a run as long as the target says (not on --quick); shorter: not measured
        long_enough = r["seconds"] >= 0.95 * LOOP_SECONDS[100]
        out.append((f"100 Hz: 0 missed deadlines in {LOOP_SECONDS[100]:.0f} s",
                    r["missed"] == 0 if long_enough else None,
                    f"{r['missed']} missed of {r['ticks'] + r['missed']} in {r['seconds']:.0f} s"
                    + (f" (cyclictest: {ctm['missed']} of {ctm['samples'] + ctm['missed']})" if ctm else "")))
    r = loop.get("1000")
    if r:
        ctm = r["cyclictest"]
        ct_text = ""
        if ctm:
            ct_text = f" (cyclictest: {100 * ctm['missed'] / (ctm['samples'] + ctm['missed']):.3f} %)"
        out.append(("1 kHz: <= 0.1 % missed deadlines", r["missed_fraction"] <= 0.001,
                    f"{100 * r['missed_fraction']:.3f} % ({r['missed']} of {r['ticks'] + r['missed']})" + ct_text))
    ls = res.get("lockstep")
    if ls:
        out.append((f"lockstep mission ({ls['sim_s']:.0f} s simulated): 0 garbage collections",
                    ls["gc_collections"] == 0, f"{ls['gc_collections']}"))
        out.append(("lockstep mission: RSS growth < 1 MiB", ls["rss_growth_kib"] < 1024,
                    f"{ls['rss_growth_kib']} KiB"))
        for ctl, rtf in ls["realtime_factor"].items():
            out.append((f"lockstep Table 1 at 50 Hz, {ctl.upper()}: >= 50x real time", rtf >= 50.0, f"{rtf:.1f}x"))
    return out


def format_table(res: dict) -> str:
    lines = []
    loop = res.get("loop")
    if loop:
        lines.append(f"{'loop':<8}{'p50_us':>9}{'p99_us':>9}{'p99.9_us':>10}{'max_us':>10}{'missed':>8}"
                     f"{'ticks':>8}{'overrun':>8}{'cpu_%':>7}{'gc':>4}{'rss_kib':>8}{'lead_us':>8}{'ct_p99':>8}"
                     f"{'ratio':>7}")
        for rate, r in loop.items():
            ct = r["cyclictest_p99_us"]
            lines.append(f"{rate + ' Hz':<8}{r['wake_p50_us']:>9.1f}{r['wake_p99_us']:>9.1f}{r['wake_p999_us']:>10.1f}"
                         f"{r['wake_max_us']:>10.1f}{r['missed']:>8}{r['ticks']:>8}{r['overruns']:>8}"
                         f"{r['cpu_percent']:>7.1f}"
                         f"{r['gc_collections']:>4}{r['rss_growth_kib']:>8}{r['spin_lead_us']:>8.0f}"
                         + (f"{ct:>8.0f}{r['p99_ratio']:>7.2f}" if ct is not None else f"{'absent':>8}{'-':>7}"))
    ls = res.get("lockstep")
    if ls:
        for ctl, r in ls["runs"].items():
            lines.append(f"lockstep {ctl}: {r['realtime_factor']:.1f}x real time over {r['sim_s']:.0f} s, latency "
                         f"p50 {r['latency_p50_us']:.0f} us p99 {r['latency_p99_us']:.0f} us, {r['gc_collections']} gc, "
                         f"RSS +{r['rss_growth_kib']} KiB, plant link {r['plant_link_msgs_per_s']:.0f} msg/s, "
                         f"GCS link {r['gcs_link_msgs_per_s']:.0f} msg/s")
        lines.append(f"lockstep pid, plant and firmware not pinned: {ls['realtime_factor_unpinned']:.1f}x "
                     f"(the runs above share CPU {ls['cpu']})")
    if "plant_rk4_steps_per_s" in res:
        lines.append(f"plant RK4: {res['plant_rk4_steps_per_s']:.0f} steps/s")
    for name, met, fig in targets(res):
        lines.append(f"[{'met' if met else 'short' if met is False else 'n/a'}] {name}: {fig}")
    return "\n".join(lines)


def run_parts(parts=("loop", "lockstep", "plant"), quick: bool = False, rates=RATES,
              params: tuple[str, ...] = ()) -> dict:
    """Run the named parts; ``quick`` runs each briefly (a smoke check of a few seconds); ``rates`` and
    ``params`` (firmware ``--param NAME=VALUE``) apply to the loop part."""
    res: dict = {}
    if "loop" in parts:
        res["loop"] = loop_part(loop_plan(quick, rates), params=tuple(params))
    if "lockstep" in parts:
        res["lockstep"] = lockstep_part(sim_s=60.0 if quick else 600.0)
    if "plant" in parts:
        res.update(plant_part(0.5 if quick else 2.0))
    return res


def main(argv: list[str] | None = None) -> int:
    ap = Parser(prog="python -m firmware_py.bench_loop")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--quick", action="store_true", help="every part briefly (a few seconds each)")
    ap.add_argument("--part", action="append", choices=("loop", "lockstep", "plant"),
                    help="run only this part (repeatable)")
    ap.add_argument("--rate", action="append", type=int, choices=RATES,
                    help="loop part: only this rate, Hz (repeatable; default all)")
    ap.add_argument("--param", action="append", metavar="NAME=VALUE", default=[],
                    help="loop part: a firmware parameter for every run (repeatable), e.g. LOOP_SPIN_MAX_US=0")
    args = parse(ap, argv)
    from firmware_py.runtime.main import _param_assignments
    try:
        _param_assignments(args.param)
    except UsageError as e:
        raise SystemExit(fail(ap.prog, e)) from None
    res = run_parts(tuple(args.part or ("loop", "lockstep", "plant")), quick=args.quick,
                    rates=tuple(args.rate or RATES), params=tuple(args.param))
    if args.json:
        res["targets"] = [{"target": n, "met": m, "figure": f} for n, m, f in targets(res)]
        print(json.dumps(res, indent=1))
    else:
        print(format_table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
