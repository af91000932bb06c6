"""The core benchmark: its plain numpy step is the same step, and the command prints the documented figures."""
from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from firmware_py.bench.suite import PlainNumpyCore, _make, fly
from firmware_py.flight.core import AutopilotCore
from tests.conftest import PYTHON, REPO


@pytest.mark.parametrize("controller", ["pid", "lqr"])
def test_plain_numpy_step_flies_the_same_trajectory_as_the_core(controller):
    core, plain = _make(AutopilotCore, controller), _make(PlainNumpyCore, controller)
    a, b = [], []
    n_core = fly(core, 6000, record=a)
    n_plain = fly(plain, 6000, record=b)
    assert n_core == n_plain >= 2                        # two waypoint switches in 120 s
    assert np.abs(np.array(a) - np.array(b)).max() < 1e-9


def test_bench_core_json_prints_the_figures():
    r = subprocess.run([PYTHON, "-m", "firmware_py.bench", "--core", "--json", "--steps", "1000"], cwd=REPO,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    for key in ("pid_step_us_median", "pid_step_us_p99", "lqr_step_us_median", "lqr_step_us_p99",
                "plain_numpy_step_us_median", "plain_numpy_step_us_p99", "alloc_bytes_per_step"):
        assert isinstance(res[key], (int, float)) and res[key] >= 0, key
    assert res["pid_step_us_median"] > 0 and res["pid_step_us_p99"] >= res["pid_step_us_median"]
    assert res["steps"] == 1000 and res["alloc_bytes_per_step"] == 0
    assert res["plain_numpy_pid_alloc_peak_bytes"] > 0       # the plain version does allocate
    assert {t["target"] for t in res["core_targets"]} >= {"0 bytes allocated per step"}
    assert res["core"]["pid_step_us_median"] == res["pid_step_us_median"]     # also under "core" (issue 6)
    assert res["core"]["alloc_bytes_per_step"] == 0
    assert {t["target"] for t in res["targets"]} >= {"0 bytes allocated per step"}
    # the navigation filter's step (firmware_py/bench/nav.py)
    assert res["ekf_step_us_median"] > 0 and res["ekf_step_us_p99"] >= res["ekf_step_us_median"]
    assert res["ekf_alloc_bytes_per_step"] == 0 and res["core"]["ekf_step_us_median"] == res["ekf_step_us_median"]
    assert {t["target"] for t in res["targets"]} >= {"ekf step median <= 50 us", "ekf 0 bytes allocated per step"}


def test_bench_refuses_bad_arguments_in_one_line():
    for args in (["--steps", "10"], ["--nope"], ["--steps", "x"]):
        r = subprocess.run([PYTHON, "-m", "firmware_py.bench", "--core", *args], cwd=REPO,
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and r.stdout == "" and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)
