"""A test plant from the paper's own linear models, for closed-loop checks of the core in one process.

Velocity dynamics: surge eq. (9), lateral eq. (11), heave-pitch eq. (15), each read as a model of the
absolute velocities (the operating point's trim is the linear drag); kinematics: the full Euler-angle
transformation (roll passive, held at zero), so pitching a moving vehicle changes its depth, which eq. (15)'s
z row leaves out. An optional residual buoyancy (N, negative = floats up) acts in heave.
Thrusters map to modes as in docs/architecture.md. Fixed-step RK4 with the thrust held over the step.
"""
from __future__ import annotations

import math


class PaperPlant:
    def __init__(self, a_m: float = 0.9, b_m: float = 0.5, buoyancy_n: float = 0.0):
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
        Zt = Z + self.zb
        dw = -0.2604 * w + 0.4482 * q + 0.0974 * th + 0.0012 * Zt - 0.0003 * M   # eq. (15)
        dq = -0.7934 * w - 0.3070 * q - 1.0902 * th - 0.0003 * Zt + 0.0034 * M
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
