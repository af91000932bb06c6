"""Closed loop in one process: the core flies the paper's Table 1 with PID and with LQR.

Against the paper's own linear models (``PaperPlant``) and against the project's nonlinear plant
(``sitl``): the waypoints are accepted in order, each inside its circle and within 1 m of depth (eqs. 3, 6);
the vehicle then keeps station for 60 s inside the neighbourhood (eq. 7 with its hysteresis); pitch stays
within +-20 deg and thrust within [-85, 120] N; the LQR finishes sooner than the PID; beta > 0 (eq. 27)
swings wider of the LOS line at the turns less than beta = 0. Packaged gains, default parameters.
"""
from __future__ import annotations

import math

import pytest

from tests.unit.paper_plant import STATION_KEEPING_S, TABLE1, fly_table1


def _check_mission(f):
    assert [e[0] for e in f.events] == [0, 1, 2, 3], f.events
    for seq, _t, x, y, z in f.events:
        wp = TABLE1[seq]
        assert math.hypot(x - wp.x, y - wp.y) <= f.radius_m + 1e-9          # eq. (3)
        assert abs(z - wp.z) < 1.0                                         # eq. (6)
    assert f.t_complete is not None
    after = f.positions(f.t_complete, f.t_complete + STATION_KEEPING_S)
    assert (len(after) - 1) * 0.02 >= STATION_KEEPING_S - 0.05
    r_max = max(math.hypot(x - TABLE1[-1].x, y - TABLE1[-1].y) for x, y in after)
    assert r_max <= f.sk_radius_m + f.sk_hyst_m
    assert f.max_abs_pitch_deg <= 20.0
    assert -85.0 <= f.min_thrust_n and f.max_thrust_n <= 120.0 and f.max_abs_command <= 1.0


@pytest.mark.parametrize("plant", ["paper", "sitl"])
@pytest.mark.parametrize("controller", ["pid", "lqr"])
def test_table1_reached_in_order_then_station_keeping_within_limits(controller, plant):
    _check_mission(fly_table1(controller, plant))


@pytest.mark.parametrize("plant", ["paper", "sitl"])
def test_lqr_completes_the_mission_faster_than_pid(plant):
    pid, lqr = fly_table1("pid", plant), fly_table1("lqr", plant)
    assert lqr.mission_time_s < pid.mission_time_s, (lqr.mission_time_s, pid.mission_time_s)


@pytest.mark.parametrize("controller", ["pid", "lqr"])
def test_exponential_allocation_reduces_the_turn_overshoot(controller):
    with_law = fly_table1(controller, "paper")
    without = fly_table1(controller, "paper", ALLOC_BETA=0.0)
    _check_mission(without)
    assert with_law.params == {} and with_law.overshoot_m() < without.overshoot_m()


def test_lqr_surge_trim_is_what_the_nonlinear_plant_needs_at_the_operating_point():
    # full surge stick in ALT_HOLD at 5 m: u_d = WP_KU = 0.8 m/s, the operating point of eq. (9). The trim
    # CTL_U_FF u + CTL_U_FF_QUAD |u| u is the plant's steady drag, so at steady speed the integrator of
    # (u - u_d) holds (almost) nothing; the slope of eq. (9) times u_d (24.7 x 0.8 = 19.8 N for a drag of
    # 11.9 N) left it holding -7.9 N
    from firmware_py.flight.core import AutopilotCore, Mode
    from firmware_py.config.gains import load_gains
    from firmware_py.config.params import build_default_table
    from sitl.vehicle import load_vehicle
    from tests.unit.paper_plant import DT, SitlPlant

    veh = load_vehicle().params
    g = load_gains()
    table = build_default_table(g)
    assert table.get("CTL_U_FF") == -veh["X_u"] and table.get("CTL_U_FF_QUAD") == -veh["X_uu"]
    core = AutopilotCore(table, g)
    core.set_controller("lqr")
    plant = SitlPlant()
    plant.sim.x[8] = 5.0
    st = core.state
    plant.write(st)
    core.arm(True)
    assert core.set_mode(Mode.ALT_HOLD)
    core.pilot.surge = 1.0
    for _ in range(int(100.0 / DT)):
        plant.write(st)
        core.step(DT)
        plant.step(core.out.thrust_n, DT)
    assert st.u == pytest.approx(0.8, abs=0.005)
    integral_n = -core.lqr.k_lon[0, 5] * core.lqr.iu
    assert abs(integral_n) < 0.5, integral_n
    assert core.wrench.tau1 == pytest.approx(-(veh["X_u"] + veh["X_uu"] * 0.8) * 0.8, abs=0.5)
