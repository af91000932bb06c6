"""Fixed-step fourth-order Runge-Kutta integration of the plant.

- ``Rk4(auv, dt_s, x0)``: one fixed step per ``step(thrust_n)``, the thrust held over the step
- thruster dynamics (vehicle-file ``time_constant_s`` > 0): the four thrust states follow their exact solution
  over the step (the command is held), sampled at the body's RK4 stage times
- no per-step arrays: the stages run on plain floats and the state array ``x`` is written in place

The same inputs give a bit-identical trajectory (no randomness, no adaptive steps, fixed operation order).

Usage::

    sim = Rk4(load_vehicle(), dt_s=0.005)      # at rest at the surface
    for _ in range(200):
        sim.step((60.0, 60.0, 0.0, 0.0))      # 1 s of half-power straight ahead
    sim.x, sim.t_s, sim.steps
"""
from __future__ import annotations

import math

import numpy as np

from sitl.vehicle import N_THRUSTERS, DoubleHullAuv

__all__ = ["Rk4", "MAX_DT_S"]

MAX_DT_S = 0.010   # physics step limit, s (issue 2 section 2)


class Rk4:
    """Classical RK4 on ``DoubleHullAuv`` with a fixed step.

    Parameters
    ----------
    auv : DoubleHullAuv
    dt_s : float
        Step, s, in (0, 0.01].
    x0 : array-like (12,), optional
        Initial state [u v w p q r x y z phi theta psi]; None -> ``auv.rest_state()`` (at rest at the surface
        at the origin, heading north, at its floating equilibrium).

    Attributes
    ----------
    x : ndarray (12,)
        Current state, updated in place by ``step``.
    thrust_n : ndarray (4,)
        Thrust the thrusters deliver now, N (equals the last command when thruster dynamics are off).
    t_s : float
        Simulation time, s (``steps * dt_s``, so it does not drift).
    steps : int
    """

    def __init__(self, auv: DoubleHullAuv, dt_s: float = 0.005, x0=None):
        dt_s = float(dt_s)
        if not (0.0 < dt_s <= MAX_DT_S):
            raise ValueError(f"dt_s must be in (0, {MAX_DT_S}] s, got {dt_s!r}")
        self.auv = auv
        self.dt_s = dt_s
        self.x = np.zeros(12)
        self.thrust_n = np.zeros(N_THRUSTERS)
        self.t_s = 0.0
        self.steps = 0
        self._lag_tc = 0.0              # the lag whose step factors are cached below
        self._lag_half = self._lag_full = 0.0
        self.reset(x0)

    def reset(self, x0=None) -> None:
        """Back to t = 0 at ``x0`` (None -> rest at the surface), thrusters at zero."""
        if x0 is None:
            x0 = self.auv.rest_state()
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (12,):
            raise ValueError(f"x0 must have 12 elements, got shape {x0.shape}")
        if not np.all(np.isfinite(x0)):
            raise ValueError("x0 must be finite")
        self.x[:] = x0
        self.thrust_n[:] = 0.0
        self.t_s = 0.0
        self.steps = 0

    def step(self, thrust_n) -> None:
        """Advance one step of ``dt_s`` with the commanded thrust of thrusters 0..3 (N) held over it.

        Commands are clamped to [thrust_min_n, thrust_max_n]; NaN counts as 0.
        """
        auv = self.auv
        lo, hi = auv.thrust_min_n, auv.thrust_max_n
        c0, c1, c2, c3 = float(thrust_n[0]), float(thrust_n[1]), float(thrust_n[2]), float(thrust_n[3])
        # clamp (NaN fails every comparison and becomes 0)
        c0 = c0 if lo <= c0 <= hi else (hi if c0 > hi else lo if c0 < lo else 0.0)
        c1 = c1 if lo <= c1 <= hi else (hi if c1 > hi else lo if c1 < lo else 0.0)
        c2 = c2 if lo <= c2 <= hi else (hi if c2 > hi else lo if c2 < lo else 0.0)
        c3 = c3 if lo <= c3 <= hi else (hi if c3 > hi else lo if c3 < lo else 0.0)
        if auv.time_constant_s > 0.0:
            self._step_lag(c0, c1, c2, c3)
        else:
            a, b = auv.arm_vertical_m, auv.arm_horizontal_m
            self._step_tau(c0 + c1, c2 + c3, a * (c3 - c2), b * (c0 - c1))
            tn = self.thrust_n
            tn[0] = c0
            tn[1] = c1
            tn[2] = c2
            tn[3] = c3
        self.steps += 1
        self.t_s = self.steps * self.dt_s

    def _step_tau(self, X: float, Z: float, Mm: float, N: float) -> None:
        """One RK4 step with tau = (X, 0, Z, 0, M, N) constant over the step."""
        f = self.auv._rates
        h = self.dt_s
        h2 = 0.5 * h
        h6 = h / 6.0
        x = self.x
        it = x.item                     # item() and item assignment allocate no array (tolist, x[:] = do)
        u, v, w, p, q, r = it(0), it(1), it(2), it(3), it(4), it(5)
        xn, ye, z, ph, th, ps = it(6), it(7), it(8), it(9), it(10), it(11)
        du1, dv1, dw1, dp1, dq1, dr1, dx1, dy1, dz1, df1, dt1, ds1 = f(
            u, v, w, p, q, r, z, ph, th, ps, X, 0.0, Z, 0.0, Mm, N)
        du2, dv2, dw2, dp2, dq2, dr2, dx2, dy2, dz2, df2, dt2, ds2 = f(
            u + h2 * du1, v + h2 * dv1, w + h2 * dw1, p + h2 * dp1, q + h2 * dq1, r + h2 * dr1,
            z + h2 * dz1, ph + h2 * df1, th + h2 * dt1, ps + h2 * ds1, X, 0.0, Z, 0.0, Mm, N)
        du3, dv3, dw3, dp3, dq3, dr3, dx3, dy3, dz3, df3, dt3, ds3 = f(
            u + h2 * du2, v + h2 * dv2, w + h2 * dw2, p + h2 * dp2, q + h2 * dq2, r + h2 * dr2,
            z + h2 * dz2, ph + h2 * df2, th + h2 * dt2, ps + h2 * ds2, X, 0.0, Z, 0.0, Mm, N)
        du4, dv4, dw4, dp4, dq4, dr4, dx4, dy4, dz4, df4, dt4, ds4 = f(
            u + h * du3, v + h * dv3, w + h * dw3, p + h * dp3, q + h * dq3, r + h * dr3,
            z + h * dz3, ph + h * df3, th + h * dt3, ps + h * ds3, X, 0.0, Z, 0.0, Mm, N)
        x[0] = u + h6 * (du1 + 2.0 * (du2 + du3) + du4)
        x[1] = v + h6 * (dv1 + 2.0 * (dv2 + dv3) + dv4)
        x[2] = w + h6 * (dw1 + 2.0 * (dw2 + dw3) + dw4)
        x[3] = p + h6 * (dp1 + 2.0 * (dp2 + dp3) + dp4)
        x[4] = q + h6 * (dq1 + 2.0 * (dq2 + dq3) + dq4)
        x[5] = r + h6 * (dr1 + 2.0 * (dr2 + dr3) + dr4)
        x[6] = xn + h6 * (dx1 + 2.0 * (dx2 + dx3) + dx4)
        x[7] = ye + h6 * (dy1 + 2.0 * (dy2 + dy3) + dy4)
        x[8] = z + h6 * (dz1 + 2.0 * (dz2 + dz3) + dz4)
        x[9] = ph + h6 * (df1 + 2.0 * (df2 + df3) + df4)
        x[10] = th + h6 * (dt1 + 2.0 * (dt2 + dt3) + dt4)
        x[11] = _wrap(ps + h6 * (ds1 + 2.0 * (ds2 + ds3) + ds4))

    def _step_lag(self, c0: float, c1: float, c2: float, c3: float) -> None:
        """One RK4 step of the 12 body states with the thrust of the lag T_dot = (T_cmd - T) / time_constant_s.

        The lag is linear with the command held over the step, so its solution is exact,
        T(s) = T_cmd + (T(0) - T_cmd) exp(-s / time_constant_s), and the body's RK4 stages take the thrust at
        their own times (0, h/2, h/2, h). RK4 on the lag itself is unstable for h / time_constant_s > 2.79 (a lag
        under 1.8 ms at the 5 ms step diverged); the exact solution is stable for any lag, docs/sitl.md.
        """
        auv = self.auv
        f = auv._rates
        h = self.dt_s
        h2 = 0.5 * h
        h6 = h / 6.0
        if auv.time_constant_s != self._lag_tc:            # exp(-h/2/tc), exp(-h/tc): once per lag value
            self._lag_tc = auv.time_constant_s
            self._lag_half = math.exp(-h2 / auv.time_constant_s)
            self._lag_full = math.exp(-h / auv.time_constant_s)
        eh, ef = self._lag_half, self._lag_full
        a, b = auv.arm_vertical_m, auv.arm_horizontal_m
        tn = self.thrust_n
        t0, t1, t2, t3 = tn.item(0), tn.item(1), tn.item(2), tn.item(3)
        a0, a1, a2, a3 = c0 + (t0 - c0) * eh, c1 + (t1 - c1) * eh, c2 + (t2 - c2) * eh, c3 + (t3 - c3) * eh  # at h/2
        d0, d1, d2, d3 = c0 + (t0 - c0) * ef, c1 + (t1 - c1) * ef, c2 + (t2 - c2) * ef, c3 + (t3 - c3) * ef  # at h
        tn[0] = d0
        tn[1] = d1
        tn[2] = d2
        tn[3] = d3
        x = self.x
        it = x.item                     # item() and item assignment allocate no array (tolist, x[:] = do)
        u, v, w, p, q, r = it(0), it(1), it(2), it(3), it(4), it(5)
        xn, ye, z, ph, th, ps = it(6), it(7), it(8), it(9), it(10), it(11)
        X, Z, Mm, N = t0 + t1, t2 + t3, a * (t3 - t2), b * (t0 - t1)
        du1, dv1, dw1, dp1, dq1, dr1, dx1, dy1, dz1, df1, dt1, ds1 = f(
            u, v, w, p, q, r, z, ph, th, ps, X, 0.0, Z, 0.0, Mm, N)
        X, Z, Mm, N = a0 + a1, a2 + a3, a * (a3 - a2), b * (a0 - a1)
        du2, dv2, dw2, dp2, dq2, dr2, dx2, dy2, dz2, df2, dt2, ds2 = f(
            u + h2 * du1, v + h2 * dv1, w + h2 * dw1, p + h2 * dp1, q + h2 * dq1, r + h2 * dr1,
            z + h2 * dz1, ph + h2 * df1, th + h2 * dt1, ps + h2 * ds1, X, 0.0, Z, 0.0, Mm, N)
        du3, dv3, dw3, dp3, dq3, dr3, dx3, dy3, dz3, df3, dt3, ds3 = f(
            u + h2 * du2, v + h2 * dv2, w + h2 * dw2, p + h2 * dp2, q + h2 * dq2, r + h2 * dr2,
            z + h2 * dz2, ph + h2 * df2, th + h2 * dt2, ps + h2 * ds2, X, 0.0, Z, 0.0, Mm, N)
        X, Z, Mm, N = d0 + d1, d2 + d3, a * (d3 - d2), b * (d0 - d1)
        du4, dv4, dw4, dp4, dq4, dr4, dx4, dy4, dz4, df4, dt4, ds4 = f(
            u + h * du3, v + h * dv3, w + h * dw3, p + h * dp3, q + h * dq3, r + h * dr3,
            z + h * dz3, ph + h * df3, th + h * dt3, ps + h * ds3, X, 0.0, Z, 0.0, Mm, N)
        x[0] = u + h6 * (du1 + 2.0 * (du2 + du3) + du4)
        x[1] = v + h6 * (dv1 + 2.0 * (dv2 + dv3) + dv4)
        x[2] = w + h6 * (dw1 + 2.0 * (dw2 + dw3) + dw4)
        x[3] = p + h6 * (dp1 + 2.0 * (dp2 + dp3) + dp4)
        x[4] = q + h6 * (dq1 + 2.0 * (dq2 + dq3) + dq4)
        x[5] = r + h6 * (dr1 + 2.0 * (dr2 + dr3) + dr4)
        x[6] = xn + h6 * (dx1 + 2.0 * (dx2 + dx3) + dx4)
        x[7] = ye + h6 * (dy1 + 2.0 * (dy2 + dy3) + dy4)
        x[8] = z + h6 * (dz1 + 2.0 * (dz2 + dz3) + dz4)
        x[9] = ph + h6 * (df1 + 2.0 * (df2 + df3) + df4)
        x[10] = th + h6 * (dt1 + 2.0 * (dt2 + dt3) + dt4)
        x[11] = _wrap(ps + h6 * (ds1 + 2.0 * (ds2 + ds3) + ds4))


_PI = math.pi
_TWO_PI = 2.0 * math.pi


def _wrap(a: float) -> float:
    """Heading to [-pi, pi) after a step (psi enters the model only through sin and cos)."""
    if -_PI <= a < _PI:
        return a
    return (a + _PI) % _TWO_PI - _PI
