"""A GUIDED flight against the real plant (lockstep, as fast as it goes): ``auv-gcs goto`` sends the vehicle to a
point 40 m away and 6 m deep; it gets there and keeps station, then a second target moves it again."""
from __future__ import annotations

import math

import pytest

from auv_common.geo import global_from_ned
from gcs.client import VehicleClient
from tests.conftest import free_udp_port
from tests.fwproc import firmware_args, sitl_args

pytestmark = pytest.mark.e2e

HOME = (38.40, -9.30)
SK_BOUND_M = 2 * 2.4 + 1.0      # the station-keeping neighbourhood: circle 2 L (eq. 3) plus SK_HYST (eq. 7)


def _distance_after(c: VehicleClient, target, sim_s: float) -> tuple[float, float]:
    """Fly ``sim_s`` of vehicle time; the last planar distance to ``target`` and depth error."""
    end = c.vehicle_time_s + sim_s
    while True:
        p = c.wait("LOCAL_POSITION_NED", 10, "LOCAL_POSITION_NED")
        if c.vehicle_time_s >= end:
            return math.hypot(p.x - target[0], p.y - target[1]), abs(p.z - target[2])


def test_goto_flies_there_and_keeps_station(spawn):
    plant_port, gcs_port = free_udp_port(), free_udp_port()
    spawn(sitl_args(plant_port, "--quiet"), name="sitl")
    spawn(firmware_args(plant_port, gcs_port, "--home", f"{HOME[0]},{HOME[1]}", "--controller", "lqr"), name="fw")
    with VehicleClient(f"udpin:127.0.0.1:{gcs_port}") as c:
        c.wait_heartbeat(30)
        c.arm(True)
        first = (40.0, 10.0, 6.0)
        c.goto(*global_from_ned(first[0], first[1], *HOME), first[2])
        assert c.custom_mode == 4 or c.wait("HEARTBEAT", 5, "GUIDED", cond=lambda m: m.custom_mode == 4)
        d, dz = _distance_after(c, first, 120.0)
        assert d < SK_BOUND_M and dz < 1.0, (d, dz)                # there, keeping station
        d2, dz2 = _distance_after(c, first, 30.0)
        assert d2 < SK_BOUND_M and dz2 < 1.0, (d2, dz2)            # and stays there
        second = (0.0, 30.0, 2.0)
        c.goto(*global_from_ned(second[0], second[1], *HOME), second[2])
        d, dz = _distance_after(c, second, 150.0)
        assert d < SK_BOUND_M and dz < 1.0, (d, dz)
