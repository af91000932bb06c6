"""ParamTable: declaration, validation, binding, listeners, and the TOML round trip."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from firmware_py.config.gains import load_gains
from firmware_py.config.params import (CORE_PARAMS, NAME_MAX, PID_PARAM_MAP, ParamDef, ParamError, ParamTable,
                                build_default_table)


def small_table() -> ParamTable:
    t = ParamTable()
    t.declare([ParamDef("WP_KU", 0.8, "m/s", 0.0, 3.0, "speed"),
               ParamDef("WP_KS", 1.0, "m", 0.01, 100.0, "scale"),
               ParamDef("CTL_TYPE", 0, "", 0, 1, "controller", integer=True),
               ParamDef("GAIN", 2.0, "", -5.0, 5.0, "a top-level one")])
    return t


def test_default_table_declares_valid_names_defaults_and_stable_indices():
    t = build_default_table()
    assert len(t) == len(CORE_PARAMS)
    for i, name in enumerate(t.names()):
        d = t.defs(name)
        assert len(name) <= NAME_MAX and name == name.upper()
        assert d.lo <= t.get(name) <= d.hi and d.doc
        assert t.index(name) == i and t.name_at(i) == name
    for needed in ("VEH_LENGTH", "WP_RADIUS", "WP_DEPTH_TOL", "WP_KU", "WP_KS", "ALLOC_BETA", "WP_PITCH_MAX",
                   "SK_RADIUS", "SK_HYST", "THR_FWD_MAX", "THR_REV_MAX", "THR_ARM_A", "THR_ARM_B", "CTL_TYPE",
                   "CTL_Z_ERR_MAX"):
        assert needed in t
    assert t.get("WP_DEPTH_TOL") == 1.0 and t.get("THR_FWD_MAX") == 120.0 and t.get("THR_REV_MAX") == 85.0
    assert 0.0 < t.get("WP_PITCH_MAX") <= 20.0           # within the hydrodynamic data validity (eq. 5 text)


def test_default_table_takes_pid_defaults_from_a_gains_file():
    g = load_gains()
    g.pid["speed"].kp = 123.5
    t = build_default_table(g)
    assert t.get("PID_SPD_KP") == 123.5 and t.defs("PID_SPD_KP").default == 123.5
    for pname, loop, key in PID_PARAM_MAP:
        assert t.get(pname) == getattr(g.pid[loop], key)


def test_set_refuses_unknown_out_of_range_nonfinite_and_fractional_integer_leaving_value():
    t = small_table()
    for name, value, words in (("WP_KU", 3.5, "out of range"), ("WP_KU", -0.1, "out of range"),
                               ("WP_KU", math.nan, "not finite"), ("WP_KU", math.inf, "not finite"),
                               ("WP_KU", "fast", "not a number"), ("CTL_TYPE", 0.5, "not an integer"),
                               ("NOPE", 1.0, "unknown")):
        with pytest.raises(ParamError) as e:
            t.set(name, value)
        assert words in str(e.value) and "\n" not in str(e.value)
    assert t.get("WP_KU") == 0.8 and t.get("CTL_TYPE") == 0.0
    assert t.set("WP_KU", 3.0) == 3.0 and t.get("WP_KU") == 3.0      # the bound itself is allowed
    assert t.set("CTL_TYPE", 1.0) == 1.0


def test_bind_writes_attributes_and_listeners_see_only_accepted_changes():
    t = small_table()

    class Box:
        k_u = None
        kind = None

    box = Box()
    t.bind("WP_KU", box, "k_u")
    t.bind("CTL_TYPE", box, "kind")
    assert box.k_u == 0.8 and box.kind == 0 and isinstance(box.kind, int)   # written at once
    seen = []
    t.on_change(lambda n, v: seen.append((n, v)))
    t.set("WP_KU", 1.25)
    t.set("CTL_TYPE", 1)
    with pytest.raises(ParamError):
        t.set("WP_KU", 9.0)
    assert box.k_u == 1.25 and box.kind == 1
    assert seen == [("WP_KU", 1.25), ("CTL_TYPE", 1.0)]


def test_declare_is_append_only_and_checks_definitions():
    t = small_table()
    before = t.names()
    t.declare([ParamDef("SCHED_RATE_HZ", 50.0, "Hz", 1.0, 1000.0, "loop rate")])
    assert t.names()[:len(before)] == before and t.index("SCHED_RATE_HZ") == len(before)
    for bad in (ParamDef("WP_KU", 1.0, "", 0, 2, "again"),
                ParamDef("A_NAME_TOO_LONG_X", 1.0, "", 0, 2, "17 chars"),
                ParamDef("lower", 1.0, "", 0, 2, "case"),
                ParamDef("BAD_DEFAULT", 5.0, "", 0, 2, "default out of range"),
                ParamDef("BAD_RANGE", 1.0, "", 2, 0, "empty range")):
        with pytest.raises(ParamError):
            t.declare([ParamDef("FINE_ONE", 1.0, "", 0, 2, "ok"), bad])
        assert "FINE_ONE" not in t                      # all or nothing
    with pytest.raises(ParamError):
        t.name_at(len(t))


def test_toml_groups_map_to_names_and_round_trip(tmp_path):
    t = build_default_table()
    t.set("WP_KU", 1.1)
    t.set("ALLOC_BETA", 0.0375)
    t.set("CTL_TYPE", 1)
    t.set("SK_HYST", 0.1 + 0.2)            # a value whose repr needs all 17 digits
    p = tmp_path / "p.toml"
    t.dump_toml(p)
    text = p.read_text()
    assert "[WP]" in text and "KU = 1.1" in text and "TYPE = 1\n" in text
    u = build_default_table()
    names = u.load_toml(p)
    assert set(names) == set(t.names())
    assert u.values() == t.values()


def test_load_toml_accepts_groups_and_top_level_names(tmp_path):
    t = small_table()
    p = tmp_path / "p.toml"
    p.write_text("GAIN = -1.5\nWP_KS = 2.0\n[WP]\nKU = 0.5\n[CTL]\nTYPE = 1\n")
    assert sorted(t.load_toml(p)) == ["CTL_TYPE", "GAIN", "WP_KS", "WP_KU"]
    assert (t.get("GAIN"), t.get("WP_KS"), t.get("WP_KU"), t.get("CTL_TYPE")) == (-1.5, 2.0, 0.5, 1.0)


@pytest.mark.parametrize("text, words", [
    ("[WP]\nKU = 0.5\nKX = 1.0\n", ":3: unknown parameter WP_KX"),
    ("[WP]\nKU = 0.5\n\nKS = 1000.0\n", ":4: WP_KS: value 1000 is out of range"),
    ("[WP]\nKU = \"fast\"\n", ":2: WP_KU: value 'fast' is not a number"),
    ("[WP]\nKU = nan\n", ":2: WP_KU: value nan is not finite"),
    ("[WP]\nKU = 0.5\n[WP.SUB]\nX = 1\n", "nested tables are not parameters"),
    ("[WP\nKU = 0.5\n", "not valid TOML"),
])
def test_load_toml_errors_name_file_line_key_and_change_nothing(tmp_path, text, words):
    t = small_table()
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ParamError) as e:
        t.load_toml(p)
    msg = str(e.value)
    assert str(p) in msg and words in msg and "\n" not in msg
    assert t.get("WP_KU") == 0.8 and t.get("WP_KS") == 1.0


def test_load_toml_missing_file_is_a_param_error(tmp_path):
    with pytest.raises(ParamError, match="cannot read"):
        small_table().load_toml(tmp_path / "nope.toml")


def test_docs_list_every_core_parameter_with_its_default():
    text = (Path(__file__).resolve().parents[2] / "docs" / "control.md").read_text()
    rows = {ln.split("|")[1].strip().strip("`"): [c.strip() for c in ln.split("|")[2:-1]]
            for ln in text.splitlines() if ln.startswith("| `")}
    from_gains = {p for p, _loop, _key in PID_PARAM_MAP}
    for d in CORE_PARAMS:
        assert d.name in rows, d.name
        default, units = rows[d.name][0], rows[d.name][1]
        if d.name in from_gains:
            assert default == "gains file", d.name
        else:
            assert float(default) == d.default, d.name
        assert units == d.units, d.name
