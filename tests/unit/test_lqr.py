"""LQR state feedback: scalar closed form, the 3 x 7 law by hand, protected integrators, bumpless transfer."""
from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_py.flight.control.lqr import LqrController
from firmware_py.flight.topics import AllocatorStatus, GuidanceSetpoint, VehicleState, WrenchSetpoint

DEG = math.pi / 180.0


def _fly_scalar(k: float, b: float, q: float, r: float, psi0: float, t_end: float, dt: float = 1e-3):
    """psi_dot = b tau6 under tau6 = -K_lat [v, r, psi - psi_d] with K_lat = [0, 0, k]; returns psi(t) and the cost."""
    ctl = LqrController(np.zeros((3, 7)), np.array([[0.0, 0.0, k]]))
    st, sp, w = VehicleState(valid=True), GuidanceSetpoint(psi_r=0.0), WrenchSetpoint()
    psi, cost, trace = psi0, 0.0, []
    for _ in range(int(round(t_end / dt))):
        st.psi = psi
        ctl.update(st, sp, w)
        cost += (q * psi * psi + r * w.tau6 * w.tau6) * dt
        psi = psi + dt * b * w.tau6                 # Euler; dt * b * k = 7e-4, so the error is ~1e-4 of the decay
        trace.append(psi)
    return trace, cost


def test_scalar_lqr_matches_its_closed_form():
    # x_dot = b u, J = int q x^2 + r u^2: P = sqrt(q r) / b, K = sqrt(q / r), x(t) = x0 exp(-b K t)
    b, q, r, psi0 = 0.0037, 1.0 / 0.3 ** 2, 1.0 / 60.0 ** 2, 0.2
    k = math.sqrt(q / r)
    t_end = 5.0 / (b * k)
    dt = 1e-3
    trace, cost = _fly_scalar(k, b, q, r, psi0, t_end, dt)
    for i in (99, 999, 4999, len(trace) - 1):
        t = (i + 1) * dt
        assert trace[i] == pytest.approx(psi0 * math.exp(-b * k * t), rel=2e-3, abs=1e-9)
    p = math.sqrt(q * r) / b
    assert cost == pytest.approx(p * psi0 ** 2, rel=2e-3)
    # and it is the optimum: detuned gains cost more
    for f in (0.7, 1.4):
        assert _fly_scalar(f * k, b, q, r, psi0, t_end, dt)[1] > cost * 1.01


def test_lateral_error_is_wrapped():
    ctl = LqrController(np.zeros((3, 7)), np.array([[0.0, 0.0, 100.0]]))
    st = VehicleState(psi=179 * DEG, valid=True)
    sp = GuidanceSetpoint(psi_r=-179 * DEG)
    w = WrenchSetpoint()
    ctl.update(st, sp, w)
    assert w.tau6 == pytest.approx(100.0 * 2 * DEG)       # 2 deg to starboard, across +-pi


def test_longitudinal_law_by_hand():
    rng = np.random.default_rng(5)
    k_lon = rng.normal(0, 50, (3, 7))
    k_lat = rng.normal(0, 50, (1, 3))
    ctl = LqrController(k_lon, k_lat)
    ctl.u_ff, ctl.z_trim, ctl.z_err_max = 24.7, -3.0, 1.5
    ctl.iu, ctl.ith = 0.3, -0.05
    st = VehicleState(u=0.6, v=0.02, w=0.05, q=-0.01, r=0.03, theta=-4 * DEG, z=3.0, psi=0.4, valid=True)
    sp = GuidanceSetpoint(u_d=0.75, theta_r=-12 * DEG, z_r=9.0, psi_r=0.9, speed_active=True)
    w = WrenchSetpoint()
    ctl.update(st, sp, w)
    x = np.array([0.6 - 0.75, 0.05, -0.01, -4 * DEG + 12 * DEG, -1.5, 0.3, -0.05])     # z error clamped
    tau = np.array([24.7 * 0.75, -3.0, 0.0]) - k_lon @ x
    assert (w.tau1, w.tau3, w.tau5) == pytest.approx(tuple(tau))
    assert w.tau6 == pytest.approx(float(-(k_lat @ np.array([0.02, 0.03, 0.4 - 0.9]))[0]))


def test_integrators_follow_eqs_22_23_and_stop_under_saturation():
    k_lon = np.zeros((3, 7))
    k_lon[0, 5] = 10.0          # tau1 = -10 int_u
    k_lon[2, 6] = 50.0          # tau5 = -50 int_theta
    ctl = LqrController(k_lon, np.zeros((1, 3)))
    st = VehicleState(u=0.2, theta=0.1, valid=True)
    sp = GuidanceSetpoint(u_d=0.7, theta_r=0.0, speed_active=True)
    w = WrenchSetpoint()
    ctl.update(st, sp, w)
    ctl.integrate(AllocatorStatus(), 0.1)
    assert ctl.iu == pytest.approx(-0.05) and ctl.ith == pytest.approx(0.01)
    # tau1 saturated positive: int_u going negative would raise tau1 further -> frozen; tau5 saturated negative
    ctl.update(st, sp, w)
    ctl.integrate(AllocatorStatus(sat_pos_1=True, sat_neg_5=True), 0.1)
    assert ctl.iu == pytest.approx(-0.05) and ctl.ith == pytest.approx(0.01)
    # saturated the other way: integration that unwinds is allowed
    ctl.integrate(AllocatorStatus(sat_neg_1=True, sat_pos_5=True), 0.1)
    assert ctl.iu == pytest.approx(-0.10) and ctl.ith == pytest.approx(0.02)
    ctl.iu_max = 0.12
    for _ in range(10):
        ctl.integrate(AllocatorStatus(), 0.1)
    assert ctl.iu == -0.12


def test_nonfinite_state_gives_zero():
    ctl = LqrController(np.ones((3, 7)), np.ones((1, 3)))
    st = VehicleState(u=math.nan, valid=True)
    w = WrenchSetpoint(tau1=5, tau3=5, tau5=5, tau6=5)
    ctl.update(st, GuidanceSetpoint(speed_active=True), w)
    assert (w.tau1, w.tau3, w.tau5, w.tau6) == (0.0, 0.0, 0.0, 0.0)


def test_bad_gain_shapes_are_refused():
    with pytest.raises(ValueError):
        LqrController(np.zeros((3, 5)), np.zeros((1, 3)))
    with pytest.raises(ValueError):
        LqrController(np.zeros((3, 7)), np.array([[0.0, math.nan, 0.0]]))


def test_bumpless_preset_reproduces_tau1_and_tau5():
    rng = np.random.default_rng(9)
    k_lon = rng.normal(0, 50, (3, 7))
    ctl = LqrController(k_lon, np.zeros((1, 3)))
    ctl.u_ff = 24.7
    st = VehicleState(u=0.5, w=0.02, q=0.01, theta=-6 * DEG, z=4.0, valid=True)
    sp = GuidanceSetpoint(u_d=0.7, theta_r=-10 * DEG, z_r=4.5, speed_active=True)
    last = WrenchSetpoint(tau1=60.0, tau3=10.0, tau5=-20.0)
    ctl.bumpless_from(st, sp, last)
    w = WrenchSetpoint()
    ctl.update(st, sp, w)
    assert w.tau1 == pytest.approx(60.0) and w.tau5 == pytest.approx(-20.0)


@pytest.mark.parametrize("field", ["u", "w", "q", "theta", "z", "v", "r", "psi"])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_every_nonfinite_state_gives_a_zero_wrench(field, bad):
    ctl = LqrController(np.ones((3, 7)), np.ones((1, 3)))
    ctl.u_ff, ctl.u_ff2, ctl.z_trim = 5.0, 12.0, 3.0
    st = VehicleState(valid=True)
    setattr(st, field, bad)
    w = WrenchSetpoint(tau1=5, tau3=5, tau5=5, tau6=5)
    ctl.update(st, GuidanceSetpoint(u_d=0.5, speed_active=True), w)
    assert (w.tau1, w.tau3, w.tau5, w.tau6) == (0.0, 0.0, 0.0, 0.0)     # lateral and longitudinal alike


def test_nonfinite_setpoint_gives_a_zero_wrench():
    ctl = LqrController(np.ones((3, 7)), np.ones((1, 3)))
    for field in ("psi_r", "u_d", "z_r", "theta_r"):
        sp = GuidanceSetpoint(speed_active=True)
        setattr(sp, field, math.nan)
        w = WrenchSetpoint(tau1=5, tau3=5, tau5=5, tau6=5)
        ctl.update(VehicleState(valid=True), sp, w)
        assert (w.tau1, w.tau3, w.tau5, w.tau6) == (0.0, 0.0, 0.0, 0.0), field


def test_surge_trim_is_the_steady_drag_at_the_reference_speed():
    ctl = LqrController(np.ones((3, 7)), np.zeros((1, 3)))
    ctl.u_ff, ctl.u_ff2 = 5.0, 12.3295
    w = WrenchSetpoint()
    for u in (0.8, 0.3, -0.4):
        st = VehicleState(u=u, valid=True)
        ctl.update(st, GuidanceSetpoint(u_d=u, speed_active=True), w)       # on the reference, no integral
        assert w.tau1 == pytest.approx(5.0 * u + 12.3295 * abs(u) * u)      # -(X_u + X_uu |u|) u
        assert ctl.trim(u) == pytest.approx(w.tau1)
