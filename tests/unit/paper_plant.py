"""Plants for closed-loop checks of the core in one process, and a recorded Table 1 flight.

- ``PaperPlant``: the paper's own linear models. Velocity dynamics: surge eq. (9), lateral eq. (11),
  heave-pitch eq. (15), each read as a model of the absolute velocities (the operating point's trim is the
  linear drag); kinematics: the full Euler-angle transformation (roll passive, held at zero), so pitching a
  moving vehicle changes its depth, which eq. (15)'s z row leaves out. An optional residual buoyancy (N,
  negative = floats up) acts in heave. Thrusters map to modes as in docs/architecture.md. RK4, thrust held.
- ``SitlPlant``: the project's nonlinear plant (``sitl.vehicle`` + ``sitl.integrate.Rk4``) behind the same
  ``write(state)`` / ``step(thrust, dt)`` interface.
- ``fly_table1(controller, plant, **params)``: the paper's Table 1 mission from rest at the surface, heading
  north, to 60 s of station keeping; returns a ``Flight`` (cached: several tests read the same flights).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

from firmware_py.flight.core import AutopilotCore, Mode, Waypoint
from firmware_py.config.gains import load_gains
from firmware_py.config.params import build_default_table

TABLE1 = (Waypoint(10, 20, 10), Waypoint(40, 20, 20), Waypoint(50, 50, 10), Waypoint(80, 60, 0))
DT = 0.02                 # control period, s (the process default: 50 Hz)
STATION_KEEPING_S = 60.0


class PaperPlant:
    def __init__(self, a_m: float = 0.8, b_m: float = 0.3, buoyancy_n: float = 0.0):
        self.a = a_m
        self.b = b_m
        self.zb = buoyancy_n
        # x y z theta psi u v w q r
        self.s = [0.0] * 10
        self.t = 0.0

    def _deriv(self, s, X, Z, M, N):
        x, y, z, th, psi, u, v, w, q, r = s
        cth, sth, cps, sps = math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
        du = -0.0544 * u + 0.0022 * X                                     # eq. (9)
        dv = -0.3108 * v - 0.4037 * r - 0.0003 * N                         # eq. (11)
        dr = 0.4979 * v - 0.0441 * r + 0.0037 * N
        zt = Z + self.zb
        dw = -0.2604 * w + 0.4482 * q + 0.0974 * th + 0.0012 * zt - 0.0003 * M   # eq. (15)
        dq = -0.7934 * w - 0.3070 * q - 1.0902 * th - 0.0003 * zt + 0.0034 * M
        dx = u * cps * cth - v * sps + w * cps * sth
        dy = u * sps * cth + v * cps + w * sps * sth
        dz = -u * sth + w * cth
        return (dx, dy, dz, q, r / cth, du, dv, dw, dq, dr)

    def step(self, thrust, dt):
        t0, t1, t2, t3 = (float(v) for v in thrust)
        X, N = t0 + t1, self.b * (t0 - t1)
        Z, M = t2 + t3, self.a * (t3 - t2)
        s = self.s
        k1 = self._deriv(s, X, Z, M, N)
        k2 = self._deriv([a + 0.5 * dt * b for a, b in zip(s, k1)], X, Z, M, N)
        k3 = self._deriv([a + 0.5 * dt * b for a, b in zip(s, k2)], X, Z, M, N)
        k4 = self._deriv([a + dt * b for a, b in zip(s, k3)], X, Z, M, N)
        self.s = [a + dt / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
        self.s[4] = math.atan2(math.sin(self.s[4]), math.cos(self.s[4]))
        self.t += dt

    def write(self, st):
        x, y, z, th, psi, u, v, w, q, r = self.s
        st.x, st.y, st.z, st.theta, st.psi = x, y, z, th, psi
        st.u, st.v, st.w, st.q, st.r = u, v, w, q, r
        st.phi = st.p = 0.0
        st.time_us = int(round(self.t * 1e6))
        st.valid = True


class SitlPlant:
    """The nonlinear plant, integrated with RK4 at ``dt_phys`` (a divisor of the control period)."""

    def __init__(self, dt_phys: float = 0.01):
        from sitl.integrate import Rk4
        from sitl.vehicle import load_vehicle
        self.sim = Rk4(load_vehicle(), dt_s=dt_phys)
        self.dt_phys = dt_phys

    @property
    def t(self) -> float:
        return self.sim.t_s

    def step(self, thrust, dt):
        for _ in range(int(round(dt / self.dt_phys))):
            self.sim.step(thrust)

    def write(self, st):
        st.u, st.v, st.w, st.p, st.q, st.r, st.x, st.y, st.z, st.phi, st.theta, st.psi = \
            (float(v) for v in self.sim.x)
        st.time_us = int(round(self.sim.t_s * 1e6))
        st.valid = True


@dataclass
class Flight:
    """One recorded flight: every state fed to the core, the acceptance events, limits seen."""
    params: dict
    rows: list = field(default_factory=list)     # (time_us, x, y, z, phi, theta, psi, u, v, w, p, q, r) per step
    events: list = field(default_factory=list)   # (seq, t_s, x, y, z) at each acceptance
    t_complete: float | None = None
    max_abs_pitch_deg: float = 0.0
    max_thrust_n: float = -math.inf
    min_thrust_n: float = math.inf
    max_abs_command: float = 0.0
    radius_m: float = 0.0
    sk_radius_m: float = 0.0
    sk_hyst_m: float = 0.0

    @property
    def mission_time_s(self) -> float | None:
        return self.t_complete

    def positions(self, t0: float, t1: float):
        """(x, y) samples with t0 <= t <= t1."""
        return [(r[1], r[2]) for r in self.rows if t0 <= r[0] * 1e-6 <= t1]

    def overshoot_m(self) -> float:
        """Mean over the turning waypoints of the widest swing off the line switch point -> next waypoint."""
        out = []
        for k in range(len(self.events) - 1):
            seq, t0, x0, y0, _z = self.events[k]
            t1 = self.events[k + 1][1]
            nx, ny = TABLE1[seq + 1].x, TABLE1[seq + 1].y
            lx, ly = nx - x0, ny - y0
            n = math.hypot(lx, ly)
            out.append(max(abs((x - x0) * ly - (y - y0) * lx) / n for x, y in self.positions(t0, t1)))
        return sum(out) / len(out)


def _fly(controller: str, plant: str, params: tuple) -> Flight:
    g = load_gains()
    table = build_default_table(g)
    for k, v in params:
        table.set(k, v)
    core = AutopilotCore(table, g)
    core.set_controller(controller)
    core.set_mission(TABLE1)
    pl = PaperPlant(table.get("THR_ARM_A"), table.get("THR_ARM_B")) if plant == "paper" else SitlPlant()
    st = core.state
    pl.write(st)
    core.arm(True)
    assert core.set_mode(Mode.AUTO)
    f = Flight(params=dict(params), radius_m=core.guidance.radius_default,
               sk_radius_m=core.guidance.sk_radius or core.guidance.radius_default, sk_hyst_m=core.guidance.sk_hyst)
    reached = 0
    t_end = 600.0
    while pl.t < t_end:
        pl.write(st)
        f.rows.append((st.time_us, st.x, st.y, st.z, st.phi, st.theta, st.psi, st.u, st.v, st.w, st.p, st.q, st.r))
        core.step(DT)
        if core.reached_count > reached:
            reached = core.reached_count
            f.events.append((core.last_reached_seq, pl.t, st.x, st.y, st.z))
            if core.mission_complete:
                f.t_complete = pl.t
                t_end = pl.t + STATION_KEEPING_S + DT / 2
        f.max_abs_pitch_deg = max(f.max_abs_pitch_deg, abs(math.degrees(st.theta)))
        th = core.out.thrust_n
        f.max_thrust_n = max(f.max_thrust_n, float(th.max()))
        f.min_thrust_n = min(f.min_thrust_n, float(th.min()))
        f.max_abs_command = max(f.max_abs_command, float(abs(core.out.command).max()))
        pl.step(th, DT)
    return f


@functools.lru_cache(maxsize=16)
def _cached(controller: str, plant: str, params: tuple) -> Flight:
    return _fly(controller, plant, params)


def fly_table1(controller: str, plant: str = "paper", **params) -> Flight:
    """Table 1 flown by the core with the packaged gains and default parameters (overridden by ``params``)."""
    return _cached(controller, plant, tuple(sorted(params.items())))


def _main() -> None:
    """Print the Table 1 figures quoted in docs/guidance.md: ``python -m tests.unit.paper_plant``."""
    print(f"{'plant':<6} {'ctl':<4} {'mission s':>9} {'overshoot m (beta / 0)':>23} {'pitch deg':>9} {'thrust N':>14}")
    for plant in ("paper", "sitl"):
        for ctl in ("pid", "lqr"):
            f, f0 = fly_table1(ctl, plant), fly_table1(ctl, plant, ALLOC_BETA=0.0)
            print(f"{plant:<6} {ctl:<4} {f.mission_time_s:>9.1f} {f.overshoot_m():>11.2f} / {f0.overshoot_m():<9.2f}"
                  f" {f.max_abs_pitch_deg:>9.1f} {f.min_thrust_n:>6.0f} .. {f.max_thrust_n:<4.0f}")


if __name__ == "__main__":
    _main()
