"""The vehicle file: one TOML file holds every parameter of the plant, each with its unit.

- ``SCHEMA``      every entry: section, name, unit, one-line meaning, admissible range
- ``read(path)``  parse and validate a file -> flat ``{name: float}``; ``VehicleFileError`` names the entry
- ``dumps(params, header)``  the TOML text of a parameter set, one commented line per entry (used by
  ``python -m sitl.identify --write``, so the shipped file and the schema cannot drift apart)
- ``check_mass_matrix(params)``  M = M_RB + M_A must be positive definite (block by block)

Names follow SNAME (1950) as in Fossen (2011): ``X_udot`` is the added mass dX/d(udot) (negative for a
real body), ``Y_v`` the linear damping derivative dY/dv (negative when it damps), and so on. The body frame
has its origin at the centre of gravity (r_g = 0), x forward, y starboard, z down.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

__all__ = ["VehicleFileError", "Entry", "SCHEMA", "NAMES", "default_path", "read", "parse", "dumps",
           "check_mass_matrix"]


class VehicleFileError(ValueError):
    """A vehicle file that cannot be used; the message is one line and names the file and the entry."""


POS = "> 0"      # strictly positive
NEG = "< 0"      # strictly negative
NONPOS = "<= 0"  # zero or negative (added mass, damping derivatives)
NONNEG = ">= 0"
ANY = "any"


@dataclass(frozen=True, slots=True)
class Entry:
    section: str
    name: str
    unit: str
    doc: str
    rule: str = ANY


SCHEMA: tuple[Entry, ...] = (
    # geometry
    Entry("geometry", "length_m", "m", "overall length of the vehicle", POS),
    Entry("geometry", "hull_height_m", "m", "vertical extent of the displacing hulls, centred on the CB (free surface)", POS),
    Entry("geometry", "hull_y_m", "m", "hull axes at y = y_b -+ hull_y_m (free-surface buoyancy stations)", NONNEG),
    Entry("geometry", "station_x_m", "m", "buoyancy stations at x = x_b -+ station_x_m on each hull (free surface)", NONNEG),
    Entry("geometry", "arm_horizontal_m", "m", "b: horizontal thrusters at y = -b (0 port) and +b (1 starboard)", POS),
    Entry("geometry", "arm_vertical_m", "m", "a: vertical thrusters at x = +a (2 fore) and -a (3 aft)", POS),
    # rigid body (origin at CG, principal axes)
    Entry("rigid_body", "m", "kg", "mass of the vehicle in air, free-flooded water included", POS),
    Entry("rigid_body", "Ix", "kg m^2", "roll moment of inertia about the CG", POS),
    Entry("rigid_body", "Iy", "kg m^2", "pitch moment of inertia about the CG", POS),
    Entry("rigid_body", "Iz", "kg m^2", "yaw moment of inertia about the CG", POS),
    # hydrostatics
    Entry("hydrostatics", "rho", "kg/m^3", "sea water density", POS),
    Entry("hydrostatics", "g", "m/s^2", "gravitational acceleration", POS),
    Entry("hydrostatics", "volume", "m^3", "displaced volume when fully submerged (B = rho g volume)", POS),
    Entry("hydrostatics", "x_b", "m", "centre of buoyancy, x (forward of the CG)", ANY),
    Entry("hydrostatics", "y_b", "m", "centre of buoyancy, y (starboard of the CG)", ANY),
    Entry("hydrostatics", "z_b", "m", "centre of buoyancy, z (below the CG; negative = CB above CG)", ANY),
    # added mass (M_A = -[...]; N_vdot = Y_rdot and M_wdot = Z_qdot by symmetry of M_A)
    Entry("added_mass", "X_udot", "kg", "surge added mass", NONPOS),
    Entry("added_mass", "Y_vdot", "kg", "sway added mass", NONPOS),
    Entry("added_mass", "Y_rdot", "kg m", "sway-yaw added mass (= N_vdot)", ANY),
    Entry("added_mass", "Z_wdot", "kg", "heave added mass", NONPOS),
    Entry("added_mass", "Z_qdot", "kg m", "heave-pitch added mass (= M_wdot)", ANY),
    Entry("added_mass", "K_pdot", "kg m^2", "roll added inertia", NONPOS),
    Entry("added_mass", "M_qdot", "kg m^2", "pitch added inertia", NONPOS),
    Entry("added_mass", "N_rdot", "kg m^2", "yaw added inertia", NONPOS),
    # linear damping at rest
    Entry("damping", "X_u", "N s/m", "linear surge damping", NONPOS),
    Entry("damping", "Y_v", "N s/m", "linear sway damping at rest", NONPOS),
    Entry("damping", "Z_w", "N s/m", "linear heave damping at rest", NONPOS),
    Entry("damping", "K_p", "N m s", "linear roll damping", NONPOS),
    Entry("damping", "M_q", "N m s", "linear pitch damping at rest", NONPOS),
    Entry("damping", "N_r", "N m s", "linear yaw damping at rest", NONPOS),
    # speed-dependent (lift and cross-flow) terms, proportional to the surge speed
    Entry("damping", "Y_uv", "kg/m", "sway cross-flow damping, Y = Y_uv |u| v", NONPOS),
    Entry("damping", "Y_ur", "kg", "sway force from yaw rate, Y = Y_ur u r", ANY),
    Entry("damping", "Z_uw", "kg/m", "heave cross-flow damping, Z = Z_uw |u| w", NONPOS),
    Entry("damping", "Z_uq", "kg", "heave force from pitch rate, Z = Z_uq u q", ANY),
    Entry("damping", "M_uw", "kg", "pitch moment from heave (lift aft of the CG), M = M_uw u w", ANY),
    Entry("damping", "M_uq", "kg m", "pitch damping from lift, M = M_uq u q", ANY),
    Entry("damping", "N_uv", "kg", "yaw moment from sway (lift aft of the CG), N = N_uv u v", ANY),
    Entry("damping", "N_ur", "kg m", "yaw moment from yaw rate at speed, N = N_ur u r", ANY),
    # quadratic damping
    Entry("damping", "X_uu", "kg/m", "quadratic surge drag, X = X_uu |u| u", NONPOS),
    Entry("damping", "Y_vv", "kg/m", "quadratic sway drag, Y = Y_vv |v| v", NONPOS),
    Entry("damping", "Z_ww", "kg/m", "quadratic heave drag, Z = Z_ww |w| w", NONPOS),
    Entry("damping", "K_pp", "kg m^2", "quadratic roll damping, K = K_pp |p| p", NONPOS),
    Entry("damping", "M_qq", "kg m^2", "quadratic pitch damping, M = M_qq |q| q", NONPOS),
    Entry("damping", "N_rr", "kg m^2", "quadratic yaw damping, N = N_rr |r| r", NONPOS),
    # thrusters
    Entry("thrusters", "thrust_max_n", "N", "largest forward thrust of one thruster", POS),
    Entry("thrusters", "thrust_min_n", "N", "largest reverse thrust of one thruster (negative)", NEG),
    Entry("thrusters", "time_constant_s", "s", "first-order thruster lag; 0 = no thruster dynamics", NONNEG),
)

NAMES: tuple[str, ...] = tuple(e.name for e in SCHEMA)
_BY_NAME = {e.name: e for e in SCHEMA}
_SECTIONS: dict[str, list[Entry]] = {}
for _e in SCHEMA:
    _SECTIONS.setdefault(_e.section, []).append(_e)

_RULES = {
    POS: (lambda v: v > 0.0, "must be > 0"),
    NEG: (lambda v: v < 0.0, "must be < 0"),
    NONPOS: (lambda v: v <= 0.0, "must be <= 0"),
    NONNEG: (lambda v: v >= 0.0, "must be >= 0"),
    ANY: (lambda v: True, ""),
}


def default_path() -> Path:
    """The packaged vehicle file ``sitl/vehicles/double_hull.toml``."""
    return Path(str(resources.files("sitl").joinpath("vehicles/double_hull.toml")))


def read(path: str | Path | None = None) -> dict[str, float]:
    """Read and validate a vehicle file.

    Parameters
    ----------
    path : str or Path or None
        The TOML file; None -> the packaged ``double_hull.toml``.

    Returns
    -------
    dict
        ``{name: float}`` for every entry of ``SCHEMA``.

    Raises
    ------
    VehicleFileError
        One line naming the file and what is wrong (unreadable, not TOML, missing, unknown,
        non-numeric, non-finite or out-of-range entry, mass matrix not positive definite).
    """
    p = default_path() if path is None else Path(path)
    label = p.name
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise VehicleFileError(f"vehicle file {p}: cannot read it ({e.strerror or e})") from None
    except UnicodeDecodeError:
        raise VehicleFileError(f"vehicle file {p}: not UTF-8 text") from None
    return parse(text, label)


def parse(text: str, label: str = "<string>") -> dict[str, float]:
    """Validate vehicle-file TOML text (see ``read``); ``label`` names the file in messages."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise VehicleFileError(f"vehicle file {label}: not valid TOML ({e})") from None
    out: dict[str, float] = {}
    for key, val in doc.items():
        if key not in _SECTIONS:
            raise VehicleFileError(f"vehicle file {label}: unknown section or entry '{key}' "
                                   f"(sections: {', '.join(_SECTIONS)})")
        if not isinstance(val, dict):
            raise VehicleFileError(f"vehicle file {label}: '{key}' must be a [section] table")
        for name, v in val.items():
            entry = _BY_NAME.get(name)
            if entry is None or entry.section != key:
                hint = f" (it belongs in [{entry.section}])" if entry is not None else ""
                raise VehicleFileError(f"vehicle file {label}: unknown entry [{key}] {name}{hint}")
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise VehicleFileError(f"vehicle file {label}: entry [{key}] {name} must be a number "
                                       f"in {entry.unit}, got {type(v).__name__}")
            fv = float(v)
            if not math.isfinite(fv):
                raise VehicleFileError(f"vehicle file {label}: entry [{key}] {name} = {v} is not finite")
            ok, why = _RULES[entry.rule]
            if not ok(fv):
                raise VehicleFileError(f"vehicle file {label}: entry [{key}] {name} = {fv:g} {why} "
                                       f"({entry.unit}, {entry.doc})")
            out[name] = fv
    for entry in SCHEMA:
        if entry.name not in out:
            raise VehicleFileError(f"vehicle file {label}: missing entry [{entry.section}] {entry.name} "
                                   f"({entry.unit}, {entry.doc})")
    check_mass_matrix(out, label)
    return out


def check_mass_matrix(params: dict[str, float], label: str = "<parameters>") -> None:
    """Raise ``VehicleFileError`` unless M = M_RB + M_A is positive definite.

    M is block diagonal (surge | sway-yaw | heave-pitch | roll), so each block is checked on its own and the
    message names the entry that breaks it: the diagonal one when a diagonal term is not positive, else the
    cross term.
    """
    pr = params
    checks = (
        ("surge", pr["m"] - pr["X_udot"], None, None, ("X_udot",), None),
        ("roll", pr["Ix"] - pr["K_pdot"], None, None, ("K_pdot",), None),
        ("sway-yaw", pr["m"] - pr["Y_vdot"], pr["Iz"] - pr["N_rdot"], -pr["Y_rdot"], ("Y_vdot", "N_rdot"), "Y_rdot"),
        ("heave-pitch", pr["m"] - pr["Z_wdot"], pr["Iy"] - pr["M_qdot"], -pr["Z_qdot"], ("Z_wdot", "M_qdot"), "Z_qdot"),
    )
    for block, d1, d2, cross, diag_names, cross_name in checks:
        if not d1 > 0.0:
            name = diag_names[0]
            raise VehicleFileError(f"vehicle file {label}: mass matrix not positive definite in the {block} block "
                                   f"(entry [{_BY_NAME[name].section}] {name} = {pr[name]:g})")
        if d2 is None:
            continue
        if not d2 > 0.0:
            name = diag_names[1]
            raise VehicleFileError(f"vehicle file {label}: mass matrix not positive definite in the {block} block "
                                   f"(entry [{_BY_NAME[name].section}] {name} = {pr[name]:g})")
        if not d1 * d2 - cross * cross > 0.0:
            raise VehicleFileError(f"vehicle file {label}: mass matrix not positive definite in the {block} block "
                                   f"(entry [added_mass] {cross_name} = {pr[cross_name]:g} is too large for "
                                   f"{diag_names[0]} and {diag_names[1]})")


def _fmt(v: float) -> str:
    """Shortest exact text of a float that TOML reads back bit for bit."""
    s = repr(float(v))
    return s if ("." in s or "e" in s or "n" in s) else s + ".0"


def dumps(params: dict[str, float], header: str = "", notes: dict[str, str] | None = None) -> str:
    """TOML text of a full parameter set, one line per entry: ``name = value  # [unit] meaning``.

    ``notes`` may add a short remark per entry (e.g. where the number comes from).
    """
    notes = notes or {}
    lines = [f"# {h}".rstrip() for h in header.splitlines()] if header else []
    for section, entries in _SECTIONS.items():
        lines.append("")
        lines.append(f"[{section}]")
        width = max(len(f"{e.name} = {_fmt(params[e.name])}") for e in entries)
        for e in entries:
            left = f"{e.name} = {_fmt(params[e.name])}"
            note = notes.get(e.name)
            lines.append(f"{left:<{width}}  # [{e.unit}] {e.doc}" + (f"; {note}" if note else ""))
    return "\n".join(lines) + "\n"
