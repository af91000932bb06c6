"""Mission files: QGroundControl .plan, QGC WPL 110 (MAVProxy, Mission Planner), and local NED tables (TOML, CSV).

- ``load_mission(path)`` -> ``Mission``; raises ``MissionFileError`` (one line: file, line, field) and reads
  the whole file before anything is returned, so nothing is ever uploaded from a file that fails to parse.
- ``save_mission(mission, path, home=None)``: the format follows the file name's extension.
- ``table1_path()``: the paper's Table 1 mission shipped with the package.
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path

from gcs.missions.local import read_csv, read_toml, write_csv, write_toml
from gcs.missions.model import (CMD_NAV_WAYPOINT, FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_LOCAL_NED, Home,
                                Mission, MissionFileError, MissionItem, frame_name)
from gcs.missions.plan import read_plan, write_plan
from gcs.missions.wpl import read_wpl, write_wpl

__all__ = ["Mission", "MissionItem", "Home", "MissionFileError", "load_mission", "save_mission", "table1_path",
           "format_of", "FRAME_GLOBAL", "FRAME_GLOBAL_RELATIVE_ALT", "FRAME_LOCAL_NED", "CMD_NAV_WAYPOINT",
           "frame_name", "FORMATS"]

FORMATS = {".plan": "plan", ".waypoints": "wpl", ".wpl": "wpl", ".txt": "wpl", ".toml": "toml", ".csv": "csv"}
_READERS = {"plan": read_plan, "wpl": read_wpl, "toml": read_toml, "csv": read_csv}
_WRITERS = {"plan": write_plan, "wpl": write_wpl, "toml": write_toml, "csv": write_csv}


def table1_path() -> Path:
    """The packaged Table 1 mission (local NED, origin at home)."""
    return Path(str(resources.files("gcs.missions") / "table1.toml"))


def format_of(path: str | Path, text: str | None = None) -> str:
    """'plan' | 'wpl' | 'toml' | 'csv', from the extension, or sniffed from the content when it is unknown."""
    fmt = FORMATS.get(Path(path).suffix.lower())
    if fmt is None and text is not None:
        head = text.lstrip()[:64]
        fmt = "wpl" if head.startswith("QGC WPL") else "plan" if head.startswith("{") else None
    if fmt is None:
        raise MissionFileError(path, None, None, "unknown mission format (use .plan, .waypoints, .toml or .csv)")
    return fmt


def load_mission(path: str | Path) -> Mission:
    """Read and validate a whole mission file."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise MissionFileError(path, None, None, f"cannot read: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise MissionFileError(path, None, None, "not a text file (UTF-8)") from None
    fmt = format_of(path, text)
    if fmt == "plan" and text.lstrip().startswith("QGC WPL"):
        fmt = "wpl"
    return _READERS[fmt](path, text)


def save_mission(mission: Mission, path: str | Path, home: Home | None = None) -> str:
    """Write ``mission`` in the format of ``path``'s extension; a local table needs a local mission
    (global items are converted about ``mission.home`` or ``home``). Returns the format name."""
    fmt = format_of(path)
    if fmt in ("toml", "csv") and not mission.is_local:
        origin = mission.home or home
        if origin is None:
            raise ValueError("a global mission needs a home to be written as a local table")
        mission = mission.to_local(origin)
    Path(path).write_text(_WRITERS[fmt](mission, home), encoding="utf-8")
    return fmt
