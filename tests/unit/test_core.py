"""AutopilotCore: arming, modes, the NaN guard, mission handling, parameters and bumpless switching."""
from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_py.flight.core import AutopilotCore, Mode, Waypoint
from firmware_py.config.gains import load_gains
from firmware_py.config.params import ParamError, build_default_table

TABLE1 = [Waypoint(10, 20, 10), Waypoint(40, 20, 20), Waypoint(50, 50, 10), Waypoint(80, 60, 0)]


def make_core(**params) -> AutopilotCore:
    g = load_gains()
    t = build_default_table(g)
    for k, v in params.items():
        t.set(k, v)
    core = AutopilotCore(t, g)
    core.state.valid = True
    return core


def test_disarmed_and_manual_give_exact_zero():
    core = make_core()
    core.set_mission(TABLE1)
    assert core.set_mode(Mode.AUTO)
    core.step(0.02)
    assert np.all(core.out.thrust_n == 0.0) and np.all(core.out.command == 0.0)
    core.arm(True)
    core.step(0.02)
    assert np.any(core.out.thrust_n != 0.0)
    core.arm(False)
    assert np.all(core.out.thrust_n == 0.0) and np.all(core.out.command == 0.0)
    assert core.pid.speed.i == 0.0 and core.pid.pitch.i == 0.0
    core.arm(True)
    core.set_mode(Mode.MANUAL)
    core.step(0.02)
    assert np.all(core.out.thrust_n == 0.0)


def test_nan_guard_zero_thrust_and_fault_flag_then_recovers():
    core = make_core()
    core.set_mission(TABLE1)
    core.arm(True)
    core.set_mode(Mode.AUTO)
    core.step(0.02)
    for field in ("x", "z", "theta", "psi", "u", "w", "q", "r"):
        setattr(core.state, field, math.nan)
        core.step(0.02)
        assert core.fault and np.all(core.out.thrust_n == 0.0) and np.all(core.out.command == 0.0)
        setattr(core.state, field, 0.0)
    n = core.fault_count
    core.step(math.inf)
    assert core.fault and core.fault_count == n + 1
    core.step(0.02)
    assert not core.fault and np.any(core.out.thrust_n != 0.0)


def test_extreme_finite_state_gives_bounded_thrust():
    core = make_core(PID_SPD_KP=1e5)
    core.set_mission(TABLE1)
    core.arm(True)
    core.set_mode(Mode.AUTO)
    core.state.u, core.state.z = 1e308, -1e308        # finite (their sum too), control terms overflow
    core.step(0.02)
    assert np.all(np.isfinite(core.out.thrust_n)) and np.all(np.abs(core.out.command) <= 1.0)


def test_nonfinite_control_result_is_caught_before_the_thrusters():
    core = make_core(CTL_TYPE=1)
    core.set_mission(TABLE1)
    core.arm(True)
    core.set_mode(Mode.AUTO)
    # a finite state for which the LQR's w and q terms overflow with opposite signs (inf - inf = nan)
    core.state.u, core.state.w, core.state.q = -1e308, 1e308, 1e308
    core.step(0.02)
    assert core.fault and np.all(core.out.thrust_n == 0.0) and np.all(core.out.command == 0.0)


def test_invalid_state_gives_zero():
    core = make_core()
    core.set_mission(TABLE1)
    core.arm(True)
    core.set_mode(Mode.AUTO)
    core.state.valid = False
    core.step(0.02)
    assert np.all(core.out.thrust_n == 0.0) and not core.fault


def test_modes_and_refusals():
    core = make_core()
    assert core.mode == Mode.MANUAL
    assert not core.set_mode(Mode.AUTO)             # no mission
    assert not core.set_mode(77)
    core.state.x, core.state.y, core.state.z, core.state.psi = 5.0, -3.0, 7.0, 0.4
    for m in (Mode.POSHOLD, Mode.ALT_HOLD, Mode.SURFACE, Mode.STABILIZE, Mode.GUIDED, Mode.MANUAL):
        assert core.set_mode(m) and core.mode == m
    assert Mode.from_name("poshold") == 16 and Mode.name(9) == "SURFACE"
    with pytest.raises(ValueError):
        Mode.from_name("acro")


def _setpoint_after(core, mode):
    core.arm(True)
    assert core.set_mode(mode)
    core.step(0.02)
    return core.setpoint


def test_hold_modes_set_the_documented_references():
    core = make_core()
    core.state.x, core.state.y, core.state.z, core.state.psi = 5.0, -3.0, 7.0, 0.4
    sp = _setpoint_after(core, Mode.POSHOLD)
    assert (sp.z_r, sp.psi_r, sp.u_d, sp.station_keeping) == (7.0, 0.4, 0.0, True)
    core.state.x = 30.0                             # pushed away: speed brings it back to (5, -3)
    core.step(0.02)
    assert core.setpoint.u_d > 0 and core.setpoint.psi_r == pytest.approx(math.pi)
    sp = _setpoint_after(core, Mode.SURFACE)
    assert (sp.z_r, sp.psi_r, sp.u_d) == (0.0, 0.4, 0.0) and core.wrench.tau3 < 0      # rise
    sp = _setpoint_after(core, Mode.ALT_HOLD)
    assert (sp.z_r, sp.u_d) == (7.0, 0.0)
    core.set_guided_target(1.0, 2.0, 3.0)
    sp = _setpoint_after(core, Mode.GUIDED)
    assert sp.z_r == 3.0 and core.guidance.tx == 1.0


def test_mission_numbering_event_and_set_current():
    core = make_core()
    core.set_mission(TABLE1)
    assert core.current_seq == 0 and core.mission_count == 4 and core.mission() == TABLE1
    core.arm(True)
    core.set_mode(Mode.AUTO)
    st = core.state
    st.x, st.y, st.z = 9.0, 18.0, 9.5                # inside waypoint 0's circle and depth
    core.step(0.02)
    assert (core.reached_count, core.last_reached_seq, core.current_seq) == (1, 0, 1)
    assert core.set_current(3) and core.current_seq == 3
    assert not core.set_current(4) and not core.set_current(-1)
    st.x, st.y, st.z = 79.0, 59.0, 0.2
    core.step(0.02)
    assert core.mission_complete and core.last_reached_seq == 3 and core.setpoint.station_keeping
    core.set_mission(TABLE1[:2])                     # a new mission restarts at index 0
    assert core.current_seq == 0 and not core.mission_complete
    with pytest.raises(ValueError):
        core.set_mission([(1, 2, 3)])
    core.set_mission([])
    assert core.mode == Mode.POSHOLD and core.current_seq == -1


def test_radius_default_is_twice_the_vehicle_length_and_per_item_radius_wins():
    core = make_core(VEH_LENGTH=2.0)
    assert core.guidance.radius_default == 4.0
    core.params.set("WP_RADIUS", 3.0)
    assert core.guidance.radius_default == 3.0
    core.set_mission([Waypoint(10, 0, 0, radius_m=1.0), Waypoint(20, 0, 0)])
    assert core.guidance.radius(0) == 1.0 and core.guidance.radius(1) == 3.0


def test_parameter_changes_reach_the_blocks():
    core = make_core()
    core.params.set("ALLOC_BETA", 0.04)
    core.params.set("PID_HDG_KP", 12.5)
    core.params.set("THR_FWD_MAX", 100.0)
    assert core.alloc.beta == 0.04 and core.pid.heading.kp == 12.5 and core.alloc.fwd == 100.0
    assert core.pid.speed.out_max == 200.0
    with pytest.raises(ParamError):
        core.params.set("WP_PITCH_MAX", 90.0)
    assert core.guidance.theta_max == pytest.approx(math.radians(core.params.get("WP_PITCH_MAX")))
    core.params.set("WP_PITCH_MAX", 12.0)
    assert core.guidance.theta_max == pytest.approx(math.radians(12.0))


def test_controller_switch_by_param_and_call_is_bumpless():
    core = make_core()
    core.set_mission(TABLE1)
    core.arm(True)
    core.set_mode(Mode.AUTO)
    st = core.state
    st.u, st.theta, st.z, st.q = 0.5, -0.2, 3.0, 0.01
    for _ in range(50):
        core.step(0.02)
    before = (core.wrench.tau1, core.wrench.tau5)
    core.set_controller("lqr")
    assert core.controller == "lqr" and core.params.get("CTL_TYPE") == 1.0
    core.step(0.02)
    assert core.wrench.tau1 == pytest.approx(before[0], abs=1.0)
    assert core.wrench.tau5 == pytest.approx(before[1], abs=1.0)
    before = (core.wrench.tau1, core.wrench.tau5)
    core.params.set("CTL_TYPE", 0)
    assert core.controller == "pid"
    core.step(0.02)
    assert core.wrench.tau1 == pytest.approx(before[0], abs=1.0)
    assert core.wrench.tau5 == pytest.approx(before[1], abs=1.0)
    with pytest.raises(ValueError):
        core.set_controller("mpc")


def test_reset_and_backwards_time_clear_integrators():
    core = make_core()
    core.set_mission(TABLE1)
    core.arm(True)
    core.set_mode(Mode.AUTO)
    for _ in range(20):
        core.step(0.02)
    assert core.pid.speed.i != 0.0
    core.step(-0.02)
    assert core.pid.speed.i == 0.0 and np.all(core.out.thrust_n == 0.0)
    for _ in range(20):
        core.step(0.02)
    core.reset()
    assert core.pid.speed.i == 0.0 and core.lqr.iu == 0.0


def test_set_gains_updates_lqr_and_pid_params():
    core = make_core()
    g = load_gains()
    g.lqr_lon = g.lqr_lon * 0.5
    g.pid["depth"].kp = 33.0
    core.set_gains(g)
    assert np.allclose(core.lqr.k_lon, g.lqr_lon) and core.params.get("PID_DEP_KP") == 33.0
    assert core.pid.depth.kp == 33.0


def _sticks(core, surge=0.0, heave=0.0, yaw=0.0, yaw_rate_rad_s=math.radians(30.0), climb_m_s=0.5):
    p = core.pilot
    p.surge, p.heave, p.yaw, p.yaw_rate_rad_s, p.climb_m_s = surge, heave, yaw, yaw_rate_rad_s, climb_m_s


def test_manual_sticks_are_the_wrench_at_full_authority():
    core = make_core()
    core.arm(True)
    assert core.set_mode(Mode.MANUAL)
    core.step(0.02)
    assert not core.out.thrust_n.any()                       # no pilot: idle
    _sticks(core, surge=1.0)
    core.step(0.02)
    t = core.out.thrust_n
    assert t[0] == t[1] == 120.0 and t[2] == t[3] == 0.0     # full forward: both horizontal at +120 N
    _sticks(core, surge=-1.0)
    core.step(0.02)
    assert core.out.thrust_n[0] == core.out.thrust_n[1] == -85.0
    _sticks(core, heave=1.0)                                 # up: the vertical pair reversed (+z is down)
    core.step(0.02)
    t = core.out.thrust_n
    assert t[2] == t[3] == -85.0 and t[0] == t[1] == 0.0 and core.wrench.tau3 < 0.0
    _sticks(core, yaw=0.5)                                   # to starboard: port ahead, starboard astern
    core.step(0.02)
    t = core.out.thrust_n
    assert t[0] > 0.0 > t[1] and core.wrench.tau6 > 0.0 and core.wrench.tau1 == 0.0
    _sticks(core)
    core.step(0.02)
    assert not core.out.thrust_n.any()                       # sticks back to neutral: zero thrust
    _sticks(core, surge=1.0)
    core.arm(False)
    core.step(0.02)
    assert not core.out.thrust_n.any()                       # disarmed: no stick moves it


def test_stabilize_and_alt_hold_sticks_move_the_references():
    core = make_core()
    core.arm(True)
    core.state.z, core.state.psi = 5.0, 0.0
    assert core.set_mode(Mode.ALT_HOLD)
    _sticks(core, surge=0.5, heave=1.0, yaw=-1.0)
    for _ in range(50):                                      # 1 s
        core.step(0.02)
    g = core.guidance
    assert g.psi_hold == pytest.approx(-math.radians(30.0))  # full port stick: 30 deg/s for 1 s
    assert g.tz == pytest.approx(4.5)                        # full up stick: 0.5 m/s for 1 s
    assert core.setpoint.u_d == pytest.approx(0.5 * 0.8)     # half stick: half of WP_KU
    assert core.setpoint.z_r == pytest.approx(4.5) and core.setpoint.psi_r == pytest.approx(g.psi_hold)
    for _ in range(500):                                     # 10 s more up, the vehicle still at 5 m:
        core.step(0.02)
    assert g.tz == pytest.approx(4.0)                        # the target stays on its PILOT_Z_LEASH
    core.state.z = 0.5
    for _ in range(500):                                     # the vehicle near the surface: stops there
        core.step(0.02)
    assert g.tz == 0.0
    assert -math.pi <= g.psi_hold <= math.pi                 # wrapped
    assert core.set_mode(Mode.STABILIZE)
    _sticks(core, yaw=1.0, heave=1.0)
    psi0 = g.psi_hold
    core.step(0.02)
    assert g.psi_hold == pytest.approx(psi0 + math.radians(30.0) * 0.02)
    assert core.setpoint.z_r == core.state.z                 # STABILIZE has no depth loop: heave stick unused
    assert core.set_mode(Mode.POSHOLD)
    _sticks(core, surge=1.0, yaw=1.0)
    core.step(0.02)
    assert core.setpoint.u_d == 0.0                          # the other modes ignore the sticks


def test_pid_bumpless_from_the_lqr_with_the_speed_loop_off_leaves_the_brake_intact():
    # POSHOLD inside the neighbourhood with SK_BRAKE = 0: the speed loop is off. Switching LQR -> PID there used
    # to preset the speed integrator to kp u (67 N at 0.5 m/s), which cancelled the brake when it came on
    core = make_core(SK_BRAKE=0, CTL_TYPE=1)
    core.arm(True)
    assert core.set_mode(Mode.POSHOLD)
    core.state.u = 0.5
    core.step(0.02)
    assert not core.setpoint.speed_active and core.wrench.tau1 == 0.0
    core.set_controller("pid")
    assert core.pid.speed.i == 0.0
    core.params.set("SK_BRAKE", 1)                           # the brake: u_d = 0 with the speed loop on
    core.step(0.02)
    assert core.setpoint.speed_active
    assert core.wrench.tau1 == pytest.approx(core.pid.speed.kp * (0.0 - 0.5))


def test_heading_and_depth_integral_gains_are_parameters():
    core = make_core(PID_HDG_KI=2.0, PID_HDG_KB=0.5, PID_DEP_KI=3.0, PID_DEP_KB=0.25)
    c = core.pid
    assert (c.heading.ki, c.heading.kb, c.depth.ki, c.depth.kb) == (2.0, 0.5, 3.0, 0.25)
    g = load_gains()
    g.pid["heading"].ki, g.pid["depth"].kb = 1.5, 0.7
    core.set_gains(g)                                        # the gains file sets them too (PID_PARAM_MAP)
    assert core.params.get("PID_HDG_KI") == 1.5 and core.params.get("PID_DEP_KB") == 0.7
    assert c.heading.ki == 1.5 and c.depth.kb == 0.7
    assert build_default_table(g).get("PID_HDG_KI") == 1.5
    core.params.set("PID_DEP_KI", 0.0)
    assert c.depth.ki == 0.0


def test_heading_and_depth_integrators_run_in_the_core_with_ki_set():
    core = make_core(PID_HDG_KI=2.0, PID_DEP_KI=4.0)
    core.state.z, core.state.psi = 3.0, 0.0
    core.arm(True)
    assert core.set_mode(Mode.ALT_HOLD)
    core.guidance.tz, core.guidance.psi_hold = 3.5, 0.1       # held 0.5 m deeper, 0.1 rad to starboard
    for _ in range(50):
        core.step(0.02)
    assert core.pid.heading.i == pytest.approx(2.0 * 0.1 * 1.0)
    assert core.pid.depth.i == pytest.approx(4.0 * 0.5 * 1.0)


def test_ctl_dt_max_clamps_a_long_step_in_the_core():
    core = make_core(CTL_DT_MAX=0.05)
    assert core.pid.dt_max == 0.05 and core.lqr.dt_max == 0.05
    core.set_mission([Waypoint(30, 0, 0)])                  # straight ahead, at depth: only the speed loop works
    core.arm(True)
    assert core.set_mode(Mode.AUTO)
    core.step(2.0)                                           # a 2 s gap: the integrators take 0.05 s of it
    sp = core.setpoint
    assert core.pid.speed.i == pytest.approx(core.pid.speed.ki * sp.u_d * 0.05)
    core.set_controller("lqr")
    core.reset()
    core.state.u = sp.u_d - 0.1                              # 0.1 m/s slow: the LQR's tau1 unsaturated
    core.step(2.0)
    assert not core.status.sat_pos_1
    assert core.lqr.iu == pytest.approx(-0.1 * 0.05)


def test_sk_radius_sets_the_station_keeping_neighbourhood():
    core = make_core(SK_RADIUS=2.0, SK_HYST=1.0)
    assert core.guidance.sk_radius == 2.0
    core.set_mission([Waypoint(10, 0, 0)])
    core.arm(True)
    assert core.set_mode(Mode.AUTO)
    st = core.state
    st.x = 6.0                                               # 4 m away: accepted (circle 4.8 m) ...
    core.step(0.02)
    sp = core.setpoint
    assert core.mission_complete and sp.station_keeping
    assert sp.u_d > 0.0 and sp.psi_r == pytest.approx(0.0)  # ... but outside the 2 m neighbourhood: go on in
    st.x = 8.5                                               # 1.5 m: inside, heading held, no speed
    st.psi = 0.3
    core.step(0.02)
    assert sp.u_d == 0.0 and sp.psi_r == 0.3
    st.x = 7.2                                               # 2.8 m: within the 1 m hysteresis, still inside
    core.step(0.02)
    assert sp.u_d == 0.0
    st.x = 6.9                                               # 3.1 m: beyond 2 + 1 m, out again
    core.step(0.02)
    assert sp.u_d > 0.0


def _called(core, steps):
    """The code objects of every Python function called while ``core.step`` runs ``steps`` times."""
    import sys
    seen = set()

    def prof(frame, event, arg):
        if event == "call":
            seen.add(frame.f_code)

    sys.setprofile(prof)
    try:
        for _ in range(steps):
            core.step(0.02)
    finally:
        sys.setprofile(None)
    return seen


def test_the_step_flies_the_tested_guidance_and_allocation_functions():
    from firmware_py.flight.allocation import allocator
    from firmware_py.flight.guidance import los
    core = make_core()
    core.set_mission(TABLE1)
    core.arm(True)
    assert core.set_mode(Mode.AUTO)
    seen = _called(core, 5)                                  # on a leg
    for fn in (los.los_heading, los.speed_law, los.accepted, los.diving_los, allocator.exp_law,
               allocator.mix_diff, allocator.mix_common):
        assert fn.__code__ in seen, fn.__name__
    core.state.x, core.state.y, core.state.z = 79.0, 59.0, 0.2
    core.set_current(3)
    seen = _called(core, 1)                                  # the last waypoint accepted: station keeping
    core.state.x = 70.0                                      # pushed out of the neighbourhood: back in
    seen |= _called(core, 1)
    assert core.setpoint.station_keeping and core.setpoint.u_d > 0.0
    for fn in (los.los_heading, los.speed_law, los.diving_los):
        assert fn.__code__ in seen, fn.__name__
