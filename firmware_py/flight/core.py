"""The autopilot core: vehicle state in, four thrusts out, in one allocation-free step.

- ``AutopilotCore.step(dt_s)``: NaN guard -> guidance (eqs. 2-7; in STABILIZE and ALT_HOLD it shapes the pilot's
  sticks into the references, the one writer of the setpoint) -> PID or LQR (eqs. 10-26) ->
  allocation (eq. 27, mixing, saturation) -> anti-windup with the achieved modes. Reads ``core.state``,
  writes ``core.setpoint``, ``core.wrench``, ``core.status`` and ``core.out`` in place.
- Flight modes numbered as ArduSub numbers them (``Mode``); arming; the mission (local NED ``Waypoint``s);
  controller selection (``CTL_TYPE`` or ``set_controller``), bumpless, on the slow path.
- Parameters come from a ``ParamTable`` (``firmware_py.config.params.build_default_table``); every change is
  applied on the slow path (``on_change``), the step reads plain attributes.

Mission numbering: the MAVLink mission's item 0 is home and is not a waypoint here. The link passes
items 1..N as the list given to ``set_mission`` (index 0 here is MAVLink seq 1), and adds 1 to
``current_seq`` and ``last_reached_seq`` for MISSION_CURRENT / MISSION_ITEM_REACHED.

Usage::

    core = AutopilotCore(build_default_table(gains), gains)
    core.set_mission([Waypoint(10, 20, 10), Waypoint(40, 20, 20)])
    core.arm(True); core.set_mode(Mode.AUTO)
    while flying:
        <write core.state fields>; core.step(dt_s); <send core.out.command>
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from firmware_py.flight.allocation.allocator import Allocator
from firmware_py.flight.control.lqr import LqrController
from firmware_py.flight.control.pid import PidController
from firmware_py.config.gains import Gains
from firmware_py.flight.guidance.los import MAX_WAYPOINTS, Guidance
from firmware_py.flight.modes import Mode
from firmware_py.config.params import PID_PARAM_MAP, ParamTable
from firmware_py.flight.topics import (AllocatorStatus, GuidanceSetpoint, PilotInput, ThrusterSetpoint, VehicleState,
                                WrenchSetpoint)

__all__ = ["AutopilotCore", "Mode", "Waypoint", "MAX_WAYPOINTS", "CONTROLLERS"]

CONTROLLERS = ("pid", "lqr")     # CTL_TYPE 0, 1
_MANUAL = Mode.MANUAL


@dataclass(frozen=True, slots=True)
class Waypoint:
    """A mission waypoint in local NED about home (m); radius 0 means the WP_RADIUS default (2 L)."""
    x: float
    y: float
    z: float
    radius_m: float = 0.0
    hold_s: float = 0.0


class AutopilotCore:
    """Guidance, control and allocation with one preallocated instance of every topic.

    Public state: ``state`` (written by the link), ``setpoint``, ``wrench``, ``status``, ``out``;
    ``mode``, ``armed``, ``controller`` ("pid" | "lqr"), ``fault`` (the last step met a non-finite input
    and sent zero thrust), ``fault_count``, ``reached_count`` / ``last_reached_seq`` (the waypoint event),
    ``mission_complete``, ``current_seq``.
    """

    def __init__(self, params: ParamTable, gains: Gains) -> None:
        self.params = params
        self.gains = gains
        self.state = VehicleState()
        self.setpoint = GuidanceSetpoint()
        self.wrench = WrenchSetpoint()
        self.status = AllocatorStatus()
        self.out = ThrusterSetpoint()
        self.pilot = PilotInput()
        self.guidance = Guidance()
        self.pid = PidController()
        self.lqr = LqrController(gains.lqr_lon, gains.lqr_lat)
        self.alloc = Allocator()
        self._ctl = self.pid             # the active controller; the step calls self._ctl.update (a method
                                         # looked up at the call site is cheaper than a stored bound method)
        self.controller = "pid"
        self.mode = Mode.MANUAL
        self.armed = False
        self.fault = False
        self.fault_count = 0
        self._active = False           # controllers ran last step (else they are reset)
        self.guided_target = None      # (x, y, z) for GUIDED
        self._configure()
        params.on_change(self._on_param)
        self._switch(CONTROLLERS[int(params.get("CTL_TYPE"))])

    # ----- read-only views -----
    @property
    def reached_count(self) -> int:
        return self.guidance.reached_count

    @property
    def last_reached_seq(self) -> int:
        return self.guidance.last_reached_seq

    @property
    def mission_complete(self) -> bool:
        return self.guidance.complete

    @property
    def current_seq(self) -> int:
        return self.guidance.seq if self.guidance.n > 0 else -1

    @property
    def mission_count(self) -> int:
        return self.guidance.n

    def mission(self) -> list[Waypoint]:
        return [Waypoint(*self.guidance.item(i)) for i in range(self.guidance.n)]

    # ----- slow path: configuration -----
    def _on_param(self, name: str, value: float) -> None:
        if name == "CTL_TYPE":
            self._switch(CONTROLLERS[int(value)])
        else:
            self._configure()

    def _configure(self) -> None:
        """Copy parameters (with unit conversions) into the blocks' plain attributes."""
        p = self.params.get
        length = p("VEH_LENGTH")
        g = self.guidance
        g.k_u = p("WP_KU")
        g.k_s = p("WP_KS")
        g.radius_default = p("WP_RADIUS") if p("WP_RADIUS") > 0.0 else 2.0 * length      # eq. (3)
        g.depth_tol = p("WP_DEPTH_TOL")
        g.theta_max = math.radians(p("WP_PITCH_MAX"))
        g.sk_radius = p("SK_RADIUS")
        g.sk_hyst = p("SK_HYST")
        g.sk_brake = bool(p("SK_BRAKE"))
        g.z_leash = p("PILOT_Z_LEASH")
        g.psi_leash = math.radians(p("PILOT_HDG_LEASH"))
        g.stop_s = p("PILOT_STOP_S")
        al = self.alloc
        al.a = p("THR_ARM_A")
        al.b = p("THR_ARM_B")
        al.fwd = p("THR_FWD_MAX")
        al.rev = p("THR_REV_MAX")
        al.beta = p("ALLOC_BETA")
        tau6_max, tau5_max, f_min, f_max = al.authority()
        self._tau6_max, self._f_min, self._f_max = tau6_max, f_min, f_max      # MANUAL: full stick
        c = self.pid
        c.speed.kp, c.speed.ki, c.speed.kd = p("PID_SPD_KP"), p("PID_SPD_KI"), 0.0
        c.speed.kb, c.speed.imax = p("PID_SPD_KB"), p("PID_SPD_IMAX")
        c.speed.out_min, c.speed.out_max = f_min, f_max
        c.heading.kp, c.heading.ki, c.heading.kd = p("PID_HDG_KP"), p("PID_HDG_KI"), p("PID_HDG_KD")
        c.heading.kb, c.heading.imax = p("PID_HDG_KB"), tau6_max
        c.heading.out_min, c.heading.out_max = -tau6_max, tau6_max
        c.depth.kp, c.depth.ki, c.depth.kd = p("PID_DEP_KP"), p("PID_DEP_KI"), p("PID_DEP_KD")
        c.depth.kb, c.depth.imax = p("PID_DEP_KB"), f_max
        c.depth.out_min, c.depth.out_max = f_min, f_max
        c.pitch.kp, c.pitch.ki, c.pitch.kd = p("PID_PIT_KP"), p("PID_PIT_KI"), p("PID_PIT_KD")
        c.pitch.kb, c.pitch.imax = p("PID_PIT_KB"), p("PID_PIT_IMAX")
        c.pitch.out_min, c.pitch.out_max = -tau5_max, tau5_max
        c.z_err_max = p("CTL_Z_ERR_MAX")
        c.z_trim = p("CTL_Z_TRIM")
        c.dt_max = p("CTL_DT_MAX")
        q = self.lqr
        q.u_ff = p("CTL_U_FF")
        q.u_ff2 = p("CTL_U_FF_QUAD")
        q.z_trim = p("CTL_Z_TRIM")
        q.z_err_max = p("CTL_Z_ERR_MAX")
        q.iu_max = p("LQR_IU_MAX")
        q.ith_max = p("LQR_ITH_MAX")
        q.dt_max = p("CTL_DT_MAX")

    def set_gains(self, gains: Gains, pid_to_params: bool = True) -> None:
        """Slow path: new LQR gains (and, by default, the PID_* parameters from the file), bumpless."""
        self.lqr.set_gains(gains.lqr_lon, gains.lqr_lat)
        self.gains = gains
        if pid_to_params:
            for pname, loop, key in PID_PARAM_MAP:
                self.params.set(pname, float(getattr(gains.pid[loop], key)))
        self._configure()
        if self._active:
            self._ctl.bumpless_from(self.state, self.setpoint, self.wrench)

    def set_controller(self, name: str) -> None:
        """Select "pid" or "lqr" (also the CTL_TYPE parameter); the new one continues from the last output."""
        if name not in CONTROLLERS:
            raise ValueError(f"unknown controller {name!r} (expected pid or lqr)")
        self.params.set("CTL_TYPE", float(CONTROLLERS.index(name)))   # -> _on_param -> _switch

    def _switch(self, name: str) -> None:
        new = self.pid if name == "pid" else self.lqr
        if new is self._ctl:
            self.controller = name
            return
        if self._active:
            new.bumpless_from(self.state, self.setpoint, self.wrench)
        else:
            new.reset()
        self._ctl = new
        self.controller = name

    def reset(self) -> None:
        """Reset every controller and integrator (e.g. the time stamp went backwards)."""
        self.pid.reset()
        self.lqr.reset()

    # ----- slow path: mission, modes, arming -----
    def set_mission(self, waypoints: Sequence[Waypoint]) -> None:
        """Replace the mission (copied into preallocated storage, at most 256); restarts at index 0."""
        items = []
        for i, wp in enumerate(waypoints):
            try:
                item = (float(wp.x), float(wp.y), float(wp.z), float(wp.radius_m), float(wp.hold_s))
            except (AttributeError, TypeError, ValueError):
                raise ValueError(f"mission item {i}: not a Waypoint: {wp!r}") from None
            items.append(item)
        self.guidance.set_mission(items)
        if self.mode == Mode.AUTO:
            if self.guidance.n > 0:
                self.guidance.start_mission(self.state)
            else:
                self.set_mode(Mode.POSHOLD)

    def set_current(self, seq: int) -> bool:
        """Make mission index ``seq`` the active waypoint (DO_SET_MISSION_CURRENT); False if out of range."""
        if not isinstance(seq, int) or not 0 <= seq < self.guidance.n:
            return False
        self.guidance.set_current(seq)
        if self.mode == Mode.AUTO:
            self.guidance.start_mission(self.state)
        return True

    def set_guided_target(self, x: float, y: float, z: float) -> bool:
        """The GUIDED station-keeping point (local NED, m); applied at once when in GUIDED."""
        if not all(math.isfinite(float(v)) for v in (x, y, z)):
            return False
        self.guided_target = (float(x), float(y), float(z))
        if self.mode == Mode.GUIDED:
            self.guidance.start_hold(self.state, *self.guided_target)
        return True

    def clear_guided_target(self) -> None:
        """Forget the GUIDED target: GUIDED, entered next, holds where it is entered."""
        self.guided_target = None

    def set_mode(self, mode: int) -> bool:
        """Enter ``mode`` (ArduSub number); False for an unknown mode or AUTO without a mission."""
        st = self.state
        g = self.guidance
        if mode == Mode.MANUAL:
            g.idle()
            self.reset()
        elif mode == Mode.AUTO:
            if g.n == 0:
                return False
            g.start_mission(st)
        elif mode == Mode.POSHOLD:
            g.start_hold(st, st.x, st.y, st.z)
        elif mode == Mode.GUIDED:
            tx, ty, tz = self.guided_target if self.guided_target else (st.x, st.y, st.z)
            g.start_hold(st, tx, ty, tz)
        elif mode == Mode.ALT_HOLD:
            g.start_depth(st, st.z, piloted=True)
        elif mode == Mode.SURFACE:
            g.start_depth(st, 0.0)
        elif mode == Mode.STABILIZE:
            g.start_attitude(st)
        else:
            return False
        self.mode = mode
        return True

    def arm(self, flag: bool) -> None:
        """Arm or disarm; disarmed, thrusts and commands are exactly zero and the controllers reset."""
        self.armed = bool(flag)
        if not self.armed:
            self._stop()

    def _manual(self) -> None:
        """MANUAL: the sticks are the wrench (surge, heave, yaw at full authority at full stick), then allocation
        (eq. 27, mixing, saturation); no stick, no thrust. The controllers stay reset."""
        p = self.pilot
        x, h, r = p.surge, p.heave, p.yaw
        if x == 0.0 and h == 0.0 and r == 0.0:
            self._stop()
            return
        if self._active:
            self._stop()
        w = self.wrench
        w.tau1 = x * (self._f_max if x > 0.0 else -self._f_min)
        w.tau3 = -h * (-self._f_min if h > 0.0 else self._f_max)          # up is -z (NED)
        w.tau5 = 0.0
        w.tau6 = r * self._tau6_max
        self.alloc.allocate(w, self.status, self.out)

    def _stop(self) -> None:
        Allocator.zero(self.status, self.out)
        w = self.wrench
        w.tau1 = w.tau3 = w.tau5 = w.tau6 = 0.0
        if self._active:
            self.pid.reset()
            self.lqr.reset()
            self._active = False

    # ----- hot path -----
    def step(self, dt_s: float) -> None:
        """One control step for ``core.state`` (allocation-free). dt_s: time since the last step, s."""
        st = self.state
        out = self.out
        out.time_us = st.time_us
        if not self.armed or not st.valid:
            self._stop()
            return
        if self.mode == _MANUAL:
            self._manual()
            return
        # NaN guard: a non-finite state or dt never reaches the thrusters
        s = (st.x + st.y + st.z + st.phi + st.theta + st.psi + st.u + st.v + st.w + st.p + st.q + st.r
             + dt_s)
        if s - s != 0.0:               # inf - inf and nan - nan are nan: a non-finite input (no call)
            self.fault = True
            self.fault_count += 1
            self._stop()
            return
        if dt_s < 0.0:                 # time went backwards: start the controllers afresh
            self._stop()
            return
        sp = self.setpoint
        w = self.wrench
        self.guidance.update(st, sp, dt_s, self.pilot)            # the sticks: STABILIZE, ALT_HOLD
        ctl = self._ctl
        ctl.update(st, sp, w)
        s = w.tau1 + w.tau3 + w.tau5 + w.tau6
        if s - s != 0.0:
            self.fault = True
            self.fault_count += 1
            self._stop()
            return
        self.fault = False
        status = self.status
        self.alloc.allocate(w, status, out)
        ctl.integrate(status, dt_s)
        self._active = True
