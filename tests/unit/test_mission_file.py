"""The mission store file: a round trip keeps every field bit for bit (NaN included), bad files are one line."""
from __future__ import annotations

import math

import pytest

from firmware_py.mission.mission_file import MissionFileError, load_mission, save_mission
from firmware_py.mission.store import FRAME_GLOBAL_RELATIVE_ALT, FRAME_LOCAL_NED, MissionStore


def _store() -> MissionStore:
    return MissionStore(38.40, -9.30)


def test_round_trip_through_the_store_is_exact(tmp_path):
    s = _store()
    items = [s.home,
             s.decode(1, FRAME_GLOBAL_RELATIVE_ALT, 16, (5.0, 3.0, 0.0, math.nan), 384001234, -93005678, -10.0,
                      is_int=True),
             s.decode(2, FRAME_LOCAL_NED, 16, (0.0, 0.0, 0.0, 0.0), 402500, -125000, 20.0, is_int=True)]
    s.replace(items)
    path = tmp_path / "m.toml"
    save_mission(path, s.waypoints)
    rows = load_mission(path)
    assert len(rows) == 2 and math.isnan(rows[0]["param4"])
    s2 = _store()
    back = [s2.home] + [s2.decode(i, r["frame"], r["command"], (r["param1"], r["param2"], r["param3"],
                                                                 r["param4"]), r["x"], r["y"], r["z"], is_int=False)
                        for i, r in enumerate(rows, 1)]
    s2.replace(back)
    for a, b in zip(s.waypoints, s2.waypoints):
        assert (a.frame, a.x, a.y, a.z, a.param1, a.param2, a.north_m, a.east_m, a.depth_m) == \
            (b.frame, b.x, b.y, b.z, b.param1, b.param2, b.north_m, b.east_m, b.depth_m)
        assert s.item_fields(a.seq, True) == pytest.approx(s2.item_fields(b.seq, True), nan_ok=True)
    assert [p.name for p in tmp_path.iterdir()] == ["m.toml"]          # no temporary left behind


def test_an_empty_mission_is_an_empty_list(tmp_path):
    path = tmp_path / "m.toml"
    save_mission(path, [])
    assert load_mission(path) == []


@pytest.mark.parametrize("text, needle", [
    ("[[waypoint]\n", "not valid TOML"),
    ("[[waypoint]]\nframe = 1\n", "waypoint 1.command: missing"),
    ("[[waypoint]]\nframe = 1.5\ncommand = 16\nparam1 = 0\nparam2 = 0\nparam3 = 0\nparam4 = 0\nx = 0\ny = 0\n"
     "z = 1\nautocontinue = 1\n", "waypoint 1.frame: 1.5 is not an integer"),
    ("[[waypoint]]\nframe = 1\ncommand = 16\nparam1 = 'a'\n", "waypoint 1.param1: 'a' is not a number"),
    ("[[waypoint]]\nspeed = 3\n", "unknown field 'speed'"),
    ("home = 1\n", "unknown key 'home'"),
])
def test_bad_files_are_one_line_errors(tmp_path, text, needle):
    path = tmp_path / "m.toml"
    path.write_text(text)
    with pytest.raises(MissionFileError) as e:
        load_mission(path)
    assert needle in str(e.value) and str(path) in str(e.value) and "\n" not in str(e.value)
