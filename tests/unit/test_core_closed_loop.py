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
