"""The plant's sensors: what a real small AUV measures, with the errors its parts have.

- ``SCHEMA``            every entry of a sensor file: section, name, unit, meaning, admissible range
- ``read(path)`` / ``parse(text)``  validate a sensor file -> ``SensorSpec``; ``SensorFileError`` names the entry
- ``load(name_or_path)``  a shipped preset (``ideal``, ``typical``, ``poor``: ``sitl/sensors/*.toml``) or a file
- ``SensorSuite(spec, auv, seed)``  samples the true state at its sensors' rates, on the physics steps of the
  integrator, and writes standard MAVLink frames: HIL_SENSOR (IMU, magnetometer, pressure), HIL_GPS and
  VISION_SPEED_ESTIMATE (the DVL, body-frame velocity over ground as a BlueOS DVL driver forwards it)

Error model of every channel (``docs/navigation.md``): measured = true + bias + white noise, then quantized;
the bias starts at a normal draw of the file's ``*_bias`` figure and walks (random walk, ``*_bias_walk`` per
square-root second); a sample taken at t leaves ``latency_s`` later (at the first physics step at or after it),
stamped with t. The IMU's noise is a density (per square-root hertz): its per-sample standard deviation is
density x sqrt(rate). The others give a per-sample standard deviation. Every random number comes from one
``numpy.random.Generator`` seeded by ``--seed``, drawn in a fixed order per physics step, so a seed gives the
same measurements in lockstep (bit for bit with the same commands) and the same noise sequence in real time.

The accelerometer measures the specific force f = a - g in body axes, a the acceleration of the CG over
ground: f_b = nu_dot_1 + omega x nu_1 - R^T (0, 0, g) with nu_dot from the plant's own equations of motion
(eq. 1) at the sample (Fossen 2011, eq. 2.40 and 6.1).
"""
from __future__ import annotations

import math
import struct
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

import sitl  # noqa: F401  (MAVLINK20 before pymavlink)
from auv_common.geo import global_from_ned
from auv_common.mavframe import PAYLOAD_OFFSET, FrameWriter
from pymavlink.dialects.v20 import common as mavlink

__all__ = ["SensorFileError", "Entry", "SCHEMA", "PRESETS", "SensorSpec", "preset_path", "read", "parse", "load",
           "SensorSuite", "with_figures", "HIL_SENSOR", "HIL_GPS", "VISION_SPEED"]


class SensorFileError(ValueError):
    """A sensor file that cannot be used; one line naming the file and the entry."""


POS = "> 0"
NONNEG = ">= 0"
ANY = "any"
_RULES = {POS: (lambda v: v > 0.0, "must be > 0"), NONNEG: (lambda v: v >= 0.0, "must be >= 0"),
          ANY: (lambda v: True, "")}


@dataclass(frozen=True, slots=True)
class Entry:
    section: str
    name: str
    unit: str
    doc: str
    rule: str = NONNEG


SCHEMA: tuple[Entry, ...] = (
    Entry("imu", "rate_hz", "Hz", "IMU sample rate (one HIL_SENSOR per sample)", POS),
    Entry("imu", "latency_s", "s", "IMU sample to message delay"),
    Entry("imu", "accel_noise", "m/s^2/sqrt(Hz)", "accelerometer white-noise density"),
    Entry("imu", "accel_bias", "m/s^2", "accelerometer turn-on bias, standard deviation per axis"),
    Entry("imu", "accel_bias_walk", "m/s^2/sqrt(s)", "accelerometer bias random walk"),
    Entry("imu", "accel_quant", "m/s^2", "accelerometer quantum (0: none)"),
    Entry("imu", "gyro_noise", "rad/s/sqrt(Hz)", "gyroscope white-noise density"),
    Entry("imu", "gyro_bias", "rad/s", "gyroscope turn-on bias, standard deviation per axis"),
    Entry("imu", "gyro_bias_walk", "rad/s/sqrt(s)", "gyroscope bias random walk"),
    Entry("imu", "gyro_quant", "rad/s", "gyroscope quantum (0: none)"),
    Entry("mag", "rate_hz", "Hz", "magnetometer sample rate (at most the IMU rate)", POS),
    Entry("mag", "latency_s", "s", "sample to message delay"),
    Entry("mag", "noise", "gauss", "white noise per sample, per axis"),
    Entry("mag", "bias", "gauss", "turn-on bias, standard deviation per axis"),
    Entry("mag", "bias_walk", "gauss/sqrt(s)", "bias random walk"),
    Entry("mag", "quant", "gauss", "quantum (0: none)"),
    Entry("mag", "hard_iron_x", "gauss", "hard-iron offset, body x (not calibrated out)", ANY),
    Entry("mag", "hard_iron_y", "gauss", "hard-iron offset, body y", ANY),
    Entry("mag", "hard_iron_z", "gauss", "hard-iron offset, body z", ANY),
    Entry("mag", "field", "gauss", "earth field intensity", POS),
    Entry("mag", "inclination_deg", "deg", "field inclination, positive down", ANY),
    Entry("mag", "declination_deg", "deg", "field declination, positive east", ANY),
    Entry("pressure", "rate_hz", "Hz", "pressure sample rate (at most the IMU rate)", POS),
    Entry("pressure", "latency_s", "s", "sample to message delay"),
    Entry("pressure", "noise", "hPa", "white noise per sample (1 hPa = 1 mbar)"),
    Entry("pressure", "bias", "hPa", "turn-on offset, standard deviation"),
    Entry("pressure", "bias_walk", "hPa/sqrt(s)", "offset random walk"),
    Entry("pressure", "quant", "hPa", "quantum (0: none)"),
    Entry("pressure", "atmosphere_hpa", "hPa", "air pressure at the surface", POS),
    Entry("dvl", "rate_hz", "Hz", "DVL ping rate", POS),
    Entry("dvl", "latency_s", "s", "ping to message delay"),
    Entry("dvl", "noise", "m/s", "velocity white noise per ping, per axis (reported as the figure of merit)"),
    Entry("dvl", "bias", "m/s", "velocity bias, standard deviation per axis"),
    Entry("dvl", "bias_walk", "m/s/sqrt(s)", "velocity bias random walk"),
    Entry("dvl", "quant", "m/s", "quantum (0: none)"),
    Entry("dvl", "min_altitude_m", "m", "bottom lock needs at least this altitude"),
    Entry("dvl", "max_altitude_m", "m", "bottom lock lost above this altitude", POS),
    Entry("dvl", "seabed_depth_m", "m", "depth of the flat seabed", POS),
    Entry("gps", "rate_hz", "Hz", "GPS solution rate", POS),
    Entry("gps", "latency_s", "s", "solution to message delay"),
    Entry("gps", "noise", "m", "horizontal white noise per solution, per axis"),
    Entry("gps", "bias", "m", "horizontal bias, standard deviation per axis"),
    Entry("gps", "bias_walk", "m/sqrt(s)", "horizontal bias random walk"),
    Entry("gps", "vel_noise", "m/s", "velocity white noise per solution, per axis"),
    Entry("gps", "fix_delay_s", "s", "time with the antenna out of the water before the first fix"),
    Entry("gps", "antenna_height_m", "m", "antenna above the CG (body -z)"),
    Entry("gps", "max_antenna_depth_m", "m", "the antenna is out of the water while no deeper than this"),
    Entry("gps", "origin_lat_deg", "deg", "latitude of the plant's NED origin", ANY),
    Entry("gps", "origin_lon_deg", "deg", "longitude of the plant's NED origin", ANY),
)
# [dvl] dropouts = [[start_s, end_s], ...]: scheduled losses of bottom lock (optional, simulation time)

_SECTIONS: dict[str, dict[str, Entry]] = {}
for _e in SCHEMA:
    _SECTIONS.setdefault(_e.section, {})[_e.name] = _e
PRESETS = ("ideal", "typical", "poor")


@dataclass(slots=True)
class SensorSpec:
    """A validated sensor file: ``values[section][name]`` floats and the DVL dropouts ``[(start_s, end_s)]``."""
    values: dict[str, dict[str, float]]
    dropouts: list[tuple[float, float]] = field(default_factory=list)
    source: str = "<string>"

    def get(self, section: str, name: str) -> float:
        return self.values[section][name]

    def flat(self) -> dict[str, float]:
        """``{"imu.gyro_noise": ..., ...}``: every figure by name (for a campaign file to sample)."""
        return {f"{s}.{n}": v for s, d in self.values.items() for n, v in d.items()}


def preset_path(name: str) -> Path:
    return Path(str(resources.files("sitl").joinpath(f"sensors/{name}.toml")))


def read(path: str | Path) -> SensorSpec:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise SensorFileError(f"sensor file {p}: cannot read it ({e.strerror or e})") from None
    except UnicodeDecodeError:
        raise SensorFileError(f"sensor file {p}: not UTF-8 text") from None
    return parse(text, p.name)


def load(name_or_path: str) -> SensorSpec:
    """A preset by name (``ideal``, ``typical``, ``poor``) or a sensor file by path."""
    if name_or_path in PRESETS:
        return read(preset_path(name_or_path))
    if not Path(name_or_path).exists():
        raise SensorFileError(f"--sensors {name_or_path}: neither a preset ({', '.join(PRESETS)}) nor a file")
    return read(name_or_path)


def parse(text: str, label: str = "<string>") -> SensorSpec:
    """Validate sensor-file TOML text; ``label`` names the file in messages."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SensorFileError(f"sensor file {label}: not valid TOML ({e})") from None
    values: dict[str, dict[str, float]] = {s: {} for s in _SECTIONS}
    dropouts: list[tuple[float, float]] = []
    for key, val in doc.items():
        if key not in _SECTIONS:
            raise SensorFileError(f"sensor file {label}: unknown section '{key}' (sections: {', '.join(_SECTIONS)})")
        if not isinstance(val, dict):
            raise SensorFileError(f"sensor file {label}: '{key}' must be a [section] table")
        for name, v in val.items():
            if key == "dvl" and name == "dropouts":
                dropouts = _dropouts(v, label)
                continue
            entry = _SECTIONS[key].get(name)
            if entry is None:
                raise SensorFileError(f"sensor file {label}: unknown entry [{key}] {name}")
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise SensorFileError(f"sensor file {label}: entry [{key}] {name} must be a number in {entry.unit}, "
                                      f"got {type(v).__name__}")
            fv = float(v)
            if not math.isfinite(fv):
                raise SensorFileError(f"sensor file {label}: entry [{key}] {name} = {v} is not finite")
            ok, why = _RULES[entry.rule]
            if not ok(fv):
                raise SensorFileError(f"sensor file {label}: entry [{key}] {name} = {fv:g} {why} ({entry.unit}, "
                                      f"{entry.doc})")
            values[key][name] = fv
    _check_values(values, label)
    return SensorSpec(values, dropouts, label)


def _check_values(values: dict[str, dict[str, float]], label: str) -> None:
    """Every entry present, and the entries that constrain each other consistent."""
    for e in SCHEMA:
        if e.name not in values[e.section]:
            raise SensorFileError(f"sensor file {label}: missing entry [{e.section}] {e.name} ({e.unit}, {e.doc})")
    imu = values["imu"]["rate_hz"]
    for s in ("mag", "pressure"):
        if values[s]["rate_hz"] > imu:
            raise SensorFileError(f"sensor file {label}: entry [{s}] rate_hz = {values[s]['rate_hz']:g} exceeds the "
                                  f"IMU rate {imu:g} Hz (it rides in the IMU's HIL_SENSOR)")
    d = values["dvl"]
    if d["min_altitude_m"] >= d["max_altitude_m"]:
        raise SensorFileError(f"sensor file {label}: entry [dvl] min_altitude_m must be below max_altitude_m")
    if not (-90.0 <= values["gps"]["origin_lat_deg"] <= 90.0 and -180.0 <= values["gps"]["origin_lon_deg"] <= 180.0):
        raise SensorFileError(f"sensor file {label}: entry [gps] origin_lat_deg/origin_lon_deg out of range")


def with_figures(spec: SensorSpec, figures: dict[str, float]) -> SensorSpec:
    """A copy of ``spec`` with some figures replaced by name (``{"imu.gyro_noise": 1e-4}``, the names of
    ``SensorSpec.flat()``), each checked like a file entry: what a campaign samples, or ``auv-sitl --sensor``."""
    values = {sec: dict(d) for sec, d in spec.values.items()}
    label = f"{spec.source} (with {', '.join(figures)})" if figures else spec.source
    for name, v in figures.items():
        sec, _, key = name.partition(".")
        entry = _SECTIONS.get(sec, {}).get(key)
        if entry is None:
            raise SensorFileError(f"sensor figure {name!r}: unknown (names are section.entry, e.g. imu.gyro_noise)")
        fv = float(v)
        ok, why = _RULES[entry.rule]
        if not math.isfinite(fv) or not ok(fv):
            raise SensorFileError(f"sensor figure {name} = {v}: {why or 'must be finite'} ({entry.unit}, {entry.doc})")
        values[sec][key] = fv
    _check_values(values, label)
    return SensorSpec(values, list(spec.dropouts), label)


def _dropouts(v, label: str) -> list[tuple[float, float]]:
    bad = SensorFileError(f"sensor file {label}: entry [dvl] dropouts must be a list of [start_s, end_s] pairs "
                          f"with 0 <= start_s < end_s")
    if not isinstance(v, list):
        raise bad
    out = []
    for item in v:
        if (not isinstance(item, list) or len(item) != 2
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in item)):
            raise bad
        a, b = float(item[0]), float(item[1])
        if not (math.isfinite(a) and math.isfinite(b) and 0.0 <= a < b):
            raise bad
        out.append((a, b))
    return sorted(out)


# --------------------------------------------------------------------------------------------- wire
HIL_SENSOR = mavlink.MAVLINK_MSG_ID_HIL_SENSOR                  # 107
HIL_GPS = mavlink.MAVLINK_MSG_ID_HIL_GPS                        # 113
VISION_SPEED = mavlink.MAVLINK_MSG_ID_VISION_SPEED_ESTIMATE     # 103
_SENSOR = struct.Struct("<Q13fIB")
_GPS = struct.Struct("<QiiiHHHhhhHBBBH")
_VSE = struct.Struct("<Qfff9fB")
_ACC_GYRO_BITS = 0x3F       # fields_updated: xacc..zgyro
_MAG_BITS = 0x1C0
_PRESS_BITS = 0x200
_RING = 64                  # messages that may be waiting out their latency at once, per kind


class _Channel:
    """n axes of one sensor: bias (turn-on draw + random walk), white noise, quantization."""

    def __init__(self, n: int, noise: float, bias: float, walk: float, quant: float, rate_hz: float, rng):
        self.n = n
        self.noise = noise
        self.walk_step = walk * math.sqrt(1.0 / rate_hz)     # the walk per sample
        self.quant = quant
        self.bias = rng.standard_normal(n) * bias if bias > 0.0 else np.zeros(n)
        self._w = np.zeros(n)
        self.out = np.zeros(n)

    def measure(self, rng, truth: np.ndarray) -> np.ndarray:
        """``out`` = quantize(truth + bias + noise); the bias walks one sample first."""
        w = self._w
        if self.walk_step > 0.0:
            rng.standard_normal(out=w)
            np.multiply(w, self.walk_step, out=w)
            np.add(self.bias, w, out=self.bias)
        out = self.out
        np.add(truth, self.bias, out=out)
        if self.noise > 0.0:
            rng.standard_normal(out=w)
            np.multiply(w, self.noise, out=w)
            np.add(out, w, out=out)
        q = self.quant
        if q > 0.0:
            np.divide(out, q, out=out)
            np.rint(out, out=out)
            np.multiply(out, q, out=out)
        return out


class _Ring:
    """Frames of one message id waiting out their latency (preallocated, first in first out)."""

    def __init__(self, msg_id: int, sysid: int, compid: int):
        self.frames = [FrameWriter(msg_id, sysid, compid) for _ in range(_RING)]
        self.due = [0] * _RING
        self.head = 0            # next to send
        self.count = 0
        self.dropped = 0

    def slot(self, due_us: int):
        """The frame to fill for a message due at ``due_us`` (the oldest waiting one is dropped if full)."""
        if self.count == _RING:
            self.head = (self.head + 1) % _RING
            self.count -= 1
            self.dropped += 1
        i = (self.head + self.count) % _RING
        self.due[i] = due_us
        self.count += 1
        return self.frames[i]


class SensorSuite:
    """The sensors of one plant run.

    Parameters
    ----------
    spec : SensorSpec
    auv : sitl.vehicle.DoubleHullAuv (its equations of motion give the specific force; its rho and g the pressure)
    seed : int, the random generator's seed
    sysid, compid : MAVLink ids of the frames

    Usage (``sitl.hil.HilServer`` does this)::

        suite = SensorSuite(load("typical"), auv, seed=1)
        after each physics step:  suite.sample(t_us, sim.x, sim.thrust_n)
        then:                     for frame in suite.pending(t_us, seq_source): link.write(frame)
    """

    def __init__(self, spec: SensorSpec, auv, seed: int = 0, sysid: int = 1, compid: int = 158):
        self.spec = spec
        self.auv = auv
        self.rng = rng = np.random.default_rng(seed)
        g = spec.get
        self.rho_g_hpa = auv.params["rho"] * auv.params["g"] / 100.0      # hPa per metre of water
        self.g = auv.params["g"]
        imu_rate = g("imu", "rate_hz")
        self.acc = _Channel(3, g("imu", "accel_noise") * math.sqrt(imu_rate), g("imu", "accel_bias"),
                            g("imu", "accel_bias_walk"), g("imu", "accel_quant"), imu_rate, rng)
        self.gyro = _Channel(3, g("imu", "gyro_noise") * math.sqrt(imu_rate), g("imu", "gyro_bias"),
                             g("imu", "gyro_bias_walk"), g("imu", "gyro_quant"), imu_rate, rng)
        self.mag = _Channel(3, g("mag", "noise"), g("mag", "bias"), g("mag", "bias_walk"), g("mag", "quant"),
                            g("mag", "rate_hz"), rng)
        self.mag.bias += (g("mag", "hard_iron_x"), g("mag", "hard_iron_y"), g("mag", "hard_iron_z"))
        self.press = _Channel(1, g("pressure", "noise"), g("pressure", "bias"), g("pressure", "bias_walk"),
                              g("pressure", "quant"), g("pressure", "rate_hz"), rng)
        self.dvl = _Channel(3, g("dvl", "noise"), g("dvl", "bias"), g("dvl", "bias_walk"), g("dvl", "quant"),
                            g("dvl", "rate_hz"), rng)
        self.gps = _Channel(2, g("gps", "noise"), g("gps", "bias"), g("gps", "bias_walk"), 0.0, g("gps", "rate_hz"),
                            rng)
        self.gps_vel = _Channel(3, g("gps", "vel_noise"), 0.0, 0.0, 0.0, g("gps", "rate_hz"), rng)
        inc, dec = math.radians(g("mag", "inclination_deg")), math.radians(g("mag", "declination_deg"))
        f = g("mag", "field")
        self.mag_ned = (f * math.cos(inc) * math.cos(dec), f * math.cos(inc) * math.sin(dec), f * math.sin(inc))
        self.period_us = {k: round(1e6 / g(k, "rate_hz")) for k in ("imu", "mag", "pressure", "dvl", "gps")}
        self.latency_us = {k: round(1e6 * g(k, "latency_s")) for k in ("imu", "mag", "pressure", "dvl", "gps")}
        self._next = {k: 0 for k in self.period_us}
        self._truth = np.zeros(3)
        self._truth1 = self._truth[:1]
        self._truth2 = self._truth[:2]
        self._sensor = _Ring(HIL_SENSOR, sysid, compid)
        self._gps = _Ring(HIL_GPS, sysid, compid)
        self._dvl = _Ring(VISION_SPEED, sysid, compid)
        # the slow sensors' latest values ride in the next HIL_SENSOR leaving after their latency
        self._mag_val = (0.0, 0.0, 0.0)
        self._mag_due = -1
        self._press_val = 0.0
        self._press_due = -1
        self._out_water_since_us = None
        self._dropouts = [(round(a * 1e6), round(b * 1e6)) for a, b in spec.dropouts]
        self.bottom_lock = False
        self.gps_fix = False
        self.counts = {"imu": 0, "mag": 0, "pressure": 0, "dvl": 0, "dvl_no_lock": 0, "gps": 0, "gps_fix": 0}
        lat0, lon0 = g("gps", "origin_lat_deg"), g("gps", "origin_lon_deg")
        self.origin = (lat0, lon0)
        self.forced_dvl_loss = False     # a test or an operator may cut the DVL (like a dropout without end)

    # ------------------------------------------------------------------ sampling
    def sample(self, t_us: int, x, thrust_n) -> None:
        """Take every sample due at physics time ``t_us`` from the true state ``x`` (12,) and thrust (4,)."""
        nxt = self._next
        if t_us >= nxt["imu"]:
            nxt["imu"] = _advance(nxt["imu"], self.period_us["imu"], t_us)
            if t_us >= nxt["mag"]:
                nxt["mag"] = _advance(nxt["mag"], self.period_us["mag"], t_us)
                self._sample_mag(t_us, x)
            if t_us >= nxt["pressure"]:
                nxt["pressure"] = _advance(nxt["pressure"], self.period_us["pressure"], t_us)
                self._sample_pressure(t_us, x)
            self._sample_imu(t_us, x, thrust_n)
        if t_us >= nxt["dvl"]:
            nxt["dvl"] = _advance(nxt["dvl"], self.period_us["dvl"], t_us)
            self._sample_dvl(t_us, x)
        if t_us >= nxt["gps"]:
            nxt["gps"] = _advance(nxt["gps"], self.period_us["gps"], t_us)
            self._sample_gps(t_us, x)

    def _sample_imu(self, t_us: int, x, thrust_n) -> None:
        auv = self.auv
        it = x.item
        u, v, w, p, q, r = it(0), it(1), it(2), it(3), it(4), it(5)
        phi, th = it(9), it(10)
        t0, t1, t2, t3 = thrust_n.item(0), thrust_n.item(1), thrust_n.item(2), thrust_n.item(3)
        a, b = auv.arm_vertical_m, auv.arm_horizontal_m
        du, dv, dw = auv._rates(u, v, w, p, q, r, it(8), phi, th, it(11), t0 + t1, 0.0, t2 + t3, 0.0,
                                a * (t3 - t2), b * (t0 - t1))[:3]
        gg = self.g
        cth = math.cos(th)
        tr = self._truth
        # f_b = nu_dot_1 + omega x nu_1 - R^T (0, 0, g)
        tr[0] = du + (q * w - r * v) + gg * math.sin(th)
        tr[1] = dv + (r * u - p * w) - gg * math.sin(phi) * cth
        tr[2] = dw + (p * v - q * u) - gg * math.cos(phi) * cth
        acc = self.acc.measure(self.rng, tr)
        tr[0], tr[1], tr[2] = p, q, r
        gyr = self.gyro.measure(self.rng, tr)
        due = t_us + self.latency_us["imu"]
        fields = _ACC_GYRO_BITS
        mx, my, mz = self._mag_val
        if 0 <= self._mag_due <= due:
            fields |= _MAG_BITS
            self._mag_due = -1
        pr = self._press_val
        if 0 <= self._press_due <= due:
            fields |= _PRESS_BITS
            self._press_due = -1
        fr = self._sensor.slot(due)
        _SENSOR.pack_into(fr.frame, PAYLOAD_OFFSET, t_us, acc.item(0), acc.item(1), acc.item(2), gyr.item(0),
                          gyr.item(1), gyr.item(2), mx, my, mz, pr, 0.0, 0.0, 15.0, fields, 0)
        self.counts["imu"] += 1

    def _sample_mag(self, t_us: int, x) -> None:
        it = x.item
        r = _rot(it(9), it(10), it(11))
        mn, me, md = self.mag_ned
        tr = self._truth                       # m_b = R^T m_n + hard iron (in the bias)
        tr[0] = r[0] * mn + r[3] * me + r[6] * md
        tr[1] = r[1] * mn + r[4] * me + r[7] * md
        tr[2] = r[2] * mn + r[5] * me + r[8] * md
        m = self.mag.measure(self.rng, tr)
        self._mag_val = (m.item(0), m.item(1), m.item(2))
        self._mag_due = t_us + self.latency_us["mag"]
        self.counts["mag"] += 1

    def _sample_pressure(self, t_us: int, x) -> None:
        z = x.item(8)
        tr = self._truth1
        tr[0] = self.spec.get("pressure", "atmosphere_hpa") + self.rho_g_hpa * (z if z > 0.0 else 0.0)
        self._press_val = self.press.measure(self.rng, tr).item(0)
        self._press_due = t_us + self.latency_us["pressure"]
        self.counts["pressure"] += 1

    def _sample_dvl(self, t_us: int, x) -> None:
        it = x.item
        alt = self.spec.get("dvl", "seabed_depth_m") - it(8)
        lock = (self.spec.get("dvl", "min_altitude_m") <= alt <= self.spec.get("dvl", "max_altitude_m")
                and not self.forced_dvl_loss)
        for a, b in self._dropouts:
            if a <= t_us < b:
                lock = False
                break
        tr = self._truth
        tr[0], tr[1], tr[2] = it(0), it(1), it(2)
        v = self.dvl.measure(self.rng, tr)     # drawn with or without lock: the noise sequence does not shift
        self.bottom_lock = lock
        if not lock:
            self.counts["dvl_no_lock"] += 1
            return                             # no bottom lock: the driver sends nothing
        fom = self.spec.get("dvl", "noise")
        var = fom * fom if fom > 0.0 else 1e-6
        fr = self._dvl.slot(t_us + self.latency_us["dvl"])
        _VSE.pack_into(fr.frame, PAYLOAD_OFFSET, t_us, v.item(0), v.item(1), v.item(2), var, 0.0, 0.0, 0.0, var,
                       0.0, 0.0, 0.0, var, 0)
        self.counts["dvl"] += 1

    def _sample_gps(self, t_us: int, x) -> None:
        it = x.item
        g = self.spec.get
        z_ant = it(8) - g("gps", "antenna_height_m") * math.cos(it(9)) * math.cos(it(10))
        if z_ant <= g("gps", "max_antenna_depth_m"):
            if self._out_water_since_us is None:
                self._out_water_since_us = t_us
            fix = t_us - self._out_water_since_us >= round(g("gps", "fix_delay_s") * 1e6)
        else:
            self._out_water_since_us = None
            fix = False
        tr = self._truth
        tr[0], tr[1] = it(6), it(7)
        ne = self.gps.measure(self.rng, self._truth2)
        r = _rot(it(9), it(10), it(11))
        u, v, w = it(0), it(1), it(2)
        tr[0] = r[0] * u + r[1] * v + r[2] * w
        tr[1] = r[3] * u + r[4] * v + r[5] * w
        tr[2] = r[6] * u + r[7] * v + r[8] * w
        vel = self.gps_vel.measure(self.rng, tr)
        self.gps_fix = fix
        fr = self._gps.slot(t_us + self.latency_us["gps"])
        if fix:
            lat, lon = global_from_ned(ne.item(0), ne.item(1), *self.origin)
            vn, ve, vd = vel.item(0), vel.item(1), vel.item(2)
            eph = min(65534, max(1, round(100.0 * max(g("gps", "noise"), 0.01))))
            _GPS.pack_into(fr.frame, PAYLOAD_OFFSET, t_us, round(lat * 1e7), round(lon * 1e7), round(-z_ant * 1000.0),
                           eph, eph * 2, min(65534, round(100.0 * math.hypot(vn, ve))), _i16(vn * 100.0),
                           _i16(ve * 100.0), _i16(vd * 100.0),
                           round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0) % 36000, 3, 10, 0, 0)
            self.counts["gps_fix"] += 1
        else:
            _GPS.pack_into(fr.frame, PAYLOAD_OFFSET, t_us, 0, 0, 0, 65535, 65535, 65535, 0, 0, 0, 65535, 1, 0, 0, 0)
        self.counts["gps"] += 1

    # ------------------------------------------------------------------ sending
    def pending(self, now_us: int, mav, write) -> int:
        """Seal and ``write`` every frame due by ``now_us`` (IMU frames first, then DVL, then GPS); ``mav`` is
        the pymavlink object whose sequence counter the frames share. Returns the number written."""
        n = 0
        for ring in (self._sensor, self._dvl, self._gps):
            while ring.count and ring.due[ring.head] <= now_us:
                seq = mav.seq
                mav.seq = (seq + 1) & 0xFF
                write(ring.frames[ring.head].seal(seq))
                ring.head = (ring.head + 1) % _RING
                ring.count -= 1
                n += 1
        return n

    def dropped(self) -> int:
        return self._sensor.dropped + self._gps.dropped + self._dvl.dropped


def _advance(due: int, period: int, t: int) -> int:
    due += period
    if due <= t:                     # more than a period behind (a sensor faster than the physics step)
        due = t + period - (t - due) % period
    return due


def _i16(v: float) -> int:
    n = round(v)
    return 32767 if n > 32767 else (-32768 if n < -32768 else n)


def _rot(phi: float, th: float, psi: float) -> tuple:
    """R = Rz(psi) Ry(theta) Rx(phi), body -> NED, row-major 9-tuple (Fossen eq. 2.18)."""
    cph, sph, cth, sth, cps, sps = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    return (cps * cth, cps * sth * sph - sps * cph, cps * sth * cph + sps * sph,
            sps * cth, sps * sth * sph + cps * cph, sps * sth * cph - cps * sph,
            -sth, cth * sph, cth * cph)
