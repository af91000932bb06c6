"""Timing of the real firmware process (marked ``timing``: wall-clock bounds loose enough for a noisy CI machine).

- wall-clock mode at 50 Hz for 10 s against the real-time plant: no drift (every tick within one period of
  t0 + k T, and as many deadlines as the wall time holds), no burst after an injected stall (the process is
  stopped for 150 ms: a slip is counted, no catch-up ticks, the grid kept), p99 wake-up lateness < 2 ms (or,
  on a host that delays even cyclictest more than that, no worse than a cyclictest running beside it on the
  same CPU at the same period and a lower priority: twice its p99, or its maximum);
- a lockstep mission: no garbage collection at all, and the resident set does not grow.
"""
from __future__ import annotations

import json
import os
import signal
import time

import pytest

from pymavlink import mavutil

from firmware_py.bench.loop import cyclictest_args, parse_cyclictest
from gcs.client import VehicleClient
from gcs.missions import load_mission, table1_path
from gcs.missions.model import Home
from tests.conftest import free_udp_port, wait_until
from tests.fwproc import firmware_args, sitl_args

mavlink = mavutil.mavlink
pytestmark = pytest.mark.timing

RATE_HZ = 50
T = 1.0 / RATE_HZ
RUN_S = 10.0
STALL_S = 0.15


def test_wall_clock_loop_no_drift_no_burst_after_stall(spawn, tmp_path):
    sim_port, gcs_port = free_udp_port(), free_udp_port()
    report = tmp_path / "perf.json"
    cpu = sorted(os.sched_getaffinity(0))[-1]
    plant = spawn(sitl_args(sim_port, "--realtime", "--quiet"), name="sitl")
    fw = spawn(firmware_args(sim_port, gcs_port, "--realtime", "--rate", str(RATE_HZ), "--arm", "--mode",
                             "POSHOLD", "--fifo", "--cpu", str(cpu), "--duration", str(RUN_S),
                             "--perf-json", str(report)), name="fw")
    assert wait_until(lambda: "plant link up" in fw.output(), 20), fw.output()
    t_up = time.monotonic()
    # the yardstick, in the same seconds on the same CPU: cyclictest at the loop's own period (so that a host
    # pause hits as large a share of its samples as of the ticks), one priority step below the loop (so that it
    # never delays the loop; the loop's busy time shows in it as a few hundred us at most)
    ct_args = cyclictest_args(int(T * 1e6), RUN_S - 3.0, cpu, priority=40)
    ct = spawn(ct_args, name="cyclictest") if ct_args else None
    # stop the whole process for 150 ms (7.5 periods), about halfway through its run (a point in time, not an
    # event: sleeping is the way to get there)
    time.sleep(max(0.0, t_up + RUN_S / 2 - 1.0 - time.monotonic()))
    assert fw.alive(), fw.output()
    os.kill(fw.pid, signal.SIGSTOP)
    t_stop = time.monotonic()
    while time.monotonic() - t_stop < STALL_S:     # the stall is the thing under test: it must last this long
        time.sleep(0.01)
    os.kill(fw.pid, signal.SIGCONT)
    t_cont = time.monotonic()
    assert fw.popen.wait(RUN_S + 20) == 0, fw.output()
    assert plant.alive()
    d = json.loads(report.read_text())
    t0, period = d["t0_wall_s"], d["period_s"]
    assert period == pytest.approx(T)
    log = d["tick_log"]
    assert len(log) == d["ticks"] and d["ticks"] > 0.9 * RUN_S * RATE_HZ - 10

    # no drift: tick k wakes within one period after t0 + k T, for the whole run
    late = [w - (t0 + k * T) for k, w in log]
    assert min(late) >= 0.0 and max(late) < T, (min(late), max(late))
    # and the grid is the wall clock's: the last deadline index matches the wall time elapsed
    k_last, w_last = log[-1]
    assert k_last == int((w_last - t0) / T)
    assert d["ticks"] + d["missed"] == k_last + 1

    # the stall: a gap of at least 7 deadlines right where the process was stopped, counted as one slip
    gaps = [(b[0] - a[0], a[1], b[1]) for a, b in zip(log, log[1:])]
    stall = [g for g in gaps if g[0] >= int(STALL_S / T)]
    assert stall and any(t_stop - 0.05 <= g[1] and g[2] <= t_cont + 0.05 for g in stall), stall
    assert d["slips"] >= 1              # this one at least (a host that steals CPU time adds its own)
    assert d["missed"] >= int(STALL_S / T) - 1
    # no burst: no window of 3 periods holds more than 4 ticks (3 on time and one late from before); a loop that
    # caught up after the stall would fire 7 ticks at once
    walls = [w for _, w in log]
    j = 0
    crowd = 0
    for i, w in enumerate(walls):
        while walls[j] < w - 3 * T:
            j += 1
        crowd = max(crowd, i - j + 1)
    assert crowd <= 4, crowd
    # wake-up lateness: < 2 ms, unless the machine itself could not wake a C program that fast in those seconds
    # (a host that steals its guests' CPUs): then no worse than cyclictest beside it (twice its p99, or its max)
    bound = 2000.0
    ref = None
    if ct is not None:
        assert ct.popen.wait(30) == 0
        ref = parse_cyclictest(ct.log_path.read_text(), int(T * 1e6))
        bound = max(bound, 2.0 * ref["p99_us"], ref["max_us"])
    assert d["wake_p99_us"] < bound, (d["wake_p99_us"], ref and {k: ref[k] for k in ("p50_us", "p99_us", "max_us")})
    assert d["gc_collections"] == 0
    # the spin lead adapted within its bounds: at least LOOP_SPIN_US, at most LOOP_SPIN_MAX_US (below T/2 here)
    spin = d["spin"]
    assert spin["adaptive"] and spin["floor_us"] == 250.0 and spin["cap_us"] == 2000.0
    assert 250.0 <= spin["lead_us"] <= spin["lead_max_us"] <= 2000.0


def test_lockstep_mission_without_garbage_collection(spawn, tmp_path):
    plant_port, gcs_port = free_udp_port(), free_udp_port()
    report = tmp_path / "perf.json"
    gcs = VehicleClient(f"udpin:127.0.0.1:{gcs_port}")
    try:
        fw = spawn(firmware_args(plant_port, gcs_port, "--perf-json", str(report)), name="fw")
        gcs.wait_heartbeat(timeout_s=20)
        mission = load_mission(table1_path())
        gcs.upload_mission(mission, mission.home or Home(38.40, -9.30))
        gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 21196.0)
        gcs.set_mode("AUTO")
        plant = spawn(sitl_args(plant_port, "--max-time", "60", "--quiet"), name="sitl")
        while plant.alive():
            gcs.pump(0.05)               # the ground station keeps listening (and sending its heartbeat)
        assert plant.popen.wait(5) == 0
        assert fw.stop() == 0
    finally:
        gcs.close()
    d = json.loads(report.read_text())
    assert d["ticks"] == 60 * 50 + 1
    assert d["gc_collections"] == 0
    assert d["rss_growth_kib"] < 1024
    assert d["plant"]["bad"] == 0
