"""QGroundControl ``.plan`` missions (JSON, ``fileType: Plan``, mission version 2).

- ``mission.items``: ``SimpleItem`` entries with ``command`` (16), ``frame``, ``params`` [7]
  (hold, radius, pass radius, yaw, lat, lon, alt) and ``autoContinue``; complex items (surveys) are refused.
- ``mission.plannedHomePosition``: [lat, lon, alt] becomes ``Mission.home``.
- Errors name the line of the JSON object at fault (the decoder below records where each object starts).
- Keys: a key that is not one QGroundControl writes but is close to one (``plannedHomePositon``) is a misspelling
  and refused, naming it and the key meant; other unknown keys are ignored, as QGroundControl ignores them (a
  newer QGroundControl may write more).
"""
from __future__ import annotations

import difflib
import json
import json.decoder
import json.scanner
import math
from pathlib import Path

from gcs.missions.model import Home, Mission, MissionFileError, MissionItem, check_item

__all__ = ["read_plan", "write_plan"]

MAV_TYPE_SUBMARINE = 12
MAV_AUTOPILOT_ARDUPILOTMEGA = 3


class _Obj(dict):
    """A JSON object that remembers the line it starts on."""
    line = 0


def _decoder(text: str) -> json.JSONDecoder:
    dec = json.JSONDecoder()

    def parse_object(s_and_end, *args, **kwargs):
        s, end = s_and_end
        value, new_end = json.decoder.JSONObject(s_and_end, *args, **kwargs)
        obj = _Obj(value)
        obj.line = s.count("\n", 0, end) + 1
        return obj, new_end

    dec.parse_object = parse_object
    dec.scan_once = json.scanner.py_make_scanner(dec)   # the C scanner would bypass parse_object
    return dec


# the keys QGroundControl writes (PlanMasterController, MissionController, SimpleMissionItem)
_TOP_KEYS = ("fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints")
_MISSION_KEYS = ("version", "firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed", "items",
                 "plannedHomePosition", "globalPlanAltitudeMode")
_ITEM_KEYS = ("type", "autoContinue", "command", "doJumpId", "frame", "params", "AltitudeMode", "Altitude",
              "AMSLAltAboveTerrain")


def _check_keys(path, obj: dict, known: tuple, label: str) -> None:
    """A misspelt key (close to a known one that is absent) is a MissionFileError naming both."""
    for key in obj:
        if key in known:
            continue
        meant = [k for k in difflib.get_close_matches(key, known, n=3, cutoff=0.8) if k not in obj]
        if meant:
            where = f"{label}.{key}" if label else key
            raise MissionFileError(path, getattr(obj, "line", None), where,
                                   f"unknown key (misspelt {meant[0]}?)")


def _number(path, line, field, value, allow_null=False) -> float:
    if value is None and allow_null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MissionFileError(path, line, field, f"{json.dumps(value)} is not a number")
    return float(value)


def read_plan(path: str | Path, text: str) -> Mission:
    try:
        doc = _decoder(text).decode(text)
    except json.JSONDecodeError as e:
        raise MissionFileError(path, e.lineno, None, f"invalid JSON: {e.msg} (column {e.colno})") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(path, 1, "fileType", "not a QGroundControl plan (fileType must be \"Plan\")")
    _check_keys(path, doc, _TOP_KEYS, "")
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise MissionFileError(path, getattr(doc, "line", 1), "mission", "missing or not an object")
    mline = getattr(mission, "line", 1)
    _check_keys(path, mission, _MISSION_KEYS, "mission")
    home = None
    php = mission.get("plannedHomePosition")
    if php is not None:
        if not isinstance(php, list) or len(php) < 2:
            raise MissionFileError(path, mline, "mission.plannedHomePosition", "expected [lat, lon, alt]")
        lat = _number(path, mline, "mission.plannedHomePosition[0]", php[0])
        lon = _number(path, mline, "mission.plannedHomePosition[1]", php[1])
        alt = _number(path, mline, "mission.plannedHomePosition[2]", php[2], allow_null=True) if len(php) > 2 else 0.0
        if not Home.valid(lat, lon):
            raise MissionFileError(path, mline, "mission.plannedHomePosition", f"{lat:g},{lon:g} out of range")
        home = Home(lat, lon, alt if math.isfinite(alt) else 0.0)
    raw_items = mission.get("items")
    if not isinstance(raw_items, list):
        raise MissionFileError(path, mline, "mission.items", "missing or not a list")
    items = []
    for i, raw in enumerate(raw_items):
        label = f"mission.items[{i}]"
        line = getattr(raw, "line", mline)
        if not isinstance(raw, dict):
            raise MissionFileError(path, line, label, "not an object")
        _check_keys(path, raw, _ITEM_KEYS, label)
        if raw.get("type") != "SimpleItem":
            raise MissionFileError(path, line, f"{label}.type",
                                   f"{json.dumps(raw.get('type'))} is not supported (only SimpleItem)")
        for key in ("command", "frame", "params"):
            if key not in raw:
                raise MissionFileError(path, line, f"{label}.{key}", "missing")
        command = _number(path, line, f"{label}.command", raw["command"])
        frame = _number(path, line, f"{label}.frame", raw["frame"])
        params = raw["params"]
        if not isinstance(params, list) or len(params) != 7:
            raise MissionFileError(path, line, f"{label}.params", "expected a list of 7 numbers")
        p = [_number(path, line, f"{label}.params[{k}]", v, allow_null=(k in (2, 3))) for k, v in enumerate(params)]
        item = MissionItem(frame=int(frame), command=int(command), hold_s=p[0], radius_m=p[1], x=p[4], y=p[5], z=p[6])
        items.append(check_item(path, line, label, item))
    if not items:
        raise MissionFileError(path, mline, "mission.items", "no waypoints")
    return Mission(items=tuple(items), home=home, source=str(path))


def write_plan(mission: Mission, home: Home | None = None) -> str:
    """The mission as a QGroundControl plan; local items keep frame 1 with x/y/z in metres."""
    home = mission.home or home or Home(0.0, 0.0, 0.0)
    items = []
    for k, it in enumerate(mission.items, start=1):
        items.append({
            "AMSLAltAboveTerrain": None, "Altitude": it.z, "AltitudeMode": 1, "autoContinue": True,
            "command": it.command, "doJumpId": k, "frame": it.frame,
            "params": [it.hold_s, it.radius_m, 0, None, it.x, it.y, it.z], "type": "SimpleItem"})
    doc = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "auv-gcs",
        "mission": {"cruiseSpeed": 1.0, "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA, "hoverSpeed": 0.5,
                    "items": items, "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_m],
                    "vehicleType": MAV_TYPE_SUBMARINE, "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    return json.dumps(doc, indent=4) + "\n"
