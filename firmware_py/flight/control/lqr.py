"""LQR state feedback: longitudinal (eqs. 20-24) and lateral (eqs. 25-26); gains come from the gains file.

- Longitudinal: x = [u - u_d, w, q, theta - theta_r, z - z_r, int(u - u_d), int(theta - theta_r)]
  (eqs. 21-23; the selector of eq. (24) read as the 2 x 5 [1 0 0 0 0; 0 0 0 1 0]),
  [tau1, tau3, tau5] = trim - K_lon x, with the trim tau1_0 = u_ff u_d + u_ff2 |u_d| u_d (CTL_U_FF,
  CTL_U_FF_QUAD: the thrust that holds u_d against the steady drag -(X_u + X_uu |u|) u, not the slope of
  eq. 9, which is the drag's derivative at u0), tau3_0 = CTL_Z_TRIM (residual buoyancy), tau5_0 = 0.
- Lateral: x = [v, r, wrap(psi - psi_r)] (eq. 25), tau6 = -K_lat x (eq. 26).
- NaN guard: a non-finite state, setpoint or integrator gives a zero wrench (all four modes).
- Anti-windup of the two integrators: conditional integration against the saturation flags of the mode
  each one is designed for (int_u -> tau1, int_theta -> tau5), and a limit on each.
The gains are designed offline (``python -m firmware_py.design``, python-control); nothing is solved here.
"""
from __future__ import annotations

import math

import numpy as np

from firmware_py.flight.guidance.los import wrap_pi
from firmware_py.flight.topics import AllocatorStatus, GuidanceSetpoint, VehicleState, WrenchSetpoint

__all__ = ["LqrController"]

_PI = math.pi


class LqrController:
    """Longitudinal 3 x 7 and lateral 1 x 3 state feedback with protected integrators.

    Attributes written by the core from parameters: ``u_ff`` (N s/m), ``u_ff2`` (kg/m), ``z_trim`` (N),
    ``z_err_max`` (m), ``iu_max`` (m), ``ith_max`` (rad s), ``dt_max`` (s).
    """

    def __init__(self, k_lon=None, k_lat=None) -> None:
        self.u_ff = 0.0          # surge trim tau1_0 = u_ff u_d + u_ff2 |u_d| u_d
        self.u_ff2 = 0.0
        self.z_trim = 0.0
        self.z_err_max = 1.5
        self.iu_max = math.inf
        self.ith_max = math.inf
        self.dt_max = 0.2
        self.iu = 0.0            # int(u - u_d) dt, m (eq. 22)
        self.ith = 0.0           # int(theta - theta_r) dt, rad s (eq. 23)
        self._eu = 0.0
        self._eth = 0.0
        self._speed_on = False
        self._k1 = (0.0,) * 7
        self._k3 = (0.0,) * 7
        self._k5 = (0.0,) * 7
        self._k6 = (0.0,) * 3
        self.set_gains(np.zeros((3, 7)) if k_lon is None else k_lon, np.zeros((1, 3)) if k_lat is None else k_lat)

    def set_gains(self, k_lon, k_lat) -> None:
        """Slow path: take K_lon (3 x 7, rows tau1, tau3, tau5) and K_lat (1 x 3)."""
        kl = np.asarray(k_lon, dtype=float)
        kh = np.asarray(k_lat, dtype=float)
        if kl.shape != (3, 7) or kh.shape != (1, 3) or not (np.isfinite(kl).all() and np.isfinite(kh).all()):
            raise ValueError(f"LQR gains must be finite 3x7 and 1x3, got {kl.shape} and {kh.shape}")
        self._k1 = tuple(float(v) for v in kl[0])
        self._k3 = tuple(float(v) for v in kl[1])
        self._k5 = tuple(float(v) for v in kl[2])
        self._k6 = tuple(float(v) for v in kh[0])

    @property
    def k_lon(self) -> np.ndarray:
        return np.array([self._k1, self._k3, self._k5])

    @property
    def k_lat(self) -> np.ndarray:
        return np.array([self._k6])

    def trim(self, u_d: float) -> float:
        """Surge trim tau1_0, N: the thrust that holds u_d against the steady drag (u_ff u + u_ff2 |u| u)."""
        return (self.u_ff + self.u_ff2 * abs(u_d)) * u_d

    def reset(self) -> None:
        self.iu = 0.0
        self.ith = 0.0
        self._eu = 0.0
        self._eth = 0.0

    def update(self, st: VehicleState, sp: GuidanceSetpoint, w: WrenchSetpoint) -> None:
        """u = trim - K x for both subsystems into ``w`` (allocation-free)."""
        u_d = sp.u_d
        eu = st.u - u_d
        eth = st.theta - sp.theta_r
        ez = st.z - sp.z_r
        ww = st.w
        q = st.q
        iu = self.iu
        ith = self.ith
        ev = st.v
        er = st.r
        epsi = st.psi - sp.psi_r
        s = eu + eth + ez + ww + q + iu + ith + ev + er + epsi + u_d
        if s - s != 0.0:               # any non-finite state, either subsystem (nan - nan, inf - inf are nan)
            w.tau1 = w.tau3 = w.tau5 = w.tau6 = 0.0
            return
        zmax = self.z_err_max
        if ez > zmax:
            ez = zmax
        elif ez < -zmax:
            ez = -zmax
        self._eu = eu
        self._eth = eth
        a0, a1, a2, a3, a4, a5, a6 = self._k1
        b0, b1, b2, b3, b4, b5, b6 = self._k3
        c0, c1, c2, c3, c4, c5, c6 = self._k5
        if sp.speed_active:
            trim = (self.u_ff + self.u_ff2 * (u_d if u_d >= 0.0 else -u_d)) * u_d
            w.tau1 = trim - (a0 * eu + a1 * ww + a2 * q + a3 * eth + a4 * ez + a5 * iu + a6 * ith)
            self._speed_on = True
        else:
            if self._speed_on:
                self.iu = iu = 0.0
                self._speed_on = False
            w.tau1 = 0.0
        w.tau3 = self.z_trim - (b0 * eu + b1 * ww + b2 * q + b3 * eth + b4 * ez + b5 * iu + b6 * ith)
        w.tau5 = -(c0 * eu + c1 * ww + c2 * q + c3 * eth + c4 * ez + c5 * iu + c6 * ith)
        d0, d1, d2 = self._k6
        if epsi > _PI or epsi < -_PI:          # wrap_pi is the identity inside [-pi, pi]: call it only outside
            epsi = wrap_pi(epsi)
        w.tau6 = -(d0 * ev + d1 * er + d2 * epsi)

    def integrate(self, status: AllocatorStatus, dt_s: float) -> None:
        """Advance int(u - u_d) and int(theta - theta_r) unless that drives a saturated mode further."""
        if dt_s <= 0.0:
            return
        if dt_s > self.dt_max:
            dt_s = self.dt_max
        if self._speed_on:
            de = self._eu * dt_s
            push = -self._k1[5] * de          # change of tau1 this increment would cause
            if not ((status.sat_pos_1 and push > 0.0) or (status.sat_neg_1 and push < 0.0)):
                iu = self.iu + de
                m = self.iu_max
                self.iu = m if iu > m else (-m if iu < -m else iu)
        de = self._eth * dt_s
        push = -self._k5[6] * de
        if not ((status.sat_pos_5 and push > 0.0) or (status.sat_neg_5 and push < 0.0)):
            ith = self.ith + de
            m = self.ith_max
            self.ith = m if ith > m else (-m if ith < -m else ith)

    def bumpless_from(self, st: VehicleState, sp: GuidanceSetpoint, w: WrenchSetpoint) -> None:
        """Preset the integrators so that tau1 and tau5 continue from ``w`` (slow path, least squares)."""
        self.reset()
        self._speed_on = sp.speed_active
        ez = max(-self.z_err_max, min(self.z_err_max, st.z - sp.z_r))
        x5 = np.array([st.u - sp.u_d, st.w, st.q, st.theta - sp.theta_r, ez])
        kl = self.k_lon
        rhs = np.array([self.trim(sp.u_d) - w.tau1 if sp.speed_active else 0.0, -w.tau5]) \
            - np.array([kl[0, :5] @ x5 if sp.speed_active else 0.0, kl[2, :5] @ x5])
        a = np.array([[kl[0, 5] if sp.speed_active else 1.0, kl[0, 6] if sp.speed_active else 0.0],
                      [kl[2, 5] if sp.speed_active else 0.0, kl[2, 6]]])
        # rhs = K_int [iu, ith]: the integrator values that reproduce the current tau1 and tau5
        sol, *_ = np.linalg.lstsq(a, rhs, rcond=None)
        if np.isfinite(sol).all():
            self.iu = float(np.clip(sol[0], -self.iu_max, self.iu_max)) if sp.speed_active else 0.0
            self.ith = float(np.clip(sol[1], -self.ith_max, self.ith_max))
