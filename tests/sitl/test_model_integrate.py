"""Fixed-step RK4: closed-form accuracy and order, thruster lag, determinism, no allocation per step."""
from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from sitl.integrate import Rk4
from sitl.vehicle import DoubleHullAuv, load_vehicle


@pytest.fixture(scope="module")
def auv():
    return load_vehicle()


def surge_only(auv, tau_s: float) -> DoubleHullAuv:
    """The vehicle with linear surge damping only: m11 u_dot = X + X_u u, time constant tau_s."""
    m11 = auv.M[0, 0]
    return DoubleHullAuv(dict(auv.params, X_u=-m11 / tau_s, X_uu=0.0))


def surge_closed_form(t, u0, u_inf, tau_s):
    """u(t) and x(t) of m11 u_dot = X + X_u u (exponential approach to u_inf)."""
    e = math.exp(-t / tau_s)
    return u_inf + (u0 - u_inf) * e, u_inf * t + (u0 - u_inf) * tau_s * (1.0 - e)


def surge_error(auv, tau_s, dt, t_end=1.0):
    veh = surge_only(auv, tau_s)
    x0 = veh.rest_state()
    x0[0] = 1.5
    sim = Rk4(veh, dt, x0)
    thrust = (50.0, 50.0, 0.0, 0.0)
    for _ in range(int(round(t_end / dt))):
        sim.step(thrust)
    u_inf = 100.0 / (-veh.params["X_u"])
    u_ex, x_ex = surge_closed_form(sim.t_s, 1.5, u_inf, tau_s)
    return sim.x[0] - u_ex, sim.x[6] - x_ex, sim


def test_rk4_matches_the_closed_form_surge_decay(auv):
    err_u, err_x, sim = surge_error(auv, tau_s=2.0, dt=0.005, t_end=5.0)
    assert abs(err_u) < 1e-12 and abs(err_x) < 1e-11
    assert np.all(np.abs(sim.x[[1, 2, 3, 4, 5, 7, 9, 10, 11]]) < 1e-12)   # pure surge stays pure surge
    assert sim.t_s == pytest.approx(5.0, abs=1e-12) and sim.steps == 1000


def test_rk4_global_error_is_fourth_order(auv):
    tau_s = 0.05                                         # stiff enough for the error to show at dt = 10 ms
    errs = [abs(surge_error(auv, tau_s, dt)[0]) for dt in (0.01, 0.005, 0.0025)]
    r1, r2 = errs[0] / errs[1], errs[1] / errs[2]
    assert 13.0 < r1 < 19.0 and 13.0 < r2 < 19.0, (errs, r1, r2)


def test_thruster_lag_is_first_order_and_off_by_default(auv):
    assert auv.time_constant_s == 0.0
    tc = 0.2
    veh = DoubleHullAuv(dict(auv.params, time_constant_s=tc))
    lagged, direct = Rk4(veh, 0.005), Rk4(auv, 0.005)
    cmd = (100.0, 100.0, -40.0, 80.0)
    for _ in range(100):                                  # 0.5 s
        lagged.step(cmd)
        direct.step(cmd)
    expect = [c * (1.0 - math.exp(-0.5 / tc)) for c in cmd]
    assert lagged.thrust_n.tolist() == pytest.approx(expect, rel=1e-12)   # the lag's exact solution
    assert direct.thrust_n.tolist() == list(cmd)
    assert 0.0 < lagged.x[0] < direct.x[0]                # the lag slows the start
    lagged.reset()
    assert lagged.thrust_n.tolist() == [0.0] * 4 and lagged.steps == 0


def manoeuvre(vehicle, dt, t_end=3.0):
    """The vehicle under a command that changes every 0.5 s, flown to t_end; the integrator at the end."""
    sim = Rk4(vehicle, dt)
    cmds = ((110.0, 60.0, -50.0, 70.0), (-80.0, 100.0, 40.0, -30.0), (90.0, 90.0, 60.0, 60.0))
    per = int(round(0.5 / dt))
    for k in range(int(round(t_end / dt))):
        sim.step(cmds[(k // per) % 3])
    return sim


@pytest.mark.parametrize("tc", [1.16e-3, 2e-4, 1e-7])
def test_thruster_lag_shorter_than_the_step_stays_finite_and_tends_to_no_lag(auv, tc):
    """h / tc > 2.79 made RK4 on the lag diverge (a campaign drew 1.16 ms at the 5 ms step): the exact lag
    solution is stable for any lag, and a lag far shorter than the step flies like no lag at all."""
    lagged = manoeuvre(DoubleHullAuv(dict(auv.params, time_constant_s=tc)), 0.005)
    direct = manoeuvre(auv, 0.005)
    assert np.all(np.isfinite(lagged.x)) and np.all(np.isfinite(lagged.thrust_n))
    assert lagged.thrust_n.tolist() == pytest.approx((90.0, 90.0, 60.0, 60.0), abs=1e-6)
    dev = np.abs(lagged.x - direct.x).max()
    # what is left is the first RK4 stage of the step after each command change, which takes the thrust at the
    # step's start: 0.65-0.97 mm after 3 s for these lags (a lag of 0.1 s differs by 74 mm)
    assert dev < 2e-3, dev


def test_lagged_plant_is_fourth_order_in_the_step(auv):
    """The body's RK4 stages take the lag's exact thrust at their own times: still fourth order with the lag on."""
    veh = DoubleHullAuv(dict(auv.params, time_constant_s=0.05))
    ref = manoeuvre(veh, 0.0005).x.copy()
    errs = [np.abs(manoeuvre(veh, dt).x - ref).max() for dt in (0.01, 0.005, 0.0025)]
    r1, r2 = errs[0] / errs[1], errs[1] / errs[2]
    assert 11.0 < r1 < 22.0 and 11.0 < r2 < 22.0, (errs, r1, r2)


def test_same_inputs_give_a_bit_identical_trajectory(auv):
    rng = np.random.default_rng(7)
    cmds = rng.uniform(-85.0, 120.0, size=(3000, 4))

    def trajectory(vehicle):
        vehicle.current_ned = (0.2, -0.1, 0.02)
        sim = Rk4(vehicle, 0.005)
        out = np.empty((len(cmds), 12))
        for k, c in enumerate(cmds):
            sim.step(c)
            out[k] = sim.x
        return out, sim

    a, sim_a = trajectory(load_vehicle())
    b, _ = trajectory(load_vehicle())
    assert a.tobytes() == b.tobytes()
    assert np.ptp(a[:, 11]) > 0.1 and np.ptp(a[:, 8]) > 0.1   # it did manoeuvre
    sim_a.reset()
    again = np.empty_like(a)
    for k, c in enumerate(cmds):
        sim_a.step(c)
        again[k] = sim_a.x
    assert again.tobytes() == a.tobytes()


def test_constructor_and_reset_validate(auv):
    with pytest.raises(ValueError, match="dt_s"):
        Rk4(auv, 0.02)
    with pytest.raises(ValueError, match="dt_s"):
        Rk4(auv, 0.0)
    with pytest.raises(ValueError, match="12"):
        Rk4(auv, 0.005, x0=np.zeros(6))
    with pytest.raises(ValueError, match="finite"):
        Rk4(auv, 0.005, x0=np.full(12, np.nan))
    sim = Rk4(auv, 0.005)
    assert np.array_equal(sim.x, auv.rest_state())
    x0 = auv.rest_state(north_m=3.0, east_m=-2.0, psi_rad=1.0)
    sim.reset(x0)
    assert sim.x[6] == 3.0 and sim.x[7] == -2.0 and sim.x[11] == 1.0


def test_heading_stays_wrapped(auv):
    x0 = auv.rest_state(psi_rad=3.1)
    x0[0], x0[5], x0[8] = 1.0, 0.2, 10.0
    sim = Rk4(auv, 0.01, x0)
    psis = []
    for _ in range(500):
        sim.step((120.0, 0.0, 20.0, 20.0))
        psis.append(sim.x[11])
    psis = np.array(psis)
    assert np.all((-math.pi <= psis) & (psis < math.pi))
    jumps = np.flatnonzero(np.abs(np.diff(psis)) > math.pi)
    assert len(jumps) == 1 and psis[jumps[0]] > 3.0 and psis[jumps[0] + 1] < -3.0   # +pi -> -pi, turning east


@pytest.mark.parametrize("variant", ["plain", "lag+current"])
def test_step_allocates_nothing_after_warm_up(auv, variant):
    """No growth, and a transient peak of one step's live Python floats (~50 x 24 B): no buffer grows and
    nothing is kept per step (a leak of one float per step would add 24 B a step).

    tracemalloc is slow here (every traced allocation costs microseconds), hence the short windows."""
    veh = load_vehicle()
    if variant != "plain":
        veh = DoubleHullAuv(dict(veh.params, time_constant_s=0.1))
        veh.current_ned = (0.2, 0.1, 0.0)
    sim = Rk4(veh, 0.005)
    thrust = np.array([90.0, 70.0, 20.0, 10.0])
    for _ in range(20):
        sim.step(thrust)
    tracemalloc.start()
    try:
        for _ in range(20):                  # warm-up under tracing
            sim.step(thrust)
        start = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        for _ in range(30):
            sim.step(thrust)
        mid = tracemalloc.get_traced_memory()[0]
        for _ in range(90):
            sim.step(thrust)
        end, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert end - mid <= 256, (start, mid, end)
    limit = 2048 if variant == "plain" else 3072
    assert peak - start < limit, (peak, start)
    assert sim.steps == 160
