"""PID block and the paper's four loops: hand-computed outputs, anti-windup, NaN guard, signs."""
from __future__ import annotations

import math

import pytest

from firmware_py.flight.control.pid import Pid, PidController
from firmware_py.flight.topics import AllocatorStatus, GuidanceSetpoint, VehicleState, WrenchSetpoint

DEG = math.pi / 180.0


def test_pid_hand_computed_steps():
    pid = Pid(kp=2.0, ki=0.5, kd=0.1, kb=0.0)
    assert pid.update(1.0, 0.3) == pytest.approx(2.0 + 0.0 + 0.03)
    pid.integrate(pid.out, 0.1, False, False)
    assert pid.i == pytest.approx(0.05)
    assert pid.update(1.0, 0.0, ff=4.0) == pytest.approx(4.0 + 2.0 + 0.05)
    pid.integrate(pid.out, 0.1, False, False)
    assert pid.i == pytest.approx(0.10)
    assert pid.update(-2.0, -1.0) == pytest.approx(-4.0 + 0.1 - 0.1)


def test_output_limits_and_unclamped_demand():
    pid = Pid(kp=10.0, out_min=-3.0, out_max=5.0)
    assert pid.update(1.0, 0.0) == 5.0 and pid.demand == 10.0
    assert pid.update(-1.0, 0.0) == -3.0 and pid.demand == -10.0


def test_conditional_integration_stops_only_in_the_saturated_direction():
    pid = Pid(kp=1.0, ki=1.0, kb=0.0)
    pid.update(1.0, 0.0)
    pid.integrate(pid.out, 0.1, True, False)       # + saturated, error + : no growth
    assert pid.i == 0.0
    pid.integrate(pid.out, 0.1, False, True)       # - saturated, error + : it may unwind upward
    assert pid.i == pytest.approx(0.1)
    pid.update(-1.0, 0.0)
    pid.integrate(pid.out, 0.1, False, True)       # - saturated, error - : no growth
    assert pid.i == pytest.approx(0.1)


def test_back_calculation_pulls_the_integrator_toward_what_was_achieved():
    pid = Pid(kp=1.0, ki=0.5, kb=2.0)
    pid.i = 5.0
    pid.update(1.0, 0.0)                           # demand 6
    pid.integrate(4.0, 0.1, True, False)           # thrusters gave 4: ki term off, kb (4 - 6)
    assert pid.i == pytest.approx(5.0 + 0.1 * 2.0 * (4.0 - 6.0))
    pid.update(1.0, 0.0)
    pid.integrate(pid.out, 0.1, False, False)      # unsaturated: plain integration
    assert pid.i == pytest.approx(4.6 + 0.05)


def test_integrator_limit_and_no_integrator_when_ki_is_zero():
    pid = Pid(kp=1.0, ki=10.0, imax=0.3)
    for _ in range(10):
        pid.update(1.0, 0.0)
        pid.integrate(pid.out, 0.1, False, False)
    assert pid.i == 0.3
    pd = Pid(kp=1.0, ki=0.0, kb=5.0)
    pd.update(1.0, 0.0)
    pd.integrate(-100.0, 0.1, True, False)
    assert pd.i == 0.0


def test_nan_guard_outputs_zero_and_keeps_state():
    pid = Pid(kp=1.0, ki=1.0)
    pid.update(1.0, 0.0)
    pid.integrate(pid.out, 0.5, False, False)
    i = pid.i
    for bad in (math.nan, math.inf, -math.inf):
        assert pid.update(bad, 0.0) == 0.0
        assert pid.update(0.0, bad) == 0.0
        pid.integrate(pid.out, 0.1, False, False)
        assert pid.i == i
    pid.integrate(math.nan, 0.1, False, False)
    assert pid.i == i


def _speed_step(anti_windup: bool, limit_n: float = 30.0, u_d: float = 0.8, t_end: float = 200.0):
    """Speed PI on eq. (9) with an actuator limit; returns (max u, integrator peak, final u)."""
    kp, ki = 136.0, 7.4
    pid = Pid(kp=kp, ki=ki, kb=1.0 if anti_windup else 0.0)
    u, dt, u_max, i_max = 0.0, 0.02, 0.0, -math.inf
    for _ in range(int(t_end / dt)):
        out = pid.update(u_d - u, 0.0)
        achieved = min(max(out, -limit_n), limit_n)
        sat = anti_windup and out > limit_n
        pid.integrate(achieved if anti_windup else out, dt, sat, anti_windup and out < -limit_n)
        u += dt * (-0.0544 * u + 0.0022 * achieved)
        u_max = max(u_max, u)
        i_max = max(i_max, pid.i)
    return u_max, i_max, u


def test_anti_windup_stops_integrating_under_saturation_and_recovers_without_overshoot():
    u_max, i_peak, u_end = _speed_step(True)
    assert u_end == pytest.approx(0.8, abs=0.01)
    assert u_max < 0.8 * 1.01                      # no overshoot
    assert i_peak <= 30.0                          # never wound beyond the authority
    u_max_naive, i_peak_naive, _ = _speed_step(False)
    assert u_max_naive > 0.8 * 1.10                # the same loop without anti-windup overshoots
    assert i_peak_naive > 40.0                     # ... with its integrator wound past the authority


# ----- the four loops -----

def controller() -> PidController:
    c = PidController()
    c.speed = Pid(kp=100.0, ki=5.0, out_min=-170, out_max=240)
    c.heading = Pid(kp=60.0, kd=150.0, out_min=-100, out_max=100)
    c.depth = Pid(kp=50.0, kd=120.0, out_min=-170, out_max=240)
    c.pitch = Pid(kp=300.0, ki=30.0, kd=200.0, out_min=-180, out_max=180)
    c.z_err_max = 1.5
    c.z_trim = 4.0
    return c


def test_loops_signs_and_hand_computed_values():
    c = controller()
    st = VehicleState(u=0.5, z=2.0, w=0.1, theta=-5 * DEG, q=0.02, psi=10 * DEG, r=0.05, valid=True)
    sp = GuidanceSetpoint(u_d=0.7, psi_r=40 * DEG, z_r=10.0, theta_r=-15 * DEG, speed_active=True)
    w = WrenchSetpoint()
    c.update(st, sp, w)
    assert w.tau1 == pytest.approx(100.0 * 0.2)                                   # eq. (10)
    assert w.tau6 == pytest.approx(60.0 * 30 * DEG - 150.0 * 0.05)                 # eq. (13)
    zdot = -0.5 * math.sin(-5 * DEG) + 0.1 * math.cos(-5 * DEG)
    assert w.tau3 == pytest.approx(4.0 + 50.0 * 1.5 - 120.0 * zdot)               # eq. (17), error clamped
    assert w.tau5 == pytest.approx(300.0 * (-10 * DEG) - 200.0 * 0.02)            # eq. (19)
    assert w.tau3 > 0 and w.tau5 < 0     # deeper: push down; more nose-down: negative pitch moment


def test_heading_loop_wraps_the_yaw_error():
    c = controller()
    st = VehicleState(psi=-170 * DEG, valid=True)
    sp = GuidanceSetpoint(psi_r=170 * DEG)
    w = WrenchSetpoint()
    c.update(st, sp, w)
    assert w.tau6 == pytest.approx(60.0 * (-20 * DEG))          # turn 20 deg to port, not 340 to starboard


def test_speed_loop_off_gives_zero_and_clears_its_integrator():
    c = controller()
    st = VehicleState(valid=True)
    sp = GuidanceSetpoint(u_d=0.5, speed_active=True)
    w = WrenchSetpoint()
    status = AllocatorStatus()
    for _ in range(50):
        c.update(st, sp, w)
        status.tau1 = w.tau1
        c.integrate(status, 0.02)
    assert c.speed.i > 0
    sp.speed_active = False
    c.update(st, sp, w)
    assert w.tau1 == 0.0 and c.speed.i == 0.0


def test_loops_integrate_with_the_saturation_feedback():
    c = controller()
    st = VehicleState(valid=True)
    sp = GuidanceSetpoint(u_d=0.5, theta_r=10 * DEG, speed_active=True)
    w = WrenchSetpoint()
    c.update(st, sp, w)
    status = AllocatorStatus(tau1=w.tau1, tau5=w.tau5, tau3=w.tau3, tau6=w.tau6,
                             sat_pos_1=True, sat_pos_5=True)
    c.integrate(status, 0.02)
    assert c.speed.i == 0.0 and c.pitch.i == 0.0     # saturated +: no growth
    status.sat_pos_1 = status.sat_pos_5 = False
    c.integrate(status, 0.02)
    assert c.speed.i == pytest.approx(5.0 * 0.5 * 0.02) and c.pitch.i == pytest.approx(30.0 * 10 * DEG * 0.02)


def test_exponential_law_cut_slows_the_speed_integrator_without_draining_it():
    # eq. (27) scales tau1 on purpose: no back-calculation against the cut, integration at gain x the rate
    c = controller()
    c.speed.kb = 10.0
    st = VehicleState(valid=True)
    sp = GuidanceSetpoint(u_d=0.5, speed_active=True)
    w = WrenchSetpoint()
    c.update(st, sp, w)
    gain = 0.3
    c.integrate(AllocatorStatus(tau1=gain * w.tau1, surge_gain=gain), 0.02)
    assert c.speed.i == pytest.approx(5.0 * 0.5 * 0.02 * gain)


def test_bumpless_preset_continues_the_integrating_loops():
    c = controller()
    st = VehicleState(u=0.4, theta=-3 * DEG, q=0.01, valid=True)
    sp = GuidanceSetpoint(u_d=0.6, theta_r=-8 * DEG, speed_active=True)
    last = WrenchSetpoint(tau1=55.0, tau3=0.0, tau5=-12.0, tau6=0.0)
    c.bumpless_from(st, sp, last)
    w = WrenchSetpoint()
    c.update(st, sp, w)
    assert w.tau1 == pytest.approx(55.0) and w.tau5 == pytest.approx(-12.0)


def test_bumpless_with_the_speed_loop_off_presets_no_speed_integrator():
    # the LQR's tau1 is 0 while the speed loop is off; a preset to "continue from 0" at u = 0.5 would store
    # kp x 0.5 in the integrator, which pushes as soon as the speed loop turns on with zero error
    c = controller()
    st = VehicleState(u=0.5, valid=True)
    sp = GuidanceSetpoint(u_d=0.0, speed_active=False)
    c.bumpless_from(st, sp, WrenchSetpoint(tau1=0.0, tau5=-12.0))
    assert c.speed.i == 0.0
    w = WrenchSetpoint()
    c.update(st, sp, w)
    assert w.tau1 == 0.0
    sp.speed_active, sp.u_d = True, 0.5              # on, with zero speed error: nothing to push
    c.update(st, sp, w)
    assert w.tau1 == 0.0


def test_integrators_take_at_most_ctl_dt_max_per_step():
    c = controller()
    c.dt_max = 0.2
    c.heading.ki = c.depth.ki = 2.0
    st = VehicleState(z=1.0, psi=0.0, valid=True)
    sp = GuidanceSetpoint(u_d=0.5, psi_r=0.1, z_r=1.5, speed_active=True)
    w = WrenchSetpoint()
    c.update(st, sp, w)
    c.integrate(AllocatorStatus(tau1=w.tau1, tau3=w.tau3, tau5=w.tau5, tau6=w.tau6), 5.0)   # a 5 s gap
    assert c.speed.i == pytest.approx(5.0 * 0.5 * 0.2)             # ki e dt_max, not ki e 5 s
    assert c.heading.i == pytest.approx(2.0 * 0.1 * 0.2)
    assert c.depth.i == pytest.approx(2.0 * 0.5 * 0.2)
    assert c.pitch.i == 0.0                                          # no pitch error


def test_heading_and_depth_integrators_remove_a_steady_error_and_stop_under_saturation():
    c = controller()
    c.heading.ki = 3.0
    c.depth.ki = 4.0
    st = VehicleState(z=2.0, psi=0.0, valid=True)
    sp = GuidanceSetpoint(psi_r=0.2, z_r=2.5)
    w = WrenchSetpoint()
    for _ in range(100):                                             # 2 s, unsaturated
        c.update(st, sp, w)
        c.integrate(AllocatorStatus(tau3=w.tau3, tau6=w.tau6), 0.02)
    assert c.heading.i == pytest.approx(3.0 * 0.2 * 2.0)
    assert c.depth.i == pytest.approx(4.0 * 0.5 * 2.0)
    c.update(st, sp, w)
    assert w.tau6 == pytest.approx(60.0 * 0.2 + c.heading.i) and w.tau3 == pytest.approx(4.0 + 50 * 0.5 + c.depth.i)
    i6, i3 = c.heading.i, c.depth.i
    c.integrate(AllocatorStatus(tau3=w.tau3, tau6=w.tau6, sat_pos_3=True, sat_pos_6=True), 0.02)
    assert (c.heading.i, c.depth.i) == (i6, i3)                     # saturated toward +: no growth
