"""python -m firmware_py.design as a real process: --json keys, --report table and PNGs, the gains file it
writes (and the shipped one), --from-sitl, and one-line errors with exit code 2."""
from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib

import control
import numpy as np
import pytest

from firmware_py import design
from firmware_py.design.__main__ import main
from firmware_py.design.pid import LOOPS, PAPER_PHASE_MARGIN_DEG, LoopSpec
from firmware_py.config.gains import default_gains_path, load_gains

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run_cli(*args, cwd=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "firmware_py.design", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("design")
    p = run_cli("--json", "--report", "--plots", str(d / "plots"), "--out", str(d / "gains.toml"), cwd=d)
    assert p.returncode == 0, p.stderr
    return {"dir": d, "doc": json.loads(p.stdout), "stderr": p.stderr}


def test_json_has_the_public_keys(paper_run):
    doc = paper_run["doc"]
    assert doc["source"] == "paper" and doc["acceptance"] == {"passed": True, "failures": []}
    for loop in LOOPS:
        e = doc["pid"][loop]
        for k in ("kp", "ki", "kd", "phase_margin_deg", "ms", "crossover_rad_s"):
            assert isinstance(e[k], float) and math.isfinite(e[k]), (loop, k)
        assert e["gain_margin_db"] is None                     # null = infinite gain margin
        assert set(e["controller"]) == {"num", "den"}
    for name, shape in (("longitudinal", (3, 7)), ("lateral", (1, 3))):
        e = doc["lqr"][name]
        assert np.array(e["K"]).shape == shape
        n = shape[1]
        assert np.array(e["Q"]).shape == (n, n) and np.array(e["R"]).shape == (shape[0], shape[0])
        assert len(e["closed_loop_eigenvalues"]) == n
    assert doc["lqr"]["longitudinal"]["states"] == ["u", "w", "q", "theta", "z", "int_u", "int_theta"]
    assert doc["lqr"]["longitudinal"]["inputs"] == ["tau1", "tau3", "tau5"]
    assert doc["lqr"]["lateral"]["states"] == ["v", "r", "psi"]


@pytest.mark.parametrize("loop", LOOPS)
def test_acceptance_recomputed_from_the_json(paper_run, loop):
    e = paper_run["doc"]["pid"][loop]
    c = control.tf(e["controller"]["num"], e["controller"]["den"])
    g = control.tf(e["plant"]["num"], e["plant"]["den"])
    gm, pm, _sm, _wpc, wgc, _ = control.stability_margins(c * g)
    assert pm == pytest.approx(e["phase_margin_deg"], abs=1e-6)
    assert pm >= PAPER_PHASE_MARGIN_DEG[loop] and math.isinf(gm)
    assert wgc == pytest.approx(e["crossover_rad_s"], rel=1e-6)
    # C(s) = kp + ki/s + kd s as printed, and the closed loop is stable
    s = 1j * np.array([0.07, 0.7, 3.0])
    cj = np.polyval(e["controller"]["num"], s) / np.polyval(e["controller"]["den"], s)
    assert np.allclose(cj, e["kp"] + e["ki"] / s + e["kd"] * s, rtol=1e-12)
    assert all(p.real < 0 for p in control.feedback(c * g, 1).poles())
    w = np.logspace(-4, 3, 200000)
    lj = np.asarray(control.frequency_response(c * g, w).complex).reshape(-1)
    assert np.max(1.0 / np.abs(1.0 + lj)) == pytest.approx(e["ms"], rel=1e-3)
    assert e["ms"] < 2.0


def test_the_paper_plants_in_the_json_are_the_printed_tfs(paper_run):
    from sitl.paper import load
    p = load()
    pid = paper_run["doc"]["pid"]
    assert pid["speed"]["plant"] == {"num": p["surge"]["tf_num"], "den": p["surge"]["tf_den"]}
    assert pid["heading"]["plant"] == {"num": p["heading"]["tf_psi_tau6_num"], "den": p["heading"]["tf_psi_tau6_den"]}
    assert pid["depth"]["plant"] == {"num": p["depth"]["tf_z_tau3_num"], "den": p["depth"]["tf_z_tau3_den"]}
    assert pid["pitch"]["plant"] == {"num": p["depth"]["tf_theta_tau5_num"], "den": p["depth"]["tf_theta_tau5_den"]}


def test_lqr_recomputed_from_the_json(paper_run):
    for name, e in paper_run["doc"]["lqr"].items():
        a, b, k = np.array(e["A"]), np.array(e["B"]), np.array(e["K"])
        eig = np.linalg.eigvals(a - b @ k)                     # u = -K x
        assert eig.real.max() < 0.0
        got = np.array([complex(re, im) for re, im in e["closed_loop_eigenvalues"]])
        assert np.allclose(np.sort_complex(eig), np.sort_complex(got), atol=1e-9)
    lon = paper_run["doc"]["lqr"]["longitudinal"]
    assert lon["A"][4][3] == -0.8                               # z_dot = w - u0 theta in the design model


def test_report_prints_the_table_and_writes_valid_pngs(paper_run):
    text = paper_run["stderr"]                                  # with --json the table goes to stderr
    for loop in LOOPS:
        assert loop in text
    assert "Acceptance: PASS" in text
    plots = sorted((paper_run["dir"] / "plots").glob("*.png"))
    assert [p.name for p in plots] == ["bode.png", "step.png", "step_lqr.png"]
    import matplotlib.image as mpimg
    for p in plots:
        raw = p.read_bytes()
        assert raw[:8] == PNG_MAGIC and len(raw) > 10_000
        img = mpimg.imread(p)
        assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 500
        assert float(img[..., :3].std()) > 0.05                   # not a blank canvas


def test_written_gains_file_loads_and_matches_the_json(paper_run):
    g = load_gains(paper_run["dir"] / "gains.toml")
    doc = paper_run["doc"]
    assert g.source == "paper"
    for loop in LOOPS:
        for k in ("kp", "ki", "kd"):
            assert getattr(g.pid[loop], k) == doc["pid"][loop][k]
    assert np.array_equal(g.lqr_lon, np.array(doc["lqr"]["longitudinal"]["K"]))
    assert np.array_equal(g.lqr_lat, np.array(doc["lqr"]["lateral"]["K"]))
    assert g.pid["pitch"].kb == doc["pid"]["pitch"]["kb"] > 0.0


def _same(a, b, path="") -> list[str]:
    """Differences between two parsed TOML documents; floats compared to 1e-9 relative."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}.{k}: only in one" for k in set(a) ^ set(b)]
        for k in set(a) & set(b):
            out += _same(a[k], b[k], f"{path}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: lengths {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _same(x, y, f"{path}[{i}]")]
    if isinstance(a, float) and isinstance(b, float):
        ok = (a == b) or (math.isfinite(a) and math.isfinite(b) and abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1e-6))
        return [] if ok else [f"{path}: {a!r} != {b!r}"]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def test_the_shipped_gains_file_is_the_tools_output(paper_run):
    shipped = tomllib.loads(default_gains_path().read_text())
    fresh = tomllib.loads((paper_run["dir"] / "gains.toml").read_text())
    assert _same(shipped, fresh) == [], "regenerate with: python -m firmware_py.design --install"
    assert design.installed_gains_path() == default_gains_path().resolve()


def test_from_sitl_designs_on_the_plant_and_reports_the_paper_model_too(tmp_path):
    p = run_cli("--from-sitl", "--json", "--out", str(tmp_path / "sitl.toml"))
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert doc["source"] == "sitl" and doc["acceptance"]["passed"]
    assert doc["other_model"]["source"] == "paper" and doc["other_model"]["available"]
    assert load_gains(tmp_path / "sitl.toml").source == "sitl"
    for loop in LOOPS:
        assert doc["pid"][loop]["other_model"]["phase_margin_deg"] >= PAPER_PHASE_MARGIN_DEG[loop]
    # the plant's z/tau3 keeps the kinematic term, so its velocity gain exceeds eq. (16)'s
    pz = doc["pid"]["depth"]["plant"]
    assert pz["num"][-1] / pz["den"][-2] > 1.5 * 0.001268 / 0.3612


def test_paper_gains_on_the_plant_linearization_meet_the_paper_margins(paper_run):
    other = paper_run["doc"]["other_model"]
    assert other["source"] == "sitl" and other["available"], other["note"]
    assert other["failures"] == []
    for loop in LOOPS:
        m = paper_run["doc"]["pid"][loop]["other_model"]
        assert m["stable"] and m["phase_margin_deg"] >= PAPER_PHASE_MARGIN_DEG[loop] and m["ms"] < 2.0
    for name in ("longitudinal", "lateral"):
        assert paper_run["doc"]["lqr"][name]["other_model"]["stable"]


@pytest.mark.parametrize("args,needle", [
    (["--bogus"], "unrecognized arguments: --bogus"),
    (["--u0", "1.0"], "--u0 needs --from-sitl"),
    (["--from-sitl", "--u0", "nan"], "--u0 nan"),
    (["--from-sitl", "--u0", "fast"], "invalid float value: 'fast'"),
    (["--out", "a.toml", "--install"], "not allowed with argument"),
    (["--out", ""], "--out: empty file name"),
])
def test_bad_arguments_give_one_line_and_exit_2(tmp_path, args, needle):
    p = run_cli(*args, cwd=tmp_path)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in p.stderr, p.stderr
    assert p.stdout == "" and list(tmp_path.iterdir()) == []


def test_unwritable_outputs_give_one_line_and_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for args, needle in ((["--out", str(tmp_path / "missing" / "g.toml")], "does not exist"),
                         (["--no-write", "--plots", str(blocker / "sub")], "cannot create the directory")):
        p = run_cli(*args, cwd=tmp_path)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and needle in lines[-1] and "Traceback" not in p.stderr, p.stderr
        assert not (tmp_path / "missing").exists()


def test_no_file_is_written_into_the_working_directory_unasked(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["--no-cross-check"]) == 2                  # no destination: refused before the design runs
    assert list(tmp_path.iterdir()) == []
    assert "where should the gains go?" in capsys.readouterr().err
    assert main(["--no-cross-check", "--out", "gains.toml"]) == 0
    assert load_gains(tmp_path / "gains.toml").source == "paper"
    assert "wrote gains.toml" in capsys.readouterr().err


def test_a_design_that_misses_the_acceptance_is_not_written(tmp_path, monkeypatch, capsys):
    # a heading PD placed at 80 deg is below the paper's 84.9 deg: exit 1, nothing written unless --force
    monkeypatch.setitem(design.PID_SPECS, "heading", LoopSpec("PD", 0.5, 80.0))
    out = tmp_path / "g.toml"
    assert main(["--no-cross-check", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "heading: phase margin 80.00 deg < 84.9 deg" in err and not out.exists()
    assert main(["--no-cross-check", "--out", str(out), "--force"]) == 1
    assert load_gains(out).pid["heading"].kp > 0.0
