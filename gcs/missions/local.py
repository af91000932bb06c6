"""Local NED waypoint tables in metres (TOML and CSV), like the paper's Table 1.

TOML::

    format_version = 1
    [home]                 # optional: where the table's origin is (lat_deg, lon_deg)
    lat_deg = 38.40
    lon_deg = -9.30
    [[waypoint]]
    x = 10.0               # north, m
    y = 20.0               # east, m
    z = 10.0               # depth, m (positive down)
    radius_m = 0.0         # optional: circle of acceptance (0: the vehicle's default, 2 L)
    hold_s = 0.0           # optional: hold time at the waypoint

CSV: a header naming the columns ``x,y,z`` and optionally ``radius_m,hold_s``; ``#`` starts a comment line.
The origin of a local table is home.
"""
from __future__ import annotations

import csv
import io
import math
import re
import tomllib
from pathlib import Path

from gcs.missions.model import FRAME_LOCAL_NED, Home, Mission, MissionFileError, MissionItem, check_item

__all__ = ["read_toml", "write_toml", "read_csv", "write_csv"]

_REQUIRED = ("x", "y", "z")
_OPTIONAL = ("radius_m", "hold_s")
_TOML_TOP = {"format_version", "home", "waypoint", "name", "description"}


def _toml_line(text: str, table_index: int, key: str | None) -> int | None:
    """Line of the ``table_index``-th ``[[waypoint]]`` header, or of ``key`` inside that table."""
    lines = text.splitlines()
    seen = -1
    for n, ln in enumerate(lines, start=1):
        if re.match(r"\s*\[\[\s*waypoint\s*\]\]", ln):
            seen += 1
            if seen == table_index:
                if key is None:
                    return n
                for m, ln2 in enumerate(lines[n:], start=n + 1):
                    if re.match(r"\s*\[", ln2):
                        break
                    if re.match(rf"\s*{re.escape(key)}\s*=", ln2):
                        return m
                return n
    return None


def _finite(path, line, field, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MissionFileError(path, line, field, f"{v!r} is not a number")
    v = float(v)
    if not math.isfinite(v):
        raise MissionFileError(path, line, field, "not a finite number")
    return v


def read_toml(path: str | Path, text: str) -> Mission:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"line (\d+)", str(e))
        raise MissionFileError(path, int(m.group(1)) if m else None, None, f"invalid TOML: {e}") from None
    for key in doc:
        if key not in _TOML_TOP:
            raise MissionFileError(path, _key_line(text, key), key,
                                   f"unknown key (expected one of {', '.join(sorted(_TOML_TOP))})")
    version = doc.get("format_version", 1)
    if version != 1:
        raise MissionFileError(path, _key_line(text, "format_version"), "format_version", f"{version!r} is not 1")
    home = None
    if "home" in doc:
        h = doc["home"]
        hline = _key_line(text, "[home]")
        if not isinstance(h, dict):
            raise MissionFileError(path, hline, "home", "expected a table with lat_deg, lon_deg")
        for key in h:
            if key not in ("lat_deg", "lon_deg", "alt_m"):
                raise MissionFileError(path, hline, f"home.{key}", "unknown key (lat_deg, lon_deg, alt_m)")
        try:
            lat = _finite(path, hline, "home.lat_deg", h["lat_deg"])
            lon = _finite(path, hline, "home.lon_deg", h["lon_deg"])
        except KeyError as e:
            raise MissionFileError(path, hline, f"home.{e.args[0]}", "missing") from None
        if not Home.valid(lat, lon):
            raise MissionFileError(path, hline, "home", f"{lat:g},{lon:g} out of range")
        home = Home(lat, lon, _finite(path, hline, "home.alt_m", h.get("alt_m", 0.0)))
    wps = doc.get("waypoint")
    if not isinstance(wps, list) or not wps:
        raise MissionFileError(path, None, "waypoint", "no [[waypoint]] tables")
    items = []
    for i, wp in enumerate(wps):
        label = f"waypoint[{i}]"
        for key in wp:
            if key not in _REQUIRED + _OPTIONAL:
                raise MissionFileError(path, _toml_line(text, i, key), f"{label}.{key}",
                                       "unknown key (x, y, z, radius_m, hold_s)")
        vals = {}
        for key in _REQUIRED:
            if key not in wp:
                raise MissionFileError(path, _toml_line(text, i, None), f"{label}.{key}", "missing")
            vals[key] = _finite(path, _toml_line(text, i, key), f"{label}.{key}", wp[key])
        for key in _OPTIONAL:
            vals[key] = _finite(path, _toml_line(text, i, key), f"{label}.{key}", wp.get(key, 0.0))
        item = MissionItem(frame=FRAME_LOCAL_NED, x=vals["x"], y=vals["y"], z=vals["z"],
                           radius_m=vals["radius_m"], hold_s=vals["hold_s"])
        items.append(check_item(path, _toml_line(text, i, None), label, item))
    name = doc.get("name", "")
    return Mission(items=tuple(items), home=home, source=str(path), meta={"name": name} if name else {})


def _key_line(text: str, key: str) -> int | None:
    pat = re.escape(key) if key.startswith("[") else rf"{re.escape(key)}\s*="
    for n, ln in enumerate(text.splitlines(), start=1):
        if re.match(rf"\s*{pat}", ln):
            return n
    return None


def write_toml(mission: Mission, home: Home | None = None) -> str:
    """A local mission as TOML; global items must be converted with ``Mission.to_local`` first."""
    _require_local(mission)
    home = mission.home or home
    out = ["# Local NED waypoints: x north m, y east m, z depth m (down); origin at home", "format_version = 1"]
    if home is not None:
        out += ["", "[home]", f"lat_deg = {home.lat_deg!r}", f"lon_deg = {home.lon_deg!r}"]
        if home.alt_m:
            out.append(f"alt_m = {home.alt_m!r}")
    for it in mission.items:
        out += ["", "[[waypoint]]", f"x = {it.x!r}", f"y = {it.y!r}", f"z = {it.z!r}"]
        if it.radius_m:
            out.append(f"radius_m = {it.radius_m!r}")
        if it.hold_s:
            out.append(f"hold_s = {it.hold_s!r}")
    return "\n".join(out) + "\n"


def read_csv(path: str | Path, text: str) -> Mission:
    rows = [(n, ln) for n, ln in enumerate(text.splitlines(), start=1)
            if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        raise MissionFileError(path, None, None, "empty CSV (expected a header x,y,z[,radius_m,hold_s])")
    hline, header = rows[0]
    cols = [c.strip() for c in next(csv.reader([header]))]
    for c in cols:
        if c not in _REQUIRED + _OPTIONAL:
            raise MissionFileError(path, hline, c, "unknown column (x, y, z, radius_m, hold_s)")
    for c in _REQUIRED:
        if c not in cols:
            raise MissionFileError(path, hline, c, "missing column in the header")
    if len(set(cols)) != len(cols):
        raise MissionFileError(path, hline, None, "a column is named twice")
    items = []
    for n, ln in rows[1:]:
        cells = [c.strip() for c in next(csv.reader([ln]))]
        if len(cells) != len(cols):
            raise MissionFileError(path, n, None, f"expected {len(cols)} values, found {len(cells)}")
        vals = {"radius_m": 0.0, "hold_s": 0.0}
        for c, cell in zip(cols, cells):
            try:
                v = float(cell)
            except ValueError:
                raise MissionFileError(path, n, c, f"{cell!r} is not a number") from None
            if not math.isfinite(v):
                raise MissionFileError(path, n, c, "not a finite number")
            vals[c] = v
        item = MissionItem(frame=FRAME_LOCAL_NED, x=vals["x"], y=vals["y"], z=vals["z"],
                           radius_m=vals["radius_m"], hold_s=vals["hold_s"])
        items.append(check_item(path, n, f"waypoint {len(items) + 1}", item))
    if not items:
        raise MissionFileError(path, hline, None, "no waypoint rows after the header")
    return Mission(items=tuple(items), source=str(path))


def write_csv(mission: Mission, home: Home | None = None) -> str:
    _require_local(mission)
    buf = io.StringIO()
    buf.write("# Local NED waypoints: x north m, y east m, z depth m (down); origin at home\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["x", "y", "z", "radius_m", "hold_s"])
    for it in mission.items:
        w.writerow([repr(it.x), repr(it.y), repr(it.z), repr(it.radius_m), repr(it.hold_s)])
    return buf.getvalue()


def _require_local(mission: Mission) -> None:
    if not mission.is_local:
        raise ValueError("a local table holds LOCAL_NED items only: convert with Mission.to_local(home) first")
