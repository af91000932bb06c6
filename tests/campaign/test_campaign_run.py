"""Campaign execution: the same spec gives byte-identical runs.csv and the same summary.json figures in one process,
on a pool of 2 worker processes and on a real Dask LocalCluster; a campaign killed after some batches and resumed
ends with the files of an uninterrupted one; a run that raises or hangs is a failed row with its error.

The flights are short (random 2-waypoint missions, 5 s of station keeping) so the file stays well under 30 s."""
from __future__ import annotations

import json
import signal
import time

import pytest

from gcs.campaign.__main__ import main, run_campaign
from gcs.campaign.spec import load_spec
from tests.conftest import PYTHON

SPEC = """
name = "tiny"
runs = 3
seed = 11
controllers = "both"
station_keep_s = 2.0
batch_runs = 1
[[group]]
name = "beta"
[[group]]
name = "beta0"
params = { ALLOC_BETA = 0.0 }
[missions]
files = ["table1"]
random_share = 1.0
[missions.random]
waypoints = [2, 2]
leg_m = [6.0, 9.0]
depth_m = [1.0, 3.0]
turn_deg = [20.0, 60.0]
[vehicle]
added_mass = { dist = "uniform", rel = 0.2 }
damping = { dist = "normal", rel = 0.1, trunc = 2.0 }
[current]
speed_m_s = { dist = "uniform", low = 0.0, high = 0.3 }
direction_deg = { dist = "uniform", low = 0.0, high = 360.0 }
gm_sigma_m_s = 0.03
gm_tau_s = 20.0
[thrusters]
lag_s = { dist = "uniform", low = 0.0, high = 0.3 }
degraded_efficiency = { dist = "uniform", low = 0.6, high = 1.0 }
fail_probability = 0.5
fail_time_s = { dist = "uniform", low = 5.0, high = 30.0 }
[initial]
heading_deg = { dist = "uniform", low = -30.0, high = 30.0 }
[report]
x = "current.speed_m_s"
"""


def _figures(out) -> dict:
    s = json.loads((out / "summary.json").read_text())
    s.pop("execution")
    return s


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("spec") / "tiny.toml"
    p.write_text(SPEC)
    return p


@pytest.fixture(scope="module")
def reference(spec_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    run_campaign(load_spec(str(spec_file)), out, workers=1, plots=True)
    return out


def test_one_process_writes_the_public_files(reference):
    lines = (reference / "runs.csv").read_text().splitlines()
    head = lines[0].split(",")
    assert head[:9] == ["run", "controller", "seed", "success", "reason", "mission_time_s", "cross_track_rms_m",
                        "depth_rms_m", "energy_j"]
    assert "current.speed_m_s" in head and "thrusters.fail_thruster" in head and "vehicle.X_udot" in head
    rows = [dict(zip(head, ln.split(","))) for ln in lines[1:]]
    assert len(rows) == 3 * 4 and [int(r["run"]) for r in rows] == sorted(int(r["run"]) for r in rows)
    # common random numbers: run k of every label flies the same world
    for k in range(3):
        worlds = {tuple(v for c, v in r.items() if c.startswith(("vehicle.", "current.", "thrusters.", "initial."))
                        or c in ("seed", "mission")) for r in rows if r["run"] == str(k)}
        assert len(worlds) == 1
    assert any(r["success"] == "1" for r in rows)
    s = json.loads((reference / "summary.json").read_text())
    for lab in ("pid", "lqr", "pid_beta0", "lqr_beta0"):
        e = s["controllers"][lab]
        assert e["runs"] == 3 and 0.0 <= e["success_rate"] <= 1.0
        lo, hi = e["success_ci95"]
        assert lo <= e["success_rate"] <= hi
        assert set(e["mission_time_s"]) == {"p50", "p95"}
    assert set(s["pid_vs_lqr"]) == {"beta", "beta0"} and set(s["beta_effect"]) == {"pid", "lqr"}
    for png in ("mission_time_ecdf.png", "success_vs_current_speed_m_s.png", "tracks.png"):
        assert (reference / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_two_workers_and_a_dask_local_cluster_give_identical_files(spec_file, reference, tmp_path, spawn):
    pytest.importorskip("distributed")
    spec = load_spec(str(spec_file))
    run_campaign(spec, tmp_path / "pool", workers=2, plots=False)
    # the Dask campaign as its users start it, in a process of its own: a LocalCluster's client threads outlive
    # their cluster for a while, and in this process they would be there for every later test
    p = spawn([PYTHON, "-m", "gcs.campaign", "run", str(spec_file), "--workers", "2", "--dask", "local",
               "--out", str(tmp_path / "dask"), "--quiet", "--no-plots"], name="campaign-dask")
    assert p.popen.wait(240) == 0, p.output()
    ref = (reference / "runs.csv").read_bytes()
    assert (tmp_path / "pool" / "runs.csv").read_bytes() == ref
    assert (tmp_path / "dask" / "runs.csv").read_bytes() == ref
    assert _figures(tmp_path / "pool") == _figures(reference) == _figures(tmp_path / "dask")
    assert json.loads((tmp_path / "dask" / "summary.json").read_text())["execution"]["backend"] == "dask"


def test_killed_and_resumed_equals_uninterrupted(spec_file, reference, tmp_path, spawn, capsys):
    out = tmp_path / "killed"
    p = spawn([PYTHON, "-m", "gcs.campaign", "run", str(spec_file), "--workers", "1", "--out", str(out), "--quiet"],
              name="campaign")
    end = time.monotonic() + 60
    while len(list((out / "batches").glob("b*.json"))) < 3 and time.monotonic() < end and p.alive():
        time.sleep(0.02)
    p.popen.send_signal(signal.SIGKILL)
    p.popen.wait(5)
    done = len(list((out / "batches").glob("b*.json")))
    assert 3 <= done < 12, done                     # killed part-way
    assert not (out / "runs.csv").exists()
    # without --resume the directory is refused; with it only the missing batches are flown
    assert main(["run", str(spec_file), "--out", str(out), "--quiet"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["run", str(spec_file), "--out", str(out), "--quiet", "--resume", "--no-plots"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["execution"]["resumed_batches"] == done and s["execution"]["flown_batches"] == 12 - done
    assert (out / "runs.csv").read_bytes() == (reference / "runs.csv").read_bytes()
    assert _figures(out) == _figures(reference)


def test_a_run_that_raises_or_hangs_is_a_failed_row(tmp_path):
    bad = SPEC.replace("runs = 3", "runs = 2").replace(
        'added_mass = { dist = "uniform", rel = 0.2 }',
        'X_udot = { dist = "choice", values = [-34.5, 900.0] }\nY_vdot = { dist = "choice", values = [-360.0, 500.0] }')
    p = tmp_path / "bad.toml"
    p.write_text(bad)
    spec = load_spec(str(p))
    s = run_campaign(spec, tmp_path / "o", workers=1, plots=False)
    rows = (tmp_path / "o" / "runs.csv").read_text().splitlines()[1:]
    errors = [r for r in rows if ",error: VehicleFileError" in r]
    assert errors and all(",0,error: " in r for r in errors)
    assert s["controllers"]["pid"]["runs"] == 2 and s["controllers"]["pid"]["failures"].get("error")
    # a flight over its wall-time limit ends as a hang
    slow = SPEC.replace("runs = 3", "runs = 1").replace("batch_runs = 1", "batch_runs = 1\nwall_limit_s = 0.001")
    p.write_text(slow)
    run_campaign(load_spec(str(p)), tmp_path / "h", workers=1, plots=False)
    rows = (tmp_path / "h" / "runs.csv").read_text().splitlines()[1:]
    assert rows and all(",0,hang: wall-time limit," in r for r in rows), rows[:1]
