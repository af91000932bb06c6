"""PID control: the ``Pid`` block and the paper's four loops (eqs. 10, 13, 14, 17, 19).

- ``Pid``: out = ff + kp e + i + kd e_rate, clamped to [out_min, out_max]; the error rate is passed in
  (derivative on the measurement: no kick on a setpoint step); NaN guard; integration is a second call,
  made after allocation, with the achieved output (back-calculation) and the saturation flags (conditional
  integration: the integrator never grows in the saturated direction); an integrator limit.
- ``PidController``: speed PI -> tau1 (eq. 10), heading PD -> tau6 with the yaw rate and the wrapped yaw
  error (eqs. 13-14), depth PD -> tau3 on a clamped depth error (eq. 17), pitch PID -> tau5 (eq. 19).

Usage (one step)::

    ctl.update(state, setpoint, wrench)        # demands
    allocator.allocate(wrench, status, out)    # what the thrusters can give
    ctl.integrate(status, dt_s)                # anti-windup with the achieved modes
"""
from __future__ import annotations

import math

from firmware_py.flight.guidance.los import wrap_pi
from firmware_py.flight.topics import AllocatorStatus, GuidanceSetpoint, VehicleState, WrenchSetpoint

__all__ = ["Pid", "PidController"]

_PI = math.pi


class Pid:
    """One PID loop with back-calculation and conditional-integration anti-windup (cf. ArduPilot AC_PID)."""
    __slots__ = ("kp", "ki", "kd", "kb", "imax", "out_min", "out_max", "i", "err", "demand", "out")

    def __init__(self, kp: float = 0.0, ki: float = 0.0, kd: float = 0.0, kb: float = 1.0,
                 imax: float = math.inf, out_min: float = -math.inf, out_max: float = math.inf) -> None:
        self.kp = float(kp)
        self.ki = float(ki)
        self.kd = float(kd)
        self.kb = float(kb)          # back-calculation gain, 1/s
        self.imax = float(imax)      # |i| <= imax, output units
        self.out_min = float(out_min)
        self.out_max = float(out_max)
        self.i = 0.0                 # integrator, output units
        self.err = 0.0               # error of the last update
        self.demand = 0.0            # unclamped output of the last update
        self.out = 0.0               # clamped output of the last update

    def reset(self) -> None:
        self.i = 0.0
        self.err = 0.0
        self.demand = 0.0
        self.out = 0.0

    def update(self, err: float, err_rate: float, ff: float = 0.0) -> float:
        """Output for error ``err`` and its rate ``err_rate`` (units/s), plus feed-forward ``ff``.

        A non-finite input returns 0 and leaves the state untouched.
        """
        s = err + err_rate + ff
        if s - s != 0.0:                 # non-finite input (nan - nan and inf - inf are nan; no call)
            self.err = 0.0
            self.demand = 0.0
            self.out = 0.0
            return 0.0
        self.err = err
        v = ff + self.kp * err + self.i + self.kd * err_rate
        self.demand = v
        if v > self.out_max:
            v = self.out_max
        elif v < self.out_min:
            v = self.out_min
        self.out = v
        return v

    def integrate(self, achieved: float, dt_s: float, sat_pos: bool, sat_neg: bool) -> None:
        """Advance the integrator after allocation.

        i += dt (ki e + kb (achieved - demand)), where the ki e part is dropped when it would push further
        into a saturated direction (``sat_pos``: the demand exceeds the + authority). ``achieved`` is what the
        thrusters produced for this loop's mode; with no saturation it equals the demand and the
        back-calculation term is zero. A loop with ki = 0 has no integrator.
        """
        if dt_s <= 0.0 or self.ki == 0.0 or achieved - achieved != 0.0:
            return                   # a P/PD loop keeps i = 0
        e_i = self.ki * self.err
        if (sat_pos and e_i > 0.0) or (sat_neg and e_i < 0.0):
            e_i = 0.0
        i = self.i + dt_s * (e_i + self.kb * (achieved - self.demand))
        imax = self.imax
        if i > imax:
            i = imax
        elif i < -imax:
            i = -imax
        self.i = i


class PidController:
    """The paper's PID autopilot: four decoupled loops writing the four modes of a ``WrenchSetpoint``.

    Attributes written by the core from parameters: ``z_err_max`` (m, depth-error clamp), ``z_trim`` (N,
    heave feed-forward), ``dt_max`` (s), and each loop's gains and output limits.
    """

    def __init__(self) -> None:
        self.speed = Pid()       # eq. (10): tau1 = kp u~ + ki int u~,            u~ = u_d - u
        self.heading = Pid()     # eq. (13): tau6 = kp psi~ - kd r,                psi~ wrapped (14)
        self.depth = Pid()       # eq. (17): tau3 = kp z~ + kd dz~/dt,             z~ = z_r - z
        self.pitch = Pid()       # eq. (19): tau5 = kp th~ + ki int th~ + kd dth~/dt, th~ = theta_r - theta
        self.z_err_max = 1.5
        self.z_trim = 0.0
        self.dt_max = 0.2
        self._speed_on = False

    def reset(self) -> None:
        self.speed.reset()
        self.heading.reset()
        self.depth.reset()
        self.pitch.reset()

    def update(self, st: VehicleState, sp: GuidanceSetpoint, w: WrenchSetpoint) -> None:
        """Demands for this step into ``w`` (allocation-free)."""
        sphi = math.sin(st.phi)
        cphi = math.cos(st.phi)
        sth = math.sin(st.theta)
        cth = math.cos(st.theta)
        # speed PI (eq. 10); off (zero, integrator cleared) when guidance says so
        if sp.speed_active:
            w.tau1 = self.speed.update(sp.u_d - st.u, 0.0)
            self._speed_on = True
        else:
            if self._speed_on:
                self.speed.reset()
                self._speed_on = False
            w.tau1 = 0.0
        # heading PD on the wrapped error with the measured yaw rate (eqs. 13-14)
        e = sp.psi_r - st.psi
        if e > _PI or e < -_PI:                # wrap_pi is the identity inside [-pi, pi]: call it only outside
            e = wrap_pi(e)
        w.tau6 = self.heading.update(e, -st.r)
        # depth PD (eq. 17) on a clamped error; the rate is -dz/dt from the kinematics (derivative on measurement)
        ez = sp.z_r - st.z
        zmax = self.z_err_max
        if ez > zmax:
            ez = zmax
        elif ez < -zmax:
            ez = -zmax
        zdot = -st.u * sth + st.v * cth * sphi + st.w * cth * cphi
        w.tau3 = self.depth.update(ez, -zdot, self.z_trim)
        # pitch PID (eq. 19), derivative on the measured pitch rate theta_dot = q cos(phi) - r sin(phi)
        w.tau5 = self.pitch.update(sp.theta_r - st.theta, -(st.q * cphi - st.r * sphi))

    def integrate(self, status: AllocatorStatus, dt_s: float) -> None:
        """Integrators and back-calculation with the achieved modes (after allocation)."""
        if dt_s > self.dt_max:
            dt_s = self.dt_max
        if self._speed_on:
            # eq. (27) is a deliberate cut, not saturation: back-calculate only against what the thrusters
            # could not give of tau1' = gain tau1 (expressed before the cut), and integrate at the rate the
            # cut lets the surge force through, so a hard turn neither winds the integrator up nor drains it
            gain = status.surge_gain
            ach = status.tau1 / gain if gain > 1e-6 else self.speed.demand
            self.speed.integrate(ach, dt_s * gain, status.sat_pos_1, status.sat_neg_1)
        if self.heading.ki != 0.0:          # the paper's heading and depth loops are PD: nothing to do
            self.heading.integrate(status.tau6, dt_s, status.sat_pos_6, status.sat_neg_6)
        if self.depth.ki != 0.0:
            self.depth.integrate(status.tau3, dt_s, status.sat_pos_3, status.sat_neg_3)
        if self.pitch.ki != 0.0:
            self.pitch.integrate(status.tau5, dt_s, status.sat_pos_5, status.sat_neg_5)

    def bumpless_from(self, st: VehicleState, sp: GuidanceSetpoint, w: WrenchSetpoint) -> None:
        """Preset the integrators so that the next output continues from ``w`` (slow path).

        The speed loop is preset only while it is on: off, its output is zero by rule, not by its integrator,
        and a preset integrator would push the moment the loop turns on with zero error (the LQR's iu is
        left at 0 in the same case).
        """
        self.reset()
        self._speed_on = sp.speed_active
        sth, cth = math.sin(st.theta), math.cos(st.theta)
        sphi, cphi = math.sin(st.phi), math.cos(st.phi)
        for pid, target, err, rate, ff in (
                (self.speed, w.tau1, sp.u_d - st.u, 0.0, 0.0),
                (self.heading, w.tau6, wrap_pi(sp.psi_r - st.psi), -st.r, 0.0),
                (self.depth, w.tau3, max(-self.z_err_max, min(self.z_err_max, sp.z_r - st.z)),
                 -(-st.u * sth + st.v * cth * sphi + st.w * cth * cphi), self.z_trim),
                (self.pitch, w.tau5, sp.theta_r - st.theta, -(st.q * cphi - st.r * sphi), 0.0)):
            if pid.ki > 0.0 and (pid is not self.speed or sp.speed_active):
                i = target - (ff + pid.kp * err + pid.kd * rate)
                pid.i = max(-pid.imax, min(pid.imax, i))
