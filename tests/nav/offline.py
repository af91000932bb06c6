"""The filter flown offline: the sitl plant, its sensor model and the navigator in one process, the sensor frames
going through the autopilot's own framer and decoder (no sockets, no processes: fast enough for Monte Carlo)."""
from __future__ import annotations

import math

import numpy as np

from auv_common.mavframe import Framer
from firmware_py.nav.messages import dispatch
from firmware_py.nav.navigator import Navigator, declare_nav_params
from firmware_py.config.params import ParamTable
from sitl.integrate import Rk4
from sitl.sensors import SensorSuite, load, parse, preset_path
from sitl.vehicle import load_vehicle

DT_US = 5000
HOME = (38.40, -9.30)


class _Seq:
    seq = 0


def spec_of(preset="typical", replace=()):
    text = preset_path(preset).read_text()
    for a, b in replace:
        assert a in text, a
        text = text.replace(a, b)
    return parse(text, f"{preset}+edits")


def nav_params(**values) -> ParamTable:
    t = ParamTable()
    declare_nav_params(t)
    for k, v in values.items():
        t.set(k, v)
    return t


class Flight:
    """Plant + sensors + navigator. ``run(seconds, thrust)`` with thrust a 4-tuple or ``f(t_s, x) -> 4-tuple``."""

    def __init__(self, spec, seed=0, x0=None, params=None):
        self.auv = load_vehicle()
        self.sim = Rk4(self.auv, DT_US / 1e6, x0=x0)
        self.suite = SensorSuite(spec, self.auv, seed=seed)
        self.nav = Navigator(params if params is not None else nav_params(NAV_SOURCE=1), *HOME)
        self.framer = Framer(1 << 16)
        self.seq = _Seq()
        self.t_us = 0
        self.suite.sample(0, self.sim.x, self.sim.thrust_n)
        self._deliver()

    def _deliver(self):
        fr = self.framer
        self.suite.pending(self.t_us, self.seq, fr.feed)
        while (mid := fr.next()) >= 0:
            dispatch(mid, fr.payload, self.nav)

    def step(self, thrust):
        self.sim.step(thrust)
        self.t_us += DT_US
        self.suite.sample(self.t_us, self.sim.x, self.sim.thrust_n)
        self._deliver()

    def run(self, seconds, thrust=(0.0, 0.0, 0.0, 0.0), every=None):
        n = round(seconds * 1e6 / DT_US)
        for i in range(n):
            th = thrust(self.t_us * 1e-6, self.sim.x) if callable(thrust) else thrust
            self.step(th)
            if every is not None:
                every(self)

    # errors of the estimate against the truth
    def error(self):
        """(dx[9]: position, velocity NED, attitude (rad, small-angle, body), P[9x9] of those)"""
        e = self.nav.ekf
        x = self.sim.x
        u, v, w, phi, th, psi = x[0], x[1], x[2], x[9], x[10], x[11]
        R = rot(phi, th, psi)
        vn = R @ np.array([u, v, w])
        Re = np.array([[e.r00, e.r01, e.r02], [e.r10, e.r11, e.r12], [e.r20, e.r21, e.r22]])
        dR = Re.T @ R                      # R_true = R_est (I + [dtheta]x)
        dth = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) * 0.5
        dp = np.array([x[6] - e.px, x[7] - e.py, x[8] - e.pz])
        dv = vn - np.array([e.vx, e.vy, e.vz])
        return np.concatenate([dp, dv, dth]), e.P[:9, :9].copy()


def rot(phi, th, psi):
    cph, sph, cth, sth, cps, sps = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    return np.array([[cps * cth, cps * sth * sph - sps * cph, cps * sth * cph + sps * sph],
                     [sps * cth, sps * sth * sph + cps * cph, sps * sth * cph - cps * sph],
                     [-sth, cth * sph, cth * cph]])


# A filter whose model matches the sensors: the aiding sensors' errors white (no bias, no latency), the IMU's
# white noise plus quantization and random-walk biases as the filter models them; the figures from the file.
CONSISTENT_EDITS = [("bias = 0.002 ", "bias = 0.0 "), ("bias = 0.2 ", "bias = 0.0 "), ("bias_walk = 0.001 ", "bias_walk = 0.0 "),
                    ("latency_s = 0.02 ", "latency_s = 0.0 "), ("latency_s = 0.05 ", "latency_s = 0.0 "),
                    ("latency_s = 0.1 ", "latency_s = 0.0 "), ("bias = 0.001 ", "bias = 0.0 "),
                    ("bias = 1.5 ", "bias = 0.0 "), ("bias_walk = 0.02 ", "bias_walk = 0.0 "),
                    ("fix_delay_s = 5.0", "fix_delay_s = 0.0")]


def consistent_spec(extra=()):
    return spec_of("typical", CONSISTENT_EDITS + list(extra))


def consistent_params(spec, **more) -> ParamTable:
    g = spec.get
    rate = g("imu", "rate_hz")
    inc = math.radians(g("mag", "inclination_deg"))
    values = dict(
        NAV_SOURCE=1,
        NAV_ACC_NSE=math.sqrt(g("imu", "accel_noise") ** 2 + g("imu", "accel_quant") ** 2 / 12 / rate),
        NAV_GYR_NSE=math.sqrt(g("imu", "gyro_noise") ** 2 + g("imu", "gyro_quant") ** 2 / 12 / rate),
        NAV_ACC_BWALK=g("imu", "accel_bias_walk"), NAV_GYR_BWALK=g("imu", "gyro_bias_walk"),
        NAV_ACC_BIAS0=g("imu", "accel_bias"), NAV_GYR_BIAS0=g("imu", "gyro_bias"),
        NAV_DEPTH_NSE=math.sqrt(g("pressure", "noise") ** 2 + g("pressure", "quant") ** 2 / 12) * 100 / (1025 * 9.81),
        NAV_HDG_NSE=math.degrees(g("mag", "noise") / (g("mag", "field") * math.cos(inc))),
        NAV_GPS_NSE=g("gps", "noise"), NAV_DVL_NSE=g("dvl", "noise"))
    values.update(more)
    return nav_params(**values)
