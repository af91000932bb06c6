"""The parameter table: one declaration per tunable, served to TOML files and to MAVLink PARAM_* alike.

- ``ParamDef``: name (<= 16 chars, UPPER_SNAKE; it is the MAVLink ``param_id``), default, units, range, doc.
- ``ParamTable``: append-only declaration order (the MAVLink ``param_index``; an index is never reused),
  ``get``/``set`` with validation (``ParamError``, value unchanged), ``bind`` to plain attributes that the
  hot step reads, ``on_change`` listeners for slow-path rebuilds, ``load_toml``/``dump_toml``.
- ``build_default_table()``: every parameter the autopilot core uses (vehicle, thrusters, guidance,
  station keeping, allocation, controller selection, PID gains, limits).

TOML layout: ``[GROUP] KEY = value`` is the parameter ``GROUP_KEY`` (the group is the text before the
first underscore); a top-level ``NAME = value`` is the parameter ``NAME``.

Usage::

    table = build_default_table()
    table.bind("WP_KU", guidance, "k_u")          # set() then writes guidance.k_u
    table.on_change(lambda name, value: ...)      # called after every accepted change
    table.load_toml("auv.toml")                   # all-or-nothing: a bad key or value changes nothing
    table.set("ALLOC_BETA", 0.02)
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

from auv_common.tomlfile import read_toml

__all__ = ["ParamDef", "ParamError", "ParamTable", "build_default_table", "CORE_PARAMS", "PID_PARAM_MAP",
           "NAME_MAX"]

NAME_MAX = 16                               # MAVLink param_id is char[16]
_NAME_RE = re.compile(r"^[A-Z][A-Z0-9_]*$")


class ParamError(ValueError):
    """A parameter name, value or file was refused; the message is one line naming what is wrong."""


@dataclass(frozen=True, slots=True)
class ParamDef:
    """One tunable. ``name`` is the MAVLink param_id (<= 16 chars, UPPER_SNAKE)."""
    name: str
    default: float
    units: str
    lo: float
    hi: float
    doc: str
    integer: bool = False

    def check(self, value) -> float:
        """The value as a float if it is acceptable for this parameter, else ``ParamError``."""
        if isinstance(value, bool):
            value = float(value)
        if not isinstance(value, (int, float)):
            raise ParamError(f"{self.name}: value {value!r} is not a number")
        v = float(value)
        if not math.isfinite(v):
            raise ParamError(f"{self.name}: value {v} is not finite")
        if v < self.lo or v > self.hi:
            raise ParamError(f"{self.name}: value {v:g} is out of range [{self.lo:g}, {self.hi:g}]"
                             + (f" {self.units}" if self.units else ""))
        if self.integer and v != math.floor(v):
            raise ParamError(f"{self.name}: value {v:g} is not an integer")
        return v


def _check_def(d: ParamDef) -> None:
    if not isinstance(d, ParamDef):
        raise ParamError(f"not a ParamDef: {d!r}")
    if len(d.name) > NAME_MAX or not _NAME_RE.match(d.name):
        raise ParamError(f"{d.name!r}: a parameter name is UPPER_SNAKE of at most {NAME_MAX} characters")
    if not (d.lo <= d.hi):
        raise ParamError(f"{d.name}: range [{d.lo}, {d.hi}] is empty")
    d.check(d.default)


class ParamTable:
    """Declared parameters in declaration order (the MAVLink index), their values, bindings and listeners.

    Setting is the slow path: ``set`` validates, stores, writes every bound attribute and then calls the
    listeners. The hot step never touches the table; it reads the plain attributes the table writes.
    """

    def __init__(self) -> None:
        self._defs: list[ParamDef] = []
        self._index: dict[str, int] = {}
        self._values: list[float] = []
        self._binds: dict[str, list[tuple[object, str]]] = {}
        self._listeners: list[Callable[[str, float], None]] = []

    # ----- declaration -----
    def declare(self, defs: Iterable[ParamDef]) -> None:
        """Append parameters (all or none). A name may be declared once; order is never changed."""
        defs = list(defs)
        seen = set()
        for d in defs:
            _check_def(d)
            if d.name in self._index or d.name in seen:
                raise ParamError(f"{d.name}: declared twice")
            seen.add(d.name)
        for d in defs:
            self._index[d.name] = len(self._defs)
            self._defs.append(d)
            self._values.append(float(d.default))

    def __len__(self) -> int:
        return len(self._defs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def names(self) -> list[str]:
        """Names in declaration order (index order)."""
        return [d.name for d in self._defs]

    def index(self, name: str) -> int:
        return self._lookup(name)

    def name_at(self, i: int) -> str:
        if not isinstance(i, int) or isinstance(i, bool) or not 0 <= i < len(self._defs):
            raise ParamError(f"parameter index {i!r} is out of range [0, {len(self._defs) - 1}]")
        return self._defs[i].name

    def defs(self, name: str) -> ParamDef:
        return self._defs[self._lookup(name)]

    def _lookup(self, name: str) -> int:
        try:
            return self._index[name]
        except (KeyError, TypeError):
            raise ParamError(f"unknown parameter {name!r}") from None

    # ----- values -----
    def get(self, name: str) -> float:
        return self._values[self._lookup(name)]

    def set(self, name: str, value) -> float:
        """Validate and store; write bound attributes; notify listeners. Returns the stored value."""
        i = self._lookup(name)
        v = self._defs[i].check(value)
        self._values[i] = v
        self._apply(name, v)
        return v

    def values(self) -> dict[str, float]:
        """A copy of every value, by name, in declaration order."""
        return {d.name: v for d, v in zip(self._defs, self._values)}

    def bind(self, name: str, obj: object, attr: str) -> None:
        """From now on (and at once) ``set(name, v)`` also does ``setattr(obj, attr, v)``."""
        self._lookup(name)
        self._binds.setdefault(name, []).append((obj, attr))
        v = self.get(name)
        setattr(obj, attr, int(v) if self.defs(name).integer else v)

    def on_change(self, callback: Callable[[str, float], None]) -> None:
        """``callback(name, value)`` after every accepted change (slow path: rebuilds, mode switches)."""
        self._listeners.append(callback)

    def _apply(self, name: str, v: float) -> None:
        integer = self.defs(name).integer
        for obj, attr in self._binds.get(name, ()):
            setattr(obj, attr, int(v) if integer else v)
        for cb in self._listeners:
            cb(name, v)

    # ----- files -----
    def load_toml(self, path) -> list[str]:
        """Read ``[GROUP] KEY = v`` (and top-level ``NAME = v``) and set them all, or none on any error.

        Returns the names that were set. Errors name the file, the line when it can be found, and the key.
        """
        pending = self.read_toml(path)
        for name, val in pending:
            self.set(name, val)
        return [name for name, _ in pending]

    def read_toml(self, path) -> list[tuple[str, float]]:
        """The ``(name, value)`` pairs of a parameter file, every one validated, none set.

        Raises ``ParamError`` naming the file, the line when it can be found, and the key.
        """
        path = Path(path)
        text, data = read_toml(path, ParamError)
        lines = text.splitlines()
        pending: list[tuple[str, float]] = []
        for top_key, top_val in data.items():
            if isinstance(top_val, dict):
                for key, val in top_val.items():
                    where = _find_line(lines, key, group=top_key)
                    if isinstance(val, dict):
                        raise ParamError(f"{path}{where}: [{top_key}.{key}] nested tables are not parameters")
                    name = self._checked(path, where, f"{top_key}_{key}", val)
                    pending.append((name, self.defs(name).check(val)))
            else:
                where = _find_line(lines, top_key, group=None)
                name = self._checked(path, where, top_key, top_val)
                pending.append((name, self.defs(name).check(top_val)))
        return pending

    def _checked(self, path: Path, where: str, name: str, val) -> str:
        if name not in self._index:
            raise ParamError(f"{path}{where}: unknown parameter {name}")
        try:
            self.defs(name).check(val)
        except ParamError as e:
            raise ParamError(f"{path}{where}: {e}") from None
        return name

    def dump_toml(self, path, values: dict[str, float] | None = None,
                  header: str = "auv-autopilot parameters") -> None:
        """Write every value (or only ``values``, by name) as ``[GROUP] KEY = v``, with units, range and doc
        as comments, in declaration order."""
        Path(path).write_text(self.toml_text(values, header), encoding="utf-8")

    def toml_text(self, values: dict[str, float] | None = None, header: str = "auv-autopilot parameters") -> str:
        """The text ``dump_toml`` writes."""
        groups: dict[str, list[ParamDef]] = {}
        for d in self._defs:
            if values is not None and d.name not in values:
                continue
            group = d.name.split("_", 1)[0] if "_" in d.name else ""
            groups.setdefault(group, []).append(d)

        def value(name: str) -> float:
            return self.get(name) if values is None else values[name]

        out = [f"# {header}: [GROUP] KEY = value is the parameter GROUP_KEY", ""]
        for d in groups.pop("", []):
            out += _dump_line(d, d.name, value(d.name))
        for group, defs in groups.items():
            out.append(f"[{group}]")
            for d in defs:
                out += _dump_line(d, d.name.split("_", 1)[1], value(d.name))
            out.append("")
        return "\n".join(out) + "\n"


def _fmt(v: float, integer: bool) -> str:
    if integer:
        return str(int(v))
    r = repr(float(v))
    return r if ("." in r or "e" in r or "n" in r) else r + ".0"


def _dump_line(d: ParamDef, key: str, v: float) -> list[str]:
    units = f" [{d.units}]" if d.units else ""
    return [f"# {d.doc}{units}, range {d.lo:g}..{d.hi:g}, default {_fmt(d.default, d.integer)}",
            f"{key} = {_fmt(v, d.integer)}"]


def _find_line(lines: list[str], key: str, group: str | None) -> str:
    """':N' for the line that assigns ``key`` (inside ``[group]`` when given), '' if it cannot be found."""
    current = None
    key_re = re.compile(r"^\s*[\"']?" + re.escape(key) + r"[\"']?\s*=")
    for n, ln in enumerate(lines, 1):
        s = ln.strip()
        m = re.match(r"^\[\s*([^\]]+?)\s*\]", s)
        if m and not s.startswith("[["):
            current = m.group(1).strip("\"'")
            continue
        if current == group and key_re.match(ln):
            return f":{n}"
    return ""


# ----------------------------------------------------------------------------------------------------
# The core's parameters. Append only: a MAVLink index is never reused (retired names keep a tombstone).

_DEG = "deg"

CORE_PARAMS: tuple[ParamDef, ...] = (
    # vehicle and thrusters (agree with the plant's vehicle file; the firmware never reads it)
    ParamDef("VEH_LENGTH", 2.4, "m", 0.5, 20.0, "Vehicle length L; the default circle of acceptance is 2 L (eq. 3)"),
    ParamDef("THR_ARM_A", 0.8, "m", 0.05, 10.0, "Arm of the vertical thrusters about the CG along x: M = a (T3 - T2)"),
    ParamDef("THR_ARM_B", 0.3, "m", 0.05, 10.0, "Arm of the horizontal thrusters about the CG along y: N = b (T0 - T1)"),
    ParamDef("THR_FWD_MAX", 120.0, "N", 1.0, 2000.0, "Largest forward thrust of one thruster"),
    ParamDef("THR_REV_MAX", 85.0, "N", 1.0, 2000.0, "Largest reverse thrust of one thruster (a magnitude)"),
    # guidance (eqs. 2-7)
    ParamDef("WP_RADIUS", 0.0, "m", 0.0, 500.0, "Default circle of acceptance rho_k (eq. 3); 0 means 2 x VEH_LENGTH"),
    ParamDef("WP_DEPTH_TOL", 1.0, "m", 0.05, 50.0, "Depth tolerance rho_z of the acceptance test (eq. 6)"),
    ParamDef("WP_KU", 0.8, "m/s", 0.0, 3.0, "Upper limit k_u of the reference speed (eq. 4)"),
    ParamDef("WP_KS", 1.0, "m", 0.01, 100.0, "Distance scale k_s of the reference speed law (eq. 4)"),
    ParamDef("WP_PITCH_MAX", 17.0, _DEG, 1.0, 45.0, "Clamp of theta_r (eq. 5); below the 20 deg validity limit, leaving room for overshoot"),
    ParamDef("SK_RADIUS", 0.0, "m", 0.0, 500.0, "Station-keeping neighbourhood radius (eq. 7); 0 means the waypoint's circle"),
    ParamDef("SK_HYST", 1.0, "m", 0.0, 50.0, "Station-keeping hysteresis: leave beyond radius+hyst, re-enter at the radius"),
    ParamDef("SK_BRAKE", 1.0, "", 0.0, 1.0, "Inside the neighbourhood: 1 = speed loop holds u = 0, 0 = speed loop off", True),
    # allocation (eq. 27)
    ParamDef("ALLOC_BETA", 0.05, "1/(N m)", 0.0, 10.0, "Exponential allocation law tau1' = tau1 exp(-beta |tau6|) (eq. 27)"),
    # control
    ParamDef("CTL_TYPE", 0.0, "", 0.0, 1.0, "Controller: 0 = PID (eqs. 10-19), 1 = LQR (eqs. 20-26)", True),
    ParamDef("CTL_Z_ERR_MAX", 1.5, "m", 0.1, 100.0, "Clamp of the depth error fed to the depth loop (keeps pitch within limits)"),
    ParamDef("CTL_Z_TRIM", 0.0, "N", -500.0, 500.0, "Heave feed-forward against residual buoyancy (positive down)"),
    ParamDef("CTL_U_FF", 5.0, "N s/m", 0.0, 1000.0, "LQR surge trim, linear part: tau1_0 = CTL_U_FF u_d + CTL_U_FF_QUAD abs(u_d) u_d (the steady drag, -X_u)"),
    ParamDef("CTL_DT_MAX", 0.2, "s", 0.001, 10.0, "Longest step the integrators accept (a longer dt is clamped)"),
    # PID gains: the defaults here are placeholders; build_default_table takes them from the gains file
    ParamDef("PID_SPD_KP", 136.0, "N s/m", 0.0, 1e5, "Speed PI proportional gain (eq. 10)"),
    ParamDef("PID_SPD_KI", 7.4, "N/m", 0.0, 1e5, "Speed PI integral gain (eq. 10)"),
    ParamDef("PID_SPD_KB", 1.0, "1/s", 0.0, 50.0, "Speed PI back-calculation gain (anti-windup)"),
    ParamDef("PID_SPD_IMAX", 240.0, "N", 0.0, 5000.0, "Speed PI integrator limit"),
    ParamDef("PID_HDG_KP", 60.0, "N m/rad", 0.0, 1e5, "Heading PD proportional gain (eq. 13)"),
    ParamDef("PID_HDG_KD", 150.0, "N m s/rad", 0.0, 1e5, "Heading PD yaw-rate gain (eq. 13)"),
    ParamDef("PID_DEP_KP", 60.0, "N/m", 0.0, 1e5, "Depth PD proportional gain (eq. 17)"),
    ParamDef("PID_DEP_KD", 150.0, "N s/m", 0.0, 1e5, "Depth PD derivative gain (eq. 17)"),
    ParamDef("PID_PIT_KP", 300.0, "N m/rad", 0.0, 1e5, "Pitch PID proportional gain (eq. 19)"),
    ParamDef("PID_PIT_KI", 30.0, "N m/(rad s)", 0.0, 1e5, "Pitch PID integral gain (eq. 19)"),
    ParamDef("PID_PIT_KD", 300.0, "N m s/rad", 0.0, 1e5, "Pitch PID derivative gain (eq. 19)"),
    ParamDef("PID_PIT_KB", 1.0, "1/s", 0.0, 50.0, "Pitch PID back-calculation gain (anti-windup)"),
    ParamDef("PID_PIT_IMAX", 200.0, "N m", 0.0, 5000.0, "Pitch PID integrator limit"),
    # LQR integrator limits (eqs. 22-23)
    ParamDef("LQR_IU_MAX", 20.0, "m", 0.0, 1e4, "Limit of the LQR surge integrator int(u - u_d) (eq. 22)"),
    ParamDef("LQR_ITH_MAX", 5.0, "rad s", 0.0, 1e4, "Limit of the LQR pitch integrator int(theta - theta_r) (eq. 23)"),
    # appended (issue 11): the heading and depth loops' integrators, the LQR's quadratic surge trim, the pilot's leashes
    ParamDef("PID_HDG_KI", 0.0, "N m/(rad s)", 0.0, 1e5, "Heading loop integral gain (0: the paper's PD, eq. 13)"),
    ParamDef("PID_HDG_KB", 1.0, "1/s", 0.0, 50.0, "Heading loop back-calculation gain (anti-windup)"),
    ParamDef("PID_DEP_KI", 0.0, "N/(m s)", 0.0, 1e5, "Depth loop integral gain (0: the paper's PD, eq. 17)"),
    ParamDef("PID_DEP_KB", 1.0, "1/s", 0.0, 50.0, "Depth loop back-calculation gain (anti-windup)"),
    ParamDef("CTL_U_FF_QUAD", 12.3295, "kg/m", 0.0, 1000.0, "LQR surge trim, quadratic part (the steady drag, -X_uu); see CTL_U_FF"),
    ParamDef("PILOT_Z_LEASH", 1.0, "m", 0.1, 20.0, "ALT_HOLD: the heave stick moves the held depth at most this far beyond the vehicle's"),
    ParamDef("PILOT_HDG_LEASH", 30.0, _DEG, 1.0, 180.0, "STABILIZE, ALT_HOLD: the yaw stick moves the held heading at most this far ahead of the vehicle's"),
    ParamDef("PILOT_STOP_S", 0.25, "s", 0.0, 5.0, "Stick released: the held heading/depth is reset to the vehicle's plus its rate times this"),
)

# Gains-file entries behind the PID_* parameters: (parameter, loop, key).
PID_PARAM_MAP: tuple[tuple[str, str, str], ...] = (
    ("PID_SPD_KP", "speed", "kp"), ("PID_SPD_KI", "speed", "ki"), ("PID_SPD_KB", "speed", "kb"),
    ("PID_HDG_KP", "heading", "kp"), ("PID_HDG_KI", "heading", "ki"), ("PID_HDG_KD", "heading", "kd"),
    ("PID_HDG_KB", "heading", "kb"),
    ("PID_DEP_KP", "depth", "kp"), ("PID_DEP_KI", "depth", "ki"), ("PID_DEP_KD", "depth", "kd"),
    ("PID_DEP_KB", "depth", "kb"),
    ("PID_PIT_KP", "pitch", "kp"), ("PID_PIT_KI", "pitch", "ki"), ("PID_PIT_KD", "pitch", "kd"),
    ("PID_PIT_KB", "pitch", "kb"),
)


def build_default_table(gains=None) -> ParamTable:
    """A table with every core parameter declared.

    Parameters
    ----------
    gains : firmware_py.config.gains.Gains, optional
        Its PID gains become the defaults of the ``PID_*`` parameters (the gains file is the first layer:
        defaults <- gains file <- parameter file <- command line); None: the packaged gains file.
    """
    if gains is None:
        from firmware_py.config.gains import load_gains
        gains = load_gains()
    defs = list(CORE_PARAMS)
    if gains is not None:
        by_name = {d.name: i for i, d in enumerate(defs)}
        for pname, loop, key in PID_PARAM_MAP:
            i = by_name[pname]
            d = defs[i]
            v = float(getattr(gains.pid[loop], key))
            d.check(v)
            defs[i] = ParamDef(d.name, v, d.units, d.lo, d.hi, d.doc, d.integer)
    table = ParamTable()
    table.declare(defs)
    return table
