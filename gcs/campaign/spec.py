"""The campaign file (TOML): what is flown, how often, and the distributions of the perturbed world.

- ``load_spec(path_or_name) -> Spec``: a file, or the name of a spec shipped in ``gcs/campaign/specs/``
  (``paper``); every error is a ``SpecError`` whose one-line message names the file and the key.
- ``Spec.world(k) -> World``: the draws of run k, from its own stream ``SeedSequence(seed).spawn(runs)[k]``, so
  run k is the same world whatever the worker count, the backend or the order of completion, and every
  controller and group flies run k in that same world (common random numbers).

The format is documented in docs/campaign.md. Distributions (a bare number is ``fixed``):

    { dist = "fixed", value = V }
    { dist = "uniform", low = A, high = B }   or  { dist = "uniform", rel = R }  (nominal x (1 + U(-R, R)))
                                              or  { dist = "uniform", abs = D }  (nominal + U(-D, D))
    { dist = "normal", mean = M, sd = S }     or  rel = R (sd = R |nominal|) / abs = S (sd = S), mean nominal;
                                              trunc = C cuts it at mean +- C sd (inverse-CDF draw, one number)
    { dist = "choice", values = [..], weights = [..] }
"""
from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.special import ndtr, ndtri

from gcs.missions import MissionFileError, load_mission, table1_path
from gcs.missions.model import FRAME_LOCAL_NED, Mission, MissionItem
from sitl import vehicle_file

__all__ = ["SpecError", "Spec", "World", "Dist", "load_spec", "spec_names", "SPEC_DIR"]

SPEC_DIR = "specs"
CONTROLLERS = ("pid", "lqr")
_TOP = {"name", "description", "runs", "seed", "controllers", "station_keep_s", "rate_hz", "batch_runs",
        "timeout_s", "wall_limit_s", "params", "group", "missions", "vehicle", "current", "thrusters", "initial",
        "report", "sensors"}
_CURRENT = {"speed_m_s", "direction_deg", "gm_sigma_m_s", "gm_tau_s"}
_THRUSTERS = {"efficiency", "degraded_thruster", "degraded_efficiency", "lag_s", "fail_probability",
              "fail_time_s", "fail_thruster", "fail_efficiency"}
_INITIAL = {"north_m", "east_m", "heading_deg", "speed_m_s"}
_RANDOM = {"waypoints", "leg_m", "depth_m", "turn_deg", "surface_last"}
_SECTIONS = {e.section for e in vehicle_file.SCHEMA}
_DERIVED = {"buoyancy_margin_n"}     # sets volume: B - W = margin


class SpecError(ValueError):
    """A campaign file that cannot be used; the message is one line naming the file and the key."""


def spec_names() -> list[str]:
    """The names of the specs shipped in the package (``auv-campaign run NAME``)."""
    d = resources.files("gcs.campaign") / SPEC_DIR
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


@dataclass(frozen=True)
class Dist:
    """One distribution over a quantity whose nominal value is ``nominal`` (see the module docstring)."""
    kind: str
    a: float = 0.0
    b: float = 0.0
    rel: float | None = None
    absolute: float | None = None
    trunc: float | None = None
    values: tuple = ()
    weights: tuple | None = None

    def draw(self, rng: np.random.Generator, nominal: float = 0.0):
        k = self.kind
        if k == "fixed":
            return self.a
        if k == "choice":
            i = int(rng.choice(len(self.values), p=self.weights)) if self.weights else int(rng.integers(len(self.values)))
            return self.values[i]
        if k == "uniform":
            u = float(rng.random())
            if self.rel is not None:
                return nominal * (1.0 + self.rel * (2.0 * u - 1.0))
            if self.absolute is not None:
                return nominal + self.absolute * (2.0 * u - 1.0)
            return self.a + (self.b - self.a) * u
        # normal
        mean = nominal if self.rel is not None or self.absolute is not None else self.a
        sd = self.rel * abs(nominal) if self.rel is not None else (self.absolute if self.absolute is not None else self.b)
        u = float(rng.random())
        if self.trunc is not None:
            lo = float(ndtr(-self.trunc))
            u = lo + (1.0 - 2.0 * lo) * u
        u = min(max(u, 1e-300), 1.0 - 1e-16)
        return mean + sd * float(ndtri(u))

    @property
    def random(self) -> bool:
        return self.kind != "fixed"

    def bounds(self, nominal: float = 0.0) -> tuple[float, float]:
        """The smallest and largest value it can draw (inf for an untruncated normal)."""
        k = self.kind
        if k == "fixed":
            return self.a, self.a
        if k == "choice":
            nums = [v for v in self.values if isinstance(v, (int, float))]
            return (min(nums), max(nums)) if nums else (math.nan, math.nan)
        if k == "uniform":
            if self.rel is not None:
                lo, hi = nominal * (1 - self.rel), nominal * (1 + self.rel)
                return min(lo, hi), max(lo, hi)
            if self.absolute is not None:
                return nominal - self.absolute, nominal + self.absolute
            return self.a, self.b
        mean = nominal if self.rel is not None or self.absolute is not None else self.a
        sd = self.rel * abs(nominal) if self.rel is not None else (self.absolute if self.absolute is not None else self.b)
        c = self.trunc if self.trunc is not None else math.inf
        return mean - c * sd, mean + c * sd


def _num(v, key: str, err) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        err(key, f"expected a finite number, got {v!r}")
    return float(v)


def parse_dist(v, key: str, err, allow_strings: bool = False) -> Dist:
    """A distribution from its TOML value (a number or an inline table)."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return Dist("fixed", a=_num(v, key, err))
    if isinstance(v, str) and allow_strings:
        return Dist("fixed", a=v)
    if not isinstance(v, dict):
        err(key, f"expected a number or a distribution table {{ dist = ... }}, got {v!r}")
    kind = v.get("dist")
    allowed = {"fixed": {"value"}, "uniform": {"low", "high", "rel", "abs"},
               "normal": {"mean", "sd", "rel", "abs", "trunc"}, "choice": {"values", "weights"}}
    if kind not in allowed:
        err(f"{key}.dist", f"expected one of fixed, uniform, normal, choice, got {kind!r}")
    extra = set(v) - allowed[kind] - {"dist"}
    if extra:
        err(f"{key}.{sorted(extra)[0]}", f"not a parameter of a {kind} distribution")
    if kind == "fixed":
        if "value" not in v:
            err(f"{key}.value", "missing")
        return Dist("fixed", a=_num(v["value"], f"{key}.value", err))
    if kind == "choice":
        vals = v.get("values")
        if not isinstance(vals, list) or not vals:
            err(f"{key}.values", "expected a non-empty list")
        for i, x in enumerate(vals):
            if not (isinstance(x, (int, float)) and not isinstance(x, bool)) and not (allow_strings and isinstance(x, str)):
                err(f"{key}.values[{i}]", f"expected a number, got {x!r}")
        w = v.get("weights")
        if w is not None:
            if not isinstance(w, list) or len(w) != len(vals):
                err(f"{key}.weights", "expected one weight per value")
            w = [_num(x, f"{key}.weights", err) for x in w]
            if any(x < 0 for x in w) or sum(w) <= 0:
                err(f"{key}.weights", "weights must be >= 0 and not all 0")
            s = sum(w)
            w = tuple(x / s for x in w)
        return Dist("choice", values=tuple(vals), weights=w)
    rel = _num(v["rel"], f"{key}.rel", err) if "rel" in v else None
    ab = _num(v["abs"], f"{key}.abs", err) if "abs" in v else None
    if rel is not None and rel < 0:
        err(f"{key}.rel", f"negative spread {rel:g}")
    if ab is not None and ab < 0:
        err(f"{key}.abs", f"negative spread {ab:g}")
    if kind == "uniform":
        given = [n for n in ("low", "rel", "abs") if n in v]
        if len(given) != 1 or (("low" in v) != ("high" in v)):
            err(key, "a uniform distribution takes low and high, or rel, or abs")
        if "low" in v:
            lo, hi = _num(v["low"], f"{key}.low", err), _num(v["high"], f"{key}.high", err)
            if lo > hi:
                err(f"{key}.low", f"low {lo:g} is above high {hi:g}")
            return Dist("uniform", a=lo, b=hi)
        return Dist("uniform", rel=rel, absolute=ab)
    # normal
    tr = _num(v["trunc"], f"{key}.trunc", err) if "trunc" in v else None
    if tr is not None and tr <= 0:
        err(f"{key}.trunc", f"must be > 0 standard deviations, got {tr:g}")
    if rel is not None or ab is not None:
        if "mean" in v or "sd" in v or (rel is not None and ab is not None):
            err(key, "a normal distribution takes mean and sd, or rel, or abs")
        return Dist("normal", rel=rel, absolute=ab, trunc=tr)
    if "sd" not in v:
        err(f"{key}.sd", "missing")
    sd = _num(v["sd"], f"{key}.sd", err)
    if sd < 0:
        err(f"{key}.sd", f"negative spread {sd:g}")
    return Dist("normal", a=_num(v.get("mean", 0.0), f"{key}.mean", err), b=sd, trunc=tr)


@dataclass
class World:
    """The draws of one run: what every controller and group flies as run k."""
    run: int
    seed: int                      # the run's own seed: SeedSequence(seed) reproduces it
    mission_name: str
    mission: Mission
    vehicle: dict                  # the full vehicle-file parameter set
    current: dict                  # speed_m_s, direction_deg, gm_sigma_m_s, gm_tau_s
    thrusters: dict                # efficiency[4], fail_thruster, fail_time_s, fail_efficiency
    initial: dict                  # north_m, east_m, heading_deg, speed_m_s
    sensors: dict = field(default_factory=dict)     # the sampled sensor figures by name ("imu.gyro_noise": ...)
    sensor_seed: int = 0           # the plant's SensorSuite seed (its own stream: spawn key (2,) of the run's seed)
    columns: dict = field(default_factory=dict)     # the sampled quantities, one runs.csv column each


@dataclass
class Spec:
    path: str
    name: str
    description: str
    runs: int
    seed: int
    controllers: tuple
    groups: tuple                   # ((name, {param: value}), ...)
    params: dict
    station_keep_s: float
    rate_hz: float
    batch_runs: int
    timeout_s: float | None
    wall_limit_s: float
    mission_files: tuple            # ((name, Mission), ...)
    random_share: float
    random: dict                    # waypoints (lo, hi), leg_m, depth_m, turn_deg, surface_last
    vehicle: tuple                  # ((name, Dist), ...) in file order; sections expanded
    current: dict
    thrusters: dict
    initial: dict
    report_x: str | None
    text_hash: str
    nominal: dict                   # the packaged vehicle file's parameters
    sensors: object = None          # sitl.sensors.SensorSpec of [sensors] (None: no sensors, flown on the truth)
    sensor_dists: tuple = ()        # ((figure name, Dist), ...) in file order

    # --------------------------------------------------------------- labels
    def labels(self) -> list[tuple[str, str, dict]]:
        """(label, controller, params) of every (group, controller) combination; the first group's labels are the
        controller names, the others ``<controller>_<group>``."""
        out = []
        for gi, (gname, gparams) in enumerate(self.groups):
            for c in self.controllers:
                label = c if gi == 0 else f"{c}_{gname}"
                out.append((label, c, {**self.params, **gparams}))
        return out

    def run_seed(self, k: int) -> int:
        """Run k's seed: from child k of ``SeedSequence(seed).spawn(...)`` (spawn key (k,)), whatever the run count."""
        child = np.random.SeedSequence(self.seed, spawn_key=(k,))
        return int(child.generate_state(1, np.uint64)[0])

    # --------------------------------------------------------------- the world of run k
    def world(self, k: int, seed: int | None = None) -> World:
        seed = self.run_seed(k) if seed is None else seed
        rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])
        cols: dict = {}
        # mission
        if self.random_share > 0.0 and float(rng.random()) < self.random_share:
            mname, mission = "random", self._random_mission(rng)
        else:
            if len(self.mission_files) > 1:
                i = int(rng.integers(len(self.mission_files)))
            else:
                i = 0
            mname, mission = self.mission_files[i]
        cols["mission"] = mname
        # vehicle
        nominal = self.nominal
        veh = dict(nominal)
        margin = None
        for name, d in self.vehicle:
            if name == "buoyancy_margin_n":
                nom = nominal["rho"] * nominal["g"] * nominal["volume"] - nominal["m"] * nominal["g"]
                margin = float(d.draw(rng, nom))
                cols["vehicle.buoyancy_margin_n"] = margin
                continue
            veh[name] = float(d.draw(rng, nominal[name]))
            cols[f"vehicle.{name}"] = veh[name]
        if margin is not None:
            veh["volume"] = (veh["m"] * veh["g"] + margin) / (veh["rho"] * veh["g"])
        # current
        cur = {"speed_m_s": 0.0, "direction_deg": 0.0, "gm_sigma_m_s": 0.0, "gm_tau_s": 60.0}
        for key, d in self.current.items():
            cur[key] = float(d.draw(rng, cur[key]))
            cols[f"current.{key}"] = cur[key]
        # thrusters
        th = {"efficiency": [1.0, 1.0, 1.0, 1.0], "fail_thruster": -1, "fail_time_s": math.inf,
              "fail_efficiency": 0.0}
        t = self.thrusters
        if "efficiency" in t:
            for i in range(4):
                th["efficiency"][i] = float(t["efficiency"].draw(rng, 1.0))
                cols[f"thrusters.efficiency_{i}"] = th["efficiency"][i]
        if "degraded_efficiency" in t:
            j = self._thruster(t.get("degraded_thruster", "random"), rng)
            e = float(t["degraded_efficiency"].draw(rng, 1.0))
            th["efficiency"][j] *= e
            cols["thrusters.degraded_thruster"] = j
            cols["thrusters.degraded_efficiency"] = e
        if "lag_s" in t:
            veh["time_constant_s"] = float(t["lag_s"].draw(rng, nominal["time_constant_s"]))
            cols["thrusters.lag_s"] = veh["time_constant_s"]
        if "fail_probability" in t:
            fails = float(rng.random()) < t["fail_probability"]
            j = self._thruster(t.get("fail_thruster", "random"), rng)
            ft = float(t["fail_time_s"].draw(rng, 0.0)) if "fail_time_s" in t else 0.0
            fe = float(t["fail_efficiency"].draw(rng, 0.0)) if "fail_efficiency" in t else 0.0
            th["fail_thruster"] = j if fails else -1
            th["fail_time_s"] = ft if fails else math.inf
            th["fail_efficiency"] = fe
            cols["thrusters.fail_thruster"] = th["fail_thruster"]
            cols["thrusters.fail_time_s"] = ft if fails else ""
        # initial state
        ini = {"north_m": 0.0, "east_m": 0.0, "heading_deg": 0.0, "speed_m_s": 0.0}
        for key, d in self.initial.items():
            ini[key] = float(d.draw(rng, ini[key]))
            cols[f"initial.{key}"] = ini[key]
        # sensor figures: drawn last, so a spec without [sensors] draws exactly what it drew before
        figs = {}
        sensor_seed = 0
        if self.sensors is not None:
            flat = self.sensors.flat()
            for name, d in self.sensor_dists:
                figs[name] = float(d.draw(rng, flat[name]))
                cols[f"sensors.{name}"] = figs[name]
            sensor_seed = int(np.random.SeedSequence(seed, spawn_key=(2,)).generate_state(1, np.uint32)[0])
        return World(run=k, seed=seed, mission_name=mname, mission=mission, vehicle=veh, current=cur,
                     thrusters=th, initial=ini, sensors=figs, sensor_seed=sensor_seed, columns=cols)

    def column_names(self) -> list[str]:
        """The sampled-quantity columns of runs.csv, in order (those of run 0 plus any a later run adds)."""
        return list(self.world(0).columns)

    @staticmethod
    def _thruster(which, rng) -> int:
        if which == "random":
            return int(rng.integers(4))
        return int(which)

    def _random_mission(self, rng) -> Mission:
        r = self.random
        n = int(rng.integers(r["waypoints"][0], r["waypoints"][1] + 1))
        heading = float(rng.uniform(0.0, 2.0 * math.pi))
        x = y = 0.0
        items = []
        for i in range(n):
            if i > 0:
                turn = math.radians(float(rng.uniform(*r["turn_deg"])))
                heading += turn if float(rng.random()) < 0.5 else -turn
            leg = float(rng.uniform(*r["leg_m"]))
            x += leg * math.cos(heading)
            y += leg * math.sin(heading)
            z = 0.0 if (i == n - 1 and r["surface_last"]) else float(rng.uniform(*r["depth_m"]))
            items.append(MissionItem(frame=FRAME_LOCAL_NED, x=round(x, 3), y=round(y, 3), z=round(z, 3)))
        return Mission(items=tuple(items), home=self.mission_files[0][1].home if self.mission_files else None,
                       source="random")


def _resolve_path(name_or_path: str) -> tuple[Path, str]:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or "/" in name_or_path:
        return p, str(p)
    if name_or_path in spec_names():
        res = resources.files("gcs.campaign") / SPEC_DIR / f"{name_or_path}.toml"
        return Path(str(res)), name_or_path
    raise SpecError(f"{name_or_path}: no such campaign file, nor a shipped campaign "
                    f"(shipped: {', '.join(spec_names())})")


def load_spec(name_or_path: str, runs: int | None = None, seed: int | None = None) -> Spec:
    """Read and validate a campaign file or a shipped campaign's name; ``runs``/``seed`` override the spec's."""
    path, label = _resolve_path(name_or_path)
    try:
        text = path.read_text()
    except OSError as e:
        raise SpecError(f"{label}: cannot read: {e.strerror or e}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SpecError(f"{label}: not valid TOML: {e}") from None

    def err(key: str, msg: str):
        raise SpecError(f"{label}: {key}: {msg}")

    for k in data:
        if k not in _TOP:
            err(k, f"unknown key (expected one of {', '.join(sorted(_TOP))})")

    def integer(key, v, lo):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            err(key, f"expected an integer >= {lo}, got {v!r}")
        return v

    def positive(key, v):
        x = _num(v, key, err)
        if x <= 0:
            err(key, f"must be > 0, got {x:g}")
        return x

    n_runs = integer("runs", data.get("runs", 10), 1)
    if runs is not None:
        n_runs = integer("--runs", runs, 1)
    root = integer("seed", data.get("seed", 1), 0)
    if seed is not None:
        root = integer("--seed", seed, 0)
    ctl = data.get("controllers", ["pid", "lqr"])
    if ctl == "both":
        ctl = ["pid", "lqr"]
    if isinstance(ctl, str):
        ctl = [ctl]
    if not isinstance(ctl, list) or not ctl or any(c not in CONTROLLERS for c in ctl) or len(set(ctl)) != len(ctl):
        err("controllers", f"expected a list of pid and/or lqr (or \"both\"), got {data.get('controllers')!r}")

    from firmware_py.config.params import ParamError, build_default_table
    from firmware_py.config.gains import load_gains
    from firmware_py.nav.navigator import declare_nav_params
    table = build_default_table(load_gains(None))
    declare_nav_params(table)                  # NAV_SOURCE and the filter's NAV_* (flown with [sensors])

    def param_set(key, d):
        if not isinstance(d, dict):
            err(key, "expected a table of autopilot parameters NAME = value")
        out = {}
        for name, v in d.items():
            x = _num(v, f"{key}.{name}", err)
            if name not in table:
                err(f"{key}.{name}", "unknown autopilot parameter")
            try:
                table.set(name, x)
            except ParamError as e:
                err(f"{key}.{name}", str(e))
            out[name] = x
        return out

    params = param_set("params", data.get("params", {}))
    groups_raw = data.get("group", [{"name": "default"}])
    if not isinstance(groups_raw, list) or not groups_raw:
        err("group", "expected [[group]] tables")
    groups = []
    for i, g in enumerate(groups_raw):
        if not isinstance(g, dict) or not isinstance(g.get("name"), str) or not g["name"].isidentifier():
            err(f"group[{i}].name", "expected a name (letters, digits, _)")
        extra = set(g) - {"name", "params"}
        if extra:
            err(f"group[{i}].{sorted(extra)[0]}", "unknown key (expected name, params)")
        groups.append((g["name"], param_set(f"group[{i}].params", g.get("params", {}))))
    if len({n for n, _ in groups}) != len(groups):
        err("group", "group names must differ")

    # missions
    mis = data.get("missions", {"files": ["table1"]})
    if not isinstance(mis, dict):
        err("missions", "expected a table")
    for k in mis:
        if k not in ("files", "random_share", "random"):
            err(f"missions.{k}", "unknown key (expected files, random_share, random)")
    files = []
    for i, f in enumerate(mis.get("files", [])):
        if not isinstance(f, str):
            err(f"missions.files[{i}]", "expected a file name")
        if f == "table1":
            p = table1_path()
        else:
            p = Path(f)
            if not p.is_absolute():
                p = path.parent / p
        try:
            files.append((Path(f).stem if f != "table1" else "table1", load_mission(p)))
        except (MissionFileError, OSError) as e:
            err(f"missions.files[{i}]", str(e))
    share = _num(mis.get("random_share", 0.0), "missions.random_share", err)
    if not 0.0 <= share <= 1.0:
        err("missions.random_share", f"must be in [0, 1], got {share:g}")
    rnd = {"waypoints": (3, 5), "leg_m": (15.0, 40.0), "depth_m": (2.0, 20.0), "turn_deg": (0.0, 120.0),
           "surface_last": True}
    for k, v in mis.get("random", {}).items():
        key = f"missions.random.{k}"
        if k not in _RANDOM:
            err(key, f"unknown key (expected one of {', '.join(sorted(_RANDOM))})")
        if k == "surface_last":
            if not isinstance(v, bool):
                err(key, "expected true or false")
            rnd[k] = v
            continue
        if not isinstance(v, list) or len(v) != 2:
            err(key, "expected [low, high]")
        if k == "waypoints":
            lo, hi = integer(key, v[0], 1), integer(key, v[1], 1)
        else:
            lo, hi = _num(v[0], key, err), _num(v[1], key, err)
        if lo > hi:
            err(key, f"bad range: low {lo:g} is above high {hi:g}")
        if k == "leg_m" and lo <= 0:
            err(key, "legs must be longer than 0 m")
        if k == "depth_m" and lo < 0:
            err(key, "depths must be >= 0 m (positive down)")
        if k == "turn_deg" and not (0 <= lo and hi <= 180):
            err(key, "turn angles must lie in [0, 180] deg")
        rnd[k] = (lo, hi)
    if not files and share < 1.0:
        err("missions.files", "no mission file, and random_share < 1")
    if not files:
        files = [("table1", load_mission(table1_path()))]    # the random missions' home

    # vehicle
    vraw = data.get("vehicle", {})
    if not isinstance(vraw, dict):
        err("vehicle", "expected a table")
    nominal = vehicle_file.read(vehicle_file.default_path())
    veh = []
    for k, v in vraw.items():
        key = f"vehicle.{k}"
        d = parse_dist(v, key, err)
        if k in _SECTIONS:
            veh += [(e.name, d) for e in vehicle_file.SCHEMA if e.section == k]
        elif k in vehicle_file.NAMES or k in _DERIVED:
            veh.append((k, d))
        else:
            err(key, "unknown vehicle-file entry or section")
    seen = set()
    for n, _d in veh:
        if n in seen:
            err(f"vehicle.{n}", "given twice (by name and by its section)")
        seen.add(n)
    # current, thrusters, initial
    cur = _dists(data.get("current", {}), "current", _CURRENT, err)
    if "speed_m_s" in cur and cur["speed_m_s"].bounds()[0] < 0:
        err("current.speed_m_s", "the speed must be >= 0")
    if "gm_sigma_m_s" in cur and cur["gm_sigma_m_s"].bounds()[0] < 0:
        err("current.gm_sigma_m_s", "must be >= 0")
    if "gm_tau_s" in cur and cur["gm_tau_s"].bounds()[0] <= 0:
        err("current.gm_tau_s", "must be > 0")
    thr = {}
    traw = data.get("thrusters", {})
    if not isinstance(traw, dict):
        err("thrusters", "expected a table")
    for k, v in traw.items():
        key = f"thrusters.{k}"
        if k not in _THRUSTERS:
            err(key, f"unknown key (expected one of {', '.join(sorted(_THRUSTERS))})")
        if k in ("degraded_thruster", "fail_thruster"):
            if v != "random" and (isinstance(v, bool) or v not in (0, 1, 2, 3)):
                err(key, "expected \"random\" or a thruster 0..3")
            thr[k] = v
        elif k == "fail_probability":
            p = _num(v, key, err)
            if not 0.0 <= p <= 1.0:
                err(key, f"must be in [0, 1], got {p:g}")
            thr[k] = p
        else:
            d = parse_dist(v, key, err)
            lo, hi = d.bounds(1.0 if "efficiency" in k else 0.0)
            if "efficiency" in k and not (0.0 <= lo and hi <= 1.5):
                err(key, f"efficiencies must lie in [0, 1.5], the distribution reaches [{lo:g}, {hi:g}]")
            if k in ("lag_s", "fail_time_s") and lo < 0:
                err(key, f"must be >= 0 s, the distribution reaches {lo:g}")
            thr[k] = d
    ini = _dists(data.get("initial", {}), "initial", _INITIAL, err)
    rate_hz = positive("rate_hz", data.get("rate_hz", 50.0))
    sensors, sensor_dists = _sensors(data.get("sensors"), path, rate_hz, err)
    if sensors is not None and "NAV_SOURCE" not in params:
        params["NAV_SOURCE"] = 1.0             # with sensors the autopilot flies on its filter unless told otherwise
    rep = data.get("report", {})
    if not isinstance(rep, dict) or set(rep) - {"x"}:
        err("report", "expected a table with x = \"<runs.csv column>\"")
    sk = positive("station_keep_s", data.get("station_keep_s", 60.0))
    rate = rate_hz
    batch = integer("batch_runs", data.get("batch_runs", 4), 1)
    timeout = positive("timeout_s", data["timeout_s"]) if "timeout_s" in data else None
    wall_limit = positive("wall_limit_s", data.get("wall_limit_s", 120.0))
    _ = nominal
    canon = json.dumps({"text": text, "runs": n_runs, "seed": root}, sort_keys=True)
    spec = Spec(path=label, name=str(data.get("name", Path(label).stem)), description=str(data.get("description", "")),
                runs=n_runs, seed=root, controllers=tuple(ctl), groups=tuple(groups), params=params,
                station_keep_s=sk, rate_hz=rate, batch_runs=batch, timeout_s=timeout, wall_limit_s=wall_limit,
                mission_files=tuple(files), random_share=share, random=rnd, vehicle=tuple(veh), current=cur,
                thrusters=thr, initial=ini, report_x=rep.get("x"), text_hash=hashlib.sha256(canon.encode()).hexdigest()[:16], nominal=nominal,
                sensors=sensors, sensor_dists=sensor_dists)
    try:
        w = spec.world(0)
    except Exception as e:            # a distribution that cannot be drawn
        raise SpecError(f"{label}: cannot draw run 0: {e}") from None
    if spec.report_x is not None and spec.report_x not in w.columns:
        err("report.x", f"{spec.report_x!r} is not a sampled column ({', '.join(w.columns)})")
    return spec


_SENSOR_PRESETS = ("ideal", "typical", "poor")
_SET_BY_HOME = {"gps.origin_lat_deg", "gps.origin_lon_deg"}


def _sensors(raw, spec_path: Path, rate_hz: float, err):
    """[sensors]: ``preset`` (ideal, typical, poor, or a sensor file relative to the spec; default typical) and,
    per sensor section, distributions over its figures (``[sensors.imu] gyro_noise = {...}``); each drawn value is
    checked as ``auv-sitl --sensor`` checks one. (SensorSpec or None, ((name, Dist), ...))."""
    if raw is None:
        return None, ()
    from sitl.hil import physics_substeps
    from sitl.sensors import SensorFileError, load as load_sensors, read as read_sensors, with_figures
    if not isinstance(raw, dict):
        err("sensors", "expected a table")
    preset = raw.get("preset", "typical")
    if not isinstance(preset, str):
        err("sensors.preset", f"expected a preset ({', '.join(_SENSOR_PRESETS)}) or a sensor file, got {preset!r}")
    try:
        if preset in _SENSOR_PRESETS:
            base = load_sensors(preset)
        else:
            p = Path(preset)
            base = read_sensors(p if p.is_absolute() else spec_path.parent / p)
    except (SensorFileError, OSError) as e:
        err("sensors.preset", str(getattr(e, "strerror", None) or e))
    flat = base.flat()
    sections = sorted({n.partition(".")[0] for n in flat})
    dists = []
    for sec, table in raw.items():
        if sec == "preset":
            continue
        if sec not in sections:
            err(f"sensors.{sec}", f"unknown key (expected preset or a sensor section: {', '.join(sections)})")
        if not isinstance(table, dict):
            err(f"sensors.{sec}", "expected a table of figures, e.g. gyro_noise = { dist = \"uniform\", rel = 0.5 }")
        for name, v in table.items():
            full, key = f"{sec}.{name}", f"sensors.{sec}.{name}"
            if full not in flat:
                err(key, f"unknown sensor figure (the {sec} figures: {', '.join(n.partition('.')[2] for n in flat if n.startswith(sec + '.'))})")
            if full in _SET_BY_HOME:
                err(key, "the GPS origin is the mission's home; it cannot be sampled")
            d = parse_dist(v, key, err)
            lo, hi = d.bounds(flat[full])
            if not (math.isfinite(lo) and math.isfinite(hi)):
                err(key, "the distribution must be bounded (uniform, choice, or normal with trunc)")
            for end in (lo, hi):
                try:
                    with_figures(base, {full: end})
                except SensorFileError as e:
                    err(key, f"the distribution reaches {end:g}: {e}")
            dists.append((full, d))
    _period, substeps, _dt = physics_substeps(rate_hz, 0)
    phys_hz = rate_hz * substeps
    imu = dict(dists).get("imu.rate_hz")
    top = imu.bounds(flat["imu.rate_hz"])[1] if imu is not None else flat["imu.rate_hz"]
    if top > phys_hz + 1e-9:
        err("sensors.imu.rate_hz" if imu is not None else "sensors.preset",
            f"IMU rate {top:g} Hz exceeds the physics rate {phys_hz:g} Hz (rate_hz {rate_hz:g} x {substeps} sub-steps)")
    return base, tuple(dists)


def _dists(raw, section: str, allowed: set, err) -> dict:
    if not isinstance(raw, dict):
        err(section, "expected a table")
    out = {}
    for k, v in raw.items():
        if k not in allowed:
            err(f"{section}.{k}", f"unknown key (expected one of {', '.join(sorted(allowed))})")
        out[k] = parse_dist(v, f"{section}.{k}", err)
    return out
