"""The plant: a 6-DOF double-hull AUV, paper eq. (1) M nu_dot + C(nu) nu + D(nu) nu + g(eta) = tau.

- ``DoubleHullAuv``: M = M_RB + M_A, C(nu) from M, D(nu), g(eta) with a free surface, four thrusters
- ``load_vehicle(path)``: the packaged ``sitl/vehicles/double_hull.toml`` or any vehicle file
- ``derivatives(t, x, thrust_n, out)``: xdot of the 12 states, written into ``out``
- ``command_to_thrust(commands, out)``: HIL_ACTUATOR_CONTROLS scaling (docs/architecture.md)

State x (12): nu = [u v w p q r] body FRD (m/s, rad/s), eta = [x y z phi theta psi] NED (m, rad, zyx Euler).
Generalized force tau = [X Y Z K M N] (N, N m), body FRD. Symbols follow Fossen (2011); see docs/model.md.

Usage::

    auv = load_vehicle()                        # packaged vehicle
    x = auv.rest_state()                        # floating equilibrium at the surface
    xdot = np.empty(12)
    auv.derivatives(0.0, x, (60.0, 60.0, 0.0, 0.0), xdot)
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sitl import vehicle_file
from sitl.vehicle_file import VehicleFileError

__all__ = ["DoubleHullAuv", "VehicleFileError", "load_vehicle", "STATES", "INPUTS", "N_THRUSTERS"]

STATES = ("u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi")
INPUTS = ("X", "Y", "Z", "K", "M", "N")
N_THRUSTERS = 4   # 0 port, 1 starboard (horizontal, push +x); 2 fore, 3 aft (vertical, push +z)


def load_vehicle(path: str | Path | None = None) -> "DoubleHullAuv":
    """The vehicle described by a vehicle file (None -> the packaged ``double_hull.toml``).

    Raises ``VehicleFileError`` with a one-line message naming the file and the entry.
    """
    p = vehicle_file.default_path() if path is None else Path(path)
    return DoubleHullAuv(vehicle_file.read(p), source=str(p))


def smootherstep(s: float) -> float:
    """C2 ramp 0 -> 1 on s in [0, 1] (6 s^5 - 15 s^4 + 10 s^3), clamped outside."""
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * s * (10.0 + s * (6.0 * s - 15.0))


class DoubleHullAuv:
    """Double-hull AUV: parameters, matrices and the equations of motion.

    Paper eq. (1): M nu_dot + C(nu) nu + D(nu) nu + g(eta) = tau, with the ocean current entering through
    the water-relative velocity nu_r = nu - nu_c (Fossen 2011, eq. 10.1 with Property 8.1; the origin is at the
    CG so C_RB needs no linear-velocity terms):

        M nu_r_dot + C(nu_r) nu_r + D(nu_r) nu_r + g(eta) = tau,   nu_c_dot = -omega x v_c   (constant NED current)
        eta_dot = J(eta) nu                                        (zyx Euler kinematics, Fossen eq. 2.40)

    - M = M_RB + M_A is symmetric with the sparsity of a port/starboard symmetric body whose origin is the CG:
      diagonal plus the sway-yaw (m26 = -Y_rdot) and heave-pitch (m35 = -Z_qdot) added-mass couplings.
    - C(nu) nu is Fossen's skew form built from M (eqs. 3.57ff and 6.43, Kirchhoff's equations):
      force = omega x p1, moment = v x p1 + omega x p2 with [p1; p2] = M nu.
    - D(nu) nu: linear at rest + speed-dependent (lift and cross-flow, proportional to u) + quadratic.
    - g(eta): Fossen eq. (4.6) with r_g = 0; near the surface the buoyancy is carried by four stations (two per
      hull), each scaled by the submerged fraction of the hull height there (free surface; docs/model.md).
    - Thrusters: tau1 = X = T0 + T1, tau6 = N = b (T0 - T1), tau3 = Z = T2 + T3, tau5 = M = a (T3 - T2).

    Parameters
    ----------
    params : dict
        ``{name: float}`` for every entry of ``sitl.vehicle_file.SCHEMA`` (as ``vehicle_file.read`` returns).
    source : str
        Where the parameters came from (for messages).
    """

    def __init__(self, params: dict[str, float], source: str = "<parameters>"):
        missing = [n for n in vehicle_file.NAMES if n not in params]
        unknown = [n for n in params if n not in vehicle_file.NAMES]
        if missing:
            raise VehicleFileError(f"vehicle parameters {source}: missing entry {missing[0]}")
        if unknown:
            raise VehicleFileError(f"vehicle parameters {source}: unknown entry {unknown[0]}")
        for n in vehicle_file.NAMES:
            if not math.isfinite(float(params[n])):
                raise VehicleFileError(f"vehicle parameters {source}: entry {n} = {params[n]} is not finite")
        vehicle_file.check_mass_matrix(params, source)
        self.params: dict[str, float] = {n: float(params[n]) for n in vehicle_file.NAMES}
        self.source = source
        pr = self.params
        self.length_m = pr["length_m"]
        self.hull_height_m = pr["hull_height_m"]
        self.arm_horizontal_m = pr["arm_horizontal_m"]
        self.arm_vertical_m = pr["arm_vertical_m"]
        self.thrust_max_n = pr["thrust_max_n"]
        self.thrust_min_n = pr["thrust_min_n"]
        self.time_constant_s = pr["time_constant_s"]
        self.mass_kg = pr["m"]
        self.weight_n = pr["m"] * pr["g"]                       # W
        self.buoyancy_n = pr["rho"] * pr["g"] * pr["volume"]    # B, fully submerged
        self.r_b_m = (pr["x_b"], pr["y_b"], pr["z_b"])

        m = pr["m"]
        self.M_RB = np.diag([m, m, m, pr["Ix"], pr["Iy"], pr["Iz"]])
        ma = np.zeros((6, 6))
        ma[0, 0], ma[1, 1], ma[2, 2] = -pr["X_udot"], -pr["Y_vdot"], -pr["Z_wdot"]
        ma[3, 3], ma[4, 4], ma[5, 5] = -pr["K_pdot"], -pr["M_qdot"], -pr["N_rdot"]
        ma[1, 5] = ma[5, 1] = -pr["Y_rdot"]     # Y_rdot = N_vdot
        ma[2, 4] = ma[4, 2] = -pr["Z_qdot"]     # Z_qdot = M_wdot
        self.M_A = ma
        self.M = self.M_RB + self.M_A
        self.Minv = np.linalg.inv(self.M)
        # thruster effectiveness: tau = B_thr @ T (docs/architecture.md)
        a, b = self.arm_vertical_m, self.arm_horizontal_m
        self.B_thr = np.array([[1.0, 1.0, 0.0, 0.0],
                               [0.0, 0.0, 0.0, 0.0],
                               [0.0, 0.0, 1.0, 1.0],
                               [0.0, 0.0, 0.0, 0.0],
                               [0.0, 0.0, -a, a],
                               [b, -b, 0.0, 0.0]])
        self._current = (0.0, 0.0, 0.0)
        self._rates = self._build_rates()
        self.floating_depth_m = self._floating_depth()

    # ------------------------------------------------------------------ current
    @property
    def current_ned(self) -> tuple[float, float, float]:
        """Constant ocean current (north, east, down), m/s; setting it takes effect at the next evaluation."""
        return self._current

    @current_ned.setter
    def current_ned(self, value) -> None:
        vn, ve, vd = (float(c) for c in value)
        if not (math.isfinite(vn) and math.isfinite(ve) and math.isfinite(vd)):
            raise ValueError(f"current must be finite, got {value!r}")
        self._current = (vn, ve, vd)
        self._rates.set_current(vn, ve, vd)      # the closure's own cells: no rebuild, the next evaluation sees it

    def set_current(self, vn: float, ve: float, vd: float = 0.0) -> None:
        """Set the constant ocean current, m/s in NED."""
        self.current_ned = (vn, ve, vd)

    # ------------------------------------------------------------------ thrusters
    def command_to_thrust(self, commands, out=None) -> np.ndarray:
        """Normalized thruster commands -> thrust per thruster, N (docs/architecture.md).

        c in [-1, 1]: c >= 0 -> c * thrust_max_n (+1 -> 120 N), c < 0 -> c * |thrust_min_n| (-1 -> -85 N).
        Commands beyond +-1 are clamped; NaN gives 0 (never reaches the model).

        Parameters
        ----------
        commands : sequence of 4 floats
        out : ndarray (4,), optional
            Written in place and returned (a new array when None).
        """
        if out is None:
            out = np.zeros(N_THRUSTERS)
        tmax, tmin = self.thrust_max_n, -self.thrust_min_n
        for i in range(N_THRUSTERS):
            c = float(commands[i])
            if c != c:
                c = 0.0
            elif c > 1.0:
                c = 1.0
            elif c < -1.0:
                c = -1.0
            out[i] = c * tmax if c >= 0.0 else c * tmin
        return out

    def clamp_thrust(self, t: float) -> float:
        """One thrust clamped to [thrust_min_n, thrust_max_n], N; NaN -> 0."""
        t = float(t)
        if t != t:
            return 0.0
        return self.thrust_max_n if t > self.thrust_max_n else self.thrust_min_n if t < self.thrust_min_n else t

    def thrust_to_tau(self, thrust_n) -> tuple[float, float, float, float, float, float]:
        """Per-thruster thrust (N, clamped here) -> tau = (X, Y, Z, K, M, N)."""
        c = self.clamp_thrust
        t0, t1, t2, t3 = c(thrust_n[0]), c(thrust_n[1]), c(thrust_n[2]), c(thrust_n[3])
        a, b = self.arm_vertical_m, self.arm_horizontal_m
        return (t0 + t1, 0.0, t2 + t3, 0.0, a * (t3 - t2), b * (t0 - t1))

    # ------------------------------------------------------------------ equations of motion
    def derivatives(self, t: float, x, thrust_n, out: np.ndarray) -> np.ndarray:
        """xdot = f(x, thrust): writes the 12 derivatives into ``out`` and returns it.

        Parameters
        ----------
        t : float
            Time, s (the model is time invariant; kept for the ``updfcn(t, x, u)`` convention).
        x : ndarray (12,)
            [u v w p q r x y z phi theta psi].
        thrust_n : sequence of 4 floats
            Actual thrust of thrusters 0..3, N; clamped to [thrust_min_n, thrust_max_n], NaN -> 0.
            With thruster dynamics on, the lag lives in ``sitl.integrate.Rk4``; this is the lagged thrust.
        out : ndarray (12,)
        """
        return self.derivatives_tau(t, x, self.thrust_to_tau(thrust_n), out)

    def derivatives_tau(self, t: float, x, tau, out: np.ndarray) -> np.ndarray:
        """As ``derivatives`` but driven by the generalized force tau = [X Y Z K M N] (N, N m), not clamped."""
        xs = x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]
        out[:] = self._rates(xs[0], xs[1], xs[2], xs[3], xs[4], xs[5], xs[8], xs[9], xs[10], xs[11],
                             float(tau[0]), float(tau[1]), float(tau[2]), float(tau[3]), float(tau[4]),
                             float(tau[5]))
        return out

    def buoyancy_at(self, z_m: float) -> float:
        """Buoyancy of the level vehicle with its CG at depth z (N): B times the submerged fraction of the hull
        height, smoothed (C2), the hull height centred on the CB."""
        h = self.hull_height_m
        return self.buoyancy_n * smootherstep((z_m + self.r_b_m[2] + 0.5 * h) / h)

    def rest_state(self, north_m: float = 0.0, east_m: float = 0.0, psi_rad: float = 0.0) -> np.ndarray:
        """At rest at the surface, level, at its floating equilibrium depth (no transient at t = 0)."""
        x = np.zeros(12)
        x[6], x[7], x[8], x[11] = north_m, east_m, self.floating_depth_m, psi_rad
        return x

    def trim_tau(self, u0: float) -> tuple[float, float, float, float, float, float]:
        """Generalized force that holds nu = (u0, 0, 0, 0, 0, 0), level, fully submerged, no current.

        X balances the surge drag, Z the residual buoyancy, M and N the CB offset; K and Y are zero.
        """
        pr = self.params
        xd = -(pr["X_u"] + pr["X_uu"] * abs(u0)) * u0
        wb = self.weight_n - self.buoyancy_n
        return (xd, 0.0, -wb, pr["y_b"] * self.buoyancy_n, -pr["x_b"] * self.buoyancy_n, 0.0)

    def _floating_depth(self) -> float:
        """Depth z where buoyancy equals weight (bisection on the smooth submerged fraction).

        A vehicle that is not positively buoyant has no floating equilibrium: it rests just submerged
        (hull top at the surface) and sinks from there.
        """
        w, h = self.weight_n, self.hull_height_m
        if self.buoyancy_n <= w:
            return 0.5 * h - self.r_b_m[2]
        lo, hi = -0.5 * h - self.r_b_m[2], 0.5 * h - self.r_b_m[2]
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid == lo or mid == hi:
                break
            if self.buoyancy_at(mid) < w:
                lo = mid
            else:
                hi = mid
        # the end whose residual force is smaller
        return lo if abs(self.buoyancy_at(lo) - w) <= abs(self.buoyancy_at(hi) - w) else hi

    def _build_rates(self):
        """The right-hand side as a closure over plain floats (the hot path of ``Rk4``).

        ``rates(u, v, w, p, q, r, z, phi, theta, psi, X, Y, Z, K, M, N)`` returns the 12-tuple xdot.
        M^-1 is precomputed and C(nu_r) nu_r, D(nu_r) nu_r are hand-expanded on M's nonzeros only.
        """
        pr = self.params
        M, Mi = self.M, self.Minv
        m11, m22, m33, m44, m55, m66 = (float(M[i, i]) for i in range(6))
        m26, m35 = float(M[1, 5]), float(M[2, 4])
        i11, i22, i33, i44, i55, i66 = (float(Mi[i, i]) for i in range(6))
        i26, i35 = float(Mi[1, 5]), float(Mi[2, 4])
        X_u, Y_v, Z_w, K_p, M_q, N_r = pr["X_u"], pr["Y_v"], pr["Z_w"], pr["K_p"], pr["M_q"], pr["N_r"]
        Y_uv, Y_ur, Z_uw, Z_uq = pr["Y_uv"], pr["Y_ur"], pr["Z_uw"], pr["Z_uq"]
        M_uw, M_uq, N_uv, N_ur = pr["M_uw"], pr["M_uq"], pr["N_uv"], pr["N_ur"]
        X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr = pr["X_uu"], pr["Y_vv"], pr["Z_ww"], pr["K_pp"], pr["M_qq"], pr["N_rr"]
        W, B = self.weight_n, self.buoyancy_n
        xb, yb, zb = pr["x_b"], pr["y_b"], pr["z_b"]
        h = self.hull_height_m
        inv_h = 1.0 / h
        # free surface: the buoyancy B is shared by four stations (two per hull), x_b -+ sx, y_b -+ sy, z_b;
        # station i sits at depth z + e . p_i (e = third row of R) and gives B/4 times its submerged fraction
        # smootherstep((depth_i + h/2)/h). Fully submerged this is exactly B acting at r_b.
        sx, sy = pr["station_x_m"], pr["hull_y_m"]
        st = ((xb + sx, yb - sy), (xb + sx, yb + sy), (xb - sx, yb - sy), (xb - sx, yb + sy))
        b4 = 0.25 * B
        # deeper than this every station is submerged whatever the attitude: the plain point-CB formula
        z_deep = 0.5 * h + max(math.sqrt(px * px + py * py + zb * zb) for px, py in st)
        bxb, byb, bzb = B * xb, B * yb, B * zb
        hh = 0.5 * h
        vcn, vce, vcd = self._current
        has_current = vcn != 0.0 or vce != 0.0 or vcd != 0.0
        cos, sin, fabs = math.cos, math.sin, math.fabs

        def set_current(vn: float, ve: float, vd: float) -> None:
            """A new constant NED current for the following evaluations (a time-varying current is set once per
            control period, sitl.perturb); zero takes the no-current branch again, bit for bit the nominal plant."""
            nonlocal vcn, vce, vcd, has_current
            vcn, vce, vcd = vn, ve, vd
            has_current = vn != 0.0 or ve != 0.0 or vd != 0.0

        def rates(u, v, w, p, q, r, z, phi, theta, psi, X, Y, Z, K, Mm, N):
            cph, sph = cos(phi), sin(phi)
            cth, sth = cos(theta), sin(theta)
            cps, sps = cos(psi), sin(psi)
            # R = R_z(psi) R_y(theta) R_x(phi), body -> NED (Fossen eq. 2.18)
            r00 = cps * cth
            r01 = cps * sth * sph - sps * cph
            r02 = cps * sth * cph + sps * sph
            r10 = sps * cth
            r11 = sps * sth * sph + cps * cph
            r12 = sps * sth * cph - cps * sph
            r21 = cth * sph
            r22 = cth * cph
            if has_current:
                # nu_c = R^T v_c (body components of the constant NED current)
                uc = r00 * vcn + r10 * vce - sth * vcd
                vc = r01 * vcn + r11 * vce + r21 * vcd
                wc = r02 * vcn + r12 * vce + r22 * vcd
                ur, vr, wr = u - uc, v - vc, w - wc
            else:
                uc = vc = wc = 0.0
                ur, vr, wr = u, v, w
            # C(nu_r) nu_r from M (Kirchhoff): [p1; p2] = M nu_r
            p1x = m11 * ur
            p1y = m22 * vr + m26 * r
            p1z = m33 * wr + m35 * q
            p2x = m44 * p
            p2y = m35 * wr + m55 * q
            p2z = m26 * vr + m66 * r
            # restoring, eq. (4.6) with r_g = 0, buoyancy through the free-surface stations
            if z >= z_deep:
                sb, sbx, sby, sbz = B, bxb, byb, bzb
            else:
                sb = sbx = sby = 0.0
                zc = z + r22 * zb + hh
                for px, py in st:
                    sv = (zc - sth * px + r21 * py) * inv_h
                    if sv >= 1.0:
                        bi = b4
                    elif sv <= 0.0:
                        continue
                    else:
                        bi = b4 * sv * sv * sv * (10.0 + sv * (6.0 * sv - 15.0))
                    sb += bi
                    sbx += bi * px
                    sby += bi * py
                sbz = sb * zb
            wmb = W - sb
            # tau - C nu_r - D nu_r - g, term by term (hydrodynamic derivatives are RHS forces)
            au = fabs(ur)
            fx = (X - (q * p1z - r * p1y) + (X_u + X_uu * au) * ur - wmb * sth)
            fy = (Y - (r * p1x - p * p1z) + (Y_v + Y_uv * au + Y_vv * fabs(vr)) * vr + Y_ur * ur * r
                  + wmb * r21)
            fz = (Z - (p * p1y - q * p1x) + (Z_w + Z_uw * au + Z_ww * fabs(wr)) * wr + Z_uq * ur * q
                  + wmb * r22)
            fk = (K - (vr * p1z - wr * p1y + q * p2z - r * p2y) + (K_p + K_pp * fabs(p)) * p
                  - sby * r22 + sbz * r21)
            fm = (Mm - (wr * p1x - ur * p1z + r * p2x - p * p2z) + (M_q + M_uq * ur + M_qq * fabs(q)) * q
                  + M_uw * ur * wr + sbz * sth + sbx * r22)
            fn = (N - (ur * p1y - vr * p1x + p * p2y - q * p2x) + (N_r + N_ur * ur + N_rr * fabs(r)) * r
                  + N_uv * ur * vr - sbx * r21 - sby * sth)
            # nu_dot = M^-1 (...) - omega x nu_c   (nu_c_dot = -omega x nu_c for a constant NED current)
            du = i11 * fx
            dv = i22 * fy + i26 * fn
            dw = i33 * fz + i35 * fm
            dp = i44 * fk
            dq = i35 * fz + i55 * fm
            dr = i26 * fy + i66 * fn
            if has_current:
                du -= q * wc - r * vc
                dv -= r * uc - p * wc
                dw -= p * vc - q * uc
            # eta_dot = J(eta) nu (Fossen eq. 2.40)
            dxn = r00 * u + r01 * v + r02 * w
            dye = r10 * u + r11 * v + r12 * w
            dzd = -sth * u + r21 * v + r22 * w
            if fabs(cth) < 1e-9:                       # Euler singularity at theta = +-90 deg
                cth = 1e-9 if cth >= 0.0 else -1e-9
            qs_rc = q * sph + r * cph
            return (du, dv, dw, dp, dq, dr, dxn, dye, dzd,
                    p + qs_rc * sth / cth, q * cph - r * sph, qs_rc / cth)

        rates.set_current = set_current
        return rates
