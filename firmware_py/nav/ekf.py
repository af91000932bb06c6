"""Error-state extended Kalman filter: position, velocity, attitude, gyro bias, accelerometer bias (15 states).

After J. Sola, "Quaternion kinematics for the error-state Kalman filter" (2017), sections 5 and 7, with the
attitude error local (body frame): R_true = R (I + [dtheta]x).

- nominal state (plain floats): p (NED, m), v (NED, m/s), q = (w, x, y, z) body -> NED, b_g (rad/s), b_a (m/s^2)
- error state dx = [dp dv dtheta db_g db_a] and its covariance ``P`` (15 x 15, preallocated)
- ``predict(ax, ay, az, gx, gy, gz, dt)``: one IMU sample (specific force, body rates): the nominal state by
  Sola eq. (260), P <- F P F^T + Q with F of eq. (269) and Q of eq. (270) built from noise densities
- ``update_depth`` (pressure), ``update_velocity_body`` (DVL), ``update_heading`` (compass), ``update_ne``
  (GPS), ``update_gravity`` (the mean specific force as a gravity reference, while unaided): each returns its innovation test ratio (NIS / gate threshold); above 1 the measurement is rejected
  and nothing changes. Accepted: K = P H^T S^-1, Joseph-form covariance update, the error injected into the
  nominal state and reset to zero (the reset Jacobian is taken as identity, Sola section 6.3: G ~ I for small
  dtheta), P symmetrized.

Allocation-free: every matrix is preallocated, products go through ``np.dot(out=)`` (its C function) and ufuncs with ``out=``;
scalars are plain floats. Frames: NED, body FRD; the accelerometer measures f = R^T (a - g), g = (0, 0, +g).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["ErrorStateEkf", "N_STATES", "GRAVITY", "chi2_gate"]

N_STATES = 15
P_, V_, TH_, BG_, BA_ = 0, 3, 6, 9, 12      # block offsets in the error state
GRAVITY = 9.81                              # m/s^2, the vehicle file's g
# np.dot's C function without the __array_function__ dispatcher (NEP 18 ``_implementation``): the dispatcher
# packs its arguments into a tuple on every call, an allocation in the filter's step
_dot = getattr(np.dot, "_implementation", np.dot)


def chi2_gate(sigma: float, dof: int) -> float:
    """Gate threshold on NIS for ``dof`` (1-3) measurements: the chi-square quantile at the probability that a
    normal lies within ``sigma`` standard deviations (sigma = 5: 25 for one measurement). Closed forms of the
    chi-square tail for 1, 2, 3 degrees of freedom (in erfc, exact far out), the last inverted by bisection;
    slow path, no scipy in the firmware."""
    q = math.erfc(sigma / math.sqrt(2.0))          # the tail probability
    if dof == 1:
        return sigma * sigma
    if dof == 2:
        return -2.0 * math.log(q)
    if dof != 3:
        raise ValueError(f"chi2_gate: dof {dof} not in 1..3")

    def tail3(x: float) -> float:
        return math.erfc(math.sqrt(0.5 * x)) + math.sqrt(2.0 * x / math.pi) * math.exp(-0.5 * x)
    lo, hi = 0.0, 1.0
    while tail3(hi) > q:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if tail3(mid) > q:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


class _Work:
    """Preallocated arrays of an m-dimensional update."""

    def __init__(self, m: int):
        self.m = m
        self.H = np.zeros((m, N_STATES))
        self.HT = self.H.T
        self.PHt = np.zeros((N_STATES, m))
        self.S = np.zeros((m, m))
        self.Si = np.zeros((m, m))
        self.K = np.zeros((N_STATES, m))
        self.KT = self.K.T
        self.R = np.zeros((m, m))
        self.KR = np.zeros((N_STATES, m))
        self.y = np.zeros(m)


class ErrorStateEkf:
    """The filter. Noise figures (set them before ``reset``; ``Navigator`` copies them from parameters):

    acc_noise (m/s^2/sqrt(Hz)), gyro_noise (rad/s/sqrt(Hz)), acc_walk (m/s^2/sqrt(s)), gyro_walk (rad/s/sqrt(s)).
    """

    def __init__(self) -> None:
        self.acc_noise = 1.0e-3
        self.gyro_noise = 1.0e-4
        self.acc_walk = 2.0e-4
        self.gyro_walk = 2.0e-5
        self.g = GRAVITY
        self.P = np.zeros((N_STATES, N_STATES))
        self.PT = self.P.T
        self._F = np.eye(N_STATES)
        self._FT = self._F.T
        self._T = np.zeros((N_STATES, N_STATES))
        self._A = np.zeros((N_STATES, N_STATES))
        self._AT = self._A.T
        self._I = np.eye(N_STATES)
        self._Q = np.zeros((N_STATES, N_STATES))            # the process noise of one step (diagonal)
        self._half = np.full((N_STATES, N_STATES), 0.5)     # (a Python scalar operand is converted per call)
        self.dx = np.zeros(N_STATES)
        self._w = {1: _Work(1), 2: _Work(2), 3: _Work(3)}
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, px=0.0, py=0.0, pz=0.0, vx=0.0, vy=0.0, vz=0.0, roll=0.0, pitch=0.0, yaw=0.0,
              sigmas=(1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 0.02, 0.02, 0.05, 1e-3, 1e-3, 1e-3, 0.05, 0.05, 0.05)) -> None:
        """Nominal state from position, NED velocity and zyx Euler angles; P = diag(sigmas^2)."""
        self.px, self.py, self.pz = float(px), float(py), float(pz)
        self.vx, self.vy, self.vz = float(vx), float(vy), float(vz)
        cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
        cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
        cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
        self.qw = cr * cp * cy + sr * sp * sy
        self.qx = sr * cp * cy - cr * sp * sy
        self.qy = cr * sp * cy + sr * cp * sy
        self.qz = cr * cp * sy - sr * sp * cy
        self.bgx = self.bgy = self.bgz = 0.0
        self.bax = self.bay = self.baz = 0.0
        self.P.fill(0.0)
        for i, s in enumerate(sigmas):
            self.P[i, i] = float(s) * float(s)
        self._rot()
        self.wx = self.wy = self.wz = 0.0        # the last bias-corrected body rate, rad/s

    def _rot(self) -> None:
        """R(q), body -> NED, into plain attributes r00..r22."""
        w = self.qw
        x, y, z = self.qx, self.qy, self.qz
        self.r00 = 1.0 - 2.0 * (y * y + z * z)
        self.r01 = 2.0 * (x * y - w * z)
        self.r02 = 2.0 * (x * z + w * y)
        self.r10 = 2.0 * (x * y + w * z)
        self.r11 = 1.0 - 2.0 * (x * x + z * z)
        self.r12 = 2.0 * (y * z - w * x)
        self.r20 = 2.0 * (x * z - w * y)
        self.r21 = 2.0 * (y * z + w * x)
        self.r22 = 1.0 - 2.0 * (x * x + y * y)

    def euler(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw), rad, zyx."""
        s = -self.r20
        pitch = math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)
        return math.atan2(self.r21, self.r22), pitch, math.atan2(self.r10, self.r00)

    def velocity_body(self) -> tuple[float, float, float]:
        """R^T v: (u, v, w), m/s."""
        vx, vy, vz = self.vx, self.vy, self.vz
        return (self.r00 * vx + self.r10 * vy + self.r20 * vz,
                self.r01 * vx + self.r11 * vy + self.r21 * vz,
                self.r02 * vx + self.r12 * vy + self.r22 * vz)

    # ------------------------------------------------------------------ prediction
    def predict(self, ax: float, ay: float, az: float, gx: float, gy: float, gz: float, dt: float) -> None:
        """One IMU sample over ``dt`` s: nominal kinematics (Sola eq. 260) and P <- F P F^T + Q (eqs. 269, 270)."""
        ax -= self.bax
        ay -= self.bay
        az -= self.baz
        wx = gx - self.bgx
        wy = gy - self.bgy
        wz = gz - self.bgz
        self.wx, self.wy, self.wz = wx, wy, wz
        r00, r01, r02 = self.r00, self.r01, self.r02
        r10, r11, r12 = self.r10, self.r11, self.r12
        r20, r21, r22 = self.r20, self.r21, self.r22
        # a_n = R (a_m - b_a) + g
        anx = r00 * ax + r01 * ay + r02 * az
        any_ = r10 * ax + r11 * ay + r12 * az
        anz = r20 * ax + r21 * ay + r22 * az + self.g
        h = 0.5 * dt * dt
        self.px += self.vx * dt + anx * h
        self.py += self.vy * dt + any_ * h
        self.pz += self.vz * dt + anz * h
        self.vx += anx * dt
        self.vy += any_ * dt
        self.vz += anz * dt
        # q <- q (x) q{(w_m - b_g) dt}, the exact exponential of the rotation vector
        tx, ty, tz = wx * dt, wy * dt, wz * dt
        ang = math.sqrt(tx * tx + ty * ty + tz * tz)
        if ang > 1e-12:
            s = math.sin(0.5 * ang) / ang
            dw = math.cos(0.5 * ang)
            dx, dy, dz = tx * s, ty * s, tz * s
        else:
            dw = 1.0
            dx, dy, dz = 0.5 * tx, 0.5 * ty, 0.5 * tz
        w = self.qw
        x, y, z = self.qx, self.qy, self.qz
        nw = w * dw - x * dx - y * dy - z * dz
        nx = w * dx + x * dw + y * dz - z * dy
        ny = w * dy - x * dz + y * dw + z * dx
        nz = w * dz + x * dy - y * dx + z * dw
        inv = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        self.qw = nw * inv                         # one by one: a 4-target assignment builds a tuple
        self.qx = nx * inv
        self.qy = ny * inv
        self.qz = nz * inv
        # F (eq. 269), with the rotation of the step before
        F = self._F
        F[0, 3] = F[1, 4] = F[2, 5] = dt
        # dv' = dv - R [a]x dtheta dt - R db_a dt ;  -R [a]x = [[.]] computed column by column
        F[3, 6] = (r01 * az - r02 * ay) * -dt
        F[3, 7] = (r02 * ax - r00 * az) * -dt
        F[3, 8] = (r00 * ay - r01 * ax) * -dt
        F[4, 6] = (r11 * az - r12 * ay) * -dt
        F[4, 7] = (r12 * ax - r10 * az) * -dt
        F[4, 8] = (r10 * ay - r11 * ax) * -dt
        F[5, 6] = (r21 * az - r22 * ay) * -dt
        F[5, 7] = (r22 * ax - r20 * az) * -dt
        F[5, 8] = (r20 * ay - r21 * ax) * -dt
        F[3, 12] = -r00 * dt
        F[3, 13] = -r01 * dt
        F[3, 14] = -r02 * dt
        F[4, 12] = -r10 * dt
        F[4, 13] = -r11 * dt
        F[4, 14] = -r12 * dt
        F[5, 12] = -r20 * dt
        F[5, 13] = -r21 * dt
        F[5, 14] = -r22 * dt
        # dtheta' = R{w dt}^T dtheta - db_g dt, R{w dt}^T ~ I - [w dt]x
        F[6, 7] = tz
        F[6, 8] = -ty
        F[7, 6] = -tz
        F[7, 8] = tx
        F[8, 6] = ty
        F[8, 7] = -tx
        F[6, 9] = F[7, 10] = F[8, 11] = -dt
        T = self._T
        P = self.P
        _dot(F, P, out=T)
        _dot(T, self._FT, out=P)
        Q = self._Q
        qa = self.acc_noise * self.acc_noise * dt
        qg = self.gyro_noise * self.gyro_noise * dt
        qaw = self.acc_walk * self.acc_walk * dt
        qgw = self.gyro_walk * self.gyro_walk * dt
        Q[3, 3] = Q[4, 4] = Q[5, 5] = qa
        Q[6, 6] = Q[7, 7] = Q[8, 8] = qg
        Q[9, 9] = Q[10, 10] = Q[11, 11] = qgw
        Q[12, 12] = Q[13, 13] = Q[14, 14] = qaw
        np.add(P, Q, out=P)
        self._rot()

    # ------------------------------------------------------------------ updates
    def update_depth(self, z: float, var: float, gate: float) -> float:
        """Depth z (m, positive down) from the pressure sensor."""
        wk = self._w[1]
        H = wk.H
        H.fill(0.0)
        H[0, 2] = 1.0
        wk.y[0] = z - self.pz
        wk.R[0, 0] = var
        return self._update(wk, gate)

    def update_gravity(self, fx: float, fy: float, fz: float, var: float, gate: float) -> float:
        """The mean specific force (m/s^2, body) as the gravity seen by a vehicle that is not accelerating:
        h = -R^T g + b_a. With R_true = R (I + [dtheta]x), R_true^T g = R^T g - [dtheta]x R^T g, so
        H_theta = -[R^T g]x and H_ba = I: roll and pitch (with the horizontal accelerometer bias, which the
        levelling cannot tell from them). ``var`` covers the vehicle's own accelerations over the mean."""
        wk = self._w[3]
        H = wk.H
        H.fill(0.0)
        g = self.g
        gx, gy, gz = g * self.r20, g * self.r21, g * self.r22      # R^T g (R's third row)
        H[0, 7], H[0, 8] = gz, -gy                # -[gb]x = [[0, gz, -gy], [-gz, 0, gx], [gy, -gx, 0]]
        H[1, 6], H[1, 8] = -gz, gx
        H[2, 6], H[2, 7] = gy, -gx
        H[0, 12] = H[1, 13] = H[2, 14] = 1.0
        y = wk.y
        y[0] = fx - (self.bax - gx)
        y[1] = fy - (self.bay - gy)
        y[2] = fz - (self.baz - gz)
        R = wk.R
        R[0, 0] = R[1, 1] = R[2, 2] = var
        return self._update(wk, gate)

    def reset_depth(self, z: float, var: float) -> None:
        """Put the depth at a pressure depth (the filter refused it too long): p_z set, the vertical velocity
        zeroed, their rows and columns of P cleared, the depth's variance ``var`` (slow path)."""
        self.pz = float(z)
        self.vz = 0.0
        P = self.P
        P[2, :] = 0.0
        P[:, 2] = 0.0
        P[5, :] = 0.0
        P[:, 5] = 0.0
        P[2, 2] = var
        P[5, 5] = 0.04                            # (0.2 m/s)^2: what a vehicle rises or sinks at, at most

    def reset_tilt(self, fx: float, fy: float, fz: float, tilt_var: float, bias_var: float) -> None:
        """Level again from a mean specific force (gravity refused too long): roll and pitch as at alignment,
        the heading kept, the horizontal accelerometer bias zeroed; the rows and columns of P of roll, pitch and
        that bias cleared, their variances ``tilt_var`` and ``bias_var``, correlated as at alignment (slow path)."""
        roll = math.atan2(-fy, -fz)
        pitch = math.atan2(fx, math.sqrt(fy * fy + fz * fz))
        yaw = math.atan2(self.r10, self.r00)
        cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
        cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
        cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
        self.qw = cr * cp * cy + sr * sp * sy
        self.qx = sr * cp * cy - cr * sp * sy
        self.qy = cr * sp * cy + sr * cp * sy
        self.qz = cr * cp * sy - sr * sp * cy
        self.bax = self.bay = 0.0
        P = self.P
        for i in (6, 7, 12, 13):
            P[i, :] = 0.0
            P[:, i] = 0.0
        P[6, 6] = P[7, 7] = tilt_var
        P[12, 12] = P[13, 13] = bias_var
        c = bias_var / self.g
        P[6, 13] = P[13, 6] = c
        P[7, 12] = P[12, 7] = -c
        self._rot()

    def update_ne(self, north: float, east: float, var: float, gate: float) -> float:
        """Horizontal position (m about home) from GPS."""
        wk = self._w[2]
        H = wk.H
        H.fill(0.0)
        H[0, 0] = 1.0
        H[1, 1] = 1.0
        wk.y[0] = north - self.px
        wk.y[1] = east - self.py
        R = wk.R
        R[0, 0] = R[1, 1] = var
        return self._update(wk, gate)

    def reset_ne(self, north: float, east: float, var: float) -> None:
        """Put the horizontal position at a fix (the filter refused it too long): p_x, p_y set, their rows and
        columns of P cleared, their variances ``var`` (slow path: a few times a flight at most)."""
        self.px = float(north)
        self.py = float(east)
        P = self.P
        P[0:2, :] = 0.0
        P[:, 0:2] = 0.0
        P[0, 0] = P[1, 1] = var

    def reset_velocity_body(self, u: float, v: float, w: float, var: float) -> None:
        """Put the velocity at a body-frame measurement (the DVL refused too long): v = R (u, v, w), its rows and
        columns of P cleared, its variances ``var`` (slow path)."""
        self.vx = self.r00 * u + self.r01 * v + self.r02 * w
        self.vy = self.r10 * u + self.r11 * v + self.r12 * w
        self.vz = self.r20 * u + self.r21 * v + self.r22 * w
        P = self.P
        P[3:6, :] = 0.0
        P[:, 3:6] = 0.0
        P[3, 3] = P[4, 4] = P[5, 5] = var

    def update_velocity_body(self, u: float, v: float, w: float, var: float, gate: float) -> float:
        """Velocity over ground in body axes (DVL): h = R^T v, H_v = R^T, H_theta = [R^T v]x."""
        wk = self._w[3]
        H = wk.H
        H.fill(0.0)
        vx, vy, vz = self.vx, self.vy, self.vz     # R^T v inline (a returned tuple would be allocated)
        bu = self.r00 * vx + self.r10 * vy + self.r20 * vz
        bv = self.r01 * vx + self.r11 * vy + self.r21 * vz
        bw = self.r02 * vx + self.r12 * vy + self.r22 * vz
        H[0, 3], H[0, 4], H[0, 5] = self.r00, self.r10, self.r20
        H[1, 3], H[1, 4], H[1, 5] = self.r01, self.r11, self.r21
        H[2, 3], H[2, 4], H[2, 5] = self.r02, self.r12, self.r22
        H[0, 7], H[0, 8] = -bw, bv                # [b]x = [[0, -bw, bv], [bw, 0, -bu], [-bv, bu, 0]]
        H[1, 6], H[1, 8] = bw, -bu
        H[2, 6], H[2, 7] = -bv, bu
        y = wk.y
        y[0] = u - bu
        y[1] = v - bv
        y[2] = w - bw
        R = wk.R
        R[0, 0] = R[1, 1] = R[2, 2] = var
        return self._update(wk, gate)

    def update_heading(self, mx: float, my: float, mz: float, declination: float, var: float, gate: float) -> float:
        """Compass heading from the magnetometer (gauss, body), tilt-compensated with the filter's roll and pitch.

        psi_m = atan2(-m_ly, m_lx) + declination with m_l = Ry(theta) Rx(phi) m_b. Its dependence on the true
        attitude, the estimate held fixed (m_b = (I - [dtheta]x) m_b0, so dm_b = [m_b]x dtheta), gives
        H = (m_ly L_0 - m_lx L_1) [m_b]x / |m_l|^2: yaw and, through the vertical field, roll and pitch.
        """
        sth = -self.r20
        cth2 = 1.0 - sth * sth
        if cth2 < 1e-8:                            # pitch near +-90 deg: heading undefined
            return 0.0
        cth = math.sqrt(cth2)
        sph, cph = self.r21 / cth, self.r22 / cth
        # L = Ry(theta) Rx(phi): rows L0 = (cth, sth sph, sth cph), L1 = (0, cph, -sph)
        l00, l01, l02 = cth, sth * sph, sth * cph
        l11, l12 = cph, -sph
        mlx = l00 * mx + l01 * my + l02 * mz
        mly = l11 * my + l12 * mz
        n = mlx * mlx + mly * mly
        if n < 1e-12:
            return 0.0
        # c = (m_ly L0 - m_lx L1) / n ; H = c^T [m]x = (c x m)... row vector c [m]x
        cx = mly * l00 / n
        cy = (mly * l01 - mlx * l11) / n
        cz = (mly * l02 - mlx * l12) / n
        # [m]x = [[0, -mz, my], [mz, 0, -mx], [-my, mx, 0]]
        wk = self._w[1]
        H = wk.H
        H.fill(0.0)
        H[0, 6] = cy * mz - cz * my
        H[0, 7] = cz * mx - cx * mz
        H[0, 8] = cx * my - cy * mx
        e = math.atan2(-mly, mlx) + declination - math.atan2(self.r10, self.r00)
        wk.y[0] = math.atan2(math.sin(e), math.cos(e))
        wk.R[0, 0] = var
        return self._update(wk, gate)

    def _update(self, wk: _Work, gate: float) -> float:
        P = self.P
        _dot(P, wk.HT, out=wk.PHt)
        _dot(wk.H, wk.PHt, out=wk.S)
        S, Si, y = wk.S, wk.Si, wk.y
        m = wk.m
        R = wk.R                                   # diagonal: added by scalars (np.add on a 1 x 1 allocates)
        S[0, 0] = S.item(0, 0) + R.item(0, 0)
        if m > 1:
            S[1, 1] = S.item(1, 1) + R.item(1, 1)
            if m > 2:
                S[2, 2] = S.item(2, 2) + R.item(2, 2)
        if m == 1:
            s = S.item(0, 0)
            if not s > 0.0:
                return math.inf
            Si[0, 0] = 1.0 / s
            y0 = y.item(0)
            nis = y0 * y0 / s
        elif m == 2:
            a, b = S.item(0, 0), S.item(0, 1)
            c, d = S.item(1, 0), S.item(1, 1)
            det = a * d - b * c
            if not det > 0.0:
                return math.inf
            i = 1.0 / det
            Si[0, 0], Si[0, 1] = d * i, -b * i
            Si[1, 0], Si[1, 1] = -c * i, a * i
            y0, y1 = y.item(0), y.item(1)
            nis = (y0 * (d * y0 - b * y1) + y1 * (a * y1 - c * y0)) * i
        else:
            a, b, c = S.item(0, 0), S.item(0, 1), S.item(0, 2)
            d, e, f = S.item(1, 0), S.item(1, 1), S.item(1, 2)
            g, h, k = S.item(2, 0), S.item(2, 1), S.item(2, 2)
            A, B, C = e * k - f * h, -(d * k - f * g), d * h - e * g
            det = a * A + b * B + c * C
            if not det > 0.0:
                return math.inf
            i = 1.0 / det
            Si[0, 0], Si[1, 0], Si[2, 0] = A * i, B * i, C * i
            Si[0, 1], Si[1, 1], Si[2, 1] = -(b * k - c * h) * i, (a * k - c * g) * i, -(a * h - b * g) * i
            Si[0, 2], Si[1, 2], Si[2, 2] = (b * f - c * e) * i, -(a * f - c * d) * i, (a * e - b * d) * i
            y0, y1, y2 = y.item(0), y.item(1), y.item(2)
            nis = (y0 * (Si.item(0, 0) * y0 + Si.item(0, 1) * y1 + Si.item(0, 2) * y2)
                   + y1 * (Si.item(1, 0) * y0 + Si.item(1, 1) * y1 + Si.item(1, 2) * y2)
                   + y2 * (Si.item(2, 0) * y0 + Si.item(2, 1) * y1 + Si.item(2, 2) * y2))
        ratio = nis / gate
        if not ratio <= 1.0:
            return ratio
        K = wk.K
        _dot(wk.PHt, Si, out=K)
        dx = self.dx
        _dot(K, y, out=dx)
        # Joseph form: P = (I - K H) P (I - K H)^T + K R K^T
        A, T = self._A, self._T
        _dot(K, wk.H, out=A)
        np.subtract(self._I, A, out=A)
        _dot(A, P, out=T)
        _dot(T, self._AT, out=P)
        _dot(K, wk.R, out=wk.KR)
        _dot(wk.KR, wk.KT, out=T)
        np.add(P, T, out=P)
        _dot(self._I, self.PT, out=T)            # P^T made contiguous (a ufunc on the transposed view buffers)
        np.add(P, T, out=T)
        np.multiply(T, self._half, out=P)
        self._inject(dx)
        return ratio

    def _inject(self, dx: np.ndarray) -> None:
        """x <- x (+) dx (Sola eq. 282): additive for p, v, biases; q <- q (x) q{dtheta}."""
        self.px += dx.item(0)
        self.py += dx.item(1)
        self.pz += dx.item(2)
        self.vx += dx.item(3)
        self.vy += dx.item(4)
        self.vz += dx.item(5)
        tx, ty, tz = 0.5 * dx.item(6), 0.5 * dx.item(7), 0.5 * dx.item(8)
        w = self.qw
        x, y, z = self.qx, self.qy, self.qz
        nw = w - x * tx - y * ty - z * tz
        nx = x + w * tx + y * tz - z * ty
        ny = y + w * ty - x * tz + z * tx
        nz = z + w * tz + x * ty - y * tx
        inv = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        self.qw = nw * inv                         # one by one: a 4-target assignment builds a tuple
        self.qx = nx * inv
        self.qy = ny * inv
        self.qz = nz * inv
        self.bgx += dx.item(9)
        self.bgy += dx.item(10)
        self.bgz += dx.item(11)
        self.bax += dx.item(12)
        self.bay += dx.item(13)
        self.baz += dx.item(14)
        self._rot()

    # ------------------------------------------------------------------ health
    def pos_sigma_h(self) -> float:
        P = self.P
        return math.sqrt(P.item(0, 0) + P.item(1, 1))

    def pos_sigma_v(self) -> float:
        return math.sqrt(self.P.item(2, 2))
