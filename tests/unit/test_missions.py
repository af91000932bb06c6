"""Mission files: every format reads what it writes, the packaged Table 1, conversions about home, and
malformed files rejected with one line naming file, line and field."""
from __future__ import annotations

import json
import math
import re

import pytest

from auv_common.geo import global_from_ned, ned_from_global
from gcs.missions import (FRAME_GLOBAL_RELATIVE_ALT, FRAME_LOCAL_NED, Home, Mission, MissionFileError, MissionItem,
                          load_mission, save_mission, table1_path)
from sitl import paper

HOME = Home(38.40, -9.30, 0.0)


def _global_mission() -> Mission:
    items = (MissionItem(FRAME_GLOBAL_RELATIVE_ALT, 38.4001, -9.2998, -10.0, hold_s=5.0, radius_m=3.0),
             MissionItem(FRAME_GLOBAL_RELATIVE_ALT, 38.4004, -9.2997, -20.5),
             MissionItem(FRAME_GLOBAL_RELATIVE_ALT, 38.4007, -9.2993, 0.0))
    return Mission(items=items, home=HOME)


def test_table1_is_the_papers_table():
    ref = paper.load()["waypoints"]
    m = load_mission(table1_path())
    assert m.is_local and m.home == HOME
    assert [it.x for it in m.items] == ref["x"]
    assert [it.y for it in m.items] == ref["y"]
    assert [it.z for it in m.items] == ref["z"]
    assert all(it.radius_m == 0.0 and it.hold_s == 0.0 for it in m.items)


@pytest.mark.parametrize("ext", [".plan", ".waypoints"])
def test_global_formats_round_trip(tmp_path, ext):
    m = _global_mission()
    path = tmp_path / f"m{ext}"
    save_mission(m, path)
    back = load_mission(path)
    assert back.home == HOME
    assert len(back.items) == len(m.items)
    for a, b in zip(m.items, back.items):
        assert (a.frame, a.command) == (b.frame, b.command)
        assert a.x == pytest.approx(b.x, abs=1e-8) and a.y == pytest.approx(b.y, abs=1e-8)
        assert (a.z, a.hold_s, a.radius_m) == pytest.approx((b.z, b.hold_s, b.radius_m), abs=1e-6)


@pytest.mark.parametrize("ext", [".toml", ".csv"])
def test_local_formats_round_trip(tmp_path, ext):
    m = Mission(items=(MissionItem(FRAME_LOCAL_NED, 10.0, 20.0, 10.0, hold_s=2.5, radius_m=1.5),
                       MissionItem(FRAME_LOCAL_NED, -40.25, 20.0, 0.0)), home=HOME)
    path = tmp_path / f"m{ext}"
    save_mission(m, path)
    back = load_mission(path)
    assert back.items == m.items
    if ext == ".toml":
        assert back.home == HOME


def test_global_mission_written_as_local_table_is_converted_about_home(tmp_path):
    m = _global_mission()
    save_mission(m, tmp_path / "m.csv")
    back = load_mission(tmp_path / "m.csv")
    n, e = ned_from_global(38.4004, -9.2997, HOME.lat_deg, HOME.lon_deg)
    assert back.items[1].x == pytest.approx(n) and back.items[1].y == pytest.approx(e)
    assert back.items[1].z == pytest.approx(20.5)      # depth = -relative altitude


def test_local_to_global_and_back_about_home():
    m = load_mission(table1_path())
    g = m.to_global(HOME)
    assert all(it.frame == FRAME_GLOBAL_RELATIVE_ALT for it in g.items)
    assert [it.z for it in g.items] == [-10.0, -20.0, -10.0, 0.0]
    assert all(math.copysign(1.0, it.z) == -1.0 or it.z == 0.0 for it in g.items)
    # about 111 km per degree of latitude: 10 m north is 9e-5 deg
    assert g.items[0].x - HOME.lat_deg == pytest.approx(10.0 / 111318.8, rel=1e-4)
    back = g.to_local(HOME)
    for a, b in zip(m.items, back.items):
        assert (a.x, a.y, a.z) == pytest.approx((b.x, b.y, b.z), abs=1e-6)


def test_flat_earth_matches_great_circle_distance_near_home():
    lat, lon = global_from_ned(300.0, -400.0, 38.4, -9.3)
    # haversine on the same sphere
    r = 6378100.0
    p1, p2 = math.radians(38.4), math.radians(lat)
    dp, dl = p2 - p1, math.radians(lon + 9.3)
    a = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    assert 2 * r * math.asin(math.sqrt(a)) == pytest.approx(500.0, abs=0.05)
    assert ned_from_global(lat, lon, 38.4, -9.3) == pytest.approx((300.0, -400.0), abs=1e-9)


def _err(tmp_path, name, text) -> str:
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(MissionFileError) as ei:
        load_mission(p)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(str(p))
    return msg


WPL_OK = ("QGC WPL 110\n"
          "0\t1\t0\t16\t0\t0\t0\t0\t38.4\t-9.3\t0\t1\n"
          "1\t0\t3\t16\t0\t0\t0\t0\t38.4001\t-9.2998\t-10\t1\n")


def test_wpl_errors_name_line_and_field(tmp_path):
    assert load_mission(_write(tmp_path, "ok.waypoints", WPL_OK)).home == HOME
    assert ":3: x: 'abc' is not a number" in _err(tmp_path, "a.waypoints", WPL_OK.replace("38.4001", "abc"))
    assert ":3: item 1.command: command 22 is not supported" in _err(
        tmp_path, "b.waypoints", WPL_OK.replace("\t3\t16\t", "\t3\t22\t"))
    assert ":3: item 1.frame: frame 2 is not supported" in _err(
        tmp_path, "c.waypoints", WPL_OK.replace("\t3\t16\t", "\t2\t16\t"))
    assert ":3: expected 12 columns, found 11" in _err(tmp_path, "d.waypoints", WPL_OK.replace("\t-10\t1", "\t-10"))
    assert ":3: seq: 2 out of order (expected 1)" in _err(tmp_path, "e.waypoints", WPL_OK.replace("\n1\t0", "\n2\t0"))
    assert ":1: not a QGC WPL file" in _err(tmp_path, "f.waypoints", WPL_OK.replace("QGC WPL 110", "hello"))
    assert ":3: item 1.depth: -5 m is above the surface" in _err(
        tmp_path, "g.waypoints", WPL_OK.replace("\t-10\t", "\t5\t"))
    assert ":3: item 1.latitude: 98.4001 is outside" in _err(tmp_path, "h.waypoints", WPL_OK.replace("38.4001", "98.4001"))
    assert ": no waypoints" in _err(tmp_path, "i.waypoints", WPL_OK.splitlines(keepends=True)[0] +
                                    WPL_OK.splitlines(keepends=True)[1])


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def _plan(items, home=(38.4, -9.3, 0)) -> str:
    doc = {"fileType": "Plan", "version": 1,
           "mission": {"version": 2, "plannedHomePosition": list(home), "items": items}}
    return json.dumps(doc, indent=4)


def _simple(**kw):
    d = {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True,
         "params": [0, 0, 0, None, 38.4001, -9.2998, -10]}
    d.update(kw)
    return d


def test_plan_errors_name_line_and_field(tmp_path):
    ok = _plan([_simple(), _simple()])
    assert len(load_mission(_write(tmp_path, "ok.plan", ok)).items) == 2
    text = _plan([_simple(), _simple(params=[0, 0, 0, None, 38.4, "x", -10])])
    msg = _err(tmp_path, "a.plan", text)
    second = [n for n, ln in enumerate(text.splitlines(), 1) if ln.strip() == "{"][-1]
    assert f":{second}: mission.items[1].params[5]: \"x\" is not a number" in msg
    assert "mission.items[0].type: \"ComplexItem\" is not supported" in _err(
        tmp_path, "b.plan", _plan([{"type": "ComplexItem", "complexItemType": "survey"}]))
    assert "mission.items[0].params: expected a list of 7 numbers" in _err(
        tmp_path, "c.plan", _plan([_simple(params=[0, 0, 0])]))
    assert "mission.items[0].command: missing" in _err(
        tmp_path, "d.plan", _plan([{"type": "SimpleItem", "frame": 3, "params": [0] * 7}]))
    assert ":3: invalid JSON" in _err(tmp_path, "e.plan", '{\n "fileType": "Plan",\n "mission": [,]\n}')
    assert "fileType: not a QGroundControl plan" in _err(tmp_path, "f.plan", '{"fileType": "Other"}')
    assert "mission.plannedHomePosition: expected [lat, lon, alt]" in _err(
        tmp_path, "g.plan", _plan([_simple()], home=(1,)))


TOML_OK = "format_version = 1\n[[waypoint]]\nx = 1.0\ny = 2.0\nz = 3.0\n\n[[waypoint]]\nx = 4.0\ny = 5.0\nz = 6.0\n"


def test_toml_errors_name_line_and_field(tmp_path):
    assert len(load_mission(_write(tmp_path, "ok.toml", TOML_OK)).items) == 2
    assert ":9: waypoint[1].y: 'five' is not a number" in _err(
        tmp_path, "a.toml", TOML_OK.replace("y = 5.0", "y = 'five'"))
    assert ":7: waypoint[1].z: missing" in _err(tmp_path, "b.toml", TOML_OK.replace("z = 6.0\n", ""))
    assert ":6: waypoint[0].depth: unknown key" in _err(
        tmp_path, "c.toml", TOML_OK.replace("z = 3.0", "z = 3.0\ndepth = 3.0"))
    assert ":7: waypoint[1].depth: -6 m is above the surface" in _err(
        tmp_path, "d2.toml", TOML_OK.replace("z = 6.0", "z = -6.0"))
    assert ":3: invalid TOML" in _err(tmp_path, "e.toml", TOML_OK.replace("x = 1.0", "x = = 1"))
    assert "waypoint: no [[waypoint]] tables" in _err(tmp_path, "f.toml", "format_version = 1\n")
    assert "waypoint[0].radius_m: negative acceptance radius" in _err(
        tmp_path, "g.toml", TOML_OK.replace("z = 3.0", "z = 3.0\nradius_m = -1"))
    assert ":1: speed: unknown key" in _err(tmp_path, "h.toml", "speed = 1\n" + TOML_OK)


CSV_OK = "# Table\nx,y,z,radius_m\n10,20,10,4\n40,20,20,0\n"


def test_csv_errors_name_line_and_field(tmp_path):
    m = load_mission(_write(tmp_path, "ok.csv", CSV_OK))
    assert [it.radius_m for it in m.items] == [4.0, 0.0]
    assert ":4: y: not a finite number" in _err(tmp_path, "a2.csv", CSV_OK.replace("40,20", "40,nan"))
    assert ":3: z: 'ten' is not a number" in _err(tmp_path, "b.csv", CSV_OK.replace("20,10", "20,ten"))
    assert ":2: depth: unknown column" in _err(tmp_path, "c.csv", CSV_OK.replace("z,radius_m", "depth,radius_m"))
    assert ":1: z: missing column" in _err(tmp_path, "d.csv", "x,y\n1,2\n")
    assert ":4: expected 4 values, found 3" in _err(tmp_path, "e.csv", CSV_OK.replace("40,20,20,0", "40,20,20"))


def test_unreadable_and_unknown_files(tmp_path):
    assert "cannot read" in _err_path(tmp_path / "missing.plan")
    assert "unknown mission format" in _err(tmp_path, "m.xyz", "hello")
    assert "not a text file" in _err_bytes(tmp_path, "bin.plan", b"\xff\xfe\x00garbage")


def _err_path(p) -> str:
    with pytest.raises(MissionFileError) as ei:
        load_mission(p)
    return str(ei.value)


def _err_bytes(tmp_path, name, data: bytes) -> str:
    p = tmp_path / name
    p.write_bytes(data)
    return _err_path(p)


@pytest.mark.parametrize("ext, bad_home", [
    (".plan", (91.0, -9.3)), (".plan", (38.4, 181.0)),
    (".waypoints", (-90.5, 0.0)), (".waypoints", (38.4, -180.5)),
    (".toml", (95.0, 0.0)), (".toml", (0.0, 200.0))])
def test_every_format_refuses_a_home_off_the_globe(tmp_path, ext, bad_home):
    src = tmp_path / f"ok{ext}"
    m = _global_mission() if ext != ".toml" else load_mission(table1_path())
    save_mission(m, src)
    text = src.read_text()
    lat, lon = bad_home
    if ext == ".plan":
        doc = json.loads(text)
        doc["mission"]["plannedHomePosition"][:2] = [lat, lon]
        text = json.dumps(doc, indent=2)
    elif ext == ".waypoints":
        cols = text.splitlines()[1].split("\t")
        cols[8], cols[9] = repr(lat), repr(lon)
        lines = text.splitlines()
        lines[1] = "\t".join(cols)
        text = "\n".join(lines) + "\n"
    else:
        text = text.replace("lat_deg = 38.4", f"lat_deg = {lat!r}").replace("lon_deg = -9.3", f"lon_deg = {lon!r}")
    bad = tmp_path / f"bad{ext}"
    bad.write_text(text)
    with pytest.raises(MissionFileError, match=rf"bad{ext}:\d+: .*[Hh]ome.*: {re.escape(f'{lat:g},{lon:g}')} out of range"):
        load_mission(bad)
    assert Home.valid(38.4, -9.3) and not Home.valid(lat, lon) and not Home.valid(math.nan, 0.0)
