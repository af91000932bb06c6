"""Vehicle file: the packaged file, its format, and one-line errors that name the entry."""
from __future__ import annotations

import re
import subprocess
import sys

import pytest

from sitl import vehicle_file
from sitl.vehicle import DoubleHullAuv, VehicleFileError, load_vehicle

PACKAGED = vehicle_file.default_path().read_text()


def write(tmp_path, text: str, name: str = "v.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def replace_line(text: str, name: str, new: str | None) -> str:
    pat = re.compile(rf"^{re.escape(name)} = .*$", re.M)
    assert pat.search(text), name
    return pat.sub("" if new is None else new, text, count=1)


def load_error(tmp_path, text: str) -> str:
    with pytest.raises(VehicleFileError) as ei:
        load_vehicle(write(tmp_path, text))
    msg = str(ei.value)
    assert "\n" not in msg
    assert "v.toml" in msg
    return msg


def test_packaged_file_loads_with_the_interface_values():
    auv = load_vehicle()
    assert (auv.thrust_max_n, auv.thrust_min_n) == (120.0, -85.0)
    assert 2.0 <= auv.length_m <= 2.5
    assert auv.arm_horizontal_m > 0.0 and auv.arm_vertical_m > 0.0
    assert auv.time_constant_s == 0.0                 # no thruster dynamics by default, as in the paper
    assert auv.buoyancy_n > auv.weight_n              # positively buoyant


def test_every_entry_has_a_unit_and_a_comment():
    lines = [ln for ln in PACKAGED.splitlines() if "=" in ln and not ln.lstrip().startswith("#")]
    assert len(lines) == len(vehicle_file.SCHEMA)
    units = {e.name: e.unit for e in vehicle_file.SCHEMA}
    for ln in lines:
        m = re.match(r"^(\w+) = (\S+)\s+# \[([^\]]+)\] \S", ln)
        assert m, ln
        assert m.group(3) == units[m.group(1)], ln


def test_dumps_reads_back_bit_for_bit():
    params = vehicle_file.read()
    assert vehicle_file.parse(vehicle_file.dumps(params, "header")) == params


def test_missing_entry(tmp_path):
    msg = load_error(tmp_path, replace_line(PACKAGED, "N_r", None))
    assert "missing entry [damping] N_r" in msg


def test_unknown_entry_and_section(tmp_path):
    msg = load_error(tmp_path, PACKAGED.replace("[damping]\n", "[damping]\nN_foo = 1.0\n"))
    assert "unknown entry [damping] N_foo" in msg
    msg = load_error(tmp_path, PACKAGED + "\n[propellers]\nblades = 3\n")
    assert "propellers" in msg
    msg = load_error(tmp_path, PACKAGED.replace("[damping]\n", "[damping]\nm = 400.0\n", 1))
    assert "[damping] m" in msg and "rigid_body" in msg


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite_entry(tmp_path, value):
    msg = load_error(tmp_path, replace_line(PACKAGED, "Z_uw", f"Z_uw = {value}"))
    assert "[damping] Z_uw" in msg and "not finite" in msg


def test_non_numeric_entry(tmp_path):
    msg = load_error(tmp_path, replace_line(PACKAGED, "Iy", 'Iy = "150"'))
    assert "[rigid_body] Iy" in msg and "number" in msg


def test_out_of_range_entry(tmp_path):
    msg = load_error(tmp_path, replace_line(PACKAGED, "m", "m = -420.0"))
    assert "[rigid_body] m" in msg and "> 0" in msg
    msg = load_error(tmp_path, replace_line(PACKAGED, "thrust_min_n", "thrust_min_n = 85.0"))
    assert "[thrusters] thrust_min_n" in msg


@pytest.mark.parametrize("entry, value", [("Y_rdot", -2000.0), ("Z_qdot", 900.0)])
def test_mass_matrix_not_positive_definite(tmp_path, entry, value):
    msg = load_error(tmp_path, replace_line(PACKAGED, entry, f"{entry} = {value}"))
    assert "not positive definite" in msg and f"[added_mass] {entry}" in msg


def test_bad_toml_and_missing_file(tmp_path):
    msg = load_error(tmp_path, PACKAGED.replace("[damping]", "[damping", 1))
    assert "not valid TOML" in msg
    with pytest.raises(VehicleFileError) as ei:
        load_vehicle(tmp_path / "nope.toml")
    assert "nope.toml" in str(ei.value) and "cannot read" in str(ei.value)


def test_constructor_validates_parameters_too():
    params = vehicle_file.read()
    with pytest.raises(VehicleFileError, match="missing entry X_u"):
        DoubleHullAuv({k: v for k, v in params.items() if k != "X_u"})
    with pytest.raises(VehicleFileError, match="unknown entry zeta"):
        DoubleHullAuv(dict(params, zeta=1.0))
    with pytest.raises(VehicleFileError, match="N_rdot"):
        DoubleHullAuv(dict(params, N_rdot=float("nan")))
    with pytest.raises(VehicleFileError, match="Z_qdot"):
        DoubleHullAuv(dict(params, Z_qdot=-1e4))


def test_cli_reports_a_bad_vehicle_file_in_one_line(tmp_path):
    bad = write(tmp_path, replace_line(PACKAGED, "K_p", None))
    r = subprocess.run([sys.executable, "-m", "sitl.linearize", "--vehicle", str(bad)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "missing entry [damping] K_p" in lines[0]
