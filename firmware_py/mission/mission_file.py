"""The mission kept across restarts (ArduPilot keeps it in its storage): ``auv-firmware --mission-store FILE``.

- ``save_mission(path, items)``: the waypoints (``MissionItem``, items 1..N of the store) as TOML, one
  ``[[waypoint]]`` table each with its MAVLink fields: ``frame``, ``command``, ``param1``..``param4``, ``x``,
  ``y`` (degrees in global frames, metres in MAV_FRAME_LOCAL_NED), ``z`` and ``autocontinue``; written under a
  temporary name beside the file, then renamed over it, so a crash never leaves half a mission.
- ``load_mission(path)``: those fields back, each checked for type (``MissionFileError``: one line naming the
  file, the waypoint and the field). The values are then validated like an upload (``MissionStore.decode``), about
  this start's home and limits: a global waypoint stays where it was on the globe, a local one moves with home.

Home is not stored: it is the vehicle's own (``--home``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from auv_common.tomlfile import read_toml, write_atomic

__all__ = ["MissionFileError", "save_mission", "load_mission", "FIELDS"]

FIELDS = ("frame", "command", "param1", "param2", "param3", "param4", "x", "y", "z", "autocontinue")
_INTS = ("frame", "command", "autocontinue")
_HEADER = "# auv-firmware mission store: the waypoints of the active mission (items 1..N; home is the vehicle's)"


class MissionFileError(ValueError):
    """A mission store that cannot be read; the message is one line naming the file, waypoint and field."""


def save_mission(path, items: Sequence) -> None:
    """Write the waypoints ``items`` (objects with the ``FIELDS`` attributes) atomically."""
    path = Path(path)
    out = [_HEADER, ""]
    for it in items:
        out.append("[[waypoint]]")
        for f in FIELDS:
            v = getattr(it, f)
            out.append(f"{f} = {int(v) if f in _INTS else repr(float(v))}")     # repr: nan, inf are TOML too
        out.append("")
    write_atomic(path, "\n".join(out) + "\n")


def load_mission(path) -> list[dict]:
    """The stored waypoints as dicts of ``FIELDS`` (types checked, values not yet validated)."""
    path = Path(path)
    _text, data = read_toml(path, MissionFileError)
    extra = set(data) - {"waypoint"}
    if extra:
        raise MissionFileError(f"{path}: unknown key {sorted(extra)[0]!r} (expected [[waypoint]] tables)")
    rows = data.get("waypoint", [])
    if not isinstance(rows, list):
        raise MissionFileError(f"{path}: waypoint must be an array of tables ([[waypoint]])")
    out = []
    for i, row in enumerate(rows, 1):
        where = f"{path}: waypoint {i}"
        if not isinstance(row, dict):
            raise MissionFileError(f"{where}: not a table")
        unknown = set(row) - set(FIELDS)
        if unknown:
            raise MissionFileError(f"{where}: unknown field {sorted(unknown)[0]!r}")
        item = {}
        for f in FIELDS:
            if f not in row:
                raise MissionFileError(f"{where}.{f}: missing")
            v = row[f]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise MissionFileError(f"{where}.{f}: {v!r} is not a number")
            if f in _INTS and not isinstance(v, int):
                raise MissionFileError(f"{where}.{f}: {v!r} is not an integer")
            item[f] = v
        out.append(item)
    return out
