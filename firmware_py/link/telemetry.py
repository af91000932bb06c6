"""Telemetry to the ground station, paced in vehicle time.

- the stream table: one row per periodic message (MAVLink id, default interval), each interval changeable by
  MAV_CMD_SET_MESSAGE_INTERVAL and read by MAV_CMD_GET_MESSAGE_INTERVAL
- pacing in VEHICLE time (the ``vehicle_time_us`` the process passes in: simulation time in lockstep), so a log
  recorded at 50x speed-up has the same density per simulated second as one recorded in real time;
  ``time_boot_ms``/``time_usec`` fields carry vehicle time
- HEARTBEAT, SYS_STATUS and the perf NAMED_VALUE_FLOATs also go out at least once per WALL second, so a ground
  station sees the vehicle (and its failsafe state) while the vehicle clock stands still (plant silent in lockstep)
- a late stream resyncs (next = now + interval) instead of bursting; a backwards vehicle clock (plant restarted)
  restarts every stream
- builders for every message the link sends from the vehicle state (``build_*``: also used by REQUEST_MESSAGE)

Default intervals (vehicle time): position and attitude 10 Hz, thrusts 10 Hz, VFR_HUD and NAV_CONTROLLER_OUTPUT
5 Hz, HEARTBEAT, SYS_STATUS, SYSTEM_TIME, MISSION_CURRENT and the perf values 1 Hz, HOME_POSITION 0.2 Hz.
"""
from __future__ import annotations

import functools
import math
import time
from typing import TYPE_CHECKING, Callable

from pymavlink.dialects.v20 import common as mavlink

from auv_common import geo
from firmware_py.link import fastpack as fp

if TYPE_CHECKING:   # pragma: no cover
    from firmware_py.link.context import LinkContext

__all__ = ["CAPABILITIES", "SWVER", "Stream", "Telemetry", "DEFAULT_INTERVALS_US", "ned_velocity", "PERF_NAMES", "pwm_from_command"]

CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED     # GUIDED targets (link/guided.py)
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)
SWVER = (0 << 24) | (1 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_DEV   # 0.1.0-dev

# MAVLink message id -> default interval in vehicle microseconds
DEFAULT_INTERVALS_US: dict[int, int] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1_000_000,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1_000_000,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1_000_000,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 100_000,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 100_000,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 100_000,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 200_000,
    mavlink.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 200_000,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1_000_000,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 100_000,
    mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 100_000,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 5_000_000,
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 1_000_000,
    # navigation (docs/navigation.md): sent only while the plant sends sensors (auv-sitl --sensors)
    mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 200_000,
    mavlink.MAVLINK_MSG_ID_SIM_STATE: 100_000,
    mavlink.MAVLINK_MSG_ID_SCALED_IMU: 100_000,
    mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE: 200_000,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 200_000,
}
# streams that also go out once per wall second while the vehicle clock is slower than the wall clock
_WALL_FLOOR_IDS = frozenset((mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_SYS_STATUS,
                             mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT))
_WALL_FLOOR_S = 1.0
MIN_INTERVAL_US = 1_000          # SET_MESSAGE_INTERVAL is clamped to 1 kHz (the link runs at the loop rate at most)

# NAMED_VALUE_FLOAT names (<= 10 characters) and the Perf attributes they carry
PERF_NAMES: tuple[tuple[str, str], ...] = (
    ("LOOP_HZ", "loop_hz"),          # control ticks per wall second, last 1 s window
    ("LOAD", "load"),                # busy fraction of the loop, 0..1
    ("WAKE_P50", "wake_p50_us"),     # wake-up lateness percentiles, us, last window
    ("WAKE_P99", "wake_p99_us"),
    ("WAKE_MAX", "wake_max_us"),
    ("OVERRUNS", "overruns"),        # task runs over budget since start
    ("SLIPS", "slips"),              # late-by-a-period ticks since start (schedule resynced)
    ("GC_COUNT", "gc_count"),        # garbage collections since start
    ("SPIN_LEAD", "spin_lead_us"),   # the wall-clock loop's spin lead (clock.SpinLead), us; 0 in lockstep
)

# NAMED_VALUE_FLOAT names of the signing rejection counters (since start, per reason), sent while signing is on
# once the reason has happened
SIGNING_NAMES: tuple[tuple[str, str], ...] = (
    ("SIG_BADSIG", "bad_signature"), ("SIG_REPLAY", "replay"), ("SIG_OLD", "old_stream"),
    ("SIG_UNSIGN", "unsigned"), ("SIG_MAV1", "mavlink1"),
)

_SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | mavlink.MAV_SYS_STATUS_AHRS)
_CONTROL = (mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL)
_MOTORS = mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
_PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK      # healthy = arming would be accepted without forcing
_PRESENT = _SENSORS | _CONTROL | _MOTORS | _PREARM
# SYS_STATUS health is set for every subsystem that is not failing, present or not (ArduPilot's convention: its
# GCS_MAVLINK sets e.g. the GEOFENCE and LOGGING health bits unless the fence is breached or logging failed).
# Ground stations read a missing health bit as a failure even when the present bit is clear: MAVProxy says "fence
# breach" without GEOFENCE health, and its warning module flags AS, MAG, INS, AHRS, TERR, LOG and FEN. So: every
# defined bit (bit 31, MAV_SYS_STATUS_EXTENSION_USED, is no subsystem) minus the present ones that are failing.
_HEALTH_ALL = 0x7FFFFFFF
_U32 = 0xFFFFFFFF
_ZERO12 = (0,) * 12      # SERVO_OUTPUT_RAW servo5..16: unused outputs
_ZERO28 = [0.0] * 28     # ACTUATOR_OUTPUT_STATUS actuator[4..31]


def ned_velocity(phi: float, theta: float, psi: float, u: float, v: float, w: float) -> tuple[float, float, float]:
    """Body FRD velocity (u, v, w) rotated to NED by the zyx Euler angles: v_ned = R(phi, theta, psi) v_body."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    vn = ct * cp * u + (sf * st * cp - cf * sp) * v + (cf * st * cp + sf * sp) * w
    ve = ct * sp * u + (sf * st * sp + cf * cp) * v + (cf * st * sp - sf * cp) * w
    vd = -st * u + sf * ct * v + cf * ct * w
    return vn, ve, vd


def pwm_from_command(c: float) -> int:
    """Normalized thruster command [-1, 1] -> PWM us: 1500 neutral, 1900 full forward, 1100 full reverse."""
    if c != c:
        return 1500
    c = 1.0 if c > 1.0 else -1.0 if c < -1.0 else c
    return int(round(1500.0 + 400.0 * c))


def _clamp_int(x: float, lo: int, hi: int) -> int:
    """Round to an integer field; NaN -> 0, out of range (infinities too) -> the nearest bound."""
    if x != x:
        return 0
    if x >= hi:
        return hi
    if x <= lo:
        return lo
    return int(round(x))


def _i16(x: float) -> int:
    return _clamp_int(x, -32768, 32767)


def _u16(x: float) -> int:
    return _clamp_int(x, 0, 65535)


def _i32(x: float) -> int:
    return _clamp_int(x, -2147483648, 2147483647)


def _deg360(rad: float) -> float:
    d = math.degrees(rad) % 360.0
    return 0.0 if d >= 360.0 else d


class Stream:
    """One periodic message: its interval (0 = off) and next due vehicle time."""
    __slots__ = ("msg_id", "name", "default_us", "interval_us", "next_us", "wall_floor", "next_wall_s", "send", "sent")

    def __init__(self, msg_id: int, default_us: int, send: Callable[[int, float], None]):
        self.msg_id = msg_id
        self.name = mavlink.mavlink_map[msg_id].msgname
        self.default_us = default_us
        self.interval_us = default_us
        self.next_us = 0
        self.wall_floor = msg_id in _WALL_FLOOR_IDS
        self.next_wall_s = -math.inf
        self.send = send
        self.sent = 0


class Telemetry:
    """The periodic streams of one ground-station link (each link has its own, with its own rates).

    What it reads is given once: the core, the health record, the perf counters, home; what it needs of the
    mission protocol (MISSION_CURRENT, the current waypoint) and the autopilot flavour are callables; it sends
    through its link's context.

    Usage::

        tel = Telemetry(ctx, core, health, perf, home_lat_deg, home_lon_deg, ardupilot=..., send_current=...,
                        waypoint=..., packet_loss=...)
        tel.update(vehicle_time_us, wall_s)         # every link update: sends what is due
        tel.set_interval(msg_id, interval_us)       # SET_MESSAGE_INTERVAL: -1 off, 0 default, > 0 interval
        tel.send_now(msg_id, vehicle_time_us)       # REQUEST_MESSAGE
    """

    def __init__(self, ctx: "LinkContext", core, health, perf, home_lat_deg: float, home_lon_deg: float, *,
                 ardupilot: Callable[[], bool], send_current: Callable[["LinkContext", int], None],
                 waypoint: Callable[[int], object], packet_loss: Callable[[], float], signing=None):
        self.ctx = ctx
        self.core = core
        self.health = health
        self.perf = perf
        self.home_lat_deg = float(home_lat_deg)
        self.home_lon_deg = float(home_lon_deg)
        self._ardupilot = ardupilot
        self._waypoint = waypoint
        self._packet_loss = packet_loss
        self._signing = signing           # its rejection counters go out with the perf values while it is on
        self.fast = ctx.fast
        self.nav = None                   # firmware_py.nav.navigator.Navigator (GcsLink.nav sets it): the nav streams
        builders = {
            mavlink.MAVLINK_MSG_ID_HEARTBEAT: self.send_heartbeat,
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: self.send_sys_status,
            mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: self.send_system_time,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: self.send_attitude,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.send_local_position,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.send_global_position,
            mavlink.MAVLINK_MSG_ID_VFR_HUD: self.send_vfr_hud,
            mavlink.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: self.send_nav_controller,
            mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: functools.partial(send_current, ctx),
            mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self.send_servo_output,
            mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: self.send_actuator_output,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION: self.send_home_position,
            mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: self.send_perf,
            mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS: self.send_estimator_status,
            mavlink.MAVLINK_MSG_ID_SIM_STATE: self.send_sim_state,
            mavlink.MAVLINK_MSG_ID_SCALED_IMU: self.send_scaled_imu,
            mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE: self.send_scaled_pressure,
            mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: self.send_gps_raw,
        }
        self.streams: dict[int, Stream] = {mid: Stream(mid, DEFAULT_INTERVALS_US[mid], fn) for mid, fn in builders.items()}
        self._list = list(self.streams.values())
        self.next_any_us = 0              # earliest next_us of any enabled stream (cheap "nothing due" test)
        self.next_wall_s = -math.inf      # earliest wall floor
        self._last_us = -1

    # --- pacing -------------------------------------------------------------------------------------------
    def update(self, now_us: int, wall_s: float) -> None:
        if now_us < self._last_us:                    # vehicle clock went backwards: plant restarted
            for s in self._list:
                s.next_us = now_us
            self.next_any_us = now_us
        self._last_us = now_us
        if now_us < self.next_any_us and wall_s < self.next_wall_s:
            return
        next_any = 1 << 62
        next_wall = math.inf
        for s in self._list:
            if s.interval_us <= 0:
                continue
            due = now_us >= s.next_us
            if not due and s.wall_floor and wall_s >= s.next_wall_s:
                due = True
            if due:
                self._emit(s, now_us)
                nxt = s.next_us + s.interval_us
                s.next_us = nxt if nxt > now_us else now_us + s.interval_us
                s.next_wall_s = wall_s + _WALL_FLOOR_S
            if s.next_us < next_any:
                next_any = s.next_us
            if s.wall_floor and s.next_wall_s < next_wall:
                next_wall = s.next_wall_s
        self.next_any_us = next_any
        self.next_wall_s = next_wall

    def _emit(self, s: Stream, now_us: int) -> None:
        s.sent += 1
        self.ctx.guarded_send(s.send, now_us)

    def set_interval(self, msg_id: int, interval_us: float, now_us: int) -> bool:
        """SET_MESSAGE_INTERVAL semantics: -1 disables, 0 restores the default, > 0 sets it (us). False: no such stream."""
        s = self.streams.get(msg_id)
        if s is None or not math.isfinite(interval_us):
            return False
        if interval_us < 0:
            if interval_us != -1:
                return False
            s.interval_us = 0
        elif interval_us == 0:
            s.interval_us = s.default_us
        else:
            s.interval_us = max(MIN_INTERVAL_US, int(interval_us))
        s.next_us = now_us                                  # the new rate starts at once
        self.next_any_us = min(self.next_any_us, now_us)
        return True

    def interval_of(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL.interval_us: the interval, -1 when disabled, 0 when not a stream (spec meaning)."""
        s = self.streams.get(msg_id)
        if s is None:
            return 0
        return s.interval_us if s.interval_us > 0 else -1

    def send_now(self, msg_id: int, now_us: int) -> bool:
        s = self.streams.get(msg_id)
        if s is None:
            return False
        self.ctx.guarded_send(s.send, now_us)
        return True

    # --- builders -----------------------------------------------------------------------------------------
    def send_heartbeat(self, now_us: int = 0) -> None:
        core, health = self.core, self.health
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if core.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if health.failsafe or core.fault:
            status = mavlink.MAV_STATE_CRITICAL
        elif core.armed:
            status = mavlink.MAV_STATE_ACTIVE
        else:
            status = mavlink.MAV_STATE_STANDBY
        autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA if self._ardupilot() else mavlink.MAV_AUTOPILOT_GENERIC
        self.fast.send(fp.HEARTBEAT, mavlink.MAV_TYPE_SUBMARINE, autopilot, base, int(core.mode), status, 3)

    def send_autopilot_version(self, now_us: int = 0) -> None:
        self.ctx.mav.autopilot_version_send(CAPABILITIES, SWVER, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
                                            self.ctx.sysid)

    def send_sys_status(self, now_us: int) -> None:
        core, health, stats = self.core, self.health, self.ctx.stats
        failing = 0
        if not health.plant_ok:
            failing |= _SENSORS | _PREARM     # no fresh state: no sensors, and arming is refused unless forced
        if core.fault:
            failing |= _MOTORS | _PREARM      # the NaN guard holds the thrusters at zero
        nav = self.nav
        if nav is not None and nav.source and (not nav.aligned or nav.nav_lost):
            failing |= _PREARM                # on the filter: arming refused until it is aligned (docs/navigation.md)
        control_enabled = _CONTROL if core.armed else 0
        load = self.perf.load if self.perf is not None else 0.0
        self.fast.send(
            fp.SYS_STATUS, _PRESENT, _SENSORS | control_enabled | _MOTORS | _PREARM, _HEALTH_ALL & ~failing,
            _u16(load * 1000.0),            # 0.1 %
            65535, -1, -1,                  # no battery model: voltage unknown, current and remaining unknown
            _u16(self._packet_loss() * 100.0),   # drop rate of what the ground stations sent, 0.01 %
            _u16(stats.rx_bad),
            _u16(stats.rx_unexpected), _u16(health.plant_bad), _u16(health.plant_timeouts),
            _u16(stats.tx_dropped), 0, 0, 0)

    def send_system_time(self, now_us: int) -> None:
        self.fast.send(fp.SYSTEM_TIME, int(time.time() * 1e6), (now_us // 1000) & _U32)

    def send_attitude(self, now_us: int) -> None:
        st = self.core.state
        self.fast.send(fp.ATTITUDE, (now_us // 1000) & _U32, st.phi, st.theta, st.psi, st.p, st.q, st.r)

    def send_local_position(self, now_us: int) -> None:
        st = self.core.state
        vn, ve, vd = ned_velocity(st.phi, st.theta, st.psi, st.u, st.v, st.w)
        self.fast.send(fp.LOCAL_POSITION_NED, (now_us // 1000) & _U32, st.x, st.y, st.z, vn, ve, vd)

    def send_global_position(self, now_us: int) -> None:
        st = self.core.state
        lat, lon = geo.global_from_ned(st.x, st.y, self.home_lat_deg, self.home_lon_deg)
        vn, ve, vd = ned_velocity(st.phi, st.theta, st.psi, st.u, st.v, st.w)
        alt_mm = _i32(-st.z * 1000.0)     # home at the surface at AMSL 0: AMSL and relative altitude agree
        self.fast.send(fp.GLOBAL_POSITION_INT, (now_us // 1000) & _U32, _i32(lat * 1e7), _i32(lon * 1e7),
                       alt_mm, alt_mm, _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0),
                       _u16(_deg360(st.psi) * 100.0) % 36000)

    def send_vfr_hud(self, now_us: int) -> None:
        st, out = self.core.state, self.core.out
        vn, ve, vd = ned_velocity(st.phi, st.theta, st.psi, st.u, st.v, st.w)
        throttle = 50.0 * (abs(out.command.item(0)) + abs(out.command.item(1)))   # mean horizontal command, %
        self.fast.send(fp.VFR_HUD, st.u, math.hypot(vn, ve), _i16(_deg360(st.psi)) % 360, _u16(throttle),
                            -st.z, -vd)

    def send_nav_controller(self, now_us: int) -> None:
        core = self.core
        st, sp = core.state, core.setpoint
        target_bearing = 0.0
        it = self._waypoint(core.current_seq)
        if it is not None:
            target_bearing = math.degrees(math.atan2(it.east_m - st.y, it.north_m - st.x))
        self.fast.send(
            fp.NAV_CONTROLLER_OUTPUT, 0.0, math.degrees(sp.theta_r), _i16(math.degrees(sp.psi_r)), _i16(target_bearing),
            _u16(sp.dist_m), st.z - sp.z_r,    # alt_error = altitude target - altitude = z - z_r (depth error)
            sp.u_d - st.u, sp.xtrack_m)

    def send_servo_output(self, now_us: int) -> None:
        c = self.core.out.command
        self.fast.send(fp.SERVO_OUTPUT_RAW, now_us & _U32, 0, pwm_from_command(c.item(0)),
                            pwm_from_command(c.item(1)), pwm_from_command(c.item(2)), pwm_from_command(c.item(3)),
                            *_ZERO12)

    def send_actuator_output(self, now_us: int) -> None:
        t = self.core.out.thrust_n
        values = [t.item(0), t.item(1), t.item(2), t.item(3)] + _ZERO28
        self.fast.send(fp.ACTUATOR_OUTPUT_STATUS, now_us, 0b1111, values)

    def send_home_position(self, now_us: int) -> None:
        self.ctx.mav.home_position_send(_i32(self.home_lat_deg * 1e7), _i32(self.home_lon_deg * 1e7), 0, 0.0, 0.0, 0.0,
                                    [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, now_us)

    # --- navigation (only while sensor messages come: ``nav.imu_count`` > 0) ---------------------------------
    def _nav(self):
        nav = self.nav
        return nav if nav is not None and nav.imu_count > 0 else None

    def send_estimator_status(self, now_us: int) -> None:
        nav = self._nav()
        if nav is None:
            return
        if nav.aligned:
            flags = (mavlink.ESTIMATOR_ATTITUDE | mavlink.ESTIMATOR_VELOCITY_HORIZ | mavlink.ESTIMATOR_VELOCITY_VERT
                     | mavlink.ESTIMATOR_POS_HORIZ_REL | mavlink.ESTIMATOR_POS_VERT_ABS | mavlink.ESTIMATOR_PRED_POS_HORIZ_REL)
            if nav.last_gps_ok_us >= 0 and now_us - nav.last_gps_ok_us < 10_000_000:
                flags |= mavlink.ESTIMATOR_POS_HORIZ_ABS | mavlink.ESTIMATOR_PRED_POS_HORIZ_ABS
            sh, sv = nav.ekf.pos_sigma_h(), nav.ekf.pos_sigma_v()
        else:
            flags = 1 << 11                      # ESTIMATOR_UNINITIALIZED (not in every pymavlink release)
            sh = sv = math.nan
        r = lambda v: v if v - v == 0.0 else -1.0      # noqa: E731 (a rejected-forever ratio is inf: sent as -1)
        self.fast.send(fp.ESTIMATOR_STATUS, now_us, flags, r(nav.ratio_vel), r(nav.ratio_pos_h),
                            r(nav.ratio_pos_v), r(nav.ratio_mag), 0.0, 0.0, sh, sv)

    def send_sim_state(self, now_us: int) -> None:
        """The plant's truth (ODOMETRY) as ArduPilot's SITL relays it, so one log holds estimate and truth."""
        nav = self._nav()
        if nav is None:
            return
        st = nav.truth if nav.source else self.core.state
        if not st.valid:
            return
        cr, sr = math.cos(0.5 * st.phi), math.sin(0.5 * st.phi)
        cp, sp = math.cos(0.5 * st.theta), math.sin(0.5 * st.theta)
        cy, sy = math.cos(0.5 * st.psi), math.sin(0.5 * st.psi)
        lat, lon = geo.global_from_ned(st.x, st.y, self.home_lat_deg, self.home_lon_deg)
        vn, ve, vd = ned_velocity(st.phi, st.theta, st.psi, st.u, st.v, st.w)
        self.fast.send(fp.SIM_STATE, cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                       cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy, st.phi, st.theta, st.psi,
                       0.0, 0.0, 0.0, st.p, st.q, st.r, lat, lon, -st.z, 0.0, 0.0, vn, ve, vd,
                       _i32(lat * 1e7), _i32(lon * 1e7))

    def send_scaled_imu(self, now_us: int) -> None:
        nav = self._nav()
        if nav is None:
            return
        g = 1000.0 / 9.80665
        self.fast.send(fp.SCALED_IMU, (now_us // 1000) & _U32, _i16(nav.ax * g), _i16(nav.ay * g),
                            _i16(nav.az * g), _i16(nav.gx * 1000.0), _i16(nav.gy * 1000.0), _i16(nav.gz * 1000.0),
                            _i16(nav.mx * 1000.0), _i16(nav.my * 1000.0), _i16(nav.mz * 1000.0), 1500)

    def send_scaled_pressure(self, now_us: int) -> None:
        nav = self._nav()
        if nav is None or nav.press_us < 0:
            return
        self.fast.send(fp.SCALED_PRESSURE, (now_us // 1000) & _U32, nav.press_hpa, 0.0, 1500, 0)

    def send_gps_raw(self, now_us: int) -> None:
        nav = self._nav()
        if nav is None or nav.gps_us < 0:
            return
        fix = nav.gps_fix
        self.fast.send(fp.GPS_RAW_INT, nav.gps_us, fix, nav.gps_lat_e7 if fix >= 2 else 0,
                            nav.gps_lon_e7 if fix >= 2 else 0, nav.gps_alt_mm if fix >= 2 else 0,
                            nav.gps_eph if fix >= 2 else 65535, 65535, nav.gps_vel_cm if fix >= 2 else 65535,
                            nav.gps_cog_cdeg if fix >= 2 else 65535, 10 if fix >= 2 else 0, 0, 0, 0, 0, 0, 0)

    def send_perf(self, now_us: int) -> None:
        perf = self.perf
        if perf is None:
            return
        ms = (now_us // 1000) & _U32
        for name, attr in PERF_NAMES:
            v = getattr(perf, attr)
            self.fast.send(fp.NAMED_VALUE_FLOAT, ms, name.encode(), float(v))
        sg = self._signing
        if sg is not None and sg.key is not None and sg.rejections:
            rejected = sg.rejected
            for name, reason in SIGNING_NAMES:
                n = rejected[reason]
                if n:                            # a reason that never happened costs the link nothing
                    self.fast.send(fp.NAMED_VALUE_FLOAT, ms, name.encode(), float(n))
