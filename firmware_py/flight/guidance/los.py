"""Waypoint and station-keeping guidance (the paper's "Guidance" section, eqs. 2-7).

- ``los_heading``: LOS heading psi_r = atan2(y_k - y, x_k - x) (eq. 2).
- ``speed_law``: reference speed u_d = k_u asin(d / (|d| + k_s)) 2/pi (eq. 4).
- ``diving_los``: pitch reference theta_r = -atan2(z_k - z, d_k), clamped (eq. 5, NED sign, planar distance).
- ``accepted``: circle of acceptance (eq. 3) and depth tolerance (eq. 6).
- ``wrap_pi``: the yaw-error wrap of eq. (14).
- ``Guidance``: sequencing over a mission held in preallocated storage, the reached-waypoint event,
  hold times, and station keeping with hysteresis at the final waypoint (eq. 7) or about a fixed point;
  in the piloted modes (STABILIZE, ALT_HOLD) the pilot's sticks shape the references: surge stick -> speed,
  yaw stick -> held heading, heave stick -> held depth, each target on a leash to the vehicle and reset to
  the vehicle's stopping point when its stick is released (ArduSub's pilot modes).

Choices where the paper is ambiguous or wrong are in ``docs/guidance.md``. ``Guidance.update`` allocates
nothing: scalars are plain floats, the mission lives in preallocated lists, no tuples are built.
"""
from __future__ import annotations

import math
from typing import Sequence

from firmware_py.flight.topics import GuidanceSetpoint, PilotInput, VehicleState

__all__ = ["los_heading", "speed_law", "diving_los", "accepted", "wrap_pi", "Guidance", "MAX_WAYPOINTS"]

MAX_WAYPOINTS = 256
_PI = math.pi
_TWO_PI = 2.0 * math.pi
_TWO_OVER_PI = 2.0 / math.pi


def los_heading(x: float, y: float, x_k: float, y_k: float) -> float:
    """LOS heading to waypoint k, rad in [-pi, pi] (eq. 2, four-quadrant atan2)."""
    return math.atan2(y_k - y, x_k - x)


def speed_law(d_m: float, k_u: float, k_s: float) -> float:
    """Reference surge speed u_d = k_u asin(d / (|d| + k_s)) 2/pi, m/s (eq. 4).

    Zero at d = 0, k_u / 3 at d = k_s, tending to k_u as d grows; odd in d (so a negative d, as eq. 7 gives
    inside the neighbourhood, would ask for reverse: callers pass d >= 0).
    """
    return k_u * math.asin(d_m / ((d_m if d_m >= 0.0 else -d_m) + k_s)) * _TWO_OVER_PI


def diving_los(z: float, z_k: float, d_m: float, theta_max_rad: float) -> float:
    """Pitch reference theta_r, rad, positive nose-up, clamped to +-theta_max (eq. 5 in NED).

    A deeper waypoint (z_k > z) needs nose-down (theta_r < 0), hence the minus sign the printed eq. (5)
    lacks; the planar distance d_k replaces (x_k - x) so that east-west legs work. At d_k = 0 it is
    +-theta_max (or 0 at the right depth); the depth loop's common mode then does the vertical work.
    """
    t = -math.atan2(z_k - z, d_m)
    if t > theta_max_rad:
        return theta_max_rad
    if t < -theta_max_rad:
        return -theta_max_rad
    return t


def accepted(d_m: float, dz_m: float, radius_m: float, depth_tol_m: float) -> bool:
    """Waypoint accepted: inside the circle of acceptance (eq. 3) and within the depth tolerance (eq. 6)."""
    # written as a branch: a comparison that jumps is specialized in CPython 3.11, one returned as a bool is not
    if d_m <= radius_m and (dz_m if dz_m >= 0.0 else -dz_m) < depth_tol_m:
        return True
    return False


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi] (eq. 14, with its first condition read as a > pi)."""
    if a > _PI:
        a -= _TWO_PI
        if a > _PI:
            a = math.fmod(a + _PI, _TWO_PI) - _PI
    elif a < -_PI:
        a += _TWO_PI
        if a < -_PI:
            a = math.fmod(a - _PI, _TWO_PI) + _PI
    return a


# Guidance modes (set by the core from its flight mode).
G_IDLE = 0       # nothing to do: zero speed, hold heading and depth where they are
G_MISSION = 1    # follow the mission (AUTO), station keeping at the last waypoint
G_HOLD = 2       # station keeping about a fixed point (POSHOLD / GUIDED)
G_DEPTH = 3      # hold heading and a fixed depth (ALT_HOLD: surge from the stick; SURFACE: no surge thrust)
G_ATTITUDE = 4   # hold heading and pitch 0, no surge, no depth loop (STABILIZE)


class Guidance:
    """Mission sequencing and setpoint generation.

    Usage::

        g = Guidance()
        g.set_mission([(x, y, z, radius_m, hold_s), ...])   # slow path; restarts at index 0
        g.start_mission(state)                               # leg 0 starts where the vehicle is
        g.update(state, setpoint, dt_s, pilot)               # every step; writes setpoint in place

    Guidance is the only writer of the setpoint and of its own hold state (``psi_hold``, ``tz``); in the piloted
    modes (``start_depth(..., piloted=True)`` for ALT_HOLD, ``start_attitude`` for STABILIZE) it reads the
    ``PilotInput`` passed to ``update``.

    Parameters (plain attributes, written by the core from the parameter table): ``k_u``, ``k_s``,
    ``radius_default`` (m), ``depth_tol`` (m), ``theta_max`` (rad), ``sk_radius`` (m, 0: the
    waypoint's circle), ``sk_hyst`` (m), ``sk_brake`` (bool), ``z_leash`` (m), ``psi_leash`` (rad),
    ``stop_s`` (s).

    The acceptance event: ``reached_count`` grows by one and ``last_reached_seq`` is set the step a waypoint
    is accepted (eq. 6); ``complete`` turns True when the last one is.
    """
    # Slots: with more than 30 attributes an instance dict leaves CPython's shared-key fast path (every
    # self.x in the step then costs 1-2 ns more); slots keep attribute access on the fast path.
    __slots__ = ("_wx", "_wy", "_wz", "_wr", "_wh", "n", "k_u", "k_s", "radius_default", "depth_tol", "theta_max",
                 "sk_radius", "sk_hyst", "sk_brake", "z_leash", "psi_leash", "stop_s", "mode", "seq", "complete",
                 "reached_count", "last_reached_seq", "holding", "hold_left_s", "inside", "psi_hold", "leg_x0",
                 "leg_y0", "leg_ux", "leg_uy", "tx", "ty", "tz", "hold_radius", "piloted", "yawing", "climbing")

    def __init__(self) -> None:
        n = MAX_WAYPOINTS
        self._wx = [0.0] * n
        self._wy = [0.0] * n
        self._wz = [0.0] * n
        self._wr = [0.0] * n     # acceptance radius, 0: default
        self._wh = [0.0] * n     # hold time, s
        self.n = 0
        # parameters
        self.k_u = 0.8
        self.k_s = 1.0
        self.radius_default = 4.8
        self.depth_tol = 1.0
        self.theta_max = math.radians(20.0)
        self.sk_radius = 0.0
        self.sk_hyst = 1.0
        self.sk_brake = True
        self.z_leash = 1.0           # piloted depth target: at most this far beyond the vehicle, m
        self.psi_leash = math.radians(30.0)   # piloted heading target: at most this far ahead, rad
        self.stop_s = 0.25           # stick released: target = vehicle + rate x stop_s (its stopping point), s
        # state
        self.mode = G_IDLE
        self.seq = 0
        self.complete = False
        self.reached_count = 0
        self.last_reached_seq = -1
        self.holding = False         # station keeping at waypoint seq (hold time or final)
        self.hold_left_s = 0.0
        self.inside = False          # inside the station-keeping neighbourhood
        self.psi_hold = 0.0          # heading held inside the neighbourhood / in hold modes
        self.leg_x0 = 0.0            # start of the active leg and its unit vector (cross-track error,
        self.leg_y0 = 0.0            # positive with the vehicle right of the leg)
        self.leg_ux = 0.0
        self.leg_uy = 0.0
        self.tx = 0.0                # G_HOLD / G_DEPTH target
        self.ty = 0.0
        self.tz = 0.0
        self.hold_radius = 0.0       # G_HOLD neighbourhood (0: sk_radius or radius_default)
        self.piloted = False         # G_DEPTH / G_ATTITUDE take the pilot's sticks (ALT_HOLD, STABILIZE)
        self.yawing = False          # the yaw stick was off neutral last step
        self.climbing = False        # the heave stick was off neutral last step

    # ----- slow path -----
    def set_mission(self, items: Sequence[Sequence[float]]) -> None:
        """Copy ``(x, y, z, radius_m, hold_s)`` items into storage; sequencing restarts at index 0."""
        if len(items) > MAX_WAYPOINTS:
            raise ValueError(f"mission has {len(items)} items, at most {MAX_WAYPOINTS} fit")
        for i, it in enumerate(items):
            x, y, z, r, h = (float(v) for v in it)
            if not all(math.isfinite(v) for v in (x, y, z, r, h)) or r < 0.0 or h < 0.0:
                raise ValueError(f"mission item {i}: non-finite value or negative radius/hold")
            self._wx[i], self._wy[i], self._wz[i], self._wr[i], self._wh[i] = x, y, z, r, h
        self.n = len(items)
        self.set_current(0)

    def item(self, i: int) -> tuple[float, float, float, float, float]:
        return self._wx[i], self._wy[i], self._wz[i], self._wr[i], self._wh[i]

    def set_current(self, seq: int) -> bool:
        """Make ``seq`` the active waypoint (the leg starts where the vehicle last was)."""
        if not (0 <= seq < max(self.n, 1)):
            return False
        self.seq = seq
        self.complete = False
        self.holding = False
        self.hold_left_s = 0.0
        self.inside = False
        return True

    def start_mission(self, st: VehicleState) -> None:
        """Enter G_MISSION; the active leg starts at the vehicle's position."""
        self.mode = G_MISSION
        self.piloted = False
        self._set_leg(st.x, st.y)

    def start_hold(self, st: VehicleState, x: float, y: float, z: float, radius_m: float = 0.0) -> None:
        """Enter G_HOLD: station keeping about (x, y, z), heading held at the current one."""
        self.mode = G_HOLD
        self.piloted = False
        self.tx, self.ty, self.tz = float(x), float(y), float(z)
        self.hold_radius = float(radius_m)
        self.leg_x0 = st.x
        self.leg_y0 = st.y
        d = math.hypot(x - st.x, y - st.y)
        self.inside = d <= self._hold_r()
        self.psi_hold = st.psi

    def start_depth(self, st: VehicleState, z: float, piloted: bool = False) -> None:
        """Enter G_DEPTH: hold the current heading and depth z, no surge; ``piloted``: the sticks move them."""
        self.mode = G_DEPTH
        self.tz = float(z)
        self.psi_hold = st.psi
        self._pilot_start(piloted)

    def start_attitude(self, st: VehicleState) -> None:
        """Enter G_ATTITUDE (STABILIZE): hold the current heading, pitch level; the yaw and surge sticks act."""
        self.mode = G_ATTITUDE
        self.psi_hold = st.psi
        self._pilot_start(True)

    def idle(self) -> None:
        self.mode = G_IDLE
        self.piloted = False

    def _pilot_start(self, piloted: bool) -> None:
        self.piloted = bool(piloted)
        self.yawing = False
        self.climbing = False

    def radius(self, i: int) -> float:
        r = self._wr[i]
        return r if r > 0.0 else self.radius_default

    def _hold_r(self) -> float:
        if self.hold_radius > 0.0:
            return self.hold_radius
        return self.sk_radius if self.sk_radius > 0.0 else self.radius_default

    # ----- hot path -----
    def update(self, st: VehicleState, sp: GuidanceSetpoint, dt_s: float, pilot: PilotInput | None = None) -> None:
        """Write the setpoint for this step (allocation-free); ``pilot``: the sticks, read in the piloted modes.

        The mission (G_MISSION, where the vehicle spends its time) is followed here, inline; the other modes
        are one call deeper, in ``_update_fixed``: a dispatch layer costs the step about 0.1 us.
        """
        if self.mode != G_MISSION or self.n == 0:
            self._update_fixed(st, sp, dt_s, pilot)
            return
        i = self.seq
        x = st.x
        y = st.y
        z = st.z
        x_k = self._wx[i]
        y_k = self._wy[i]
        z_k = self._wz[i]
        dx = x_k - x
        dy = y_k - y
        d = math.sqrt(dx * dx + dy * dy)                       # eq. (3)
        if not self.holding and not self.complete:
            rho = self._wr[i]
            if rho <= 0.0:
                rho = self.radius_default
            if accepted(d, z_k - z, rho, self.depth_tol):                       # eqs. (3), (6)
                self.reached_count += 1
                self.last_reached_seq = i
                last = i == self.n - 1
                if last or self._wh[i] > 0.0:
                    self.holding = True
                    self.complete = last
                    self.hold_left_s = self._wh[i]
                    self.inside = d <= self._sk_r(i)
                    self.psi_hold = st.psi
                else:
                    self._advance(i)
                    i = self.seq
                    x_k = self._wx[i]
                    y_k = self._wy[i]
                    z_k = self._wz[i]
                    dx = x_k - x
                    dy = y_k - y
                    d = math.sqrt(dx * dx + dy * dy)
        if self.holding:
            self._keep(st, sp, x_k, y_k, z_k, self._sk_r(i))
            sp.station_keeping = self.complete
            if not self.complete:
                self.hold_left_s -= dt_s
                if self.hold_left_s <= 0.0:
                    self.holding = False
                    self._advance(i)
        else:
            sp.psi_r = los_heading(x, y, x_k, y_k)                          # eq. (2)
            sp.u_d = speed_law(d, self.k_u, self.k_s)                       # eq. (4)
            sp.theta_r = diving_los(z, z_k, d, self.theta_max)              # eq. (5) in NED, planar distance
            sp.z_r = z_k
            sp.speed_active = True
            sp.station_keeping = False
            sp.dist_m = d
            sp.xtrack_m = (y - self.leg_y0) * self.leg_ux - (x - self.leg_x0) * self.leg_uy
        sp.seq = self.seq
        sp.complete = self.complete

    def _update_fixed(self, st: VehicleState, sp: GuidanceSetpoint, dt_s: float, pilot: PilotInput | None) -> None:
        """The setpoint in the modes without a mission to follow: G_HOLD, G_DEPTH, G_ATTITUDE, G_IDLE."""
        mode = self.mode
        if mode == G_HOLD:
            self._keep(st, sp, self.tx, self.ty, self.tz, self._hold_r())
            sp.seq = -1
            sp.station_keeping = True
            sp.complete = False
        else:
            u_d = 0.0
            if self.piloted and pilot is not None:
                self._pilot(st, pilot, dt_s, mode == G_DEPTH)
                u_d = pilot.surge * self.k_u              # eq. (4)'s k_u is the full-stick speed
            if mode == G_DEPTH:
                sp.z_r = self.tz
            else:
                sp.z_r = st.z
            sp.psi_r = self.psi_hold
            sp.theta_r = 0.0
            sp.u_d = u_d
            # SURFACE (G_DEPTH, not piloted): no surge thrust at all, as ArduSub's SURFACE; a speed loop held at
            # zero would act on the estimated velocity, which is the first thing to go when navigation is lost
            sp.speed_active = (mode == G_DEPTH and self.piloted) or mode == G_ATTITUDE
            sp.station_keeping = False
            sp.seq = -1
            sp.dist_m = 0.0
            sp.xtrack_m = 0.0
            sp.complete = False

    def _pilot(self, st: VehicleState, pilot: PilotInput, dt_s: float, depth: bool) -> None:
        """The sticks move the held heading (and, with ``depth``, the held depth); docs/guidance.md.

        A stick off neutral moves its target at the stick's rate, but never further than the leash beyond the
        vehicle in the stick's direction (a target the vehicle cannot follow would run away from it). The
        step a stick returns to neutral, its target is reset to the vehicle's stopping point, the vehicle's
        position plus its rate times ``stop_s``, and held there.
        """
        yaw = pilot.yaw
        if yaw != 0.0:
            h = wrap_pi(self.psi_hold + yaw * pilot.yaw_rate_rad_s * dt_s)
            e = wrap_pi(h - st.psi)
            lim = self.psi_leash
            if yaw > 0.0:
                if e > lim:                            # beyond the leash ahead: keep it there (or where it was)
                    h = self.psi_hold if wrap_pi(self.psi_hold - st.psi) > lim else wrap_pi(st.psi + lim)
            elif e < -lim:
                h = self.psi_hold if wrap_pi(self.psi_hold - st.psi) < -lim else wrap_pi(st.psi - lim)
            self.psi_hold = h
            self.yawing = True
        elif self.yawing:
            self.yawing = False
            # psi_dot = (q sin(phi) + r cos(phi)) / cos(theta), the Euler kinematics
            psi_dot = (st.q * math.sin(st.phi) + st.r * math.cos(st.phi)) / math.cos(st.theta)
            self.psi_hold = wrap_pi(st.psi + psi_dot * self.stop_s)
        if not depth:
            return
        heave = pilot.heave
        if heave != 0.0:
            z = self.tz - heave * pilot.climb_m_s * dt_s     # up stick (+) is -z (NED)
            lim = self.z_leash
            if heave < 0.0:
                if z > st.z + lim:
                    z = self.tz if self.tz > st.z + lim else st.z + lim
            elif z < st.z - lim:
                z = self.tz if self.tz < st.z - lim else st.z - lim
            self.tz = z if z > 0.0 else 0.0
            self.climbing = True
        elif self.climbing:
            self.climbing = False
            sth = math.sin(st.theta)
            cth = math.cos(st.theta)
            z_dot = -st.u * sth + (st.v * math.sin(st.phi) + st.w * math.cos(st.phi)) * cth
            z = st.z + z_dot * self.stop_s
            self.tz = z if z > 0.0 else 0.0

    def _advance(self, i: int) -> None:
        if i + 1 < self.n:
            self.seq = i + 1
        self.inside = False
        self._set_leg(self._wx[i], self._wy[i])

    def _set_leg(self, x0: float, y0: float) -> None:
        """The active leg runs from (x0, y0) to waypoint ``seq``: its unit vector, for the cross-track error."""
        self.leg_x0 = x0
        self.leg_y0 = y0
        lx = self._wx[self.seq] - x0
        ly = self._wy[self.seq] - y0
        n = math.sqrt(lx * lx + ly * ly)
        self.leg_ux = lx / n if n > 1e-9 else 0.0
        self.leg_uy = ly / n if n > 1e-9 else 0.0

    def _sk_r(self, i: int) -> float:
        return self.sk_radius if self.sk_radius > 0.0 else self.radius(i)

    def _keep(self, st: VehicleState, sp: GuidanceSetpoint, tx: float, ty: float, tz: float, r: float) -> None:
        """Station keeping about (tx, ty) at depth tz (eq. 7 with hysteresis; docs/guidance.md)."""
        dx = tx - st.x
        dy = ty - st.y
        d = math.sqrt(dx * dx + dy * dy)
        if self.inside:
            if d > r + self.sk_hyst:
                self.inside = False
        elif d <= r:
            self.inside = True
            self.psi_hold = st.psi
        sp.z_r = tz
        sp.dist_m = d
        sp.xtrack_m = 0.0
        if self.inside:
            # only heading (and depth) act: zero reference speed, heading held, level pitch
            sp.psi_r = self.psi_hold
            sp.u_d = 0.0
            sp.theta_r = 0.0
            sp.speed_active = self.sk_brake
        else:
            # eq. (7) shifted by the hysteresis: the speed reference is still positive at the boundary
            dkf = d - r + self.sk_hyst
            if dkf < 0.0:
                dkf = 0.0
            sp.psi_r = los_heading(st.x, st.y, tx, ty)                      # eq. (2)
            sp.u_d = speed_law(dkf, self.k_u, self.k_s)                     # eq. (4) on d_k - R + hyst
            sp.theta_r = diving_los(st.z, tz, d, self.theta_max)
            sp.speed_active = True

