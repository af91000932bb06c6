"""ParamStore: what is kept across restarts, in which layer, and the MAV_CMD_PREFLIGHT_STORAGE actions."""
from __future__ import annotations

import os

import pytest

from firmware_py.config.param_store import ParamStore, check_store_path
from firmware_py.config.params import ParamError, ParamTable
from tests.unit.test_params import small_table


def table() -> ParamTable:
    """WP_KU 0.8, WP_KS 1.0, CTL_TYPE 0 (integer), GAIN 2.0 (no group)."""
    return small_table()


def test_run_time_changes_are_written_on_flush_and_read_back_after_a_restart(tmp_path):
    path = tmp_path / "store.toml"
    t = table()
    store = ParamStore(t, str(path))
    assert store.load() == [] and not path.exists()          # a first start: no file yet, nothing changes
    t.set("WP_KU", 1.25)
    t.set("CTL_TYPE", 1)
    t.set("WP_KU", 1.5)                                      # a burst of sets: one write
    assert store.dirty and not path.exists()                 # nothing written in the set itself
    assert store.flush() and store.writes == 1 and not store.dirty
    assert store.flush() and store.writes == 1               # clean: no second write
    text = path.read_text()
    assert "[WP]\n" in text and "KU = 1.5\n" in text and "[CTL]\n" in text and "TYPE = 1\n" in text
    assert "KS =" not in text and "GAIN" not in text          # only what differs from the defaults

    t2 = table()                                             # the next start, same configuration
    store2 = ParamStore(t2, str(path))
    assert sorted(store2.load()) == ["CTL_TYPE", "WP_KU"]
    assert t2.get("WP_KU") == 1.5 and t2.get("CTL_TYPE") == 1 and t2.get("WP_KS") == 1.0
    assert not store2.dirty                                  # loading is not a change


def test_a_value_set_back_to_its_default_leaves_the_file(tmp_path):
    path = tmp_path / "store.toml"
    t = table()
    store = ParamStore(t, str(path))
    t.set("WP_KS", 3.0)
    store.flush()
    assert "KS = 3.0" in path.read_text()
    t.set("WP_KS", 1.0)
    store.flush()
    assert "KS" not in path.read_text() and store.stored == {}


def test_the_command_line_beats_the_store_and_the_store_beats_the_parameter_file(tmp_path):
    path = tmp_path / "store.toml"
    path.write_text("GAIN = -1.0\n[WP]\nKU = 2.0\n")
    t = table()
    t.set("GAIN", 4.0)                                       # --params FILE (a lower layer)
    t.set("WP_KU", 0.5)                                      # --param WP_KU=0.5 (the top layer)
    store = ParamStore(t, str(path), keep=["WP_KU"])
    assert store.load() == ["GAIN"]
    assert t.get("GAIN") == -1.0 and t.get("WP_KU") == 0.5
    assert store.stored == {"GAIN": -1.0, "WP_KU": 2.0}      # the kept name's stored value is not lost
    t.set("WP_KS", 7.0)
    store.flush()
    t2 = table()
    ParamStore(t2, str(path)).load()                         # without the --param: the stored value again
    assert (t2.get("WP_KU"), t2.get("WP_KS"), t2.get("GAIN")) == (2.0, 7.0, -1.0)


def test_reset_restores_the_start_up_values_and_empties_the_file(tmp_path):
    path = tmp_path / "store.toml"
    path.write_text("[WP]\nKU = 2.0\n")
    t = table()
    t.set("WP_KS", 5.0)                                      # start-up configuration: a default of the run
    store = ParamStore(t, str(path))
    store.load()
    t.set("GAIN", -3.0)
    seen = []
    t.on_change(lambda n, v: seen.append((n, v)))
    assert sorted(store.reset()) == ["GAIN", "WP_KU"]
    assert (t.get("WP_KU"), t.get("WP_KS"), t.get("GAIN")) == (0.8, 5.0, 2.0)
    assert sorted(seen) == [("GAIN", 2.0), ("WP_KU", 0.8)]   # the listeners (core, loop) saw the new values
    assert store.stored == {} and not store.dirty
    lines = path.read_text().splitlines()
    assert all(not ln.strip() or ln.startswith("#") for ln in lines)   # only the header comment is left
    assert ParamStore(table(), str(path)).load() == []


def test_reload_reads_every_value_from_the_file(tmp_path):
    path = tmp_path / "store.toml"
    t = table()
    store = ParamStore(t, str(path))
    t.set("WP_KU", 1.1)
    store.save()
    t.set("WP_KU", 2.2)                                      # changed again, not yet written
    t.set("GAIN", 1.0)
    assert sorted(store.reload()) == ["GAIN", "WP_KU"]
    assert t.get("WP_KU") == 1.1 and t.get("GAIN") == 2.0    # GAIN is not in the file: its default
    assert not store.dirty


def test_a_bad_store_file_is_a_one_line_error_naming_file_line_and_key(tmp_path):
    path = tmp_path / "store.toml"
    path.write_text("[WP]\nKS = 1.0\nKU = 9.0\n")
    t = table()
    store = ParamStore(t, str(path))
    with pytest.raises(ParamError) as e:
        store.load()
    msg = str(e.value)
    assert msg.startswith(f"--param-store {path}:3:") and "WP_KU" in msg and "\n" not in msg
    assert t.get("WP_KS") == 1.0 and t.get("WP_KU") == 0.8   # nothing applied from a bad file
    path.write_text("[WP\n")
    with pytest.raises(ParamError, match="--param-store"):
        ParamStore(table(), str(path)).load()
    path.write_text("NOPE = 1\n")
    with pytest.raises(ParamError, match="unknown parameter NOPE"):
        ParamStore(table(), str(path)).load()


def test_reload_of_a_bad_file_changes_nothing(tmp_path):
    path = tmp_path / "store.toml"
    t = table()
    store = ParamStore(t, str(path))
    t.set("WP_KU", 1.1)
    path.write_text("[WP]\nKU = -4\n")
    with pytest.raises(ParamError):
        store.reload()
    assert t.get("WP_KU") == 1.1


def test_without_a_file_reset_works_and_read_and_write_are_refused():
    t = table()
    store = ParamStore(t)
    t.set("WP_KU", 2.5)
    assert store.flush()                                     # nothing to write to: quietly clean
    assert store.reset() == ["WP_KU"] and t.get("WP_KU") == 0.8
    with pytest.raises(ParamError, match="--param-store"):
        store.save()
    with pytest.raises(ParamError, match="--param-store"):
        store.reload()


def test_a_failed_write_keeps_the_store_dirty_and_says_why(tmp_path):
    d = tmp_path / "gone"
    d.mkdir()
    path = d / "store.toml"
    t = table()
    store = ParamStore(t, str(path))
    t.set("WP_KU", 1.5)
    d.rmdir()                                                # the directory went away under us
    assert not store.flush()
    assert store.dirty and store.write_errors == 1 and str(path) in store.last_error
    d.mkdir()
    assert store.flush() and not store.dirty and store.last_error == ""
    assert "KU = 1.5" in path.read_text()


def test_the_file_is_replaced_whole(tmp_path):
    path = tmp_path / "store.toml"
    t = table()
    store = ParamStore(t, str(path))
    t.set("WP_KU", 1.5)
    store.flush()
    inode = os.stat(path).st_ino
    t.set("WP_KU", 1.75)
    store.flush()
    assert os.stat(path).st_ino != inode                     # a new file renamed over the old one
    assert [p.name for p in tmp_path.iterdir()] == ["store.toml"]   # no temporary left behind


def test_store_paths_that_cannot_be_written_are_refused_at_start(tmp_path):
    check_store_path(str(tmp_path / "new.toml"))             # does not exist yet: fine
    with pytest.raises(ParamError, match="is a directory"):
        check_store_path(str(tmp_path))
    with pytest.raises(ParamError, match="does not exist"):
        check_store_path(str(tmp_path / "no" / "such" / "x.toml"))
