"""The navigation source of the autopilot: the plant's truth (the paper's assumption) or the filter.

- ``NAV_PARAMS``: NAV_SOURCE (0 truth, 1 ekf), the filter's noise figures, gates, alignment and failsafe
- ``Navigator.on_imu / on_mag / on_pressure / on_dvl / on_gps``: the sensor drivers' entry points (the plant
  link's HIL_SENSOR, HIL_GPS, VISION_SPEED_ESTIMATE, and VISION_SPEED_ESTIMATE from the ground-station or
  companion link); a stamp not newer than the last of its kind is dropped (a lockstep retry repeats them)
- alignment: roll and pitch from the mean specific force over NAV_ALIGN_TIME s at rest, heading from the
  compass, depth from the pressure, horizontal position from a GPS fix (else home, with NAV_POS_INIT)
- ``write_state(st)``: the estimate into the core's ``VehicleState`` (valid once aligned)
- health: the last test ratio per aiding sensor, position uncertainty, time since the last accepted DVL and
  GPS; ``nav_lost``: the position uncertainty above NAV_FS_POS, or neither DVL nor GPS accepted for NAV_FS_DVL s

Everything on the sensor path is allocation-free (plain floats and the filter's preallocated arrays).
"""
from __future__ import annotations

import math

from auv_common.geo import ned_from_global
from firmware_py.nav.ekf import ErrorStateEkf, chi2_gate
from firmware_py.config.params import ParamDef, ParamTable
from firmware_py.flight.topics import VehicleState

__all__ = ["NAV_PARAMS", "declare_nav_params", "Navigator", "NAV_TRUTH", "NAV_EKF", "NAV_FS_CONTINUE",
           "NAV_FS_HOLD", "NAV_FS_SURFACE"]

NAV_TRUTH, NAV_EKF = 0, 1
NAV_FS_CONTINUE, NAV_FS_HOLD, NAV_FS_SURFACE = 0, 1, 2
_DEG = "deg"

NAV_PARAMS: tuple[ParamDef, ...] = (
    ParamDef("NAV_SOURCE", 0.0, "", 0.0, 1.0,
             "Navigation source: 0 truth (the plant's ODOMETRY, the paper's assumption), 1 ekf (the filter on the "
             "sensor messages)", True),
    ParamDef("NAV_ACC_NSE", 1.0e-3, "m/s^2/sqrt(Hz)", 1e-6, 1.0, "Filter: accelerometer noise density"),
    ParamDef("NAV_GYR_NSE", 1.0e-4, "rad/s/sqrt(Hz)", 1e-7, 0.1, "Filter: gyroscope noise density"),
    ParamDef("NAV_ACC_BWALK", 2.0e-4, "m/s^2/sqrt(s)", 0.0, 0.1, "Filter: accelerometer bias random walk"),
    ParamDef("NAV_GYR_BWALK", 2.0e-5, "rad/s/sqrt(s)", 0.0, 0.01, "Filter: gyroscope bias random walk"),
    ParamDef("NAV_ACC_BIAS0", 0.05, "m/s^2", 0.0, 5.0, "Filter: initial accelerometer bias uncertainty"),
    ParamDef("NAV_GYR_BIAS0", 2.0e-3, "rad/s", 0.0, 0.5, "Filter: initial gyroscope bias uncertainty"),
    ParamDef("NAV_DEPTH_NSE", 0.01, "m", 1e-4, 10.0, "Filter: depth measurement noise"),
    ParamDef("NAV_DVL_NSE", 0.01, "m/s", 1e-4, 1.0, "Filter: least DVL velocity noise (the message's figure of merit "
             "is used when larger)"),
    ParamDef("NAV_HDG_NSE", 1.0, _DEG, 0.01, 90.0, "Filter: compass heading noise"),
    ParamDef("NAV_GPS_NSE", 2.0, "m", 0.01, 100.0, "Filter: GPS horizontal position noise per axis"),
    ParamDef("NAV_GATE", 5.0, "sigma", 1.0, 100.0,
             "Innovation gate: a measurement whose NIS exceeds the chi-square quantile of this many sigma is rejected"),
    ParamDef("NAV_GPS_GATE", 10.0, "sigma", 1.0, 1000.0, "Innovation gate of the GPS (a wider one: drift after a dive)"),
    ParamDef("NAV_GPS_RESET", 5.0, "s", 0.5, 600.0,
             "GPS fixes refused by the gate for this long: the horizontal position is reset to the fix"),
    ParamDef("NAV_DVL_RESET", 2.0, "s", 0.2, 600.0,
             "DVL velocities refused by the gate for this long: the velocity is reset to the DVL's"),
    ParamDef("NAV_DEPTH_RESET", 2.0, "s", 0.2, 600.0,
             "Pressure depths refused by the gate for this long: the depth is reset to the pressure's"),
    ParamDef("NAV_GRAV_NSE", 0.05, "m/s^2", 0.0, 10.0,
             "Without the DVL: noise of the 1 s mean specific force fused as gravity (levels roll and pitch while no "
             "DVL velocity is accepted); 0 disables it"),
    ParamDef("NAV_GRAV_AFTER", 2.0, "s", 0.0, 600.0,
             "Without the DVL: no DVL velocity accepted for this long before gravity is fused"),
    ParamDef("NAV_GRAV_RESET", 5.0, "s", 0.5, 600.0,
             "Without the DVL: gravity refused by the gate for this long: roll and pitch are levelled again from it"),
    ParamDef("NAV_ALIGN_TIME", 1.0, "s", 0.05, 60.0, "Alignment: IMU averaging time at rest"),
    ParamDef("NAV_POS_INIT", 2.0, "m", 0.01, 1000.0, "Alignment without a GPS fix: home, with this uncertainty"),
    ParamDef("NAV_RHO", 1025.0, "kg/m^3", 900.0, 1100.0, "Water density for depth from pressure"),
    ParamDef("NAV_P_SURF", 1013.25, "hPa", 800.0, 1200.0, "Air pressure at the surface"),
    ParamDef("NAV_MAG_DEC", -1.5, _DEG, -180.0, 180.0, "Magnetic declination at home (WMM2025 off Cascais: -1.5)"),
    ParamDef("NAV_FS_ACTION", 2.0, "", 0.0, 2.0,
             "Navigation-loss failsafe while armed on the filter: 0 continue, 1 hold (POSHOLD), 2 surface (SURFACE)",
             True),
    ParamDef("NAV_FS_POS", 10.0, "m", 0.1, 10000.0, "Navigation loss: horizontal position uncertainty above this"),
    ParamDef("NAV_FS_DVL", 20.0, "s", 0.5, 3600.0, "Navigation loss: neither a DVL velocity nor a GPS fix accepted "
             "for this long"),
)


def declare_nav_params(params: ParamTable) -> None:
    missing = [d for d in NAV_PARAMS if d.name not in params]
    if missing:
        params.declare(missing)


class Navigator:
    """The filter with its alignment, sensor entry points, health and the navigation-loss decision.

    Parameters
    ----------
    params : ParamTable with NAV_PARAMS declared (``declare_nav_params``)
    home_lat_deg, home_lon_deg : home, the origin of local NED (GPS -> north/east)
    """

    def __init__(self, params: ParamTable, home_lat_deg: float, home_lon_deg: float) -> None:
        self.params = params
        self.home = (float(home_lat_deg), float(home_lon_deg))
        self.ekf = ErrorStateEkf()
        self.truth = VehicleState()          # the plant's ODOMETRY while NAV_SOURCE = ekf (scoring, SIM_STATE)
        self.source = NAV_TRUTH
        self.aligned = False
        self.align_reason = "no IMU data"
        # the latest raw measurements (telemetry: SCALED_IMU, SCALED_PRESSURE, GPS_RAW_INT)
        self.imu_us = -1
        self.ax = self.ay = self.az = 0.0
        self.gx = self.gy = self.gz = 0.0
        self.mx = self.my = self.mz = 0.0
        self.press_hpa = 0.0
        self.mag_us = -1
        self.press_us = -1
        self.dvl_us = -1
        self.gps_us = -1
        self.gps_fix = 0
        self.gps_lat_e7 = self.gps_lon_e7 = self.gps_alt_mm = 0
        self.gps_eph = 65535
        self.gps_vel_cm = 0
        self.gps_cog_cdeg = 65535
        # health
        self.ratio_vel = self.ratio_pos_h = self.ratio_pos_v = self.ratio_mag = 0.0
        self.last_dvl_ok_us = -1
        self.last_gps_ok_us = -1
        self.rejected = {"dvl": 0, "gps": 0, "depth": 0, "heading": 0, "gravity": 0}
        self.accepted = {"dvl": 0, "gps": 0, "depth": 0, "heading": 0, "gravity": 0}
        self.nav_lost = False
        self.lost_reason = ""
        self.imu_count = 0
        self.gps_resets = 0
        self._gps_refused_since = -1
        self.dvl_resets = 0
        self._dvl_refused_since = -1
        self.depth_resets = 0
        self._depth_refused_since = -1
        self.ratio_grav = 0.0
        self.tilt_resets = 0
        self._grav_refused_since = -1
        # the unaided gravity reference: specific-force sums over the current 1 s window
        self._gfx = self._gfy = self._gfz = 0.0
        self._gn = 0
        self._g_t0 = -1
        # alignment accumulators
        self._sax = self._say = self._saz = 0.0
        self._n_align = 0
        self._t_align0 = -1
        self._configure()
        params.on_change(self._on_param)

    # ------------------------------------------------------------------ slow path
    def _on_param(self, name: str, value: float) -> None:
        if name.startswith("NAV_"):
            self._configure()

    def _configure(self) -> None:
        p = self.params.get
        self.source = int(p("NAV_SOURCE"))
        e = self.ekf
        e.acc_noise = p("NAV_ACC_NSE")
        e.gyro_noise = p("NAV_GYR_NSE")
        e.acc_walk = p("NAV_ACC_BWALK")
        e.gyro_walk = p("NAV_GYR_BWALK")
        self.var_depth = p("NAV_DEPTH_NSE") ** 2
        self.var_dvl_min = p("NAV_DVL_NSE") ** 2
        self.var_hdg = math.radians(p("NAV_HDG_NSE")) ** 2
        self.var_gps = p("NAV_GPS_NSE") ** 2
        gate = p("NAV_GATE")
        self.gate1 = chi2_gate(gate, 1)
        self.gate3 = chi2_gate(gate, 3)
        self.gate_gps = chi2_gate(p("NAV_GPS_GATE"), 2)
        self.align_us = round(p("NAV_ALIGN_TIME") * 1e6)
        self.m_per_hpa = 100.0 / (p("NAV_RHO") * e.g)
        self.p_surf = p("NAV_P_SURF")
        self.declination = math.radians(p("NAV_MAG_DEC"))
        self.fs_action = int(p("NAV_FS_ACTION"))
        self.fs_pos = p("NAV_FS_POS")
        self.fs_dvl_us = round(p("NAV_FS_DVL") * 1e6)
        self.gps_reset_us = round(p("NAV_GPS_RESET") * 1e6)
        self.dvl_reset_us = round(p("NAV_DVL_RESET") * 1e6)
        self.depth_reset_us = round(p("NAV_DEPTH_RESET") * 1e6)
        self.var_grav = p("NAV_GRAV_NSE") ** 2
        self.grav_after_us = round(p("NAV_GRAV_AFTER") * 1e6)
        self.grav_reset_us = round(p("NAV_GRAV_RESET") * 1e6)

    def reset(self) -> None:
        """Start the alignment again (the plant restarted)."""
        self.aligned = False
        self.align_reason = "aligning"
        self._n_align = 0
        self._sax = self._say = self._saz = 0.0
        self._t_align0 = -1
        self.imu_us = self.mag_us = self.press_us = self.dvl_us = self.gps_us = -1
        self.last_dvl_ok_us = self.last_gps_ok_us = -1
        self.nav_lost = False
        self._gps_refused_since = -1
        self._dvl_refused_since = -1
        self._depth_refused_since = -1
        self._grav_refused_since = -1
        self._g_t0 = -1

    # ------------------------------------------------------------------ sensor entry points
    def on_imu(self, t_us: int, ax: float, ay: float, az: float, gx: float, gy: float, gz: float) -> bool:
        """One IMU sample (specific force m/s^2, rates rad/s, body FRD); False if its stamp is not new."""
        last = self.imu_us
        if t_us <= last:
            return False
        self.imu_us = t_us
        self.ax, self.ay, self.az = ax, ay, az       # threes: a longer target list builds a tuple
        self.gx, self.gy, self.gz = gx, gy, gz
        self.imu_count += 1
        if self.aligned:
            dt = (t_us - last) * 1e-6
            if dt > 0.1:                      # a gap: do not integrate across it blindly
                dt = 0.1
            self.ekf.predict(ax, ay, az, gx, gy, gz, dt)
            self._check_lost(t_us)
            if self.var_grav > 0.0:
                self._gravity(t_us, ax, ay, az)
        else:
            if self._t_align0 < 0:
                self._t_align0 = t_us
            self._sax += ax
            self._say += ay
            self._saz += az
            self._n_align += 1
            self._try_align(t_us)
        return True

    def _gravity(self, t_us: int, ax: float, ay: float, az: float) -> None:
        """Without the DVL (none accepted for NAV_GRAV_AFTER s): once a second, the mean specific force as gravity,
        so that roll and pitch stay observed (a tilt error would otherwise turn gravity into a horizontal
        acceleration and run the dead reckoning away). Skipped while the mean is off g by more than 0.5 m/s^2."""
        if self._g_t0 < 0:
            self._g_t0 = t_us
        self._gfx += ax
        self._gfy += ay
        self._gfz += az
        self._gn += 1
        if t_us - self._g_t0 < 1_000_000:
            return
        n = self._gn
        fx, fy, fz = self._gfx / n, self._gfy / n, self._gfz / n
        self._gfx = self._gfy = self._gfz = 0.0
        self._gn = 0
        self._g_t0 = t_us
        if t_us - self.last_dvl_ok_us <= self.grav_after_us:
            self._grav_refused_since = -1
            return                            # the DVL observes roll and pitch (a GPS fix does not: it still runs)
        e = self.ekf
        if abs(math.sqrt(fx * fx + fy * fy + fz * fz) - e.g) > 0.5:
            return
        r = e.update_gravity(fx, fy, fz, self.var_grav, self.gate3)
        self.ratio_grav = r
        if self._count("gravity", r):
            self._grav_refused_since = -1
        elif self._grav_refused_since < 0:
            self._grav_refused_since = t_us
        elif t_us - self._grav_refused_since > self.grav_reset_us:
            sa = self.params.get("NAV_ACC_BIAS0")     # the attitude ran away from gravity: level again
            tilt = math.atan2(sa, e.g) + 1e-3
            e.reset_tilt(fx, fy, fz, tilt * tilt, sa * sa)
            self.tilt_resets += 1
            self._grav_refused_since = -1

    def on_mag(self, t_us: int, mx: float, my: float, mz: float) -> None:
        if t_us <= self.mag_us:
            return
        self.mag_us = t_us
        self.mx, self.my, self.mz = mx, my, mz
        if self.aligned:
            r = self.ekf.update_heading(mx, my, mz, self.declination, self.var_hdg, self.gate1)
            self.ratio_mag = r
            self._count("heading", r)

    def on_pressure(self, t_us: int, hpa: float) -> None:
        if t_us <= self.press_us:
            return
        self.press_us = t_us
        self.press_hpa = hpa
        if self.aligned:
            z = self.depth_from(hpa)
            r = self.ekf.update_depth(z, self.var_depth, self.gate1)
            self.ratio_pos_v = r
            if self._count("depth", r):
                self._depth_refused_since = -1
            elif self._depth_refused_since < 0:
                self._depth_refused_since = t_us
            elif t_us - self._depth_refused_since > self.depth_reset_us:
                self.ekf.reset_depth(z, self.var_depth)     # the pressure agrees with itself, not with us
                self.depth_resets += 1
                self._depth_refused_since = -1

    def on_dvl(self, t_us: int, u: float, v: float, w: float, var: float) -> None:
        """Body-frame velocity over ground (m/s) with its variance (NaN or <= 0: NAV_DVL_NSE)."""
        if t_us <= self.dvl_us:
            return
        self.dvl_us = t_us
        if not self.aligned:
            return
        if not var >= self.var_dvl_min:       # NaN fails too
            var = self.var_dvl_min
        r = self.ekf.update_velocity_body(u, v, w, var, self.gate3)
        self.ratio_vel = r
        if self._count("dvl", r):
            self.last_dvl_ok_us = t_us
            self._dvl_refused_since = -1
        elif self._dvl_refused_since < 0:
            self._dvl_refused_since = t_us
        elif t_us - self._dvl_refused_since > self.dvl_reset_us:
            self.ekf.reset_velocity_body(u, v, w, var)    # bottom lock back after a drift: take its velocity
            self.dvl_resets += 1
            self._dvl_refused_since = -1
            self.last_dvl_ok_us = t_us

    def on_gps(self, t_us: int, fix_type: int, lat_e7: int, lon_e7: int, alt_mm: int, eph: int, vel_cm: int,
               cog_cdeg: int) -> None:
        if t_us <= self.gps_us:
            return
        self.gps_us = t_us
        self.gps_fix = fix_type
        self.gps_lat_e7, self.gps_lon_e7, self.gps_alt_mm = lat_e7, lon_e7, alt_mm
        self.gps_eph, self.gps_vel_cm, self.gps_cog_cdeg = eph, vel_cm, cog_cdeg
        if fix_type < 3 or not self.aligned:
            return
        n, e = ned_from_global(lat_e7 * 1e-7, lon_e7 * 1e-7, self.home[0], self.home[1])
        r = self.ekf.update_ne(n, e, self.var_gps, self.gate_gps)
        self.ratio_pos_h = r
        if self._count("gps", r):
            self.last_gps_ok_us = t_us
            self._gps_refused_since = -1
        elif self._gps_refused_since < 0:
            self._gps_refused_since = t_us
        elif t_us - self._gps_refused_since > self.gps_reset_us:
            self.ekf.reset_ne(n, e, self.var_gps)        # the fixes agree with each other, not with us: take them
            self.gps_resets += 1
            self._gps_refused_since = -1
            self.last_gps_ok_us = t_us

    def _count(self, kind: str, ratio: float) -> bool:
        if ratio <= 1.0:
            self.accepted[kind] += 1
            return True
        self.rejected[kind] += 1
        return False

    # ------------------------------------------------------------------ derived measurements
    def depth_from(self, hpa: float) -> float:
        return (hpa - self.p_surf) * self.m_per_hpa

    def _mag_heading(self, mx: float, my: float, mz: float) -> float:
        """Tilt-compensated compass heading (rad from true north) with the filter's roll and pitch."""
        e = self.ekf
        # level the field: m_l = Ry(theta) Rx(phi) m_b, from R's third row (r20 = -sin th, r21, r22)
        sth = -e.r20
        cth = math.sqrt(max(0.0, 1.0 - sth * sth))
        if cth < 1e-6:
            return 0.0
        sph, cph = e.r21 / cth, e.r22 / cth
        mlx = cth * mx + sth * sph * my + sth * cph * mz
        mly = cph * my - sph * mz
        return math.atan2(-mly, mlx) + self.declination

    def _try_align(self, t_us: int) -> None:
        if t_us - self._t_align0 < self.align_us:
            self.align_reason = "aligning: averaging the IMU"
            return
        if self.mag_us < 0:
            self.align_reason = "aligning: no compass"
            return
        if self.press_us < 0:
            self.align_reason = "aligning: no pressure"
            return
        n = self._n_align
        ax, ay, az = self._sax / n, self._say / n, self._saz / n
        roll = math.atan2(-ay, -az)                         # f = R^T (0, 0, -g) at rest
        pitch = math.atan2(ax, math.sqrt(ay * ay + az * az))
        e = self.ekf
        e.reset(roll=roll, pitch=pitch)                     # heading from the compass at this attitude
        yaw = self._mag_heading(self.mx, self.my, self.mz)
        px = py = 0.0
        sp = self.params.get("NAV_POS_INIT")
        if self.gps_fix >= 3:
            px, py = ned_from_global(self.gps_lat_e7 * 1e-7, self.gps_lon_e7 * 1e-7, self.home[0], self.home[1])
            sp = self.params.get("NAV_GPS_NSE")
        sd = math.sqrt(self.var_depth)
        sh = math.sqrt(self.var_hdg)
        sa = self.params.get("NAV_ACC_BIAS0")
        sg = self.params.get("NAV_GYR_BIAS0")
        tilt = math.atan2(sa, e.g) + 1e-3                   # accelerometer bias limits the levelling
        e.reset(px, py, self.depth_from(self.press_hpa), 0.0, 0.0, 0.0, roll, pitch, yaw,
                (sp, sp, sd, 0.05, 0.05, 0.05, tilt, tilt, sh, sg, sg, sg, sa, sa, sa))
        # the levelling error is the accelerometer bias seen as gravity: roll error = b_ay / g, pitch error =
        # -b_ax / g (near level), so the two start fully correlated
        c = sa * sa / e.g
        P = e.P
        P[6, 13] = P[13, 6] = c
        P[7, 12] = P[12, 7] = -c
        self.aligned = True
        self.align_reason = ""
        self.last_dvl_ok_us = self.last_gps_ok_us = t_us

    def _check_lost(self, t_us: int) -> None:
        sigma = self.ekf.pos_sigma_h()
        last = self.last_dvl_ok_us if self.last_dvl_ok_us > self.last_gps_ok_us else self.last_gps_ok_us
        if sigma > self.fs_pos:
            if not self.nav_lost:
                self.lost_reason = f"position uncertainty {sigma:.1f} m > NAV_FS_POS"
            self.nav_lost = True
        elif t_us - last > self.fs_dvl_us:
            if not self.nav_lost:
                self.lost_reason = f"no DVL or GPS for {(t_us - last) * 1e-6:.0f} s"
            self.nav_lost = True
        else:
            self.nav_lost = False

    # ------------------------------------------------------------------ outputs
    def write_state(self, st: VehicleState, time_us: int) -> None:
        """The estimate into ``st`` (valid only once aligned); rates are the bias-corrected gyro."""
        e = self.ekf
        st.time_us = time_us
        if not self.aligned:
            st.valid = False
            return
        st.x, st.y, st.z = e.px, e.py, e.pz
        r00, r10, r20 = e.r00, e.r10, e.r20
        r21, r22 = e.r21, e.r22
        s = -r20
        st.phi = math.atan2(r21, r22)
        st.theta = math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)
        st.psi = math.atan2(r10, r00)
        vx, vy, vz = e.vx, e.vy, e.vz
        st.u = r00 * vx + r10 * vy + r20 * vz
        st.v = e.r01 * vx + e.r11 * vy + r21 * vz
        st.w = e.r02 * vx + e.r12 * vy + r22 * vz
        st.p, st.q, st.r = e.wx, e.wy, e.wz
        st.valid = True

    def since_us(self, last_us: int, now_us: int) -> int:
        return now_us - last_us if last_us >= 0 else -1

    def arming_check(self) -> str:
        """'' when arming on the filter may go ahead, else the reason (a pre-arm check)."""
        if self.source != NAV_EKF:
            return ""
        if not self.aligned:
            return f"EKF not aligned ({self.align_reason})" if self.align_reason else "EKF not aligned"
        if self.nav_lost:
            return f"navigation lost ({self.lost_reason})"
        return ""
