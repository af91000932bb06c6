"""Physical sanity of the nonlinear plant: decay, buoyancy and the free surface, turns, saturation, current."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.integrate import Rk4
from sitl.vehicle import load_vehicle

DT = 0.01


@pytest.fixture
def auv():
    return load_vehicle()


def run(sim: Rk4, thrust, seconds: float, every: int = 0):
    """Step for ``seconds``; return the states every ``every`` steps (0: none)."""
    n = int(round(seconds / sim.dt_s))
    log = []
    for k in range(n):
        sim.step(thrust)
        if every and k % every == 0:
            log.append(sim.x.copy())
    return np.array(log)


def test_rest_state_is_the_floating_equilibrium(auv):
    x = auv.rest_state()
    h = auv.hull_height_m
    freeboard = 0.5 * h - (x[8] + auv.r_b_m[2])        # the hull height is centred on the CB
    assert 0.0 < freeboard < 0.1                       # floats, a few centimetres out of the water
    assert auv.buoyancy_at(x[8]) == pytest.approx(auv.weight_n, rel=1e-12)
    out = np.empty(12)
    auv.derivatives(0.0, x, (0.0, 0.0, 0.0, 0.0), out)
    assert np.all(np.abs(out) < 1e-12)
    sim = Rk4(auv, DT)
    run(sim, (0.0, 0.0, 0.0, 0.0), 20.0)
    assert np.all(np.abs(sim.x - x) < 1e-9)           # no transient at t = 0


def test_zero_thrust_speed_decays(auv):
    x0 = auv.rest_state()
    x0[0] = 2.0
    sim = Rk4(auv, DT, x0)
    log = run(sim, (0.0, 0.0, 0.0, 0.0), 60.0, every=10)
    u = log[:, 0]
    assert np.all(np.diff(u) <= 0.0)
    assert u[-1] < 0.5 * x0[0] and u[-1] > 0.0
    assert np.all(np.abs(log[:, [1, 5, 11]]) < 1e-12)   # straight: no sway, no yaw


def test_residual_buoyancy_floats_it_up_and_it_stays_at_the_surface(auv):
    x0 = auv.rest_state()
    x0[8] = 10.0
    sim = Rk4(auv, DT, x0)
    log = run(sim, (0.0, 0.0, 0.0, 0.0), 400.0, every=50)
    z = log[:, 8]
    assert z[len(z) // 4] < 10.0 - 1.0                 # rising
    assert np.min(z) > auv.floating_depth_m - 0.2      # never jumps out of the water
    assert abs(z[-1] - auv.floating_depth_m) < 0.01    # floats at its equilibrium
    assert np.ptp(z[-20:]) < 0.005                     # and stays there


def test_pitch_and_roll_restore(auv):
    x0 = auv.rest_state()
    x0[9], x0[10] = 0.4, 0.25
    sim = Rk4(auv, DT, x0)
    log = run(sim, (0.0, 0.0, 0.0, 0.0), 60.0, every=10)   # one sample per 0.1 s
    phi, theta = log[:, 9], log[:, 10]
    assert np.max(np.abs(phi[-100:])) < 0.01 * 0.4
    # the surface pitch-heave mode is lightly damped (no wave radiation damping): decaying, 2 % after 50 s
    assert np.max(np.abs(theta[-100:])) < 0.02 * 0.25
    assert np.max(np.abs(theta[-100:])) < 0.5 * np.max(np.abs(theta[-300:-200]))
    assert np.min(theta[:100]) < 0.0 < np.max(theta[:100])    # swings back through level
    x0 = auv.rest_state()
    x0[8], x0[10] = 20.0, -0.3                          # submerged too, while it rises
    sim = Rk4(auv, DT, x0)
    log = run(sim, (0.0, 0.0, 0.0, 0.0), 30.0, every=10)
    assert np.max(np.abs(log[-50:, 10])) < 0.05


def test_dropped_from_the_air_it_falls_back_and_floats(auv):
    x0 = auv.rest_state()
    x0[8] = -1.0                                         # hull entirely above the water
    sim = Rk4(auv, DT, x0)
    out = np.empty(12)
    auv.derivatives(0.0, x0, (0.0, 0.0, 0.0, 0.0), out)
    # out of the water only gravity acts (the added mass is kept: docs/model.md)
    assert out[2] == pytest.approx(auv.Minv[2, 2] * auv.weight_n, rel=1e-12)
    run(sim, (0.0, 0.0, 0.0, 0.0), 120.0)
    assert abs(sim.x[8] - auv.floating_depth_m) < 0.01


def test_full_upward_thrust_cannot_lift_it_out_of_the_water(auv):
    sim = Rk4(auv, DT)
    log = run(sim, (0.0, 0.0, auv.thrust_min_n, auv.thrust_min_n), 150.0, every=10)
    z = log[:, 8]
    assert np.min(z + auv.r_b_m[2]) > -0.5 * auv.hull_height_m   # part of the hull stays in the water
    assert z[-1] < auv.floating_depth_m                 # but it rides higher
    up = -2.0 * auv.thrust_min_n
    assert auv.buoyancy_at(z[-1]) == pytest.approx(auv.weight_n - up, rel=2e-3)


def test_equal_horizontal_thrust_goes_straight_at_the_drag_balance_speed(auv):
    sim = Rk4(auv, DT)
    run(sim, (100.0, 100.0, 0.0, 0.0), 300.0)
    x = sim.x
    assert x[1] == 0.0 and x[5] == 0.0 and x[7] == 0.0 and x[11] == 0.0 and x[3] == 0.0
    pr = auv.params
    # X_u u + X_uu u^2 + 200 N = 0
    u_ss = (-pr["X_u"] - math.sqrt(pr["X_u"] ** 2 - 4.0 * pr["X_uu"] * 200.0)) / (2.0 * pr["X_uu"])
    assert x[0] == pytest.approx(u_ss, rel=1e-3)
    assert x[6] > 0.9 * u_ss * 200.0


def test_differential_thrust_turns_to_starboard_and_mirrors(auv):
    """T0 (port) > T1 (starboard) -> tau6 = b (T0 - T1) > 0 -> r > 0, psi increases (toward east)."""
    tau = auv.thrust_to_tau((80.0, 40.0, 0.0, 0.0))
    assert tau[5] == pytest.approx(auv.arm_horizontal_m * 40.0) and tau[0] == 120.0
    sim = Rk4(auv, DT)
    log = run(sim, (80.0, 40.0, 0.0, 0.0), 60.0, every=10)
    assert np.all(log[5:, 5] > 0.0)
    assert log[-1, 11] > 0.5 or log[-1, 11] < 0.0     # heading went round past +0.5 rad (may wrap)
    assert np.max(log[:, 7]) > 5.0                     # east of the start: a starboard turn from north
    mirror = Rk4(auv, DT)
    log_m = run(mirror, (40.0, 80.0, 0.0, 0.0), 60.0, every=10)
    sign = np.array([1, -1, 1, -1, 1, -1, 1, -1, 1, -1, 1, -1])
    assert np.allclose(log_m, log * sign, atol=1e-9)


def test_pure_yaw_moment_sign(auv):
    x = auv.rest_state()
    out = np.empty(12)
    auv.derivatives_tau(0.0, x, (0.0, 0.0, 0.0, 0.0, 0.0, 10.0), out)
    assert out[5] > 0.0 and out[1] < 0.0               # r_dot > 0; sway coupling Minv[v,r] < 0 as in eq. (11)
    auv.derivatives_tau(0.0, x, (0.0, 0.0, 0.0, 0.0, 10.0, 0.0), out)
    assert out[4] > 0.0                                 # tau5 > 0 pitches nose up


def test_vertical_thrusters_modes(auv):
    """tau3 = T2 + T3 (down), tau5 = a (T3 - T2): aft thruster pushing down pitches the nose up."""
    tau = auv.thrust_to_tau((0.0, 0.0, 10.0, 30.0))
    assert tau[2] == 40.0 and tau[4] == pytest.approx(20.0 * auv.arm_vertical_m)
    x0 = auv.rest_state()
    x0[8] = 10.0
    sim = Rk4(auv, DT, x0)
    run(sim, (0.0, 0.0, 60.0, 60.0), 20.0)
    assert sim.x[8] > 10.5                              # net 100 N down: it dives


def test_thruster_saturation(auv):
    assert (auv.thrust_max_n, auv.thrust_min_n) == (120.0, -85.0)
    out = np.empty(4)
    auv.command_to_thrust([1.0, -1.0, 0.5, -0.5], out)
    assert out.tolist() == [120.0, -85.0, 60.0, -42.5]
    auv.command_to_thrust([3.0, -7.0, float("nan"), float("inf")], out)
    assert out.tolist() == [120.0, -85.0, 0.0, 120.0]
    assert auv.command_to_thrust([0.0, -0.0, -1e-9, float("-inf")]).tolist() == pytest.approx([0.0, 0.0, -85e-9, -85.0])
    a, b = Rk4(auv, DT), Rk4(auv, DT)
    for _ in range(300):
        a.step((1e6, -1e6, 500.0, float("nan")))
        b.step((120.0, -85.0, 120.0, 0.0))
    assert np.array_equal(a.x, b.x)
    assert a.thrust_n.tolist() == [120.0, -85.0, 120.0, 0.0]


def test_zero_thrust_in_a_current_drifts_with_it(auv):
    auv.current_ned = (0.3, 0.2, 0.0)
    # moving with the water is an equilibrium: the vehicle drifts exactly with the current
    x0 = auv.rest_state()
    x0[0], x0[1] = 0.3, 0.2
    sim = Rk4(auv, DT, x0)
    run(sim, (0.0, 0.0, 0.0, 0.0), 50.0)
    assert sim.x[6] == pytest.approx(15.0, abs=1e-9) and sim.x[7] == pytest.approx(10.0, abs=1e-9)
    # from rest the current carries it along until it moves with the water
    sim.reset()
    run(sim, (0.0, 0.0, 0.0, 0.0), 300.0)
    p0 = sim.x[6:8].copy()
    run(sim, (0.0, 0.0, 0.0, 0.0), 10.0)
    v_ned = (sim.x[6:8] - p0) / 10.0
    assert v_ned == pytest.approx([0.3, 0.2], abs=0.03)
    assert abs(sim.x[8] - auv.floating_depth_m) < 0.01


def test_current_setter_rejects_non_finite(auv):
    with pytest.raises(ValueError):
        auv.current_ned = (float("nan"), 0.0, 0.0)
    auv.set_current(0.1, -0.2, 0.05)
    assert auv.current_ned == (0.1, -0.2, 0.05)
