"""Every argument of ``auv-sim`` and ``auv-gcs`` is checked before any process starts or any packet is sent: one
line naming what is wrong, exit 2, no traceback, nothing written. Also: a .plan with a misspelt key, ``auv-gcs
plot`` of a log without positions, and a flight's result and its reason agree with the summary's checks."""
from __future__ import annotations

import json
import subprocess

import pytest

pytestmark = pytest.mark.e2e

from tests.conftest import PYTHON, free_udp_port


def _run(*args: str, cwd=None, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([PYTHON, *args], capture_output=True, text=True, timeout=timeout_s, cwd=cwd)


def _one_line(r: subprocess.CompletedProcess, code: int = 2) -> str:
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    return lines[0]


@pytest.mark.parametrize("args, message", [
    (["--param", "NOPE=1"], "auv-sim: error: --param: unknown parameter 'NOPE'"),
    (["--param", "ALLOC_BETA=99"], "auv-sim: error: --param: ALLOC_BETA: value 99 is out of range [0, 10]"),
    (["--rate", "100000"], "auv-sim: error: --rate: LOOP_RATE: value 100000 is out of range [1, 1000] Hz"),
    (["--rate", "30"], "auv-sim: error: --rate 30: the control period must be a whole number of microseconds"),
    (["--timeout", "0"], "auv-sim: error: --timeout must be a positive number of seconds, not 0.0"),
    (["--heartbeat-timeout", "0"], "auv-sim: error: --heartbeat-timeout must be a positive number of seconds"),
    (["--heading-deg", "nan"], "auv-sim: error: --heading-deg must be finite, not nan"),
    (["--cpu", "-1"], "auv-sim: error: --cpu -1: must be a CPU index >= 0"),
    (["--no-mission", "--param-store", "/nonexistent/p.toml"], "auv-sim: error: --param-store /nonexistent/p.toml: "),
])
def test_auv_sim_bad_arguments_before_any_process(tmp_path, args, message):
    out = tmp_path / "run"
    r = _run("-m", "gcs.sim", *args, "--out", str(out))
    assert _one_line(r).startswith(message), r.stderr
    assert "started sitl" not in r.stdout          # no child was started
    assert not out.exists()                        # nothing written


def test_auv_gcs_download_to_a_missing_directory(tmp_path):
    r = _run("-m", "gcs", "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "download", "/nonexistent/x.plan")
    assert _one_line(r) == "auv-gcs: error: /nonexistent/x.plan: cannot write: no directory /nonexistent"


@pytest.mark.parametrize("url", ["foo:bar", "udpin:127.0.0.1:abc", "udpin:localhost", "udpin:127.0.0.1:99999"])
def test_auv_gcs_bad_connection_string(tmp_path, url):
    tlog = tmp_path / "s.tlog"
    r = _run("-m", "gcs", "--connect", url, "--tlog", str(tlog), "arm")
    line = _one_line(r)
    assert line.startswith(f"auv-gcs: error: --connect: {url!r} ") and "invalid literal" not in line, line
    assert not tlog.exists()


def _table1_plan(tmp_path, old: str, new: str):
    from gcs.missions import load_mission, save_mission, table1_path
    good = tmp_path / "t1.plan"
    save_mission(load_mission(table1_path()), good)
    bad = tmp_path / "bad.plan"
    text = good.read_text()
    assert old in text
    bad.write_text(text.replace(old, new, 1))
    return bad


@pytest.mark.parametrize("old, new, field", [
    ("plannedHomePosition", "plannedHomePositon", "mission.plannedHomePositon: unknown key (misspelt "
                                                  "plannedHomePosition?)"),
    ('"autoContinue"', '"autoContinu"', "mission.items[0].autoContinu: unknown key (misspelt autoContinue?)"),
])
def test_a_plan_with_a_misspelt_key_is_refused_naming_it(tmp_path, old, new, field):
    bad = _table1_plan(tmp_path, old, new)
    r = _run("-m", "gcs", "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "upload", str(bad))
    line = _one_line(r)
    assert line.startswith(f"auv-gcs: error: {bad}:") and line.endswith(field), line
    r = _run("-m", "gcs.sim", "--mission", str(bad), "--out", str(tmp_path / "run"))
    assert _one_line(r).endswith(field)


def test_a_plan_with_a_key_of_a_newer_ground_station_is_read(tmp_path):
    from gcs.missions import load_mission
    odd = _table1_plan(tmp_path, '"cruiseSpeed"', '"terrainFollowingMode": 0, "cruiseSpeed"')
    assert len(load_mission(odd).items) == 4          # Table 1


def test_plot_of_a_log_without_positions_is_an_error(tmp_path):
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    png = tmp_path / "fig.png"
    r = _run("-m", "gcs", "plot", str(empty), "--out", str(png))
    assert _one_line(r) == (f"auv-gcs: error: {empty}: no position samples (LOCAL_POSITION_NED) to plot: an empty "
                            f"or cut log, or one of another vehicle's link")
    assert not png.exists()


def test_summary_judges_the_station_keeping_asked_for():
    """``auv-sim --station-keep 1`` flew 1 s and said ok, then FAIL: the check wanted the paper's 60 s."""
    from gcs.summary import Flight, summarize
    import numpy as np
    t = np.arange(0.0, 12.0, 0.1)
    fl = Flight(path="x.tlog", t=t, t_wall=t, pos=np.zeros((len(t), 3)), waypoints=[(0.0, 0.0, 0.0, 0.0, 0.0)],
                start_s=0.0, reached=[(1, 10.0)], end_s=float(t[-1]), params={"VEH_LENGTH": 2.4},
                thrust_t=t, thrust_n=np.full((len(t), 4), 10.0), pitch_t=t, pitch_deg=np.zeros(len(t)))
    assert summarize(fl)["checks"]["station_keeping"] is False            # the paper's 60 s
    s = summarize(fl, station_keep_s=1.0)
    assert s["checks"]["station_keeping"] is True
    assert s["station_keeping"]["required_s"] == 1.0
    short = summarize(fl, station_keep_s=5.0)
    assert short["checks"]["station_keeping"] is False
    from gcs.sim import _unmet                 # what auv-sim prints on the run's line and why the table says FAIL
    assert _unmet(short) == "checks not met: station_keeping (1.9 s of 5 s, within 0.00 m of 5.80 m)"
    assert _unmet(s) == ""


def test_a_short_station_keeping_run_is_ok_in_its_result_and_its_table(tmp_path):
    mission = tmp_path / "tiny.csv"
    mission.write_text("x,y,z\n8,0,1\n")
    out = tmp_path / "run"
    r = _run("-m", "gcs.sim", "--mission", str(mission), "--controller", "pid", "--no-beta-compare",
             "--station-keep", "1", "--quiet", "--out", str(out), timeout_s=180)
    assert r.returncode == 0, (r.stdout, r.stderr)
    assert "[pid] ok: mission complete" in r.stdout
    row = next(ln for ln in r.stdout.splitlines() if ln.startswith("pid "))
    assert row.split()[1] == "ok", r.stdout
    s = json.loads((out / "summary.json").read_text())["pid"]
    assert s["ok"] and all(s["checks"].values()), s["checks"]
