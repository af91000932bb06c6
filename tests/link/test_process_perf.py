"""Task budgets of the real firmware process are checked against the task's own work, not against wall time.

In lockstep with plant and autopilot on one CPU, the reply's sendto wakes the plant, which preempts the autopilot
inside the call; whatever else is runnable on that CPU may run before the autopilot gets it back. A third process
spinning on the same CPU makes that happen often: the state-to-command latency (wall clock) shows it, the control
task's overruns must not (it needs about 50 us of CPU per tick against a budget of 2 ms).
"""
from __future__ import annotations

import json
import os

import pytest

from tests.conftest import PYTHON, free_udp_port
from tests.fwproc import firmware_args, sitl_args

pytestmark = pytest.mark.timing

RUN_S = 3.0


def test_preemption_by_the_plant_and_others_is_no_control_overrun(spawn, tmp_path):
    cpu = sorted(os.sched_getaffinity(0))[-1]
    plant_port, gcs_port = free_udp_port(), free_udp_port()
    report = tmp_path / "perf.json"
    hog = spawn([PYTHON, "-c", f"import os, time\nos.sched_setaffinity(0, {{{cpu}}})\n"
                               f"end = time.monotonic() + {RUN_S + 10.0}\nwhile time.monotonic() < end: pass"],
                name="hog")
    fw = spawn(firmware_args(plant_port, gcs_port, "--cpu", str(cpu), "--duration", str(RUN_S), "--arm",
                             "--mode", "POSHOLD", "--perf-json", str(report)), name="fw")
    plant = spawn(sitl_args(plant_port, "--cpu", str(cpu), "--quiet"), name="sitl")
    assert fw.popen.wait(RUN_S + 30) == 0, fw.output()
    assert plant.alive() and hog.alive()
    d = json.loads(report.read_text())
    tasks = {t["name"]: t for t in d["tasks"]}
    control = tasks["control"]
    assert d["task_clock"] == "thread_cpu"
    assert control["runs"] == d["ticks"] > 500
    # the premise: the autopilot really was held off the CPU for longer than the control budget, more than once
    assert d["latency_max_us"] > control["budget_us"], d["latency_max_us"]
    assert d["latency_n"] > 500
    # the claim: none of that is billed to the control task (a genuine overrun, 2 ms of CPU for one core step,
    # would be a bug worth the failure)
    assert control["overruns"] <= d["ticks"] // 1000, control
    assert control["avg_us"] < 500.0, control
    assert tasks["gcs_link"]["overruns"] <= d["ticks"] // 1000, tasks["gcs_link"]
