"""QGC WPL 110 text missions, as MAVProxy (``wp save``) and Mission Planner write them.

- First line ``QGC WPL 110``; then one item per line, 12 tab-separated columns:
  ``seq current frame command p1 p2 p3 p4 x(lat) y(lon) z(alt) autocontinue``.
- Seq 0 is home (its lat/lon/alt become ``Mission.home``); seq 1..N are the waypoints.
"""
from __future__ import annotations

import math
from pathlib import Path

from gcs.missions.model import Home, Mission, MissionFileError, MissionItem, check_item

__all__ = ["read_wpl", "write_wpl", "HEADER"]

HEADER = "QGC WPL 110"
_COLUMNS = ("seq", "current", "frame", "command", "param1", "param2", "param3", "param4", "x", "y", "z",
            "autocontinue")


def read_wpl(path: str | Path, text: str) -> Mission:
    lines = text.splitlines()
    if not lines or not lines[0].strip().startswith("QGC WPL"):
        raise MissionFileError(path, 1, None, f"not a QGC WPL file (first line must be '{HEADER}')")
    version = lines[0].split()[-1]
    if version != "110":
        raise MissionFileError(path, 1, None, f"WPL version {version} is not supported (only 110)")
    home: Home | None = None
    items: list[MissionItem] = []
    expected_seq = 0
    for lineno, raw in enumerate(lines[1:], start=2):
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        cols = raw.split("\t") if "\t" in raw else raw.split()
        cols = [c.strip() for c in cols if c.strip() != ""]
        if len(cols) != len(_COLUMNS):
            raise MissionFileError(path, lineno, None, f"expected {len(_COLUMNS)} columns, found {len(cols)}")
        vals = []
        for name, c in zip(_COLUMNS, cols):
            try:
                vals.append(float(c))
            except ValueError:
                raise MissionFileError(path, lineno, name, f"{c!r} is not a number") from None
        seq, frame, command = vals[0], vals[2], vals[3]
        for name, v in (("seq", seq), ("frame", frame), ("command", command)):
            if not v.is_integer():
                raise MissionFileError(path, lineno, name, f"{v:g} is not an integer")
        if int(seq) != expected_seq:
            raise MissionFileError(path, lineno, "seq", f"{int(seq)} out of order (expected {expected_seq})")
        expected_seq += 1
        if seq == 0:
            lat, lon, alt = vals[8], vals[9], vals[10]
            if not Home.valid(lat, lon):
                raise MissionFileError(path, lineno, "home", f"{lat:g},{lon:g} out of range")
            home = Home(lat, lon, alt if math.isfinite(alt) else 0.0)
            continue
        item = MissionItem(frame=int(frame), command=int(command), hold_s=vals[4], radius_m=vals[5],
                           x=vals[8], y=vals[9], z=vals[10])
        items.append(check_item(path, lineno, f"item {int(seq)}", item))
    if not items:
        raise MissionFileError(path, None, None, "no waypoints (seq 1..N) in the file")
    return Mission(items=tuple(items), home=home, source=str(path))


def write_wpl(mission: Mission, home: Home | None = None) -> str:
    """The mission as WPL 110 text; local items are written as they are (frame 1, x/y/z in metres)."""
    home = mission.home or home or Home(0.0, 0.0, 0.0)
    out = [HEADER, _row(0, 1, 0, 16, 0, 0, 0, 0, home.lat_deg, home.lon_deg, home.alt_m)]
    for seq, it in enumerate(mission.items, start=1):
        out.append(_row(seq, 0, it.frame, it.command, it.hold_s, it.radius_m, 0.0, 0.0, it.x, it.y, it.z))
    return "\n".join(out) + "\n"


def _row(seq, current, frame, command, p1, p2, p3, p4, x, y, z) -> str:
    return "\t".join([str(seq), str(current), str(frame), str(command), f"{p1:.6f}", f"{p2:.6f}", f"{p3:.6f}",
                      f"{p4:.6f}", f"{x:.8f}", f"{y:.8f}", f"{z:.6f}", "1"])
