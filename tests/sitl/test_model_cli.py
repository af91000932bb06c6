"""The model's command lines as real processes: linearize, identify --check, bench."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from sitl.linearize import linearize


def run(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=timeout)


def test_linearize_prints_the_jacobians_as_json():
    r = run("sitl.linearize", "--u0", "0.8")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["states"] == ["u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi"]
    assert doc["inputs"] == ["X", "Y", "Z", "K", "M", "N"]
    A, B = np.array(doc["A"]), np.array(doc["B"])
    assert A.shape == (12, 12) and B.shape == (12, 6)
    a_ref, b_ref = linearize(0.8)
    assert np.array_equal(A, a_ref) and np.array_equal(B, b_ref)
    r = run("sitl.linearize", "--u0", "1.5")
    assert np.array(json.loads(r.stdout)["A"])[0, 0] < A[0, 0]     # more surge damping at speed


def test_compare_paper_table():
    r = run("sitl.linearize", "--u0", "0.8", "--compare-paper")
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert lines[-1] == "60/60 printed numbers reproduced"
    row = next(ln for ln in lines if ln.startswith("(11)") and "A[r,v]" in ln)
    assert "0.4979" in row and " ok " in row
    assert any("A[z,theta]" in ln and "-0.8" in ln and "eq. 15 omits it" in ln for ln in lines)


@pytest.mark.parametrize("args, needle", [
    (("sitl.linearize", "--u0", "fast"), "--u0"),
    (("sitl.linearize", "--u0", "inf"), "--u0"),
    (("sitl.linearize", "--u0", "0.5", "--compare-paper"), "--compare-paper"),
    (("sitl.linearize", "--bogus"), "--bogus"),
    (("sitl.bench", "--seconds", "-1"), "--seconds"),
    (("sitl.identify", "--digits", "six"), "--digits"),
])
def test_bad_arguments_give_one_line_and_exit_2(args, needle):
    r = run(*args)
    assert r.returncode == 2
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and "Traceback" not in r.stderr


def test_identify_check_passes_on_the_packaged_file():
    r = run("sitl.identify", "--check")
    assert r.returncode == 0, r.stdout
    assert r.stdout.splitlines()[-1] == "60/60 printed numbers reproduced"


def test_bench_prints_both_figures():
    r = run("sitl.bench", "--seconds", "0.3")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["rk4_steps_per_s"] > 0.0
    assert "lockstep_exchanges_per_s" in doc
