"""The gains file: PID and LQR gains designed offline (``python -m firmware_py.design``), loaded at start.

- ``load_gains(path=None)``: read and validate a gains file (``None``: the packaged ``data/gains.toml``).
- ``save_gains(gains, path)``: write one (numbers round-trip exactly).
- ``Gains``: ``pid["speed"|"heading"|"depth"|"pitch"]`` -> ``PidGains(kp, ki, kd, kb)``,
  ``lqr_lon`` (3 x 7) and ``lqr_lat`` (1 x 3) numpy arrays, ``source``, and every extra key kept as is.

File format (TOML, ``format_version = 1``)::

    format_version = 1
    source = "paper" | "sitl" | "hand"
    [pid.speed]    kp, ki, kd         (kd = 0 for a PI; optional kb = back-calculation gain, 1/s)
    [pid.heading]  kp, ki, kd
    [pid.depth]    kp, ki, kd
    [pid.pitch]    kp, ki, kd
    [lqr.longitudinal] states = ["u","w","q","theta","z","int_u","int_theta"], inputs = ["tau1","tau3","tau5"],
                       K = [[..7..], [..7..], [..7..]]
    [lqr.lateral]  states = ["v","r","psi"], inputs = ["tau6"], K = [[..3..]]

The control law is u = -K x with x the deviations of eqs. (21)-(26). Units: N, N m, m, m/s, rad, rad/s.
Extra keys (filter coefficients, design notes, margins) are allowed anywhere and are written back unchanged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from auv_common.tomlfile import read_toml

__all__ = ["Gains", "PidGains", "GainsError", "load_gains", "save_gains", "default_gains_path",
           "LON_STATES", "LON_INPUTS", "LAT_STATES", "LAT_INPUTS", "PID_LOOPS", "SOURCES", "FORMAT_VERSION"]

FORMAT_VERSION = 1
SOURCES = ("paper", "sitl", "hand")
PID_LOOPS = ("speed", "heading", "depth", "pitch")
LON_STATES = ("u", "w", "q", "theta", "z", "int_u", "int_theta")
LON_INPUTS = ("tau1", "tau3", "tau5")
LAT_STATES = ("v", "r", "psi")
LAT_INPUTS = ("tau6",)
KB_DEFAULT = 1.0          # 1/s, back-calculation gain when the file gives none


class GainsError(ValueError):
    """A gains file could not be read or is invalid; the message is one line naming the file and key."""


@dataclass(slots=True)
class PidGains:
    """One PID loop's gains (output units per error unit)."""
    kp: float = 0.0
    ki: float = 0.0
    kd: float = 0.0
    kb: float = KB_DEFAULT    # back-calculation anti-windup gain, 1/s
    extra: dict = field(default_factory=dict)

    def __getitem__(self, key: str) -> float:
        if key in ("kp", "ki", "kd", "kb"):
            return getattr(self, key)
        return self.extra[key]


@dataclass(slots=True)
class Gains:
    """Everything in a gains file. ``lqr_lon`` is 3 x 7 (LON_INPUTS x LON_STATES), ``lqr_lat`` 1 x 3."""
    pid: dict
    lqr_lon: np.ndarray
    lqr_lat: np.ndarray
    source: str = "hand"
    extra: dict = field(default_factory=dict)       # unknown top-level keys, kept for save
    lqr_extra: dict = field(default_factory=dict)   # unknown keys in [lqr.*] and [lqr], kept for save

    def copy(self) -> "Gains":
        return Gains(pid={k: PidGains(v.kp, v.ki, v.kd, v.kb, dict(v.extra)) for k, v in self.pid.items()},
                     lqr_lon=self.lqr_lon.copy(), lqr_lat=self.lqr_lat.copy(), source=self.source,
                     extra=_deepcopy(self.extra), lqr_extra=_deepcopy(self.lqr_extra))


def default_gains_path() -> Path:
    return Path(str(resources.files("firmware_py.config").joinpath("data/gains.toml")))


def load_gains(path=None) -> Gains:
    """Read and validate a gains file; ``None`` reads the packaged one. Raises ``GainsError``."""
    path = default_gains_path() if path is None else Path(path)
    _, data = read_toml(path, GainsError)
    return _from_dict(data, str(path))


def _from_dict(data: dict, where: str) -> Gains:
    def fail(key: str, msg: str):
        raise GainsError(f"{where}: {key}: {msg}")

    data = _deepcopy(data)
    ver = data.pop("format_version", None)
    if ver is None:
        fail("format_version", "missing")
    if isinstance(ver, bool) or ver != FORMAT_VERSION:
        fail("format_version", f"{ver!r} is not supported (expected {FORMAT_VERSION})")
    source = data.pop("source", None)
    if source not in SOURCES:
        fail("source", f"{source!r} is not one of {', '.join(SOURCES)}")
    pid_tab = data.pop("pid", None)
    if not isinstance(pid_tab, dict):
        fail("pid", "missing table")
    pid = {}
    for loop in PID_LOOPS:
        t = pid_tab.pop(loop, None)
        if not isinstance(t, dict):
            fail(f"pid.{loop}", "missing table")
        vals = {}
        for key in ("kp", "ki", "kd", "kb"):
            if key not in t:
                if key == "kb":
                    vals[key] = KB_DEFAULT
                    continue
                fail(f"pid.{loop}.{key}", "missing")
            v = t.pop(key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                fail(f"pid.{loop}.{key}", f"{v!r} is not a finite number")
            if v < 0:
                fail(f"pid.{loop}.{key}", f"{v!r} is negative (gains are magnitudes; signs are in the laws)")
            vals[key] = float(v)
        pid[loop] = PidGains(extra=t, **vals)
    if pid_tab:
        fail(f"pid.{next(iter(pid_tab))}", "unknown loop (expected speed, heading, depth, pitch)")
    lqr_tab = data.pop("lqr", None)
    if not isinstance(lqr_tab, dict):
        fail("lqr", "missing table")
    lon = _matrix(lqr_tab, "longitudinal", LON_STATES, LON_INPUTS, fail)
    lat = _matrix(lqr_tab, "lateral", LAT_STATES, LAT_INPUTS, fail)
    return Gains(pid=pid, lqr_lon=lon, lqr_lat=lat, source=source, extra=data, lqr_extra=lqr_tab)


def _matrix(lqr_tab: dict, name: str, states, inputs, fail) -> np.ndarray:
    key = f"lqr.{name}"
    t = lqr_tab.get(name)
    if not isinstance(t, dict):
        fail(key, "missing table")
    if list(t.get("states", [])) != list(states):
        fail(f"{key}.states", f"{t.get('states')!r} is not {list(states)!r}")
    if list(t.get("inputs", [])) != list(inputs):
        fail(f"{key}.inputs", f"{t.get('inputs')!r} is not {list(inputs)!r}")
    k = t.get("K")
    shape = (len(inputs), len(states))
    ok = (isinstance(k, list) and len(k) == shape[0]
          and all(isinstance(row, list) and len(row) == shape[1] for row in k))
    if not ok:
        fail(f"{key}.K", f"must be {shape[0]} rows of {shape[1]} numbers")
    for row in k:
        for v in row:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                fail(f"{key}.K", f"{v!r} is not a finite number")
    t2 = dict(t)
    for kk in ("states", "inputs", "K"):
        t2.pop(kk, None)
    lqr_tab[name] = t2          # what is left is extra
    return np.array(k, dtype=float).reshape(shape)


def save_gains(gains, path) -> None:
    """Write ``gains`` (a ``Gains``, or a dict shaped like the file) as a gains file."""
    if isinstance(gains, dict):
        gains = _from_dict(gains, "<dict>")
    if not isinstance(gains, Gains):
        raise GainsError(f"save_gains: expected Gains, got {type(gains).__name__}")
    # validate by round trip through the same checks as load
    doc = to_dict(gains)
    _from_dict(doc, str(path))
    Path(path).write_text(_dumps(doc), encoding="utf-8")


def to_dict(gains: Gains) -> dict:
    """The file's content as nested dicts (the inverse of reading it)."""
    doc: dict = {"format_version": FORMAT_VERSION, "source": gains.source}
    doc["pid"] = {loop: {"kp": g.kp, "ki": g.ki, "kd": g.kd, "kb": g.kb, **_deepcopy(g.extra)}
                  for loop, g in gains.pid.items()}
    lqr = _deepcopy(gains.lqr_extra)
    lon = dict(lqr.get("longitudinal", {}))
    lat = dict(lqr.get("lateral", {}))
    lqr["longitudinal"] = {"states": list(LON_STATES), "inputs": list(LON_INPUTS),
                           "K": np.asarray(gains.lqr_lon, dtype=float).tolist(), **lon}
    lqr["lateral"] = {"states": list(LAT_STATES), "inputs": list(LAT_INPUTS),
                      "K": np.asarray(gains.lqr_lat, dtype=float).tolist(), **lat}
    doc["lqr"] = lqr
    for k, v in gains.extra.items():
        doc.setdefault(k, _deepcopy(v))
    return doc


def _deepcopy(v):
    if isinstance(v, dict):
        return {k: _deepcopy(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_deepcopy(x) for x in v]
    return v


# ----- a small TOML writer for nested tables of numbers, strings, booleans and arrays -----

def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        r = repr(v)
        return r if ("." in r or "e" in r) else r + ".0"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, np.ndarray):
        return _value(v.tolist())
    if isinstance(v, (np.floating, np.integer)):
        return _value(v.item())
    raise GainsError(f"cannot write a value of type {type(v).__name__}")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _value(k)


def _dumps(doc: dict) -> str:
    lines: list[str] = ["# Gains for the auv-autopilot core (u = -K x for the LQR; see firmware_py/config/gains.py)"]

    def table(prefix: str, t: dict) -> None:
        scalars = [(k, v) for k, v in t.items() if not isinstance(v, dict)]
        subs = [(k, v) for k, v in t.items() if isinstance(v, dict)]
        if prefix and (scalars or not subs):
            lines.append("")
            lines.append(f"[{prefix}]")
        for k, v in scalars:
            lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in subs:
            table(f"{prefix}.{_key(k)}" if prefix else _key(k), v)

    table("", doc)
    return "\n".join(lines) + "\n"
