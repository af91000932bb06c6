"""Two ``auv-sim`` runs of the same command judge the same flight: every figure of ``summary.json`` that is not
wall time (waypoint times, misses, depth errors, station keeping, thrust and pitch extremes, overshoot) is
equal, as the lockstep design promises."""
from __future__ import annotations

import json

import pytest

from tests.conftest import PYTHON, Proc

pytestmark = pytest.mark.e2e
WALL = ("loop", "wall_s")              # wall-clock figures: machine speed, not the flight


def _summary(tmp_path, name: str) -> dict:
    out = tmp_path / name
    p = Proc([PYTHON, "-m", "gcs.sim", "--out", str(out), "--controller", "pid", "--no-beta-compare", "--quiet"],
             tmp_path / f"{name}.log")
    try:
        assert p.popen.wait(600) == 0, p.output()
    finally:
        p.stop()
    run = json.loads((out / "summary.json").read_text())["pid"]
    return {k: v for k, v in run.items() if k not in WALL}


def test_two_runs_give_the_same_figures(tmp_path):
    a = _summary(tmp_path, "a")
    b = _summary(tmp_path, "b")
    assert a["ok"] and a["waypoints"] and a["min_thrust_n"] < 0.0
    assert a == b
